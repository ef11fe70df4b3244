"""The Batch loop, on the machine that runs ``skincli batch``: tasks to the engine in the
order of the jobs, outcomes into job states, the manifest.

Contract:

- A render or weights job is a plan task; if its frames fill more than one part, one
  part task per part (``--chunk`` frames rounded up to the skinning chunk, parts
  already in its parts folder from an interrupted run skipped), then an assemble task.
  An export job is one export task. Lower job numbers go first; within a job, assembly
  before parts before planning, so a started job finishes before the next starts.
- Every task has a timeout: ``--task-timeout``, or by default ``TIMEOUT_SECONDS`` and
  ``TIMEOUT_PER_FRAME`` for each frame it renders or writes.
- One retry budget, here and nowhere else: a task lost with its worker, timed out, or
  failed by something other than its input, runs again at most ``retries`` times;
  then its job fails. An input error fails the job at once. A worker unlike the client
  (version, backend: code BATCH_WORKER) stops the whole batch. Each attempt, with the
  host and worker it ran on, is kept for the report.
- A part that arrives for a job already assembled or failed (a late duplicate) is
  removed; so are a failed job's parts.
- A stop (Ctrl-C, an error) marks jobs that had started "interrupted" and the others
  "not started"; the caller then writes the report.
"""

from __future__ import annotations

import heapq
import time
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SkincliError
from ..parallel import frame_parts
from .joblist import Job
from .outdir import parts_folder, poster_path, remove_if_empty
from .tasks import TaskSpec, assemble_task, export_task, part_path, part_task, plan_task

TIMEOUT_SECONDS = 30.0
TIMEOUT_PER_FRAME = 2.0
ACTIVE = ("waiting", "running")
FINISHED = ("done", "skipped", "failed")


@dataclass
class Run:
    """A job's progress in this run."""

    job: Job
    state: str = "waiting"  # waiting, running, done, skipped, failed; interrupted, not started
    count: int | None = None
    frames: int = 0  # frames rendered in this run
    plan: object = None  # tasks.PlanResult
    spec: TaskSpec | None = None
    parts: list = field(default_factory=list)  # every (start, stop) of the plan
    remaining: set = field(default_factory=set)  # parts not yet rendered
    failures: dict = field(default_factory=dict)  # task tag -> failed attempts
    attempts: list = field(default_factory=list)  # one dict an attempt, for the report
    error: str | None = None
    warnings: list = field(default_factory=list)
    started: float | None = None
    seconds: float | None = None
    outputs: dict = field(default_factory=dict)
    poster: str | None = None

    @property
    def active(self) -> bool:
        return self.state in ACTIVE


class Batch:
    PHASES = {"assemble": 0, "export": 0, "part": 1, "plan": 2}  # lower runs first

    def __init__(self, jobs: list[Job], outdir: Path, settings, manifest):
        self.jobs, self.outdir, self.settings, self.manifest = jobs, outdir, settings, manifest
        self.runs = [Run(job) for job in jobs]
        self.queue: list = []  # heap of (job number, phase order, start, tag, function, args)
        self.started = time.perf_counter()

    # -- set-up -----------------------------------------------------------------------

    def sort_out(self, skipped: set, versions: dict) -> None:
        """Fail the rows that cannot run, take over the finished jobs, queue the rest.
        ``versions``: "version" (skincli's) and job name -> the backend it renders with,
        for the workers to check themselves against."""
        for run in self.runs:
            job = run.job
            if job.error is not None:
                self.fail(run, job.error)
            elif job.number in skipped:
                run.state = "skipped"
                entry = self.manifest.jobs[job.name]
                run.count, run.outputs = entry.get("frames"), entry.get("outputs", {})
                run.poster = entry.get("poster")
            else:
                poster = None if job.command == "export" else str(poster_path(self.outdir, job.key))
                run.spec = TaskSpec(job.key, job.rig_key, job.command, job.request,
                                    self.settings.strict, str(parts_folder(self.outdir, job.key)),
                                    str(self.outdir), poster, versions["version"],
                                    versions.get(job.name))
                self._queue_first(run)

    def _queue_first(self, run: Run) -> None:
        if run.job.command == "export":
            self.push(run, "export", 0, export_task)
        else:
            self.push(run, "plan", 0, plan_task, self.settings.chunk)

    def push(self, run: Run, phase: str, start: int, function, *args) -> None:
        tag = (run.job.number, phase, start)
        heapq.heappush(self.queue, (run.job.number, self.PHASES[phase], start, tag, function, args))

    # -- the loop ---------------------------------------------------------------------

    def run(self, engine, progress) -> None:
        self.engine = engine
        try:
            while any(run.active for run in self.runs):
                self.dispatch()
                for finished in engine.wait(0.2):
                    self.handle(finished)
                progress.show(self)
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        for run in self.runs:
            if run.state == "running":
                run.state = "interrupted"
                run.seconds = time.perf_counter() - run.started
                self.manifest.record(run.job, state="interrupted")
            elif run.state == "waiting":
                run.state = "not started"

    def dispatch(self) -> None:
        while self.queue and self.engine.capacity() > 0:
            number, _, _, tag, function, args = heapq.heappop(self.queue)
            run = self.runs[number - 1]
            if not run.active:
                continue
            if run.started is None:
                run.started, run.state = time.perf_counter(), "running"
                self.manifest.record(run.job, state="running")
            self.engine.submit(tag, self.timeout(run, tag), function, run.spec, *args)

    def timeout(self, run: Run, tag) -> float:
        if self.settings.task_timeout is not None:
            return self.settings.task_timeout
        _, phase, start = tag
        if phase == "part":
            frames = next(stop - first for first, stop in run.parts if first == start)
        elif phase == "plan":  # it renders the job itself when it fits one part
            frames = min(run.job.frames or self.settings.chunk, self.settings.chunk)
        else:
            frames = run.count or run.job.frames or 1
        return TIMEOUT_SECONDS + TIMEOUT_PER_FRAME * frames

    def handle(self, finished) -> None:
        number, phase, start = finished.tag
        run = self.runs[number - 1]
        if finished.status == "requeue":  # it never started: no attempt spent
            if run.active:
                self._repush(run, phase, start)
            return
        run.attempts.append(_attempt(finished))
        if not run.active:
            if phase == "part" and finished.status == "done":
                self._discard(run, start)
            return
        if finished.status == "done":
            getattr(self, f"_{phase}_done")(run, start, finished.value)
            return
        if finished.status == "error" and finished.value.code == "BATCH_WORKER":
            raise SkincliError(finished.value.message, code="BATCH_WORKER")
        failures = run.failures.get(finished.tag, 0) + 1
        run.failures[finished.tag] = failures
        if finished.status == "error" and finished.value.is_input_error:
            self.fail(run, finished.value.line())
        elif failures > self.settings.retries:
            what = finished.value.line() if finished.status == "error" else finished.value
            self.fail(run, f"{what} (tried {failures} times)")
        else:
            self._repush(run, phase, start)

    def _repush(self, run: Run, phase: str, start: int) -> None:
        if phase in ("plan", "export"):
            self._queue_first(run)
        elif phase == "part":
            stop = next(s for first, s in run.parts if first == start)
            self.push(run, "part", start, part_task, run.plan.plan, (start, stop))
        else:
            self.push(run, "assemble", 0, assemble_task, run.count, run.plan.fps, run.plan.output)

    def _plan_done(self, run: Run, start, plan) -> None:
        run.plan, run.count, run.warnings = plan, plan.count, plan.warnings
        if plan.outputs is not None:  # it fitted one part: rendered and written already
            run.frames += plan.count
            self.finish(run, plan.outputs)
            return
        parts = frame_parts(plan.count, plan.chunk, frames=self.settings.chunk)
        run.parts = [(part.start, part.stop) for part in parts]
        Path(run.spec.parts).mkdir(parents=True, exist_ok=True)
        for part in run.parts:
            if part_path(run.spec.parts, part).is_file():
                continue  # rendered by an earlier, interrupted run
            run.remaining.add(part)
            self.push(run, "part", part[0], part_task, plan.plan, part)
        if not run.remaining:
            self._repush(run, "assemble", 0)

    def _part_done(self, run: Run, start, frames: int) -> None:
        before = len(run.remaining)
        run.remaining = {p for p in run.remaining if p[0] != start}
        if len(run.remaining) == before:
            return  # a duplicate of a part already in
        run.frames += frames
        if not run.remaining:
            self._repush(run, "assemble", 0)

    def _assemble_done(self, run: Run, start, outputs: dict) -> None:
        self.finish(run, outputs)

    def _export_done(self, run: Run, start, outputs: dict) -> None:
        self.finish(run, outputs)

    def _discard(self, run: Run, start: int) -> None:
        """A part that came back after its job was assembled or failed: not kept (nor its
        folder, once empty)."""
        if run.spec is None:
            return
        for part in run.parts:
            if part[0] == start:
                part_path(run.spec.parts, part).unlink(missing_ok=True)
        remove_if_empty(Path(run.spec.parts))

    def finish(self, run: Run, outputs: dict) -> None:
        import shutil

        run.state, run.outputs = "done", outputs
        run.seconds = time.perf_counter() - (run.started or self.started)
        if run.spec is not None:
            shutil.rmtree(run.spec.parts, ignore_errors=True)
            if run.spec.poster is not None and Path(run.spec.poster).is_file():
                run.poster = str(Path(run.spec.poster).relative_to(self.outdir))
        self.manifest.record(run.job, state="done", outputs=outputs, frames=run.count, error=None,
                             warnings=run.warnings, poster=run.poster,
                             seconds=round(run.seconds, 3))

    def fail(self, run: Run, error: str) -> None:
        import shutil

        place = run.job.place
        run.state, run.error = "failed", error if error.startswith(place + ":") else f"{place}: {error}"
        if run.started is not None:
            run.seconds = time.perf_counter() - run.started
        self.manifest.record(run.job, state="failed", error=run.error, outputs={})
        if run.spec is not None:
            shutil.rmtree(run.spec.parts, ignore_errors=True)

    def counts(self) -> dict:
        states = [run.state for run in self.runs]
        return {s: states.count(s) for s in ("done", "skipped", "failed", "interrupted", "not started")}


def _attempt(finished) -> dict:
    number, phase, start = finished.tag
    task = phase if phase != "part" else f"part {start}"
    entry = {"task": task, "status": finished.status, "host": finished.host, "worker": finished.worker}
    if finished.seconds is not None:
        entry["seconds"] = round(finished.seconds, 4)
    if finished.status != "done":
        entry["error"] = finished.value.line() if finished.status == "error" else str(finished.value)
    return entry
