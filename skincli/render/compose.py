"""Pictures made of pictures: panels side by side under caption bands (``compare``),
with an optional strip at the right (a colour bar), and rows of them stacked into a
contact sheet (``sheet``), with an optional column of row names at the left. Pure numpy
on (H, W, 3) uint8 frames; the panels come from ``draw.render_frames``."""

from __future__ import annotations

from typing import Iterable, Iterator

import numpy as np

from ..colormap import DIVERGING, caption, colorbar


def label_height(panel_height: int) -> int:
    """Pixels of the name band above each panel's picture."""
    return max(14, round(0.085 * panel_height))


def filled(height: int, width: int, background) -> np.ndarray:
    """(H, W, 3) uint8 of the background colour (sRGB floats)."""
    part = np.empty((height, width, 3), np.uint8)
    part[...] = np.rint(np.asarray(background[:3]) * 255)
    return part


def grid_template(labels: list, size, background, strip: np.ndarray | None = None) -> np.ndarray:
    """(H, N*W [+ strip], 3) uint8: the background with each panel's name band drawn
    (``labels``: one caption each, as ``colormap.caption`` takes them) and the strip at
    the right."""
    width, height = size
    band = label_height(height)
    parts = []
    for label in labels:
        part = filled(height, width, background)
        part[:band] = caption((width, band), label, background)
        parts.append(part)
    if strip is not None:
        parts.append(strip)
    return np.concatenate(parts, axis=1)


def scale_strip(height: int, background, title: str, labels) -> np.ndarray:
    """(H, w, 3) uint8: a diverging colour bar on the background, as narrow as it can be."""
    def bar(width):
        return colorbar((width, height), title, DIVERGING, labels, background=background)

    probe = 4 * height  # wide enough for any bar; its drawn box says how wide it is
    width = probe - bar(probe).box[1].start
    return bar(width).apply(filled(height, width, background))


def grids(template: np.ndarray, size, panels: Iterable[tuple]) -> Iterator[np.ndarray]:
    """One grid (H, W', 3) uint8 per tuple of panel pictures (one per panel, each of
    ``size`` less the band), each below its band, their left and right edges faded into
    the background so a floor shadow running out of one panel leaves no seam."""
    width, height = size
    band = label_height(height)
    fade = edge_fade(width)
    ground = template[-1, -1].astype(np.float32)  # the background, as drawn in the template
    for images in panels:
        grid = template.copy()
        for i, image in enumerate(images):
            grid[band:, i * width:(i + 1) * width] = image
            for edge, ramp in fade:
                part = grid[band:, i * width:(i + 1) * width][:, edge]
                part[...] = np.rint(ground + (part - ground) * ramp)
        yield grid


def edge_fade(width: int, share: float = 0.04):
    """[(columns, ramp (n, 1))] for a panel's left and right edges: how much of the
    rendered picture shows there (1 inside, towards 0 at the edge). The camera keeps
    the mesh a wider margin (camera.MARGIN) from the edges, so only the floor fades."""
    count = max(2, round(share * width))
    ramp = np.linspace(0.0, 1.0, count + 1)[1:, None].astype(np.float32) ** 0.8
    return [(slice(0, count), ramp), (slice(width - count, width), ramp[::-1])]


def contact_sheet(rows: list, captions: list, size, background, columns: int,
                  row_labels: list[str] | None = None) -> np.ndarray:
    """(H, W, 3) uint8: a grid of cells of ``size`` (W, H), ``columns`` a row, each a
    caption band over its picture (``rows``: lists of pictures of ``size`` less the
    band; ``captions``: their captions, as ``grid_template`` takes them), built row by
    row as ``compare``'s grids are; cells a short row lacks are left empty. row_labels:
    a name for each row in a column at the left (the methods of a comparison)."""
    strips = []
    for pictures, labels in zip(rows, captions):
        blank = columns - len(pictures)
        template = grid_template(list(labels) + [("",)] * blank, size, background)
        shown = tuple(pictures) + (filled(size[1] - label_height(size[1]), size[0], background),) * blank
        strips.append(next(grids(template, size, [shown])))
    picture = np.concatenate(strips, axis=0)
    if row_labels:
        picture = np.concatenate([row_header(row_labels, size[1], background), picture], axis=1)
    return picture


def row_header(labels: list[str], height: int, background) -> np.ndarray:
    """(len(labels) * height, w, 3) uint8: each label centred beside its row's picture
    (below the caption band), in the caption's type, as narrow as the longest allows."""
    from PIL import Image, ImageDraw

    from ..colormap import _font, _ink

    band = label_height(height)
    font = _font(max(8, round(0.62 * band)))
    measure = ImageDraw.Draw(Image.new("RGB", (1, 1)))
    width = round(max(measure.textlength(label, font=font) for label in labels) + 1.2 * band)
    image = Image.new("RGB", (width, height * len(labels)),
                      tuple(int(round(255 * c)) for c in background[:3]))
    draw = ImageDraw.Draw(image)
    for i, label in enumerate(labels):
        middle = i * height + band + (height - band) / 2
        draw.text((width / 2, middle), label, fill=_ink(background), font=font, anchor="mm")
    return np.asarray(image)
