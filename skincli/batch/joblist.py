"""The job list: rows of a CSV or JSON Lines file, with the defaults of ``-D``, as Jobs.

Contract:

- ``read_jobs(path, defaults)`` -> one ``Job`` a row (blank rows and rows starting with #
  skipped). A row that cannot be read becomes a Job with an ``error``; a file that
  cannot be read at all, or holds no job, raises SkincliError.
- ``identify(jobs, base, outdir)`` fills each job's name, command, output and
  ``row_key`` from its columns alone, without parsing any option (the commands do that,
  through the ``parse_row`` given to ``run_batch``), and fails the second of two jobs of
  one name or one output.
- Columns are normalized (``max_influences`` is ``max-influences``; ``id``, ``cmd`` and
  ``out`` are ``name``, ``command`` and ``output``); empty cells are unset.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import os
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import SkincliError

COMMANDS = ("render", "weights", "export")
DEFAULT_SUFFIX = {"render": ".mp4", "weights": ".png", "export": ".npz"}
# Other spellings of the columns that mean something to batch itself.
ALIASES = {"id": "name", "cmd": "command", "out": "output"}
# Columns that are batch's own, not options of the command.
OWN_COLUMNS = ("name", "command", "output")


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
    row_key: str = ""  # hash of what the row says (the same row parses to the same request)
    request: object = None  # what the row asks (skincli.requests), once parsed
    rig_paths: list = field(default_factory=list)  # the files and folders of its rig
    inputs: dict = field(default_factory=dict)  # input file -> sha256 (or "missing")
    key: str = ""  # hash of the row and its input files' bytes
    rig_key: str = ""  # hash of what loading its rig depends on
    frames: int | None = None  # frames it asks for, as counted by the checks
    error: str | None = None  # why the row cannot run


def normal_key(name) -> str:
    key = str(name).strip().lower().lstrip("-").replace("_", "-")
    return ALIASES.get(key, key)


def parse_defaults(pairs) -> dict:
    """-D KEY=VALUE options -> {key: value}; ValueError names a malformed one."""
    defaults = {}
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"{pair!r}: expected KEY=VALUE such as size=320x240")
        defaults[normal_key(key)] = value
    return defaults


def read_jobs(path, defaults: dict | None = None) -> list[Job]:
    """The jobs of a CSV (header row, then one job a row) or JSON Lines (one object a
    line) file; ``defaults`` (column -> value) fill the cells a row leaves empty."""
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
        own = {k: v for k, v in (values or {}).items() if not is_unset(v)}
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


def is_unset(value) -> bool:
    return value is None or (isinstance(value, str) and not value.strip())


# ----------------------------------------------------------------------------------------
# Names, outputs and the row's identity


def identify(jobs: list[Job], base: Path, outdir: Path) -> None:
    """Each job's name, command, output and row key; the second of two jobs with one
    name or one output fails, naming the first's line."""
    from .. import __version__

    names: dict = {}
    outputs: dict = {}
    for job in jobs:
        if job.error is not None:
            job.name = str(job.fields.get("name") or f"job-{job.number}")
            continue
        try:
            _identify(job)
        except SkincliError as error:
            job.error = str(error)
            continue
        identity = {"skincli": __version__, "command": job.command, "output": job.output,
                    "base": str(base), "outdir": str(outdir),
                    "fields": {k: _plain(v) for k, v in sorted(job.fields.items())
                               if k not in ("name", "output")},
                    "defaulted": sorted(job.defaulted)}
        job.row_key = hash_text(json.dumps(identity, sort_keys=True))
        for table, value, what in ((names, job.name, "name"), (outputs, _output_id(job.output), "output")):
            if job.error is None and value in table:
                job.error = f"the same {what} as the job on {table[value].place}: {value}"
            table.setdefault(value, job)


def _identify(job: Job) -> None:
    fields = job.fields
    job.command = str(fields.get("command", "render")).strip().lower()
    if job.command not in COMMANDS:
        raise SkincliError(f"unknown command {job.command!r}; choose from {', '.join(COMMANDS)}")
    given = str(fields["output"]).strip() if "output" in fields else None
    job.name = str(fields.get("name") or given or f"job-{job.number}").strip()
    job.output = given or safe_name(job.name) + DEFAULT_SUFFIX[job.command]
    if Path(job.output).is_absolute() or ".." in Path(job.output).parts:
        raise SkincliError(f"output {job.output!r} must be a name inside OUTDIR (relative, no ..)")


def _output_id(output: str) -> str:
    return os.path.normpath(output.rstrip("/"))


def safe_name(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in name) or "job"


def _plain(value):
    return value if isinstance(value, (str, int, float, bool, list)) or value is None else str(value)


def hash_text(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()
