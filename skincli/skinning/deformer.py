"""A deformer: skinning prepared once per mesh, skin, method and influence limit, then
called with nothing but bone matrices, chunk after chunk (three.js binds a SkinnedMesh
once; ozz's SkinningJob takes matrices already multiplied by the inverse bind).

Prepared once: the influences limited to ``max_influences`` and renormalized, the
centres of rotation of ``cor`` (from skincli's cache, keyed by mesh and weights, or
computed and stored there), the morph targets. Each call: morph the bind mesh by the
frame's target weights (glTF: before skinning), then skin by the method.

Morph targets move few vertices: the whole mesh is skinned from the bind pose, and only
the vertices a target moves are skinned again from their morphed positions, one set per
frame (LBS, DQS and CoR are each exact for any vertex, so the result is the same as
skinning the whole morphed mesh).
"""

from __future__ import annotations

import numpy as np

from .. import cache, kernels
from ..errors import SkincliError
from ..model import Mesh, Skin
from ..products import matmul, norm
from . import cor
from .dqs import dual_quaternion_blend
from .lbs import limit_influences, linear_blend, linear_blend_numpy

METHODS = ("lbs", "dqs", "cor")


class Deformer:
    """``deformer(bone_matrices, morph_weights=None, normals=True)`` ->
    (positions (..., V, 3), normals (..., V, 3) or None) for bone_matrices
    (..., B, 4, 4) (``pose.skinning_matrices``) and, for a mesh with morph targets,
    morph_weights (..., M) (None: the targets' defaults).

    frames: how many frames the deformer will skin in all. It decides once whether LBS
    runs compiled (numba's import repays itself above a few thousand vertex-frames), so
    every chunk of a render takes the same path whatever its length, and a frame's
    bytes never depend on how the frames were split into chunks or worker parts."""

    def __init__(self, mesh: Mesh, skin: Skin, method: str = "lbs",
                 max_influences: int | None = None, frames: int = 1):
        if method not in METHODS:
            raise SkincliError(f"unknown skinning method {method!r}; choose from {', '.join(METHODS)}")
        self.mesh, self.skin, self.method = mesh, skin, method
        self.compiled = kernels.worth_compiling(mesh.vertex_count, frames)
        self.indices, self.weights = limit_influences(skin.indices, skin.weights, max_influences)
        # The kernel's indices in the smallest type for the bones, made once for a deformer
        # called again and again (a quarter of int32's reads each call); for one call the
        # conversion (~2 ms for 1M vertices) would cost more than it saves, and dqs and cor
        # do not use it.
        self.kernel_indices = self.indices
        if method == "lbs" and self.compiled and frames > 1:
            self.kernel_indices = kernels.compact_influences(self.indices, self.weights,
                                                             skin.bone_count, np.float64)[0]
        self.centers = centers_of_rotation(mesh, self.indices, self.weights) if method == "cor" else None

    def __call__(self, bone_matrices, morph_weights=None, normals: bool = True):
        mesh = self.mesh
        with_normals = mesh.normals if normals else None
        indices = self.kernel_indices if self.method == "lbs" else self.indices
        positions, skinned_normals = self._skin(mesh.vertices, with_normals, indices,
                                                self.weights, bone_matrices, self.centers)
        morphs = mesh.morphs
        if morphs is None or morphs.count == 0 or len(morphs.vertices) == 0:
            return positions, skinned_normals
        weights = morphs.defaults if morph_weights is None else np.asarray(morph_weights, float)
        weights = np.broadcast_to(weights, np.shape(bone_matrices)[:-3] + (morphs.count,))
        if not np.any(weights):
            return positions, skinned_normals
        moved = morphs.vertices
        morphed, morphed_normals = morphed_vertices(mesh, weights, normals)
        part_positions, part_normals = self._skin(
            morphed, morphed_normals, self.indices[moved], self.weights[moved], bone_matrices,
            None if self.centers is None else self.centers[moved], compiled=False)
        positions[..., moved, :] = part_positions
        if skinned_normals is not None:
            skinned_normals[..., moved, :] = part_normals
        return positions, skinned_normals

    def _skin(self, vertices, normals, indices, weights, bone_matrices, centers, compiled=True):
        if self.method == "lbs":
            if not compiled:
                return linear_blend_numpy(vertices, normals, indices, weights, bone_matrices)
            return linear_blend(vertices, normals, indices, weights, bone_matrices, self.compiled)
        if self.method == "dqs":
            return dual_quaternion_blend(vertices, normals, indices, weights, bone_matrices)
        return cor.center_of_rotation_skin(vertices, normals, centers, indices, weights,
                                           bone_matrices)


def morphed_vertices(mesh: Mesh, weights: np.ndarray, with_normals: bool = True):
    """The vertices morph targets move, bind + Σ_m w_m offset_m: positions (..., N, 3)
    and unit normals (..., N, 3) (None without ``with_normals``) for weights (..., M)."""
    morphs = mesh.morphs
    moved = morphs.vertices
    flat = morphs.positions.reshape(morphs.count, -1)
    positions = mesh.vertices[moved] + _blend(weights, flat).reshape(weights.shape[:-1] + (len(moved), 3))
    if not with_normals:
        return positions, None
    normals = np.broadcast_to(mesh.normals[moved], positions.shape)
    if morphs.normals is not None:
        offsets = _blend(weights, morphs.normals.reshape(morphs.count, -1)).reshape(positions.shape)
        normals = normals + offsets
        length = norm(normals)[..., None]
        normals = normals / np.where(length > 0, length, 1.0)
    return positions, normals


def _blend(weights: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Σ_m weights[..., m] offsets[m]: (..., M) x (M, X) -> (..., X), in a fixed order."""
    flat = weights.reshape(-1, weights.shape[-1])
    return matmul(flat, offsets).reshape(weights.shape[:-1] + offsets.shape[1:])


def centers_of_rotation(mesh: Mesh, indices, weights) -> np.ndarray:
    """``cor.optimized_centers`` of the bind mesh, from the cache when it holds them for
    exactly this mesh and these weights, else computed and stored there."""
    key = cor.cache_key(mesh.vertices, mesh.faces, indices, weights)
    entry = cache.load_arrays("cor", key)
    if entry is not None:
        centers = entry.get("centers")
        if (centers is not None and centers.shape == (mesh.vertex_count, 3)
                and np.all(np.isfinite(centers))):
            return centers
    centers = cor.optimized_centers(mesh.vertices, mesh.faces, indices, weights)
    cache.store_arrays("cor", key, centers=centers)
    return centers
