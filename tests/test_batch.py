"""skincli batch: a small job list (3 rigs x 2 clips: the native arm, the Fox glTF and a
BVH walk) on the local process pool and on a Dask LocalCluster of two workers gives the
same PNG bytes and the same video frames as running each job with `skincli render`; a
worker killed mid-part costs only that part; a rerun renders nothing; bad rows fail
alone. Tiny pictures (64x48) and few frames: the machine has two cores. The faults of
issue 19 are in test_batch_faults.py, scale in test_batch_scale.py."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from skincli import batch as batch_module
from skincli.cli import main
from tests.batch_helpers import (ARM_JOBS, PARTS, SHARED_JOBS, SIZE, TWIST, TWIST_JOBS, WALK,
                                 assert_nothing_stray, assert_same_outputs, batch_command,
                                 fault_environment, markers, render_by_hand, report, run_batch,
                                 run_subprocess, video_frames, write_csv, write_jsonl)
from tests.conftest import ARM, SHARED
from tests.helpers import processes_with_env


def needs_dask():
    pytest.importorskip("distributed", reason="Dask distributed (skincli[dask]) is not installed")


def parsed_jobs(job_list: Path, outdir: Path, defaults: dict | None = None):
    """The jobs of a list as a batch into ``outdir`` sees them once checked: names,
    requests, input hashes, keys."""
    from skincli.batch.checks import check_jobs
    from skincli.batch.joblist import identify
    from skincli.commands.rows import parse_row

    jobs = batch_module.read_jobs(job_list, defaults)
    base = job_list.resolve().parent
    identify(jobs, base, outdir)
    check_jobs(jobs, parse_row, batch_module.Hasher({}), False, base, outdir)
    return jobs


@pytest.fixture(scope="module")
def references(tmp_path_factory):
    """Every job of this file rendered by hand once, shared by the tests."""
    folder = tmp_path_factory.mktemp("by-hand")
    render_by_hand({**ARM_JOBS, **TWIST_JOBS}, folder)
    if SHARED.is_dir():
        render_by_hand(SHARED_JOBS, folder)
    return folder


# ----------------------------------------------------------------------------------------
# Same results as by hand


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["local", "dask"])
def test_batch_matches_rendering_each_job_by_hand(tmp_path, references, engine, shared):
    """3 rigs x 2 clips, one of them glTF and one BVH; CSV for one engine, JSON Lines for
    the other."""
    if engine == "dask":
        needs_dask()
    jobs = {**ARM_JOBS, **SHARED_JOBS}
    writer = write_csv if engine == "local" else write_jsonl
    job_list = writer(tmp_path / ("jobs.csv" if engine == "local" else "jobs.jsonl"), jobs)
    outdir = tmp_path / "out"
    assert run_batch(job_list, outdir, "--engine", engine, "--workers", 2) == 0
    summary = report(outdir)["summary"]
    assert summary["done"] == len(jobs) and summary["failed"] == 0
    assert_same_outputs(jobs, outdir, references)
    assert_nothing_stray(outdir)
    manifest = json.loads((outdir / "manifest.json").read_text())["jobs"]
    for name, (_, cols) in jobs.items():
        entry = manifest[name]
        assert entry["state"] == "done"
        for output, (sha, size, _) in entry["outputs"].items():
            assert batch_module.file_sha256(outdir / output) == sha
            assert os.path.getsize(outdir / output) == size
            assert output.startswith(cols["output"].rstrip("/"))


@pytest.mark.slow
def test_other_outputs_commands_and_options_match_by_hand_too(tmp_path, references):
    """A GIF, dual-quaternion skinning and a side view on the twist rig (no ../shared),
    a weights picture and an export, each beside the same command run by hand."""
    jobs = {**TWIST_JOBS,
            "weights": (TWIST, {"command": "weights", "dominant": "true", "output": "weights.png"}),
            "export": (TWIST, {"command": "export", "animation": "bend", "frames": "0:4",
                               "skinning": "dqs", "output": "bend.npz"})}
    job_list = write_csv(tmp_path / "jobs.csv", jobs)
    assert run_batch(job_list, tmp_path / "out", "--workers", 2) == 0
    assert_same_outputs(TWIST_JOBS, tmp_path / "out", references)
    hand = tmp_path / "hand"
    assert main(["-q", "weights", str(TWIST), "--dominant", "--size", SIZE, "-o", str(hand / "w.png")]) == 0
    assert (tmp_path / "out" / "weights.png").read_bytes() == (hand / "w.png").read_bytes()
    assert main(["-q", "export", str(TWIST), "--animation", "bend", "--frames", "0:4",
                 "--skinning", "dqs", "-o", str(hand / "bend.npz")]) == 0
    ours, theirs = np.load(tmp_path / "out" / "bend.npz"), np.load(hand / "bend.npz")
    assert sorted(ours.files) == sorted(theirs.files)
    for name in ours.files:
        np.testing.assert_array_equal(ours[name], theirs[name])


# ----------------------------------------------------------------------------------------
# Losing a worker, resuming, rerunning


@pytest.mark.slow
@pytest.mark.parametrize("engine", ["local", "dask"])
def test_a_worker_killed_mid_part_costs_only_that_part(tmp_path, references, engine):
    """The first part rendered ends its worker process abruptly, once (a marker file
    says it happened; the fault comes from tests/faults, not from skincli); the part runs
    again elsewhere and every output is right."""
    if engine == "dask":
        needs_dask()
    marker = tmp_path / "killed"
    jobs = {**ARM_JOBS, **TWIST_JOBS}
    job_list = write_csv(tmp_path / "jobs.csv", jobs)
    outdir = tmp_path / "out"
    done = run_subprocess(batch_command(job_list, outdir, "--engine", engine, "--workers", 2, "--quiet"),
                          fault_environment(f"write_part:exit:{marker}:1"))
    assert done.returncode == 0, done.stderr
    assert len(markers(marker)) == 1
    result = report(outdir)
    assert result["summary"]["done"] == len(jobs)
    assert sum(job["retried"] for job in result["jobs"]) == 1
    (lost,) = [a for job in result["jobs"] for a in job["attempts"] if a["status"] != "done"]
    assert lost["status"] == "lost" and lost["task"].startswith("part") and lost["host"]
    assert_same_outputs(jobs, outdir, references)
    assert_nothing_stray(outdir)


def test_a_part_that_keeps_killing_its_worker_fails_its_job_after_the_retries(tmp_path):
    marker = tmp_path / "killed"
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-bend": ARM_JOBS["arm-bend"]})
    outdir = tmp_path / "out"
    done = run_subprocess(batch_command(job_list, outdir, "--workers", 1, "--retries", 1, "--quiet"),
                          fault_environment(f"write_part:exit:{marker}:10"))
    assert done.returncode == 1
    (job,) = report(outdir)["jobs"]
    assert job["state"] == "failed" and job["retried"] == 2
    assert "worker process died" in job["error"] and "tried 2 times" in job["error"]
    assert job["error"].startswith("line 2: ")
    assert len(markers(marker)) == 2  # one retry budget: 1 + 1 attempts, no more
    assert not (outdir / "arm-bend").exists()
    assert_nothing_stray(outdir)


@pytest.mark.slow
def test_rerunning_a_finished_batch_renders_nothing_and_redoes_what_changed(tmp_path, references):
    jobs = {**ARM_JOBS, **TWIST_JOBS}
    job_list = write_csv(tmp_path / "jobs.csv", jobs)
    outdir = tmp_path / "out"
    assert run_batch(job_list, outdir, "--workers", 2) == 0
    # Every output and poster (the report, manifest and gallery are rewritten by each run).
    written = {p: p.stat().st_mtime_ns for p in outdir.rglob("*")
               if p.is_file() and p.suffix != ".json" and p.name != "index.html"}

    assert run_batch(job_list, outdir, "--workers", 2) == 0
    again = report(outdir)
    assert again["summary"]["skipped"] == len(jobs) and again["summary"]["frames_rendered"] == 0
    assert {p: p.stat().st_mtime_ns for p in written} == written  # nothing rewritten

    # A frame deleted, another job's parameters changed: those two run, the rest skip.
    (outdir / "arm-bend" / "0007.png").unlink()
    changed = dict(jobs)
    changed["twist-twist"] = (TWIST, {**TWIST_JOBS["twist-twist"][1], "frames": "0:10"})
    write_csv(job_list, changed)
    assert run_batch(job_list, outdir, "--workers", 2) == 0
    states = {job["name"]: job["state"] for job in report(outdir)["jobs"]}
    assert states == {"arm-bend": "done", "arm-wave": "skipped", "twist-twist": "done",
                      "twist-bend": "skipped"}
    assert_same_outputs(ARM_JOBS, outdir, references)
    assert len(video_frames(outdir / "twist.gif")) == 11


@pytest.mark.slow
def test_ctrl_c_stops_the_workers_and_a_rerun_finishes_from_the_parts(tmp_path, references):
    import signal
    import subprocess
    import sys
    import time
    import uuid

    job_list = write_csv(tmp_path / "jobs.csv", {"long": (ARM, {"animation": "bend", "fps": "400",
                                                                "output": "long.mp4"})})
    outdir = tmp_path / "out"
    tag = uuid.uuid4().hex
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa", "SKINCLI_TEST_TAG": tag}
    command = [str(Path(sys.executable).with_name("skincli")), "batch", str(job_list), "-o", str(outdir),
               "-D", f"size={SIZE}", "--workers", "2"]
    process = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                               text=True, start_new_session=True)
    deadline = time.monotonic() + 60
    while not list(outdir.glob(f"{PARTS}/*/*.npy")) and time.monotonic() < deadline:
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGINT)  # a terminal's Ctrl-C
    _, err = process.communicate(timeout=60)
    assert process.returncode == 130 and "interrupted" in err and "Traceback" not in err
    deadline = time.monotonic() + 10
    while processes_with_env(tag) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert processes_with_env(tag) == []
    assert sorted(p.name for p in outdir.iterdir()) == [PARTS, "index.html", "manifest.json",
                                                       "report.json"]
    manifest = json.loads((outdir / "manifest.json").read_text())
    assert manifest["jobs"]["long"]["state"] == "interrupted"
    assert report(outdir)["jobs"][0]["state"] == "interrupted"

    assert run_batch(job_list, outdir, "--workers", 2) == 0
    (job,) = report(outdir)["jobs"]
    assert job["state"] == "done" and job["frames"] == 401 and job["frames_rendered"] < 401
    assert len(video_frames(outdir / "long.mp4")) == 401
    assert_nothing_stray(outdir)


def test_parts_left_by_an_interrupted_run_are_not_rendered_again(tmp_path, references):
    """A part file already in the job's parts folder (from a run that stopped) is used
    as it is: here it holds marked frames, which show up in the output."""
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-bend": ARM_JOBS["arm-bend"]})
    outdir = tmp_path / "out"
    (job,) = parsed_jobs(job_list, outdir, {"size": SIZE})
    parts = outdir / PARTS / job.key[:24]
    parts.mkdir(parents=True)
    marked = np.full((32, 48, 64, 3), 7, np.uint8)
    np.save(parts / "000000-000032.npy", marked)
    assert run_batch(job_list, outdir, "--workers", 1) == 0
    result = report(outdir)["jobs"][0]
    assert result["frames"] == 41 and result["frames_rendered"] == 9
    from PIL import Image

    assert (np.asarray(Image.open(outdir / "arm-bend" / "0031.png")) == 7).all()
    ours = (outdir / "arm-bend" / "0032.png").read_bytes()
    assert ours == (references / "arm-bend" / "0032.png").read_bytes()
    assert_nothing_stray(outdir)


# ----------------------------------------------------------------------------------------
# Bad rows, the report


def test_bad_rows_fail_alone_with_their_first_error_line(tmp_path, capsys):
    job_list = tmp_path / "jobs.jsonl"
    rows = [
        {"name": "good", "rig": str(ARM), "animation": "wave", "output": "good.gif"},
        {"name": "missing", "rig": "no/such/rig", "output": "missing.mp4"},
        {"name": "unknown", "rig": str(ARM), "colour": "red", "output": "unknown.mp4"},
        {"name": "bad-size", "rig": str(ARM), "size": "huge", "output": "bad-size.mp4"},
        {"name": "clip", "rig": str(ARM), "animation": "dance", "output": "clip.mp4"},
        {"name": "dupe", "rig": str(ARM), "output": "good.gif"},
    ]
    job_list.write_text("\n".join(json.dumps(r) for r in rows) + "\n{not json\n")
    outdir = tmp_path / "out"
    code = main(["batch", str(job_list), "-o", str(outdir), "--quiet", "--workers", "1",
                 "-D", "size=32x24"])
    captured = capsys.readouterr()
    assert code == 1 and "skincli: error:" in captured.err and "6 of 7 jobs failed" in captured.err
    errors = {job["name"]: job["error"] for job in report(outdir)["jobs"]}
    assert errors["good"] is None and (outdir / "good.gif").is_file()
    assert "no such file" in errors["missing"] and "no/such/rig" in errors["missing"]
    assert "unknown column 'colour'" in errors["unknown"]
    assert "--size" in errors["bad-size"] and "huge" in errors["bad-size"]
    assert "dance" in errors["clip"]
    assert "same output" in errors["dupe"] and "line 1" in errors["dupe"]
    assert "line 7" in errors["job-7"] and "not JSON" in errors["job-7"]
    # The table on stdout names each job and its state, the first error line for failures.
    for name in errors:
        assert name in captured.out
    assert "unknown column 'colour'" in captured.out
    assert not any(p.name.endswith(".mp4") for p in outdir.iterdir())


def test_columns_become_the_commands_options(tmp_path):
    """Flags take true/false, repeated options a list, paths are the job list's."""
    from skincli.commands.rows import command_arguments, command_of

    command = command_of("render")
    fields = {"rig": "rigs/arm", "loop": "yes", "antialias": False, "skeleton": "0",
              "animation-file": ["a.anim", "b.anim"], "max-influences": 2, "camera": "side"}
    arguments = command_arguments(command, "render", fields, tmp_path)
    assert arguments[0] == str(tmp_path / "rigs" / "arm")
    assert "--loop" in arguments and "--skeleton" not in arguments
    # A value option given a yes/no word: the command reads antialias false as off.
    (tmp_path / "rigs" / "arm").mkdir(parents=True)
    for name in ("a.anim", "b.anim"):
        (tmp_path / name).touch()
    parsed = command.make_context("render", list(arguments)).params
    assert parsed["antialias"] == "off" and parsed["loop"] is True
    files = [arguments[i + 1] for i, a in enumerate(arguments) if a == "--animation-file"]
    assert files == [str(tmp_path / "a.anim"), str(tmp_path / "b.anim")]
    assert arguments[arguments.index("--max-influences") + 1] == "2"
    with pytest.raises(batch_module.SkincliError, match="did you mean max-influences"):
        command_arguments(command, "render", {"max-influence": 2}, tmp_path)
    with pytest.raises(batch_module.SkincliError, match="cannot be set per job"):
        command_arguments(command, "render", {"jobs": 2}, tmp_path)


def test_csv_rows_skip_comments_and_take_defaults(tmp_path):
    job_list = tmp_path / "jobs.csv"
    job_list.write_text("name,size,fps\n# a comment row\na,,30\n\nb,64x48,\nc,1,2,3\n")
    jobs = batch_module.read_jobs(job_list, {"size": "32x24", "loop": "true"})
    assert [j.place for j in jobs] == ["line 3", "line 5", "line 6"]
    assert jobs[0].fields == {"name": "a", "size": "32x24", "fps": "30", "loop": "true"}
    assert jobs[1].fields == {"name": "b", "size": "64x48", "loop": "true"}
    assert "header names 3 columns" in jobs[2].error


def test_input_hash_follows_the_rig_files_bytes(tmp_path):
    import shutil

    rig = tmp_path / "arm"
    shutil.copytree(ARM, rig)
    job_list = write_csv(tmp_path / "jobs.csv", {"a": (rig, {"output": "a.mp4"})})

    def key():
        (job,) = parsed_jobs(job_list, tmp_path / "out")
        return job.key

    first = key()
    assert key() == first
    weights = next(rig.glob("*.weights"))
    weights.write_text(weights.read_text() + "\n")
    assert key() != first


def test_a_second_batch_on_the_same_folder_is_refused(tmp_path, capsys):
    outdir = tmp_path / "out"
    outdir.mkdir()
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-wave": ARM_JOBS["arm-wave"]})
    with batch_module.Lock(outdir):
        assert run_batch(job_list, outdir) == 1
    assert "another skincli batch" in capsys.readouterr().err
    assert not (outdir / "report.json").exists()  # the refused batch wrote nothing


def test_progress_reports_jobs_frames_rate_and_time_left(tmp_path, capsys):
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-wave": ARM_JOBS["arm-wave"]})
    assert main(["batch", str(job_list), "-o", str(tmp_path / "out"), "--workers", "1",
                 "-D", "size=32x24"]) == 0
    captured = capsys.readouterr()
    last = [line for line in captured.err.splitlines() if line.startswith("batch:")][-1]
    assert "jobs 1/1" in last and "frames 3" in last and "frames/s" in last and "left" in last
    assert "1 done, 0 skipped, 0 failed of 1 jobs" in captured.out


def test_dask_needs_the_engine_option_for_a_scheduler(tmp_path, capsys):
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-wave": ARM_JOBS["arm-wave"]})
    assert main(["batch", str(job_list), "-o", str(tmp_path), "--scheduler", "tcp://x:1"]) == 2
    assert "need --engine dask" in capsys.readouterr().err


def test_report_for_a_rig_without_mesh_says_skeleton(tmp_path, shared):
    """A BVH renders its skeleton (render's own note is not printed under batch)."""
    job_list = write_csv(tmp_path / "jobs.csv", {"bvh": (WALK, {"frames": "0:8", "output": "b.gif"})})
    assert run_batch(job_list, tmp_path / "out", "--workers", 1) == 0
    assert report(tmp_path / "out")["jobs"][0]["frames"] == 3  # 8 keys at 120 Hz, a GIF at 30
    assert os.path.getsize(tmp_path / "out" / "b.gif") > 0


@pytest.mark.slow
def test_a_scheduler_and_workers_started_with_the_dask_commands(tmp_path, references):
    """docs/batch.md's cluster recipe on loopback: `dask scheduler`, `dask worker ...
    --nworkers 2 --nthreads 1`, then `skincli batch --engine dask --scheduler`."""
    needs_dask()
    import socket
    import subprocess
    import sys
    import time

    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    dask = str(Path(sys.executable).with_name("dask"))
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa"}
    started = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port),
                                 "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 120
        while True:  # until the scheduler takes connections
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                assert time.monotonic() < deadline and started[0].poll() is None, "no scheduler"
                time.sleep(0.1)
        started.append(subprocess.Popen([dask, "worker", address, "--nworkers", "2", "--nthreads", "1",
                                         "--no-dashboard"], env=env, stdout=subprocess.DEVNULL,
                                        stderr=subprocess.DEVNULL))
        job_list = write_csv(tmp_path / "jobs.csv", ARM_JOBS)
        assert run_batch(job_list, tmp_path / "out", "--engine", "dask", "--scheduler", address) == 0
        assert_same_outputs(ARM_JOBS, tmp_path / "out", references)
        assert report(tmp_path / "out")["engine"] == "dask"
    finally:
        for process in reversed(started):
            process.terminate()
        for process in started:
            process.wait(30)


def test_a_row_may_name_a_bundled_rig(tmp_path):
    """As on the command line: "twist" is the bundled twist rig, unless the job list's
    folder has a twist of its own."""
    from skincli.commands.rows import parse_row

    request = parse_row("render", {"rig": "twist"}, set(), tmp_path, str(tmp_path / "x.mp4"))
    assert request.rig.path == "twist" and request.rig.paths() == [TWIST]
    (tmp_path / "twist").mkdir()
    request = parse_row("render", {"rig": "twist"}, set(), tmp_path, str(tmp_path / "x.mp4"))
    assert request.rig.path == str(tmp_path / "twist")
