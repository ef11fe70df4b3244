"""A skeleton and one of its clips as Biovision BVH, the inverse of ``formats.bvh``.

- OFFSET is each joint's rest translation; BVH's rest pose has no rotations, so a
  skeleton whose rest rotations are not the identity (a Mixamo rig's) reads back with
  another rest pose and the same animated poses.
- Rotations are written as "Zrotation Xrotation Yrotation" (intrinsic, R = Rz Rx Ry, in
  degrees), unwrapped over the frames so that no angle jumps by a full turn. Roots and
  joints whose translation the clip moves get position channels first.
- A leaf joint named "<parent>_end" that the clip leaves at rest is written as its
  parent's End Site, as ``formats.bvh`` names End Sites; any other leaf gets an End Site
  half its own bone's length beyond it.
- The clip must be keyed every 1/fps seconds (see ``uniform_clip``). Several roots are
  written one after the other, which skincli, Blender and most readers accept.
"""

from __future__ import annotations

import numpy as np

from .. import quat
from ..errors import SkincliError
from ..model import Clip, Skeleton
from .text import atomic_write_text

ORDER = "ZXY"


def write_bvh(path, skeleton: Skeleton, clip: Clip) -> None:
    """Write ``clip`` of ``skeleton`` to ``path`` (atomically)."""
    if clip.scales is not None and not np.allclose(clip.scales, 1.0, atol=1e-6):
        raise SkincliError("BVH holds no scale, and this clip scales joints", path,
                           code="BVH_SCALE")
    ends = _end_sites(skeleton, clip)
    moving = _moving_translations(skeleton, clip)
    lines = ["HIERARCHY"]
    for root in np.flatnonzero(skeleton.parents < 0):
        lines += _joint_lines(skeleton, int(root), 0, moving, ends)
    lines += ["MOTION", f"Frames: {clip.frame_count}", f"Frame Time: {1.0 / clip.fps:.10g}"]
    lines += _frame_lines(skeleton, clip, moving, ends)
    atomic_write_text(path, "\n".join(lines) + "\n")


def uniform_clip(clip: Clip, tolerance: float = 1e-6) -> bool:
    """Whether the clip is keyed at times start + k / fps, as BVH and .anim files are."""
    expected = clip.times[0] + np.arange(clip.frame_count) / clip.fps
    return bool(np.allclose(clip.times, expected, rtol=0.0, atol=tolerance / clip.fps))


def _end_sites(skeleton: Skeleton, clip: Clip) -> set[int]:
    """Leaves named "<parent>_end" that the clip leaves at rest: written as End Sites."""
    found = set()
    for j, name in enumerate(skeleton.names):
        p = int(skeleton.parents[j])
        if p < 0 or len(skeleton.children(j)) or name != f"{skeleton.names[p]}_end":
            continue
        still = np.allclose(np.abs(clip.rotations[:, j] @ skeleton.rest_rotations[j]), 1.0, atol=1e-9)
        if still and np.allclose(skeleton.rest_rotations[j], [0, 0, 0, 1], atol=1e-12):
            found.add(j)
    return found


def _moving_translations(skeleton: Skeleton, clip: Clip) -> np.ndarray:
    """(J,) True for roots and for joints whose translation leaves their rest one."""
    away = np.abs(clip.translations - skeleton.rest_translations).max(axis=(0, 2)) > 1e-9
    return away | (skeleton.parents < 0)


def _joint_lines(skeleton, joint, depth, moving, ends) -> list[str]:
    pad, inner = "\t" * depth, "\t" * (depth + 1)
    keyword = "ROOT" if skeleton.parents[joint] < 0 else "JOINT"
    rotations = [f"{axis}rotation" for axis in ORDER]
    channels = (["Xposition", "Yposition", "Zposition"] if moving[joint] else []) + rotations
    lines = [f"{pad}{keyword} {skeleton.names[joint]}", f"{pad}{{",
             f"{inner}OFFSET {_numbers(skeleton.rest_translations[joint])}",
             f"{inner}CHANNELS {len(channels)} {' '.join(channels)}"]
    children = [int(c) for c in skeleton.children(joint)]
    for child in children:
        if child in ends:
            lines += _end_site(inner, skeleton.rest_translations[child])
        else:
            lines += _joint_lines(skeleton, child, depth + 1, moving, ends)
    if not children:
        # Half the incoming bone again, in the joint's own frame: somewhere for a viewer
        # to draw this last bone to.
        beyond = 0.5 * quat.rotate(quat.conjugate(skeleton.rest_rotations[joint]),
                                   skeleton.rest_translations[joint])
        lines += _end_site(inner, beyond)
    return lines + [f"{pad}}}"]


def _end_site(pad: str, offset) -> list[str]:
    return [f"{pad}End Site", f"{pad}{{", f"{pad}\tOFFSET {_numbers(offset)}", f"{pad}}}"]


def _frame_lines(skeleton, clip, moving, ends) -> list[str]:
    """One line per key: each joint's channels in the order the hierarchy declares them."""
    order = _declaration_order(skeleton, ends)
    angles = np.degrees(np.unwrap(to_euler_zxy(clip.rotations[:, order]), axis=0))
    columns = []
    for k, j in enumerate(order):
        if moving[j]:
            columns.append(clip.translations[:, j])
        columns.append(angles[:, k])
    values = np.concatenate(columns, axis=1)
    return [" ".join(f"{v:.6f}" for v in row) for row in values]


def _declaration_order(skeleton, ends) -> list[int]:
    order = []

    def visit(j):
        order.append(j)
        for child in skeleton.children(j):
            if int(child) not in ends:
                visit(int(child))
    for root in np.flatnonzero(skeleton.parents < 0):
        visit(int(root))
    return order


def to_euler_zxy(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3) angles (z, x, y) in radians with
    R = Rz(z) Rx(x) Ry(y), the inverse of ``quat.from_euler(angles, "ZXY")``. At x = ±90
    degrees (gimbal lock) y is 0 and z takes the whole turn about the vertical."""
    m = quat.to_matrix(q)
    x = np.arcsin(np.clip(m[..., 2, 1], -1.0, 1.0))
    locked = np.abs(m[..., 2, 1]) > 1.0 - 1e-12
    y = np.where(locked, 0.0, np.arctan2(-m[..., 2, 0], m[..., 2, 2]))
    z = np.where(locked, np.arctan2(m[..., 1, 0], m[..., 0, 0]), np.arctan2(-m[..., 0, 1], m[..., 1, 1]))
    return np.stack([z, x, y], axis=-1)


def _numbers(values) -> str:
    return " ".join(f"{v:.6f}" for v in np.asarray(values, float))
