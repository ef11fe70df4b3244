"""``skincli sheet [RIG] --frames SPEC --grid COLSxROWS -o sheet.png``: frames of one
clip laid out in a grid on one picture, each captioned with its key frame, under one
camera (``sheet.sheet``); with ``--methods`` one row per skinning method."""

from __future__ import annotations

import click

from .. import requests
from .common import (_parsing, clip_options, default_output, look, look_options, motion_options,
                     motion_source, rig_options, rig_source, run_request, skinning,
                     skinning_options, timing)


def request_of(params: dict):
    """The SheetRequest of ``skincli sheet``'s parsed options."""
    return requests.SheetRequest(rig_source(params), timing(params),
                                 params.get("grid") or (None, None), params.get("methods") or (),
                                 params.get("mode", "skin"), bool(params.get("show_skeleton")),
                                 skinning(params), look(params),
                                 params.get("output") or default_output(params.get("rig"), "-sheet.png"),
                                 motion_source(params))


def _methods(text: str):
    return requests.parse_list(text, requests.SKINNING, "method")


@click.command("sheet")
@rig_options
@clip_options
@motion_options
@click.option("--grid", metavar="COLSxROWS", callback=_parsing(requests.parse_grid),
              help="Cells across and down, or COLS alone. Default: 4 across, and the rows the "
              "frames need (2 when they are chosen for you); with --methods one row per method.")
@click.option("--methods", metavar="M,M,...", callback=_parsing(_methods),
              help="Compare skinning methods: one row each, the same frames in the columns.")
@click.option("--mode", type=click.Choice(requests.SHEET_MODES), default="skin", show_default=True,
              help="skin: the animated mesh; skeleton: the bones alone; weights: each vertex "
              "coloured by its strongest joint.")
@click.option("--skeleton", "show_skeleton", is_flag=True,
              help="Draw the skeleton over the mesh (seen through it).")
@skinning_options
@look_options
@click.option("-o", "--output", metavar="OUT.png",
              help="The sheet, one .png. Default: <rig>-sheet.png here.")
@click.pass_context
def sheet_command(ctx, **params):
    """Lay frames of a clip out in a grid on one picture: a contact sheet.

    --size is each cell's size: a caption band naming the key frame, then the picture,
    the one `skincli render --frames N` draws at that size less the band. Without
    --frames the grid is filled with frames spread evenly over the clip (with --loop,
    up to a step before its end, whose pose is the first's). One camera, fitted to
    every frame shown, frames them all (--camera-follow: one that follows).

    \b
    Examples:
      skincli sheet --loop --size 240x200 -o walk-sheet.png        # 8 frames, 4x2
      skincli sheet --frames 0,12,24,36 --grid 4x1 -o four.png
      skincli sheet assets/twist -a twist --methods lbs,dqs,cor --grid 4 -o methods.png
      skincli sheet mannequin --motion walk.bvh --grid 4x2 -o walk-sheet.png
    """
    from ..sheet import sheet

    run_request(ctx, sheet, request_of(params))


# --frames means here what it means to render; only its default differs.
for _param in sheet_command.params:
    if _param.name == "frames":
        _param.help = ("Key frames: N,M,... or START:STOP[:STEP], as for render. Default: as "
                       "many as the grid has cells, spread evenly over the clip.")
