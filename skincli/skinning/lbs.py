"""Linear blend skinning: p' = Σ_k w_k M_{i_k} p, with M = T B^-1 each bone's skinning
matrix (``pose.skinning_matrices``), and the influence limit every method shares.

The per-vertex matrix is accumulated one influence at a time, so no (V, K, 3, 4)
temporary is built. Normals use the same blended matrix and are renormalized, as
three.js and Blender do for LBS. The compiled kernel (``skincli.kernels``) runs when
numba is installed and the work is large enough; the numpy path gives the same result
to rounding, and its sums are spelled out (``skincli.products``) so that it gives the
same bits on every CPU.
"""

from __future__ import annotations

import numpy as np

from .. import kernels
from ..errors import SkincliError
from ..products import apply_linear, norm


def limit_influences(indices: np.ndarray, weights: np.ndarray, max_influences: int | None):
    """Keep each vertex's ``max_influences`` largest weights, renormalized to sum 1.

    A vertex whose kept weights sum to 0 (every weight was zero) keeps its strongest
    slot at weight 1 rather than dividing by zero.
    """
    if max_influences is None or max_influences >= indices.shape[1]:
        return indices, weights
    if max_influences < 1:
        raise SkincliError(f"max_influences must be at least 1, got {max_influences}")
    order = np.argsort(-weights, axis=1, kind="stable")[:, :max_influences]
    kept_indices = np.take_along_axis(indices, order, axis=1)
    kept_weights = np.take_along_axis(weights, order, axis=1)
    return kept_indices, normalize_weights(kept_weights)


def normalize_weights(weights: np.ndarray) -> np.ndarray:
    """Rows scaled to sum 1; an all-zero row becomes (1, 0, ...)."""
    weights = np.asarray(weights, dtype=np.float64)
    total = weights.sum(axis=1, keepdims=True)
    result = weights / np.where(total > 0, total, 1.0)
    zero = total[:, 0] <= 0
    if zero.any():
        result[zero] = 0.0
        result[zero, 0] = 1.0
    return result


def blend_matrices(indices: np.ndarray, weights: np.ndarray, bone_matrices: np.ndarray) -> np.ndarray:
    """(..., V, 3, 4) per-vertex Σ_k w_k M[i_k] for bone_matrices (..., B, 3|4, 4)."""
    bone_matrices = bone_matrices[..., :3, :]
    blended = np.zeros(bone_matrices.shape[:-3] + (len(indices), 3, 4))
    for k in range(indices.shape[1]):  # K is small; each step is vectorized over V
        blended += weights[:, k, None, None] * bone_matrices[..., indices[:, k], :, :]
    return blended


def linear_blend(vertices, normals, indices, weights, bone_matrices, compiled: bool | None = None):
    """Linear blend skinning of vertices (V, 3) and normals (V, 3) or None with
    bone_matrices (..., B, 4, 4). Returns positions (..., V, 3), normals or None.
    Runs the compiled kernel (float64) when numba is installed and ``compiled`` says so
    (None: when this call's work is large enough to repay importing numba), else
    ``linear_blend_numpy``; the two agree to rounding."""
    if compiled is None:
        compiled = kernels.worthwhile(vertices, bone_matrices)
    if compiled and kernels.available() and \
            kernels.accepts(vertices, normals, indices, weights, bone_matrices):
        try:
            return kernels.linear_blend(np.asarray(vertices, np.float64), normals, indices,
                                        weights, bone_matrices)
        except IndexError:
            pass  # numpy wraps negative indices and raises its own IndexError for others
    return linear_blend_numpy(vertices, normals, indices, weights, bone_matrices)


def linear_blend_numpy(vertices, normals, indices, weights, bone_matrices):
    """``linear_blend`` in plain numpy (the path without numba, SKINCLI_NO_NUMBA=1).
    vertices and normals may also be (..., V, 3), one set per frame (morphed meshes)."""
    blended = blend_matrices(indices, weights, bone_matrices)
    linear = blended[..., :3]
    positions = apply_linear(linear, np.asarray(vertices, dtype=np.float64)) + blended[..., 3]
    skinned_normals = None
    if normals is not None:
        skinned_normals = apply_linear(linear, np.asarray(normals, dtype=np.float64))
        length = norm(skinned_normals)[..., None]
        skinned_normals /= np.where(length > 0, length, 1.0)
    return positions, skinned_normals
