"""A humanoid's axes, size and units, measured on its rest pose.

Axes: up runs from the feet to the head, left from the right thigh and arm to the left
ones, forward = left x up (for skincli's axes: +X left, +Y up, +Z forward). Each is
snapped to the nearest coordinate axis when it lies within SNAP_DEGREES of one, as the
axes of files are, so that skeletons with the same axes align exactly.

Size: the standing hip height, the hips above the soles with the legs straight: the
hips' height over the thigh roots, plus thigh and shin lengths, plus the ankles' height
over the soles (not the hips' height in the rest pose, which a rest pose with splayed
legs lowers). Scale = the target's standing hip height over the source's, which carries
the units too: a BVH in centimetres onto a glTF in metres gets about 0.01 times its leg
length ratio.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .names import SIDES

SNAP_DEGREES = 30.0
# The height a unit is guessed from: an adult's, soles to crown.
ASSUMED_HEIGHT_M = 1.7
# Named units and their size in metres; a guess within UNIT_TOLERANCE of one is named.
UNITS = {"m": 1.0, "dm": 0.1, "cm": 0.01, "mm": 0.001, "inch": 0.0254, "foot": 0.3048}
UNIT_TOLERANCE = 0.3


def body_axes(positions: np.ndarray, roles: dict[str, int]) -> np.ndarray | None:
    """(3, 3) whose columns are the skeleton's left, up and forward directions, or None
    without the roles to measure them. positions: (J, 3) rest positions."""
    top = roles.get("head", roles.get("neck"))
    feet = [roles[f"foot_{s}"] for s in SIDES if f"foot_{s}" in roles]
    pairs = [(roles[f"{r}_l"], roles[f"{r}_r"]) for r in ("thigh", "upper_arm")
             if f"{r}_l" in roles and f"{r}_r" in roles]
    if top is None or not pairs:
        return None
    bottom = positions[feet].mean(axis=0) if feet else positions[roles["hips"]]
    up = _snap(positions[top] - bottom)
    left = sum(positions[left] - positions[right] for left, right in pairs)
    left = _snap(left - (left @ up) * up)
    if abs(left @ up) > 1e-9:  # snapped onto the same axis: keep the measured direction
        left = left - (left @ up) * up
        left /= np.linalg.norm(left)
    return np.column_stack([left, up, np.cross(left, up)])


def _snap(vector: np.ndarray) -> np.ndarray:
    unit = vector / np.linalg.norm(vector)
    axis = np.zeros(3)
    k = int(np.argmax(np.abs(unit)))
    axis[k] = np.sign(unit[k])
    return axis if unit @ axis >= np.cos(np.radians(SNAP_DEGREES)) else unit


def alignment(source_axes: np.ndarray, target_axes: np.ndarray) -> np.ndarray:
    """(3, 3) rotation taking the source's left, up and forward onto the target's."""
    return target_axes @ source_axes.T


@dataclass(frozen=True)
class Proportions:
    """hip_height: the standing hip height; height: soles to the top of the head (or the
    highest joint); sole: the soles' height along up; in the skeleton's units."""

    hip_height: float
    height: float
    sole: float


def proportions(positions: np.ndarray, roles: dict[str, int], up: np.ndarray,
                descendants, extent: tuple[float, float] | None = None) -> Proportions:
    """The standing hip height (see the module text), averaged over both legs. extent:
    the lowest and highest point along up of a mesh, the soles and the crown; without it
    the soles are each foot's lowest joint and the top the highest joint.
    descendants(joint) -> the joints under it."""
    sole = None if extent is None else extent[0]
    heights, soles = [], []
    for side in SIDES:
        hips, thigh, shin, foot = (roles.get(r) for r in
                                   ("hips", f"thigh_{side}", f"shin_{side}", f"foot_{side}"))
        if None in (hips, thigh, shin, foot):
            continue
        foot_sole = sole if sole is not None else min(positions[descendants(foot)] @ up)
        ankle = positions[foot] @ up - foot_sole
        heights.append((positions[hips] - positions[thigh]) @ up
                       + np.linalg.norm(positions[shin] - positions[thigh])
                       + np.linalg.norm(positions[foot] - positions[shin]) + ankle)
        soles.append(positions[foot] @ up - ankle)
    if not heights:
        raise ValueError("no leg to measure")
    floor = float(np.mean(soles))
    top = float(np.max(positions @ up)) if extent is None else extent[1]
    return Proportions(float(np.mean(heights)), top - floor, floor)


def unit_guess(height: float, declared_meters: float | None = None) -> tuple[float, str]:
    """(metres per unit, its name) of a skeleton ``height`` units tall: the unit the file
    declares, else the one that makes it ASSUMED_HEIGHT_M tall, or the named unit within
    UNIT_TOLERANCE of that (CMU's BVH files come out about 7 cm, which is none)."""
    if declared_meters:
        meters = float(declared_meters)
    else:
        meters = ASSUMED_HEIGHT_M / height
    for name, size in UNITS.items():
        if abs(np.log(meters / size)) < np.log1p(UNIT_TOLERANCE):
            return (meters, name) if declared_meters else (size, f"{name} (guessed)")
    return meters, f"about {meters * 100:.2g} cm (guessed)"
