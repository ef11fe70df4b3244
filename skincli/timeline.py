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


def output_times(clip: Clip, frames: str | None = None, fps: float | None = None,
                 speed: float = 1.0, loop: bool = False) -> np.ndarray:
    """The clip times (seconds) of the frames to produce.

    A range (the whole clip by default) is resampled at ``fps`` output frames per second
    of playback (default: the clip's key rate), ``speed`` times faster. Looping a whole
    clip leaves out its last key, which repeats the first, so the output loops cleanly.
    """
    if speed <= 0:
        raise ValueError("speed must be positive")
    explicit, span = parse_frames(frames) if frames else (None, None)
    if explicit is not None:
        return frame_times(clip, np.array(explicit))
    start, stop = span if span is not None else (0.0, (clip.frame_count - 1) if clip.frame_count else 0.0)
    t0, t1 = frame_times(clip, np.array([start, stop]))
    step = speed / (fps or clip.fps)
    count = int(np.floor((t1 - t0) / step + 1e-9)) + 1
    if loop and span is None and count > 1:
        count -= 1 if np.isclose(t0 + (count - 1) * step, t1) else 0
    return t0 + step * np.arange(max(count, 1))
