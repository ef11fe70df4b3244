"""Generate the twist test rig: a capped cylinder on a chain of three joints, with a
twist clip and a bend clip that show what linear blend skinning does to a joint.

    python tools/make_twist.py [FOLDER]          (default: assets/twist)

- Mesh: a cylinder of length 1 and radius 0.1 along +X (x from 0 to 1), 41 rings of 32
  vertices (ring i at x = i/40, so ring 20 lies exactly at the middle joint), closed by
  two flat caps with their own rim vertices so the caps shade flat. Normals are exact.
- Skeleton: ``base`` at x = 0, ``middle`` at x = 0.5 (the joint that twists and bends)
  and ``tip`` at x = 1 (a leaf marking the end of the chain; it weights nothing). Bind
  pose: identity rotations.
- Weights: ``middle`` gets smoothstep((x - 0.3) / 0.4), ``base`` the rest, so the blend
  spans 0.3 <= x <= 0.7 and is 0.5 / 0.5 at the middle joint.
- Clips, 24 fps, 25 keys each, linear: ``twist`` turns ``middle`` about the cylinder's
  axis (+X) from 0 to 180 degrees, 7.5 degrees per frame (frame 24 = 180 degrees);
  ``bend`` turns it about +Z from 0 to 120 degrees, 5 degrees per frame (frame 24 = 120
  degrees), bending the cylinder up (+Y).

Angles and ring coordinates come from Python's ``math`` (not numpy's vectorized sin,
whose last bit may depend on the CPU's SIMD), so the files are the same bit for bit on
every run and machine.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from skincli.formats.native import save_rig  # noqa: E402
from skincli.model import Clip, Mesh, Skeleton, Skin  # noqa: E402
from skincli.rig import Rig  # noqa: E402

LENGTH, RADIUS = 1.0, 0.1
RINGS, SEGMENTS = 41, 32
JOINT_X = (0.0, 0.5, 1.0)
BLEND = (0.3, 0.7)
FPS, KEYS = 24, 25
TWIST_DEGREES, BEND_DEGREES = 180.0, 120.0


def middle_weight(x: np.ndarray) -> np.ndarray:
    """Weight of the middle joint along the axis: smoothstep across BLEND."""
    t = np.clip((x - BLEND[0]) / (BLEND[1] - BLEND[0]), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def ring_directions() -> np.ndarray:
    """(SEGMENTS, 2) (cos, sin) of each segment's angle."""
    angles = [2.0 * math.pi * s / SEGMENTS for s in range(SEGMENTS)]
    return np.array([[math.cos(a), math.sin(a)] for a in angles])


def cylinder() -> tuple[Mesh, np.ndarray]:
    """The mesh and each vertex's x along the axis (which sets its weights)."""
    direction = ring_directions()
    ring_x = np.arange(RINGS) / (RINGS - 1) * LENGTH
    side = np.zeros((RINGS, SEGMENTS, 3))
    side[..., 0] = ring_x[:, None]
    side[..., 1:] = RADIUS * direction
    side_normals = np.zeros_like(side)
    side_normals[..., 1:] = direction
    ring = np.arange(RINGS - 1)[:, None] * SEGMENTS
    s, s1 = np.arange(SEGMENTS)[None, :], (np.arange(SEGMENTS)[None, :] + 1) % SEGMENTS
    a, b, c, d = ring + s, ring + s1, ring + SEGMENTS + s, ring + SEGMENTS + s1
    faces = [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([c, b, d], -1).reshape(-1, 3)]
    vertices, normals = [side.reshape(-1, 3)], [side_normals.reshape(-1, 3)]
    start = RINGS * SEGMENTS
    for end, outward in ((0, -1.0), (RINGS - 1, 1.0)):  # caps: a center and a rim copy
        center, rim = start, start + 1 + np.arange(SEGMENTS)
        vertices += [[[ring_x[end], 0.0, 0.0]], side[end]]
        normals += [np.tile([outward, 0.0, 0.0], (SEGMENTS + 1, 1))]
        following = np.roll(rim, -1)
        fan = (rim, following) if outward > 0 else (following, rim)
        faces.append(np.stack([np.full(SEGMENTS, center), *fan], -1))
        start += SEGMENTS + 1
    vertices = np.concatenate([np.asarray(v, float).reshape(-1, 3) for v in vertices])
    mesh = Mesh(vertices, np.concatenate(faces).astype(np.int32), np.concatenate(normals))
    return mesh, vertices[:, 0]


def skeleton() -> tuple[Skeleton, np.ndarray]:
    """The chain and its inverse bind matrices (bind pose: identity rotations)."""
    offsets = np.diff(JOINT_X, prepend=0.0)
    translations = np.zeros((3, 3))
    translations[:, 0] = offsets
    rotations = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    inverse_bind = np.tile(np.eye(4), (3, 1, 1))
    inverse_bind[:, 0, 3] = -np.array(JOINT_X)
    return Skeleton(["base", "middle", "tip"], [-1, 0, 1], translations, rotations), inverse_bind


def turning_clip(name: str, axis: int, degrees: float, rest: Skeleton) -> Clip:
    """KEYS keys turning the middle joint about ``axis`` from 0 to ``degrees``."""
    rotations = np.tile(rest.rest_rotations, (KEYS, 1, 1))
    for f in range(KEYS):
        half = math.radians(degrees) * f / (KEYS - 1) / 2.0
        rotations[f, 1, axis], rotations[f, 1, 3] = math.sin(half), math.cos(half)
    translations = np.tile(rest.rest_translations, (KEYS, 1, 1))
    return Clip(name, np.arange(KEYS) / FPS, translations, rotations, None, float(FPS))


def build() -> Rig:
    mesh, x = cylinder()
    rest, inverse_bind = skeleton()
    middle = middle_weight(x)
    weights = np.stack([1.0 - middle, middle], axis=1)
    indices = np.tile(np.array([0, 1], np.int32), (len(x), 1))
    skin = Skin(indices, weights, np.arange(3, dtype=np.int32), inverse_bind)
    clips = [turning_clip("twist", 0, TWIST_DEGREES, rest), turning_clip("bend", 2, BEND_DEGREES, rest)]
    return Rig(rest, clips, mesh, skin, "twist", checked=True)  # written as built


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = Path(argv[0]) if argv else ROOT / "assets" / "twist"
    rig = build()
    save_rig(rig, folder, "twist")
    print(f"wrote {folder}: {rig.mesh.vertex_count} vertices, {len(rig.mesh.faces)} triangles, "
          f"{rig.skeleton.joint_count} joints, clips {', '.join(c.name for c in rig.animations)}",
          file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
