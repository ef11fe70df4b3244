"""FBX animation stacks -> skincli Clips that reproduce ufbx's evaluation of the curves.

FBX animates Euler angles (and translations, scales) with cubic curves; Mixamo's have
auto tangents, so between keys the motion is not a slerp of the keys (Blender's FBX
importer keeps only the keys, and is up to 4.5e-3 of the bounding-box diagonal away
from the curves on Flair.fbx). A Clip's keys are interpolated by slerp (LINEAR), so the
reader stores ufbx's own evaluation of each animated node's local transform (pre/post
rotation, pivots, rotation order and inherit type resolved by ufbx) at every key of its
curves and at ``SAMPLES_PER_INTERVAL - 1`` evenly spaced times inside each key interval
(extract.py). Slerp between samples h apart deviates from the curve by O(h^2): on
Flair.fbx, over 400 random times, the skinned vertices' largest error against ufbx is
5.8e-3 of the diagonal with the keys alone, 8.4e-4 with 4 samples per interval, 2.4e-4
with 8, 6.0e-5 with 16 (the value used) and 1.6e-5 with 32; on keys it is exact.

All nodes' samples are merged onto one time axis (the Clip's), each node's track
resampled there by slerp / lerp, which leaves its interpolated path unchanged.
``Clip.fps`` stays the file's frame rate, so frame k is still the file's frame k.

A stack with so many key intervals that its evaluation would pass MAX_EVALUATIONS gets
fewer samples per interval (down to the keys alone), with a warning.
"""

from __future__ import annotations

import numpy as np

from ... import quat
from ...errors import Findings, SkincliError
from ...model import Clip, Skeleton
from ...sample import key_interval
from .extract import MeshRecord, StackRecord, Track

SAMPLES_PER_INTERVAL = 16
MAX_EVALUATIONS = 2**21  # curve evaluations of one stack (about 5 us each)
MAX_CLIP_VALUES = 2**25  # key times x joints; refused beyond: too large to be real
_SAME_TIME = 1e-6  # seconds: samples closer than this are one time


def samples_per_interval(intervals: int) -> int:
    """SAMPLES_PER_INTERVAL, or fewer for a stack with so many key intervals that its
    evaluation would pass MAX_EVALUATIONS (at least 1: the keys alone)."""
    affordable = MAX_EVALUATIONS // max(intervals, 1)
    return int(max(1, min(SAMPLES_PER_INTERVAL, affordable)))


def build_clip(stack: StackRecord, skeleton: Skeleton, joint_of: dict[int, int], fps: float,
               morphs: list, file: str, findings: Findings) -> Clip:
    """One keyed stack as a Clip on the union of its nodes' sample times."""
    times = _union_times(stack)
    place = f"animation stack {stack.name!r}"
    if stack.samples_per_interval < SAMPLES_PER_INTERVAL:
        findings.warn("FBX_CURVES_SAMPLED_SPARSELY", f"long stack: curves evaluated "
                      f"{stack.samples_per_interval} times per key interval, not "
                      f"{SAMPLES_PER_INTERVAL}, so the motion between keys is approximated "
                      "more coarsely", place)
    if len(times) * skeleton.joint_count > MAX_CLIP_VALUES:
        raise SkincliError(f"{len(times)} key times x {skeleton.joint_count} nodes is too "
                           "large to be real", file, place, "FILE_SIZE_LIMIT")
    frames = len(times)
    translations = np.repeat(skeleton.rest_translations[None], frames, 0)
    rotations = np.repeat(skeleton.rest_rotations[None], frames, 0)
    scales = np.repeat(_rest_scales(skeleton)[None], frames, 0)
    for tracks, values, rotation in ((stack.translation, translations, False),
                                     (stack.rotation, rotations, True),
                                     (stack.scale, scales, False)):
        for node, track in tracks.items():
            if node in joint_of:
                _check_finite(track, file, place, skeleton.names[joint_of[node]])
                values[:, joint_of[node]] = _resample(track, times, rotation)
    weights = _morph_weights(stack, morphs, times)
    return Clip(stack.name, times, translations, rotations,
                None if np.allclose(scales, 1.0, rtol=0, atol=1e-12) else scales, fps,
                morph_weights=weights)


def _union_times(stack: StackRecord) -> np.ndarray:
    """Every track's sample times and the stack's own begin and end, merged."""
    parts = [t.times for group in (stack.translation, stack.rotation, stack.scale,
                                   stack.morph_weights) for t in group.values()]
    parts.append(np.array([stack.begin, stack.end], float))
    times = np.unique(np.concatenate(parts))
    times = times[np.isfinite(times)]
    # Samples closer than float32 can tell apart (glTF's key times) are one time.
    gap = np.maximum(_SAME_TIME, 8 * np.finfo(np.float32).eps * np.abs(times[1:]))
    keep = np.concatenate([[True], np.diff(times) > gap])
    return times[keep]


def _rest_scales(skeleton: Skeleton) -> np.ndarray:
    if skeleton.rest_scales is None:
        return np.ones((skeleton.joint_count, 3))
    return skeleton.rest_scales


def _check_finite(track: Track, file: str, place: str, node: str) -> None:
    bad = ~np.isfinite(track.values).all(axis=1) | ~np.isfinite(track.times)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise SkincliError(f"a curve of node {node!r} evaluates to NaN or infinity at "
                           f"{track.times[k]:g} s", file, f"{place} node {node!r}",
                           "FBX_CURVE_NON_FINITE")


def _resample(track: Track, times: np.ndarray, rotation: bool) -> np.ndarray:
    """A track's values at ``times``: slerp (rotations) or lerp between its samples,
    holding the first / last sample outside them."""
    if len(track.times) == 1:
        return np.repeat(track.values, len(times), 0)
    clamped = np.clip(times, track.times[0], track.times[-1])
    at = np.minimum(np.searchsorted(track.times, clamped), len(track.times) - 1)
    result = track.values[at]
    between = track.times[at] != clamped  # the track's own samples are copied exactly
    if between.any():
        index, u = key_interval(track.times, clamped[between])
        a, b = track.values[index], track.values[index + 1]
        result[between] = quat.slerp(a, b, u) if rotation else a + (b - a) * u[:, None]
    return result


def _morph_weights(stack: StackRecord, morphs: list, times: np.ndarray):
    """(F, M) weights of the rig's morph targets (``morphs``: (element id, default)
    per target), or None when the stack animates none of them."""
    if not any(element in stack.morph_weights for element, _ in morphs):
        return None
    weights = np.array([default for _, default in morphs], float)[None].repeat(len(times), 0)
    for m, (element, _) in enumerate(morphs):
        track = stack.morph_weights.get(element)
        if track is not None:
            weights[:, m] = _resample(track, times, False)[:, 0]
    return weights


def morph_channels(meshes: list[MeshRecord]) -> list[tuple[int, float]]:
    """(blend channel element id, default weight) of every morph target, in the order
    the rig's MorphTargets holds them."""
    return [(m.element_id, m.default) for mesh in meshes for m in mesh.morphs]
