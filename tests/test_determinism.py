"""The same input gives the same bytes whichever SIMD path numpy takes on this CPU.

numpy picks its kernels at start-up by CPU features (X86_V2 baseline, AVX2, AVX-512),
and some of them round differently. NPY_DISABLE_CPU_FEATURES switches every dispatched
feature off, so a run with it set takes the path of the oldest x86-64 CPU numpy
supports; its pictures must equal those of a run on this CPU's best path. (numba's
kernels and llvmpipe compile for the CPU on their own and are not switched by it.)
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ROOT

FXAA_SCRIPT = """
import hashlib, sys
import numpy as np
sys.path.insert(0, {tests!r})
from test_fxaa import half_plane
from skincli.render.fxaa import fxaa
digest = hashlib.sha256()
rng = np.random.default_rng(3)
for slope in (0.08, 0.3, -0.2, 3.5, -6.0, 1.0):
    for shift in np.linspace(-0.5, 0.5, 7):
        picture = np.rint(half_plane(slope, 32 + shift - slope * 40)).astype(np.uint8)
        digest.update(fxaa(picture).tobytes())
noise = (rng.random((120, 160, 3)) * 255).astype(np.uint8)
digest.update(fxaa(noise).tobytes())
print(digest.hexdigest())
"""


def baseline_environment() -> dict[str, str]:
    """The environment of a numpy run on its baseline path: every feature it dispatches
    to at run time switched off."""
    from numpy._core import _multiarray_umath as umath

    return {**os.environ, "NPY_DISABLE_CPU_FEATURES": " ".join(umath.__cpu_dispatch__)}


def best_environment() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}


def test_the_baseline_environment_really_switches_numpy_s_path():
    """float32 sin has SIMD kernels on every x86-64 level above the baseline: switching
    them off must change its last bits somewhere, or this file tests nothing here."""
    script = ("import numpy as np, hashlib; x = np.linspace(-30, 30, 100001, dtype=np.float32); "
              "print(hashlib.sha256(np.sin(x).tobytes()).hexdigest())")
    runs = [subprocess.run([sys.executable, "-c", script], env=env, capture_output=True,
                           text=True, check=True).stdout for env in (baseline_environment(),
                                                                     best_environment())]
    from numpy._core import _multiarray_umath as umath

    if not any(umath.__cpu_features__.get(f) for f in umath.__cpu_dispatch__):
        pytest.skip("this CPU has none of the features numpy dispatches to")
    assert runs[0] != runs[1]


def test_fxaa_is_bit_identical_on_the_baseline_and_the_best_simd_path():
    script = FXAA_SCRIPT.format(tests=str(ROOT / "tests"))
    runs = [subprocess.run([sys.executable, "-c", script], env=env, cwd=ROOT, capture_output=True,
                           text=True, check=True).stdout.strip() for env in (baseline_environment(),
                                                                             best_environment())]
    assert runs[0] == runs[1] and len(runs[0]) == 64


@pytest.mark.slow
@pytest.mark.parametrize("frame", ["12", "12.5"])
def test_a_rendered_cat_frame_is_bit_identical_on_both_paths(tmp_path, frame):
    """Frame 12 is a key of the walk; 12.5 lies between keys (slerp)."""
    pictures = []
    for name, env in (("baseline", baseline_environment()), ("best", best_environment())):
        output = tmp_path / f"{name}.png"
        command = [sys.executable, "-m", "skincli", "-q", "render", "--frames", frame,
                   "--size", "320x240", "--jobs", "1", "-o", str(output)]
        subprocess.run(command, env={**env, "PYOPENGL_PLATFORM": "osmesa"}, cwd=ROOT, check=True)
        pictures.append(output.read_bytes())
    assert hashlib.sha256(pictures[0]).digest() == hashlib.sha256(pictures[1]).digest()
    from PIL import Image

    image = np.asarray(Image.open(tmp_path / "best.png"))
    assert image.shape == (240, 320, 3) and len(np.unique(image.reshape(-1, 3), axis=0)) > 100
    assert Path(tmp_path / "baseline.png").stat().st_size > 10000
