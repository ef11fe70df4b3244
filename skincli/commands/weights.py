"""``skincli weights [RIG] --bone NAME|INDEX -o OUT``: a picture of the skin weights.

One joint's weight on a perceptual colour map with a colour bar (``--bone``), each
vertex's strongest joint in distinct colours with the skeleton drawn (``--dominant``),
or the number of joints moving each vertex (``--influences``). Colours are drawn unlit,
so a pixel shows exactly the map's colour (``views.weights_style``). Bind pose unless
--frames asks for an animation; the look options are those of ``skincli render``.
"""

from __future__ import annotations

import click

from .common import (annotations, clip_options, dataset_options, default_output, encoding, look,
                     look_options, motion_options, motion_source, rig_options, rig_source,
                     run_request, skinning, skinning_options, timing, variation, video_options)


def request_of(params: dict):
    """The WeightsRequest of ``skincli weights``'s parsed options."""
    from ..requests import WeightsRequest

    chosen = [name for name, given in (("--bone", params.get("bone") is not None),
                                       ("--dominant", params.get("dominant")),
                                       ("--influences", params.get("influences"))) if given]
    if len(chosen) != 1:
        raise click.UsageError("give one of --bone NAME|INDEX, --dominant or --influences"
                               + (f" (got {', '.join(chosen)})" if chosen else ""))
    view = chosen[0][2:]
    animated = params.get("frames") is not None or params.get("orbit")
    output = params.get("output") or default_output(params.get("rig"),
                                                    "-weights" + (".mp4" if animated else ".png"))
    return WeightsRequest(rig_source(params), view, params.get("bone"), params.get("show_skeleton"),
                          bool(params.get("flat")), timing(params), skinning(params), look(params),
                          output, annotations(params), variation(params),
                          encoding(params), motion_source(params))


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
@motion_options
@skinning_options
@look_options
@dataset_options
@video_options
@click.option("-o", "--output", metavar="OUT",
              help="A .png for one frame; .mp4, .webm, .gif, a frames/%04d.png pattern or a folder "
              "for --frames. Default: <rig>-weights.png (or .mp4) here.")
@click.pass_context
def weights_command(ctx, **params):
    """Show skin weights as vertex colours.

    \b
    Examples:
      skincli weights --bone spine_02 -o spine.png
      skincli weights --dominant -o regions.png
      skincli weights fox.glb --bone 5 -a Walk --frames 0:24 -o hip.mp4
    """
    from ..run import weights

    run_request(ctx, weights, request_of(params))
