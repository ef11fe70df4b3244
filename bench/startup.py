"""Start-up: wall time of whole ``skincli`` processes, and of the first skinning call in
a fresh process (importing numba and loading the cached kernel)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

from bench.report import Row, placeholder
from bench.timing import measure_command

ROOT = Path(__file__).resolve().parent.parent
FIRST_SKIN = """
import time
start = time.perf_counter()
import numpy as np
from skincli import kernels
count = 100_000
kernels.linear_blend(np.zeros((count, 3), np.float32), None, np.zeros((count, 4), np.uint8),
                     np.full((count, 4), 0.25, np.float32), np.eye(4)[None])
print(time.perf_counter() - start)
"""


def skincli_executable() -> str:
    candidate = Path(sys.executable).with_name("skincli")
    return str(candidate) if candidate.exists() else "skincli"


def inspect_target() -> tuple[list[str], str]:
    """`inspect skeleton` of the default rig (the bundled cat) when it is built, else
    of the small test arm (noted in the table)."""
    if (ROOT / "assets" / "cat").exists():
        return [], ""
    return [str(ROOT / "tests" / "data" / "arm")], "assets/cat not built: tests/data/arm"


def first_skinning_seconds(runs: int) -> list[float]:
    times = []
    for _ in range(runs):
        result = subprocess.run([sys.executable, "-c", FIRST_SKIN], capture_output=True,
                                text=True, cwd=ROOT, check=False)
        if result.returncode != 0:
            return []
        times.append(float(result.stdout.strip().splitlines()[-1]))
    return sorted(times)


def run(runs: int, quick: bool) -> list[Row]:
    executable = skincli_executable()
    rows = []
    help_time = measure_command([executable, "--help"], runs)
    rows.append(Row("start-up", "skincli --help", help_time.median, "s", target=0.3,
                    higher_is_better=False, median_s=help_time.median, best_s=help_time.best,
                    runs=help_time.runs))
    probe = subprocess.run([executable, "inspect", "--help"], capture_output=True, check=False)
    if probe.returncode != 0:
        rows.append(placeholder("start-up", "skincli inspect skeleton", "s", 1.0, False,
                                "inspect command not there yet"))
    else:
        extra, note = inspect_target()
        inspect_time = measure_command([executable, "inspect", "skeleton", *extra], runs)
        rows.append(Row("start-up", "skincli inspect skeleton", inspect_time.median, "s",
                        target=1.0, higher_is_better=False, note=note,
                        median_s=inspect_time.median, best_s=inspect_time.best,
                        runs=inspect_time.runs))
    first = first_skinning_seconds(runs)
    if first:
        median = first[len(first) // 2]
        rows.append(Row("start-up", "first skinning call in a new process", median, "s",
                        note="imports numba, loads the cached kernel", median_s=median,
                        best_s=first[0], runs=len(first)))
    return rows
