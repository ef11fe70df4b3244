"""The Dask distributed engine (see ``engines`` for the interface).

Contract:

- The scheduler is ``--scheduler ADDRESS``, else ``--scheduler-file FILE`` (as
  dask-jobqueue and SLURM set-ups write), else Dask's own configuration
  (``DASK_SCHEDULER_ADDRESS``, ``scheduler-address``); with none, a LocalCluster of
  single-threaded worker processes on 127.0.0.1 is started, and stderr says so.
- One retry budget: while the batch runs the scheduler's ``allowed-failures`` is 0, so a
  task whose worker dies comes back at once and only skincli decides whether it runs
  again, and its ``worker-saturation`` is 1.0, so a worker holds only the task it runs
  (a dying worker takes no queued task down with it). Both are set on a local cluster,
  and on an external scheduler for the batch's lifetime, then restored.
- Every worker's skincli version is checked against this one before anything is
  submitted; a worker that does not match fails the batch, named.
- Each task says when it starts, and where (an event on a topic of this batch's own),
  so a task's timeout counts from its start on a worker, never from its wait in a
  queue; past it the task is cancelled and that worker restarted through its nanny (or,
  without one, removed from the scheduler). A task lost before it started (queued on a
  worker that died) runs again without counting as an attempt.
- A worker that holds a task and never says it started it (stopped or hung before its
  event left, or before it took the task) is silent: once the scheduler has shown the
  task on that worker for longer than its timeout, it is timed out the same way; so is a
  task whose result stays on a worker that stopped before handing it over (fetching it
  waits at most ``FETCH_SECONDS``). Without this the batch would wait for Dask's worker
  TTL (minutes).
- Dask's log lines go through skincli's: ``--quiet`` shows none, ``--debug`` shows them
  all, otherwise errors only, as ``skincli: dask: ...``.
- Up to ``IN_FLIGHT_PER_THREAD`` tasks per worker thread (and a few more) are handed
  over at once, so a worker never waits a round trip for its next task.
"""

from __future__ import annotations

import logging
import sys
import time
import uuid

from ..errors import SkincliError
from .engines import Finished, timed_task
from .tasks import host

IN_FLIGHT_PER_THREAD = 2
IN_FLIGHT_EXTRA = 2
WATCH_SECONDS = 0.5  # the longest wait between looks at the timeouts
PROCESSING_SECONDS = 2.0  # the longest wait between asking the scheduler where tasks are
FETCH_SECONDS = 20.0  # the longest wait for a finished task's result (a few ms normally)
CONNECT_SECONDS = 30


def _dask_task(topic, function, args):
    """Say this task started (and where); run it. Task errors come back as values; only
    a lost worker is a Dask error."""
    from distributed import get_worker

    from ..parallel import TaskError

    worker = get_worker()
    address = worker.address
    worker.log_event(topic, {"key": worker.get_current_task(), "worker": address, "host": host()})
    try:
        value, seconds = timed_task(function, args)
        return "done", value, host(), address, seconds
    except Exception as error:
        return "error", TaskError.of(error), host(), address, None


def _identity():
    from .. import __version__

    return host(), __version__


# What the scheduler must be while a batch runs (see the module): its config key, its
# attribute on the Scheduler, the value.
SCHEDULER_SETTINGS = (("distributed.scheduler.allowed-failures", "allowed_failures", 0),
                      ("distributed.scheduler.worker-saturation", "WORKER_SATURATION", 1.0))


def _set_scheduler(values: dict, dask_scheduler=None) -> dict:
    """Set scheduler attributes; -> their previous values."""
    previous = {name: getattr(dask_scheduler, name) for name in values if hasattr(dask_scheduler, name)}
    for name, value in values.items():
        if name in previous:
            setattr(dask_scheduler, name, value)
    return previous


async def _remove_worker(address, dask_scheduler=None):
    await dask_scheduler.remove_worker(address, stimulus_id=f"skincli-timeout-{time.time()}",
                                       close=True)


class _Pending:
    def __init__(self, tag, timeout):
        self.tag, self.timeout = tag, timeout
        self.started = None  # time.monotonic() of its start event
        self.held = None  # time.monotonic() it was first seen on ``worker``, not started
        self.worker, self.host = "", ""


class DaskEngine:
    name = "dask"

    def __init__(self, settings, backend, say):
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise SkincliError("--engine dask needs Dask distributed: pip install 'skincli[dask]'",
                               code="BATCH_ENGINE") from None
        route_logging(settings.quiet, settings.debug)
        self.cluster, self.client, self._restore = None, None, None
        self.futures: dict = {}  # future -> _Pending
        self._by_key: dict = {}  # task key -> _Pending
        self._threads, self._asked = 1, 0.0
        self._looked = 0.0  # time.monotonic() of the last look at the scheduler's processing
        self.topic = f"skincli-batch-{uuid.uuid4().hex}"
        address = settings.scheduler or dask.config.get("scheduler-address", None)
        self.where = address or settings.scheduler_file
        try:
            if self.where is None:
                self.client = self._local_cluster(settings, backend, say, LocalCluster, Client, dask)
            elif address is not None:
                self.client = Client(address, timeout=CONNECT_SECONDS)
            else:
                self.client = Client(scheduler_file=settings.scheduler_file, timeout=CONNECT_SECONDS)
            if self.cluster is None:
                self._restore = self.client.run_on_scheduler(
                    _set_scheduler, {name: value for _, name, value in SCHEDULER_SETTINGS})
            self.check_workers()
            self.client.subscribe_topic(self.topic, self._started)
        except (OSError, TimeoutError, ValueError) as error:
            self.close(True)
            raise SkincliError(f"cannot reach the Dask scheduler {self.where or '(local)'}: "
                               f"{str(error).splitlines()[0] if str(error) else type(error).__name__}",
                               code="BATCH_ENGINE") from None
        except BaseException:
            self.close(True)
            raise
        self.workers = settings.workers if self.cluster is not None else self.threads()

    def _local_cluster(self, settings, backend, say, LocalCluster, Client, dask):
        from ..parallel import worker_environment

        say(f"skincli: no Dask scheduler given (--scheduler, --scheduler-file or "
            f"DASK_SCHEDULER_ADDRESS): starting a local cluster of {settings.workers} workers "
            "on 127.0.0.1")
        preload = ["skincli.batch.gpus"] if backend == "egl" else []
        with dask.config.set({key: value for key, _, value in SCHEDULER_SETTINGS}):
            self.cluster = LocalCluster(
                n_workers=settings.workers, threads_per_worker=1, processes=True,
                host="127.0.0.1", dashboard_address=None, silence_logs=_worker_level(settings),
                env=worker_environment(settings.workers), preload=preload)
        return Client(self.cluster)

    def describe(self) -> dict:
        return {"engine": self.name, "workers": self.workers, "scheduler": self.where or "local cluster"}

    def check_workers(self) -> None:
        from .. import __version__

        try:
            found = self.client.run(_identity)
        except Exception as error:
            raise SkincliError(f"a Dask worker cannot run skincli ({type(error).__name__}: "
                               f"{str(error).splitlines()[0] if str(error) else ''}): install "
                               f"skincli {__version__} on every worker", code="BATCH_WORKER") from None
        for address, (name, version) in sorted(found.items()):
            if version != __version__:
                raise SkincliError(f"the worker {address} on {name} runs skincli {version}, this "
                                   f"batch {__version__}: install one version everywhere",
                                   code="BATCH_WORKER")

    def threads(self) -> int:
        now = time.monotonic()
        if now - self._asked > 2.0:
            self._asked = now
            info = self.client.scheduler_info()
            self._threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        return self._threads

    def capacity(self) -> int:
        return max(self.threads(), 1) * IN_FLIGHT_PER_THREAD + IN_FLIGHT_EXTRA - len(self.futures)

    def submit(self, tag, timeout, function, *args) -> None:
        future = self.client.submit(_dask_task, self.topic, function, args, pure=False)
        pending = self.futures[future] = _Pending(tag, timeout)
        self._by_key[future.key] = pending

    def _started(self, event) -> None:
        """A task's start event (called on the client's event loop thread)."""
        _, message = event
        pending = self._by_key.get(message.get("key"))
        if pending is not None and pending.started is None:
            pending.worker, pending.host = message["worker"], message["host"]
            pending.started = time.monotonic()

    def wait(self, seconds: float) -> list[Finished]:
        from distributed import wait

        if not self.futures:
            time.sleep(seconds)
            return []
        finished = self._watch()
        try:
            done, _ = wait(list(self.futures), timeout=min(seconds, WATCH_SECONDS),
                           return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = ()
        for future in done:
            pending = self.futures.pop(future)
            self._by_key.pop(future.key, None)
            finished.append(self._outcome(future, pending))
        return finished

    def _outcome(self, future, pending: _Pending) -> Finished:
        if future.status == "finished":
            try:
                status, value, name, address, seconds = future.result(timeout=FETCH_SECONDS)
            except TimeoutError:  # its result is on a worker that stopped answering
                return self._give_up(future, pending, f"its result did not come from its "
                                     f"worker within {FETCH_SECONDS:g} s")
            return Finished(pending.tag, status, value, name, address, seconds)
        error = future.exception() if future.status == "error" else None
        text = str(error).splitlines()[0] if error is not None and str(error) else ""
        if pending.started is None:  # it never ran: queued on a worker that went away
            return Finished(pending.tag, "requeue", "its worker went away before it started")
        return Finished(pending.tag, "lost",
                        f"a worker died or went away ({type(error).__name__}: {text})",
                        pending.host, pending.worker)

    def _watch(self) -> list[Finished]:
        """Give up the tasks past their timeout: from their start, or, never started, from
        when the scheduler first showed them on the worker that holds them."""
        now = time.monotonic()
        self._look_for_silent_workers(now)
        late = [(future, pending) for future, pending in self.futures.items()
                if pending.timeout is not None
                and now - (pending.started or pending.held or now) > pending.timeout]
        return [self._time_out(future, pending) for future, pending in late]

    def _look_for_silent_workers(self, now: float) -> None:
        waiting = {key: pending for key, pending in self._by_key.items()
                   if pending.started is None and pending.timeout is not None}
        if not waiting or now - self._looked < PROCESSING_SECONDS:
            return
        self._looked = now
        try:
            processing = self.client.processing()
        except Exception:  # the scheduler is busy or going: look again next time
            return
        for worker, keys in processing.items():
            for key in keys:
                pending = waiting.get(key)
                if pending is not None and pending.started is None and pending.worker != worker:
                    pending.worker, pending.held = worker, now

    def _time_out(self, future, pending: _Pending) -> Finished:
        del self.futures[future]
        self._by_key.pop(future.key, None)
        silent = "" if pending.started is not None else " (it never said it started: stopped or hung)"
        return self._give_up(future, pending, f"no result within its timeout of "
                             f"{pending.timeout:g} s{silent}")

    def _give_up(self, future, pending: _Pending, why: str) -> Finished:
        """Cancel a task (so Dask does not run it again when its result goes) and restart
        the worker that holds it: -> its "timeout"."""
        worker = pending.worker or self._holder(future)
        future.cancel()
        how = "restarted"
        try:
            self.client.restart_workers([worker], raise_for_error=True)
        except Exception:  # no nanny, or it could not restart it: the scheduler drops it
            how = "removed from the scheduler"
            try:
                self.client.run_on_scheduler(_remove_worker, worker)
            except Exception:
                how = "left as it is (it could not be removed)"
        return Finished(pending.tag, "timeout", f"{why}; its worker {worker} was {how}",
                        pending.host, worker)

    def _holder(self, future) -> str:
        try:
            return next(iter(self.client.who_has([future]).get(future.key, ())), "")
        except Exception:
            return ""

    def close(self, now: bool = False) -> None:
        if self.client is not None:
            try:
                self.client.unsubscribe_topic(self.topic)
            except Exception:
                pass
        if self.client is not None and self.futures:
            try:
                self.client.cancel(list(self.futures))
            except Exception:
                pass
        if self._restore is not None:
            try:
                self.client.run_on_scheduler(_set_scheduler, self._restore)
            except Exception:
                pass
        for part in (self.client, self.cluster):
            if part is not None:
                try:
                    part.close()
                except Exception:  # closing after a failure may fail again
                    pass
        self.futures = {}


def _worker_level(settings):
    """Log level of a local cluster's worker processes (their lines reach our stderr)."""
    if settings.debug:
        return logging.INFO
    return logging.CRITICAL + 1 if settings.quiet else logging.ERROR


class _Lines(logging.Handler):
    def emit(self, record: logging.LogRecord) -> None:
        try:
            message = record.getMessage().splitlines()[0] if record.getMessage() else ""
            print(f"skincli: dask: {record.levelname.lower()}: {message}", file=sys.stderr)
        except Exception:  # logging must never fail the batch
            pass


def route_logging(quiet: bool, debug: bool) -> None:
    """Dask's loggers in this process write through skincli's lines, at skincli's
    level: nothing under --quiet, everything under --debug, errors otherwise."""
    level = logging.DEBUG if debug else (logging.CRITICAL + 1 if quiet else logging.ERROR)
    handler = _Lines()
    handler.setLevel(level)  # records of child loggers with levels of their own stop here too
    for name in ("distributed", "dask", "tornado"):
        logger = logging.getLogger(name)
        logger.handlers = [handler]
        logger.setLevel(level)
        logger.propagate = False
