"""Quaternion math on arrays of shape (..., 4) in (x, y, z, w) order.

Every function broadcasts over leading axes, so one call handles all joints of all
frames. See ``skincli.conventions`` for the component order.
"""

from __future__ import annotations

import numpy as np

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
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def renormalize(q: np.ndarray, tolerance: float = 1e-12) -> np.ndarray:
    """Normalize only quaternions whose norm is off 1 by more than ``tolerance``, so
    unit quaternions read from a file keep their exact bits."""
    q = np.asarray(q, dtype=float)
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(np.abs(norm - 1.0) > tolerance, q / norm, q)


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
    return np.concatenate([axis * np.sin(half), np.cos(half)], axis=-1)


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
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    small = sin_theta < _SLERP_LINEAR_THRESHOLD
    safe_sin = np.where(small, 1.0, sin_theta)
    wa = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / safe_sin)
    wb = np.where(small, u, np.sin(u * theta) / safe_sin)
    return normalize(wa * a + wb * b)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (radians, 0..pi) that takes a to b.

    atan2 of the relative rotation's vector and scalar parts stays accurate for tiny
    angles, where arccos of a dot product near 1 rounds to 0.
    """
    relative = multiply(conjugate(normalize(a)), normalize(b))
    return 2.0 * np.arctan2(np.linalg.norm(relative[..., :3], axis=-1), np.abs(relative[..., 3]))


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
