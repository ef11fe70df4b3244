"""``skincli export [RIG] (--times T1,T2,... | --frames SPEC) -o OUT``: skinned vertex
positions (joint positions for a skeleton-only rig) as .npz, per-frame .obj/.ply, or the
whole rig as .glb (``run.export``)."""

from __future__ import annotations

import math

import click

from .common import (clip_options, jobs_option, motion_options, motion_source, rig_options, rig_source,
                     run_request, skinning, skinning_options, timing)


def parse_times(text: str) -> tuple[float, ...]:
    """'0,0.5,1.25' -> seconds."""
    try:
        times = [float(part) for part in str(text).split(",") if part.strip()]
    except ValueError:
        raise ValueError(f"{text!r}: expected seconds such as 0,0.5,1.25") from None
    if not times or not all(math.isfinite(t) for t in times):
        raise ValueError(f"{text!r}: expected finite seconds such as 0,0.5,1.25")
    return tuple(times)


def _parse_times(ctx, param, value):
    if value is None:
        return None
    try:
        return parse_times(value)
    except ValueError as error:
        raise click.BadParameter(str(error)) from None


def request_of(params: dict):
    """The ExportRequest of ``skincli export``'s parsed options."""
    from ..requests import ExportRequest

    if params.get("times") is not None and params.get("frames") is not None:
        raise click.UsageError("give --times or --frames, not both")
    return ExportRequest(rig_source(params), timing(params), params.get("times"), skinning(params),
                         params["output"], params.get("jobs", "auto"), motion_source(params))


@click.command("export")
@rig_options
@clip_options
@motion_options
@click.option("--times", callback=_parse_times, metavar="T1,T2,...",
              help="Clip times in seconds, on the clip's own time axis (instead of --frames).")
@skinning_options
@jobs_option
@click.option("-o", "--output", required=True, metavar="OUT",
              help="Output file; its extension picks the format. Per-frame .obj/.ply take a "
              "pattern such as out/%04d.obj.")
@click.pass_context
def export_command(ctx, **params):
    """Export deformed vertex positions at chosen times.

    \b
    OUT's extension picks what is written:
      .npz  every frame in one file: times (T,), positions (T, V, 3) world space,
            faces (F, 3), joints (T, J, 3), joint_names, joint_parents
      .obj  one file per frame, named by a pattern such as out/%04d.obj (from 0)
      .ply  the same as binary PLY with normals
      .glb  the whole rig (mesh, skeleton, skin, every clip) as glTF 2.0; the time,
            clip and skinning options are ignored

    A rig without a mesh (BVH) exports its joint positions as the vertices, in
    declaration order, with no faces. Times outside the clip hold its first or last
    key unless --loop is given. A rig without clips exports its default pose. Folders in
    OUT are created.
    """
    from ..run import export

    run_request(ctx, export, request_of(params))
