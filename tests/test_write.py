"""Frame writers: each format read back (imageio/ffmpeg, Pillow) with the frames and
size that went in; output kinds by name; nothing partial or replaced on failure."""

import os
import signal
from pathlib import Path

import numpy as np
import pytest

from skincli.errors import SkincliError
from skincli.write import open_writer, output_kind


def frames(count, size=(64, 48)):
    """Distinct frames: a bright square moving left to right over a dark ground."""
    width, height = size
    result = []
    for i in range(count):
        image = np.full((height, width, 3), 30, np.uint8)
        x = int(i * (width - 16) / max(count - 1, 1))
        image[16:32, x:x + 16] = (250, 200, 40)
        result.append(image)
    return result


def write_all(path, images, fps=10):
    with open_writer(path, fps, len(images)) as writer:
        for image in images:
            writer.write(image)
    return writer


def square_column(image):
    """Column of the bright square's left edge."""
    bright = image[..., 0] > 150
    return int(np.flatnonzero(bright.any(axis=0))[0])


def test_output_kinds_by_name(tmp_path):
    assert output_kind("a.mp4", 10) == "mp4"
    assert output_kind("a.MP4", 10) == "mp4"
    assert output_kind("a.gif", 10) == "gif"
    assert output_kind("frames/%04d.png", 10) == "sequence"
    assert output_kind("frames/", 10) == "sequence"
    assert output_kind(tmp_path, 10) == "sequence"
    assert output_kind("pose.png", 1) == "png"
    with pytest.raises(SkincliError, match="do not fit one .png"):
        output_kind("pose.png", 3)
    with pytest.raises(SkincliError, match="unknown output type"):
        output_kind("a.avi", 3)
    with pytest.raises(SkincliError, match="one %d placeholder"):
        output_kind("frames/%d_%d.png", 3)
    with pytest.raises(SkincliError, match="one %d placeholder"):
        output_kind("frames/%04d.jpg", 3)


def test_mp4_decodes_to_the_frames_written(tmp_path):
    import imageio.v3 as iio

    images = frames(12)
    write_all(tmp_path / "a.mp4", images, fps=12)
    decoded = iio.imread(tmp_path / "a.mp4", plugin="FFMPEG")
    assert decoded.shape == (12, 48, 64, 3)
    assert [square_column(d) for d in decoded] == [square_column(i) for i in images]
    # H.264 at crf 18 is close to the input away from edges.
    assert np.abs(decoded[0][20:28, 2:10].astype(int) - images[0][20:28, 2:10]).max() < 12
    meta = iio.immeta(tmp_path / "a.mp4", plugin="FFMPEG")
    assert meta["fps"] == 12 and meta["codec"].startswith("h264")


def test_mp4_pads_odd_sizes_to_even(tmp_path):
    import imageio.v3 as iio

    write_all(tmp_path / "odd.mp4", frames(3, size=(63, 47)))
    assert iio.imread(tmp_path / "odd.mp4", plugin="FFMPEG").shape == (3, 48, 64, 3)


def test_mp4_uses_yuv420p(tmp_path):
    import subprocess

    import imageio_ffmpeg

    write_all(tmp_path / "a.mp4", frames(2))
    probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(tmp_path / "a.mp4")],
                           capture_output=True, text=True)
    assert "yuv420p" in probe.stderr and "h264" in probe.stderr


def test_gif_has_every_frame_looping_at_the_rate(tmp_path):
    from PIL import Image

    images = frames(7)
    write_all(tmp_path / "a.gif", images, fps=20)
    with Image.open(tmp_path / "a.gif") as gif:
        assert gif.n_frames == 7 and gif.size == (64, 48)
        assert gif.info["loop"] == 0 and gif.info["duration"] == 50
        columns = []
        for i in range(gif.n_frames):
            gif.seek(i)
            columns.append(square_column(np.asarray(gif.convert("RGB"))))
    assert columns == [square_column(i) for i in images]


def test_png_pattern_and_folder_number_frames_from_zero(tmp_path):
    from PIL import Image

    images = frames(4)
    write_all(tmp_path / "seq" / "f_%03d.png", images)
    assert sorted(p.name for p in (tmp_path / "seq").iterdir()) == [f"f_{i:03d}.png" for i in range(4)]
    for i, image in enumerate(images):  # PNG is lossless
        np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "seq" / f"f_{i:03d}.png")), image)
    writer = write_all(str(tmp_path / "folder") + "/", images)
    assert sorted(p.name for p in (tmp_path / "folder").iterdir()) == [f"{i:04d}.png" for i in range(4)]
    assert writer.first_file == tmp_path / "folder" / "0000.png"


def test_sequence_into_an_existing_folder_keeps_other_files(tmp_path):
    folder = tmp_path / "out"
    folder.mkdir()
    (folder / "notes.txt").write_text("mine")
    (folder / "0000.png").write_bytes(b"old")
    write_all(folder / "%04d.png", frames(2))
    assert sorted(p.name for p in folder.iterdir()) == ["0000.png", "0001.png", "notes.txt"]
    assert (folder / "notes.txt").read_text() == "mine"
    assert (folder / "0000.png").read_bytes()[:4] == b"\x89PNG"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]  # no temporary folder left


def test_single_png(tmp_path):
    from PIL import Image

    image = frames(1)[0]
    write_all(tmp_path / "one.png", [image])
    np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "one.png")), image)


@pytest.mark.parametrize("name", ["a.mp4", "a.gif", "seq/%04d.png", "one.png"])
def test_failure_part_way_leaves_nothing_and_keeps_the_old_output(tmp_path, name):
    target = tmp_path / name
    count = 1 if name == "one.png" else 5
    if "%" not in name:
        target.write_bytes(b"previous")
    with pytest.raises(RuntimeError, match="boom"):
        with open_writer(target, 10, count) as writer:
            for i, image in enumerate(frames(count)):
                writer.write(image)
                if i == count - 1 or i == 2:
                    raise RuntimeError("boom")
    if "%" in name:
        assert not (tmp_path / "seq").exists()
        assert list(tmp_path.iterdir()) == []
    else:
        assert target.read_bytes() == b"previous"
        assert [p.name for p in tmp_path.iterdir()] == [name]


def test_frames_are_encoded_beside_the_caller_and_its_errors_come_back(tmp_path, monkeypatch):
    """PNG, GIF and video frames go to the encoding thread as copies (the caller may reuse
    its buffer); a failure there (a full disk) reaches the caller and leaves no folder."""
    import imageio.v3 as iio
    from PIL import Image

    from skincli import write as write_module

    buffer = frames(1)[0]
    for name in ("seq/%02d.png", "a.gif", "a.mp4"):
        with open_writer(tmp_path / name, 10, 3) as writer:
            for value in (10, 20, 30):
                buffer[:] = value
                writer.write(buffer)
    video = iio.imread(tmp_path / "a.mp4", plugin="FFMPEG").astype(int)
    assert [int(np.abs(frame - value).max()) <= 2 for frame, value in zip(video, (10, 20, 30))] == [True] * 3
    for index, value in enumerate((10, 20, 30)):
        assert (np.asarray(Image.open(tmp_path / "seq" / f"{index:02d}.png")) == value).all()
    gif = Image.open(tmp_path / "a.gif")
    for index, value in enumerate((10, 20, 30)):
        gif.seek(index)
        assert (np.asarray(gif.convert("RGB")) == value).all()

    def full_disk(path, frame):
        if path.name == "01.png":
            raise OSError(28, "No space left on device", str(path))
        path.write_bytes(b"png")

    monkeypatch.setattr(write_module, "_write_png", full_disk)
    with pytest.raises(OSError, match="No space left"):
        write_all(tmp_path / "more" / "%02d.png", frames(6))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.gif", "a.mp4", "seq"]


def ffmpeg_children() -> list[int]:
    """Process ids of this process's ffmpeg children (Linux /proc)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            name, rest = stat.read_text().rsplit(")", 1)
        except OSError:
            continue
        if "ffmpeg" in name and int(rest.split()[1]) == os.getpid():
            found.append(int(stat.parent.name))
    return found


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc")
def test_an_encoder_that_dies_part_way_fails_the_video_and_leaves_the_old_one(tmp_path):
    """ffmpeg killed after the first frame: the frames sent from the encoding thread meet
    a closed pipe, and that error reaches the caller (at a later frame or at the end);
    the previous video stays, and nothing else is left."""
    target = tmp_path / "a.mp4"
    target.write_bytes(b"previous")
    images = frames(40, size=(320, 240))
    with pytest.raises(OSError):
        with open_writer(target, 10, len(images)) as writer:
            for index, image in enumerate(images):
                writer.write(image)
                if index == 0:
                    encoders = ffmpeg_children()
                    assert encoders  # the writer's ffmpeg, found to be killed
                    for pid in encoders:
                        os.kill(pid, signal.SIGKILL)
    assert target.read_bytes() == b"previous"
    assert [p.name for p in tmp_path.iterdir()] == ["a.mp4"]


def test_ctrl_c_part_way_leaves_nothing(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with open_writer(tmp_path / "a.mp4", 10, 5) as writer:
            writer.write(frames(1)[0])
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []


def test_frames_of_another_size_or_type_are_refused(tmp_path):
    with pytest.raises(ValueError, match="the first was"):
        with open_writer(tmp_path / "a.gif", 10, 2) as writer:
            writer.write(frames(1)[0])
            writer.write(frames(1, size=(32, 32))[0])
    with pytest.raises(ValueError, match="uint8"):
        with open_writer(tmp_path / "b.gif", 10, 1) as writer:
            writer.write(np.zeros((8, 8, 3)))
    assert list(tmp_path.iterdir()) == []


def test_no_frames_is_an_error_not_an_empty_file(tmp_path):
    with pytest.raises(SkincliError, match="no frames"):
        with open_writer(tmp_path / "a.mp4", 10, 0):
            pass
    assert list(tmp_path.iterdir()) == []


def test_missing_folders_are_created(tmp_path):
    write_all(tmp_path / "deep" / "er" / "a.gif", frames(2))
    from PIL import Image

    with Image.open(tmp_path / "deep" / "er" / "a.gif") as gif:
        assert gif.n_frames == 2


@pytest.mark.parametrize("name", ["a.mp4", "a.gif", "seq/%04d.png", "one.png"])
def test_folders_made_for_a_failed_output_are_removed(tmp_path, name):
    target = tmp_path / "new" / "deeper" / name
    with pytest.raises(RuntimeError):
        with open_writer(target, 10, 1) as writer:
            writer.write(frames(1)[0])
            raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
