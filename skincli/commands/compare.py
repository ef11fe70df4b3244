"""``skincli compare [RIG] --methods lbs,dqs,cor -o OUT``: one clip skinned by several
methods, rendered side by side into one video or picture (``run.compare``).

Every panel has the same camera, fitted to the union of all methods' frames, and one
GL context draws them all in turn; each panel has its method's name in a band above its
picture. With ``--mode distortion`` each panel shows the change of surface area and a
colour bar is added at the right of the grid (so the grid is wider than N panels by its
strip).
"""

from __future__ import annotations

import click

from .common import (annotations, clip_options, dataset_options, default_output, encoding, look,
                     look_options, max_influences_option, motion_options, motion_source,
                     rig_options, rig_source, run_request, timing, variation, video_options)


def _parse_methods(ctx, param, value):
    from ..requests import SKINNING

    methods = [part.strip().lower() for part in value.split(",") if part.strip()]
    unknown = [m for m in methods if m not in SKINNING]
    if not methods or unknown:
        raise click.BadParameter(f"{value!r}: expected a comma-separated list of "
                                 f"{', '.join(SKINNING)}")
    if len(set(methods)) != len(methods):
        raise click.BadParameter(f"{value!r}: a method is listed twice")
    return tuple(methods)


def request_of(params: dict):
    """The CompareRequest of ``skincli compare``'s parsed options."""
    from ..requests import CompareRequest

    return CompareRequest(rig_source(params), params["methods"], timing(params), params["mode"],
                          bool(params["show_skeleton"]), params.get("max_influences"), look(params),
                          params.get("output") or default_output(params.get("rig"), "-compare.mp4"),
                          annotations(params), variation(params),
                          encoding(params), motion_source(params))


@click.command("compare")
@rig_options
@click.option("--methods", default="lbs,dqs,cor", show_default=True, callback=_parse_methods,
              metavar="M,M,...", help="Skinning methods, one panel each, left to right.")
@clip_options
@motion_options
@click.option("--mode", type=click.Choice(["skin", "distortion"]), default="skin",
              show_default=True, help="skin: the shaded mesh; distortion: the change of "
              "surface area against the rest pose (blue shrinks, red grows).")
@click.option("--skeleton", "show_skeleton", is_flag=True,
              help="Draw the skeleton over the mesh (seen through it).")
@max_influences_option
@look_options
@dataset_options
@video_options
@click.option("-o", "--output", metavar="OUT",
              help="OUT.mp4, OUT.webm, OUT.gif, a frames/%04d.png pattern, a folder, or one .png "
              "for one frame. Default: <rig>-compare.mp4 here (cat-compare.mp4 for the bundled cat).")
@click.pass_context
def compare_command(ctx, **params):
    """Render one clip with several skinning methods side by side.

    --size is each panel's size; the panels share one camera.

    \b
    Examples:
      skincli compare                                  # the cat's walk -> cat-compare.mp4
      skincli compare assets/twist -a twist --frames 24 --camera front -o twist.png
      skincli compare assets/twist -a bend --mode distortion -o bend.mp4
    """
    from ..run import compare

    run_request(ctx, compare, request_of(params))
