"""``skincli batch JOBS -o OUTDIR``: a job list rendered (or exported) job by job on a
process pool here or on a Dask cluster, resumable; see skincli/batch.py and
docs/batch.md."""

from __future__ import annotations

import click

from .common import is_quiet


def _parse_workers(ctx, param, value):
    from ..parallel import available_cores
    from ..requests import parse_jobs

    try:
        count = parse_jobs(value)
    except ValueError as error:
        raise click.BadParameter(str(error)) from None
    return available_cores() if count == "auto" else count


@click.command("batch")
@click.argument("jobs", type=click.Path(exists=True, dir_okay=False))
@click.option("-o", "--output", "outdir", required=True, metavar="OUTDIR",
              type=click.Path(file_okay=False),
              help="Folder for the outputs (job outputs are named inside it), the manifest and "
              "report.json.")
@click.option("-D", "--default", "defaults", multiple=True, metavar="KEY=VALUE",
              help="A column's value for every row that leaves it empty (repeatable), e.g. "
              "-D size=320x240 -D fps=30.")
@click.option("--engine", type=click.Choice(["local", "dask"]), default="local", show_default=True,
              help="local: worker processes on this machine; dask: a Dask distributed cluster "
              "(pip install 'skincli[dask]').")
@click.option("--scheduler", metavar="tcp://HOST:PORT",
              help="The Dask scheduler to use (default: start a local cluster on 127.0.0.1).")
@click.option("--workers", default="auto", show_default=True, metavar="N|auto",
              callback=_parse_workers,
              help="Worker processes for --engine local or a local Dask cluster (auto: one per core).")
@click.option("--chunk", type=click.IntRange(min=1), default=32, show_default=True, metavar="FRAMES",
              help="Frames per task, so one long clip spreads over workers (rounded up to a "
              "multiple of the renderer's 32-frame skinning batch).")
@click.option("--retries", type=click.IntRange(min=0), default=2, show_default=True,
              help="Times a task is run again after its worker died (or it failed "
              "unexpectedly) before its job fails.")
@click.option("--force", is_flag=True, help="Run every job, even those finished before.")
@click.option("--quiet", "quiet_flag", is_flag=True, help="No progress on stderr.")
@click.pass_context
def batch_command(ctx, jobs, outdir, defaults, engine, scheduler, workers, chunk, retries, force,
                  quiet_flag):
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

    A rerun skips jobs whose inputs and outputs are unchanged (OUTDIR/manifest.json) and
    runs failed or changed ones. A summary table goes to stdout and OUTDIR/report.json;
    the exit status is 1 when a job failed.
    """
    from ..batch import Settings, parse_defaults, run_batch, summary_table

    if scheduler is not None and engine != "dask":
        raise click.UsageError("--scheduler needs --engine dask")
    settings = Settings(engine=engine, scheduler=scheduler, workers=workers, chunk=chunk,
                        retries=retries, force=force,
                        strict=bool((ctx.find_root().obj or {}).get("strict")))
    report = run_batch(jobs, outdir, settings, parse_defaults(defaults),
                       quiet=quiet_flag or is_quiet(ctx))
    click.echo(summary_table(report))
    failed = report["summary"]["failed"]
    if failed:
        from ..errors import SkincliError

        raise SkincliError(f"{failed} of {report['summary']['jobs']} jobs failed; see the table "
                           "above and report.json", outdir, code="BATCH_FAILED")
