"""Dual quaternion skinning (Kavan, Collins, Žára and O'Sullivan 2008, "Geometric skinning
with approximate dual quaternion blending"), as Blender's "Preserve Volume" computes it.

A rigid bone transform x -> R x + t is the unit dual quaternion q0 + ε qε with q0 the
rotation and qε = ½ t ⊗ q0. A vertex blends its bones' dual quaternions linearly, divides
by |Σ q0| and applies the result (the paper's DLB):

    c0 = Σ w q0 / |Σ w q0|,  cε = Σ w qε / |Σ w q0|,  p' = c0 ⊗ p ⊗ c0* + 2 vec(cε ⊗ c0*)

Before blending, each bone's dual quaternion is negated if its rotation lies in the other
hemisphere from the vertex's strongest bone: q and -q are the same rotation, but blending
across hemispheres would turn the long way round. Normals turn by the blended rotation c0.

Scale: a dual quaternion is rigid. Blender (``add_weighted_dq_dq_pivot``) splits each bone
matrix M into a rotation R and the rest S, evaluates S at the vertex and folds the
translation that causes there into the dual quaternion; for positions that is the rigid
transform with M's rotation that agrees with M at the vertex, x -> R x + (M p - R p), and
that is what is blended here. R is the polar rotation of M's linear part (Blender
orthogonalizes about the bone's Y axis; the two agree unless the bone's scale shears). A
mirroring part (det < 0) uses the rotation of its negation, as Blender folds the mirror
into S. Shapes: ``skincli.conventions``.
"""

from __future__ import annotations

import numpy as np

from .. import quat
from ..products import apply_linear, dot, norm

# A linear part whose columns are orthonormal to this precision is taken as its own
# rotation; anything else goes through the polar decomposition.
_RIGID_TOLERANCE = 1e-9


def bone_rotations(bone_matrices: np.ndarray) -> tuple[np.ndarray, bool]:
    """(..., B, 3, 3) rotation of each bone matrix (..., B, 4, 4), and whether every
    matrix was rigid (its linear part already a rotation)."""
    linear = np.asarray(bone_matrices, dtype=np.float64)[..., :3, :3]
    gram = np.swapaxes(linear, -1, -2) @ linear
    if np.abs(gram - np.eye(3)).max(initial=0.0) < _RIGID_TOLERANCE and np.all(np.linalg.det(linear) > 0):
        return linear, True
    u, _, vt = np.linalg.svd(linear)
    polar = u @ vt
    # det(u vt) is -1 for a mirroring part; -u vt, the polar rotation of -L, is a rotation.
    return polar * np.sign(np.linalg.det(polar))[..., None, None], False


def hemisphere_signs(indices: np.ndarray, weights: np.ndarray, bone_quaternions: np.ndarray) -> np.ndarray:
    """(..., V, K) +1 or -1: the sign that puts each influence's rotation (..., B, 4) in
    the hemisphere of the vertex's strongest influence."""
    strongest = indices[np.arange(len(indices)), np.argmax(weights, axis=1)]
    pivot = bone_quaternions[..., strongest, :]  # (..., V, 4)
    signs = np.empty(pivot.shape[:-1] + (indices.shape[1],))
    for k in range(indices.shape[1]):  # one (..., V, 4) gather at a time, not (..., V, K, 4)
        dots = dot(bone_quaternions[..., indices[:, k], :], pivot)
        signs[..., k] = np.where(dots < 0, -1.0, 1.0)
    return signs


def blended_rotations(indices, weights, bone_quaternions) -> np.ndarray:
    """(..., V, 4) unit: each vertex's hemisphere-aligned, normalized blend of its bones'
    rotations (..., B, 4). The strongest bone's term is aligned with itself, so the sum's
    length is at least the largest weight and never zero."""
    signed = weights * hemisphere_signs(indices, weights, bone_quaternions)
    blend = np.zeros(signed.shape[:-1] + (4,))
    for k in range(indices.shape[1]):
        blend += signed[..., k, None] * bone_quaternions[..., indices[:, k], :]
    return quat.normalize(blend)


def _pure(vectors: np.ndarray) -> np.ndarray:
    """(..., 3) -> the pure quaternions (..., 4) (x, y, z, 0)."""
    return np.concatenate([vectors, np.zeros(vectors.shape[:-1] + (1,))], axis=-1)


def dual_quaternion_blend(vertices, normals, indices, weights, bone_matrices):
    """Dual quaternion skinning of vertices (V, 3) and normals (V, 3) or None with
    bone_matrices (..., B, 4, 4) (bind space -> posed space); indices, weights (V, K).
    Returns positions (..., V, 3) and normals (..., V, 3) or None. vertices and normals
    may also be (..., V, 3), one set per frame (morphed meshes)."""
    bone_matrices = np.asarray(bone_matrices, dtype=np.float64)
    vertices = np.asarray(vertices, dtype=np.float64)
    rotations, rigid = bone_rotations(bone_matrices)
    q = quat.from_matrix(rotations)  # (..., B, 4)
    t = bone_matrices[..., :3, 3]
    # Non-rigid remainder L - R: its effect at each vertex joins that bone's translation.
    remainder = None if rigid else bone_matrices[..., :3, :3] - rotations
    signed = weights * hemisphere_signs(indices, weights, q)  # (..., V, K)
    real = np.zeros(signed.shape[:-1] + (4,))
    dual = np.zeros_like(real)
    for k in range(indices.shape[1]):  # K is small; each step is vectorized over V
        bone = indices[:, k]
        translation = t[..., bone, :]
        if remainder is not None:
            translation = translation + apply_linear(remainder[..., bone, :, :], vertices)
        w = signed[..., k, None]
        real += w * q[..., bone, :]
        dual += w * 0.5 * quat.multiply(_pure(translation), q[..., bone, :])
    length = norm(real)[..., None]
    c0, c_eps = real / length, dual / length
    positions = quat.rotate(c0, vertices) + 2.0 * quat.multiply(c_eps, quat.conjugate(c0))[..., :3]
    skinned_normals = None if normals is None else quat.rotate(c0, np.asarray(normals, dtype=np.float64))
    return positions, skinned_normals
