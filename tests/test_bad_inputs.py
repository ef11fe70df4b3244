"""Every broken input in tests/data/bad/ (see its manifest.json, written by make_bad.py):
`skincli inspect --check --json` must report the case's code, severity and place;
`skincli export` must exit 1 with one line naming the file (no traceback) and leave the
output folder as it was; warnings must be printed once and refused under --strict. The
cases run through ``cli.main`` in this process (as the entry point calls it: a few
hundred subprocesses took minutes); a sample of every kind runs through the real
command too and must say the same bytes. In process, reading any of them stays within a
few MB: declared sizes are refused before anything is allocated."""

from __future__ import annotations

import contextlib
import io
import json
import os
import subprocess
import sys
import tracemalloc
import warnings
from pathlib import Path

import numpy as np
import pytest

import skincli
from skincli.cli import main
from skincli.errors import SkincliError
from tests.conftest import ARM, ROOT

BAD = ROOT / "tests" / "data" / "bad"
MANIFEST = json.loads((BAD / "manifest.json").read_text())
# Native rig parts replace one file of tests/data/arm; other files are rigs themselves.
PART_OPTIONS = {".skel": "--skeleton-file", ".anim": "--animation-file", ".weights": "--weights",
                ".obj": "--mesh"}
PREVIOUS = b"an earlier export that must survive"


def rig_arguments(entry) -> list[str]:
    path = BAD / entry["file"]
    option = PART_OPTIONS.get(path.suffix)
    return [str(ARM), option, str(path)] if option else [str(path)]


def entry_point() -> list[str]:
    script = Path(sys.executable).with_name("skincli")
    return [str(script)] if script.exists() else [sys.executable, "-m", "skincli"]


def run(*args) -> subprocess.CompletedProcess:
    return subprocess.run([*entry_point(), *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=120, env={**os.environ, "PYTHONWARNINGS": "error::RuntimeWarning"})


def run_here(*args) -> subprocess.CompletedProcess:
    """`skincli ARGS` through ``main`` in this process, its output captured; a numpy
    RuntimeWarning is an error, as ``run`` makes it in the command."""
    out, err = io.StringIO(), io.StringIO()
    with warnings.catch_warnings(), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        warnings.simplefilter("error", RuntimeWarning)
        status = main([str(arg) for arg in args])
    return subprocess.CompletedProcess(args, status, out.getvalue(), err.getvalue())


def place_matches(reported, expected) -> bool:
    """An expected place is the reported one or its start ("line 23" of "line 23 column 4")."""
    return expected is None or reported == expected or (reported or "").startswith(expected + " ")


def case_runs(entry, root: Path, runner) -> dict:
    """One case's runs: {run name: (result, its output folder or None)}; the export runs
    start from a folder holding an earlier export."""
    rig = rig_arguments(entry)
    runs = {"check": (["inspect", "--check", "--json", *rig], None)}
    for name, strict in (("export", []), ("strict", ["--strict"])):
        if name == "strict" and entry["severity"] not in ("warning", "note"):
            continue
        out = root / entry["file"] / name
        out.mkdir(parents=True)
        (out / "out.npz").write_bytes(PREVIOUS)
        runs[name] = ([*strict, "export", *rig, "--times", "0", "-o", str(out / "out.npz")], out)
    return {name: (runner(*args), out) for name, (args, out) in runs.items()}


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Every case's runs in this process: {file: {run name: (result, out folder)}}."""
    root = tmp_path_factory.mktemp("bad")
    return {entry["file"]: case_runs(entry, root, run_here) for entry in MANIFEST}


def sample(entries) -> list:
    """The first case of each severity, and the first error of each kind of file."""
    chosen = {}
    for entry in entries:
        kinds = [entry["severity"]]
        if entry["severity"] == "error":
            kinds.append(Path(entry["file"]).suffix)
        for kind in kinds:
            chosen.setdefault(kind, entry)
    return list({entry["file"]: entry for entry in chosen.values()}.values())


SAMPLE = sample(MANIFEST)


def ids(entries):
    return [entry["file"] for entry in entries]


ERRORS = [e for e in MANIFEST if e["severity"] == "error"]
WARNINGS = [e for e in MANIFEST if e["severity"] == "warning"]
NOTES = [e for e in MANIFEST if e["severity"] == "note"]
FINE = [e for e in MANIFEST if e["severity"] == "ok"]


def test_manifest_lists_every_file_once_and_make_bad_rebuilds_them(tmp_path):
    listed = {entry["file"] for entry in MANIFEST}
    assert len(listed) == len(MANIFEST)
    on_disk = {p.name for p in BAD.iterdir()} - {"manifest.json", "make_bad.py", "__pycache__"}
    assert on_disk == listed
    sys.path.insert(0, str(BAD))
    try:
        import make_bad
    finally:
        sys.path.remove(str(BAD))
    make_bad.write_all(tmp_path)
    for name in listed | {"manifest.json"}:
        assert (tmp_path / name).read_bytes() == (BAD / name).read_bytes(), name


def one_error_line(result, entry) -> str:
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    line = lines[0]
    assert "Traceback" not in result.stderr
    assert line.startswith(f"skincli: error: {BAD / entry['file']}"), line
    if entry["place"]:
        assert f"{BAD / entry['file']}:{entry['place']}" in line, line
    return line


def untouched(out: Path) -> None:
    assert [p.name for p in out.iterdir()] == ["out.npz"], "a partial output is left"
    assert (out / "out.npz").read_bytes() == PREVIOUS


@pytest.mark.parametrize("entry", ERRORS, ids=ids(ERRORS))
def test_inspect_check_reports_the_error_as_a_finding(results, entry):
    result, _ = results[entry["file"]]["check"]
    assert result.returncode == 1, result.stderr
    one_error_line(result, entry)
    report = json.loads(result.stdout)
    errors = [f for f in report["findings"] if f["severity"] == "error"]
    assert len(errors) == 1
    assert errors[0]["code"] == entry["code"], errors[0]
    assert errors[0]["file"] == str(BAD / entry["file"])
    assert place_matches(errors[0]["place"], entry["place"]), errors[0]


@pytest.mark.parametrize("entry", ERRORS, ids=ids(ERRORS))
def test_export_refuses_with_one_line_and_writes_nothing(results, entry):
    result, out = results[entry["file"]]["export"]
    check, _ = results[entry["file"]]["check"]
    assert result.returncode == 1, result.stderr
    assert one_error_line(result, entry) == check.stderr.strip()
    untouched(out)


@pytest.mark.parametrize("entry", WARNINGS, ids=ids(WARNINGS))
def test_warnings_are_listed_printed_once_and_refused_under_strict(results, entry):
    runs = results[entry["file"]]
    check, _ = runs["check"]
    assert check.returncode == 0, check.stderr
    findings = json.loads(check.stdout)["findings"]
    assert [(f["severity"], f["code"]) for f in findings] == [("warning", entry["code"])]
    assert place_matches(findings[0]["place"], entry["place"])
    exported, out = runs["export"]
    assert exported.returncode == 0, exported.stderr
    warned = [line for line in exported.stderr.splitlines() if line.startswith("skincli: warning")]
    assert len(warned) == 1 and warned[0].endswith(f"[{entry['code']}]"), exported.stderr
    assert (out / "out.npz").read_bytes() != PREVIOUS
    strict, out = runs["strict"]
    assert strict.returncode == 1
    lines = strict.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("skincli: error: ") and "--strict" in lines[0]
    assert entry["code"] in lines[0]
    untouched(out)


@pytest.mark.parametrize("entry", FINE, ids=ids(FINE))
def test_repairs_that_need_no_word_read_silently(results, entry):
    runs = results[entry["file"]]
    check, _ = runs["check"]
    assert check.returncode == 0 and json.loads(check.stdout)["findings"] == []
    exported, out = runs["export"]
    assert exported.returncode == 0 and exported.stderr.strip() == f"wrote {out / 'out.npz'}"


@pytest.mark.parametrize("entry", NOTES, ids=ids(NOTES))
def test_notes_are_listed_by_check_and_refused_by_nothing(results, entry):
    runs = results[entry["file"]]
    check, _ = runs["check"]
    assert check.returncode == 0, check.stderr
    findings = json.loads(check.stdout)["findings"]
    assert [(f["severity"], f["code"]) for f in findings] == [("note", entry["code"])]
    assert place_matches(findings[0]["place"], entry["place"])
    for name in ("export", "strict"):
        result, out = runs[name]
        assert result.returncode == 0 and result.stderr.strip() == f"wrote {out / 'out.npz'}"


@pytest.mark.slow  # a subprocess per run
@pytest.mark.parametrize("entry", SAMPLE, ids=ids(SAMPLE))
def test_the_command_says_what_main_says_in_process(results, tmp_path, entry):
    """The real entry point (its own interpreter, warnings as errors) gives the same
    status, stdout and stderr, and leaves the same files, as the in-process runs."""
    for name, (command, out) in case_runs(entry, tmp_path, run).items():
        here, here_out = results[entry["file"]][name]
        same = [(r.returncode, r.stdout, r.stderr.replace(str(folder), "OUT") if folder else r.stderr)
                for r, folder in ((command, out), (here, here_out))]
        assert same[0] == same[1], name
        if out is not None:
            assert sorted(os.listdir(out)) == sorted(os.listdir(here_out)) == ["out.npz"]
            if command.returncode == 0:
                with np.load(out / "out.npz") as written, np.load(here_out / "out.npz") as there:
                    assert sorted(written) == sorted(there)
                    for key in written:
                        np.testing.assert_array_equal(written[key], there[key])
            else:
                assert (out / "out.npz").read_bytes() == PREVIOUS


def test_check_prints_a_note_and_says_there_is_no_problem(capsys):
    skeleton = BAD / "skel_child_first.skel"
    status = main(["inspect", "--check", str(ARM), "--skeleton-file", str(skeleton)])
    lines = capsys.readouterr().out.strip().splitlines()
    assert status in (0, None)
    assert lines[0].startswith(f"note: {skeleton}: joints are not listed parents first")
    assert "wrist, elbow" not in lines[0] and "shoulder, elbow, wrist" in lines[0]
    assert lines[0].endswith("[SKELETON_REORDERED]") and lines[1].endswith("no problems found")


def load_case(entry):
    path = BAD / entry["file"]
    option = PART_OPTIONS.get(path.suffix)
    if option is None:
        return skincli.load(path)
    part = {"--skeleton-file": "skeleton", "--animation-file": "animations", "--weights": "weights",
            "--mesh": "mesh"}[option]
    return skincli.load(ARM, **{part: [path] if part == "animations" else path})


@pytest.mark.parametrize("entry", ERRORS, ids=ids(ERRORS))
def test_refused_before_allocating(entry):
    """The files are a few kB: a reader that allocates 32 MB on one of them trusted a
    declared size it should have refused (numpy reports its buffers to tracemalloc)."""
    tracemalloc.start()
    try:
        with pytest.raises(SkincliError) as caught:
            load_case(entry)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert caught.value.code == entry["code"]
    assert peak < 32 * 2**20, f"{peak / 2**20:.0f} MB allocated"



def test_check_lists_the_warnings_found_before_the_error(capsys):
    skeleton, animation = BAD / "skel_quaternion_non_unit.skel", BAD / "anim_nan.anim"
    status = main(["inspect", "--check", "--json", str(ARM), "--skeleton-file", str(skeleton),
                   "--animation-file", str(animation)])
    captured = capsys.readouterr()
    findings = json.loads(captured.out)["findings"]
    assert status == 1
    assert [(f["severity"], f["code"], f["file"]) for f in findings] == [
        ("warning", "QUATERNION_NON_UNIT", str(skeleton)),
        ("error", "ACCESSOR_NON_FINITE", str(animation))]
    assert captured.err.strip().splitlines() == [
        f"skincli: error: {animation}:line 8: NaN or infinite value"]


def test_strict_check_lists_the_warnings_and_fails(capsys):
    path = BAD / "weights_off_one.gltf"
    status = main(["--strict", "inspect", "--check", "--json", str(path)])
    captured = capsys.readouterr()
    assert status == 1
    assert [f["code"] for f in json.loads(captured.out)["findings"]] == [
        "ACCESSOR_WEIGHTS_NON_NORMALIZED"]
    assert len(captured.err.strip().splitlines()) == 1 and "(--strict)" in captured.err



# ---------------------------------------------------------------- rigs built in Python


def test_check_rig_refuses_a_clip_for_another_skeleton(arm_rig):
    from skincli import validate
    from skincli.model import Clip

    clip = arm_rig.animations[0]
    arm_rig.animations.append(Clip("short", clip.times, clip.translations[:, :2],
                                   clip.rotations[:, :2], fps=clip.fps))
    with pytest.raises(SkincliError) as caught:
        validate.check_rig(arm_rig)
    assert caught.value.code == "ANIMATION_JOINT_COUNT_MISMATCH"
    assert caught.value.finding.place == "animation 'short'"


def test_check_rig_repairs_weights_and_rotations_with_one_warning_each(arm_rig):
    import numpy as np

    from skincli import validate

    arm_rig.skin.weights = arm_rig.skin.weights * 2.0
    arm_rig.skeleton.rest_rotations = arm_rig.skeleton.rest_rotations * 3.0
    validate.check_rig(arm_rig)
    np.testing.assert_allclose(arm_rig.skin.weights.sum(axis=1), 1.0)
    np.testing.assert_allclose(np.linalg.norm(arm_rig.skeleton.rest_rotations, axis=1), 1.0)
    assert sorted(f.code for f in arm_rig.findings) == ["ACCESSOR_WEIGHTS_NON_NORMALIZED",
                                                        "QUATERNION_NON_UNIT"]


def test_check_rig_leaves_cubic_spline_rotations_raw(arm_rig):
    import numpy as np

    from skincli import validate
    from skincli.model import CUBICSPLINE, ROTATION

    clip = arm_rig.animations[0]
    clip.interpolation[:, ROTATION] = CUBICSPLINE
    clip.rotations = clip.rotations * 2.0  # raw spline values, normalized after sampling
    raw = clip.rotations.copy()
    validate.check_rig(arm_rig)
    np.testing.assert_array_equal(clip.rotations, raw)
    assert arm_rig.findings == []


def test_check_rig_refuses_a_singular_inverse_bind(arm_rig):
    from skincli import validate

    arm_rig.skin.inverse_bind[2, :3, :3] = 0.0
    with pytest.raises(SkincliError) as caught:
        validate.check_rig(arm_rig)
    assert caught.value.code == "SKIN_IBM_SINGULAR" and caught.value.finding.place == "bone 2"


# ---------------------------------------------------------------- the machine, not the input

# Imported at start-up through PYTHONPATH: makes loading one shared library fail, as on a
# machine without it.
HIDE_LIBRARY = '''
import ctypes, os
_hidden = os.environ["SKINCLI_TEST_HIDE_LIBRARY"]
_load = ctypes.CDLL.__init__
def _refuse(self, name, *args, **kwargs):
    if name and _hidden in os.path.basename(str(name)):
        raise OSError(f"{name}: cannot open shared object file: No such file or directory")
    _load(self, name, *args, **kwargs)
ctypes.CDLL.__init__ = _refuse
'''


def render_with(tmp_path, env, *options):
    out = tmp_path / "out"
    out.mkdir()
    result = subprocess.run([*entry_point(), "render", str(ARM), "--frames", "0", "--size", "32x24",
                             *options, "-o", str(out / "pose.mp4")], capture_output=True,
                            text=True, cwd=ROOT, timeout=120, env={**os.environ, **env})
    return result, out


def one_line(result) -> str:
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 1 and len(lines) == 1, result.stderr
    assert lines[0].startswith("skincli: error: ") and "Traceback" not in result.stderr
    return lines[0]


@pytest.mark.parametrize("backend, library, package", [("osmesa", "OSMesa", "libosmesa6"),
                                                       ("egl", "EGL", "libegl1")])
def test_missing_opengl_library_names_the_package(tmp_path, backend, library, package):
    (tmp_path / "sitecustomize.py").write_text(HIDE_LIBRARY)
    env = {"PYTHONPATH": str(tmp_path), "SKINCLI_TEST_HIDE_LIBRARY": library,
           "PYOPENGL_PLATFORM": backend}
    result, out = render_with(tmp_path, env, "--backend", backend)
    line = one_line(result)
    assert package in line and library in line, line
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("program", ["missing", "broken"])
def test_missing_or_broken_ffmpeg_is_named_before_rendering(tmp_path, program):
    exe = tmp_path / "ffmpeg"
    if program == "broken":
        exe.write_text("#!/bin/sh\necho 'ffmpeg: cannot execute binary file' >&2\nexit 126\n")
        exe.chmod(0o755)
    result, out = render_with(tmp_path, {"IMAGEIO_FFMPEG_EXE": str(exe)})
    line = one_line(result)
    assert "ffmpeg" in line and "imageio-ffmpeg" in line, line
    assert list(out.iterdir()) == []


@pytest.mark.parametrize("name", ["pose.png", "clip.gif", "clip.mp4", "frames/%04d.png"])
def test_unwritable_render_output_is_refused_before_loading(tmp_path, name):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    # The rig does not exist either: the output must be refused first.
    result = subprocess.run([*entry_point(), "render", str(tmp_path / "no_rig"), "-o",
                             str(blocker / name)], capture_output=True, text=True, cwd=ROOT,
                            timeout=120)
    line = one_line(result)
    assert str(blocker) in line and "no_rig" not in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]
