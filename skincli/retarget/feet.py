"""Foot planting (``--plant-feet``): where the source's foot rests on the ground, the
target's foot stays put, on the ground.

A foot rests while the source's ankle is within REST_HEIGHT of its lowest over the clip and
moves slower than REST_SPEED (both in standing hip heights, per second for the speed), for
at least MIN_REST seconds. Over each rest the target's ankle is held where it is at the
middle of the rest, at the height that puts the lowest of its sole points (the heel under
the ankle, the ball under the toes, turned as the foot is turned) on the floor, the plane
through the origin: a heel that rises off a planted ball still rises. Eased in and out
over EASE seconds. Where a held ankle is out of the leg's reach the hips come down
as far as it needs (smoothed over EASE seconds): foot planting puts the feet before the
hips' height. Thigh and shin are turned by two-bone IK to reach the ankle's place, the knee
staying in the plane it bends in; the foot keeps its world rotation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import quat
from ..pose import forward_kinematics
from .solve import swing

REST_HEIGHT = 0.05
REST_SPEED = 0.3
MIN_REST = 0.08
EASE = 0.1


@dataclass(frozen=True)
class Leg:
    """A leg's target joints (thigh, shin, foot), each the child of the one before; the
    source's foot joint; soles (P, 3): points of the foot's sole at rest, in world space,
    each carried by the joint in carriers (P,) (the foot or the toes)."""

    thigh: int
    shin: int
    foot: int
    source_foot: int
    soles: np.ndarray
    carriers: np.ndarray


def resting(heights: np.ndarray, horizontal: np.ndarray, times: np.ndarray, size: float) -> np.ndarray:
    """(F,) True where a foot rests: ankle heights (F,), horizontal positions (F, 3), in a
    skeleton's units with ``size`` its standing hip height."""
    speed = np.zeros(len(times))
    if len(times) > 1:
        step = np.linalg.norm(np.diff(horizontal, axis=0), axis=1) / np.diff(times)
        speed[1:], speed[0] = step, step[0]
        speed[1:-1] = np.minimum(step[:-1], step[1:])
    low = heights <= heights.min() + REST_HEIGHT * size
    return _long_runs(low & (speed <= REST_SPEED * size), times, MIN_REST)


def _long_runs(mask: np.ndarray, times: np.ndarray, shortest: float) -> np.ndarray:
    kept = np.zeros_like(mask)
    for start, stop in runs(mask):
        if times[stop - 1] - times[start] >= shortest:
            kept[start:stop] = True
    return kept


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return list(zip(edges[::2], edges[1::2]))


def plant(skeleton, clip, legs: list[Leg], root: int, source_positions, up: np.ndarray, size: float):
    """Translations (F, J, 3) and rotations (F, J, 4) of ``clip`` (on ``skeleton``) with
    the feet planted where the source's rest and the ``root`` joint (the hips) lowered
    where they must be for a leg to reach. source_positions: (F, Js, 3) in the target's
    axes and units."""
    translations, rotations = clip.translations.copy(), clip.rotations.copy()
    pose = forward_kinematics(skeleton, translations, rotations)
    rest_pose = forward_kinematics(skeleton, skeleton.rest_translations, skeleton.rest_rotations)
    goals = []
    for leg in legs:
        ankle = pose.translations[:, leg.foot]
        source = source_positions[:, leg.source_foot]
        rest = resting(source @ up, source - np.outer(source @ up, up), clip.times, size)
        standing = _standing_height(pose, rest_pose, leg, up)
        goal, weight = _goal(ankle, rest, clip.times, up, standing)
        goals.append(ankle + weight[:, None] * (goal - ankle))
    drop = _smoothed(np.max([_drop(pose, leg, goal, up) for leg, goal in zip(legs, goals)], axis=0),
                     clip.times)
    parent = skeleton.parents[root]
    down = np.outer(drop, up)
    if parent >= 0:  # into the parent's frame (its scale left aside, as the solver's)
        down = quat.rotate(quat.conjugate(pose.rotations[:, parent]), down)
    translations[:, root] -= down
    pose = forward_kinematics(skeleton, translations, rotations)
    for leg, goal in zip(legs, goals):
        rotations[:, [leg.thigh, leg.shin, leg.foot]] = two_bone(pose, skeleton, leg, goal)
    return translations, rotations


def _standing_height(pose, rest_pose, leg: Leg, up) -> np.ndarray:
    """(F,) the ankle's height over the lowest of the sole's points, the foot and toes
    turned as the pose turns them: the height that puts that point on the floor."""
    carriers = leg.carriers
    turned = quat.multiply(pose.rotations[:, carriers], quat.conjugate(rest_pose.rotations[carriers]))
    offsets = leg.soles - rest_pose.translations[carriers]
    points = pose.translations[:, carriers] + quat.rotate(turned, offsets)
    return np.max((pose.translations[:, leg.foot, None] - points) @ up, axis=1)


def _drop(pose, leg: Leg, goal: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(F,) how far the hip must come down along up for the ankle to reach ``goal``."""
    t = pose.translations
    longest = 0.999 * (np.linalg.norm(t[:, leg.shin] - t[:, leg.thigh], axis=1)
                       + np.linalg.norm(t[:, leg.foot] - t[:, leg.shin], axis=1))
    reach = goal - t[:, leg.thigh]
    vertical = reach @ up
    across = np.sum(reach * reach, axis=1) - vertical**2
    # |reach + drop * up| = longest, with the hip lowered by drop (so reach gains drop * up)
    room = np.maximum(longest**2 - across, 0.0)
    needed = -vertical - np.sqrt(room)
    return np.maximum(needed, 0.0)


def _smoothed(drop: np.ndarray, times: np.ndarray) -> np.ndarray:
    """The largest drop within EASE seconds, then averaged over the same window: no
    jolt, and never much less than needed."""
    if len(times) < 2 or not drop.any():
        return drop
    half = max(1, int(round(EASE / np.median(np.diff(times)))))
    padded = np.pad(drop, half, mode="edge")
    window = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1)
    widest = window.max(axis=1)
    padded = np.pad(widest, half, mode="edge")
    return np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1).mean(axis=1)


def _goal(ankle, rest, times, up, standing):
    """Where the ankle is held (F, 3) and how much (F,) 0..1: over each rest at the middle
    frame's place and at the height ``standing`` (F,) that puts the foot on the floor;
    frames easing in and out take the nearest rest's place."""
    spans = runs(rest)
    weight = np.zeros(len(times))
    if not spans:
        return ankle.copy(), weight
    places = []
    for start, stop in spans:
        middle = (start + stop) // 2
        places.append(ankle[middle] - (ankle[middle] @ up) * up)
        weight = np.maximum(weight, _ease(times, times[start], times[stop - 1]))
    middles = np.array([(start + stop - 1) / 2 for start, stop in spans])
    nearest = np.argmin(np.abs(np.arange(len(times))[:, None] - middles[None]), axis=1)
    return np.array(places)[nearest] + np.outer(standing, up), weight


def _ease(times, start, stop) -> np.ndarray:
    """1 over [start, stop], falling smoothly to 0 EASE seconds either side."""
    outside = np.maximum(start - times, times - stop).clip(min=0.0) / EASE
    return np.where(outside < 1, 0.5 + 0.5 * np.cos(np.pi * np.minimum(outside, 1)), 0.0)


def two_bone(pose, skeleton, leg: Leg, goal: np.ndarray) -> np.ndarray:
    """(F, 3, 4) local rotations of thigh, shin and foot that put the ankle at ``goal``
    (F, 3), or as near as the leg reaches, the knee in its current bend plane."""
    t = pose.translations
    hip, knee, ankle = t[:, leg.thigh], t[:, leg.shin], t[:, leg.foot]
    a, b = (np.linalg.norm(knee - hip, axis=1), np.linalg.norm(ankle - knee, axis=1))
    reach = goal - hip
    d = np.clip(np.linalg.norm(reach, axis=1), np.abs(a - b) + 1e-9, a + b - 1e-9)
    u = reach / np.linalg.norm(reach, axis=1, keepdims=True)
    side = (knee - hip) - np.sum((knee - hip) * u, axis=1, keepdims=True) * u
    side /= np.maximum(np.linalg.norm(side, axis=1, keepdims=True), 1e-12)
    cos_hip = np.clip((a * a + d * d - b * b) / (2 * a * d), -1.0, 1.0)
    new_knee = hip + a[:, None] * (cos_hip[:, None] * u + np.sqrt(1 - cos_hip**2)[:, None] * side)
    new_ankle = hip + d[:, None] * u
    q = pose.rotations
    turn_thigh = swing(knee - hip, new_knee - hip)
    thigh = quat.multiply(turn_thigh, q[:, leg.thigh])
    turn_shin = swing(quat.rotate(turn_thigh, ankle - knee), new_ankle - new_knee)
    shin = quat.multiply(turn_shin, quat.multiply(turn_thigh, q[:, leg.shin]))
    parent = skeleton.parents[leg.thigh]
    above = q[:, parent] if parent >= 0 else quat.identity(len(q))
    local = [quat.multiply(quat.conjugate(above), thigh), quat.multiply(quat.conjugate(thigh), shin),
             quat.multiply(quat.conjugate(shin), q[:, leg.foot])]
    return quat.normalize(np.stack(local, axis=1))


def slide(positions: np.ndarray, rest: np.ndarray, up: np.ndarray) -> float:
    """Total horizontal travel of a foot (F, 3) between consecutive resting frames."""
    flat = positions - np.outer(positions @ up, up)
    both = rest[1:] & rest[:-1]
    return float(np.linalg.norm(np.diff(flat, axis=0), axis=1)[both].sum())
