"""A large batch, simulated on this machine (issue 19): many tiny jobs (1 frame at 64x48)
on a local Dask cluster, workers killed (SIGKILL) and stopped (SIGSTOP) at random moments
from outside; then every output is compared with the same job rendered by hand, and the
report must account for every job.

    python bench/batch_simulation.py                       # 2,000 jobs, 2 workers, 5 kills, 1 stop
    python bench/batch_simulation.py --jobs 200 --kills 1 --stops 0 --engine local

Printed (and written to FOLDER/simulation.json): the wall time, the time the workers
spent running tasks, the overhead per job (worker time not spent in tasks, and the batch
process's own CPU time: skincli's scheduling and bookkeeping, Dask's scheduler and
nannies), the faults and what the report says became of them.

The jobs cycle through a few distinct renders (two rigs, two clips each, several frames),
rendered once by hand for the comparison.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RIGS = {"arm": ROOT / "tests" / "data" / "arm", "twist": ROOT / "assets" / "twist"}
CLIPS = {"arm": ("bend", "wave"), "twist": ("twist", "bend")}
FRAMES = ("0", "1", "2", "3", "4")
SIZE = "64x48"


def distinct_renders() -> list[tuple[str, str, str]]:
    return [(rig, clip, frame) for rig in RIGS for clip in CLIPS[rig] for frame in FRAMES]


def write_jobs(path: Path, count: int) -> dict[str, tuple]:
    """The job list; -> output name -> its distinct render."""
    renders = distinct_renders()
    expected = {}
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["name", "rig", "animation", "frames", "output"])
        for number in range(count):
            rig, clip, frame = renders[number % len(renders)]
            output = f"{number:05d}.png"
            writer.writerow([f"job-{number:05d}", RIGS[rig], clip, frame, output])
            expected[output] = (rig, clip, frame)
    return expected


def render_references(folder: Path) -> dict[tuple, bytes]:
    from skincli.cli import main

    references = {}
    for rig, clip, frame in distinct_renders():
        target = folder / f"{rig}-{clip}-{frame}.png"
        assert main(["-q", "render", str(RIGS[rig]), "-a", clip, "--frames", frame, "--size", SIZE,
                     "-o", str(target)]) == 0
        references[(rig, clip, frame)] = target.read_bytes()
    return references


def _stat(pid: int) -> list[str]:
    """/proc/PID/stat's fields after the command name: state, ppid, ..."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()
    except OSError:
        return []


def worker_processes(tag: str) -> list[int]:
    """The batch's worker processes: of those carrying its tag, Dask's (spawned by
    multiprocessing) or the local engine's (forked by its fork server)."""
    tagged = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if tag.encode() in (entry / "environ").read_bytes():
                    tagged[int(entry.name)] = (entry / "cmdline").read_bytes()
            except OSError:
                pass
    servers = {pid for pid, command in tagged.items() if b"forkserver" in command}
    return [pid for pid, command in tagged.items()
            if b"spawn_main" in command or (_stat(pid)[1:2] and int(_stat(pid)[1]) in servers)]


def is_running(pid: int) -> bool:
    return _stat(pid)[:1] == ["R"]


def cpu_seconds(pid: int) -> float | None:
    """A process's own CPU time so far (user + system)."""
    fields = _stat(pid)
    if len(fields) < 13:
        return None
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


class FaultDriver(threading.Thread):
    """Kills and stops random workers (a busy one when there is one) as the outputs pass
    random shares of the jobs."""

    def __init__(self, outdir: Path, tag: str, jobs: int, kills: int, stops: int, seed: int):
        super().__init__(daemon=True)
        self.outdir, self.tag, self.jobs = outdir, tag, jobs
        chooser = random.Random(seed)
        moments = sorted(chooser.uniform(0.1, 0.9) for _ in range(kills + stops))
        actions = ["kill"] * kills + ["stop"] * stops
        chooser.shuffle(actions)
        self.plan = list(zip(moments, actions))
        self.chooser = chooser
        self.done: list[dict] = []
        self.finished = threading.Event()
        self.batch_pid, self.batch_cpu = None, 0.0

    def watch_cpu(self) -> None:
        """The batch process's own CPU time, read until it ends."""
        while not self.finished.is_set():
            seen = cpu_seconds(self.batch_pid)
            if seen is not None:
                self.batch_cpu = seen
            time.sleep(0.1)

    def workers_now(self, patience: float = 30.0) -> list[int]:
        """The workers, waiting while there are none (between a worker's death and its
        replacement, or while a nanny restarts one) until the batch ends."""
        deadline = time.monotonic() + patience
        while not self.finished.is_set() and time.monotonic() < deadline:
            workers = worker_processes(self.tag)
            if workers:
                return workers
            time.sleep(0.05)
        return []

    def run(self) -> None:
        threading.Thread(target=self.watch_cpu, daemon=True).start()
        for share, action in self.plan:
            while not self.finished.is_set():
                if len(list(self.outdir.glob("*.png"))) >= share * self.jobs:
                    break
                time.sleep(0.05)
            workers = self.workers_now()
            if self.finished.is_set() or not workers:
                return
            busy = [pid for pid in workers if is_running(pid)]
            pid = self.chooser.choice(busy or workers)
            os.kill(pid, signal.SIGKILL if action == "kill" else signal.SIGSTOP)
            self.done.append({"action": action, "pid": pid, "busy": bool(busy),
                              "at_outputs": len(list(self.outdir.glob("*.png")))})


def simulate(folder: Path, jobs: int = 2000, workers: int = 2, kills: int = 5, stops: int = 1,
             engine: str = "dask", task_timeout: float = 10.0, seed: int = 19) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    job_list, outdir = folder / "jobs.csv", folder / "out"
    expected = write_jobs(job_list, jobs)
    references = render_references(folder / "by-hand")
    tag = uuid.uuid4().hex
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa", "SKINCLI_SIMULATION_TAG": tag}
    command = [str(Path(sys.executable).with_name("skincli")), "batch", str(job_list), "-o",
               str(outdir), "-D", f"size={SIZE}", "--engine", engine, "--workers", str(workers),
               "--task-timeout", str(task_timeout), "--quiet"]
    driver = FaultDriver(outdir, tag, jobs, kills, stops, seed)
    started = time.perf_counter()
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                               text=True)
    driver.batch_pid = process.pid
    driver.start()
    _, err = process.communicate()
    wall = time.perf_counter() - started
    driver.finished.set()
    return figures(outdir, expected, references, process.returncode, err, wall, workers, driver)


def figures(outdir, expected, references, status, err, wall, workers, driver) -> dict:
    report = json.loads((outdir / "report.json").read_text())
    wrong = [o for o, spec in expected.items()
             if not (outdir / o).is_file() or (outdir / o).read_bytes() != references[spec]]
    attempts = [a for job in report["jobs"] for a in job["attempts"]]
    busy = sum(a.get("seconds") or 0 for a in attempts)
    jobs = len(expected)
    states = {}
    for job in report["jobs"]:
        states[job["state"]] = states.get(job["state"], 0) + 1
    return {
        "jobs": jobs, "workers": workers, "exit_status": status, "stderr": err.strip()[-2000:],
        "wall_s": round(wall, 2), "batch_s": report["seconds"],
        "task_s": round(busy, 2), "tasks": len(attempts),
        "render_ms_per_job": round(1000 * busy / jobs, 2),
        "overhead_ms_per_job": round(1000 * (report["seconds"] * workers - busy) / jobs, 2),
        "batch_process_cpu_s": round(driver.batch_cpu, 2),
        "batch_process_cpu_ms_per_job": round(1000 * driver.batch_cpu / jobs, 2),
        "states": states, "accounted": sum(states.values()) == jobs == report["summary"]["jobs"],
        "wrong_outputs": wrong[:20], "wrong_count": len(wrong),
        "faults": driver.done,
        "attempts_lost": sum(a["status"] == "lost" for a in attempts),
        "attempts_timed_out": sum(a["status"] == "timeout" for a in attempts),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--kills", type=int, default=5)
    parser.add_argument("--stops", type=int, default=1)
    parser.add_argument("--engine", default="dask", choices=["dask", "local"])
    parser.add_argument("--task-timeout", type=float, default=10.0)
    parser.add_argument("--seed", type=int, default=19)
    parser.add_argument("--folder", type=Path, default=None)
    args = parser.parse_args(argv)
    folder = args.folder or Path(tempfile.mkdtemp(prefix="skincli-simulation-"))
    result = simulate(folder, args.jobs, args.workers, args.kills, args.stops, args.engine,
                      args.task_timeout, args.seed)
    (folder / "simulation.json").write_text(json.dumps(result, indent=1) + "\n")
    print(json.dumps({k: v for k, v in result.items() if k != "stderr"}, indent=1))
    ok = result["exit_status"] == 0 and result["accounted"] and result["wrong_count"] == 0
    print(f"{'OK' if ok else 'FAILED'}: {folder}")
    return 0 if ok else 1


if __name__ == "__main__":
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    sys.exit(main())
