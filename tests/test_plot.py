"""``skincli plot``: the plotted keys lie on the plotted curves (read back from the
figure's lines, not the picture), the curves are what an independent slerp of the keys
gives, the Euler angles turn back into the rotation; PNG and SVG are written whole,
the SVG the same bytes each time; matplotlib is loaded by this command alone and its
absence is one line naming the extra."""

import subprocess
import sys
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

import skincli
from skincli import quat
from skincli.curves import clip_curves, euler_xyz, sample_times
from tests.conftest import CAT, ROOT
from tests.helpers import quat_to_matrix_reference, run_quiet as run

pytest.importorskip("matplotlib")
JOINT = "back_left_upper"


@pytest.fixture(scope="module")
def cat():
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")
    return skincli.load(CAT)


def angle_between(a, b) -> float:
    """Degrees between two rotations, from the trace of R_a^T R_b (no skincli math)."""
    relative = quat_to_matrix_reference(a).T @ quat_to_matrix_reference(b)
    return float(np.degrees(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0))))


def independent_slerp(a, b, u):
    a, b = np.asarray(a, float), np.asarray(b, float)
    if np.dot(a, b) < 0:
        b = -b
    theta = np.arccos(np.clip(np.dot(a, b), -1, 1))
    return (np.sin((1 - u) * theta) * a + np.sin(u * theta) * b) / np.sin(theta)


def test_every_plotted_key_lies_on_every_plotted_curve(cat):
    from skincli.plot import draw_curves, line_data

    rows = clip_curves(cat, cat.clip("walk"), [JOINT, "pelvis"], ("step", "linear"),
                       ("euler", "quaternion"))
    lines = line_data(draw_curves(rows))
    keys = {gid: xy for gid, xy in lines.items() if gid.endswith("/keys")}
    # angle, euler x/y/z, quaternion x/y/z/w for both joints, the pelvis's translation
    assert len(keys) == 2 * (1 + 3 + 4) + 3
    for gid, points in keys.items():
        stem = gid.rsplit("/", 1)[0]
        curves = [xy for g, xy in lines.items() if g.rsplit("/", 1)[0] == stem and g != gid]
        assert len(curves) == 2, gid  # step and slerp (or linear)
        assert len(points) == 49
        for curve in curves:
            at = np.searchsorted(curve[:, 0], points[:, 0])
            np.testing.assert_array_equal(curve[at, 0], points[:, 0])  # a sample on each key
            np.testing.assert_allclose(curve[at, 1], points[:, 1], atol=1e-9, err_msg=gid)


def test_the_curves_are_the_slerp_and_the_held_keys(cat):
    clip = cat.clip("walk")
    j = cat.skeleton.index(JOINT)
    rest = cat.skeleton.rest_rotations[j]
    panel = clip_curves(cat, clip, [JOINT], ("linear", "step"))[0][0]
    series = panel.series[0]
    times, slerped = series.curves["slerp"]
    _, held = series.curves["step"]
    for k in (3, 17, 40):
        a, b = clip.rotations[k, j], clip.rotations[k + 1, j]
        for u in (0.25, 0.5):
            t = clip.times[k] + u * (clip.times[k + 1] - clip.times[k])
            i = int(np.argmin(np.abs(times - t)))
            assert times[i] == pytest.approx(t, abs=1e-12)
            assert slerped[i] == pytest.approx(angle_between(rest, independent_slerp(a, b, u)), abs=1e-6)
            assert held[i] == pytest.approx(angle_between(rest, a), abs=1e-6)
        assert series.key_values[k] == pytest.approx(angle_between(rest, a), abs=1e-6)


def test_euler_angles_turn_back_into_the_rotation():
    rng = np.random.default_rng(3)
    angles = rng.uniform(-80, 80, size=(50, 3))
    rotations = quat.from_euler(np.radians(angles), "XYZ")
    np.testing.assert_allclose(euler_xyz(rotations), angles, atol=1e-9)


def test_samples_cover_each_interval_and_hit_every_key():
    keys = np.array([0.0, 0.5, 1.0, 2.0])
    times = sample_times(keys, 0.25, 2.0, per_interval=4)
    assert times[0] == 0.25 and times[-1] == 2.0 and set(keys[1:]) <= set(times)
    assert np.all(np.diff(times) > 0) and np.diff(times).max() <= 0.25 + 1e-12


def test_a_range_of_frames_zooms_in(cat):
    clip = cat.clip("walk")
    panel = clip_curves(cat, clip, [JOINT], span=(0.0, 0.5))[0][0]
    series = panel.series[0]
    assert len(series.key_times) == 13 and series.key_times[-1] == pytest.approx(0.5)
    assert series.curves["slerp"][0].max() == pytest.approx(0.5)


def test_png_and_svg_are_written_and_the_svg_repeats_byte_for_byte(tmp_path, capsys):
    args = ("plot", "--joints", f"{JOINT},pelvis", "--interp", "step,linear", "--frames", "0:12")
    assert run(capsys, *args, "-o", tmp_path / "c.png")[0] == 0
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert run(capsys, *args, "--components", "euler", "-o", tmp_path / "a.svg")[0] == 0
    assert run(capsys, *args, "--components", "euler", "-o", tmp_path / "b.svg")[0] == 0
    assert (tmp_path / "a.svg").read_bytes() == (tmp_path / "b.svg").read_bytes()
    ids = {e.get("id") for e in ElementTree.parse(tmp_path / "a.svg").iter()}
    assert {f"{JOINT}/rotation/angle/keys", f"{JOINT}/rotation/angle/step",
            f"{JOINT}/euler/x/slerp", "pelvis/translation/y/linear"} <= ids
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.svg", "b.svg", "c.png"]


@pytest.mark.parametrize("args, code, words", [
    (("--joints", "back_left_uper"), 1, "back_left_upper"),  # the closest name is offered
    (("--joints", JOINT, "--interp", "cubic"), 2, "--interp"),
    (("--joints", JOINT, "--components", "matrix"), 2, "--components"),
    (("--joints", JOINT, "--frames", "12"), 2, "--frames"),
    (("--joints", JOINT, "-o", "x.pdf"), 2, "--output"),
    (("--joints", JOINT, "-a", "run"), 1, "walk"),
])
def test_bad_requests_are_one_line_errors(tmp_path, capsys, monkeypatch, args, code, words):
    monkeypatch.chdir(tmp_path)
    status, err = run(capsys, "plot", *args)
    assert status == code and words in err, err
    assert list(tmp_path.iterdir()) == []


def python(*args):
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT, timeout=120)


def test_without_matplotlib_the_error_names_the_extra(tmp_path):
    script = ("import sys; sys.modules['matplotlib'] = None\n"  # makes `import matplotlib` fail
              "from skincli.cli import main\n"
              f"sys.exit(main(['plot', '--joints', 'pelvis', '-o', {str(tmp_path / 'c.png')!r}]))\n")
    result = python("-c", script)
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        "skincli: error: plotting needs matplotlib: pip install 'skincli[plot]'"]
    assert not (tmp_path / "c.png").exists()


def test_help_and_the_other_commands_do_not_import_matplotlib():
    script = ("import sys\nfrom skincli.cli import cli\n"
              "for args in (['--help'], ['plot', '--help'], ['sheet', '--help']):\n"
              "    try:\n        cli.main(args, standalone_mode=False)\n"
              "    except SystemExit:\n        pass\n"
              "print('matplotlib' in sys.modules)\n")
    result = python("-c", script)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "False"
