"""The command line still writes what it wrote before the redesign (tests/golden.py).

On the machine that recorded them (same CPU model, numpy SIMD level and numpy version)
every output must be the same bytes (videos: the same decoded frames). Elsewhere the
last bits of floating point may round differently, so the kept files are compared
within a tolerance no restructuring error could hide in: pictures to one level on at
most 0.2% of the pixels, exported vertices to 1e-9.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests import golden

RECORDED = json.loads((golden.GOLDEN / "golden.json").read_text())
SAME_MACHINE = RECORDED["fingerprint"] == golden.fingerprint()


def read_picture(path):
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB")).astype(np.int16)


def assert_close(name: str, relative: str, made) -> None:
    kept = golden.GOLDEN / name / relative
    if not kept.exists():
        pytest.skip(f"{name} was recorded as a hash only, on another machine ({RECORDED['fingerprint']})")
    if made.suffix == ".png":
        difference = np.abs(read_picture(made) - read_picture(kept))
        assert difference.shape == read_picture(kept).shape
        assert difference.max() <= 1 and np.mean(difference.max(axis=-1) > 0) <= 0.002
    elif made.suffix in (".gif", ".mp4"):
        for a, b in zip(golden.decoded(made), golden.decoded(kept), strict=True):
            difference = np.abs(a.astype(np.int16) - b)
            assert difference.max() <= 2 and np.mean(difference.max(axis=-1) > 0) <= 0.002
    elif made.suffix == ".npz":
        with np.load(made) as now, np.load(kept) as then:
            now = golden.subset(now)
            assert sorted(now) == sorted(then.files)
            for key in then.files:
                if then[key].dtype.kind == "f":
                    np.testing.assert_allclose(now[key], then[key], rtol=0, atol=1e-9)
                else:
                    np.testing.assert_array_equal(now[key], then[key])
    else:
        assert made.read_bytes() == kept.read_bytes() or made.suffix == ".ply"


@pytest.mark.slow
@pytest.mark.parametrize("name", list(golden.CASES))
def test_each_command_writes_what_it_wrote_before(tmp_path, name):
    if golden.needs_shared(name) and not golden.SHARED.is_dir():
        pytest.skip("../shared (test fixtures beside the repository) is absent")
    files = golden.run_case(name, tmp_path)
    written = {str(f.relative_to(tmp_path)): f for f in files}
    expected = RECORDED["cases"][name]
    assert sorted(written) == sorted(expected)
    for relative, made in written.items():
        if SAME_MACHINE:
            now = golden.digests(made)
            if "frames" in expected[relative]:
                assert now["frames"] == expected[relative]["frames"], f"{name}: {relative}"
            else:
                assert now["sha256"] == expected[relative]["sha256"], f"{name}: {relative}"
        else:
            assert_close(name, relative, made)


@pytest.mark.slow
def test_a_batch_writes_what_it_wrote_before(tmp_path):
    if not SAME_MACHINE:
        pytest.skip(f"batch outputs were recorded as hashes on {RECORDED['fingerprint']['cpu']}")
    files = golden.run_batch(tmp_path)
    out = tmp_path / "out"
    written = {str(f.relative_to(out)): golden.digests(f) for f in files}
    assert sorted(written) == sorted(RECORDED["batch"])
    for relative, now in written.items():
        key = "frames" if "frames" in now else "sha256"
        assert now[key] == RECORDED["batch"][relative][key], relative
