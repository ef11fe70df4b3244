"""Products of small matrices and vectors, summed in a fixed order.

numpy's ``@`` hands stacked 4x4 products to BLAS, and ``einsum`` sums with SIMD; both
add the terms in an order that depends on the CPU (OpenBLAS picks its kernels by CPU,
AVX2 and AVX-512 split sums differently), so the last bits of a pose could differ from
one machine to the next. These spell each sum out term by term: elementwise IEEE
products and sums, the same bits on every CPU, vectorized over any leading axes.
"""

from __future__ import annotations

import numpy as np


def matmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., n, k) @ (..., k, m) with broadcasting over the leading axes; k is small."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    result = a[..., :, 0, None] * b[..., None, 0, :]
    for k in range(1, a.shape[-1]):
        result = result + a[..., :, k, None] * b[..., None, k, :]
    return result


def apply_linear(linear: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    """(..., 3, 3) matrices times (..., 3) vectors -> (..., 3)."""
    return (linear[..., 0] * vectors[..., 0, None] + linear[..., 1] * vectors[..., 1, None]
            + linear[..., 2] * vectors[..., 2, None])


def transform_points(matrices: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Affine (..., 3|4, 4) matrices applied to (..., 3) points -> (..., 3)."""
    return apply_linear(matrices[..., :3, :3], points) + matrices[..., :3, 3]


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Σ a_i b_i over the last axis (a few components), first to last."""
    result = a[..., 0] * b[..., 0]
    for i in range(1, a.shape[-1]):
        result = result + a[..., i] * b[..., i]
    return result


def norm(vectors: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis: sqrt of ``dot`` (sqrt is exact in IEEE)."""
    return np.sqrt(dot(vectors, vectors))
