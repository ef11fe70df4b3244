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


def measure_side_by_side(functions: dict, runs: int, warmup: int = 1,
                         min_seconds: float = 0.0) -> dict[str, Timing]:
    """``measure`` of several functions called in turn, one call each per round, so a
    change in the machine's load (it is shared) slows them alike and their ratio holds."""
    for function in functions.values():
        for _ in range(warmup):
            function()
    samples: dict[str, list[float]] = {name: [] for name in functions}
    rounds = 0
    while rounds < runs or min(sum(s) for s in samples.values()) < min_seconds:
        for name, function in functions.items():
            start = time.perf_counter()
            function()
            samples[name].append(time.perf_counter() - start)
        rounds += 1
        if rounds >= 20 * runs:
            break
    return {name: Timing(statistics.median(s), min(s), len(s)) for name, s in samples.items()}
