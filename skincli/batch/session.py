"""One batch run, from the rows to the report, holding OUTDIR's lock.

Contract, in order:

1. the manifest (and a journal a killed batch left) is read; each row gets its name,
   output and row key;
2. a job done before with the same row, input bytes and outputs is skipped, decided from
   sizes and times first (``Manifest.finished``), before any row is parsed;
3. every other row is checked (``checks``); all bad rows are printed at once on stderr,
   each with its place, before anything is dispatched, and fail; the good ones run;
4. temporaries killed writers left, and parts of jobs that are not to run, are swept;
5. the engine runs the tasks (``scheduler``);
6. however that ends (done, Ctrl-C, an error), with SIGINT and SIGTERM held back: the
   engine is stopped, temporaries and the parts of finished jobs are swept, the manifest
   compacted, the last progress line drawn, and report.json and index.html written.
"""

from __future__ import annotations

import contextlib
import shutil
import signal
import sys
import threading
from dataclasses import replace
from pathlib import Path

from ..errors import SkincliError
from .checks import check_jobs
from .engines import LocalEngine, default_workers
from .gallery import write_gallery
from .inputs import Hasher
from .joblist import identify
from .manifest import Manifest
from .outdir import PARTS, remove_if_empty, sweep_parts, sweep_temporaries
from .report import BatchProgress, make_report, write_report
from .scheduler import Batch


class Session:
    def __init__(self, jobs_path: Path, outdir: Path, settings, say):
        self.jobs_path, self.outdir, self.settings, self.say = jobs_path, outdir, settings, say

    def run(self, jobs, parse_row):
        """-> BatchResult; a stop at any point (the checks included) is reported too."""
        from . import BatchResult

        manifest = Manifest(self.outdir)
        if manifest.note:
            self.say(f"skincli: note: {manifest.note}")
        hasher = Hasher(manifest.files)
        batch = Batch(jobs, self.outdir, self.settings, manifest)
        progress = BatchProgress(self.settings.quiet)
        engine = stop = None
        try:
            backend = self.prepare(batch, parse_row, hasher)
            described = {"engine": self.settings.engine, "workers": self.settings.workers,
                         "scheduler": self.settings.scheduler or self.settings.scheduler_file}
            if any(run.active for run in batch.runs):
                engine = make_engine(self.settings, backend, self.say)
                described = engine.describe()
                batch.run(engine, progress)
        except BaseException as error:  # Ctrl-C, a stopping error: reported below, then raised
            stop = error
            batch.stop()
            described = engine.describe() if engine is not None else {
                "engine": self.settings.engine, "workers": self.settings.workers, "scheduler": None}
        with signals_held():
            report = self.close(batch, engine, hasher, progress, described, stop)
        return BatchResult(report, stop)

    def prepare(self, batch, parse_row, hasher):
        """Steps 1 to 4 (see the module); -> the GL backend the jobs render with."""
        settings, outdir, jobs = self.settings, self.outdir, batch.jobs
        base = self.jobs_path.resolve().parent
        identify(jobs, base, outdir)
        skipped = {job.number for job in jobs if job.error is None and not settings.force
                   and batch.manifest.finished(job, outdir, hasher)}
        check_jobs([j for j in jobs if j.error is None and j.number not in skipped], parse_row,
                   hasher, settings.strict, base, outdir)
        for job in jobs:  # every bad row at once, before anything runs
            if job.error is not None:
                if not job.error.startswith(job.place + ":"):
                    job.error = f"{job.place}: {job.error}"
                print(f"skincli: error: {self.jobs_path}:{job.error}", file=sys.stderr)
        backends = self.backends(jobs, skipped)
        backend = next(iter(backends.values()), None)
        if settings.workers == "auto":
            from ..parallel import available_cores

            self.settings = batch.settings = replace(
                settings, workers=default_workers(backend, available_cores()))
        batch.sort_out(skipped, {"version": _version(), **backends})
        sweep_temporaries(outdir)
        sweep_parts(outdir, keep={run.job.key for run in batch.runs if run.active})
        return backend

    def close(self, batch, engine, hasher, progress, described, stop) -> dict:
        """Step 6: whatever happened, the folder tidied and everything recorded."""
        if engine is not None:
            engine.close(now=stop is not None)
        sweep_temporaries(self.outdir)
        for run in batch.runs:  # finished jobs keep no parts; stopped ones keep theirs
            if run.state in ("done", "failed") and run.spec is not None:
                shutil.rmtree(run.spec.parts, ignore_errors=True)
        remove_if_empty(self.outdir / PARTS)
        batch.manifest.record_files(hasher.table)
        batch.manifest.compact()
        progress.close(batch)
        report = make_report(batch, described, _stopped(stop))
        write_report(self.outdir, report)
        write_gallery(self.outdir, report)
        return report

    @staticmethod
    def backends(jobs, skipped) -> dict:
        """job name -> the GL backend it renders with, resolved here (workers must match)."""
        from ..render.backend import choose_backend

        found = {}
        for job in jobs:
            if job.error is None and job.number not in skipped and job.command != "export":
                found[job.name] = choose_backend(job.request.look.backend)
        return found


def make_engine(settings, backend: str | None, say):
    """The engine ``settings`` ask for; ``backend``: the GL backend the jobs render with
    (None: nothing to render); ``say(line)``: a note for the user."""
    if settings.engine == "dask":
        from .dask_engine import DaskEngine

        return DaskEngine(settings, backend, say)
    return LocalEngine(settings.workers, backend)


def _version() -> str:
    from .. import __version__

    return __version__


def _stopped(stop) -> str | None:
    if stop is None:
        return None
    if isinstance(stop, (KeyboardInterrupt, SystemExit)):
        return "interrupted"
    if isinstance(stop, SkincliError):
        return f"stopped: {stop}"
    return f"stopped: {type(stop).__name__}: {stop}"


@contextlib.contextmanager
def signals_held():
    """SIGINT and SIGTERM held back for the block (the bookkeeping after a stop must not
    be cut short by a second Ctrl-C); delivered when it ends."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)
