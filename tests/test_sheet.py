"""``skincli sheet``: each cell's picture is the frame ``skincli render`` draws of it
(same plan, same camera), captioned with its key frame; frames chosen evenly fill the
grid; with --methods each row is what ``compare`` draws of that method; bad grids and
outputs are usage errors."""

import numpy as np
import pytest

from skincli.render.compose import edge_fade, label_height
from tests.conftest import CAT, ROOT
from tests.helpers import read_png, run_quiet as run

TWIST = ROOT / "assets" / "twist"
CELL = (120, 100)
LOOK = ("--size", f"{CELL[0]}x{CELL[1]}", "--backend", "osmesa")
PICTURE = (CELL[0], CELL[1] - label_height(CELL[1]))


@pytest.fixture(autouse=True)
def cat():
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")


def cell(sheet, row, column, left=0):
    """The picture part (below the caption band) of a cell."""
    top = row * CELL[1] + CELL[1] - PICTURE[1]
    x = left + column * CELL[0]
    return sheet[top:top + PICTURE[1], x:x + CELL[0]]


def caption(sheet, row, column, left=0):
    x = left + column * CELL[0]
    return sheet[row * CELL[1]:row * CELL[1] + label_height(CELL[1]), x:x + CELL[0]]


def assert_cell_is(picture, single):
    """The cell equals the single render away from its faded edges, and at the edges lies
    between that render and the background (never anything else)."""
    fade = len(edge_fade(CELL[0])[0][1])
    inner = slice(fade, CELL[0] - fade)
    np.testing.assert_array_equal(picture[:, inner], single[:, inner])
    ground = picture[-1, CELL[0] // 2]  # the background at the bottom middle of the cell
    for edge in (slice(0, fade), slice(CELL[0] - fade, CELL[0])):
        low = np.minimum(single[:, edge], ground).astype(int)
        high = np.maximum(single[:, edge], ground).astype(int)
        assert np.all((picture[:, edge] >= low - 1) & (picture[:, edge] <= high + 1))


def test_the_cells_are_the_single_renders_of_those_frames(tmp_path, capsys):
    assert run(capsys, "sheet", "--loop", "--grid", "4x2", *LOOK, "-o", tmp_path / "sheet.png")[0] == 0
    frames = ",".join(str(6 * k) for k in range(8))  # 8 frames over the 48-key loop
    assert run(capsys, "render", "--frames", frames, "--size", f"{PICTURE[0]}x{PICTURE[1]}",
               "--backend", "osmesa", "-o", tmp_path / "seq/%02d.png")[0] == 0
    sheet = read_png(tmp_path / "sheet.png")
    assert sheet.shape == (2 * CELL[1], 4 * CELL[0], 3)
    captions = [caption(sheet, k // 4, k % 4) for k in range(8)]
    for k in range(8):
        assert_cell_is(cell(sheet, k // 4, k % 4), read_png(tmp_path / f"seq/{k:02d}.png"))
        assert (captions[k] != captions[k][0, 0]).any()  # a caption is written
    # Each caption names its own frame: no two alike ("frame 0", "frame 6", ...).
    assert len({c.tobytes() for c in captions}) == 8


def test_frames_chosen_for_the_grid_spread_evenly():
    import skincli
    from skincli.sheet import even_frames

    walk = skincli.load(CAT).clip("walk")  # 49 keys, 2 s at 24 keys/s
    assert even_frames(walk, 8, loop=True) == "0,6,12,18,24,30,36,42"
    assert even_frames(walk, 5, loop=False) == "0,12,24,36,48"
    assert even_frames(walk, 1, loop=False) == "0"


def test_explicit_frames_choose_the_rows(tmp_path, capsys):
    assert run(capsys, "sheet", "--frames", "0,10,20,30,40", *LOOK, "-o", tmp_path / "s.png")[0] == 0
    sheet = read_png(tmp_path / "s.png")
    assert sheet.shape == (2 * CELL[1], 4 * CELL[0], 3)
    # The fifth frame starts the second row; the rest of that row is empty background.
    assert (cell(sheet, 1, 0) != cell(sheet, 1, 0)[0, 0]).any()
    for column in (1, 2, 3):
        empty = sheet[CELL[1]:, column * CELL[0]:(column + 1) * CELL[0]]
        assert (empty == empty[0, 0]).all()


@pytest.mark.slow
def test_method_rows_are_what_compare_draws(tmp_path, capsys):
    if not TWIST.is_dir():
        pytest.skip("assets/twist is not built")
    common = (TWIST, "-a", "twist", "--frames", "0,12,24", "--floor", "none", *LOOK)
    assert run(capsys, "sheet", *common, "--methods", "lbs,dqs,cor", "-o", tmp_path / "s.png")[0] == 0
    assert run(capsys, "compare", *common, "-o", tmp_path / "c/%d.png")[0] == 0
    sheet = read_png(tmp_path / "s.png")
    left = sheet.shape[1] - 3 * CELL[0]  # the methods' names take a column at the left
    assert sheet.shape[0] == 3 * CELL[1] and left > 0
    for column in range(3):
        panels = read_png(tmp_path / f"c/{column}.png")
        for row in range(3):
            compared = panels[CELL[1] - PICTURE[1]:, row * CELL[0]:(row + 1) * CELL[0]]
            np.testing.assert_array_equal(cell(sheet, row, column, left), compared)
    # LBS's candy wrapper at 180 degrees differs from DQS's round waist.
    assert (cell(sheet, 0, 2, left) != cell(sheet, 1, 2, left)).any()


@pytest.mark.parametrize("args, option", [
    (("--frames", "0,6,12", "--grid", "2x1"), "--grid"),
    (("--grid", "4x0",), "--grid"),
    (("--grid", "abc",), "--grid"),
    (("--methods", "lbs,dqs", "--grid", "4x3"), "--grid"),
    (("--methods", "lbs,lbs"), "--methods"),
    (("--methods", "lbs,dqs", "--mode", "skeleton"), "--methods"),
    (("-o", "sheet.mp4"), "--output"),
])
def test_bad_sheets_are_usage_errors(tmp_path, capsys, monkeypatch, args, option):
    monkeypatch.chdir(tmp_path)
    status, err = run(capsys, "sheet", *LOOK, *args)
    assert status == 2 and option in err, err
    assert list(tmp_path.iterdir()) == []


def test_a_sheet_of_retargeted_motion_shows_what_render_draws(tmp_path, capsys):
    """--motion on a sheet: the mannequin's cells are render's frames of the same motion."""
    from tests.conftest import SHARED

    walk = SHARED / "fixtures" / "bvh" / "cmu_12_01_walk.bvh"
    if not walk.is_file():
        pytest.skip("../shared/fixtures/bvh/cmu_12_01_walk.bvh is not there")
    frames = "100,200,300,400"
    assert run(capsys, "sheet", "mannequin", "--motion", walk, "--frames", frames, "--grid", "4x1",
               *LOOK, "-o", tmp_path / "sheet.png")[0] == 0
    assert run(capsys, "render", "mannequin", "--motion", walk, "--frames", frames, "--size",
               f"{PICTURE[0]}x{PICTURE[1]}", "--backend", "osmesa", "-o", tmp_path / "seq/%d.png")[0] == 0
    sheet = read_png(tmp_path / "sheet.png")
    singles = [read_png(tmp_path / f"seq/{k}.png") for k in range(4)]
    assert len({s.tobytes() for s in singles}) == 4  # the motion moves the mannequin
    for k in range(4):
        assert_cell_is(cell(sheet, 0, k), singles[k])
