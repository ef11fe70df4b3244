"""Sampling plus forward kinematics of all requested frames at once, in joint-frames/s:
``sample.sample_clip`` then ``pose.forward_kinematics`` (global matrices, translations
and rotations), with the compiled FK and with numpy only."""

from __future__ import annotations

import contextlib
import os

import numpy as np

from bench.report import Row
from bench.timing import measure

FRAMES = 1000
JOINT_COUNTS = (24, 200)
KEYS = 100  # key frames at 30 fps; the 1000 output times span them
TARGET_JOINT_FRAMES_PER_S = 5e6

# SMPL's 24-joint body tree (pelvis, legs, spine, neck, head, arms): 9 levels deep.
SMPL_PARENTS = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21]
CHAIN = 8  # joints beyond 24 come as chains of 8 (fingers, tails, face) on body joints


def skeleton_parents(joints: int, rng) -> np.ndarray:
    """The SMPL tree, then chains of CHAIN joints hung on random body joints (200
    joints: 17 levels deep)."""
    parents = list(SMPL_PARENTS[:joints])
    while len(parents) < joints:
        anchor = int(rng.integers(0, len(SMPL_PARENTS)))
        for _ in range(min(CHAIN, joints - len(parents))):
            parents.append(anchor)
            anchor = len(parents) - 1
    return np.array(parents)


def synthetic_clip(joints: int, rng):
    from skincli.model import Clip, Skeleton

    parents = skeleton_parents(joints, rng)
    q = rng.normal(size=(KEYS, joints, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    clip = Clip("bench", np.arange(KEYS) / 30.0, rng.normal(size=(KEYS, joints, 3)), q, fps=30.0)
    skeleton = Skeleton([f"j{i}" for i in range(joints)], parents, clip.translations[0],
                        clip.rotations[0])
    return skeleton, clip


def sample_and_pose(skeleton, clip, times):
    from skincli import pose, sample

    translations, rotations, scales = sample.sample_clip(clip, times)
    return pose.forward_kinematics(skeleton, translations, rotations, scales, times)


@contextlib.contextmanager
def numpy_only():
    """SKINCLI_NO_NUMBA=1 for the duration (skincli reads it on every call)."""
    previous = os.environ.get("SKINCLI_NO_NUMBA")
    os.environ["SKINCLI_NO_NUMBA"] = "1"
    try:
        yield
    finally:
        os.environ.pop("SKINCLI_NO_NUMBA")
        if previous is not None:
            os.environ["SKINCLI_NO_NUMBA"] = previous


def joint_rows(joints: int, runs: int, rng) -> list[Row]:
    from skincli import kernels

    skeleton, clip = synthetic_clip(joints, rng)
    times = np.linspace(clip.start, clip.start + clip.duration, FRAMES)
    work = FRAMES * joints
    label = f"{FRAMES} frames x {joints} joints ({len(skeleton.depth_levels)} levels)"
    fast = measure(lambda: sample_and_pose(skeleton, clip, times), runs, min_seconds=0.2)
    with numpy_only():
        plain = measure(lambda: sample_and_pose(skeleton, clip, times), runs, min_seconds=0.2)
    name = "sample+FK" + ("" if kernels.available() else " (numba absent: numpy)")
    return [Row("animation", f"{name} {label}", fast.rate(work), "joint-frames/s",
                plain.rate(work), "numpy only", TARGET_JOINT_FRAMES_PER_S,
                median_s=fast.median, best_s=fast.best, runs=fast.runs),
            Row("animation", f"sample+FK numpy only {label}", plain.rate(work),
                "joint-frames/s", note="fallback without numba", median_s=plain.median,
                best_s=plain.best, runs=plain.runs)]


def run(runs: int, quick: bool) -> list[Row]:
    rng = np.random.default_rng(6)
    return [row for joints in JOINT_COUNTS for row in joint_rows(joints, runs, rng)]
