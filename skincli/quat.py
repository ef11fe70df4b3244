"""Quaternion math on arrays of shape (..., 4) in (x, y, z, w) order.

Every function broadcasts over leading axes, so one call handles all joints of all
frames. See ``skincli.conventions`` for the component order. Sines, cosines and arc
cosines come from the C library (``skincli.libm``), so every CPU gives the same bits.
"""

from __future__ import annotations

import numpy as np

from . import libm
from .products import norm

# Below this angle between two quaternions slerp's sin(theta) in the denominator loses
# precision; lerp-then-normalize is exact to second order there.
_SLERP_LINEAR_THRESHOLD = 1e-6


def identity(shape: int | tuple[int, ...] = ()) -> np.ndarray:
    shape = (shape,) if isinstance(shape, int) else tuple(shape)
    q = np.zeros(shape + (4,))
    q[..., 3] = 1.0
    return q


def multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b: the rotation b followed by a."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def conjugate(q: np.ndarray) -> np.ndarray:
    """The inverse of a unit quaternion."""
    q = np.asarray(q, dtype=float)
    return np.concatenate([-q[..., :3], q[..., 3:]], axis=-1)


def inverse(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return conjugate(q) / np.sum(q * q, axis=-1, keepdims=True)


def normalize(q: np.ndarray) -> np.ndarray:
    q = np.asarray(q, dtype=float)
    return q / norm(q)[..., None]


def renormalize(q: np.ndarray, tolerance: float = 1e-12) -> np.ndarray:
    """Normalize only quaternions whose norm is off 1 by more than ``tolerance``, so
    unit quaternions read from a file keep their exact bits."""
    q = np.asarray(q, dtype=float)
    length = norm(q)[..., None]
    return np.where(np.abs(length - 1.0) > tolerance, q / length, q)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """q ⊗ v ⊗ q*, for unit q, without building the pure quaternion of v.

    Uses v' = v + 2w (u × v) + 2 u × (u × v) with u the vector part.
    """
    q = np.asarray(q, dtype=float)
    v = np.asarray(v, dtype=float)
    u, w = q[..., :3], q[..., 3:]
    uv = np.cross(u, v)
    return v + 2.0 * (w * uv + np.cross(u, uv))


def to_matrix(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions to (..., 3, 3) rotation matrices."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=float), -1, 0)
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    m = np.stack(
        [
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        ],
        axis=-1,
    )
    return m.reshape(m.shape[:-1] + (3, 3))


def from_matrix(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotation matrices to unit quaternions with w >= 0.

    Shepperd's method: take the square root of the largest of the four diagonal
    combinations, so no branch divides by a small number.
    """
    m = np.asarray(m, dtype=float)
    m00, m11, m22 = m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    candidates = np.stack(
        [1 + 2 * m00 - trace, 1 + 2 * m11 - trace, 1 + 2 * m22 - trace, 1 + trace], axis=-1
    )
    best = np.argmax(candidates, axis=-1)
    root = np.sqrt(np.maximum(np.take_along_axis(candidates, best[..., None], -1)[..., 0], 0.0))
    half = 0.5 / np.where(root > 0, root, 1.0)
    # Off-diagonal sums and differences, each proportional to a product of two components.
    sx = (m[..., 2, 1] - m[..., 1, 2]) * half
    sy = (m[..., 0, 2] - m[..., 2, 0]) * half
    sz = (m[..., 1, 0] - m[..., 0, 1]) * half
    pxy = (m[..., 1, 0] + m[..., 0, 1]) * half
    pxz = (m[..., 0, 2] + m[..., 2, 0]) * half
    pyz = (m[..., 2, 1] + m[..., 1, 2]) * half
    r = 0.5 * root
    q = np.select(
        [best[..., None] == 0, best[..., None] == 1, best[..., None] == 2],
        [
            np.stack([r, pxy, pxz, sx], -1),
            np.stack([pxy, r, pyz, sy], -1),
            np.stack([pxz, pyz, r, sz], -1),
        ],
        np.stack([sx, sy, sz, r], -1),
    )
    q = normalize(q)
    return np.where(q[..., 3:] < 0, -q, q)


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    axis = np.asarray(axis, dtype=float)
    axis = axis / np.linalg.norm(axis, axis=-1, keepdims=True)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([axis * libm.sin(half), libm.cos(half)], axis=-1)


def slerp(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Spherical interpolation from a (u = 0) to b (u = 1) along the shorter arc.

    q and -q are the same rotation; negating b when a·b < 0 makes the path the short
    one (at most 180 degrees of rotation) instead of going the long way round.
    """
    a = np.asarray(a, dtype=float)
    b = np.asarray(b, dtype=float)
    u = np.asarray(u, dtype=float)[..., None]
    dot = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(dot < 0, -b, b)
    dot = np.abs(dot)
    theta = libm.acos(np.clip(dot, -1.0, 1.0))
    sin_theta = libm.sin(theta)
    small = sin_theta < _SLERP_LINEAR_THRESHOLD
    safe_sin = np.where(small, 1.0, sin_theta)
    wa = np.where(small, 1.0 - u, libm.sin((1.0 - u) * theta) / safe_sin)
    wb = np.where(small, u, libm.sin(u * theta) / safe_sin)
    return normalize(wa * a + wb * b)


def from_euler(angles: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic rotations applied in the order the axes are named ("ZXY": Z, then X
    about the new axes, then Y), i.e. q = q_Z ⊗ q_X ⊗ q_Y, as BVH channels define it.

    angles: (..., len(order)) radians.
    """
    angles = np.asarray(angles, dtype=float)
    basis = {"X": (1.0, 0.0, 0.0), "Y": (0.0, 1.0, 0.0), "Z": (0.0, 0.0, 1.0)}
    q = identity(angles.shape[:-1])
    for i, axis in enumerate(order.upper()):
        q = multiply(q, from_axis_angle(np.array(basis[axis]), angles[..., i]))
    return q
