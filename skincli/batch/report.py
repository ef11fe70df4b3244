"""What the user sees of a batch: the progress line, the summary table and report.json.

Contract:

- ``BatchProgress``: one line on stderr (redrawn on a terminal, every few seconds
  otherwise): jobs finished (done, skipped or failed: never those merely stopped),
  frames rendered, frames/s and time left; silent with ``--quiet``. Its last line is
  drawn when the batch ends, however it ends.
- ``make_report(batch, engine, stopped)``: every job of the list with its state (done,
  skipped, failed, interrupted: started and not finished, not started), frames, time,
  error, and every attempt of its tasks with the host and worker it ran on.
  ``write_report`` writes it to OUTDIR/report.json atomically.
- ``summary_table(report)``: the report as text, one job a line, then the totals.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from ..files import atomic_write_text
from ..progress import clock
from .joblist import OWN_COLUMNS
from .manifest import now_text

REPORT = "report.json"
STATES = ("done", "skipped", "failed", "interrupted", "not started")


class BatchProgress:
    def __init__(self, quiet: bool, stream=None):
        self.quiet, self.stream = quiet, stream or sys.stderr
        self.interactive = getattr(self.stream, "isatty", lambda: False)()
        self.started = time.perf_counter()
        self.shown = 0.0

    def line(self, batch) -> str:
        runs = batch.runs
        finished = sum(r.state in ("done", "skipped", "failed") for r in runs)
        failed = sum(r.state == "failed" for r in runs)
        rendered = sum(r.frames for r in runs)
        counted = [r.count for r in runs if r.count is not None and r.state != "skipped"]
        unknown = sum(r.count is None and r.active for r in runs)
        average = sum(counted) / len(counted) if counted else 0
        left_frames = sum((r.count or 0) - r.frames for r in runs if r.active) + unknown * average
        elapsed = max(time.perf_counter() - self.started, 1e-9)
        rate = rendered / elapsed
        left = clock(left_frames / rate) if rate > 0 else clock(float("inf"))
        return (f"jobs {finished}/{len(runs)}" + (f" ({failed} failed)" if failed else "")
                + f", frames {rendered}, {rate:.1f} frames/s, {clock(elapsed)} elapsed, {left} left")

    def show(self, batch, force: bool = False) -> None:
        now = time.perf_counter()
        if self.quiet or (not force and now - self.shown < (0.2 if self.interactive else 5.0)):
            return
        self.shown = now
        prefix, end = ("\r\033[K", "") if self.interactive else ("", "\n")
        self.stream.write(prefix + "batch: " + self.line(batch) + end)
        self.stream.flush()

    def close(self, batch) -> None:
        self.show(batch, force=True)
        if not self.quiet and self.interactive:
            self.stream.write("\n")


def make_report(batch, engine: dict, stopped: str | None) -> dict:
    runs = batch.runs
    counts = batch.counts()
    return {
        "format": "skincli batch report", "version": 2, "finished": now_text(),
        "seconds": round(time.perf_counter() - batch.started, 3), **engine,
        "stopped": stopped,
        "summary": {**counts, "jobs": len(runs), "frames_rendered": sum(r.frames for r in runs)},
        "jobs": [_job(r) for r in runs],
    }


def _job(run) -> dict:
    job = run.job
    failed = [a for a in run.attempts if a["status"] != "done"]
    return {"name": job.name, "place": job.place, "command": job.command,
            "command_line": command_line(job), "state": run.state,
            "output": job.output, "frames": run.count, "frames_rendered": run.frames,
            "seconds": None if run.seconds is None else round(run.seconds, 3),
            "retried": len(failed), "attempts": run.attempts,
            "hosts": sorted({a["host"] for a in run.attempts if a["host"]}),
            "error": run.error, "warnings": run.warnings, "outputs": sorted(run.outputs),
            "poster": run.poster}


def command_line(job) -> str:
    """The row as the `skincli` command it stands for (defaults included; paths as the
    job list wrote them, the output as under OUTDIR), to read, not to run."""
    import shlex

    words = ["skincli", job.command]
    fields = job.fields
    if fields.get("rig") not in (None, ""):
        words.append(str(fields["rig"]))
    for key, value in fields.items():
        if key in OWN_COLUMNS or key == "rig" or value in (None, ""):
            continue
        text = str(value).strip().lower()
        if text in ("true", "yes", "on"):  # a flag column
            words.append(f"--{key}")
        elif text not in ("false", "no", "off"):
            words += [f"--{key}", str(value)]
    return shlex.join(words + ["-o", job.output])


def write_report(outdir: Path, report: dict) -> None:
    atomic_write_text(outdir / REPORT, json.dumps(report, indent=1) + "\n")


def summary_table(report: dict) -> str:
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
    totals = ", ".join(f"{summary[s]} {s}" for s in STATES
                       if summary[s] or s not in ("interrupted", "not started"))
    ending = f" ({report['stopped']})" if report.get("stopped") else ""
    lines.append(f"{totals} of {summary['jobs']} jobs in {report['seconds']:.1f} s{ending}")
    return "\n".join(lines)
