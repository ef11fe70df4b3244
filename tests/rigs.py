"""Rigs built in code for the tests and the benchmarks: the bundled cat, a dense two-joint
mesh for rendering (300k triangles) and a 1M-vertex skinned grid for loading."""

from __future__ import annotations

from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
CAT = ROOT / "assets" / "cat"


def cat():
    """The bundled cat (assets/cat), or None when it has not been built."""
    import skincli

    return skincli.load(str(CAT)) if CAT.exists() else None


def _two_joint_skeleton(height: float):
    """A root at the origin and a child half way up (y): the child bends the top half."""
    from skincli.model import Skeleton

    translations = np.array([[0.0, 0.0, 0.0], [0.0, height / 2, 0.0]])
    rotations = np.tile([0.0, 0.0, 0.0, 1.0], (2, 1))
    return Skeleton(["root", "bend"], [-1, 0], translations, rotations)


def _bend_clip(skeleton, keys: int = 49, fps: float = 24.0, degrees: float = 60.0):
    """The child joint bends about z from 0 to ``degrees`` and back over the clip."""
    from skincli.model import Clip

    angle = np.radians(degrees) * np.sin(np.linspace(0.0, np.pi, keys)) ** 2
    rotations = np.tile(skeleton.rest_rotations, (keys, 1, 1))
    rotations[:, 1] = np.stack([np.zeros(keys), np.zeros(keys), np.sin(angle / 2),
                                np.cos(angle / 2)], axis=1)
    translations = np.tile(skeleton.rest_translations, (keys, 1, 1))
    return Clip("bend", np.arange(keys) / fps, translations, rotations, fps=fps)


def _height_skin(heights: np.ndarray, joint_height: float, blend: float):
    """Two influences per vertex: the child's weight rises smoothly over ``blend``
    around ``joint_height``; inverse binds of joints at rest (no rotation)."""
    from skincli.model import Skin

    s = np.clip((heights - joint_height) / blend + 0.5, 0.0, 1.0)
    child = s * s * (3 - 2 * s)
    indices = np.tile(np.array([0, 1], np.int32), (len(heights), 1))
    weights = np.stack([1 - child, child], axis=1)
    inverse_bind = np.tile(np.eye(4), (2, 1, 1))
    inverse_bind[1, 1, 3] = -joint_height
    return Skin(indices, weights, np.array([0, 1], np.int32), inverse_bind)


def bending_ellipsoid(subdivisions: int = 7):
    """A closed ellipsoid (icosphere: 7 subdivisions = 327,680 triangles, 163,842
    vertices) 2 units tall standing on y = 0, rigged to 2 joints, bending in the middle
    over a 2 s clip of 49 keys at 24 fps."""
    import trimesh

    from skincli.model import Mesh
    from skincli.rig import Rig

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    vertices = np.asarray(sphere.vertices) * [0.35, 1.0, 0.35] + [0.0, 1.0, 0.0]
    mesh = Mesh(vertices, np.asarray(sphere.faces))
    skeleton = _two_joint_skeleton(2.0)
    skin = _height_skin(vertices[:, 1], 1.0, 0.4)
    return Rig(skeleton, [_bend_clip(skeleton)], mesh, skin, name=f"ellipsoid{subdivisions}")


def grid_faces(rows: int, cols: int) -> np.ndarray:
    """(2 (rows-1) (cols-1), 3) triangles of a rows x cols vertex grid (row-major)."""
    corner = (np.arange(rows - 1)[:, None] * cols + np.arange(cols - 1)[None]).ravel()
    quads = np.stack([corner, corner + 1, corner + cols + 1, corner + cols], axis=1)
    return np.concatenate([quads[:, [0, 3, 2]], quads[:, [0, 2, 1]]]).astype(np.int32)


def skinned_grid(rows: int = 1000, cols: int = 1000, joints: int = 24, influences: int = 4):
    """A rows x cols vertex sheet (1000 x 1000: 1M vertices, 2M triangles) over a chain
    of ``joints`` joints along x, each vertex weighted to its ``influences`` nearest
    joints, with a bending clip of 49 keys: a stand-in for a dense scanned character."""
    from skincli.model import Clip, Mesh, Skeleton, Skin
    from skincli.rig import Rig

    x, z = np.meshgrid(np.linspace(0.0, 2.0, cols), np.linspace(-0.5, 0.5, rows))
    vertices = np.stack([x.ravel(), 0.1 * np.sin(3 * z.ravel()), z.ravel()], axis=1)
    step = 2.0 / (joints - 1)
    translations = np.zeros((joints, 3))
    translations[1:, 0] = step
    skeleton = Skeleton([f"joint{j}" for j in range(joints)], np.arange(joints) - 1,
                        translations, np.tile([0.0, 0.0, 0.0, 1.0], (joints, 1)))
    distance = np.abs(vertices[:, :1] - np.arange(joints)[None] * step)  # (V, J)
    indices = np.argsort(distance, axis=1)[:, :influences].astype(np.int32)
    closeness = 1.0 / (np.take_along_axis(distance, indices, axis=1) + 0.25 * step)
    weights = closeness / closeness.sum(axis=1, keepdims=True)
    inverse_bind = np.tile(np.eye(4), (joints, 1, 1))
    inverse_bind[:, 0, 3] = -np.arange(joints) * step
    keys = 49
    angle = np.radians(10.0) * np.sin(np.linspace(0.0, 2 * np.pi, keys))
    rotations = np.zeros((keys, joints, 4))
    rotations[..., 3] = np.cos(angle / 2)[:, None]
    rotations[..., 2] = np.sin(angle / 2)[:, None]
    clip = Clip("wave", np.arange(keys) / 24.0, np.tile(translations, (keys, 1, 1)), rotations,
                fps=24.0)
    skin = Skin(indices, weights, np.arange(joints, dtype=np.int32), inverse_bind)
    return Rig(skeleton, [clip], Mesh(vertices, grid_faces(rows, cols)), skin, name="grid")
