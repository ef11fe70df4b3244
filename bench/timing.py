"""Timing helpers: every figure is the median of several runs after a warm-up."""

from __future__ import annotations

import os
import statistics
import subprocess
import time
from dataclasses import dataclass


@dataclass
class Timing:
    """Seconds per run: the median, the fastest, and how many runs they come from."""

    median: float
    best: float
    runs: int

    def rate(self, items: float) -> float:
        """Items per second at the median time."""
        return items / self.median


def measure(function, runs: int, warmup: int = 1, min_seconds: float = 0.0) -> Timing:
    """Call ``function()`` ``warmup`` times untimed, then ``runs`` times timed (more
    while the total is under ``min_seconds``, so fast calls are not timer noise)."""
    for _ in range(warmup):
        function()
    samples: list[float] = []
    while len(samples) < runs or sum(samples) < min_seconds:
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
        if len(samples) >= 20 * runs:
            break
    return Timing(statistics.median(samples), min(samples), len(samples))


def measure_command(argv: list[str], runs: int, env: dict | None = None) -> Timing:
    """Wall time of a whole process, start to exit (output discarded)."""
    environment = {**os.environ, **(env or {})}

    def run():
        subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                       env=environment, check=False)

    return measure(run, runs)
