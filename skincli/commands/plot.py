"""``skincli plot [RIG] --joints NAMES -o curves.png|.svg``: the curves of a clip's
channels over time, keys marked (``plot.plot``; matplotlib, the extra skincli[plot],
is imported only when this command runs)."""

from __future__ import annotations

import click

from .. import requests
from .common import _parsing, rig_options, rig_source, run_request


def request_of(params: dict):
    """The PlotRequest of ``skincli plot``'s parsed options."""
    return requests.PlotRequest(rig_source(params), params.get("joints") or (),
                                str(params.get("animation", "0")), params.get("interp") or (None,),
                                params.get("components") or (), params.get("frames"),
                                params.get("size"), params.get("output") or "curves.png")


def _joints(ctx, param, value):
    names = tuple(part.strip() for part in str(value).split(",") if part.strip())
    if not names:
        raise click.BadParameter(f"{value!r}: expected joint names or indices, comma-separated")
    return names


def _interpolations(text: str):
    return requests.parse_list(text, requests.INTERPOLATIONS, "interpolation")


def _components(text: str):
    return requests.parse_list(text, requests.PLOT_COMPONENTS, "component")


@click.command("plot")
@rig_options
@click.option("--joints", required=True, metavar="NAME,...", callback=_joints,
              help="The joints to plot (names or indices), one row of panels each.")
@click.option("-a", "--animation", default="0", show_default=True, help="Clip name or index.")
@click.option("--interp", metavar="step|linear[,...]", callback=_parsing(_interpolations),
              help="The curve between keys: step (each key held), linear (slerp for "
              "rotations), or both, overlaid. Default: each channel's own.")
@click.option("--components", metavar="euler,quaternion", callback=_parsing(_components),
              help="Panels besides the angle from rest: the Euler angles (XYZ) of the turn "
              "from rest, the local rotation's quaternion components.")
@click.option("--frames", metavar="START:STOP",
              help="Key frames to show (default: the whole clip).")
@click.option("--size", metavar="WxH", callback=_parsing(requests.parse_size),
              help="Picture size in pixels (default: 460x250 a panel).")
@click.option("-o", "--output", metavar="OUT.png|OUT.svg", help="Default: curves.png here.")
@click.pass_context
def plot_command(ctx, **params):
    """Plot the curves of a clip's joints over time, keys marked.

    Per joint: the angle its local rotation turns away from the rest pose, and with
    --components its Euler angles or quaternion components; its translation's
    components when the clip moves it. The curves are sampled as a render samples the
    clip, 24 times in each key interval, so --interp step shows held keys and linear
    the slerp between them. Needs matplotlib: pip install 'skincli[plot]'.

    \b
    Examples:
      skincli plot --joints back_left_upper --interp step,linear --frames 0:12 -o steps.png
      skincli plot walk.bvh --joints Hips,LeftUpLeg --components euler -o hips.svg
    """
    from ..plot import plot

    run_request(ctx, plot, request_of(params))
