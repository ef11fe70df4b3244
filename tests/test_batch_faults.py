"""skincli batch under faults (issue 19): a hung (SIGSTOPped) worker times out and its task
runs again; a worker killed mid-encode leaves nothing stray; Ctrl-C writes the report
with every job's state; bad rows are all reported, with their lines, before anything
renders; stray temporaries and orphan parts are swept; late duplicate parts are
discarded; a killed batch keeps what its journal says it finished; the lock holds
host and pid and is taken over only when stale. Faults come from the test side
(tests/faults/sitecustomize.py on the batch subprocess's PYTHONPATH), never from
skincli's code."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
from pathlib import Path

import pytest

from skincli import batch as batch_module
from skincli.cli import main
from tests.batch_helpers import (ARM_JOBS, PARTS, TWIST, assert_nothing_stray,
                                 assert_same_outputs, batch_command, fault_environment, markers,
                                 render_by_hand, report, run_batch, run_subprocess, stray_files,
                                 wait_for, write_csv)
from tests.conftest import ARM
from tests.helpers import processes_with_env

LONG = (ARM, {"animation": "bend", "fps": "400", "output": "long.mp4"})  # 401 frames: 13 parts


@pytest.fixture(scope="module")
def arm_references(tmp_path_factory):
    folder = tmp_path_factory.mktemp("by-hand")
    render_by_hand(ARM_JOBS, folder)
    return folder


def no_processes_left(tag: str) -> bool:
    """Whether every process of the batch tagged ``tag`` ended (waiting a little for them)."""
    try:
        return wait_for(lambda: processes_with_env(tag) == [], 30, "the workers to end")
    except AssertionError:
        return False


# ----------------------------------------------------------------------------------------
# A hung worker, a worker killed mid-encode


@pytest.mark.slow
def test_a_stopped_worker_times_out_its_task_runs_again_and_the_job_is_done(tmp_path, arm_references):
    """The first part's worker stops itself (SIGSTOP, as a hung GL context looks): after
    --task-timeout the worker is killed and replaced, the part runs again, the job is
    done with the same frames as by hand, and the report shows the timed-out attempt."""
    marker = tmp_path / "stopped"
    job_list = write_csv(tmp_path / "jobs.csv", ARM_JOBS)
    outdir = tmp_path / "out"
    env = fault_environment(f"write_part:stop:{marker}:1")
    done = run_subprocess(batch_command(job_list, outdir, "--workers", 2, "--task-timeout", 6,
                                        "--quiet"), env)
    assert done.returncode == 0, done.stderr
    assert len(markers(marker)) == 1
    result = report(outdir)
    assert result["summary"]["done"] == 2
    attempts = {job["name"]: job["attempts"] for job in result["jobs"]}
    timed_out = [a for a in attempts["arm-bend"] if a["status"] == "timeout"]
    assert len(timed_out) == 1 and timed_out[0]["task"].startswith("part")
    assert "timeout of 6 s" in timed_out[0]["error"] and timed_out[0]["host"] == socket.gethostname()
    again = [a for a in attempts["arm-bend"] if a["task"] == timed_out[0]["task"] and a["status"] == "done"]
    assert len(again) == 1 and again[0]["worker"] != timed_out[0]["worker"]
    assert_same_outputs(ARM_JOBS, outdir, arm_references)
    assert_nothing_stray(outdir)
    assert no_processes_left(env["SKINCLI_TEST_TAG"])  # the stopped worker was killed


def test_a_worker_killed_mid_encode_leaves_no_stray_file(tmp_path, arm_references):
    """The video's writer has its first frame (its temporary .partial.mp4 exists) when
    the worker dies; the task runs again, and after the run nothing but the outputs and
    the batch's records is left."""
    marker = tmp_path / "killed"
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-wave": ARM_JOBS["arm-wave"]})
    outdir = tmp_path / "out"
    done = run_subprocess(batch_command(job_list, outdir, "--workers", 1, "--quiet"),
                          fault_environment(f"encode:exit:{marker}:1"))
    assert done.returncode == 0, done.stderr
    assert len(markers(marker)) == 1
    (job,) = report(outdir)["jobs"]
    assert job["state"] == "done" and [a["status"] for a in job["attempts"]] == ["lost", "done"]
    assert_same_outputs({"arm-wave": ARM_JOBS["arm-wave"]}, outdir, arm_references)
    assert_nothing_stray(outdir)
    assert sorted(p.name for p in outdir.iterdir()) == [".skincli-posters", "arm-wave.mp4",
                                                       "index.html", "manifest.json", "report.json"]


def test_stray_temporaries_and_orphan_parts_are_swept_by_the_next_run(tmp_path):
    """What killed writers and an older batch left: a temporary video, a temporary
    frames folder, a part's temporary, the parts of a job no longer in the list."""
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-wave": ARM_JOBS["arm-wave"]})
    outdir = tmp_path / "out"
    (outdir / "sub").mkdir(parents=True)
    planted = [outdir / ".arm-wave.mp4.1a2b3c4d.partial.mp4", outdir / "sub" / ".x.png.00ff00ff.partial"]
    for path in planted:
        path.write_bytes(b"half")
    (outdir / ".frames.0badf00d.partial").mkdir()
    (outdir / ".frames.0badf00d.partial" / "0000.png").write_bytes(b"png")
    orphan = outdir / PARTS / ("f" * 24)
    orphan.mkdir(parents=True)
    (orphan / "000000-000032.npy").write_bytes(b"frames")
    (orphan / ".000032-000064.npy.12345678.partial").write_bytes(b"frames")
    keep = outdir / "sub" / "mine.txt"  # not skincli's: left alone
    keep.write_text("mine")
    assert run_batch(job_list, outdir, "--workers", 1) == 0
    assert_nothing_stray(outdir)
    assert keep.read_text() == "mine" and (outdir / "arm-wave.mp4").is_file()


# ----------------------------------------------------------------------------------------
# Ctrl-C, a killed batch


def test_ctrl_c_writes_the_report_and_table_with_every_state(tmp_path):
    """Four jobs, one worker: a bad row (failed), a short job (done), a long one stopped
    mid-way (interrupted) and one that never started; report.json, the table, the manifest
    and the gallery say so, the last progress line counts only what finished, and the
    long job's parts stay for a rerun."""
    jobs = {"bad": (tmp_path / "no-such-rig", {"output": "bad.mp4"}),
            "short": (ARM, {"animation": "wave", "output": "short.gif"}),
            "long": LONG,
            "later": (ARM, {"animation": "wave", "output": "later.gif"})}
    job_list = write_csv(tmp_path / "jobs.csv", jobs)
    outdir = tmp_path / "out"
    env = fault_environment()
    process = subprocess.Popen(batch_command(job_list, outdir, "--workers", 1), env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                               start_new_session=True)
    journal = outdir / "manifest.journal"
    wait_for(lambda: journal.is_file() and '"state": "done"' in journal.read_text()
             and list(outdir.glob(f"{PARTS}/*/*.npy")), 120, "a job done and a part", process)
    os.killpg(process.pid, signal.SIGINT)  # a terminal's Ctrl-C
    out, err = process.communicate(timeout=60)
    assert process.returncode == 130 and "Traceback" not in err
    assert err.strip().splitlines()[-1] == "skincli: interrupted"
    result = report(outdir)
    states = {job["name"]: job["state"] for job in result["jobs"]}
    assert states == {"bad": "failed", "short": "done", "long": "interrupted", "later": "not started"}
    assert result["stopped"] == "interrupted"
    assert {k: result["summary"][k] for k in ("done", "failed", "interrupted", "not started")} == \
        {"done": 1, "failed": 1, "interrupted": 1, "not started": 1}
    for name, state in states.items():
        assert any(line.split()[:2] == [name, state.split()[0]] for line in out.splitlines()), out
    assert "1 done, 0 skipped, 1 failed, 1 interrupted, 1 not started of 4 jobs" in out
    last = [line for line in err.splitlines() if line.startswith("batch:")][-1]
    assert last.startswith("batch: jobs 2/4 (1 failed)")
    manifest = json.loads((outdir / "manifest.json").read_text())["jobs"]
    assert manifest["long"]["state"] == "interrupted" and manifest["short"]["state"] == "done"
    assert not journal.exists() and not (outdir / ".skincli-batch.lock").exists()
    page = (outdir / "index.html").read_text()
    assert "interrupted" in page and "not started" in page
    assert [p for p in stray_files(outdir) if PARTS not in p.parts] == []
    assert list(outdir.glob(f"{PARTS}/*/*.npy"))  # kept for the rerun
    assert no_processes_left(env["SKINCLI_TEST_TAG"])


@pytest.mark.slow
def test_a_killed_batch_keeps_what_its_journal_says_it_finished(tmp_path):
    """SIGKILL to the batch and its workers (no chance to clean up): the journal has the
    job it finished, the lock it left is stale (its pid is gone) and taken over, the
    temporaries are swept, and the rerun skips the finished job."""
    jobs = {"short": (ARM, {"animation": "wave", "output": "short.gif"}), "long": LONG}
    job_list = write_csv(tmp_path / "jobs.csv", jobs)
    outdir = tmp_path / "out"
    process = subprocess.Popen(batch_command(job_list, outdir, "--workers", 1, "--quiet"),
                               env=fault_environment(), start_new_session=True)
    journal = outdir / "manifest.journal"
    wait_for(lambda: journal.is_file() and '"state": "done"' in journal.read_text()
             and list(outdir.glob(f"{PARTS}/*/*.npy")), 120, "a job done and a part", process)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait(30)
    assert (outdir / ".skincli-batch.lock").is_file()
    assert run_batch(job_list, outdir, "--workers", 2) == 0
    states = {job["name"]: job["state"] for job in report(outdir)["jobs"]}
    assert states == {"short": "skipped", "long": "done"}
    assert_nothing_stray(outdir)


# ----------------------------------------------------------------------------------------
# Bad rows


def test_every_bad_row_is_reported_with_its_line_before_anything_runs(tmp_path, capsys):
    """Each kind of bad row (options, a missing file, a clip, a bone, frames, a duplicate)
    is named on stderr with its line before the first progress line, fails without a
    single task dispatched, and the good rows run."""
    rows = [
        {"name": "good", "rig": str(ARM), "animation": "wave", "output": "good.gif"},
        {"name": "missing", "rig": str(tmp_path / "nowhere.glb"), "output": "m.mp4"},
        {"name": "option", "rig": str(ARM), "skinning": "magic", "output": "o.mp4"},
        {"name": "clip", "rig": str(ARM), "animation": "dance", "output": "c.mp4"},
        {"name": "bone", "command": "weights", "rig": str(ARM), "bone": "ankle", "output": "b.png"},
        {"name": "frames", "rig": str(ARM), "animation": "bend", "frames": "0:x", "output": "f.mp4"},
        {"name": "twice", "rig": str(ARM), "output": "good.gif"},
        {"name": "also-good", "command": "weights", "rig": str(ARM), "bone": "elbow", "output": "w.png"},
    ]
    job_list = tmp_path / "jobs.jsonl"
    job_list.write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    outdir = tmp_path / "out"
    assert main(["batch", str(job_list), "-o", str(outdir), "--workers", "1", "-D", "size=32x24"]) == 1
    err = capsys.readouterr().err.splitlines()
    first_progress = next(i for i, line in enumerate(err) if line.startswith("batch:"))
    reported = [line for line in err[:first_progress] if line.startswith("skincli: error:")]
    expected = {"missing": ("line 2:", "nowhere.glb"), "option": ("line 3:", "magic"),
                "clip": ("line 4:", "dance"), "bone": ("line 5:", "ankle"),
                "frames": ("line 6:", "0:x"), "twice": ("line 7:", "same output")}
    assert len(reported) == len(expected)
    for (place, detail), line in zip(expected.values(), reported):
        assert line.startswith(f"skincli: error: {job_list}:{place}") and detail in line, line
    jobs = {job["name"]: job for job in report(outdir)["jobs"]}
    for name in expected:
        assert jobs[name]["state"] == "failed" and jobs[name]["attempts"] == []
        assert jobs[name]["error"].startswith(expected[name][0])
    assert jobs["good"]["state"] == jobs["also-good"]["state"] == "done"
    assert sorted(p.name for p in outdir.iterdir() if not p.name.startswith(".")) == \
        ["good.gif", "index.html", "manifest.json", "report.json", "w.png"]


# ----------------------------------------------------------------------------------------
# Late duplicates, the lock, the journal


def test_a_late_duplicate_part_is_discarded(tmp_path):
    """A part task that runs after its job was assembled writes nothing (its folder is
    gone), and a part file that lands anyway is removed when its outcome comes in."""
    from skincli.batch.engines import Finished
    from skincli.batch.joblist import Job
    from skincli.batch.manifest import Manifest
    from skincli.batch.scheduler import Batch
    from skincli.batch.tasks import part_path, part_task

    outdir = tmp_path / "out"
    spec = batch_module.tasks.TaskSpec("k" * 64, "r", "render", None, False,
                                       str(outdir / PARTS / ("k" * 24)), str(outdir), None, "0", None)
    assert part_task(spec, None, (0, 32)) == 0 and not Path(spec.parts).exists()

    batch = Batch([Job(1, "line 2", {}, name="job")], outdir, batch_module.Settings(),
                  Manifest(tmp_path))
    (run,) = batch.runs
    run.state, run.spec, run.parts = "done", spec, [(0, 32), (32, 41)]
    late = part_path(spec.parts, (32, 41))
    late.parent.mkdir(parents=True)
    late.write_bytes(b"frames")
    batch.handle(Finished((1, "part", 32), "done", 9, "here", "pid 1"))
    assert not late.exists() and not Path(spec.parts).exists()
    assert run.state == "done" and run.frames == 0


def test_the_lock_holds_host_and_pid_and_is_taken_over_only_when_stale(tmp_path):
    from skincli.batch.manifest import Lock

    outdir = tmp_path / "out"
    outdir.mkdir()
    path = outdir / ".skincli-batch.lock"
    with Lock(outdir):
        holder = json.loads(path.read_text())
        assert holder["host"] == socket.gethostname() and holder["pid"] == os.getpid()
        with pytest.raises(batch_module.SkincliError, match=f"pid {os.getpid()}"):
            Lock(outdir).__enter__()
    assert not path.exists()
    gone = subprocess.Popen(["true"])
    gone.wait()
    path.write_text(json.dumps({"host": socket.gethostname(), "pid": gone.pid, "started": None}))
    with Lock(outdir):  # stale: that pid is gone on this host
        assert json.loads(path.read_text())["pid"] == os.getpid()
    path.write_text(json.dumps({"host": "render-07", "pid": 1, "started": None}))
    with pytest.raises(batch_module.SkincliError, match="host render-07, pid 1"):
        Lock(outdir).__enter__()
    assert json.loads(path.read_text())["host"] == "render-07"  # not ours to remove
    path.write_text(json.dumps({"host": socket.gethostname(), "pid": os.getppid(), "started": None}))
    with pytest.raises(batch_module.SkincliError, match="another skincli batch"):
        Lock(outdir).__enter__()  # a live process on this host


def test_the_journal_is_replayed_and_a_torn_last_line_ignored(tmp_path):
    from skincli.batch.joblist import Job
    from skincli.batch.manifest import Manifest

    manifest = Manifest(tmp_path)
    for name, state in (("a", "done"), ("b", "running"), ("a", "failed")):
        manifest.record(Job(1, "line 2", {}, name=name), state=state)
    manifest.record_files({"/x/rig.glb": [10, 20, "ab" * 32]})
    with open(tmp_path / "manifest.journal", "a") as journal:
        journal.write('{"job": "c", "entry": {"state": "do')  # a batch killed mid-write
    again = Manifest(tmp_path)
    assert {name: entry["state"] for name, entry in again.jobs.items()} == {"a": "failed", "b": "running"}
    assert again.files == {"/x/rig.glb": [10, 20, "ab" * 32]}
    again.compact()
    assert not (tmp_path / "manifest.journal").exists()
    assert Manifest(tmp_path).jobs == again.jobs


def test_a_job_that_fails_on_its_worker_keeps_nothing_and_names_its_line(tmp_path):
    """Its output's folder is a file: found when the worker plans it (the checks before
    dispatch read rigs, not outputs), failed at once (an input error is not retried)."""
    job_list = write_csv(tmp_path / "jobs.csv", {
        "fine": (TWIST, {"animation": "twist", "frames": "2", "output": "fine.png"}),
        "blocked": (TWIST, {"animation": "twist", "frames": "0:40", "output": "blocker/x.mp4"})})
    outdir = tmp_path / "out"
    outdir.mkdir()
    (outdir / "blocker").write_text("a file")
    assert run_batch(job_list, outdir, "--workers", 1) == 1
    jobs = {job["name"]: job for job in report(outdir)["jobs"]}
    assert jobs["blocked"]["state"] == "failed" and jobs["blocked"]["error"].startswith("line 3: ")
    assert "not a folder" in jobs["blocked"]["error"] and jobs["blocked"]["retried"] == 1
    assert jobs["fine"]["state"] == "done"
    assert_nothing_stray(outdir)


# ----------------------------------------------------------------------------------------
# Workers unlike the client


def test_a_worker_unlike_the_client_is_refused_naming_its_host(monkeypatch):
    """Another skincli version, or another render backend than the one the client
    resolved for the job (this machine renders with OSMesa): a BATCH_WORKER error."""
    from skincli import __version__
    from skincli.batch.tasks import TaskSpec, check_worker
    from skincli.requests import RenderRequest

    monkeypatch.setenv("PYOPENGL_PLATFORM", "osmesa")

    def spec(version, backend):
        return TaskSpec("k", "r", "render", RenderRequest(), False, "p", "o", None, version, backend)

    check_worker(spec(__version__, "osmesa"))
    check_worker(spec(__version__, None))  # nothing to render (an export)
    for version, backend, words in (("0.0.1", "osmesa", f"runs skincli {__version__}, this batch 0.0.1"),
                                    (__version__, "egl", "renders with osmesa, this batch with egl")):
        with pytest.raises(batch_module.SkincliError) as caught:
            check_worker(spec(version, backend))
        assert caught.value.code == "BATCH_WORKER" and words in str(caught.value)
        assert f"on {socket.gethostname()}" in str(caught.value)


def test_a_worker_mismatch_stops_the_whole_batch(tmp_path):
    """Not one job's failure: the scheduler raises it, so the batch stops (and reports)."""
    from skincli.batch.engines import Finished
    from skincli.batch.joblist import Job
    from skincli.batch.manifest import Manifest
    from skincli.batch.scheduler import Batch
    from skincli.parallel import TaskError

    batch = Batch([Job(1, "line 2", {}, name="job")], tmp_path, batch_module.Settings(),
                  Manifest(tmp_path))
    batch.runs[0].state = "running"
    error = TaskError("SkincliError", "the worker on render-07 runs skincli 0.0.1", "BATCH_WORKER")
    with pytest.raises(batch_module.SkincliError, match="render-07"):
        batch.handle(Finished((1, "plan", 0), "error", error, "render-07", "pid 9"))
