"""``skincli export [RIG] (--times T1,T2,... | --frames SPEC) -o OUT``: skinned vertex
positions (joint positions for a skeleton-only rig) as .npz, per-frame .obj/.ply, or the
whole rig as .glb."""

from __future__ import annotations

import math

import click

from ..parallel import jobs_option
from .common import clip_options, is_quiet, load_rig, requested_times, rig_options, skinning_options

# Fewer frames than this finish too fast for a progress line to be worth printing.
PROGRESS_FROM_FRAMES = 20


@click.command("export")
@rig_options
@clip_options
@click.option("--times", "times_text", metavar="T1,T2,...",
              help="Clip times in seconds, on the clip's own time axis (instead of --frames).")
@skinning_options
@jobs_option
@click.option("-o", "--output", required=True, metavar="OUT",
              help="Output file; its extension picks the format. Per-frame .obj/.ply take a "
              "pattern such as out/%04d.obj.")
@click.pass_context
def export_command(ctx, rig, mesh, skeleton, animation_files, weights, animation, frames, fps,
                   speed, interp, loop, times_text, skinning, max_influences, jobs, output):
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
    key unless --loop is given. Folders in OUT are created.
    """
    from .. import export
    from ..progress import Progress, note

    quiet = is_quiet(ctx)
    kind = export.output_format(output)
    if times_text is not None and frames is not None:
        raise click.UsageError("give --times or --frames, not both")
    explicit = _parse_times(times_text) if times_text is not None else None
    export.check_writable(export.output_paths(output, 1))  # before loading anything
    loaded = load_rig(ctx, rig, mesh, skeleton, animation_files, weights)
    if kind == ".glb":
        if explicit is not None or frames is not None:
            note("skincli: note: a .glb holds every clip whole; --times/--frames are ignored",
                 quiet)
        paths = export.output_paths(output, 1)
        with export.output_folders(paths):
            export.write_glb_file(loaded, paths[0])
        note(f"wrote {paths[0]}", quiet)
        return
    if explicit is not None:
        loaded.clip(animation)  # an unknown clip is reported before anything is written
        times = explicit
    else:
        _, times = requested_times(loaded, animation, frames, fps, speed, loop)
    paths = export.output_paths(output, len(times))
    export.check_writable(paths)
    progress = Progress(len(times), "frames", quiet or len(times) < PROGRESS_FROM_FRAMES)
    settings = dict(animation=animation, method=skinning, max_influences=max_influences,
                    interpolation=interp, loop=loop)
    computed = _computed_elsewhere(loaded, times, kind, jobs, paths, settings)
    try:
        with export.output_folders(paths), computed as frames:
            if kind == ".npz":
                export.write_npz(paths[0], loaded, times, **settings, advance=progress.advance,
                                 chunks=frames)
            else:
                export.write_frame_files(loaded, times, paths, **settings,
                                         advance=progress.advance, files=frames)
    finally:
        progress.close()  # ends a redrawn line, so an error message starts a line of its own
    shown = str(paths[0]) if len(paths) == 1 else f"{len(paths)} files, {paths[0]} .. {paths[-1]}"
    note(f"wrote {shown}", quiet)


def _computed_elsewhere(rig, times, kind: str, jobs, paths, settings):
    """A context holding the frames computed by --jobs worker processes (stopped when
    it ends), or None when this process computes them."""
    import contextlib

    from ..parallel import export_in_order, export_jobs

    workers = export_jobs(jobs, rig, kind, len(times))
    if workers == 1:
        return contextlib.nullcontext()
    return contextlib.closing(export_in_order(rig, times, kind, workers, paths, **settings))


def _parse_times(text: str):
    import numpy as np

    try:
        times = [float(part) for part in text.split(",") if part.strip()]
    except ValueError:
        raise click.BadParameter(f"{text!r}: expected seconds such as 0,0.5,1.25",
                                 param_hint="--times") from None
    if not times or not all(math.isfinite(t) for t in times):
        raise click.BadParameter(f"{text!r}: expected finite seconds such as 0,0.5,1.25",
                                 param_hint="--times")
    return np.array(times)
