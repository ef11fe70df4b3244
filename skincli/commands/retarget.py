"""``skincli retarget TARGET --motion SOURCE -o OUT``: TARGET playing SOURCE's motion,
written as .glb (the whole rig), .anim (native clips) or .bvh (``run.retarget``)."""

from __future__ import annotations

import click

from .common import motion_options, motion_source, rig_options, rig_source, run_request


def request_of(params: dict):
    """The RetargetRequest of ``skincli retarget``'s parsed options."""
    from ..requests import RetargetRequest

    motion = motion_source(params)
    if motion is None:
        raise click.UsageError("give the motion to retarget with --motion SOURCE")
    return RetargetRequest(rig_source(params), motion, params["output"])


@click.command("retarget")
@rig_options
@motion_options
@click.option("-o", "--output", required=True, metavar="OUT",
              help="OUT.glb (TARGET's mesh, skeleton and skin with the new clips), OUT.anim "
              "(the clips as skincli text) or OUT.bvh (TARGET's skeleton and one clip).")
@click.pass_context
def retarget_command(ctx, **params):
    """Write RIG playing another file's motion.

    \b
    Examples:
      skincli retarget mannequin --motion walk.bvh -o walk.glb
      skincli retarget Flair.fbx --motion walk.bvh --map cmu-to-mixamo.txt -o walk.bvh

    Every clip of --motion is retargeted unless --motion-clip names one (a .bvh holds
    one clip: the first). The joints are mapped by their names (Mixamo, CMU/MotionBuilder,
    Poser/DAZ, Unreal, Rigify, SMPL, skincli) or the shape of the hierarchy, or by a map
    file (--map); 'skincli inspect --map SOURCE RIG' shows the map, the joints left out
    and the scale. See docs/retarget.md.
    """
    from ..run import retarget

    run_request(ctx, retarget, request_of(params))
