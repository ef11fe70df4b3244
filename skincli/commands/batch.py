"""``skincli batch JOBS -o OUTDIR``: a job list rendered (or exported) job by job on worker
processes here or on a Dask cluster, resumable; rows are parsed by the commands' own
parsers (``commands.rows``), the rest is ``skincli.batch``; see docs/batch.md."""

from __future__ import annotations

import click

from .common import is_quiet


def _parse_workers(ctx, param, value):
    from ..requests import parse_jobs

    try:
        return parse_jobs(value)
    except ValueError as error:
        raise click.BadParameter(str(error)) from None


@click.command("batch")
@click.argument("jobs", type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", "outdir", required=True, metavar="OUTDIR",
              type=click.Path(file_okay=False),
              help="Folder for the outputs (job outputs are named inside it), the manifest, "
              "report.json and the gallery index.html.")
@click.option("-D", "--default", "defaults", multiple=True, metavar="KEY=VALUE",
              help="A column's value for every row that leaves it empty (repeatable), e.g. "
              "-D size=320x240 -D fps=30.")
@click.option("--engine", type=click.Choice(["local", "dask"]), default="local", show_default=True,
              help="local: worker processes on this machine; dask: a Dask distributed cluster "
              "(pip install 'skincli[dask]').")
@click.option("--scheduler", metavar="tcp://HOST:PORT",
              help="The Dask scheduler (default: --scheduler-file, else DASK_SCHEDULER_ADDRESS, "
              "else a local cluster started on 127.0.0.1).")
@click.option("--scheduler-file", type=click.Path(exists=True, dir_okay=False), metavar="FILE",
              help="The Dask scheduler named in FILE (as `dask scheduler --scheduler-file`, "
              "dask-jobqueue and SLURM set-ups write it).")
@click.option("--workers", default="auto", show_default=True, metavar="N|auto",
              callback=_parse_workers,
              help="Worker processes for --engine local or a local Dask cluster (auto: one per "
              "GPU when rendering with EGL on GPUs, else one per core).")
@click.option("--chunk", type=click.IntRange(min=1), default=32, show_default=True, metavar="FRAMES",
              help="Frames per task, so one long clip spreads over workers (rounded up to a "
              "multiple of the renderer's 32-frame skinning batch).")
@click.option("--retries", type=click.IntRange(min=0), default=2, show_default=True,
              help="Times a task runs again after its worker died, it timed out, or it failed "
              "unexpectedly, before its job fails (the only retries: Dask's are off).")
@click.option("--task-timeout", type=click.FloatRange(min=0, min_open=True), metavar="SECONDS",
              help="Give a task up after this long, restart its worker and retry it "
              "(default: 30 s + 2 s per frame the task renders or writes).")
@click.option("--force", is_flag=True, help="Run every job, even those finished before.")
@click.option("--quiet", "quiet_flag", is_flag=True, help="Nothing on stderr but errors "
              "(no progress, no notes, no Dask log lines).")
@click.pass_context
def batch_command(ctx, jobs, outdir, defaults, engine, scheduler, scheduler_file, workers, chunk,
                  retries, task_timeout, force, quiet_flag):
    """Run a list of render, weights or export jobs into OUTDIR.

    JOBS is a CSV file (a header row, then one job a row) or a JSON Lines file (one
    object a line). Columns: command (render, weights or export; default render), rig,
    output (a name inside OUTDIR; a name ending in / is a folder of PNG frames), name
    (default: the output), and any option of the command without its dashes (size,
    frames, fps, mode, skinning, camera, loop, ...). Relative paths are taken from the
    job list's folder.

    \b
    Example jobs.csv:
      name,rig,animation,frames,size,output
      walk,assets/cat,walk,,320x240,walk.mp4
      arm,tests/data/arm,bend,0:4,160x120,arm/

    \b
      skincli batch jobs.csv -o out                    # worker processes here
      skincli batch jobs.csv -o out --engine dask --scheduler tcp://head:8786
      skincli batch jobs.csv -o out --engine dask --scheduler-file ~/scheduler.json

    Every row is checked before anything runs; bad rows are listed with their line and
    fail alone. A rerun skips jobs whose inputs and outputs are unchanged
    (OUTDIR/manifest.json). A summary table goes to stdout, OUTDIR/report.json and a
    gallery to look at, OUTDIR/index.html; the exit status is 1 when a job failed, 130
    after Ctrl-C.
    """
    from ..batch import Settings, parse_defaults, run_batch, summary_table
    from ..errors import SkincliError
    from .rows import parse_row

    if (scheduler or scheduler_file) and engine != "dask":
        raise click.UsageError("--scheduler and --scheduler-file need --engine dask")
    try:
        defaults = parse_defaults(defaults)
    except ValueError as error:
        raise click.BadParameter(str(error), param_hint="--default") from None
    root = ctx.find_root().obj or {}
    settings = Settings(engine=engine, scheduler=scheduler, scheduler_file=scheduler_file,
                        workers=workers, chunk=chunk, retries=retries, task_timeout=task_timeout,
                        force=force, strict=bool(root.get("strict")),
                        quiet=quiet_flag or is_quiet(ctx), debug=bool(root.get("debug")))
    result = run_batch(jobs, outdir, settings, parse_row, defaults)
    click.echo(summary_table(result.report))
    if result.stop is not None:
        raise result.stop
    failed = result.report["summary"]["failed"]
    if failed:
        raise SkincliError(f"{failed} of {result.report['summary']['jobs']} jobs failed; see the "
                           "table above and report.json", outdir, code="BATCH_FAILED")
