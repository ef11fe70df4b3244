"""``skincli render [RIG] -o OUT``: a clip rendered offscreen into an MP4, a GIF, PNG
frames or one PNG (the pipeline: ``run.render``)."""

from __future__ import annotations

import click

from .common import (annotations, clip_options, dataset_options, default_output, encoding,
                     jobs_option, look, look_options, motion_options, motion_source, rig_options,
                     rig_source, run_request, skinning, skinning_options, timing, variation,
                     video_options)

# The body `--body` plays a skeleton's motion on.
BODY = "mannequin"


def request_of(params: dict):
    """The RenderRequest of ``skincli render``'s parsed options."""
    from ..requests import RenderRequest, RigSource

    if params.get("body"):
        if params.get("motion") is not None or params.get("rig") is None:
            raise click.UsageError("--body plays RIG's motion on the mannequin: give RIG (a "
                                   "BVH, say) and no --motion")
        rig, motion = RigSource(BODY), motion_source(params, params["rig"])
    else:
        rig, motion = rig_source(params), motion_source(params)
    return RenderRequest(rig, timing(params), params["mode"], bool(params["show_skeleton"]),
                         skinning(params), look(params),
                         params.get("output") or default_output(params.get("rig"), ".mp4"),
                         params.get("jobs", "auto"), annotations(params), variation(params),
                         encoding(params), motion)


@click.command("render")
@rig_options
@clip_options
@motion_options
@click.option("--body", is_flag=True, help="Play RIG's motion (a BVH, say) on the bundled "
              "mannequin: the same as 'render mannequin --motion RIG'.")
@click.option("--mode", type=click.Choice(["skin", "bind", "skeleton", "weights", "distortion"]),
              default="skin", show_default=True, help="skin: the animated mesh (a rig without "
              "clips: its default pose, the joints' own transforms); bind: the mesh as stored, "
              "as it was bound (one frame unless --frames or --orbit); skeleton: the bones "
              "alone; weights: each vertex coloured by its strongest joint; distortion: the "
              "change of surface area against the rest pose (blue shrinks, white unchanged, "
              "red grows).")
@click.option("--skeleton", "show_skeleton", is_flag=True,
              help="Draw the skeleton over the mesh (seen through it).")
@skinning_options
@look_options
@dataset_options
@jobs_option
@video_options
@click.option("-o", "--output", metavar="OUT",
              help="OUT.mp4, OUT.webm, OUT.gif, a frames/%04d.png pattern, a folder, or one .png "
              "for one frame. Default: <rig>.mp4 here (cat.mp4 for the bundled cat).")
@click.pass_context
def render_command(ctx, **params):
    """Render a clip offscreen to video or images.

    \b
    Examples:
      skincli render                          # the bundled cat's walk -> cat.mp4
      skincli render fox.glb -a Run --skeleton -o run.gif
      skincli render --frames 12 --camera side -o pose.png
      skincli render --orbit --fps 60 --floor grid -o turntable.mp4
      skincli render --annotations walk/ --seed 3 -o walk/frames/   # a data set
      skincli render walk.bvh --camera-follow --floor grid --hud -o walk.webm
      skincli render walk.bvh --body -o walk.mp4   # mocap on the mannequin
      skincli render Flair.fbx --motion walk.bvh   # a character walking to a BVH

    The camera is fitted once to every requested frame, so nothing leaves the picture.
    RIG is a rig folder, a .glb/.gltf/.bvh/.fbx file or a bundled rig's name (cat,
    mannequin, twist). Native rig parts: --mesh, --skeleton-file, --animation-file,
    --weights.
    """
    from ..run import render

    run_request(ctx, render, request_of(params))
