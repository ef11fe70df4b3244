"""Burn-in (``--hud``, ``--hud-text``): the band is in the frame and nothing else
changes; its pixels are the band of that frame's own number and clip time, also when a
second worker renders the later part of a clip; the weight views' colour bar stays
clear; a bad field in the label is a usage error."""

import numpy as np
import pytest

from skincli.cli import main
from skincli.render.burnin import Burnin, check_label, line_height
from tests.conftest import CAT
from tests.helpers import read_png, run_quiet as run

SIZE = (160, 120)
LOOK = ("--size", f"{SIZE[0]}x{SIZE[1]}", "--backend", "osmesa")
# What the band says of the bundled cat's walk at its key rate, as run.with_burnin fills it.
WALK = Burnin(rig="cat", clip="walk", method="lbs", rate=24.0, method_label="LBS")


@pytest.fixture(autouse=True)
def cat():
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")


def frames_of(folder, count):
    return [read_png(folder / f"{i:04d}.png") for i in range(count)]


def changed(a, b):
    """(H, W) bool: pixels that differ."""
    return np.any(a != b, axis=-1)


def test_the_band_is_drawn_and_nothing_outside_it_changes(tmp_path, capsys):
    assert run(capsys, "render", "--frames", "12", *LOOK, "-o", tmp_path / "plain.png")[0] == 0
    assert run(capsys, "render", "--frames", "12", "--hud", *LOOK, "-o", tmp_path / "hud.png")[0] == 0
    plain, hud = read_png(tmp_path / "plain.png"), read_png(tmp_path / "hud.png")
    band = line_height(SIZE[1])
    rows, columns = np.nonzero(changed(plain, hud))
    assert len(rows) > 0.3 * band * SIZE[0]  # the band covers the bottom rows
    assert rows.min() >= SIZE[1] - band
    # The text: light ink on a band darker than what it covers.
    luma, under = (image[SIZE[1] - band:].mean(axis=-1) for image in (hud, plain))
    assert np.median(luma) < 0.6 * np.median(under) and (luma > 200).sum() > 40


def test_each_frame_carries_the_band_of_its_own_number_and_time(tmp_path, capsys):
    args = ("render", "-a", "walk", "--frames", "0:7", *LOOK)
    assert run(capsys, *args, "-o", tmp_path / "plain/")[0] == 0
    assert run(capsys, *args, "--hud", "-o", tmp_path / "hud/")[0] == 0
    plain, hud = frames_of(tmp_path / "plain", 8), frames_of(tmp_path / "hud", 8)
    for i in range(8):
        expected = WALK.apply(plain[i].copy(), i, i / 24.0)
        np.testing.assert_array_equal(hud[i], expected, err_msg=f"frame {i}")
        # The neighbour's band differs: the number and time are really in the picture.
        assert changed(hud[i], WALK.apply(plain[i].copy(), i + 1, (i + 1) / 24.0)).any()


@pytest.mark.slow
def test_a_second_worker_numbers_its_frames_from_where_its_part_starts(tmp_path, capsys):
    from skincli.parallel import frame_parts

    # The cat's 49-frame walk in two processes: the second renders frames 32..48.
    assert [p.start for p in frame_parts(49, 32, 2)] == [0, 32]
    size = ("--size", "96x72", "--backend", "osmesa", "-a", "walk")
    assert run(capsys, "render", *size, "--jobs", "1", "-o", tmp_path / "plain/")[0] == 0
    assert run(capsys, "render", *size, "--jobs", "2", "--hud", "-o", tmp_path / "hud/")[0] == 0
    plain, hud = frames_of(tmp_path / "plain", 49), frames_of(tmp_path / "hud", 49)
    for i in (0, 31, 32, 33, 48):
        np.testing.assert_array_equal(hud[i], WALK.apply(plain[i].copy(), i, i / 24.0),
                                      err_msg=f"frame {i}")


def test_a_part_of_a_plan_knows_its_first_frame():
    import skincli
    from tests.helpers import plan_for

    rig = skincli.load(CAT)
    _, plan = plan_for(rig, np.arange(40) / 24.0, keep=False, backend="osmesa")
    part = plan.part(slice(32, 40))
    assert part.first == 32 and len(part) == 8 and part.part(slice(2, 4)).first == 34


def test_the_weights_colour_bar_stays_clear(tmp_path, capsys):
    import skincli
    from skincli.requests import parse_color
    from skincli.views import weights_style

    args = ("weights", "--bone", "back_left_upper", *LOOK)
    assert run(capsys, *args, "-o", tmp_path / "plain.png")[0] == 0
    assert run(capsys, *args, "--hud", "-o", tmp_path / "hud.png")[0] == 0
    plain, hud = read_png(tmp_path / "plain.png"), read_png(tmp_path / "hud.png")
    style = weights_style(skincli.load(CAT), "bone", "back_left_upper", None, SIZE,
                          parse_color("#eceef0"))
    rendered = SIZE[0] - style.reserve_right
    assert 0 < rendered < SIZE[0] and (plain[:, rendered:] != plain[0, -1]).any()  # the bar
    difference = changed(plain, hud)
    assert difference[:, :rendered].any() and not difference[:, rendered:].any()


def test_each_compare_panel_has_its_band_naming_its_method(tmp_path, capsys):
    from skincli.render.compose import label_height

    args = ("compare", "--methods", "lbs,dqs", "--frames", "12", *LOOK)
    assert run(capsys, *args, "-o", tmp_path / "plain.png")[0] == 0
    assert run(capsys, *args, "--hud", "-o", tmp_path / "hud.png")[0] == 0
    plain, hud = read_png(tmp_path / "plain.png"), read_png(tmp_path / "hud.png")
    picture = SIZE[1] - label_height(SIZE[1])
    for i, method in enumerate(("lbs", "dqs")):
        panel = (slice(SIZE[1] - picture, None), slice(i * SIZE[0], (i + 1) * SIZE[0]))
        band = Burnin("cat", "walk", method, 24.0, method.upper())
        rows = np.flatnonzero(changed(plain[panel], hud[panel]).any(axis=1))
        assert rows.min() >= picture - band.band_height(picture)
        # The band was blended into the panel before its edges faded (compose.grids):
        # away from the edges it is the band of this method.
        inner = slice(8, SIZE[0] - 8)
        expected = band.apply(np.ascontiguousarray(plain[panel]), 0, 0.5)
        np.testing.assert_array_equal(hud[panel][:, inner], expected[:, inner])


@pytest.mark.slow
def test_a_batch_column_turns_the_band_on(tmp_path, capsys):
    jobs = tmp_path / "jobs.csv"
    jobs.write_text("name,frames,size,hud,output\nplain,12,96x72,,plain.png\nhud,12,96x72,yes,hud.png\n")
    status = main(["-q", "batch", str(jobs), "-o", str(tmp_path / "out"), "--workers", "1"])
    capsys.readouterr()
    assert status == 0
    plain, hud = (read_png(tmp_path / "out" / name) for name in ("plain.png", "hud.png"))
    np.testing.assert_array_equal(hud, WALK.apply(plain.copy(), 0, 0.5))


def test_the_label_fills_its_fields(tmp_path, capsys):
    label = "take 3 {clip} {frame}/{time:.2f} {method}"
    assert run(capsys, "render", "--frames", "12", "--hud-text", label, *LOOK,
               "-o", tmp_path / "label.png")[0] == 0
    plain = tmp_path / "plain.png"
    assert run(capsys, "render", "--frames", "12", *LOOK, "-o", plain)[0] == 0
    expected = Burnin("cat", "walk", "lbs", 24.0, "LBS", standard=False, label=label)
    np.testing.assert_array_equal(read_png(tmp_path / "label.png"),
                                  expected.apply(read_png(plain).copy(), 0, 0.5))
    assert expected.lines(0, 0.5)[0][0] == ["take 3 walk 0/0.50 lbs"]


@pytest.mark.parametrize("label", ["{bogus}", "{rig.__class__}", "{time:d}", "{frame", "{0}"])
def test_a_bad_field_is_a_one_line_usage_error(tmp_path, capsys, label):
    status, err = run(capsys, "render", "--hud-text", label, "-o", tmp_path / "x.png")
    assert status == 2 and "--hud-text" in err
    assert len([line for line in err.splitlines() if line.startswith("Error")]) == 1
    with pytest.raises(ValueError):
        check_label(label)
    assert not (tmp_path / "x.png").exists()


def test_narrow_panels_keep_the_frame_and_time():
    band = Burnin("a-very-long-rig-name", "a-very-long-clip-name", "dqs", 60.0, "DQS",
                  max_influences=4)
    left, right = band.lines(7, 1.5)[0]
    assert right == "frame 7   1.50 s" and "max 4 influences" in left
    picture = band.band(90, 120, 7, 1.5)
    assert picture.shape == (line_height(120), 90, 4)
    assert (picture[..., :3].mean(axis=-1) > 200).any()  # some ink made it in
