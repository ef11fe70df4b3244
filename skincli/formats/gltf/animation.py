"""glTF animations -> skincli Clips, one per animation, on the union of its key times.

A Clip is dense: every joint holds a value at every key time. So each channel's
sampler is evaluated at the sorted union of all of the animation's input times, in a
way that makes sampling the Clip reproduce the file's curves exactly: LINEAR by lerp,
or slerp on the same geodesic; STEP by the held key; CUBICSPLINE because a cubic
restricted to a sub-interval is the Hermite of its end values and derivatives, so an
inserted key carries the curve's derivative as both tangents (:func:`_resample`).
Before its first key and after its last a channel holds its end value (zero tangents
there); unanimated channels hold the node's rest TRS. glTF's quaternions are (x, y, z, w)
like skincli's; CUBICSPLINE's interleaved (in-tangent, value, out-tangent) keys are split
here, tangents kept per second. ``Clip.fps`` is a nominal key rate, round(1 / median key
spacing) (at least 1; 30 for a one-key clip): it only defines "frame" units.

A ``weights`` channel animates its node's run of morph target slots (:mod:`.morphs`):
its sampler holds one value per target per key (CUBICSPLINE: per key the in-tangents of
every target, then the values, then the out-tangents), resampled at the union times like
any channel into ``Clip.morph_weights`` (F, M); targets the clip does not animate hold
their default weights. A clip without weights channels leaves ``morph_weights`` None.
Channels on nodes outside the default scene, and weights channels on nodes without
morph targets, are ignored, warned.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ... import quat, validate
from ...model import CUBICSPLINE, LINEAR, STEP, Clip, Skeleton
from ...sample import hermite, hermite_slope, key_interval
from .constants import INTERPOLATIONS, MAX_CLIP_VALUES, NORMALIZED_QUANTUM, PATHS
from .document import _Document
from .morphs import MorphSlots
from .scene import _SceneGraph, _unit_quaternions


class _Channel(NamedTuple):
    """One animated (joint, path) as the file keys it; tangents (in, out) (N, n) per
    second for CUBICSPLINE, else None. For path "weights", ``joint`` is the first morph
    target slot of the node and n its targets count."""

    joint: int
    path: str
    times: np.ndarray  # (N,) increasing
    values: np.ndarray  # (N, n)
    mode: int
    tangents: tuple[np.ndarray, np.ndarray] | None


def _clip(doc: _Document, scene: _SceneGraph, skeleton: Skeleton, index: int,
          slots: MorphSlots) -> Clip:
    """One glTF animation as a Clip on the union of its channels' key times."""
    place = f"animation {index}"
    animation = doc.entry("animations", index)
    channels = _channels(doc, animation, scene, slots, place)
    union = np.unique(np.concatenate([c.times for c in channels])) if channels else np.zeros(1)
    if len(union) * (skeleton.joint_count + slots.count) > MAX_CLIP_VALUES:
        raise doc.error("FILE_SIZE_LIMIT", f"{len(union)} key times x {skeleton.joint_count} "
                        f"nodes and {slots.count} morph targets is too large to be real", place)
    values = _rest_tracks(skeleton, len(union), any(c.path == "scale" for c in channels))
    interpolation = np.full((skeleton.joint_count, 3), LINEAR, np.uint8)
    tangents: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    morphs = _MorphTracks(slots, len(union)) if any(c.path == "weights" for c in channels) else None
    targets = set()
    for channel in channels:
        if (channel.joint, channel.path) in targets:
            doc.findings.warn("ANIMATION_DUPLICATE_TARGETS", f"{channel.path} of node "
                              f"{_node_of(scene, slots, channel)} is animated twice; the last "
                              "channel wins", place)
        targets.add((channel.joint, channel.path))
        if channel.path == "weights":
            morphs.write(channel, union)
        else:
            _write_track(channel, union, values, interpolation, tangents)
    name = animation.get("name")
    return Clip(name if isinstance(name, str) and name else f"animation{index}", union,
                values["translation"], values["rotation"], values.get("scale"),
                _nominal_fps(union), interpolation, tangents or None,
                *(morphs.clip_fields() if morphs is not None else ()))


def _node_of(scene: _SceneGraph, slots: MorphSlots, channel: _Channel) -> int:
    if channel.path == "weights":
        return next(n for n, (first, _) in slots.runs.items() if first == channel.joint)
    return scene.order[channel.joint]


class _MorphTracks:
    """A clip's morph weights (F, M) at the union times, each target's mode, and
    (in, out) tangents (F, M) for cubic ones; unanimated targets hold their defaults."""

    def __init__(self, slots: MorphSlots, frames: int):
        self.weights = np.repeat(np.array(slots.defaults, float)[None], frames, 0)
        self.modes = np.full(slots.count, LINEAR, np.uint8)
        self.tangents: tuple[np.ndarray, np.ndarray] | None = None

    def write(self, channel: _Channel, union: np.ndarray) -> None:
        run = slice(channel.joint, channel.joint + channel.values.shape[1])
        track, track_tangents = _resample(channel.times, channel.values, channel.mode, union,
                                          False, channel.tangents)
        self.weights[:, run] = track
        self.modes[run] = channel.mode
        if track_tangents is not None:
            if self.tangents is None:
                self.tangents = (np.zeros_like(self.weights), np.zeros_like(self.weights))
            self.tangents[0][:, run], self.tangents[1][:, run] = track_tangents

    def clip_fields(self) -> tuple:
        """Clip's morph_weights, morph_interpolation, morph_tangents."""
        return self.weights, self.modes, self.tangents


def _channels(doc: _Document, animation: dict, scene: _SceneGraph, slots: MorphSlots,
              place: str) -> list[_Channel]:
    """The animation's channels that skincli animates, in file order."""
    samplers = doc.field(animation, "samplers", "array", place)
    channels = []
    for c, channel in enumerate(doc.field(animation, "channels", "array", place)):
        found = _channel(doc, channel, samplers, scene, slots, f"{place} channel {c}")
        if found is not None:
            channels.append(found)
    return channels


def _write_track(channel: _Channel, union: np.ndarray, values: dict, interpolation: np.ndarray,
                 tangents: dict) -> None:
    """Store a channel resampled at ``union`` into the clip's arrays (values and
    tangents (F, J, n) per path, interpolation (J, 3))."""
    column, _ = PATHS[channel.path]
    track, track_tangents = _resample(channel.times, channel.values, channel.mode, union,
                                      channel.path == "rotation", channel.tangents)
    values[channel.path][:, channel.joint] = track
    interpolation[channel.joint, column] = channel.mode
    if track_tangents is not None:
        if channel.path not in tangents:
            tangents[channel.path] = (np.zeros_like(values[channel.path]),
                                      np.zeros_like(values[channel.path]))
        tangent_in, tangent_out = tangents[channel.path]
        tangent_in[:, channel.joint], tangent_out[:, channel.joint] = track_tangents


def _rest_tracks(skeleton: Skeleton, frames: int, scaled: bool) -> dict[str, np.ndarray]:
    """The rest pose repeated at every key: what unanimated channels hold."""
    tracks = {"translation": np.repeat(skeleton.rest_translations[None], frames, 0),
              "rotation": np.repeat(skeleton.rest_rotations[None], frames, 0)}
    if scaled or skeleton.rest_scales is not None:
        rest = (skeleton.rest_scales if skeleton.rest_scales is not None
                else np.ones((skeleton.joint_count, 3)))
        tracks["scale"] = np.repeat(rest[None], frames, 0)
    return tracks


def _nominal_fps(times: np.ndarray) -> float:
    """round(1 / median key spacing), within 1..1e9; 30 for a clip of one key."""
    if len(times) < 2:
        return 30.0
    spacing = float(np.median(np.diff(times)))
    return float(min(max(1, round(1.0 / max(spacing, 1e-9))), 10**9))


def _channel(doc: _Document, channel: dict, samplers: list, scene: _SceneGraph,
             slots: MorphSlots, place: str) -> _Channel | None:
    """One channel with its sampler's keys, or None for a channel skincli does not
    animate (a node outside the scene, weights of a node without morph targets)."""
    if not isinstance(channel, dict):
        raise doc.error("TYPE_MISMATCH", "channel must be an object", place)
    sampler_index = doc.field(channel, "sampler", "index", place)
    if sampler_index >= len(samplers) or not isinstance(samplers[sampler_index], dict):
        raise doc.error("UNRESOLVED_REFERENCE", f"sampler {sampler_index} does not exist in "
                        f"this animation ({len(samplers)} samplers)", place)
    target = doc.field(channel, "target", "object", place)
    path = doc.field(target, "path", "string", place)
    node = doc.reference(target, "node", "nodes", place, None)
    if path not in PATHS and path != "weights":
        raise doc.error("VALUE_NOT_IN_LIST", f"unknown target path {path!r} (translation, "
                        "rotation, scale or weights)", place)
    if node is None or node not in scene.joint_of:
        if node is not None:
            doc.findings.warn("ANIMATION_CHANNEL_TARGET_NODE_OUTSIDE_SCENE",
                              f"node {node} is not in the default scene; ignored", place)
        return None
    if path == "weights" and node not in slots.runs:
        doc.findings.warn("ANIMATION_CHANNEL_TARGET_NODE_WEIGHTS_NO_MORPHS", f"node {node} has "
                          "no morph targets to weigh; the channel is ignored", place)
        return None
    sampler_place = place.rsplit(" channel", 1)[0] + f" sampler {sampler_index}"
    width = slots.runs[node][1] if path == "weights" else PATHS[path][1]
    times, values, mode, tangents = _sampler(doc, samplers[sampler_index], path, width,
                                             sampler_place)
    first = slots.runs[node][0] if path == "weights" else scene.joint_of[node]
    return _Channel(first, path, times, values, mode, tangents)


def _sampler(doc: _Document, sampler: dict, path: str, width: int, place: str):
    """-> (times (N,), values (N, width), mode, (in, out) tangents (N, width) or None).
    Weights are SCALAR, ``width`` (the targets count) of them per key."""
    name = doc.field(sampler, "interpolation", "string", place, "LINEAR")
    if name not in INTERPOLATIONS:
        raise doc.error("ANIMATION_SAMPLER_INVALID_INTERPOLATION", f"unknown interpolation "
                        f"{name!r} (LINEAR, STEP or CUBICSPLINE)", place)
    mode = INTERPOLATIONS[name]
    input_index = doc.reference(sampler, "input", "accessors", place)
    output_index = doc.reference(sampler, "output", "accessors", place)
    times = _input_times(doc, input_index, place)
    kind = "SCALAR" if path == "weights" else f"VEC{width}"
    values = doc.accessor(output_index, path, (kind,), f"{place} output ({path})")
    per_key = (3 if mode == CUBICSPLINE else 1) * (width if path == "weights" else 1)
    if len(values) != per_key * len(times):
        raise doc.error("ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT", f"output accessor "
                        f"{output_index} has {len(values)} elements for {len(times)} key times "
                        f"({name} needs {per_key} per key)", place)
    values = values.reshape(-1, width)  # weights: the key's targets side by side
    tangents = None
    if mode == CUBICSPLINE:
        # Each key stores (in-tangent, value, out-tangent), tangents per second.
        tangents = (values[0::3], values[2::3])
        values = values[1::3]
    if path == "rotation" and mode != CUBICSPLINE:
        values = _unit_quaternions(doc, values, f"accessor {output_index}", "ACCESSOR_NON_UNIT",
                                   _rotation_tolerance(doc, output_index))
    elif path == "rotation":  # raw spline values: normalized after sampling, never zero
        validate.unit_quaternions(values, str(doc.path), None, f"accessor {output_index}",
                                  what="key")
    return times, values, mode, tangents


def _input_times(doc: _Document, index: int, place: str) -> np.ndarray:
    """A sampler's key times: finite and increasing; times before 0 are valid data for
    skincli (the clip starts at its first key) but not glTF: a warning."""
    where = f"accessor {index}"
    times = validate.increasing_times(doc.accessor(index, "input", ("SCALAR",), f"{place} input")[:, 0],
                                      str(doc.path), where)
    if times[0] < 0:
        doc.findings.warn("ACCESSOR_ANIMATION_INPUT_NEGATIVE", f"key time 0 is {times[0]:g} s; "
                          "glTF key times are not negative (the clip starts there anyway)", where)
    return times


def _rotation_tolerance(doc: _Document, accessor: int) -> float:
    """How far from unit length a stored rotation may be: quantized ones carry the
    rounding of their type."""
    component = doc.entry("accessors", accessor).get("componentType")
    return max(1e-3, 2.0 * NORMALIZED_QUANTUM.get(component, 0.0))


def _resample(times, values, mode, union, is_rotation, tangents):
    """A channel's curve evaluated at the union key times ``union`` (F,): -> values
    (F, n) and, for CUBICSPLINE, (in, out) tangents (F, n) that make the Hermite
    segments between union keys the exact restriction of the original cubic. Times
    outside the channel's keys hold its first or last value (zero tangents there)."""
    last = len(times) - 1
    held = np.clip(np.searchsorted(times, union, side="right") - 1, 0, last)
    if mode == STEP or last == 0:
        constant = np.zeros_like(values[held]) if mode == CUBICSPLINE else None
        return values[held], None if constant is None else (constant, constant)
    index, u = key_interval(times, np.clip(union, times[0], times[-1]))
    a, b = values[index], values[index + 1]
    if mode == LINEAR:
        if is_rotation:
            return quat.slerp(a, b, u), None
        return a + (b - a) * u[:, None], None
    span = (times[index + 1] - times[index])[:, None]
    m0, m1 = tangents[1][index], tangents[0][index + 1]  # per second
    uu = u[:, None]
    curve = hermite(a, m0, b, m1, uu, span)
    slope = hermite_slope(a, m0, b, m1, uu, span)
    return curve, _union_key_tangents(times, union, held, tangents, slope)


def _union_key_tangents(times, union, held, tangents, slope):
    """(in, out) tangents (F, n) at the union keys of a cubic channel with keys at
    ``times``: the curve's ``slope`` at an inserted key; the file's own tangents on one of
    its keys (in and out may differ there); zero where the value is held before the
    first key or after the last."""
    on_key = times[held] == union
    slope_in = np.where(on_key[:, None], tangents[0][held], slope)
    slope_out = np.where(on_key[:, None], tangents[1][held], slope)
    outside = ((union < times[0]) | (union > times[-1]))[:, None]
    slope_in = np.where(outside | (union == times[0])[:, None] & (union[0] < times[0]), 0.0,
                        slope_in)
    slope_out = np.where(outside | (union == times[-1])[:, None] & (union[-1] > times[-1]),
                         0.0, slope_out)
    return slope_in, slope_out


def _unique_clip_names(clips: list[Clip]) -> None:
    """A clip name met again gets ".<i>" (its animation index) so lookups stay unambiguous."""
    seen = set()
    for i, clip in enumerate(clips):
        if clip.name in seen:
            clip.name = f"{clip.name}.{i}"
        seen.add(clip.name)
