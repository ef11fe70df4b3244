"""``skincli weights [RIG] --bone NAME|INDEX -o OUT``: a picture of the skin weights.

One joint's weight on a perceptual colour map with a colour bar (``--bone``), each
vertex's strongest joint in distinct colours with the skeleton drawn (``--dominant``),
or the number of joints moving each vertex (``--influences``). Colours are drawn unlit,
so a pixel shows exactly the map's colour. Bind pose unless --frames asks for an
animation; the look options are those of ``skincli render``.
"""

from __future__ import annotations

import click

from .common import clip_options, load_rig, rig_options, skinning_options
from .render import (check_output, clip_times, default_output, look_options, look_settings, view_of,
                     write_frames)


# How much surfaces turned away from the camera darken (render.facing_shaded).
FACING_SHADE = 0.55
# Bones over the many-coloured dominant-joint view: charcoal reads on every hue.
DARK_BONES = (0.16, 0.17, 0.2)


@click.command("weights")
@rig_options
@click.option("-b", "--bone", metavar="NAME|INDEX", help="The joint whose weights to show.")
@click.option("--dominant", is_flag=True, help="Colour each vertex by its strongest joint.")
@click.option("--influences", is_flag=True, help="Colour each vertex by its number of joints.")
@click.option("--skeleton/--no-skeleton", "show_skeleton", default=None,
              help="Draw the skeleton over the mesh (default: with --dominant only).")
@click.option("--flat", is_flag=True, help="No shading at all: every pixel is exactly its "
              "colour. (By default surfaces turned away from the camera darken a little so "
              "the shape reads; those facing it keep their exact colour.)")
@clip_options
@skinning_options
@look_options
@click.option("-o", "--output", metavar="OUT",
              help="A .png for one frame; .mp4, .gif, a frames/%04d.png pattern or a folder "
              "for --frames. Default: <rig>-weights.png (or .mp4) here.")
@click.pass_context
def weights_command(ctx, rig, mesh, skeleton, animation_files, weights, bone, dominant, influences,
                    show_skeleton, flat, animation, frames, fps, speed, interp, loop, skinning,
                    max_influences, size, view_name, azimuth, elevation, distance, orbit,
                    background, floor, backend, antialias, output):
    """Show skin weights as vertex colours.

    \b
    Examples:
      skincli weights --bone spine_02 -o spine.png
      skincli weights --dominant -o regions.png
      skincli weights fox.glb --bone 5 -a Walk --frames 0:24 -o hip.mp4
    """
    from ..render import BONE_COLOR, RenderOptions, plan_render

    chosen = [name for name, given in (("--bone", bone is not None), ("--dominant", dominant),
                                       ("--influences", influences)) if given]
    if len(chosen) != 1:
        raise click.UsageError("give one of --bone NAME|INDEX, --dominant or --influences"
                               + (f" (got {', '.join(chosen)})" if chosen else ""))
    animated = frames is not None or orbit
    output = output or default_output(rig, "-weights" + (".mp4" if animated else ".png"))
    check_output(output)
    view = view_of(view_name, azimuth, elevation, distance, orbit)
    loaded = load_rig(ctx, rig, mesh, skeleton, animation_files, weights)
    if frames is None and not orbit:
        times, rate = [0.0], fps or 30.0
    else:
        times, rate = clip_times(loaded, animation, frames, fps, speed, loop,
                                 needs_clip=frames is not None)
    options = RenderOptions(
        mode="skin" if frames is not None else "bind", lit=False,
        skeleton=dominant if show_skeleton is None else show_skeleton,
        facing_shade=0.0 if flat else FACING_SHADE, bone_color=DARK_BONES if dominant else BONE_COLOR,
        skinning=skinning, max_influences=max_influences, animation=animation,
        interpolation=interp, loop=loop,
        **look_settings(size, view, background, floor, backend, antialias))
    colors, legend = weight_view(loaded, bone, dominant, max_influences, options)
    options.vertex_colors = colors
    if legend is not None:
        options.overlays = [legend]
        options.reserve_right = options.size[0] - legend.box[1].start
    write_frames(ctx, loaded, plan_render(loaded, times, options), output, rate)


def weight_view(rig, bone, dominant: bool, max_influences, options):
    """(vertex colours (V, 3), legend Overlay or None) for the chosen weight view."""
    import numpy as np

    from ..colormap import colorbar, influence_counts, legend, sequential
    from ..errors import SkincliError
    from ..render import dominant_colors
    from ..skinning import limit_influences

    if rig.mesh is None or rig.skin is None:
        raise SkincliError("has no skinned mesh to show weights on", rig.source, code="NO_MESH")
    if dominant:
        return dominant_colors(rig, max_influences), None
    if bone is not None:
        joint = rig.skeleton.index(bone, rig.source)
        name = rig.skeleton.names[joint]
        colors = sequential(rig.skin.joint_weights(joint))
        return colors, colorbar(options.size, f"{name} weight", background=options.background)
    _, kept = limit_influences(rig.skin.indices, rig.skin.weights, max_influences)
    counts = influence_counts(kept)
    most = max(int(counts.max(initial=1)), 1)
    levels = np.arange(1, most + 1)
    shades = sequential((levels - 1) / max(most - 1, 1))
    colors = shades[np.clip(counts, 1, most) - 1]
    entries = [(f"{n}  ({np.count_nonzero(counts == n)} vertices)", shades[n - 1]) for n in levels]
    return colors, legend(options.size, "influences", entries, background=options.background)

