"""Skinning with optimized centers of rotation (Le and Hodgins 2016, "Real-time skeletal
skinning with optimized centers of rotation").

Once per mesh and weights, every vertex i gets a center of rotation: the rest surface
averaged with the similarity of its skinning weights to vertex i's,

    c_i = ∫ s(w_i, w(v)) v dA / ∫ s(w_i, w(v)) dA,
    s(w_p, w_v) = Σ_{j≠k} w_pj w_pk w_vj w_vk exp(-(w_pj w_vk - w_pk w_vj)² / σ²),  σ = 0.1.

At run time a vertex turns by its bones' blended rotation R_i (the hemisphere-aligned,
normalized quaternion blend of dual quaternion skinning) about its center, which moves by
linear blend skinning: p' = R_i (p - c_i) + Σ_k w_k M_k c_i; normals turn by R_i.

The integral uses the one-point rule of the paper's discretization: each triangle
contributes s(w_i, w̄) · area · centroid with w̄ the mean of its corners' weights, after
subdividing until the weights across an edge differ by less than ε = 0.1 (L2). Weights are linear
over a triangle, so instead of splitting edges in a conforming mesh each triangle is cut
into 4^L congruent pieces, with the smallest L that brings its edges under ε (at most
``MAX_LEVEL``): the same quadrature, without rebuilding the mesh. The similarity vanishes
unless both vertices weight the same two bones, so the sum runs per bone pair over only
the vertices and triangles that have both, and vertices with equal weights share one
center (it depends on the weights alone).

Centers depend on the mesh and the weights alone: ``skinning.Deformer`` computes them
once and keeps them in skincli's cache folder under ``cache_key``.
"""

from __future__ import annotations

import hashlib

import numpy as np

from .. import quat
from ..products import apply_linear
from .dqs import blended_rotations, bone_rotations
from .lbs import blend_matrices

SIGMA = 0.1
EPSILON = 0.1
MAX_LEVEL = 4  # at most 4^4 = 256 quadrature points per triangle
CACHE_FORMAT = "skincli-cor-1"
# Similarity entries computed at once: bounds the temporaries to a few tens of MB.
_BLOCK = 1 << 21


# ---------------------------------------------------------------- run time


def center_of_rotation_skin(vertices, normals, centers, indices, weights, bone_matrices):
    """p' = R_v (p - c) + LBS(c) for vertices (V, 3) with centers (V, 3); normals (V, 3)
    or None turn by R_v. bone_matrices (..., B, 4, 4) -> positions (..., V, 3), normals.
    vertices and normals may also be (..., V, 3), one set per frame (morphed meshes)."""
    rotations, _ = bone_rotations(bone_matrices)
    rotation = blended_rotations(indices, weights, quat.from_matrix(rotations))
    blended = blend_matrices(indices, weights, np.asarray(bone_matrices, dtype=np.float64))
    moved_centers = apply_linear(blended[..., :3], centers) + blended[..., 3]
    positions = quat.rotate(rotation, np.asarray(vertices) - centers) + moved_centers
    skinned_normals = None if normals is None else quat.rotate(rotation, np.asarray(normals, float))
    return positions, skinned_normals


# ---------------------------------------------------------------- precomputation


def optimized_centers(vertices, faces, indices, weights, sigma: float = SIGMA,
                      epsilon: float = EPSILON) -> np.ndarray:
    """(V, 3) centers of rotation of vertices (V, 3) with faces (T, 3) and skin
    indices, weights (V, K). A vertex with no similar surface (a single bone, or no
    triangle sharing its bone pairs) gets its own position: its center then makes
    no difference (one bone) or reduces to linear blend skinning."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    dense = dense_weights(indices, weights)
    rows, row_of_vertex = np.unique(dense, axis=0, return_inverse=True)
    points = quadrature_points(vertices, faces, dense, epsilon)
    sums = np.zeros((len(rows), 4))  # Σ s·area·centroid (3) and Σ s·area per weight row
    for j, k in bone_pairs(rows):
        _accumulate_pair(sums, rows, dense, faces, points, j, k, sigma)
    found = sums[:, 3] > 0
    row_centers = np.divide(sums[:, :3], sums[:, 3:], out=np.full((len(rows), 3), np.nan),
                            where=found[:, None])
    centers = row_centers[row_of_vertex.ravel()]
    return np.where(np.isnan(centers), vertices, centers)


def dense_weights(indices, weights) -> np.ndarray:
    """(V, B') weights by bone, B' = 1 + the largest bone index used; a bone listed twice
    for one vertex gets the sum."""
    indices = np.asarray(indices, dtype=np.int64)
    dense = np.zeros((len(indices), int(indices.max(initial=0)) + 1))
    rows = np.broadcast_to(np.arange(len(indices))[:, None], indices.shape)
    np.add.at(dense, (rows, indices), weights)
    return dense


def bone_pairs(rows: np.ndarray) -> np.ndarray:
    """(P, 2) bone pairs j < k that some row of weights (G, B) weights both."""
    sparse_rows, bones = np.nonzero(rows > 0)
    counts = np.bincount(sparse_rows, minlength=len(rows))
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pairs = []
    for a in range(counts.max(initial=0)):  # slots per row: as many as influences
        for b in range(a + 1, counts.max(initial=0)):
            has = np.flatnonzero(counts > b)
            pairs.append(np.stack([bones[starts[has] + a], bones[starts[has] + b]], axis=1))
    if not pairs:
        return np.zeros((0, 2), np.int64)
    return np.unique(np.concatenate(pairs), axis=0)


def _level_barycentrics(level: int) -> np.ndarray:
    """(4^level, 3) barycentric centroids of a triangle's 4^level congruent pieces."""
    n = 2**level
    i, j = (a.ravel() for a in np.meshgrid(np.arange(n), np.arange(n), indexing="ij"))
    up, down = i + j <= n - 1, i + j <= n - 2
    u = np.concatenate([i[up] + 1 / 3, i[down] + 2 / 3]) / n
    v = np.concatenate([j[up] + 1 / 3, j[down] + 2 / 3]) / n
    return np.stack([1 - u - v, u, v], axis=1)


def quadrature_points(vertices, faces, dense, epsilon: float = EPSILON) -> dict:
    """The one-point rule on each triangle refined until its weights vary by less than
    ``epsilon`` across an edge. Returns arrays over quadrature points Q: "triangle" (Q,),
    "barycentric" (Q, 3) and "moments" (Q, 4) = (area·centroid, area)."""
    corners = vertices[faces]  # (T, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                                axis=1)
    spread = np.max([np.linalg.norm(dense[faces[:, a]] - dense[faces[:, (a + 1) % 3]], axis=1)
                     for a in range(3)], axis=0)
    with np.errstate(divide="ignore"):
        levels = np.clip(np.ceil(np.log2(spread / epsilon)), 0, MAX_LEVEL).astype(int)
    triangle, barycentric, moments = [], [], []
    for level in np.unique(levels):  # a handful of refinement levels, each vectorized
        chosen = np.flatnonzero(levels == level)
        table = _level_barycentrics(level)
        bary = np.broadcast_to(table, (len(chosen),) + table.shape)
        centroid = np.einsum("tqc,tcx->tqx", bary, corners[chosen])
        piece_area = np.broadcast_to((area[chosen] / len(table))[:, None, None], centroid.shape[:2] + (1,))
        triangle.append(np.repeat(chosen, len(table)))
        barycentric.append(bary.reshape(-1, 3))
        moments.append(np.concatenate([centroid * piece_area, piece_area], axis=2).reshape(-1, 4))
    return {"triangle": np.concatenate(triangle), "barycentric": np.concatenate(barycentric),
            "moments": np.concatenate(moments)}


def _accumulate_pair(sums, rows, dense, faces, points, j, k, sigma):
    """Add the (j, k) and (k, j) terms of the similarity integral for every weight row
    that has both bones, over the quadrature points whose triangle has both."""
    members = np.flatnonzero((rows[:, j] > 0) & (rows[:, k] > 0))
    corner_j, corner_k = dense[faces, j], dense[faces, k]  # (T, 3)
    has_both = (corner_j > 0).any(axis=1) & (corner_k > 0).any(axis=1)
    chosen = np.flatnonzero(has_both[points["triangle"]])
    if len(members) == 0 or len(chosen) == 0:
        return
    tri, bary = points["triangle"][chosen], points["barycentric"][chosen]
    qj = np.sum(bary * corner_j[tri], axis=1)
    qk = np.sum(bary * corner_k[tri], axis=1)
    moments = points["moments"][chosen]
    step = max(1, _BLOCK // len(chosen))
    for start in range(0, len(members), step):  # chunks of vertices x quadrature points
        rows_here = members[start:start + step]
        pj, pk = rows[rows_here, j][:, None], rows[rows_here, k][:, None]
        similarity = 2.0 * pj * pk * qj * qk * np.exp(-((pj * qk - pk * qj) / sigma) ** 2)
        sums[rows_here] += similarity @ moments


# ---------------------------------------------------------------- cache


def cache_key(vertices, faces, indices, weights, sigma: float = SIGMA, epsilon: float = EPSILON) -> str:
    """A hash of everything the centers depend on."""
    digest = hashlib.blake2b(digest_size=16)
    digest.update(f"{CACHE_FORMAT} sigma={sigma!r} epsilon={epsilon!r} levels={MAX_LEVEL}".encode())
    for array, dtype in ((vertices, "<f8"), (faces, "<i8"), (indices, "<i8"), (weights, "<f8")):
        array = np.ascontiguousarray(array, dtype=dtype)
        digest.update(repr(array.shape).encode())
        digest.update(array.tobytes())
    return digest.hexdigest()
