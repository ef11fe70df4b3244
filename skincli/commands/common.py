"""Options and steps shared by the commands: which rig, which clip, which frames,
how to skin; loading with warnings shown once (or refused under --strict)."""

from __future__ import annotations

import functools

import click

from ..errors import SkincliError


def rig_options(command):
    """RIG argument plus --mesh/--skeleton-file/--animation-file/--weights for native
    parts. The skeleton part is --skeleton-file in every command, because --skeleton
    means "draw the skeleton" where pictures are made."""
    decorators = [
        click.argument("rig", required=False, type=click.Path(dir_okay=True)),
        click.option("--mesh", type=click.Path(exists=True, dir_okay=False),
                     help="Native rig part: the OBJ mesh."),
        click.option("--skeleton-file", "skeleton", type=click.Path(exists=True, dir_okay=False),
                     help="Native rig part: the .skel skeleton."),
        click.option("--animation-file", "animation_files", multiple=True,
                     type=click.Path(exists=True, dir_okay=False),
                     help="Native rig part: a .anim file (repeatable)."),
        click.option("--weights", type=click.Path(exists=True, dir_okay=False),
                     help="Native rig part: the .weights skin."),
    ]
    return functools.reduce(lambda f, d: d(f), reversed(decorators), command)


def clip_options(command):
    """--animation, --frames, --fps, --speed, --interp, --loop."""
    decorators = [
        click.option("-a", "--animation", default="0", show_default=True,
                     help="Clip name or index."),
        click.option("--frames", help="Key frames: START:STOP (resampled at --fps), "
                     "START:STOP:STEP, N or N,M,... Default: the whole clip."),
        click.option("--fps", type=float, help="Output frames per second (default: the clip's key rate)."),
        click.option("--speed", type=float, default=1.0, show_default=True, help="Playback speed factor."),
        click.option("--interp", type=click.Choice(["linear", "step"]),
                     help="Force an interpolation (default: each channel's own)."),
        click.option("--loop", is_flag=True, help="Wrap times past the end; a whole clip "
                     "drops its closing key so the output loops."),
    ]
    return functools.reduce(lambda f, d: d(f), reversed(decorators), command)


def skinning_options(command):
    decorators = [
        click.option("--skinning", type=click.Choice(["lbs", "dqs", "cor"]), default="lbs",
                     show_default=True, help="Skinning method."),
        click.option("--max-influences", type=click.IntRange(min=1),
                     help="Keep each vertex's K strongest influences (renormalized)."),
    ]
    return functools.reduce(lambda f, d: d(f), reversed(decorators), command)


def load_rig(ctx: click.Context, rig, mesh=None, skeleton=None, animation_files=(), weights=None):
    """Load the rig named on the command line; print its warnings once, or stop on them
    under --strict."""
    from .. import load

    loaded = load(rig, mesh=mesh, skeleton=skeleton, animations=list(animation_files),
                  weights=weights)
    report_findings(ctx, loaded.findings)
    return loaded


def report_findings(ctx: click.Context, findings) -> None:
    options = ctx.find_root().obj or {}
    warnings = [f for f in findings if f.severity == "warning"]
    if options.get("strict") and warnings:
        first = warnings[0]
        raise SkincliError(f"{first.message} [{first.code}] (--strict)", first.file, first.place,
                           first.code)
    if not options.get("quiet"):
        for finding in warnings:
            click.echo(f"skincli: warning: {finding.line()} [{finding.code}]", err=True)


def requested_times(rig, animation, frames, fps, speed, loop):
    """(clip, times in seconds) for the clip options; bad specs are usage errors."""
    from ..timeline import output_times

    clip = rig.clip(animation)
    try:
        return clip, output_times(clip, frames, fps, speed, loop)
    except ValueError as error:
        raise click.BadParameter(str(error)) from None


def is_quiet(ctx: click.Context) -> bool:
    return bool((ctx.find_root().obj or {}).get("quiet"))
