"""Peak memory of ``skincli render`` with 10x the frames: frames stream to the writer,
so rendering 960 frames should take no more than 1.2x the memory of rendering 96.

Each render is its own process (``--jobs 1``, the cat's walk looped with ``--frames
0:N --loop``, 320x240 without antialiasing to keep it short, MP4 out); its peak
resident memory is ``ru_maxrss`` of that process (the largest of it and its own
children, ffmpeg among them)."""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from tests import rigs
from bench.report import Row, placeholder
from bench.startup import skincli_executable

TARGET_RATIO = 1.2


# Runs the command and prints its peak memory in KiB. A child forked straight from the
# benchmark would count the benchmark's own memory (Linux carries the peak over fork
# and exec), so a small launcher process forks it instead.
LAUNCHER = """
import resource, subprocess, sys
code = subprocess.run(sys.argv[1:], stdout=subprocess.DEVNULL).returncode
print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)
sys.exit(code)
"""


def peak_render(frames: int, folder: Path) -> tuple[float, float]:
    """(peak resident MiB, wall seconds) of one ``skincli render`` of ``frames``."""
    argv = [skincli_executable(), "render", str(rigs.CAT), "--frames", f"0:{frames - 1}",
            "--loop", "--size", "320x240", "--antialias", "off", "--jobs", "1",
            "-o", str(folder / f"memory{frames}.mp4")]
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-c", LAUNCHER, *argv], capture_output=True,
                            text=True, env={**os.environ, "PYOPENGL_PLATFORM": "osmesa"})
    wall = time.perf_counter() - start
    if result.returncode != 0:
        raise RuntimeError(f"skincli render failed: {result.stderr[-500:]}")
    return int(result.stdout.split()[-1]) / 1024.0, wall  # Linux reports KiB


def run(runs: int, quick: bool) -> list[Row]:
    small, large = (24, 240) if quick else (96, 960)
    name = f"peak memory {large} frames / {small} frames"
    if not rigs.CAT.exists():
        return [placeholder("memory", name, "x", TARGET_RATIO, False, "assets/cat not built")]
    # Peak memory barely varies between runs (within 1 MiB here): two suffice.
    passes = 1 if quick else min(runs, 2)
    peaks: dict[int, list[float]] = {small: [], large: []}
    walls: dict[int, list[float]] = {small: [], large: []}
    with tempfile.TemporaryDirectory(prefix="skincli-bench-") as folder:
        for _ in range(passes):
            for frames in (small, large):
                peak, wall = peak_render(frames, Path(folder))
                peaks[frames].append(peak)
                walls[frames].append(wall)
    low, high = statistics.median(peaks[small]), statistics.median(peaks[large])
    rows = [Row("memory", name, high / low, "x", target=TARGET_RATIO, higher_is_better=False,
                note=f"{high:.0f} MiB vs {low:.0f} MiB; cat walk looped, 320x240, no AA, "
                f"--jobs 1", runs=passes)]
    for frames in (small, large):
        rows.append(Row("memory", f"skincli render {frames} frames: peak resident memory",
                        statistics.median(peaks[frames]), "MiB",
                        note=f"{statistics.median(walls[frames]):.1f} s wall",
                        median_s=statistics.median(walls[frames]), best_s=min(walls[frames]),
                        runs=passes))
    return rows
