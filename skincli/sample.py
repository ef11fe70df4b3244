"""Sampling: a clip's keys at any times -> local joint transforms.

Vectorized over all requested times and joints at once. Edge cases, named where they
are handled: a time before the first key holds the first key and one after the last
holds the last (clamp), or wraps into the clip (loop); a time exactly on a key returns
that key; a clip of one key is constant.
"""

from __future__ import annotations

import numpy as np

from . import libm, quat
from .model import (CUBICSPLINE, INTERPOLATION_NAMES, LINEAR, ROTATION, SCALE, STEP, TRANSLATION,
                    Clip)


def wrap_times(times: np.ndarray, start: float, duration: float, loop: bool) -> np.ndarray:
    """Map requested times into [start, start + duration]: modulo when looping,
    clamped otherwise."""
    times = np.asarray(times, dtype=np.float64)
    if loop and duration > 0:
        return start + np.mod(times - start, duration)
    return np.clip(times, start, start + duration)


def key_interval(key_times: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each time, the key index i with key_times[i] <= t <= key_times[i + 1] and the
    local time u in [0, 1] within that interval. Times must already be clamped.

    side="right" makes a time exactly on key k start interval k (u = 0), except on the
    last key, which ends the last interval (u = 1).
    """
    last = len(key_times) - 1
    if last == 0:
        return np.zeros(np.shape(times), np.intp), np.zeros(np.shape(times))
    index = np.clip(np.searchsorted(key_times, times, side="right") - 1, 0, last - 1)
    span = key_times[index + 1] - key_times[index]
    u = np.clip((times - key_times[index]) / span, 0.0, 1.0)
    return index, u


def hermite(p0, m0, p1, m1, u, span):
    """The cubic Hermite curve from p0 to p1 at local time u in [0, 1] of an interval of
    ``span`` seconds. Tangents m0 (leaving p0) and m1 (arriving at p1) are per second, as
    glTF's CUBICSPLINE stores them, hence the span factor ("tangents scaled by the key
    interval"). Arrays broadcast: e.g. p, m (T, J, n) with u, span (T, 1, 1)."""
    u2, u3 = u * u, u * u * u
    return ((2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * span * m0
            + (-2 * u3 + 3 * u2) * p1 + (u3 - u2) * span * m1)


def hermite_slope(p0, m0, p1, m1, u, span):
    """The derivative per second of :func:`hermite` (same arguments): d/dt = d/du / span.
    At u = 0 it is m0 and at u = 1 it is m1, up to rounding."""
    u2 = u * u
    # The tangents are scaled before the basis multiplies them (span * m), the order the
    # glTF reader's resampled tangents were first computed in, so they keep their bits.
    return ((6 * u2 - 6 * u) * p0 + (3 * u2 - 4 * u + 1) * (span * m0)
            + (-6 * u2 + 6 * u) * p1 + (3 * u2 - 2 * u) * (span * m1)) / span


def _dot4(a, b):
    """Σ a_i b_i over the last axis of 4, summed in a fixed order: the same bits on
    every CPU (a SIMD dot product sums in an order that depends on the vector width)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2] + a[..., 3] * b[..., 3]


def _slerp_keys(a, b, u):
    """quat.slerp(a, b, u) for keys a, b (T, J, 4) and one u (T,) per time: the same
    formula with fewer passes over (T, J, 4) arrays. The hemisphere flip goes into b's
    weight instead of negating b, and sin(theta) is sqrt(1 - dot^2). On a key (u = 0
    or 1) the weights are exactly 1 and 0, so a sampled key is the key itself."""
    dot = _dot4(a, b)
    flip = dot < 0
    dot = np.minimum(np.abs(dot), 1.0)
    theta = libm.acos(dot)  # the C library's, not numpy's SIMD one: see libm.py
    sin_theta = np.sqrt((1.0 - dot) * (1.0 + dot))
    small = sin_theta < quat._SLERP_LINEAR_THRESHOLD
    sin_theta = np.maximum(sin_theta, quat._SLERP_LINEAR_THRESHOLD)  # small ones: see below
    uu = u[:, None]
    wa = libm.sin((1.0 - uu) * theta)
    wa /= sin_theta
    wb = libm.sin(uu * theta)
    wb /= sin_theta
    if small.any():  # nearly equal keys (a joint at rest): lerp, exact to second order
        np.copyto(wa, np.broadcast_to(1.0 - uu, wa.shape), where=small)
        np.copyto(wb, np.broadcast_to(uu, wb.shape), where=small)
    on_key = (u == 0.0) | (u == 1.0)
    if on_key.any():
        wa[on_key] = 1.0 - u[on_key, None]
        wb[on_key] = u[on_key, None]
    np.negative(wb, out=wb, where=flip)
    # Weights repeated to (T, J, 4) make the products contiguous, same-shape ufunc calls
    # (twice as fast as broadcasting over an axis of 4).
    result = np.repeat(wa, 4).reshape(a.shape)
    result *= a
    other = np.repeat(wb, 4).reshape(b.shape)
    other *= b
    result += other
    # Keys are unit already: only blends are renormalized.
    blend = result if not on_key.any() else result[~on_key]
    blend /= np.repeat(np.sqrt(_dot4(blend, blend)), 4).reshape(blend.shape)
    if on_key.any():
        result[~on_key] = blend
    return result


def _sample_channel(values, modes, index, u, span, tangents, is_rotation):
    """values (F, J, n) at the intervals (T,) -> (T, J, n), mixing modes per joint."""
    last = len(values) - 1
    a, b = values[index], values[np.minimum(index + 1, last)]
    uu = u[:, None]
    if is_rotation:
        result = _slerp_keys(a, b, u)
    else:
        result = b - a  # a + (b - a) u, in place
        result *= uu[..., None]
        result += a
    step = modes == STEP
    if step.any():
        held = np.where((u >= 1.0)[:, None, None], b, a)
        result[:, step] = held[:, step]
    cubic = modes == CUBICSPLINE
    if cubic.any() and tangents is not None:
        tangent_in, tangent_out = tangents
        m0, m1 = tangent_out[index], tangent_in[np.minimum(index + 1, last)]
        curve = hermite(a, m0, b, m1, uu[..., None], span[:, None, None])
        if is_rotation:
            curve = quat.normalize(curve)
        result[:, cubic] = curve[:, cubic]
    return result


def clip_intervals(clip: Clip, times, loop: bool):
    """For each time (scalar or (T,), as (T,)): the key before it, the fraction u of the
    way to the next key and that interval's length in seconds (0 at the last key)."""
    wrapped = wrap_times(np.atleast_1d(times), clip.start, clip.duration, loop)
    index, u = key_interval(clip.times, wrapped)
    span = clip.times[np.minimum(index + 1, clip.frame_count - 1)] - clip.times[index]
    return index, u, span


def sample_clip(clip: Clip, times, interpolation: str | None = None, loop: bool = False):
    """Local joint transforms of ``clip`` at ``times`` seconds.

    times: scalar or (T,). interpolation: None keeps each channel's own mode; "linear"
    or "step" forces one mode on every channel. Returns translations (..., J, 3),
    rotations (..., J, 4) unit, scales (..., J, 3) or None, with the shape of ``times``
    in front.
    """
    scalar = np.ndim(times) == 0
    index, u, span = clip_intervals(clip, times, loop)
    modes = clip.interpolation
    if interpolation is not None:
        forced = INTERPOLATION_NAMES[interpolation]
        if forced not in (LINEAR, STEP):
            raise ValueError("interpolation override must be 'linear' or 'step'")
        modes = np.full_like(modes, forced)
    tangents = clip.tangents or {}
    translations = _sample_channel(clip.translations, modes[:, TRANSLATION], index, u, span,
                                   tangents.get("translation"), False)
    rotations = _sample_channel(clip.rotations, modes[:, ROTATION], index, u, span,
                                tangents.get("rotation"), True)
    scales = None
    if clip.scales is not None:
        scales = _sample_channel(clip.scales, modes[:, SCALE], index, u, span,
                                 tangents.get("scale"), False)
    if scalar:
        translations, rotations = translations[0], rotations[0]
        scales = None if scales is None else scales[0]
    return translations, rotations, scales


def sample_morph_weights(clip: Clip | None, times, defaults: np.ndarray,
                         interpolation: str | None = None, loop: bool = False) -> np.ndarray:
    """Morph target weights (..., M) at ``times`` (scalar or (T,)): the clip's weight
    channels sampled like its other channels (linear, step or cubic per target; times
    outside the keys hold the ends), or the mesh's ``defaults`` (M,) where the clip
    animates none (or ``clip`` is None: the default pose)."""
    defaults = np.asarray(defaults, dtype=np.float64)
    if clip is None or clip.morph_weights is None:
        return np.broadcast_to(defaults, np.shape(times) + defaults.shape).copy()
    index, u, span = clip_intervals(clip, times, loop)
    modes = clip.morph_interpolation
    if interpolation is not None:
        modes = np.full_like(modes, INTERPOLATION_NAMES[interpolation])
    tangents = None
    if clip.morph_tangents is not None:
        tangents = tuple(t[..., None] for t in clip.morph_tangents)
    weights = _sample_channel(clip.morph_weights[..., None], modes, index, u, span, tangents,
                              False)[..., 0]
    return weights[0] if np.ndim(times) == 0 else weights
