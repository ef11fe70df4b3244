"""``skincli render [RIG] -o OUT``: a clip rendered offscreen into an MP4, a GIF, PNG
frames or one PNG. The look options (view, size, floor, background, backend) and the
render-to-file loop are shared with ``skincli weights``."""

from __future__ import annotations

import functools
from pathlib import Path

import click

from ..parallel import jobs_option
from .common import clip_options, is_quiet, load_rig, requested_times, rig_options, skinning_options

VIEW_NAMES = ("three-quarter", "front", "side", "top")


def look_options(command):
    """--size, --camera, --azimuth, --elevation, --distance, --orbit, --background,
    --floor, --backend, --antialias."""
    decorators = [
        click.option("--size", default="640x480", show_default=True, metavar="WxH",
                     callback=_parse_size, help="Picture size in pixels."),
        click.option("--camera", "view_name", type=click.Choice(VIEW_NAMES), default="three-quarter",
                     show_default=True, help="Named view (the character faces +Z, Y is up)."),
        click.option("--azimuth", type=float, metavar="DEG",
                     help="Degrees around the vertical from the front (90: the left side)."),
        click.option("--elevation", type=float, metavar="DEG", help="Degrees above the horizon."),
        click.option("--distance", type=float, metavar="D",
                     help="Camera distance in the rig's units (default: fit the whole clip)."),
        click.option("--orbit", is_flag=True, help="Turn the camera once around the rig over the clip."),
        click.option("--background", default="#eceef0", show_default=True, metavar="COLOR",
                     callback=_parse_color, help="Colour name or #rrggbb."),
        click.option("--floor", type=click.Choice(["shadow", "grid", "none"]), default="shadow",
                     show_default=True,
                     help="A soft ground shadow, a grid floor with the shadow, or nothing."),
        click.option("--backend", type=click.Choice(["auto", "osmesa", "egl"]), default="auto",
                     show_default=True, help="OpenGL: EGL on a GPU, OSMesa (software) otherwise."),
        click.option("--antialias", metavar="[fxaa|msaa|off]", default="fxaa", show_default=True,
                     callback=_parse_antialias,
                     help="Smooth edges. fxaa: a filter over each picture (about 4 ms at "
                     "640x480); msaa: 4x multisampling, the most exact (in software about 2x "
                     "the render time for the cat, 3x for dense meshes); off."),
    ]
    return functools.reduce(lambda f, d: d(f), reversed(decorators), command)


# Batch files give flags as yes/no: for --antialias those mean fxaa/off.
ANTIALIAS_WORDS = {"true": "fxaa", "yes": "fxaa", "on": "fxaa", "1": "fxaa",
                   "false": "off", "no": "off", "none": "off", "0": "off"}


def _parse_antialias(ctx, param, value):
    from ..render import ANTIALIAS

    value = str(value).strip().lower()
    value = ANTIALIAS_WORDS.get(value, value)
    if value not in ANTIALIAS:
        raise click.BadParameter(f"expected one of {', '.join(ANTIALIAS)}")
    return value


def _parse_size(ctx, param, value):
    try:
        width, height = (int(part) for part in value.lower().split("x"))
    except ValueError:
        raise click.BadParameter(f"{value!r}: expected WIDTHxHEIGHT such as 640x480") from None
    if not (16 <= width <= 8192 and 16 <= height <= 8192):
        raise click.BadParameter(f"{value!r}: each side must be 16..8192 pixels")
    return width, height


def _parse_color(ctx, param, value):
    from PIL import ImageColor

    try:
        return tuple(c / 255.0 for c in ImageColor.getrgb(value)[:3])
    except ValueError:
        raise click.BadParameter(f"{value!r}: expected a colour name or #rrggbb") from None


def view_of(view_name, azimuth, elevation, distance, orbit):
    from ..render.camera import View

    if distance is not None and distance <= 0:
        raise click.BadParameter("must be positive", param_hint="--distance")
    return View.named(view_name, azimuth, elevation, distance, orbit)


def default_output(rig, suffix: str) -> str:
    """``<rig name><suffix>`` in the current folder; the bundled rig is the cat."""
    name = "cat" if rig is None else Path(str(rig).rstrip("/")).stem or "render"
    return name + suffix


def check_output(output: str) -> None:
    """Refuse an unusable output (name, folder, ffmpeg) before anything is loaded or
    rendered. One .png's frame count is checked once the frames are known."""
    from ..write import check_writable

    check_writable(output, 1 if str(output).lower().endswith(".png") else 2)


def batch_takes_over(ctx) -> bool:
    """Whether ``skincli batch`` runs this command and renders its plan itself."""
    return (ctx.find_root().obj or {}).get("write_frames") is not None


def render_workers(ctx, jobs, frame_count: int, options) -> int:
    """Worker processes for rendering (``parallel.render_jobs``); when more than one,
    their fork server starts now, loading the GL stack while the camera is fitted."""
    from ..parallel import prepare_render_workers, render_jobs

    if batch_takes_over(ctx):
        return 1
    workers = render_jobs(jobs, frame_count, options)
    if workers > 1:
        prepare_render_workers(options.backend)
    return workers


def write_frames(ctx, rig, plan, output: str, fps: float, workers: int = 1) -> None:
    """Render ``plan`` into ``output`` with a progress bar; print where it went. workers:
    processes (see ``render_workers``)."""
    import contextlib

    from ..parallel import frames_in_order
    from ..progress import Progress, note
    from ..write import open_writer

    if batch_takes_over(ctx):  # skincli batch renders the plan itself, in chunks
        return ctx.find_root().obj["write_frames"](ctx, rig, plan, output, fps)
    quiet = is_quiet(ctx)
    count = len(plan)
    writer = open_writer(output, fps, count)  # bad output names fail before rendering
    progress = Progress(count, "frames", quiet or count < 2)
    with writer, contextlib.closing(frames_in_order(rig, plan, workers)) as frames:
        for image in frames:
            writer.write(image)
            progress.advance()
    progress.close()
    width, height = plan.options.size
    target = getattr(writer, "first_file", None)
    where = output if target is None else f"{writer.folder}/ ({count} files, {target.name} ...)"
    note(f"wrote {where}: {count} frame{'s' * (count != 1)}, {width}x{height}"
         + (f", {fps:g} fps" if count > 1 else ""), quiet)


def look_settings(size, view, background, floor, backend, antialias) -> dict:
    return dict(size=size, view=view, background=background, floor=floor, backend=backend,
                antialias=antialias)


def clip_times(loaded, animation, frames, fps, speed, loop, needs_clip: bool):
    """(times, output fps). A rig without clips shows its bind pose as one frame."""
    import numpy as np

    if not needs_clip and not loaded.animations:
        if frames is not None:
            raise click.UsageError("the rig has no animations: --frames needs a clip")
        return np.zeros(1), fps or 30.0
    clip, times = requested_times(loaded, animation, frames, fps, speed, loop)
    return times, fps or clip.fps


@click.command("render")
@rig_options
@clip_options
@click.option("--mode", type=click.Choice(["skin", "bind", "skeleton", "weights", "distortion"]),
              default="skin", show_default=True, help="skin: the animated mesh; bind: the rest "
              "mesh (one frame unless --frames or --orbit); skeleton: the bones alone; weights: "
              "each vertex coloured by its strongest joint; distortion: the change of surface "
              "area against the rest pose (blue shrinks, white unchanged, red grows).")
@click.option("--skeleton", "show_skeleton", is_flag=True,
              help="Draw the skeleton over the mesh (seen through it).")
@skinning_options
@look_options
@jobs_option
@click.option("-o", "--output", metavar="OUT",
              help="OUT.mp4, OUT.gif, a frames/%04d.png pattern, a folder, or one .png for one "
              "frame. Default: <rig>.mp4 here (cat.mp4 for the bundled cat).")
@click.pass_context
def render_command(ctx, rig, mesh, skeleton, animation_files, weights, animation, frames, fps,
                   speed, interp, loop, mode, show_skeleton, skinning, max_influences, size,
                   view_name, azimuth, elevation, distance, orbit, background, floor, backend,
                   antialias, jobs, output):
    """Render a clip offscreen to video or images.

    \b
    Examples:
      skincli render                          # the bundled cat's walk -> cat.mp4
      skincli render fox.glb -a Run --skeleton -o run.gif
      skincli render --frames 12 --camera side -o pose.png
      skincli render --orbit --fps 60 --floor grid -o turntable.mp4

    The camera is fitted once to every requested frame, so nothing leaves the picture.
    Native rig parts: --mesh, --skeleton-file, --animation-file, --weights.
    """
    from ..render import RenderOptions, dominant_colors, plan_render

    output = output or default_output(rig, ".mp4")
    check_output(output)
    view = view_of(view_name, azimuth, elevation, distance, orbit)
    if jobs != "auto" and jobs > 1 and not batch_takes_over(ctx):
        from ..parallel import prepare_render_workers

        prepare_render_workers(backend)  # loads while the rig is read
    loaded = load_rig(ctx, rig, mesh, skeleton, animation_files, weights)
    if loaded.mesh is None and mode == "skin":
        from ..progress import note

        note("skincli: note: the rig has no mesh; drawing its skeleton (--mode skeleton)",
             is_quiet(ctx))
        mode = "skeleton"
    if mode == "bind" and frames is None and not orbit:
        times, rate = [0.0], fps or 30.0  # the rest pose does not move: one frame
    else:
        times, rate = clip_times(loaded, animation, frames, fps, speed, loop, needs_clip=mode != "bind")
    options = RenderOptions(
        mode="skin" if mode in ("weights", "distortion") else mode, skeleton=show_skeleton,
        skinning=skinning, max_influences=max_influences, animation=animation,
        interpolation=interp, loop=loop,
        **look_settings(size, view, background, floor, backend, antialias))
    if mode == "weights":
        options.vertex_colors = dominant_colors(loaded, max_influences)
    if mode == "distortion":
        show_distortion(loaded, options)
    workers = render_workers(ctx, jobs, len(times), options)
    write_frames(ctx, loaded, plan_render(loaded, times, options), output, rate, workers)


def show_distortion(rig, options) -> None:
    """Set ``options`` to draw each vertex in the colour of its change of area (unlit,
    shaped by the facing shade of ``skincli weights``) with the colour bar beside."""
    from ..colormap import DIVERGING, colorbar
    from ..distortion import TITLE, AreaColors, scale_labels
    from ..errors import SkincliError
    from .weights import FACING_SHADE

    if rig.mesh is None:
        raise SkincliError("has no mesh to show distortion on", rig.source, code="NO_MESH")
    options.lit, options.facing_shade = False, FACING_SHADE
    options.vertex_colors = AreaColors(rig.mesh.vertices, rig.mesh.faces)
    bar = colorbar(options.size, TITLE, DIVERGING, scale_labels(), background=options.background)
    options.overlays, options.reserve_right = [bar], options.size[0] - bar.box[1].start
