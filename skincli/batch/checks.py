"""Every row that is to run, checked on the client before anything is dispatched, so a
bad row is reported at once with its ``line N:`` and never reaches a worker.

Contract: ``check_jobs(jobs, parse_row, hasher, strict)`` sets ``job.error`` (one line,
starting with the job's place) on each job that cannot run, and for the others their
request, input hashes and the number of frames they ask for (``job.frames``, for the
default task timeouts). The checks, in order:

1. the options: ``parse_row(command, columns, defaulted, base, output)`` is the
   command's own parser (``skincli.commands.batch``), returning the request or raising
   SkincliError;
   (an ``annotations`` folder, like ``output``, is taken from OUTDIR);
2. the input files exist;
3. the rig loads, and under ``--strict`` has no warning: each distinct rig (same files,
   same bytes) is read once, then dropped (reading is what a worker does anyway: the
   bundled cat takes about 0.3 s, a 1 MB BVH about 1 s);
4. against that rig: the clip and the frames resolve (``run.requested_times``, the
   times the command would render or export) and so does a weights job's bone.

What only rendering shows (an output folder that is a file, ffmpeg missing) is still
found on the worker, and reported with the job's line too.
"""

from __future__ import annotations

from pathlib import Path

from ..errors import SkincliError
from .inputs import Hasher, describe, missing_inputs
from .joblist import OWN_COLUMNS, Job


def check_jobs(jobs: list[Job], parse_row, hasher: Hasher, strict: bool, base: Path,
               outdir: Path) -> None:
    by_rig: dict = {}
    for job in jobs:
        if job.error is not None:
            continue
        columns = {k: v for k, v in job.fields.items() if k not in OWN_COLUMNS}
        target = str(outdir / job.output) + ("/" if job.output.endswith("/") else "")
        if str(columns.get("annotations") or "").strip():  # an output: under OUTDIR too
            columns["annotations"] = str(outdir / str(columns["annotations"]).strip())
        try:
            job.request = parse_row(job.command, columns, job.defaulted, base, target)
        except SkincliError as error:
            job.error = str(error)
            continue
        describe(job, hasher)
        missing = missing_inputs(job)
        if missing:
            job.error = f"{missing[0]}: no such file or folder"
            continue
        by_rig.setdefault(job.rig_key, []).append(job)
    for group in by_rig.values():
        _check_on_rig(group, strict)
    for job in jobs:
        if job.error is not None and not job.error.startswith(job.place + ":"):
            job.error = f"{job.place}: {job.error}"


def _check_on_rig(jobs: list[Job], strict: bool) -> None:
    from ..run import Context, request_rig

    try:
        rig = request_rig(jobs[0].request, Context(quiet=True, strict=strict))
    except SkincliError as error:
        for job in jobs:
            job.error = str(error)
        return
    for job in jobs:
        try:
            job.frames = frames_asked(job.request, rig)
        except SkincliError as error:
            job.error = str(error)


def frames_asked(request, rig) -> int:
    """How many frames ``request`` renders or exports of ``rig``; raises what the command
    would about its clip, frames or bone."""
    from ..requests import ExportRequest, WeightsRequest
    from ..run import export_times, is_gif, requested_times

    if isinstance(request, ExportRequest):
        if request.output.lower().endswith(".glb"):
            return 1
        return len(export_times(rig, request).times)
    if isinstance(request, WeightsRequest):
        if request.view == "bone":
            rig.skeleton.index(request.bone, rig.source)
        still = request.timing.frames is None
    else:
        still = request.mode == "bind"
    return len(requested_times(rig, request.timing, request.look.orbit, still=still,
                               gif=is_gif(request.output)).times)
