"""Ctrl-C in the middle of writing: a long `skincli render` is sent SIGINT once its
output has started (to the process alone, and to its process group as a terminal does,
which also stops the ffmpeg encoder; and SIGTERM, as `kill` sends); it must stop with
status 130 (or 1), say so in one line, and leave the folder as it was: no partial file,
an older output untouched. The per-frame export formats are interrupted in process the
same way."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from skincli import export as export_module
from tests.conftest import ARM, ROOT

PREVIOUS = b"an earlier render that must survive"


def entry_point() -> list[str]:
    script = Path(sys.executable).with_name("skincli")
    return [str(script)] if script.exists() else [sys.executable, "-m", "skincli"]


def read_lines(stream, into: list[str]) -> threading.Thread:
    """Collect a pipe's lines in a thread (progress reports the first frame at once)."""
    def pump():
        for line in stream:
            into.append(line)
    thread = threading.Thread(target=pump, daemon=True)
    thread.start()
    return thread


@pytest.mark.slow
@pytest.mark.parametrize("output, target", [("out.mp4", "process"), ("out.mp4", "group"),
                                            ("out.gif", "group"),
                                            ("frames/%04d.png", "group"),
                                            ("out.mp4", "terminate")])
def test_sigint_during_render_leaves_nothing_partial(tmp_path, output, target):
    """target: SIGINT to the process or its group (Ctrl-C), or SIGTERM (`kill`)."""
    existing = tmp_path / "out.mp4"
    existing.write_bytes(PREVIOUS)
    # bend lasts 1 s: 2001 frames at 2000 fps, far more than render before the signal.
    command = [*entry_point(), "render", str(ARM), "-a", "bend", "--fps", "2000",
               "--size", "64x48", "-o", str(tmp_path / output)]
    env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "osmesa")}
    process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.PIPE,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    lines: list[str] = []
    reader = read_lines(process.stderr, lines)
    try:
        deadline = time.monotonic() + 120
        while not any(" frames " in line for line in lines) and process.poll() is None:
            assert time.monotonic() < deadline, "the render never started"
            time.sleep(0.05)
        assert process.poll() is None, "".join(lines)
        time.sleep(1.0)  # well into the frames (and into the encoder's output)
        if target == "group":
            os.killpg(process.pid, signal.SIGINT)
        else:
            process.send_signal(signal.SIGTERM if target == "terminate" else signal.SIGINT)
        process.wait(timeout=60)
        reader.join(timeout=10)
        stderr = "".join(lines)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    left = sorted(p.name for p in tmp_path.iterdir())
    what = f"status {process.returncode}, folder {left}, stderr:\n{stderr}"
    assert process.returncode in (130, 1), what
    assert "Traceback" not in stderr, what
    assert stderr.strip().splitlines()[-1].startswith("skincli: "), what
    assert left == ["out.mp4"], f"a partial output is left: {what}"
    assert existing.read_bytes() == PREVIOUS


def frame_files(rig, times, paths):
    from skincli.frames import Poser, Posing

    return export_module.frame_file_bytes(Poser(rig, Posing(), len(times)), times, paths)


class Interrupt(Exception):
    """Stands for the KeyboardInterrupt of Ctrl-C, raised from inside the writer."""


@pytest.mark.parametrize("suffix", [".obj", ".ply"])
def test_interrupted_frame_files_leave_nothing_and_keep_older_files(tmp_path, arm_rig, suffix):
    folder = tmp_path / "frames"
    folder.mkdir()
    older = folder / f"0001{suffix}"
    older.write_bytes(PREVIOUS)
    paths = export_module.output_paths(str(folder / f"%04d{suffix}"), 6)
    done = []

    def advance(count):
        done.append(count)
        if len(done) == 4:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        export_module.write_frame_files(paths, frame_files(arm_rig, np.linspace(0, 1, 6), paths),
                                        advance=advance)
    assert sorted(p.name for p in folder.iterdir()) == [older.name]
    assert older.read_bytes() == PREVIOUS


def test_completed_frame_files_replace_older_ones(tmp_path, arm_rig):
    paths = export_module.output_paths(str(tmp_path / "%02d.obj"), 3)
    paths[1].write_bytes(PREVIOUS)
    export_module.write_frame_files(paths, frame_files(arm_rig, np.linspace(0, 1, 3), paths))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["00.obj", "01.obj", "02.obj"]
    assert paths[1].read_bytes() != PREVIOUS and paths[1].read_text().startswith("# skincli")


def test_export_creates_no_folder_when_it_fails(tmp_path, capsys, monkeypatch):
    """A folder made for the output is removed again when the export stops."""
    from skincli.cli import main

    def fail(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(export_module, "write_npz", fail)
    status = main(["export", str(ARM), "--times", "0", "-o", str(tmp_path / "a" / "b" / "out.npz")])
    assert status == 130 and "interrupted" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name", ["out.mp4", "out.gif", "out.png", "frames/%04d.png"])
def test_a_writer_that_fails_at_the_end_leaves_nothing(tmp_path, monkeypatch, name):
    """The last step (ffmpeg finishing the file, the rename) failing must not leave the
    temporary output behind either."""
    from skincli import write

    def fail(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(write.os, "replace", fail)
    (tmp_path / "out.mp4").write_bytes(PREVIOUS)
    frames = 1 if name == "out.png" else 3
    with pytest.raises(OSError):
        with write.open_writer(tmp_path / name, 10.0, frames) as writer:
            for _ in range(frames):
                writer.write(np.full((24, 32, 3), 128, np.uint8))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.mp4"]
    assert (tmp_path / "out.mp4").read_bytes() == PREVIOUS


def test_an_interrupt_a_library_swallowed_is_raised_at_the_next_step():
    """The signal handler leaves a flag; the next Progress.advance raises again."""
    from skincli.progress import INTERRUPTED, Progress

    progress = Progress(3, quiet=True)
    progress.advance()
    INTERRUPTED.set()
    try:
        with pytest.raises(KeyboardInterrupt):
            progress.advance()
    finally:
        INTERRUPTED.clear()
    assert progress.done == 1


def test_an_interrupt_python_wrapped_in_another_error_is_still_an_interrupt(capsys, monkeypatch):
    """Ctrl-C inside a class body being built during an import reaches skincli as a
    RuntimeError ("Error calling __set_name__"); the flag the handler set decides."""
    from skincli import run
    from skincli.cli import main
    from skincli.progress import INTERRUPTED

    def interrupted_import(*args, **kwargs):
        INTERRUPTED.set()
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as interrupt:
            raise RuntimeError("Error calling __set_name__") from interrupt

    monkeypatch.setattr(run, "load_rig", interrupted_import)
    try:
        status = main(["inspect", str(ARM)])
    finally:
        INTERRUPTED.clear()
    assert status == 130
    assert capsys.readouterr().err.splitlines() == ["skincli: interrupted"]


def catches_sigterm(pid: int) -> bool:
    """Whether the process has a handler for SIGTERM (its SigCgt mask in /proc)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt:"))
    return bool(int(caught, 16) >> (signal.SIGTERM - 1) & 1)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.1, 0.3, 0.6, 1.0, 2.0])
def test_ctrl_c_at_any_moment_of_a_parallel_render_prints_one_line(tmp_path, delay):
    """Ctrl-C to the whole process group of `render --jobs 2` while the fork server is
    still importing pyrender, while workers start, or while they render: the only line is
    `skincli: interrupted` (no traceback from any process) and nothing is left."""
    from tests.helpers import processes_with_env

    tag = f"skincli-interrupt-{os.getpid()}-{delay}"
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa", "SKINCLI_TEST_TAG": tag}
    command = [*entry_point(), "-q", "render", "--fps", "240", "--size", "64x48", "--jobs", "2",
               "-o", str(tmp_path / "out.mp4")]
    process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        # Python's own start-up (before any skincli code runs) answers Ctrl-C with its
        # traceback, as every Python program does; on a loaded machine it can take longer
        # than the shortest delay. The delays count from skincli's first line, which
        # catches SIGTERM (Python's start-up does not).
        deadline = time.monotonic() + 60
        while not catches_sigterm(process.pid) and process.poll() is None:
            assert time.monotonic() < deadline, "skincli never started"
            time.sleep(0.005)
        time.sleep(delay)  # the moment of the interrupt is what this test varies
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGINT)
        _, stderr = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    if process.returncode == 0:
        pytest.skip(f"the render finished within {delay} s")  # a very fast machine
    assert process.returncode == 130, stderr
    assert stderr.splitlines() == ["skincli: interrupted"], stderr
    deadline = time.monotonic() + 10
    while processes_with_env(tag) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert processes_with_env(tag) == []
    assert list(tmp_path.iterdir()) == []
