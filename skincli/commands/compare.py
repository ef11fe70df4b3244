"""``skincli compare [RIG] --methods lbs,dqs,cor -o OUT``: one clip skinned by several
methods, rendered side by side into one video or picture.

Every panel has the same camera, fitted to the union of all methods' frames, and one
GL context draws them all in turn; each panel has its method's name in a band above its
picture. Frames stream: one grid at a time goes to the writer. With ``--mode
distortion`` each panel shows the change of surface area and a colour bar is added at
the right of the grid (so the grid is wider than N panels by its strip).
"""

from __future__ import annotations

from dataclasses import replace

import click

from .common import clip_options, is_quiet, load_rig, rig_options
from .render import check_output, clip_times, default_output, look_options, look_settings, view_of

# Each method's panel title, and a short one for narrow panels.
LABELS = {"lbs": ("LBS (linear blend)", "LBS"), "dqs": ("DQS (dual quaternion)", "DQS"),
          "cor": ("CoR (centers of rotation)", "CoR")}


def _parse_methods(ctx, param, value):
    from ..skinning import METHODS

    methods = [part.strip().lower() for part in value.split(",") if part.strip()]
    unknown = [m for m in methods if m not in METHODS]
    if not methods or unknown:
        raise click.BadParameter(f"{value!r}: expected a comma-separated list of "
                                 f"{', '.join(METHODS)}")
    if len(set(methods)) != len(methods):
        raise click.BadParameter(f"{value!r}: a method is listed twice")
    return methods


@click.command("compare")
@rig_options
@click.option("--methods", default="lbs,dqs,cor", show_default=True, callback=_parse_methods,
              metavar="M,M,...", help="Skinning methods, one panel each, left to right.")
@clip_options
@click.option("--mode", type=click.Choice(["skin", "distortion"]), default="skin",
              show_default=True, help="skin: the shaded mesh; distortion: the change of "
              "surface area against the rest pose (blue shrinks, red grows).")
@click.option("--skeleton", "show_skeleton", is_flag=True,
              help="Draw the skeleton over the mesh (seen through it).")
@click.option("--max-influences", type=click.IntRange(min=1),
              help="Keep each vertex's K strongest influences (renormalized).")
@look_options
@click.option("-o", "--output", metavar="OUT",
              help="OUT.mp4, OUT.gif, a frames/%04d.png pattern, a folder, or one .png for one "
              "frame. Default: <rig>-compare.mp4 here (cat-compare.mp4 for the bundled cat).")
@click.pass_context
def compare_command(ctx, rig, mesh, skeleton, animation_files, weights, methods, animation,
                    frames, fps, speed, interp, loop, mode, show_skeleton, max_influences, size,
                    view_name, azimuth, elevation, distance, orbit, background, floor, backend,
                    antialias, output):
    """Render one clip with several skinning methods side by side.

    --size is each panel's size; the panels share one camera.

    \b
    Examples:
      skincli compare                                  # the cat's walk -> cat-compare.mp4
      skincli compare assets/twist -a twist --frames 24 --camera front -o twist.png
      skincli compare assets/twist -a bend --mode distortion -o bend.mp4
    """
    from ..errors import SkincliError
    from ..render import RenderOptions

    output = output or default_output(rig, "-compare.mp4")
    check_output(output)
    view = view_of(view_name, azimuth, elevation, distance, orbit)
    loaded = load_rig(ctx, rig, mesh, skeleton, animation_files, weights)
    if loaded.mesh is None or loaded.skin is None:
        raise SkincliError("has no skinned mesh to compare skinning methods on", loaded.source,
                           code="NO_MESH")
    times, rate = clip_times(loaded, animation, frames, fps, speed, loop, needs_clip=True)
    band = label_height(size[1])
    base = RenderOptions(mode="skin", skeleton=show_skeleton, max_influences=max_influences,
                         animation=animation, interpolation=interp, loop=loop,
                         **look_settings((size[0], size[1] - band), view, background, floor,
                                         backend, antialias))
    if mode == "distortion":
        base = distortion_options(loaded, base)
    panels = [replace(base, skinning=method) for method in methods]
    write_grid(ctx, loaded, times, panels, output, rate, size, mode == "distortion")


def label_height(panel_height: int) -> int:
    """Pixels of the name band above each panel's picture."""
    return max(14, round(0.085 * panel_height))


def distortion_options(rig, options):
    """``options`` drawing each vertex in the colour of its area change, unlit (the shape
    read from the same facing shade as ``skincli weights``)."""
    from ..distortion import AreaColors
    from .weights import FACING_SHADE

    return replace(options, lit=False, facing_shade=FACING_SHADE,
                   vertex_colors=AreaColors(rig.mesh.vertices, rig.mesh.faces))


def write_grid(ctx, rig, times, panels, output: str, fps: float, size, with_scale: bool) -> None:
    """Plan one camera for all ``panels`` (RenderOptions, one per method), render them
    frame by frame into grids and write those to ``output``."""
    import numpy as np

    from ..progress import Progress, note
    from ..render import clip_points, plan_render
    from ..write import open_writer

    quiet = is_quiet(ctx)
    # Planning skins the whole clip once per method (in chunks): say so on long clips.
    note(f"skincli: framing {len(times)} frames x {len(panels)} methods", quiet or len(times) < 50)
    points = np.concatenate([clip_points(rig, times, options) for options in panels])
    plans = [plan_render(rig, times, options, points) for options in panels]
    template = grid_template(panels, size, with_scale)
    count = len(times)
    writer = open_writer(output, fps, count)
    progress = Progress(count, "frames", quiet or count < 2)
    with writer:
        for grid in grid_frames(rig, plans, template, size):
            writer.write(grid)
            progress.advance()
    progress.close()
    height, width = template.shape[:2]
    note(f"wrote {output}: {count} frame{'s' * (count != 1)}, {len(panels)} panels of "
         f"{size[0]}x{size[1]} ({width}x{height})" + (f", {fps:g} fps" if count > 1 else ""), quiet)


def grid_template(panels, size, with_scale: bool):
    """(H, N*W [+ strip], 3) uint8: the background with each panel's name band drawn and,
    for the distortion view, the colour bar's strip at the right."""
    import numpy as np

    from ..colormap import caption

    width, height = size
    background = panels[0].background
    parts = []
    for options in panels:
        part = np.empty((height, width, 3), np.uint8)
        part[...] = np.rint(np.asarray(background[:3]) * 255)
        part[:label_height(height)] = caption((width, label_height(height)),
                                              LABELS[options.skinning], background)
        parts.append(part)
    if with_scale:
        parts.append(scale_strip(height, background))
    return np.concatenate(parts, axis=1)


def scale_strip(height: int, background):
    """(H, w, 3) uint8: the area colour bar on the background, as narrow as it can be."""
    import numpy as np

    from ..colormap import DIVERGING, colorbar
    from ..distortion import TITLE, scale_labels

    def bar(width):
        return colorbar((width, height), TITLE, DIVERGING, scale_labels(),
                        background=background)

    probe = 4 * height  # wide enough for any bar; its drawn box says how wide it is
    width = probe - bar(probe).box[1].start
    strip = np.empty((height, width, 3), np.uint8)
    strip[...] = np.rint(np.asarray(background[:3]) * 255)
    return bar(width).apply(strip)


def grid_frames(rig, plans, template, size):
    """Grids (H, W', 3) uint8, one per frame: each plan's frame in its panel below its
    band. One renderer (the plans share camera, floor and look) draws every panel."""
    import contextlib

    import numpy as np

    from ..render import render_frames, renderer_for

    width, height = size
    band = label_height(height)
    fade = edge_fade(width)
    ground = template[-1, -1].astype(np.float32)  # the background, as drawn in the template
    with contextlib.ExitStack() as stack:
        renderer = stack.enter_context(renderer_for(rig, plans[0]))
        streams = [stack.enter_context(contextlib.closing(render_frames(rig, plan, renderer)))
                   for plan in plans]
        for images in zip(*streams):
            grid = template.copy()
            for i, image in enumerate(images):
                grid[band:, i * width:(i + 1) * width] = image
                for edge, ramp in fade:
                    part = grid[band:, i * width:(i + 1) * width][:, edge]
                    part[...] = np.rint(ground + (part - ground) * ramp)
            yield grid


def edge_fade(width: int, share: float = 0.04):
    """[(columns, ramp (n, 1))] for a panel's left and right edges: how much of the
    rendered picture shows there (1 inside, towards 0 at the edge), so a floor shadow
    running out of one panel does not end in a seam against the next. The camera keeps
    the mesh a wider margin (camera.MARGIN) from the edges, so only the floor fades."""
    import numpy as np

    count = max(2, round(share * width))
    ramp = np.linspace(0.0, 1.0, count + 1)[1:, None].astype(np.float32) ** 0.8
    return [(slice(0, count), ramp), (slice(width - count, width), ramp[::-1])]
