"""Video for the web: ``.webm`` is VP9 in yuv420p and decodes to the frames asked for;
``--crf`` and ``--quality`` trade size for fidelity in both codecs, within each codec's
range, and only where there is a video to compress."""

import subprocess

import imageio.v3 as iio
import numpy as np
import pytest

from skincli.cli import main
from skincli.write import CRF_RANGES, open_writer
from tests.conftest import CAT


def frames(count, size=(64, 48), seed=0):
    """Smooth moving gradients with a little noise: something a codec must work at."""
    rng = np.random.default_rng(seed)
    width, height = size
    y, x = np.mgrid[0:height, 0:width]
    result = []
    for i in range(count):
        base = np.stack([(x * 4 + i * 9) % 256, (y * 5 + i * 3) % 256, (x + y + i * 7) % 256], -1)
        result.append(np.clip(base + rng.normal(0, 6, base.shape), 0, 255).astype(np.uint8))
    return result


def write_all(path, images, fps=24, crf=None):
    with open_writer(path, fps, len(images), crf) as writer:
        for image in images:
            writer.write(image)


def probe(path) -> str:
    import imageio_ffmpeg

    run = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)],
                         capture_output=True, text=True)
    return run.stderr


def test_webm_is_vp9_yuv420p_and_decodes_to_the_frames_written(tmp_path):
    images = frames(12)
    write_all(tmp_path / "a.webm", images, fps=12)
    decoded = iio.imread(tmp_path / "a.webm", plugin="FFMPEG")
    assert decoded.shape == (12, 48, 64, 3)
    assert np.abs(decoded.astype(int) - np.stack(images)).mean() < 8
    stream = next(line for line in probe(tmp_path / "a.webm").splitlines() if "Video:" in line)
    assert "vp9" in stream and "yuv420p" in stream


def test_webm_pads_odd_sizes_to_even(tmp_path):
    write_all(tmp_path / "odd.webm", frames(3, size=(63, 47)))
    assert iio.imread(tmp_path / "odd.webm", plugin="FFMPEG").shape == (3, 48, 64, 3)


@pytest.mark.parametrize("suffix", [".mp4", ".webm"])
def test_a_lower_crf_keeps_more_and_costs_more(tmp_path, suffix):
    images = frames(10, size=(96, 72))
    sizes, errors = [], []
    low, high = CRF_RANGES[suffix[1:]]
    for crf in (high - 12, low + 12):
        path = tmp_path / f"{crf}{suffix}"
        write_all(path, images, crf=crf)
        decoded = iio.imread(path, plugin="FFMPEG").astype(int)
        sizes.append(path.stat().st_size)
        errors.append(np.abs(decoded - np.stack(images)).mean())
    assert sizes[1] > 2 * sizes[0] and errors[1] < errors[0]


@pytest.mark.slow
def test_render_writes_a_webm_of_the_frames_and_size_asked(tmp_path, capsys):
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")
    args = ["-q", "render", "--frames", "0:9", "--size", "96x72", "--backend", "osmesa"]
    assert main(args + ["-o", str(tmp_path / "cat.webm")]) == 0
    assert main(args + ["--quality", "low", "-o", str(tmp_path / "low.webm")]) == 0
    assert main(args + ["--crf", "10", "-o", str(tmp_path / "ten.mp4")]) == 0
    for name in ("cat.webm", "low.webm", "ten.mp4"):
        assert iio.imread(tmp_path / name, plugin="FFMPEG").shape == (10, 72, 96, 3)
    assert (tmp_path / "low.webm").stat().st_size < (tmp_path / "cat.webm").stat().st_size


@pytest.mark.parametrize("args, option", [
    (("--crf", "52", "-o", "a.mp4"), "--crf"),
    (("--crf", "64", "-o", "a.webm"), "--crf"),
    (("--crf", "-1", "-o", "a.webm"), "--crf"),
    (("--crf", "20", "-o", "a.png"), "--crf"),
    (("--quality", "low", "-o", "a.gif"), "--quality"),
    (("--crf", "20", "--quality", "low", "-o", "a.mp4"), "--crf"),
    (("--quality", "best", "-o", "a.mp4"), "--quality"),
])
def test_compression_options_outside_a_video_or_its_range_are_usage_errors(tmp_path, capsys,
                                                                          monkeypatch, args, option):
    monkeypatch.chdir(tmp_path)
    status = main(["render", "--frames", "12", *args])
    err = capsys.readouterr().err
    assert status == 2 and option in err, err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_batch_column_sets_the_crf(tmp_path, capsys):
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")
    jobs = tmp_path / "jobs.csv"
    jobs.write_text("name,frames,size,crf,output\nfine,0:9,96x72,5,fine.webm\n"
                    "coarse,0:9,96x72,55,coarse.webm\n")
    status = main(["-q", "batch", str(jobs), "-o", str(tmp_path / "out"), "--workers", "1"])
    capsys.readouterr()
    assert status == 0
    fine, coarse = (tmp_path / "out" / name for name in ("fine.webm", "coarse.webm"))
    assert fine.stat().st_size > 3 * coarse.stat().st_size
    assert iio.imread(coarse, plugin="FFMPEG").shape == (10, 72, 96, 3)
