"""skincli batch at scale (issue 19): a rerun decides from sizes and times and hashes only
what changed; each worker on a GPU host takes its own EGL device; Dask's own retries are
off so --retries is the one budget; workers unlike the client fail the batch naming
their host; --scheduler-file and DASK_SCHEDULER_ADDRESS are honoured; --quiet silences
Dask; and a simulated large run (tiny jobs, workers killed and stopped from outside)
accounts for every job with every output right (bench/batch_simulation.py, smaller)."""

from __future__ import annotations

import contextlib
import json
import operator
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
from contextlib import contextmanager
from pathlib import Path
from types import SimpleNamespace

import pytest

from skincli.batch import gpus
from tests.batch_helpers import (ARM_JOBS, batch_command, fault_environment, markers, report,
                                 run_batch, run_subprocess, wait_for, write_csv)
from tests.conftest import ARM


def needs_dask():
    pytest.importorskip("distributed", reason="Dask distributed (skincli[dask]) is not installed")


# ----------------------------------------------------------------------------------------
# Reruns: sizes and times first


def settled_copy(source: Path, target: Path) -> Path:
    """A copy of a rig whose files are an hour old (as inputs usually are)."""
    shutil.copytree(source, target)
    for path in target.iterdir():
        old = time.time() - 3600
        os.utime(path, (old, old))
    return target


def test_a_rerun_hashes_only_the_files_whose_size_or_time_changed(tmp_path, monkeypatch):
    import skincli.batch.inputs as inputs
    import skincli.batch.manifest as manifest

    rig = settled_copy(ARM, tmp_path / "arm")
    jobs = {f"j{i}": (rig, {"animation": "wave", "frames": str(i), "output": f"j{i}.png"})
            for i in range(4)}
    job_list = write_csv(tmp_path / "jobs.csv", jobs)
    outdir = tmp_path / "out"
    assert run_batch(job_list, outdir, "--workers", 1) == 0
    hashed = []
    for module in (inputs, manifest):
        real = module.file_sha256
        monkeypatch.setattr(module, "file_sha256", lambda path, real=real: hashed.append(Path(path).name)
                            or real(path))

    def rerun() -> dict:
        hashed.clear()
        assert run_batch(job_list, outdir, "--workers", 1) == 0
        return {job["name"]: job["state"] for job in report(outdir)["jobs"]}

    assert rerun() == dict.fromkeys(jobs, "skipped") and hashed == []
    later = time.time() + 5
    os.utime(outdir / "j0.png", (later, later))  # touched, same bytes
    assert rerun() == dict.fromkeys(jobs, "skipped") and hashed == ["j0.png"]
    assert rerun() == dict.fromkeys(jobs, "skipped") and hashed == []  # its new time was kept
    picture = bytearray((outdir / "j1.png").read_bytes())
    picture[-20] ^= 0xFF  # other bytes, same size
    (outdir / "j1.png").write_bytes(bytes(picture))
    assert rerun() == {**dict.fromkeys(jobs, "skipped"), "j1": "done"} and hashed == ["j1.png"]
    weights = next(rig.glob("*.weights"))
    os.utime(weights, (later, later))  # an input touched, same bytes: hashed once for all jobs
    assert rerun() == dict.fromkeys(jobs, "skipped") and hashed == [weights.name]
    weights.write_text(weights.read_text() + "\n")  # an input changed: every job runs again
    os.utime(weights, (later + 5, later + 5))
    assert rerun() == dict.fromkeys(jobs, "done")


# ----------------------------------------------------------------------------------------
# GPUs


def test_egl_devices_come_from_the_allocation_or_the_device_nodes():
    assert gpus.devices({"SKINCLI_EGL_DEVICES": "2,3", "CUDA_VISIBLE_DEVICES": "0"}) == ["2", "3"]
    assert gpus.devices({"CUDA_VISIBLE_DEVICES": "1, 4"}) == ["1", "4"]
    assert gpus.devices({"CUDA_VISIBLE_DEVICES": ""}) == []
    assert gpus.devices({"CUDA_VISIBLE_DEVICES": "-1"}) == []
    found = sorted(int(p.name[len("nvidia"):]) for p in Path("/dev").glob("nvidia[0-9]*")
                   if p.name[len("nvidia"):].isdigit())
    assert gpus.devices({}) == [str(n) for n in found]  # this machine's own nodes (none here)


def test_each_worker_slot_takes_its_own_device_in_turn():
    devices = ["0", "1", "2"]
    assert [gpus.slot_environment(slot, devices) for slot in range(4)] == [
        {"EGL_DEVICE_ID": "0"}, {"EGL_DEVICE_ID": "1"}, {"EGL_DEVICE_ID": "2"}, {"EGL_DEVICE_ID": "0"}]
    assert gpus.slot_environment(0, []) == {}


def test_auto_workers_are_one_per_gpu_with_egl_and_one_per_core_otherwise(monkeypatch):
    from skincli.batch.engines import default_workers

    monkeypatch.setenv("SKINCLI_EGL_DEVICES", "0,1,2")
    assert default_workers("egl", cores=16) == 3
    assert default_workers("osmesa", cores=16) == 16
    monkeypatch.setenv("SKINCLI_EGL_DEVICES", "")
    assert default_workers("egl", cores=16) == 16


def test_pool_workers_get_their_slot_environment_and_a_replacement_keeps_it(tmp_path):
    """What the local engine does with the devices: each worker process has its own
    EGL_DEVICE_ID, and the worker that replaces a dead one has the dead one's."""
    from skincli.parallel import WorkerPool
    from tests import parallel_tasks

    def devices(pool) -> dict:
        """pid -> EGL_DEVICE_ID, asked of every worker."""
        for slot in range(pool.size):
            pool.submit(slot, parallel_tasks.environment, "EGL_DEVICE_ID")
        outcomes: list = []
        wait_for(lambda: outcomes.extend(pool.wait(1.0)) or len(outcomes) == pool.size, 60, "answers")
        return {pid: value for value, pid in (o.value for o in outcomes)}

    with WorkerPool(2, slot_environment=lambda slot: gpus.slot_environment(slot, ["3", "5"])) as pool:
        before = devices(pool)
        assert sorted(before.values()) == ["3", "5"]
        dying = pool.submit("x", parallel_tasks.exit_once, str(tmp_path / "marker"), 1)
        lost = wait_for(lambda: pool.wait(1.0), 60, "the worker to die")
        assert [o.status for o in lost] == ["lost"]
        after = devices(pool)
        (replacement,) = set(after) - set(before)
        assert dying not in after and after[replacement] == before[dying]


def test_dask_workers_started_by_hand_claim_different_devices(tmp_path):
    """`dask worker --preload skincli.batch.gpus`: each worker process on a host holds
    a device no other live one holds; when one ends its device is free again."""
    code = ("import sys, time; from skincli.batch import gpus; "
            f"print(gpus.claim(['0', '1'], {str(tmp_path)!r}), flush=True); time.sleep(60)")
    first = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    second = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        claimed = sorted([first.stdout.readline().strip(), second.stdout.readline().strip()])
        assert claimed == ["0", "1"]
    finally:
        first.kill()
        first.wait()
    third = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert third.stdout.readline().strip() in ("0", "1")
    finally:
        for process in (second, third):
            process.kill()
            process.wait()


# ----------------------------------------------------------------------------------------
# Dask: quiet, one retry budget, versions, scheduler files


@pytest.mark.slow
def test_dask_says_it_starts_a_local_cluster_and_quiet_means_quiet(tmp_path):
    """A worker killed mid-part makes Dask log an error: shown (through skincli's lines)
    normally, and nothing at all on stderr under --quiet."""
    needs_dask()
    job_list = write_csv(tmp_path / "jobs.csv", {"arm-bend": ARM_JOBS["arm-bend"]})
    loud = run_subprocess(batch_command(job_list, tmp_path / "loud", "--engine", "dask", "--workers", 2),
                          fault_environment(f"write_part:exit:{tmp_path / 'a'}:1"))
    assert loud.returncode == 0, loud.stderr
    assert "starting a local cluster of 2 workers on 127.0.0.1" in loud.stderr
    dask_lines = [line for line in loud.stderr.splitlines() if "dask" in line.lower()
                  and "starting a local cluster" not in line]
    assert dask_lines and all(line.startswith("skincli: dask: ") for line in dask_lines), loud.stderr
    quiet = run_subprocess(batch_command(job_list, tmp_path / "quiet", "--engine", "dask", "--workers", 2,
                                         "--quiet"), fault_environment(f"write_part:exit:{tmp_path / 'b'}:1"))
    assert quiet.returncode == 0 and quiet.stderr == ""
    assert len(markers(tmp_path / "b")) == 1 and report(tmp_path / "quiet")["summary"]["done"] == 1


class Scheduler:
    """`dask scheduler` on loopback with its scheduler file, and `dask worker`s started
    with their own environment (faults, another version)."""

    def __init__(self, folder: Path):
        self.file = folder / "scheduler.json"
        self.dask = str(Path(sys.executable).with_name("dask"))
        self.env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa"}
        self.process = subprocess.Popen([self.dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                                         "--no-dashboard", "--scheduler-file", str(self.file)],
                                        env=self.env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        wait_for(lambda: self.file.is_file() and self.file.stat().st_size > 0, 120, "the scheduler file",
                 self.process)
        self.address = json.loads(self.file.read_text())["address"]
        self.workers: list[subprocess.Popen] = []

    def start_workers(self, env: dict, count: int = 2) -> None:
        self.workers.append(subprocess.Popen(
            [self.dask, "worker", self.address, "--nworkers", str(count), "--nthreads", "1",
             "--no-dashboard"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            start_new_session=True))
        wait_for(lambda: self.worker_count() == count, 120, "the workers to join")

    def worker_count(self) -> int:
        from distributed import Client

        with Client(self.address, timeout=30) as client:
            return len(client.scheduler_info()["workers"])

    def stop_workers(self) -> None:
        """Every `dask worker` ended, nannies and workers."""
        self._end_workers()
        self.workers = []
        wait_for(lambda: self.worker_count() == 0, 120, "the workers to leave")

    def allowed_failures(self) -> int:
        from distributed import Client

        with Client(self.address, timeout=30) as client:
            return client.run_on_scheduler(lambda dask_scheduler: dask_scheduler.allowed_failures)

    def close(self) -> None:
        self._end_workers()
        self.process.terminate()
        self.process.wait(60)

    def _end_workers(self) -> None:
        """SIGTERM to each `dask worker`'s process group, SIGKILL to what is left after
        30 s: killed outright, their multiprocessing semaphores stayed behind in
        /dev/shm (24 each run of the suite), their resource tracker killed with them."""
        for process in self.workers:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGTERM)
        for process in self.workers:
            try:
                process.wait(30)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(process.pid, signal.SIGKILL)
                process.wait(60)


@pytest.mark.slow
def test_an_external_scheduler_one_retry_budget_versions_and_scheduler_files(tmp_path):
    """On a scheduler and workers started with the dask commands (docs/batch.md):
    workers claiming another skincli version fail the batch at once, naming their host;
    a part that kills its worker every time runs 1 + --retries times in all, not also
    Dask's allowed-failures more (restored afterwards); --scheduler-file and
    DASK_SCHEDULER_ADDRESS each find the scheduler."""
    needs_dask()
    scheduler = Scheduler(tmp_path)
    try:
        job_list = write_csv(tmp_path / "jobs.csv", {"arm-wave": ARM_JOBS["arm-wave"]})
        scheduler.start_workers(fault_environment(SKINCLI_TEST_WORKER_VERSION="9.9.9"))
        other = run_subprocess(batch_command(job_list, tmp_path / "other", "--engine", "dask",
                                             "--scheduler-file", scheduler.file, "--quiet"),
                               fault_environment(), timeout=180)
        assert other.returncode == 1
        assert "runs skincli 9.9.9" in other.stderr and socket.gethostname() in other.stderr
        assert other.stderr.count("skincli: error:") == 1 and "Traceback" not in other.stderr
        scheduler.stop_workers()

        marker = tmp_path / "killed"  # the job is one task: each attempt claims one marker
        scheduler.start_workers(fault_environment(f"encode:exit:{marker}:10"))
        before = scheduler.allowed_failures()
        poison = run_subprocess(batch_command(job_list, tmp_path / "poison", "--engine", "dask",
                                              "--retries", 1, "--quiet"),
                                fault_environment(DASK_SCHEDULER_ADDRESS=scheduler.address), timeout=300)
        assert poison.returncode == 1, poison.stderr
        (job,) = report(tmp_path / "poison")["jobs"]
        lost = [a for a in job["attempts"] if a["status"] == "lost"]
        assert len(lost) == 2 and len(markers(marker)) == 2
        assert all(a["worker"].startswith("tcp://127.0.0.1:") and a["host"] for a in lost)
        assert "tried 2 times" in job["error"]
        assert report(tmp_path / "poison")["scheduler"] == scheduler.address
        assert scheduler.allowed_failures() == before
    finally:
        scheduler.close()


@contextmanager
def dask_engine_of_one_worker():
    """A Dask engine on a local cluster of one worker, the worker's pid, and a task spec
    whose task returns the spec's key; the worker is let go on leaving."""
    needs_dask()
    from skincli import __version__
    from skincli.batch.dask_engine import DaskEngine
    from skincli.batch.tasks import TaskSpec

    settings = SimpleNamespace(scheduler=None, scheduler_file=None, quiet=True, debug=False,
                               workers=1)
    engine = DaskEngine(settings, None, lambda line: None)
    spec = TaskSpec("the-job", "rig", "render", None, False, "", "", None, __version__, None)
    (address, pid), = engine.client.run(os.getpid).items()
    try:
        yield engine, address, pid, spec
    finally:
        try:
            os.kill(pid, signal.SIGCONT)
        except ProcessLookupError:  # restarting the worker ended it
            pass
        engine.close(True)


JOB_KEY = operator.attrgetter("key")  # as run_task calls it, function(spec): the spec's key


def engine_results(engine, count: int, seconds: float = 120) -> list:
    """The next ``count`` outcomes of an engine, in a thread so that an engine blocked
    on a stopped worker fails the test instead of hanging it."""
    finished = []

    def collect():
        while len(finished) < count:
            finished.extend(engine.wait(0.5))

    thread = threading.Thread(target=collect, daemon=True)
    thread.start()
    thread.join(seconds)
    assert not thread.is_alive(), f"no outcome within {seconds} s: the engine waits on a stopped worker"
    return finished


def assert_the_next_task_runs(engine, spec) -> None:
    """A task after the restart is done, by the new worker."""
    engine.submit("next", 60.0, JOB_KEY, spec)
    (after,) = engine_results(engine, 1)
    assert (after.status, after.value) == ("done", "the-job"), after


@pytest.mark.slow
def test_a_worker_stopped_before_it_starts_its_task_is_timed_out_and_restarted():
    """A worker stopped (SIGSTOP) while idle is still handed a task by the scheduler, and
    never says it started it: the task times out once the scheduler has shown it on that
    worker for its timeout (not after Dask's worker TTL of minutes), the worker is
    restarted, and the next task runs on the new one."""
    with dask_engine_of_one_worker() as (engine, address, pid, spec):
        os.kill(pid, signal.SIGSTOP)
        engine.submit("held", 2.0, JOB_KEY, spec)
        (held,) = engine_results(engine, 1, 60)
        assert held.status == "timeout" and held.worker == address, held
        assert "timeout of 2 s" in held.value and "never said it started" in held.value
        assert_the_next_task_runs(engine, spec)


@pytest.mark.slow
def test_a_result_left_on_a_stopped_worker_is_given_up_and_the_worker_restarted(monkeypatch):
    """The task finished, then its worker stopped before the batch fetched the result
    (which stays on the worker): the fetch gives up after FETCH_SECONDS instead of
    waiting for the worker TTL, the task counts as timed out, the worker is restarted."""
    from skincli.batch import dask_engine

    monkeypatch.setattr(dask_engine, "FETCH_SECONDS", 3.0)
    with dask_engine_of_one_worker() as (engine, address, pid, spec):
        engine.submit("finished", 60.0, JOB_KEY, spec)
        (future,) = engine.futures
        wait_for(lambda: future.status == "finished", 60, "the task to finish")
        os.kill(pid, signal.SIGSTOP)
        (given_up,) = engine_results(engine, 1, 40)
        assert given_up.status == "timeout" and given_up.worker == address, given_up
        assert "did not come from its worker within 3 s" in given_up.value and "restarted" in given_up.value
        assert_the_next_task_runs(engine, spec)


# ----------------------------------------------------------------------------------------
# A large run, smaller


@pytest.mark.slow
def test_a_simulated_run_with_a_kill_and_a_stop_accounts_for_every_job(tmp_path):
    """bench/batch_simulation.py with 60 tiny jobs on a local Dask cluster of 2 workers,
    one worker killed and one stopped from outside at random moments."""
    needs_dask()
    from bench.batch_simulation import simulate

    result = simulate(tmp_path, jobs=60, workers=2, kills=1, stops=1, task_timeout=10)
    assert result["exit_status"] == 0, result["stderr"]
    assert result["accounted"] and result["states"] == {"done": 60}
    assert result["wrong_count"] == 0
    assert [f["action"] for f in result["faults"]].count("kill") == 1
    assert [f["action"] for f in result["faults"]].count("stop") == 1
