"""``skincli batch JOBS -o OUTDIR``: many render, weights and export jobs from a job list,
run on worker processes here or on a Dask cluster, resumable, each with the same result
as running the job by hand (docs/batch.md).

    result = run_batch("jobs.csv", "out", Settings(workers=2), parse_row)
    result.report["summary"]        # also out/report.json, out/index.html

The modules, by concern:

- ``joblist``: rows of a CSV or JSON Lines file, with defaults, as ``Job``s;
- ``inputs``: what a job's input files are, and their hashes (sizes and times first);
- ``checks``: every row checked on this machine before anything is dispatched;
- ``tasks``: what runs on a worker (plan, part, assemble, export) and its caches;
- ``engines`` / ``dask_engine``: worker processes here, or a Dask cluster; ``gpus``: a
  GPU per worker;
- ``manifest``: the record of finished jobs (a journal, compacted at the end) and the
  lock on OUTDIR; ``outdir``: parts, posters and the sweeps of stray files;
- ``session``: one run from the rows to the report; ``scheduler``: the loop; ``report``:
  progress, the table, report.json; ``gallery``: OUTDIR/index.html.

Rows become requests through ``parse_row``, which the command line supplies (the
commands' own option parsers): nothing here knows click or the commands, and workers
see only ``TaskSpec``s holding requests.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

from ..errors import SkincliError
from ..files import file_sha256
from .inputs import Hasher, input_files
from .joblist import Job, parse_defaults, read_jobs
from .manifest import LOCK, Lock, Manifest
from .outdir import PARTS, POSTERS
from .report import REPORT, summary_table

__all__ = ["Settings", "BatchResult", "run_batch", "read_jobs", "parse_defaults", "Job",
           "summary_table", "input_files", "file_sha256", "Hasher", "Lock", "Manifest",
           "PARTS", "POSTERS", "LOCK", "REPORT", "SkincliError"]


@dataclass
class Settings:
    engine: str = "local"
    scheduler: str | None = None
    scheduler_file: str | None = None
    workers: int | str = "auto"
    chunk: int = 32
    retries: int = 2
    task_timeout: float | None = None  # None: TIMEOUT_SECONDS + TIMEOUT_PER_FRAME a frame
    force: bool = False
    strict: bool = False
    quiet: bool = False
    debug: bool = False


@dataclass
class BatchResult:
    """The report (as written to report.json) and what stopped the batch, if anything
    did (KeyboardInterrupt, an error): the caller shows the table, then raises it."""

    report: dict
    stop: BaseException | None = None


def run_batch(jobs_path, outdir, settings: Settings, parse_row, defaults: dict | None = None,
              say=None) -> BatchResult:
    """Run the job list into ``outdir``. ``parse_row(command, columns, defaulted, base,
    output)`` -> the row's request (SkincliError for a bad row); ``say(line)`` prints a
    note (default: stderr unless quiet)."""
    from ..progress import note
    from .session import Session

    say = say or (lambda line: note(line, settings.quiet))
    jobs_path, outdir = Path(jobs_path), Path(os.path.abspath(outdir))
    jobs = read_jobs(jobs_path, defaults)
    try:
        outdir.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise SkincliError(f"cannot create the output folder: {error.strerror}", outdir,
                           code="OUTPUT_UNWRITABLE") from None
    with Lock(outdir):
        return Session(jobs_path, outdir, settings, say).run(jobs, parse_row)
