"""``skincli batch JOBS -o OUTDIR``: many render, weights and export jobs from a job
list, run on a process pool here or on a Dask cluster, resumable, each with the same
result as running the job by hand.

A job is one row of a CSV file or one object of a JSON Lines file: the command
(``command``: render, weights or export; default render), the rig (``rig``), the output
name (``output``, relative to OUTDIR), a name (``name``) and any option of the command as
a column (``size``, ``max_influences``, ``mode``, ``loop``, ...). Defaults for every row
come from the command line. The command's own option parser reads each row, so a job
means exactly what the same ``skincli render ...`` means, and a bad row fails that job
alone. Relative paths in a row are taken from the job list's folder.

How a render job runs, as tasks on the workers:

1. plan: the command itself runs up to where it would write frames (then
   ``commands.render.write_frames`` hands over to batch): the rig is loaded and the camera
   fitted to the whole clip, once.
2. parts: the frames are split into parts whose lengths are multiples of the plan's
   skinning chunk, so every picture is the same bytes as in one process. Each part is
   rendered into OUTDIR/.skincli-parts/<job>/<first>-<stop>.npy (raw frames, written
   under a temporary name and renamed).
3. assemble: the parts are streamed in order through the writers ``skincli render``
   uses (MP4, GIF, PNG sequence), which write under a temporary name and rename at the
   end; then the parts are removed.

Export jobs run whole, as one task. A worker process keeps the rigs it loaded and the
renderer (GL context) of the job it works on between tasks (``_Cache``), and runs one task
at a time. OUTDIR/manifest.json, rewritten atomically, records each job's state, the
hash of its inputs (its parameters and the bytes of every input file) and the checksums
of its outputs: a rerun skips a job whose inputs and outputs still match, and an
interrupted job keeps the parts it finished. A task whose worker dies is run again, at
most ``retries`` times; then its job fails with the error.
"""

from __future__ import annotations

import atexit
import csv
import difflib
import hashlib
import heapq
import io
import json
import os
import sys
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path

import click

from .errors import SkincliError
from .parallel import Outcome, TaskError

COMMANDS = ("render", "weights", "export")
DEFAULT_SUFFIX = {"render": ".mp4", "weights": ".png", "export": ".npz"}
# Other spellings of the columns that mean something to batch itself (name, command,
# rig, output).
ALIASES = {"id": "name", "cmd": "command", "out": "output"}
# Options batch sets itself.
RESERVED = {"output": "the output is the job's output column (a name inside OUTDIR)",
            "jobs": "batch decides how the work is split",
            "help": "not an option of a job"}
MANIFEST = "manifest.json"
REPORT = "report.json"
PARTS = ".skincli-parts"
LOCK = ".skincli-batch.lock"
# Fault injection for tests, "PATH" or "PATH:N": the first N parts rendered (default 1)
# each end their worker process abruptly, mid-part; marker files PATH, PATH.1, ... say
# how many did.
EXIT_VARIABLE = "SKINCLI_TEST_WORKER_EXITS"


# ----------------------------------------------------------------------------------------
# The job list


@dataclass
class Job:
    """One row of the job list, and what batch made of it."""

    number: int  # 1-based position in the list
    place: str  # "line N" of the job list
    fields: dict  # column -> value, defaults included; unset columns absent
    defaulted: set = field(default_factory=set)  # columns whose value is a default
    name: str = ""
    command: str = "render"
    output: str = ""  # relative to OUTDIR, as written
    arguments: list[str] = field(default_factory=list)  # the command's arguments
    files: dict = field(default_factory=dict)  # input file -> sha256 (or "missing")
    request: object = None  # what the row asks (skincli.requests), once parsed
    key: str = ""  # hash of the inputs
    rig_key: str = ""  # hash of what loading the rig depends on
    error: str | None = None  # why the row cannot run


def normal_key(name) -> str:
    key = str(name).strip().lower().lstrip("-").replace("_", "-")
    return ALIASES.get(key, key)


def read_jobs(path, defaults: dict | None = None) -> list[Job]:
    """The jobs of a CSV (header row, then one job a row) or JSON Lines (one object a
    line) file; ``defaults`` (column -> value) fill the cells a row leaves empty. Rows that
    are blank or start with # are skipped. A row that cannot be read becomes a job with
    an error; a file that cannot be read at all is an error."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise SkincliError("no such job list", path, code="FILE_NOT_FOUND") from None
    except (OSError, UnicodeDecodeError) as error:
        raise SkincliError(f"cannot read the job list: {error}", path, code="FILE_UNREADABLE") from None
    rows = _json_rows(text) if _is_json_lines(path, text) else _csv_rows(text, path)
    defaults = {normal_key(k): v for k, v in (defaults or {}).items()}
    jobs = []
    for number, (line, values, error) in enumerate(rows, start=1):
        own = {k: v for k, v in (values or {}).items() if not _unset(v)}
        jobs.append(Job(number, f"line {line}", {**defaults, **own}, set(defaults) - set(own),
                        error=error))
    if not jobs:
        raise SkincliError("the job list has no jobs", path, code="BATCH_EMPTY")
    return jobs


def _is_json_lines(path: Path, text: str) -> bool:
    if path.suffix.lower() in (".jsonl", ".ndjson", ".json"):
        return True
    if path.suffix.lower() == ".csv":
        return False
    first = next((line.strip() for line in text.splitlines() if line.strip()), "")
    return first.startswith("{")


def _json_rows(text: str):
    for line, raw in enumerate(text.splitlines(), start=1):
        raw = raw.strip()
        if not raw or raw.startswith("#"):
            continue
        try:
            values = json.loads(raw)
        except json.JSONDecodeError as error:
            yield line, None, f"not JSON: {error.msg} (column {error.colno})"
            continue
        if not isinstance(values, dict):
            yield line, None, "expected a JSON object of columns"
            continue
        yield line, {normal_key(k): v for k, v in values.items()}, None


def _csv_rows(text: str, path: Path):
    reader = csv.reader(io.StringIO(text))
    header = None
    for cells in reader:
        line = reader.line_num
        if not any(c.strip() for c in cells) or cells[0].lstrip().startswith("#"):
            continue
        if header is None:
            header = [normal_key(c) for c in cells]
            if "" in header:
                raise SkincliError("the header row has an empty column name", path, f"line {line}",
                                   code="BATCH_HEADER")
            continue
        if len(cells) > len(header):
            yield line, None, f"{len(cells)} cells but the header names {len(header)} columns"
            continue
        yield line, {k: c.strip() for k, c in zip(header, cells)}, None


def _unset(value) -> bool:
    return value is None or (isinstance(value, str) and not value.strip())


def parse_defaults(pairs) -> dict:
    """-D KEY=VALUE options -> {key: value}."""
    defaults = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise click.BadParameter(f"{pair!r}: expected KEY=VALUE such as size=320x240",
                                     param_hint="--default")
        defaults[normal_key(key)] = value
    return defaults


# ----------------------------------------------------------------------------------------
# A row -> the command's arguments


def prepare(jobs: list[Job], base: Path, outdir: Path) -> None:
    """Fill in each job's name, command, output, arguments and input hashes; rows that
    cannot run get their error. Paths in rows are relative to ``base``."""
    names, outputs = {}, {}
    digests: dict = {}
    for job in jobs:
        if job.error is not None:
            job.name = str(job.fields.get("name") or f"job-{job.number}")
            continue
        try:
            _prepare(job, base, outdir, digests)
        except (click.ClickException, SkincliError) as error:
            job.error = error.format_message() if isinstance(error, click.ClickException) else str(error)
        for table, value, what in ((names, job.name, "name"), (outputs, _output_id(job.output), "output")):
            if job.error is None and value in table:
                job.error = f"the same {what} as the job on {table[value].place}: {value}"
            table.setdefault(value, job)


def _output_id(output: str) -> str:
    return os.path.normpath(output.rstrip("/"))


def _prepare(job: Job, base: Path, outdir: Path, digests: dict) -> None:
    fields = job.fields
    job.command = str(fields.get("command", "render")).strip().lower()
    if job.command not in COMMANDS:
        raise SkincliError(f"unknown command {job.command!r}; choose from {', '.join(COMMANDS)}")
    given = str(fields["output"]).strip() if "output" in fields else None
    job.name = str(fields.get("name") or given or f"job-{job.number}").strip()
    job.output = given or _safe_name(job.name) + DEFAULT_SUFFIX[job.command]
    if Path(job.output).is_absolute() or ".." in Path(job.output).parts:
        raise SkincliError(f"output {job.output!r} must be a name inside OUTDIR (relative, no ..)")
    command = command_of(job.command)
    arguments, paths = command_arguments(command, job.command, fields, base, job.defaulted)
    target = str(outdir / job.output) + ("/" if job.output.endswith("/") else "")
    job.arguments = arguments + ["-o", target] + (["--jobs", "1"] if job.command == "export" else [])
    # Bad option values fail here, before any worker starts; workers get the request.
    job.request = request_of(job.command, command, job.arguments)
    job.files = {given_path: _digest(resolved, digests) for given_path, resolved in paths}
    from . import __version__

    identity = {"skincli": __version__, "command": job.command, "output": job.output,
                "fields": {k: _plain(v) for k, v in sorted(fields.items()) if k not in ("name", "output")},
                "files": job.files}
    job.key = _hash_text(json.dumps(identity, sort_keys=True))
    rig_fields = {k: _plain(fields.get(k)) for k in RIG_OPTIONS}
    job.rig_key = _hash_text(json.dumps({"rig": rig_fields, "files": job.files}, sort_keys=True))


# Options that decide what is loaded (the rest decide what is done with it).
RIG_OPTIONS = ("rig", "mesh", "skeleton", "skeleton-file", "animation-file", "weights", "motion",
               "motion-clip", "map", "body", "plant-feet")


def _safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "job"


def _plain(value):
    return value if isinstance(value, (str, int, float, bool, list)) or value is None else str(value)


def request_of(name: str, command: click.Command, arguments: list[str]):
    """The request ``skincli NAME ARGUMENTS`` means, by the command's own parser."""
    import importlib

    from .requests import RequestError

    with command.make_context(name, list(arguments), obj={"quiet": True}) as ctx:
        request = importlib.import_module(f"skincli.commands.{name}").request_of(ctx.params)
    try:
        return request.validate()
    except RequestError as error:
        raise click.BadParameter(error.detail, param_hint=error.option) from None


def command_of(name: str) -> click.Command:
    from .cli import cli

    return cli.get_command(None, name)


def command_arguments(command: click.Command, name: str, fields: dict, base: Path,
                      defaulted=frozenset()):
    """(arguments, input paths as [(as given, resolved)]) for ``skincli NAME`` from a
    job's columns. Flags take true/false (yes/no, 1/0); options that repeat take a JSON
    list or values separated by ';'. A default (a column in ``defaulted``) that is no
    option of this command is left out (-D size=... and an export job)."""
    table = {}
    for param in command.params:
        if isinstance(param, click.Option):
            for opt in param.opts:
                if opt.startswith("--"):
                    table[opt[2:]] = (param, False)
            for opt in param.secondary_opts:
                table[opt[2:]] = (param, True)
    arguments, paths = [], []

    def resolved(value, param) -> str:
        text = str(value).strip()
        if isinstance(param.type, click.Path):
            path = Path(text).expanduser()
            full = path if path.is_absolute() else base / path
            paths.append((text, full))
            return str(full)
        return text

    for key, value in fields.items():
        if key in ("name", "command", "output"):
            continue
        if key == "rig":
            rig_param = next(p for p in command.params if p.name == "rig")
            arguments.append(resolved(value, rig_param))
            continue
        if key in RESERVED:
            raise SkincliError(f"column {key!r} cannot be set per job: {RESERVED[key]}")
        if key not in table and key in defaulted:
            continue
        if key not in table:
            close = difflib.get_close_matches(key, list(table), n=3, cutoff=0.6)
            hint = f"; did you mean {', '.join(close)}?" if close else ""
            raise SkincliError(f"unknown column {key!r}: not an option of skincli {name}{hint}")
        param, negative = table[key]
        if getattr(param, "is_bool_flag", param.is_flag):
            on = _truth(value, key) != negative
            chosen = param.opts if on else param.secondary_opts
            if chosen:
                arguments.append(_long(chosen))
            continue
        values = value if isinstance(value, list) else (str(value).split(";") if param.multiple else [value])
        for item in values:
            if not _unset(item):
                arguments += [_long(param.opts), resolved(item, param)]
    if "rig" not in fields:
        from .load import default_rig_path

        paths.append(("(bundled cat)", default_rig_path()))
    return arguments, paths


def _long(opts) -> str:
    return next((o for o in opts if o.startswith("--")), opts[0])


def _truth(value, key: str) -> bool:
    if isinstance(value, bool):
        return value
    text = str(value).strip().lower()
    if text in ("1", "true", "yes", "y", "on"):
        return True
    if text in ("0", "false", "no", "n", "off"):
        return False
    raise SkincliError(f"column {key!r} is a flag: expected true or false, got {value!r}")


# ----------------------------------------------------------------------------------------
# Hashes


def _hash_text(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def file_sha256(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def input_files(path: Path) -> list[Path]:
    """The files a rig path stands for: a folder's files (hidden ones aside), a .gltf
    and the buffer and image files it names (found as the reader finds them), or the
    file itself."""
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if p.is_file()
                      and not any(part.startswith(".") for part in p.relative_to(path).parts))
    if path.suffix.lower() == ".gltf" and path.is_file():
        from .formats.gltf import referenced_files

        return referenced_files(path)
    return [path]


def _digest(path: Path, cache: dict) -> str:
    """sha256 over the files ``path`` stands for (names and bytes), "missing" if absent."""
    if not path.exists():
        return "missing"
    digest = hashlib.sha256()
    for file in input_files(path):
        try:
            stat = file.stat()
        except OSError:
            digest.update(f"{file.name}:missing\n".encode())
            continue
        remembered = (str(file), stat.st_size, stat.st_mtime_ns)
        if remembered not in cache:
            cache[remembered] = file_sha256(file)
        name = file.relative_to(path) if path.is_dir() else file.name
        digest.update(f"{name}:{cache[remembered]}\n".encode())
    return digest.hexdigest()


# ----------------------------------------------------------------------------------------
# What runs on a worker


@dataclass(frozen=True)
class TaskSpec:
    """What a worker needs of a job: its keys, its request (``skincli.requests``), where
    its parts go."""

    key: str
    rig_key: str
    command: str
    request: object
    strict: bool
    parts: str  # folder of the job's raw frame parts
    outdir: str


@dataclass
class PlanResult:
    """A planned render: frame count, frame rate, the plan, the output path, the rig's
    warnings and the frames posed at once (parts are whole multiples of it)."""

    count: int
    fps: float
    plan: object
    output: str
    warnings: list
    chunk: int


class _Cache:
    """A few recently used things by key; the oldest goes (``close``d) when full."""

    def __init__(self, size: int, close=None):
        self.size, self.close, self.items = size, close, OrderedDict()

    def get(self, key):
        if key in self.items:
            self.items.move_to_end(key)
            return self.items[key]
        return None

    def put(self, key, value):
        self.items[key] = value
        self.items.move_to_end(key)
        while len(self.items) > self.size:
            _, old = self.items.popitem(last=False)
            if self.close is not None:
                self.close(old)
        return value


_RIGS = _Cache(4)
_RENDERERS = _Cache(2, close=lambda renderer: renderer.close())


@atexit.register
def _close_renderers() -> None:
    """GL contexts go before the interpreter tears its modules down (PyOpenGL cannot
    free them then, and says so)."""
    while _RENDERERS.items:
        _RENDERERS.items.popitem()[1].close()
# One task at a time in a process (a Dask worker may run several threads; GL and the
# caches are not for sharing).
_TASK_LOCK = threading.Lock()


def run_task(function, *args):
    """A task on a worker: one at a time in this process."""
    with _TASK_LOCK:
        return function(*args)


def _context(spec: TaskSpec):
    from .run import Context

    return Context(quiet=True, strict=spec.strict)


def _rig(spec: TaskSpec):
    """The job's rig (with its --motion retargeted onto it), loaded once per worker (and
    kept for its other parts)."""
    from .run import request_rig

    rig = _RIGS.get(spec.rig_key)
    if rig is None:
        rig = _RIGS.put(spec.rig_key, request_rig(spec.request, _context(spec)))
    return rig


def plan_task(spec: TaskSpec, chunk: int) -> PlanResult:
    """Plan a render or weights job: its rig loaded, the camera fitted to the whole clip."""
    from .run import SETUPS, check_output

    request = spec.request.validate()
    check_output(request.output)
    rig = _rig(spec)
    setup = SETUPS[type(request)](request, rig, _context(spec))
    plan = setup.plan(request.look, keep=False)
    warnings = [f"{f.line()} [{f.code}]" for f in rig.findings if f.severity == "warning"]
    return PlanResult(len(plan), float(setup.times.rate), plan, request.output, warnings,
                      setup.poser.chunk)


def split_frames(count: int, step: int, chunk: int) -> list[tuple[int, int]]:
    """(start, stop) parts of ``count`` frames, each ``chunk`` frames rounded up to a
    multiple of ``step`` (the last part may be shorter)."""
    size = max(1, -(-max(1, chunk) // step)) * step
    return [(start, min(start + size, count)) for start in range(0, count, size)]


def part_path(parts: str, part: tuple[int, int]) -> Path:
    return Path(parts) / f"{part[0]:06d}-{part[1]:06d}.npy"


def chunk_task(spec: TaskSpec, plan, part: tuple[int, int]) -> int:
    """Render frames part[0]:part[1] of the plan into the job's parts folder."""
    import numpy as np

    from .files import atomic_stream
    from .frames import Poser
    from .render import render_frames, renderer_for

    poser = Poser(_rig(spec), plan.posing, len(plan))
    renderer = _RENDERERS.get(spec.key)
    if renderer is None:
        renderer = _RENDERERS.put(spec.key, renderer_for(poser, plan))
    frames = []
    for image in render_frames(poser, plan.part(slice(*part)), renderer):
        frames.append(image)
        _maybe_exit()
    target = part_path(spec.parts, part)
    target.parent.mkdir(parents=True, exist_ok=True)
    with atomic_stream(target) as stream:
        np.lib.format.write_array(stream, np.stack(frames), allow_pickle=False)
    return len(frames)


def _maybe_exit() -> None:
    setting = os.environ.get(EXIT_VARIABLE)
    if not setting:
        return
    marker, _, times = setting.rpartition(":")
    if not times.isdigit():
        marker, times = setting, "1"
    for index in range(int(times)):
        try:
            os.close(os.open(marker + (f".{index}" if index else ""), os.O_CREAT | os.O_EXCL | os.O_WRONLY))
        except FileExistsError:
            continue
        os._exit(70)


def assemble_task(spec: TaskSpec, count: int, fps: float, output: str) -> dict:
    """Stream the job's parts, in order, into its output; -> {output file: sha256}."""
    import shutil

    import numpy as np

    from .write import open_writer

    parts = sorted(Path(spec.parts).glob("[0-9]*-[0-9]*.npy"))
    spans = [tuple(int(n) for n in p.stem.split("-")) for p in parts]
    expected = 0
    for start, stop in spans:
        if start != expected:
            raise RuntimeError(f"frames {expected}..{start} are missing from the parts")
        expected = stop
    if expected != count:
        raise RuntimeError(f"the parts hold {expected} of {count} frames")
    with open_writer(output, fps, count) as writer:
        for path in parts:
            for frame in np.load(path, mmap_mode="r"):
                writer.write(np.ascontiguousarray(frame))
    if hasattr(writer, "first_file"):
        files = [writer.folder / (writer.pattern % i) for i in range(count)]
    else:
        files = [writer.target]
    shutil.rmtree(spec.parts, ignore_errors=True)
    return checksums(files, Path(spec.outdir))


def export_task(spec: TaskSpec) -> dict:
    """Run an export job whole; -> {output file: sha256}."""
    from .run import export

    return checksums(export(spec.request, _context(spec)), Path(spec.outdir))


def checksums(files, outdir: Path) -> dict:
    return {os.path.relpath(f, outdir): file_sha256(f) for f in files}


# ----------------------------------------------------------------------------------------
# Engines: where tasks run. Each has capacity(), submit(tag, function, *args),
# wait(timeout) -> [Outcome] and close(now).


def _pool_task(state, function, args):
    return run_task(function, *args)


class LocalEngine:
    """Worker processes on this machine (skincli.parallel.WorkerPool)."""

    name = "local"

    def __init__(self, workers: int):
        from .parallel import WorkerPool, worker_environment

        self.workers = workers
        self.pool = WorkerPool(workers, environment=worker_environment(workers))

    def capacity(self) -> int:
        return self.pool.idle()

    def submit(self, tag, function, *args) -> None:
        self.pool.submit(tag, _pool_task, function, args)

    def wait(self, timeout: float) -> list[Outcome]:
        return self.pool.wait(timeout)

    def cancel(self, tag) -> None:
        pass  # a running task finishes; its result is ignored

    def close(self, now: bool = False) -> None:
        self.pool.terminate() if now else self.pool.close()


def _dask_task(function, args):
    """Task errors come back as values; only a lost worker is a Dask error."""
    try:
        return "done", run_task(function, *args)
    except Exception as error:
        return "error", TaskError.of(error)


class DaskEngine:
    """A Dask distributed cluster: the scheduler at ``address``, or a LocalCluster of
    ``workers`` single-threaded worker processes on the loopback interface."""

    name = "dask"

    def __init__(self, address: str | None, workers: int):
        try:
            import dask
            from distributed import Client, LocalCluster
        except ImportError:
            raise SkincliError("--engine dask needs Dask distributed: pip install 'skincli[dask]'",
                               code="BATCH_ENGINE") from None
        self.cluster = None
        self.futures: dict = {}  # future -> tag
        self._threads, self._asked = 1, 0.0
        try:
            if address is None:
                import logging

                # A worker that dies fails its task at once; batch retries it itself.
                with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
                    self.cluster = LocalCluster(
                        n_workers=workers, threads_per_worker=1, processes=True, host="127.0.0.1",
                        dashboard_address=None, silence_logs=logging.ERROR)
                self.client = Client(self.cluster)
            else:
                self.client = Client(address, timeout=30)
        except (OSError, TimeoutError) as error:
            self.close(True)
            raise SkincliError(f"cannot reach the Dask scheduler {address or '(local)'}: {error}",
                               code="BATCH_ENGINE") from None
        self.workers = workers if address is None else self.threads()

    def threads(self) -> int:
        now = time.monotonic()
        if now - self._asked > 2.0:
            self._asked = now
            info = self.client.scheduler_info()
            self._threads = sum(w.get("nthreads", 1) for w in info.get("workers", {}).values())
        return self._threads

    def capacity(self) -> int:
        return max(self.threads(), 1) - len(self.futures)

    def submit(self, tag, function, *args) -> None:
        future = self.client.submit(_dask_task, function, args, pure=False)
        self.futures[future] = tag

    def wait(self, timeout: float) -> list[Outcome]:
        from distributed import wait

        if not self.futures:
            time.sleep(timeout)
            return []
        try:
            done, _ = wait(list(self.futures), timeout=timeout, return_when="FIRST_COMPLETED")
        except TimeoutError:
            return []
        outcomes = []
        for future in done:
            tag = self.futures.pop(future)
            if future.status == "finished":
                status, value = future.result()
                outcomes.append(Outcome(tag, status, value))
            elif future.status == "error":
                error = future.exception()
                outcomes.append(Outcome(tag, "lost", f"a worker died or went away ({type(error).__name__}: "
                                        f"{str(error).splitlines()[0] if str(error) else ''})"))
        return outcomes

    def cancel(self, tag) -> None:
        for future, other in list(self.futures.items()):
            if other == tag:
                future.cancel()
                del self.futures[future]

    def close(self, now: bool = False) -> None:
        for part in (getattr(self, "client", None), self.cluster):
            if part is not None:
                try:
                    part.close()
                except Exception:  # closing after a failure may fail again
                    pass


# ----------------------------------------------------------------------------------------
# The manifest


class Manifest:
    """OUTDIR/manifest.json: job name -> state, inputs' hash, outputs' checksums, error.
    Rewritten atomically (at most every ``interval`` seconds unless forced)."""

    def __init__(self, outdir: Path, interval: float = 1.0):
        self.path = outdir / MANIFEST
        self.interval, self.saved = interval, 0.0
        self.jobs: dict = {}
        self.note = None
        if self.path.exists():
            try:
                document = json.loads(self.path.read_text(encoding="utf-8"))
                self.jobs = dict(document["jobs"])
            except (OSError, ValueError, KeyError, TypeError) as error:
                self.note = f"{self.path}: unreadable manifest ({error}); every job runs again"

    def finished(self, job: Job, outdir: Path) -> bool:
        """Whether ``job`` is done with these inputs and its outputs are as written."""
        entry = self.jobs.get(job.name)
        if not entry or entry.get("state") != "done" or entry.get("key") != job.key:
            return False
        outputs = entry.get("outputs") or {}
        for name, sha in outputs.items():
            path = outdir / name
            if not path.is_file() or file_sha256(path) != sha:
                return False
        return bool(outputs)

    def record(self, job: Job, **values) -> None:
        entry = self.jobs.setdefault(job.name, {})
        entry.update(command=job.command, output=job.output, key=job.key, files=job.files,
                     arguments=job.arguments, updated=_now())
        entry.update(values)

    def save(self, force: bool = False) -> None:
        from .files import atomic_write_text

        if not force and time.monotonic() - self.saved < self.interval:
            return
        self.saved = time.monotonic()
        document = {"format": "skincli batch manifest", "version": 1, "jobs": self.jobs}
        atomic_write_text(self.path, json.dumps(document, indent=1, sort_keys=True) + "\n")


def _now() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


# ----------------------------------------------------------------------------------------
# Running a batch (on the machine that runs `skincli batch`)


@dataclass
class Run:
    """A job's progress in this run."""

    job: Job
    state: str = "waiting"  # waiting, running, done, skipped, failed, interrupted
    count: int | None = None
    frames: int = 0  # frames rendered in this run
    plan: PlanResult | None = None
    spec: TaskSpec | None = None
    remaining: set = field(default_factory=set)  # parts not yet rendered
    attempts: dict = field(default_factory=dict)  # task tag -> failed attempts
    error: str | None = None
    warnings: list = field(default_factory=list)
    started: float | None = None
    seconds: float | None = None
    outputs: dict = field(default_factory=dict)

    @property
    def active(self) -> bool:
        return self.state in ("waiting", "running")


@dataclass
class Settings:
    engine: str = "local"
    scheduler: str | None = None
    workers: int = 1
    chunk: int = 32
    retries: int = 2
    force: bool = False
    strict: bool = False


class Batch:
    """The client side: tasks to the engine in order of jobs, outcomes into job states,
    the manifest and the report."""

    PHASES = {"assemble": 0, "export": 0, "chunk": 1, "plan": 2}  # lower runs first

    def __init__(self, jobs: list[Job], outdir: Path, settings: Settings, progress):
        self.jobs, self.outdir, self.settings, self.progress = jobs, outdir, settings, progress
        self.runs = [Run(job) for job in jobs]
        self.manifest = Manifest(outdir)
        self.queue: list = []  # heap of (job number, phase, start, tag, function, args)
        self.started = time.perf_counter()

    # -- set-up -----------------------------------------------------------------------

    def sort_out(self) -> None:
        """Fail the rows that cannot run, skip the finished jobs, queue the rest."""
        for run in self.runs:
            job = run.job
            if job.error is not None:
                self.fail(run, f"{job.place}: {job.error}")
            elif not self.settings.force and self.manifest.finished(job, self.outdir):
                run.state = "skipped"
                entry = self.manifest.jobs[job.name]
                run.count, run.outputs = entry.get("frames"), entry.get("outputs", {})
            else:
                run.spec = TaskSpec(job.key, job.rig_key, job.command, job.request,
                                    self.settings.strict, str(self.outdir / PARTS / job.key[:24]),
                                    str(self.outdir))
                if job.command == "export":
                    self.push(run, "export", 0, export_task, run.spec)
                else:
                    self.push(run, "plan", 0, plan_task, run.spec, self.settings.chunk)

    def push(self, run: Run, phase: str, start: int, function, *args) -> None:
        tag = (run.job.number, phase, start)
        heapq.heappush(self.queue, (run.job.number, self.PHASES[phase], start, tag, function, args))

    # -- the loop ---------------------------------------------------------------------

    def run(self, engine) -> None:
        self.engine = engine
        try:
            while any(run.active for run in self.runs):
                self.dispatch()
                for outcome in engine.wait(0.2):
                    self.handle(outcome)
                self.progress.show(self)
                self.manifest.save()
        except BaseException:
            for run in self.runs:
                if run.active:
                    run.state = "interrupted"
                    self.manifest.record(run.job, state="interrupted")
            raise
        finally:
            self.manifest.save(force=True)
            self.progress.close(self)
            self.tidy()

    def tidy(self) -> None:
        """Remove the parts of failed jobs (a task still running when its job failed may
        have added one) and the parts folder once empty; interrupted jobs keep theirs."""
        import shutil

        for run in self.runs:
            if run.state == "failed" and run.spec is not None:
                shutil.rmtree(run.spec.parts, ignore_errors=True)
        try:
            (self.outdir / PARTS).rmdir()
        except OSError:
            pass

    def dispatch(self) -> None:
        while self.queue and self.engine.capacity() > 0:
            number, _, _, tag, function, args = heapq.heappop(self.queue)
            run = self.runs[number - 1]
            if not run.active:
                continue
            if run.started is None:
                run.started, run.state = time.perf_counter(), "running"
                self.manifest.record(run.job, state="running")
            self.engine.submit(tag, function, *args)

    def handle(self, outcome: Outcome) -> None:
        number, phase, start = outcome.tag
        run = self.runs[number - 1]
        if not run.active:
            return
        if outcome.status == "done":
            getattr(self, f"_{phase}_done")(run, start, outcome.value)
            return
        attempts = run.attempts.get(outcome.tag, 0) + 1
        run.attempts[outcome.tag] = attempts
        error = outcome.value
        retried = attempts <= self.settings.retries
        if outcome.status == "error" and (error.is_input_error or not retried):
            self.fail(run, error.line())
        elif outcome.status == "lost" and not retried:
            self.fail(run, f"{error} (tried {attempts} times)")
        else:
            self._repush(run, phase, start)

    def _repush(self, run: Run, phase: str, start: int) -> None:
        plan = run.plan
        if phase == "plan":
            self.push(run, "plan", 0, plan_task, run.spec, self.settings.chunk)
        elif phase == "export":
            self.push(run, "export", 0, export_task, run.spec)
        elif phase == "chunk":
            part = next(p for p in run.remaining if p[0] == start)
            self.push(run, "chunk", start, chunk_task, run.spec, plan.plan, part)
        else:
            self.push(run, "assemble", 0, assemble_task, run.spec, run.count, plan.fps, plan.output)

    def _plan_done(self, run: Run, start, plan: PlanResult) -> None:
        run.plan, run.count, run.warnings = plan, plan.count, plan.warnings
        for part in split_frames(plan.count, plan.chunk, self.settings.chunk):
            if part_path(run.spec.parts, part).is_file():
                continue  # rendered by an earlier, interrupted run
            run.remaining.add(part)
            self.push(run, "chunk", part[0], chunk_task, run.spec, plan.plan, part)
        if not run.remaining:
            self._repush(run, "assemble", 0)

    def _chunk_done(self, run: Run, start, frames: int) -> None:
        run.remaining = {p for p in run.remaining if p[0] != start}
        run.frames += frames
        if not run.remaining:
            self._repush(run, "assemble", 0)

    def _assemble_done(self, run: Run, start, outputs: dict) -> None:
        self.finish(run, outputs)

    def _export_done(self, run: Run, start, outputs: dict) -> None:
        self.finish(run, outputs)

    def finish(self, run: Run, outputs: dict) -> None:
        run.state, run.outputs = "done", outputs
        run.seconds = time.perf_counter() - (run.started or self.started)
        self.manifest.record(run.job, state="done", outputs=outputs, frames=run.count, error=None,
                             warnings=run.warnings)
        self.manifest.save()

    def fail(self, run: Run, error: str) -> None:
        import shutil

        run.state, run.error = "failed", error
        if run.started is not None:
            run.seconds = time.perf_counter() - run.started
        self.manifest.record(run.job, state="failed", error=error, outputs={})
        if run.spec is not None:
            shutil.rmtree(run.spec.parts, ignore_errors=True)

    # -- results ----------------------------------------------------------------------

    def counts(self) -> dict:
        states = [run.state for run in self.runs]
        return {s: states.count(s) for s in ("done", "skipped", "failed", "interrupted")}

    def report(self) -> dict:
        return {
            "format": "skincli batch report", "version": 1, "finished": _now(),
            "seconds": round(time.perf_counter() - self.started, 3),
            "engine": self.settings.engine, "workers": self.settings.workers,
            "summary": {**self.counts(), "jobs": len(self.runs),
                        "frames_rendered": sum(r.frames for r in self.runs)},
            "jobs": [{"name": r.job.name, "place": r.job.place, "command": r.job.command,
                      "state": r.state, "output": r.job.output, "frames": r.count,
                      "frames_rendered": r.frames,
                      "seconds": None if r.seconds is None else round(r.seconds, 3),
                      "retried": sum(r.attempts.values()), "error": r.error,
                      "warnings": r.warnings, "outputs": sorted(r.outputs)}
                     for r in self.runs],
        }


class BatchProgress:
    """One line on stderr: jobs done, frames rendered, frames/s and time left (redrawn on
    a terminal, every few seconds otherwise)."""

    def __init__(self, quiet: bool, stream=None):
        self.quiet, self.stream = quiet, stream or sys.stderr
        self.interactive = getattr(self.stream, "isatty", lambda: False)()
        self.started = time.perf_counter()
        self.shown = 0.0

    def line(self, batch: Batch) -> str:
        runs = batch.runs
        finished = sum(not r.active for r in runs)
        failed = sum(r.state == "failed" for r in runs)
        rendered = sum(r.frames for r in runs)
        counted = [r.count for r in runs if r.count is not None and r.state != "skipped"]
        unknown = sum(r.count is None and r.active for r in runs)
        average = sum(counted) / len(counted) if counted else 0
        left_frames = sum((r.count or 0) - r.frames for r in runs if r.active) + unknown * average
        elapsed = max(time.perf_counter() - self.started, 1e-9)
        rate = rendered / elapsed
        left = _clock(left_frames / rate) if rate > 0 else "--:--"
        return (f"jobs {finished}/{len(runs)}" + (f" ({failed} failed)" if failed else "")
                + f", frames {rendered}, {rate:.1f} frames/s, {_clock(elapsed)} elapsed, {left} left")

    def show(self, batch: Batch, force: bool = False) -> None:
        now = time.perf_counter()
        if self.quiet or (not force and now - self.shown < (0.2 if self.interactive else 5.0)):
            return
        self.shown = now
        prefix, end = ("\r\033[K", "") if self.interactive else ("", "\n")
        self.stream.write(prefix + "batch: " + self.line(batch) + end)
        self.stream.flush()

    def close(self, batch: Batch) -> None:
        self.show(batch, force=True)
        if not self.quiet and self.interactive:
            self.stream.write("\n")


def _clock(seconds: float) -> str:
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def summary_table(report: dict) -> str:
    """The report as a text table: one job a line, then the totals."""
    rows = [("job", "state", "frames", "seconds", "output / first error line")]
    for job in report["jobs"]:
        detail = job["output"] if job["state"] != "failed" else (job["error"] or "").splitlines()[0]
        rows.append((job["name"], job["state"], "-" if job["frames"] is None else str(job["frames"]),
                     "-" if job["seconds"] is None else f"{job['seconds']:.1f}", detail))
    widths = [min(max(len(r[i]) for r in rows), 40) for i in range(4)]
    lines = ["  ".join(cell.ljust(w) if i != 2 else cell.rjust(w)
                       for i, (cell, w) in enumerate(zip(row[:4], widths))) + "  " + row[4]
             for row in rows]
    summary = report["summary"]
    totals = ", ".join(f"{summary[s]} {s}" for s in ("done", "skipped", "failed", "interrupted")
                       if summary[s] or s != "interrupted")
    lines.append(f"{totals} of {summary['jobs']} jobs in {report['seconds']:.1f} s")
    return "\n".join(lines)


# ----------------------------------------------------------------------------------------
# The whole command


def run_batch(jobs_path, outdir, settings: Settings, defaults: dict | None = None,
              quiet: bool = False) -> dict:
    """Run the job list into ``outdir``; -> the report (also OUTDIR/report.json)."""
    from .files import atomic_write_text
    from .progress import note

    jobs_path, outdir = Path(jobs_path), Path(os.path.abspath(outdir))
    jobs = read_jobs(jobs_path, defaults)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise SkincliError(f"cannot create the output folder: {error.strerror}", outdir,
                           code="OUTPUT_UNWRITABLE") from None
    with _locked(outdir):
        prepare(jobs, jobs_path.resolve().parent, outdir)
        progress = BatchProgress(quiet)
        batch = Batch(jobs, outdir, settings, progress)
        if batch.manifest.note:
            note(f"skincli: note: {batch.manifest.note}", quiet)
        batch.sort_out()
        if any(run.active for run in batch.runs):
            engine = make_engine(settings)
            try:
                batch.run(engine)
            except BaseException:
                engine.close(now=True)
                raise
            engine.close()
        else:
            batch.manifest.save(force=True)
        report = batch.report()
        atomic_write_text(outdir / REPORT, json.dumps(report, indent=1) + "\n")
    return report


def make_engine(settings: Settings):
    if settings.engine == "dask":
        return DaskEngine(settings.scheduler, settings.workers)
    return LocalEngine(settings.workers)


class _locked:
    """An exclusive lock on OUTDIR for the batch's lifetime: two batches writing one
    folder would undo each other's manifest."""

    def __init__(self, outdir: Path):
        self.path = outdir / LOCK

    def __enter__(self):
        import fcntl

        self.handle = open(self.path, "a")
        try:
            fcntl.flock(self.handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self.handle.close()
            raise SkincliError("another skincli batch is writing to this folder", self.path.parent,
                               code="BATCH_LOCKED") from None
        return self

    def __exit__(self, *exc):
        self.handle.close()
        return False
