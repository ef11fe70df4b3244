"""Engines: where tasks run. The scheduler sees only this interface:

- ``capacity()``: how many more tasks to hand over now (an engine may take more than it
  has workers, so the next task is already waiting where it runs);
- ``submit(tag, timeout, function, *args)``: run ``tasks.run_task(function, *args)``;
  ``timeout`` seconds from when it starts (None: no limit), after which the task is
  given up, its worker restarted or replaced, and its outcome "timeout";
- ``wait(seconds)`` -> ``[Finished]``: what finished meanwhile: "done" (value: its
  result), "error" (value: a ``parallel.TaskError``), "lost" (its worker died),
  "timeout", or "requeue" (it never started: the worker it waited on went away), with
  the host and worker it ran on and, when done, the seconds it took
  there;
- ``close(now)``: stop; ``now`` does not wait for running tasks.

No engine retries anything: the scheduler holds the one retry budget (``--retries``).
``LocalEngine`` is worker processes here (``parallel.WorkerPool``); ``DaskEngine``
(``dask_engine``) is a Dask distributed cluster.
"""

from __future__ import annotations

import socket
import time
from dataclasses import dataclass
from typing import Any

from . import gpus
from .tasks import run_task


@dataclass
class Finished:
    tag: Any
    status: str  # done, error, lost, timeout
    value: Any
    host: str = ""
    worker: str = ""
    seconds: float | None = None  # on the worker, for a task done


def timed_task(function, args):
    """(result, seconds it took) of a task on a worker."""
    started = time.perf_counter()
    value = run_task(function, *args)
    return value, time.perf_counter() - started


def _pool_task(state, function, args):
    return timed_task(function, args)


class LocalEngine:
    """Worker processes on this machine, one task each at a time; with EGL on a host
    with GPUs each worker takes its own device (``gpus``)."""

    name = "local"

    def __init__(self, workers: int, backend: str | None = None):
        from ..parallel import WorkerPool, prepare_render_workers, worker_environment

        self.workers = workers
        self.host = socket.gethostname()
        self.devices = gpus.devices() if backend == "egl" else []
        if backend is not None:
            prepare_render_workers(backend)  # workers start with the GL stack loaded
        self.pool = WorkerPool(workers, environment=worker_environment(workers),
                               slot_environment=lambda slot: gpus.slot_environment(slot, self.devices))
        self._pids: dict = {}  # tag -> pid of the worker running it

    def describe(self) -> dict:
        return {"engine": self.name, "workers": self.workers, "scheduler": None}

    def capacity(self) -> int:
        return self.pool.idle()

    def submit(self, tag, timeout, function, *args) -> None:
        self._pids[tag] = self.pool.submit(tag, _pool_task, function, args, timeout=timeout)

    def wait(self, seconds: float) -> list[Finished]:
        finished = []
        for outcome in self.pool.wait(seconds):
            value, took = outcome.value if outcome.status == "done" else (outcome.value, None)
            finished.append(Finished(outcome.tag, outcome.status, value, self.host,
                                     f"pid {self._pids.pop(outcome.tag, '?')}", took))
        return finished

    def close(self, now: bool = False) -> None:
        self.pool.terminate() if now else self.pool.close()


def default_workers(backend: str | None, cores: int) -> int:
    """--workers auto: one per GPU when rendering with EGL on GPUs, else one per core."""
    found = gpus.devices() if backend == "egl" else []
    return len(found) or cores
