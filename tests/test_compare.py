"""``skincli compare``: panels side by side at the asked size under one camera, labelled,
differing where the methods differ (the twist rig's candy wrapper), written as one PNG or
a video of the right length; the distortion view adds its colour bar."""


import numpy as np
import pytest

from skincli import colormap
from skincli.cli import main
from skincli.render.compose import label_height
from tests.conftest import ARM, CAT, ROOT
from tests.helpers import read_png

TWIST = ROOT / "assets" / "twist"
PANEL = (160, 120)
BACKGROUND = (0.9, 0.9, 0.9)
LOOK = ("--size", f"{PANEL[0]}x{PANEL[1]}", "--floor", "none", "--background", "#e6e6e6",
        "--backend", "osmesa")


@pytest.fixture
def twist():
    if not TWIST.is_dir():
        pytest.skip("assets/twist is not built")
    return TWIST


def cli(capsys, *args):
    status = main([str(a) for a in args])
    return status, capsys.readouterr().err


def foreground(image, tolerance=12):
    return np.abs(image.astype(int) - np.rint(np.asarray(BACKGROUND) * 255)).max(axis=-1) > tolerance


def panels_of(image, count):
    """(band, picture) of each panel, left to right."""
    band = label_height(PANEL[1])
    width = PANEL[0]
    return [(image[:band, i * width:(i + 1) * width], image[band:, i * width:(i + 1) * width])
            for i in range(count)]


def compare_png(capsys, tmp_path, rig, *args, name="grid.png"):
    out = tmp_path / name
    status, err = cli(capsys, "compare", rig, *args, *LOOK, "-o", out)
    assert status == 0, err
    return read_png(out), err


def test_panels_sit_side_by_side_at_the_panel_size(capsys, tmp_path, twist):
    image, err = compare_png(capsys, tmp_path, twist, "-a", "twist", "--frames", 24)
    assert image.shape == (PANEL[1], 3 * PANEL[0], 3)
    assert "3 panels of 160x120 (480x120)" in err
    image, _ = compare_png(capsys, tmp_path, twist, "-a", "twist", "--frames", 24,
                           "--methods", "dqs,lbs")
    assert image.shape == (PANEL[1], 2 * PANEL[0], 3)


def test_one_camera_for_all_panels_so_the_rest_pose_looks_the_same(capsys, tmp_path, twist):
    # At frame 0 every method gives the rest mesh: under one camera, the same picture.
    image, _ = compare_png(capsys, tmp_path, twist, "-a", "twist", "--frames", 0)
    pictures = [picture for _, picture in panels_of(image, 3)]
    assert foreground(pictures[0]).sum() > 1000
    for other in pictures[1:]:
        assert np.abs(other.astype(int) - pictures[0]).max() <= 2


def test_lbs_panel_is_narrower_at_the_twisted_joint(capsys, tmp_path, twist):
    image, _ = compare_png(capsys, tmp_path, twist, "-a", "twist", "--frames", 24,
                           "--methods", "lbs,dqs", "--camera", "front")
    (_, lbs), (_, dqs) = panels_of(image, 2)
    lbs_height, dqs_height = foreground(lbs).sum(axis=0), foreground(dqs).sum(axis=0)
    across = np.flatnonzero(dqs_height > 0)
    assert len(across) > 0.6 * PANEL[0]  # the cylinder spans the panel
    inner = across[len(across) // 5: -len(across) // 5]  # away from the caps
    waist = inner[np.argmin(lbs_height[inner])]
    print(f"silhouette height at the waist column {waist}: lbs {lbs_height[waist]} px, "
          f"dqs {dqs_height[waist]} px")
    assert lbs_height[waist] < 0.35 * dqs_height[waist]
    # Away from the joint the methods agree: same height at the ends.
    ends = across[[len(across) // 10, -len(across) // 10]]
    np.testing.assert_allclose(lbs_height[ends], dqs_height[ends], atol=2)


def test_every_panel_is_labelled_with_its_own_name(capsys, tmp_path, twist):
    image, _ = compare_png(capsys, tmp_path, twist, "-a", "twist", "--frames", 24)
    bands = [band for band, _ in panels_of(image, 3)]
    for band in bands:
        ink = foreground(band, tolerance=60)
        assert ink.sum() > 30  # dark text on the light ground
        columns = np.flatnonzero(ink.any(axis=0))
        assert abs((columns[0] + columns[-1]) / 2 - PANEL[0] / 2) < 0.1 * PANEL[0]  # centred
    assert not np.array_equal(bands[0], bands[1]) and not np.array_equal(bands[1], bands[2])


def test_mp4_has_one_frame_per_requested_time(capsys, tmp_path, twist):
    import imageio.v3 as iio

    out = tmp_path / "twist.mp4"
    status, err = cli(capsys, "compare", twist, "-a", "twist", "--frames", "0:24:6",
                      "--methods", "lbs,dqs", *LOOK, "-o", out)
    assert status == 0, err
    frames = iio.imread(out, plugin="FFMPEG")
    assert frames.shape == (5, PANEL[1], 2 * PANEL[0], 3)
    assert "5 frames" in err and "frames" in err.splitlines()[0]  # progress, then the summary


def test_quiet_compare_prints_nothing(capsys, tmp_path, twist):
    status, err = cli(capsys, "-q", "compare", twist, "-a", "twist", "--frames", "0:24:12",
                      "--methods", "lbs,cor", *LOOK, "-o", tmp_path / "a.gif")
    assert status == 0 and err == ""
    from PIL import Image

    with Image.open(tmp_path / "a.gif") as gif:
        assert gif.n_frames == 3


def test_distortion_mode_colours_the_collapse_and_adds_a_colour_bar(capsys, tmp_path, twist):
    image, _ = compare_png(capsys, tmp_path, twist, "-a", "twist", "--frames", 24,
                           "--methods", "lbs,dqs", "--mode", "distortion")
    assert image.shape[0] == PANEL[1] and image.shape[1] > 2 * PANEL[0]  # plus the bar's strip
    (_, lbs), (_, dqs) = panels_of(image, 2)
    strip = image[:, 2 * PANEL[0]:].reshape(-1, 3).astype(int)

    def blue(picture):
        pixels = picture.reshape(-1, 3).astype(int)
        return (pixels[:, 2] - pixels[:, 0] > 60).sum()

    assert blue(lbs) > 200 and blue(dqs) < 10
    for end in (colormap.DIVERGING[0], colormap.DIVERGING[-1]):
        assert (np.abs(strip - np.rint(end * 255)).max(axis=1) <= 10).sum() >= 6  # a bar row


def test_skeleton_overlay_draws_in_every_panel(capsys, tmp_path, twist):
    plain, _ = compare_png(capsys, tmp_path, twist, "-a", "bend", "--frames", 24, name="a.png")
    bones, _ = compare_png(capsys, tmp_path, twist, "-a", "bend", "--frames", 24, "--skeleton",
                           name="b.png")
    for (_, before), (_, after) in zip(panels_of(plain, 3), panels_of(bones, 3)):
        bluish = lambda p: ((p[..., 2].astype(int) - p[..., 0]) > 80).sum()  # noqa: E731
        assert bluish(after) > bluish(before) + 20


def test_bad_methods_are_usage_errors(capsys, tmp_path):
    for methods, message in (("lbs,xyz", "comma-separated list"), ("dqs,dqs", "listed twice"),
                             (",", "comma-separated list")):
        status, err = cli(capsys, "compare", ARM, "--methods", methods, "-o", tmp_path / "a.mp4")
        assert status == 2 and message in err
    assert not list(tmp_path.iterdir())


def test_a_rig_without_skin_is_refused_in_one_line(capsys, tmp_path):
    status, err = cli(capsys, "compare", "--mesh", ARM / "arm.obj", "--skeleton-file", ARM / "arm.skel",
                      "--animation-file", ARM / "arm.anim", "-o", tmp_path / "a.mp4")
    assert status == 1 and "skinned mesh" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "a.mp4").exists()


def test_default_is_the_bundled_cat_into_cat_compare_mp4(capsys, tmp_path, monkeypatch):
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")
    monkeypatch.chdir(tmp_path)
    status, err = cli(capsys, "compare", "--frames", "0:1", "--size", "64x48", "--backend", "osmesa")
    assert status == 0, err
    assert (tmp_path / "cat-compare.mp4").stat().st_size > 0 and "wrote cat-compare.mp4" in err


def test_an_error_mid_render_leaves_no_output_and_keeps_the_old_file(capsys, tmp_path, twist,
                                                                     monkeypatch):
    from skincli import render
    from skincli.errors import SkincliError

    out = tmp_path / "twist.mp4"
    out.write_bytes(b"previous video")
    real = render.render_frames

    def failing(rig, plan, renderer=None):
        frames = real(rig, plan, renderer)
        yield next(frames)
        yield next(frames)
        raise SkincliError("the GPU caught fire", "twist", code="TEST")

    monkeypatch.setattr(render, "render_frames", failing)
    status, err = cli(capsys, "compare", twist, "-a", "twist", *LOOK, "-o", out)
    assert status == 1 and "the GPU caught fire" in err
    assert out.read_bytes() == b"previous video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["twist.mp4"]
