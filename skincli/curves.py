"""The curves of a clip's channels over time, as arrays: what ``skincli plot`` draws
(``plot.py``), computed here without matplotlib so they can be checked as numbers.

    rows = clip_curves(rig, clip, [joint], interpolations=("step", "linear"))
    rows[0][0].series[0]   # Series "angle": key times and values, and a curve per interpolation

Per joint: the angle of its local rotation away from its rest rotation (degrees), and
on request that relative rotation's Euler angles (X, then Y, then Z about the turned
axes: ``quat.from_euler``'s "XYZ") or the local rotation's quaternion components; when
the clip moves the joint's translation, its components. Keys are the clip's own values
at its key times; each curve is ``sample.sample_clip`` at SAMPLES_PER_INTERVAL times in
every key interval and on every key, under an interpolation forced on the clip ("step",
"linear": slerp for rotations) or None (each channel's own mode), so a curve passes
through the keys and shows what a render samples between them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import quat
from .model import CUBICSPLINE, INTERPOLATION_NAMES, LINEAR, ROTATION, STEP, TRANSLATION
from .sample import sample_clip

SAMPLES_PER_INTERVAL = 24
# What the curve of a channel under each mode is called on a rotation and a position.
MODE_LABELS = {LINEAR: ("slerp", "linear"), STEP: ("step", "step"), CUBICSPLINE: ("cubic", "cubic")}


@dataclass
class Series:
    """One quantity: its ``name``, ``unit``, values at the keys, and per interpolation
    label the sampled curve (times, values); ``steps``: the labels of curves that hold
    each key until the next (drawn as stairs)."""

    name: str
    unit: str
    key_times: np.ndarray
    key_values: np.ndarray
    curves: dict[str, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    steps: set[str] = field(default_factory=set)


@dataclass
class Panel:
    """The series of one joint drawn on one pair of axes; ``kind``: "rotation",
    "euler", "quaternion" or "translation"."""

    joint: str
    kind: str
    title: str
    series: list[Series]


def clip_curves(rig, clip, joints, interpolations=(None,), components=(),
                span: tuple[float, float] | None = None) -> list[list[Panel]]:
    """Per joint (names or indices), its panels: "rotation from rest", then
    "Euler XYZ" and "quaternion" when ``components`` name them, then "translation"
    when the clip moves it. span: (start, stop) seconds shown (None: the whole clip)."""
    start, stop = span or (clip.start, clip.start + clip.duration)
    keys = np.flatnonzero((clip.times >= start - 1e-9) & (clip.times <= stop + 1e-9))
    times = sample_times(clip.times, start, stop)
    sampled = {i: sample_clip(clip, times, i)[:2] for i in interpolations}
    rows = []
    for joint in joints:
        j = rig.skeleton.index(joint, rig.source)
        rest = rig.skeleton.rest_rotations[j]
        labels = {i: _labels(clip, j, i) for i in interpolations}
        rotations = {labels[i][0]: r[:, j] for i, (_, r) in sampled.items()}
        key_rotations = quat.normalize(clip.rotations[keys, j])
        panels = [Panel(rig.skeleton.names[j], "rotation", "rotation from rest",
                        [_angle_series(clip.times[keys], key_rotations, times, rotations, rest)])]
        if "euler" in components:
            panels.append(Panel(rig.skeleton.names[j], "euler", "Euler XYZ from rest",
                                _euler_series(clip.times[keys], key_rotations, times, rotations, rest)))
        if "quaternion" in components:
            panels.append(Panel(rig.skeleton.names[j], "quaternion", "quaternion",
                                _quaternion_series(clip.times[keys], key_rotations, times, rotations)))
        if np.ptp(clip.translations[:, j], axis=0).max() > 1e-9:
            moved = {labels[i][1]: t[:, j] for i, (t, _) in sampled.items()}
            panels.append(Panel(rig.skeleton.names[j], "translation", "translation",
                                _component_series("xyz", "units", clip.times[keys],
                                                  clip.translations[keys, j], times, moved)))
        for panel in panels:
            for series in panel.series:
                series.steps = {label for label in series.curves if label == "step"}
        rows.append(panels)
    return rows


def sample_times(key_times: np.ndarray, start: float, stop: float,
                 per_interval: int = SAMPLES_PER_INTERVAL) -> np.ndarray:
    """Sorted times from ``start`` to ``stop``: every key between them and
    ``per_interval`` even steps across each key interval."""
    pieces = [np.array([start, stop])]
    for a, b in zip(key_times[:-1], key_times[1:]):
        if b >= start and a <= stop:
            pieces.append(a + (b - a) * np.arange(per_interval) / per_interval)
    pieces.append(key_times)
    times = np.unique(np.concatenate(pieces))
    return times[(times >= start) & (times <= stop)]


def _labels(clip, joint: int, interpolation) -> tuple[str, str]:
    """(rotation label, translation label) of a joint's curves under ``interpolation``."""
    if interpolation is not None:
        mode = INTERPOLATION_NAMES[interpolation]
        return MODE_LABELS[mode]
    rotation, translation = (int(clip.interpolation[joint, c]) for c in (ROTATION, TRANSLATION))
    return MODE_LABELS[rotation][0], MODE_LABELS[translation][1]


def relative_to_rest(rotations: np.ndarray, rest: np.ndarray) -> np.ndarray:
    """q_rest^-1 q for local rotations (..., 4): the turn away from the rest pose."""
    return quat.multiply(quat.conjugate(np.broadcast_to(rest, rotations.shape)), rotations)


def rotation_angle(rotations: np.ndarray) -> np.ndarray:
    """Degrees (...,) in [0, 180] that unit quaternions (..., 4) turn by."""
    vector = np.linalg.norm(rotations[..., :3], axis=-1)
    return np.degrees(2.0 * np.arctan2(vector, np.abs(rotations[..., 3])))


def _angle_series(key_times, key_rotations, times, rotations, rest) -> Series:
    keys = rotation_angle(relative_to_rest(key_rotations, rest))
    curves = {label: (times, rotation_angle(relative_to_rest(r, rest))) for label, r in rotations.items()}
    return Series("angle", "degrees", key_times, keys, curves)


def euler_xyz(rotations: np.ndarray) -> np.ndarray:
    """(..., 3) degrees (x, y, z) with q = q_X(x) q_Y(y) q_Z(z) (``quat.from_euler``'s
    "XYZ"): from the matrix Rx Ry Rz, whose row 0 column 2 is sin y."""
    m = quat.to_matrix(rotations)
    y = np.arcsin(np.clip(m[..., 0, 2], -1.0, 1.0))
    x = np.arctan2(-m[..., 1, 2], m[..., 2, 2])
    z = np.arctan2(-m[..., 0, 1], m[..., 0, 0])
    return np.degrees(np.stack([x, y, z], axis=-1))


def _euler_series(key_times, key_rotations, times, rotations, rest) -> list[Series]:
    curves = {label: np.degrees(np.unwrap(np.radians(euler_xyz(relative_to_rest(r, rest))), axis=0))
              for label, r in rotations.items()}
    keys = euler_xyz(relative_to_rest(key_rotations, rest))
    first = next(iter(curves.values()))
    # A key's angles are the curve's at its time up to whole turns: take the same turn.
    at_keys = first[np.searchsorted(times, key_times)]
    keys = keys + 360.0 * np.round((at_keys - keys) / 360.0)
    return [Series(axis, "degrees", key_times, keys[:, i],
                   {label: (times, values[:, i]) for label, values in curves.items()})
            for i, axis in enumerate("xyz")]


def _quaternion_series(key_times, key_rotations, times, rotations) -> list[Series]:
    curves = {label: continuous(r) for label, r in rotations.items()}
    first = next(iter(curves.values()))
    at_keys = first[np.searchsorted(times, key_times)]
    # q and -q are one rotation: each key in the curve's hemisphere at its time.
    keys = key_rotations * np.where(np.sum(key_rotations * at_keys, axis=-1) < 0, -1.0, 1.0)[:, None]
    return _component_series("xyzw", "component", key_times, keys, times, curves)


def continuous(rotations: np.ndarray) -> np.ndarray:
    """Quaternions (T, 4) with signs flipped so each is in the previous one's hemisphere."""
    result = np.array(rotations, dtype=np.float64)
    for i in range(1, len(result)):
        if np.dot(result[i], result[i - 1]) < 0:
            result[i] = -result[i]
    return result


def _component_series(axes: str, unit: str, key_times, keys, times, curves) -> list[Series]:
    return [Series(axis, unit, key_times, keys[:, i],
                   {label: (times, values[:, i]) for label, values in curves.items()})
            for i, axis in enumerate(axes)]
