"""Independent reference computations for tests: plain 4x4 matrices, no skincli math;
and the GLB container, packed here rather than by skincli's writer."""

import struct
from pathlib import Path

import numpy as np


def pack_glb(json_text: bytes, blob: bytes | None = None) -> bytes:
    """A GLB file: the 12-byte header, the JSON chunk padded with spaces, and (unless
    ``blob`` is None) the BIN chunk padded with zeros."""
    json_text += b" " * (-len(json_text) % 4)
    body = struct.pack("<II", len(json_text), 0x4E4F534A) + json_text
    if blob is not None:
        blob = bytes(blob) + b"\0" * (-len(blob) % 4)
        body += struct.pack("<II", len(blob), 0x004E4942) + blob
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


def quat_to_matrix_reference(q):
    """Rotation matrix of a unit quaternion (x, y, z, w) via the axis-angle (Rodrigues)
    form, written independently of skincli.quat."""
    q = np.asarray(q, float) / np.linalg.norm(q)
    angle = 2 * np.arctan2(np.linalg.norm(q[:3]), q[3])
    if angle < 1e-12:
        return np.eye(3)
    axis = q[:3] / np.linalg.norm(q[:3])
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k


def trs_matrix(t, q, s=(1.0, 1.0, 1.0)):
    m = np.eye(4)
    m[:3, :3] = quat_to_matrix_reference(q) @ np.diag(s)
    m[:3, 3] = t
    return m


def random_parents(rng, joints):
    """A random tree with parents before children (joint 0 the root)."""
    return np.array([-1] + [int(rng.integers(0, j)) for j in range(1, joints)])


def random_unit_quaternions(rng, shape):
    q = rng.normal(size=tuple(shape) + (4,))
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def processes_with_env(tag: str) -> list[int]:
    """PIDs of live processes whose environment contains ``tag`` (workers a test started)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if tag.encode() in (entry / "environ").read_bytes():
                    found.append(int(entry.name))
            except OSError:
                pass
    return found


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle (radians, 0..pi) that takes a to b.

    atan2 of the relative rotation's vector and scalar parts stays accurate for tiny
    angles, where arccos of a dot product near 1 rounds to 0.
    """
    from skincli import quat

    relative = quat.multiply(quat.conjugate(quat.normalize(a)), quat.normalize(b))
    return 2.0 * np.arctan2(np.linalg.norm(relative[..., :3], axis=-1), np.abs(relative[..., 3]))


def plan_for(rig, times, size=(64, 48), mode="skin", animation=0, skinning="lbs",
             max_influences=None, interpolation=None, loop=False, skeleton=False, keep=True,
             **settings):
    """(poser, plan) of a render of ``rig`` at ``times`` with the command line's settings
    by name (size, camera, orbit, background, floor, backend, antialias; mode; the
    style's vertex_colors, lit, ...), the way ``skincli render`` builds them."""
    from skincli.frames import Poser, Posing
    from skincli.render import Look, Style, plan_render

    look_fields = {"camera", "azimuth", "elevation", "distance", "orbit", "background", "floor",
                   "backend", "antialias"}
    look = Look(size=tuple(size), **{k: v for k, v in settings.items() if k in look_fields})
    style = Style(skeleton=skeleton, **{k: v for k, v in settings.items() if k not in look_fields})
    posing = Posing(animation, interpolation, loop, skinning, max_influences, bind=mode == "bind",
                    mesh=mode != "skeleton")
    poser = Poser(rig, posing, len(np.atleast_1d(times)))
    return poser, plan_render(poser, np.asarray(times, float), look, style, keep=keep)


def run_quiet(capsys, *args):
    """``skincli -q ARGS`` in-process: (exit status, what it wrote to stderr)."""
    from skincli.cli import main

    status = main(["-q", *[str(a) for a in args]])
    return status, capsys.readouterr().err


def read_png(path) -> np.ndarray:
    """(H, W, 3) uint8 pixels of a PNG."""
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))
