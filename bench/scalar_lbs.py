"""The skinning kernel as it was before issue 20, kept as a baseline measured beside
today's in the same run: one numba ``prange`` loop over the vertices, scalar arithmetic
(its 12 blended entries in registers, fast-math "contract" only), zero weights skipped.
LLVM vectorized none of it, so float32 ran no faster than float64."""

from __future__ import annotations

import numpy as np

_compiled = None


def _scalar_kernel(vertices, normals, indices, weights, bones, out_positions, out_normals, one):
    vertex_count, influence_count = indices.shape
    with_normals = normals.shape[0] == vertex_count
    for v in _prange(vertex_count):
        px, py, pz = vertices[v, 0], vertices[v, 1], vertices[v, 2]
        zero = one - one
        m00 = m01 = m02 = m03 = m10 = m11 = m12 = m13 = m20 = m21 = m22 = m23 = zero
        for k in range(influence_count):
            w = weights[v, k]
            if w == 0:
                continue
            m = bones[indices[v, k]]
            m00 += w * m[0, 0]
            m01 += w * m[0, 1]
            m02 += w * m[0, 2]
            m03 += w * m[0, 3]
            m10 += w * m[1, 0]
            m11 += w * m[1, 1]
            m12 += w * m[1, 2]
            m13 += w * m[1, 3]
            m20 += w * m[2, 0]
            m21 += w * m[2, 1]
            m22 += w * m[2, 2]
            m23 += w * m[2, 3]
        out_positions[v, 0] = m00 * px + m01 * py + m02 * pz + m03
        out_positions[v, 1] = m10 * px + m11 * py + m12 * pz + m13
        out_positions[v, 2] = m20 * px + m21 * py + m22 * pz + m23
        if with_normals:
            nx, ny, nz = normals[v, 0], normals[v, 1], normals[v, 2]
            sx = m00 * nx + m01 * ny + m02 * nz
            sy = m10 * nx + m11 * ny + m12 * nz
            sz = m20 * nx + m21 * ny + m22 * nz
            length = np.sqrt(sx * sx + sy * sy + sz * sz)
            scale = one / length if length > 0 else one
            out_normals[v, 0] = sx * scale
            out_normals[v, 1] = sy * scale
            out_normals[v, 2] = sz * scale


def _prange(n):
    return range(n)


def scalar_linear_blend(vertices, normals, indices, weights, bone_matrices, out_positions,
                        out_normals=None):
    """One frame: bone_matrices (B, 4, 4), outputs (V, 3) in the vertices' dtype."""
    global _compiled, _prange
    if _compiled is None:
        import numba

        from skincli import kernels

        kernels._kernels()  # skincli's threading layer before any parallel kernel runs
        _prange = numba.prange
        _compiled = numba.njit(parallel=True, fastmath={"contract"}, error_model="numpy",
                               nogil=True)(_scalar_kernel)
    dtype = vertices.dtype
    bones = np.ascontiguousarray(bone_matrices[:, :3, :], dtype=dtype)
    normals_in = np.empty((0, 3), dtype) if normals is None else normals
    normals_out = np.empty((0, 3), dtype) if normals is None else out_normals
    _compiled(vertices, normals_in, indices, weights, bones, out_positions, normals_out,
              dtype.type(1))
    return out_positions, out_normals
