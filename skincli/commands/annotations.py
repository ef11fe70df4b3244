"""``skincli annotations DIR [--frame N] -o sheet.png``: one frame of a data set's
annotations drawn beside its picture (``annotation_sheet``)."""

from __future__ import annotations

import click

from .common import context_of


@click.command("annotations")
@click.argument("folder", type=click.Path(exists=True, file_okay=False))
@click.option("--frame", "index", type=click.IntRange(min=0), default=0, show_default=True,
              help="Which frame.")
@click.option("-o", "--output", metavar="OUT.png", default="annotations.png", show_default=True,
              help="The sheet: picture, depth, part labels, 2D keypoints.")
@click.pass_context
def annotations_command(ctx, folder, index, output):
    """Draw one frame's annotations (written by --annotations DIR) beside its picture:
    depth, part labels and 2D keypoints (filled: visible, rings: hidden).

    \b
    Example:
      skincli render --annotations walk/ -o walk/frames/
      skincli annotations walk/ --frame 12 -o check.png
    """
    from ..annotation_sheet import sheet
    from ..files import atomic_write_bytes, check_writable
    from ..write import encode_png

    if not output.lower().endswith(".png"):
        raise click.BadParameter("the sheet is a .png", param_hint="--output")
    check_writable([output])
    atomic_write_bytes(output, encode_png(sheet(folder, index)))
    context_of(ctx).note(f"wrote {output}")
