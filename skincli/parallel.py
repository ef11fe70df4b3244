"""Work spread over worker processes: a small process pool that knows which task each
worker runs, and frames rendered (or exported) by several processes and handed back in
order, for ``--jobs N|auto`` of ``render`` and ``export``.

Workers come from multiprocessing's fork server where the platform has one (Linux,
macOS), else they are spawned; never forked from this process, whose GL context and
numba thread pool must not be inherited. Rendering workers are forked from a server that
imported pyrender and numba once (``prepare_render_workers``), so each starts in
milliseconds instead of importing them again (~1 s of CPU each). Each worker builds its own
state once (``setup``: e.g. a Renderer, one GL context) and then runs tasks one at a
time, so the parent always knows which task a worker was running when it died: that
task alone is lost and can be run again (``WorkerPool``). Results travel back through
pipes; ``ordered`` keeps at most ``window`` tasks in flight or waiting, so memory stays
bounded however long the clip, and yields results in task order.

    with WorkerPool(2, _render_setup, (rig, plan)) as pool:
        for frames in ordered(pool, _render_part, parts, window=4):
            ...

A render is split into short parts (``render_parts``: about 8 frames at 640x480), not
the skinning chunks one process poses at once: the first pictures reach the encoder
after a part instead of a chunk, and the workers finish within a part of each other. A
frame's bytes do not depend on the batch it was posed in (``frames``), so the pictures
are the same bytes as with ``--jobs 1``.
"""

from __future__ import annotations

import contextlib
import os
import signal
import threading
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Iterator

# Estimated cost of one rendered frame in one process (software GL on this class of
# machine): a fixed part (posing, pyrender's calls, the shadow, encoding) and a part per
# pixel. Fitted to the default cat render on a 2-core AMD EPYC (2026-12-25): 5.9, 7.7,
# 13.3, 21.4 and 30.0 ms a frame from 160x120 to 1920x1080.
FRAME_SECONDS = 0.008
PIXEL_SECONDS = 1.1e-8
# Below this much estimated work one process is faster: the workers' start (the fork
# server importing numpy, pyrender and numba once, then a GL context in each) is not
# paid back. Measured there (--jobs 1 against 2): 31 frames at 640x480 2.19 against
# 2.29 s, 61 frames 2.67 against 2.55 s, 121 frames at 320x240 2.94 against 2.42 s.
PARALLEL_FROM_SECONDS = 0.6
# Loaded once by the fork server before it forks rendering workers (see the module).
RENDER_PRELOAD = ("skincli.preload",)
# A rendering worker's part: about this much estimated work, and no more than
# PART_BYTES of pictures (what travels back at once). 32-frame parts (one skinning chunk)
# held back the first pictures ~0.6 s and left one worker idle for up to half a part at
# the end; at 8 frames a part's message still costs nothing beside its drawing.
PART_SECONDS = 0.1
PART_BYTES = 32 * 2**20
# OBJ text costs ~4 us a vertex per frame to format; .npz and .ply are array copies,
# cheaper than sending the arrays between processes.
OBJ_VERTEX_SECONDS = 4e-6


# ----------------------------------------------------------------------------------------
# How many processes


def available_cores() -> int:
    """The cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def choose_jobs(requested, parts: int, estimated_seconds: float, cores: int | None = None) -> int:
    """Processes to use: an explicit count (no more than there are parts), or for
    "auto" one per core (of ``cores``, default all) when the work is estimated to take
    PARALLEL_FROM_SECONDS or more in one process, else 1."""
    if requested != "auto":
        return max(1, min(int(requested), parts))
    if estimated_seconds < PARALLEL_FROM_SECONDS:
        return 1
    return max(1, min(available_cores() if cores is None else cores, parts))


def frame_parts(count: int, step: int, jobs: int = 1, frames: int | None = None) -> list[slice]:
    """Consecutive slices covering ``count`` frames, each a multiple of ``step`` frames
    long (the last may be shorter): about four per process of ``jobs`` so the processes
    finish together, or, given ``frames``, that many frames rounded up to a multiple of
    ``step`` (batch's ``--chunk``)."""
    step = max(1, int(step))
    if frames is None:
        batches = -(-count // step)
        per_part = max(1, -(-batches // max(4 * jobs, 1)))
    else:
        per_part = max(1, -(-max(1, int(frames)) // step))
    size = per_part * step
    return [slice(start, min(start + size, count)) for start in range(0, count, size)]


def _context():
    """multiprocessing's fork server where there is one, else spawn."""
    import multiprocessing

    method = "forkserver" if "forkserver" in multiprocessing.get_all_start_methods() else "spawn"
    return multiprocessing.get_context(method)


@contextlib.contextmanager
def interrupts_deferred():
    """Ctrl-C (SIGINT) held back while processes start, so that they are born ignoring it
    (a blocked signal stays blocked across fork and exec, and the fork server and its
    workers never unblock it): a Ctrl-C that lands while the fork server is still
    importing pyrender must not print its traceback. The parent gets the signal as soon
    as the block ends. multiprocessing's resource tracker, which the fork server needs,
    is started first: it blocks and then unblocks SIGINT around its own start, which
    would undo this block."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not threading.main_thread():
        yield
        return
    from multiprocessing import resource_tracker

    resource_tracker.ensure_running()
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


def workers_likely(requested, output) -> bool:
    """Whether a render asked for ``requested`` jobs into ``output`` will use worker
    processes, known before the rig is read: an explicit count above 1 (and more than
    one picture). Starting the fork server then lets it load the GL stack and the
    compiled kernels (~1 s) while this process reads the rig. "auto" decides once the
    rig is read (``render_jobs``, ~0.1 s later): a server started for a render that then
    stays in one process took a core from it for that second (a 9-frame video, 1.71 s
    against 1.45 s without it)."""
    if requested == "auto":
        return False
    return int(requested) > 1 and not str(output).lower().endswith(".png")


def prepare_render_workers(backend: str) -> None:
    """Start the fork server now, importing the GL stack for ``backend`` once, so that
    it loads while this process reads the rig and fits the camera. The server keeps the
    platform and preloads of its first start: call this before any pool starts."""
    context = _context()
    if context.get_start_method() != "forkserver":
        return
    from multiprocessing import forkserver

    from .render import choose_backend

    # PyOpenGL fixes its platform on import: the server imports pyrender for this one.
    os.environ.setdefault("PYOPENGL_PLATFORM", choose_backend(backend))
    context.set_forkserver_preload(list(RENDER_PRELOAD))
    with interrupts_deferred():
        forkserver.ensure_running()


def worker_environment(jobs: int) -> dict[str, str]:
    """Settings for each of ``jobs`` workers sharing the cores: llvmpipe (software GL)
    and the compiled kernels each get their share of threads, unless set already."""
    threads = str(max(1, available_cores() // max(jobs, 1)))
    environment = {}
    for name in ("LP_NUM_THREADS", "NUMBA_NUM_THREADS"):
        if name not in os.environ:
            environment[name] = threads
    return environment


# ----------------------------------------------------------------------------------------
# The pool


@dataclass(frozen=True)
class TaskError:
    """An exception raised in a worker, as plain data: its class name, message, skincli
    error code (for SkincliError) and traceback text."""

    kind: str
    message: str
    code: str | None = None
    trace: str = ""

    @classmethod
    def of(cls, error: BaseException) -> "TaskError":
        from .errors import SkincliError

        code = error.code if isinstance(error, SkincliError) else None
        # click's own text names the option ("Invalid value for '--size': ...").
        message = error.format_message() if hasattr(error, "format_message") else str(error)
        return cls(type(error).__name__, message, code,
                   "".join(traceback.format_exception(type(error), error, error.__traceback__)))

    @property
    def is_input_error(self) -> bool:
        """A problem with the job itself (bad input or options): running it again
        gives the same error."""
        return self.code is not None or self.kind in ("UsageError", "BadParameter",
                                                      "BadOptionUsage", "NoSuchOption")

    def line(self) -> str:
        """One line, as the command line prints it."""
        first = (self.message.splitlines() or [""])[0]
        if self.is_input_error:
            return first
        return f"{self.kind}: {first}" if first else self.kind

    def exception(self) -> Exception:
        from .errors import SkincliError

        if self.code is not None:
            return SkincliError(self.message, code=self.code)
        return WorkerError(self.line())


class WorkerError(RuntimeError):
    """A worker's task failed (not an input error), or a worker died."""


@dataclass
class Outcome:
    """What became of a task: status "done" (value: its result), "error" (value: a
    TaskError), "lost" (the worker died running it; value: its exit description) or
    "timeout" (no result within the task's timeout: the worker was killed and replaced;
    value: what happened)."""

    tag: Any
    status: str
    value: Any


@dataclass
class _Worker:
    process: Any
    connection: Any
    slot: int = 0  # its place in the pool: a replacement takes the same environment
    task: Any = None  # tag of the task it runs, None when idle
    deadline: float | None = None  # time.monotonic() by which its task must be done
    timeout: float | None = None


def _stopped(signum, frame):
    raise SystemExit(128 + signum)


def _serve(connection, environment) -> None:
    """A worker's life: build its state from the first message, then run tasks until
    told to stop or the parent goes away. Ctrl-C is the parent's to handle (it stops the
    workers)."""
    _become_worker(environment)
    state, failed = None, None
    try:
        setup, setup_args = connection.recv()
    except (EOFError, OSError):
        return
    if setup is not None:
        try:
            state = setup(*setup_args)
        except Exception as error:
            failed = TaskError.of(error)
    while True:
        try:
            message = connection.recv()
        except (EOFError, OSError):
            return
        if message is None:
            return
        tag, function, args = message
        if failed is not None:
            reply = (tag, "error", failed)
        else:
            try:
                reply = (tag, "done", function(state, *args))
            except Exception as error:
                reply = (tag, "error", TaskError.of(error))
        try:
            _send_reply(connection, reply)
        except (BrokenPipeError, OSError):
            return


# A reply's arrays (a part's pictures: megabytes) travel beside its pickle, as they lie in
# memory (pickle protocol 5's out-of-band buffers): Connection.send would first copy them
# into one pickled bytes object (~9 ms of a worker's CPU for eight 640x480 frames, against
# ~1 ms this way), and unpickling would copy them again.

def _send_reply(connection, reply) -> None:
    import io
    from multiprocessing.reduction import ForkingPickler

    buffers, head = [], io.BytesIO()
    # (file, protocol, fix_imports, buffer_callback): ForkingPickler takes them by position.
    ForkingPickler(head, 5, True, buffers.append).dump(reply)
    views = [buffer.raw() for buffer in buffers]
    connection.send((head.getvalue(), [view.nbytes for view in views]))
    for view in views:
        connection.send_bytes(view)


def _receive_reply(connection):
    """What ``_send_reply`` sent; its arrays land in writable buffers of their own."""
    import pickle

    head, sizes = connection.recv()
    buffers = [bytearray(size) for size in sizes]
    for buffer in buffers:
        connection.recv_bytes_into(buffer)
    return pickle.loads(head, buffers=buffers)


def _become_worker(environment: dict) -> None:
    """Signals, environment and threads of a freshly started worker."""
    import multiprocessing
    import sys

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # Being stopped unwinds the task, so its writers remove their temporary files.
    signal.signal(signal.SIGTERM, _stopped)
    # The whole environment, as a spawned process would have it: a fork server keeps
    # the one it started with.
    os.environ.clear()
    os.environ.update(environment)
    # numba's thread pool takes a multiprocessing lock when the start method has "fork"
    # in its name; the fork server's is a named semaphore that a stopped worker leaves
    # behind, and the resource tracker warns of it at exit. Under "spawn" it takes none
    # (this worker never starts processes of its own).
    multiprocessing.set_start_method("spawn", force=True)
    # A fork server's numba read NUMBA_NUM_THREADS before this worker's share was set.
    numba = sys.modules.get("numba")
    threads = environment.get("NUMBA_NUM_THREADS")
    if numba is not None and threads:
        try:
            numba.set_num_threads(min(int(threads), numba.config.NUMBA_NUM_THREADS))
        except (ValueError, RuntimeError, AttributeError):
            pass  # numba's own default stands
        # numba re-reads its settings from the environment whenever it compiles, and
        # refuses a NUMBA_NUM_THREADS that differs from the pool it launched: a worker
        # that had to compile a kernel (a cold cache) failed with RuntimeError. The
        # share set above stands; the variable names the pool numba has.
        pool = getattr(getattr(numba, "config", None), "NUMBA_NUM_THREADS", None)
        if pool is not None:
            os.environ["NUMBA_NUM_THREADS"] = str(pool)


class WorkerPool:
    """``count`` worker processes (forked by the fork server, or spawned), each running
    one task at a time.

    ``setup(*setup_args)`` runs once in each worker and its result is passed as the
    first argument of every task function there: ``function(state, *args)``. Functions
    and arguments must be picklable (module-level functions). A worker that dies is
    replaced, and its task reported "lost"; one whose task outlives its ``timeout`` is
    killed (SIGKILL: a stopped or hung process cannot be asked) and replaced, and its
    task reported "timeout". ``slot_environment(i)`` adds settings of worker ``i``'s own
    (a GPU each); a replacement gets those of the worker it replaces."""

    def __init__(self, count: int, setup: Callable | None = None, setup_args: tuple = (),
                 environment: dict | None = None,
                 slot_environment: Callable[[int], dict] | None = None):
        self._context = _context()
        self._setup, self._setup_args = setup, setup_args
        self._environment = {**os.environ, **(environment or {})}
        self._slot_environment = slot_environment
        self._workers: list[_Worker] = []
        self.replaced = 0
        try:
            for slot in range(count):
                self._workers.append(self._start(slot))
            for worker in self._workers:  # all start importing before the first is sent this
                self._send_setup(worker)
        except BaseException:
            self.terminate()
            raise

    def _start(self, slot: int) -> _Worker:
        environment = self._environment
        if self._slot_environment is not None:
            environment = {**environment, **self._slot_environment(slot)}
        parent_end, child_end = self._context.Pipe()
        process = self._context.Process(target=_serve, args=(child_end, environment),
                                         daemon=True, name="skincli-worker")
        with interrupts_deferred():
            process.start()
        child_end.close()
        return _Worker(process, parent_end, slot)

    def _send_setup(self, worker: _Worker) -> None:
        """The setup goes through the worker's own pipe, not the start-up data: a worker
        that dies while starting then shows as a closed pipe, never a blocked start."""
        try:
            worker.connection.send((self._setup, self._setup_args))
        except (BrokenPipeError, OSError):
            pass  # its first task is reported lost

    @property
    def size(self) -> int:
        return len(self._workers)

    def idle(self) -> int:
        return sum(worker.task is None for worker in self._workers)

    def busy(self) -> int:
        return len(self._workers) - self.idle()

    def submit(self, tag, function: Callable, *args, timeout: float | None = None) -> int:
        """Give the task to an idle worker (there must be one: see ``idle``); -> that
        worker's process id. ``timeout``: seconds it may take (None: no limit)."""
        import time

        worker = next(w for w in self._workers if w.task is None)
        worker.task, worker.timeout = tag, timeout
        worker.deadline = None if timeout is None else time.monotonic() + timeout
        try:
            worker.connection.send((tag, function, args))
        except (BrokenPipeError, OSError):
            pass  # the worker died; ``wait`` reports its task lost
        return worker.process.pid

    def wait(self, timeout: float | None = None) -> list[Outcome]:
        """Outcomes of tasks that finished, were lost or timed out within ``timeout``
        seconds."""
        import time
        from multiprocessing.connection import wait

        busy = [w for w in self._workers if w.task is not None]
        if not busy:
            return []
        deadlines = [w.deadline for w in busy if w.deadline is not None]
        if deadlines:
            until = max(0.0, min(deadlines) - time.monotonic())
            timeout = until if timeout is None else min(timeout, until)
        waitables = {}
        for worker in busy:
            waitables[worker.connection] = worker
            waitables[worker.process.sentinel] = worker
        ready = {id(waitables[r]) for r in wait(list(waitables), timeout)}
        outcomes = []
        now = time.monotonic()
        for worker in busy:
            if id(worker) in ready:
                outcomes.append(self._collect(worker))
            elif worker.deadline is not None and now >= worker.deadline:
                outcomes.append(self._time_out(worker))
        return outcomes

    def _collect(self, worker: _Worker) -> Outcome:
        tag = worker.task
        try:
            if worker.connection.poll():
                _, status, value = _receive_reply(worker.connection)
                worker.task = worker.deadline = None
                return Outcome(tag, status, value)
        except (EOFError, OSError):
            pass
        # Nothing to read: the process ended mid-task.
        worker.process.join(5)
        code = worker.process.exitcode
        self._replace(worker)
        how = f"killed by signal {-code}" if code is not None and code < 0 else f"exit status {code}"
        return Outcome(tag, "lost", f"a worker process died ({how})")

    def _time_out(self, worker: _Worker) -> Outcome:
        tag, seconds = worker.task, worker.timeout
        worker.process.kill()
        worker.process.join(5)
        self._replace(worker)
        return Outcome(tag, "timeout", f"no result within its timeout of {seconds:g} s; "
                       "its worker process was killed and replaced")

    def _replace(self, worker: _Worker) -> None:
        worker.connection.close()
        index = self._workers.index(worker)
        self._workers[index] = self._start(worker.slot)
        self._send_setup(self._workers[index])
        self.replaced += 1

    def close(self) -> None:
        """Stop the workers once their current tasks are done (or a few seconds pass)."""
        for worker in self._workers:
            try:
                worker.connection.send(None)
            except (BrokenPipeError, OSError):
                pass
        for worker in self._workers:
            worker.process.join(10)
        self.terminate()

    def terminate(self) -> None:
        """Stop every worker now (a stopped one too: it is killed)."""
        for worker in self._workers:
            if worker.process.is_alive():
                worker.process.terminate()
        for worker in self._workers:
            worker.process.join(5)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join(5)
            worker.connection.close()
        self._workers = []

    def __enter__(self):
        return self

    def __exit__(self, kind, error, trace):
        if kind is None:
            self.close()
        else:
            self.terminate()
        return False


def ordered(pool: WorkerPool, function: Callable, items: Iterable, window: int,
            retries: int = 1) -> Iterator:
    """``function(state, item)`` for each item on the pool's workers, yielded in the
    items' order. At most ``window`` results are in flight or waiting their turn. A
    task whose worker died runs again, at most ``retries`` times; a task that raises
    stops everything and its error is raised here.

    The dispatching runs in a thread, so workers get new tasks while the caller is busy
    with a result (writing frames); stopping the generator stops the workers."""
    items = list(items)
    results: dict[int, Any] = {}
    condition = threading.Condition()
    stop = threading.Event()
    failure: list[BaseException] = []

    def dispatch():
        attempts = [0] * len(items)
        waiting = list(range(len(items)))[::-1]  # stack: next index on top
        try:
            while not stop.is_set() and (waiting or pool.busy()):
                with condition:
                    low = shown[0]
                    while waiting and pool.idle() and waiting[-1] < low + window:
                        index = waiting.pop()
                        pool.submit(index, function, items[index])
                for outcome in pool.wait(0.05):
                    if outcome.status == "done":
                        with condition:
                            results[outcome.tag] = outcome.value
                            condition.notify_all()
                    elif outcome.status == "lost" and attempts[outcome.tag] < retries:
                        attempts[outcome.tag] += 1
                        waiting.append(outcome.tag)
                        waiting.sort(reverse=True)
                    elif outcome.status == "lost":
                        raise WorkerError(outcome.value)
                    else:
                        raise outcome.value.exception()
        except BaseException as error:  # handed to the caller's thread
            with condition:
                failure.append(error)
                condition.notify_all()

    shown = [0]  # index of the next result the caller takes
    thread = threading.Thread(target=dispatch, daemon=True, name="skincli-dispatch")
    thread.start()
    try:
        for index in range(len(items)):
            with condition:
                while index not in results and not failure:
                    condition.wait(0.1)
                if index not in results:
                    raise failure[0]
                value = results.pop(index)
                shown[0] = index + 1
            yield value
    finally:
        stop.set()
        thread.join()


# ----------------------------------------------------------------------------------------
# Rendering and exporting with several processes


def render_jobs(requested, poser, frame_count: int, size, style) -> int:
    """Processes for rendering ``frame_count`` frames of ``size`` (see ``choose_jobs``);
    1 when the style cannot be sent to another process (colours from a local function)."""
    import pickle

    width, height = size
    estimate = frame_count * (FRAME_SECONDS + PIXEL_SECONDS * width * height)
    jobs = choose_jobs(requested, len(render_parts(frame_count, size)), estimate)
    if jobs > 1:
        try:
            pickle.dumps(style)
        except (pickle.PicklingError, AttributeError, TypeError):
            return 1
    return jobs


def render_parts(frame_count: int, size, jobs: int = 1) -> list[slice]:
    """The parts workers render ``frame_count`` frames of ``size`` in: PART_SECONDS
    of estimated drawing each (PART_BYTES at most), and at least four per process."""
    width, height = size
    per_frame = FRAME_SECONDS + PIXEL_SECONDS * width * height
    frames = min(PART_SECONDS / per_frame, PART_BYTES / (3 * width * height))
    per_process = frame_count // (4 * max(jobs, 1))
    return frame_parts(frame_count, 1, frames=max(1, min(int(frames), per_process)))


def _render_setup(rig, plan, annotator=None):
    from .frames import Poser
    from .render import renderer_for

    poser = Poser(rig, plan.posing, len(plan))
    return poser, plan, annotator, renderer_for(poser, plan, faces=annotator is not None)


def _render_part(state, frames: slice):
    """(n, H, W, 3) uint8: the frames of one part of the plan, and their annotation
    records (None without an annotator)."""
    import numpy as np

    from .render import render_annotated, render_frames

    poser, plan, annotator, renderer = state
    if annotator is None:
        return np.stack(list(render_frames(poser, plan.part(frames), renderer))), None
    images, records = zip(*render_annotated(poser, plan.part(frames), annotator, renderer))
    return np.stack(images), list(records)


def frames_in_order(poser, plan, jobs: int = 1, annotator=None) -> Iterator:
    """The frames of ``plan`` as ``render.render_frames`` gives them, (H, W, 3) uint8 one
    at a time, rendered by ``jobs`` worker processes (each with its own GL context).
    With an ``annotations.Annotator``: (picture, record) pairs, as
    ``render.render_annotated`` gives them."""
    from .render import render_annotated, render_frames

    if jobs <= 1:
        if annotator is None:
            yield from render_frames(poser, plan)
        else:
            yield from render_annotated(poser, plan, annotator)
        return
    parts = render_parts(len(plan), plan.look.size, jobs)
    prepare_render_workers(plan.look.backend)
    with WorkerPool(jobs, _render_setup, (poser.rig, plan, annotator), worker_environment(jobs)) as pool:
        results = ordered(pool, _render_part, parts, window=jobs + 1)
        try:
            for frames, records in results:
                yield from (frames if records is None else zip(frames, records))
        finally:
            results.close()


def export_jobs(requested, vertex_count: int, kind: str, frame_count: int) -> int:
    """Processes for exporting ``frame_count`` frames of ``vertex_count`` vertices as
    ``kind`` (".npz", ".obj", ".ply"): auto uses several only for OBJ text, whose
    formatting dominates; the others copy arrays, cheaper than sending them between
    processes."""
    from .frames import chunk_size

    parts = len(frame_parts(frame_count, chunk_size(vertex_count), 1))
    estimate = frame_count * vertex_count * OBJ_VERTEX_SECONDS if kind == ".obj" else 0.0
    return choose_jobs(requested, parts, estimate)


def _export_setup(rig, posing, times):
    from .frames import Poser

    return Poser(rig, posing, len(times)), times


def _export_part(state, item):
    """One part's chunks (``Frames``, without normals for .npz) or frame files' bytes."""
    from .export import frame_file_bytes

    poser, times = state
    frames, paths = item
    if paths is None:
        return list(poser.chunks(times[frames], normals=False, first=frames.start))
    return list(frame_file_bytes(poser, times[frames], paths, first=frames.start))


def export_in_order(rig, posing, times, jobs: int, paths=None) -> Iterator:
    """The chunks of ``times`` (``frames.Frames``, without normals), or, given the
    per-frame ``paths`` of .obj/.ply files, each file's bytes; computed by ``jobs``
    processes, in order."""
    from .export import vertex_count
    from .frames import chunk_size

    parts = frame_parts(len(times), chunk_size(vertex_count(rig)), jobs)
    items = [(part, None if paths is None else paths[part]) for part in parts]
    with WorkerPool(jobs, _export_setup, (rig, posing, times), worker_environment(jobs)) as pool:
        results = ordered(pool, _export_part, items, window=jobs + 1)
        try:
            for result in results:
                yield from result
        finally:
            results.close()
