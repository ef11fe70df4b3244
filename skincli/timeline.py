"""Which clip times become output frames: the ``--frames`` spec in the clip's own key
frames, the output rate, playback speed and looping -> times in seconds.

Pure functions of a clip's times and key rate; the pipeline samples the clip at what
they return. Errors are ValueErrors in the words of the request's fields (``frames``,
``speed``), which the command line and batch report as usage errors.
"""

from __future__ import annotations

import numpy as np

from .model import Clip

def frame_times(clip: Clip, frames: np.ndarray) -> np.ndarray:
    """Times in seconds of (possibly fractional) frame numbers in the clip's key rate."""
    return clip.start + np.asarray(frames, dtype=np.float64) / clip.fps


def parse_frames(spec: str) -> tuple[list[float] | None, tuple[float, float] | None]:
    """A --frames spec in key-frame units: "START:STOP" (a range, both ends included,
    resampled at the output rate), "START:STOP:STEP" or "4,8,12" or "7" (exactly those
    frames). Returns (explicit frames, None) or (None, (start, stop))."""
    frames: list[float] = []
    for part in spec.split(","):
        part = part.strip()
        pieces = part.split(":")
        try:
            numbers = [float(p) for p in pieces]
        except ValueError:
            raise ValueError(f"bad frame spec {part!r}: use START:STOP[:STEP], N or N,M,...") from None
        if len(pieces) == 1:
            frames.append(numbers[0])
        elif len(pieces) == 2 and "," not in spec:
            if numbers[1] < numbers[0]:
                raise ValueError(f"bad frame range {part!r}: STOP is before START")
            return None, (numbers[0], numbers[1])
        elif len(pieces) == 3 and numbers[2] > 0 and numbers[1] >= numbers[0]:
            count = int(np.floor((numbers[1] - numbers[0]) / numbers[2] + 1e-9)) + 1
            frames.extend(numbers[0] + numbers[2] * np.arange(count))
        else:
            raise ValueError(f"bad frame spec {part!r}: use START:STOP[:STEP], N or N,M,...")
    return frames, None


# Key rates that are already a video's: kept as the output rate.
VIDEO_RATES = (24.0, 60.0)
# The output rate of clips keyed more sparsely (smooth curves with few keys).
SPARSE_RATE = 30.0
# The highest default output rate of densely keyed clips (mocap at 100-120 Hz); GIF
# players cap the rate anyway, so a GIF gets at most GIF_RATE.
DENSE_RATE = 60.0
GIF_RATE = 30.0


def output_rate(key_rate: float, requested: float | str | None = None, gif: bool = False) -> float:
    """Output frames per second of playback for a clip keyed at ``key_rate``.

    requested: a number (used as is), "key" (the key rate, every output frame a key), or
    None: the key rate when it lies in a video range (VIDEO_RATES); SPARSE_RATE for clips
    keyed more sparsely (the frames between keys are interpolated as the channels say);
    for denser clips the key rate divided by the smallest whole number that brings it to
    DENSE_RATE (GIF_RATE for a GIF) or below, so every output frame is still a key.
    """
    if requested == "key":
        return float(key_rate)
    if requested is not None:
        return float(requested)
    low, high = VIDEO_RATES
    ceiling = GIF_RATE if gif else DENSE_RATE
    # A file's frame time is often rounded (BVH's .0083333 is 120.0005 Hz): a hair over
    # a limit counts as on it.
    slack = 1 + 1e-4
    if key_rate * slack < low:
        return SPARSE_RATE
    if key_rate <= min(high, ceiling) * slack:
        return float(key_rate)
    return float(key_rate) / np.ceil(key_rate / (ceiling * slack))


def output_times(clip: Clip, frames: str | None = None, fps: float | None = None,
                 speed: float = 1.0, loop: bool = False) -> np.ndarray:
    """The clip times (seconds) of the frames to produce.

    A range (the whole clip by default, first key to last) is resampled at ``fps``
    output frames per second of playback (see ``output_rate``; default: the clip's key
    rate), ``speed`` times faster. Looping a whole clip leaves out its last key, which
    repeats the first, so the output loops cleanly.
    """
    if speed <= 0:
        raise ValueError("speed must be positive")
    explicit, span = parse_frames(frames) if frames else (None, None)
    if explicit is not None:
        return frame_times(clip, np.array(explicit))
    if span is None:
        t0, t1 = clip.start, clip.start + clip.duration
    else:
        t0, t1 = frame_times(clip, np.array(span))
    rate = fps or clip.fps
    step = speed / rate
    count = int(np.floor((t1 - t0) / step + 1e-9)) + 1
    if loop and span is None and count > 1:
        count -= 1 if np.isclose(t0 + (count - 1) * step, t1) else 0
    # (k * speed) / rate, not k * (speed / rate): at the key rate output frame k is then
    # exactly key k (k / fps, as the clip's own times are), and a sampled key is the key.
    return t0 + np.arange(max(count, 1)) * speed / rate
