"""A description of the machine a benchmark ran on."""

from __future__ import annotations

import datetime
import os
import platform
import subprocess
from pathlib import Path


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def cpu_target() -> str | None:
    """The CPU as LLVM (numba's compiler) names it: the generation the kernels are
    compiled for, where /proc/cpuinfo of a virtual machine only says "Xeon"."""
    try:
        import llvmlite.binding as llvm
    except ImportError:
        return None
    return llvm.get_host_cpu_name()


def numpy_simd() -> dict:
    """numpy's SIMD levels as ``np.show_runtime`` reports them: the baseline it was built
    for, and the dispatched levels this CPU has and lacks (X86_V3: AVX2 and FMA; X86_V4:
    AVX-512). numpy's results may differ in the last bits between levels."""
    from numpy._core import _multiarray_umath as umath

    dispatch = list(umath.__cpu_dispatch__)
    features = umath.__cpu_features__
    return {"baseline": list(umath.__cpu_baseline__),
            "found": [f for f in dispatch if features.get(f)],
            "not_found": [f for f in dispatch if not features.get(f)]}


# The host features that decide the width of compiled vector code.
VECTOR_FEATURES = ("sse4.2", "avx", "avx2", "fma", "avx512f", "avx512bw", "avx512vl")


def numba_target() -> dict:
    """What numba compiles the kernels for: LLVM's name for the host CPU and its vector
    features (numba's default target), or NUMBA_CPU_NAME and NUMBA_CPU_FEATURES where set
    ("+avx2,-avx512f,...": how an AVX2 machine is emulated on an AVX-512 one)."""
    try:
        import llvmlite.binding as llvm
    except ImportError:
        return {}
    configured = os.environ.get("NUMBA_CPU_FEATURES")
    if configured:
        features = {flag[1:]: flag[0] == "+" for flag in configured.split(",") if flag[:1] in "+-"}
    else:
        features = llvm.get_host_cpu_features()
    return {"cpu_name": os.environ.get("NUMBA_CPU_NAME") or cpu_target(),
            "vector_features": [f for f in VECTOR_FEATURES if features.get(f)]}


def simd_text(description: dict) -> str:
    """One line: numpy's SIMD levels and numba's target."""
    simd = description.get("numpy_simd") or {}
    target = description.get("numba_target") or {}
    text = (f"numpy SIMD baseline {'+'.join(simd.get('baseline', [])) or '?'}, "
            f"found {'+'.join(simd.get('found', [])) or 'none'}")
    if target:
        text += (f" · numba target {target['cpu_name']} "
                 f"({', '.join(target['vector_features']) or 'no vector features'})")
    return text


def memory_gib() -> float | None:
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemTotal:"):
                return round(int(line.split()[1]) / 2**20, 1)
    except OSError:
        pass
    return None


def numba_description(threads: bool = False) -> dict:
    """numba's version; with ``threads`` also its thread count and threading layer.
    Only ask for those after skincli has run a kernel: asking first would start numba's
    default threading layer instead of the one skincli.kernels chooses."""
    try:
        import numba
    except ImportError:
        return {"numba": None}
    description = {"numba": numba.__version__}
    if threads:
        description["numba_threads"] = numba.get_num_threads()
        try:
            description["numba_threading_layer"] = numba.threading_layer()
        except ValueError:  # no parallel kernel ran
            description["numba_threading_layer"] = None
    return description


def git_commit(root: Path) -> str | None:
    try:
        result = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root,
                                capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return result.stdout.strip() or None


def uncommitted(root: Path) -> list[str] | None:
    """skincli and bench source files that differ from the commit or are not in it yet
    (the tree is shared while others work in it): the figures measured them as they
    were."""
    try:
        result = subprocess.run(["git", "status", "--porcelain", "--", "skincli", "bench",
                                 ":!bench/results.json"], cwd=root,
                                capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.TimeoutExpired):
        return None
    return [line[3:] for line in result.stdout.splitlines()]


def describe(root: Path) -> dict:
    """CPU, cores, memory, OS, library versions, date and load (the machine may be
    shared: a high load average means the figures are pessimistic)."""
    import numpy

    return {
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "cpu": cpu_model(),
        "cpu_target": cpu_target(),
        "cores": os.cpu_count(),
        "usable_cores": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else None,
        "memory_gib": memory_gib(),
        "os": platform.platform(),
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "numpy_simd": numpy_simd(),
        **numba_description(),
        "numba_target": numba_target(),
        "commit": git_commit(root),
        "uncommitted": uncommitted(root),
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
    }
