"""Fast approximate antialiasing over a finished picture: FXAA 3.11 in its "quality"
form (Timothy Lottes, NVIDIA, 2011), in numpy. It finds edges by their contrast in
luma, walks along each edge to its ends, and blends each edge pixel with its neighbour
across the edge by the share of the pixel the true edge would cover: the same answer
as area coverage for long straight edges, approximate on short ones, and little
change at 45 degrees (whose even staircase reads as the least jagged).

Why here and not in a shader or multisampling: software GL (llvmpipe) shades every
sample of a multisampled frame, so 4x multisampling costs about twice a plain frame;
and a full-screen shader pays for its longest path at every pixel (measured: 17 ms a
640x480 frame with no edge at all). Only 1-3% of the pixels of a typical frame lie on
an edge, so walking those in numpy costs about 4 ms. Pixels away from edges are
returned exactly as drawn.

Measured against a 64-sample supersampled picture of the cat, edge pixels are off by
about two thirds as much as without antialiasing; 4x multisampling, by about 40%.

The same picture gives the same bytes on every CPU: luma is an exact integer sum divided
once, and everything after it is elementwise IEEE arithmetic (+, -, *, /, comparisons),
which numpy's SIMD paths round alike. (A float32 dot product for luma, as before, is
summed in an order that depends on the CPU's vector width; its last-bit differences
flipped the filter's tie-breaking comparisons between AVX2 and AVX-512 machines.)
"""

from __future__ import annotations

import numpy as np

# Edges fainter than this, absolutely or relative to the brightest neighbour, are left
# alone: smooth shading keeps its exact values. FXAA 3.11's "high quality" settings.
EDGE_THRESHOLD = 0.125
EDGE_THRESHOLD_MIN = 0.0312
# How much a lone pixel (sub-pixel detail) is blended with its surroundings, 0..1.
SUBPIX = 0.75
# Pixels stepped along an edge at each step of the search for its ends (preset 12).
SEARCH_STEPS = (1.0, 1.5, 2.0, 4.0, 12.0)
# Rec. 601 luma weights in thousandths: 299 R + 587 G + 114 B is exact in int32.
LUMA_WEIGHTS = (299, 587, 114)
LUMA_SCALE = np.float32(255 * sum(LUMA_WEIGHTS))
# The least contrast that makes an edge, by the brightest level around a pixel (0..255).
EDGE_LEVELS = np.maximum(np.ceil(np.arange(256) * EDGE_THRESHOLD - 1e-9),
                         round(255 * EDGE_THRESHOLD_MIN)).astype(np.uint8)


def luma(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 in 0..1 of an (H, W, 3|4) uint8 picture (sRGB values, as FXAA wants):
    an exact integer weighted sum, divided once, so every CPU gives the same bits."""
    red, green, blue = (image[..., c].astype(np.int32) for c in range(3))
    total = red * LUMA_WEIGHTS[0] + green * LUMA_WEIGHTS[1] + blue * LUMA_WEIGHTS[2]
    return total.astype(np.float32) / LUMA_SCALE


def bilinear(values: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """values (H, W) at fractional (rows, cols), pixel centres at integers, clamped to
    the edge of the picture (a GL linear sampler)."""
    height, width = values.shape
    rows = np.clip(rows, 0, height - 1)
    cols = np.clip(cols, 0, width - 1)
    row0 = np.minimum(rows.astype(np.intp), height - 2)
    col0 = np.minimum(cols.astype(np.intp), width - 2)
    fr, fc = rows - row0, cols - col0
    top = values[row0, col0] * (1 - fc) + values[row0, col0 + 1] * fc
    bottom = values[row0 + 1, col0] * (1 - fc) + values[row0 + 1, col0 + 1] * fc
    return top * (1 - fr) + bottom * fr


def edge_pixels(brightness: np.ndarray):
    """(rows, cols) of the pixels whose contrast with their four neighbours reaches the
    edge threshold, and the padded luma (H+2, W+2) the rest of the filter reads. The
    test runs on luma in 1/255 steps: a quarter of the memory traffic of floats, and
    the threshold is no finer than the picture's own steps."""
    levels = np.pad(np.rint(brightness * 255).astype(np.uint8), 1, mode="edge")
    centre = levels[1:-1, 1:-1]
    highest = np.maximum(levels[:-2, 1:-1], levels[2:, 1:-1])
    lowest = np.minimum(levels[:-2, 1:-1], levels[2:, 1:-1])
    for neighbour in (levels[1:-1, :-2], levels[1:-1, 2:], centre):
        np.maximum(highest, neighbour, out=highest)
        np.minimum(lowest, neighbour, out=lowest)
    threshold = EDGE_LEVELS[highest]
    np.subtract(highest, lowest, out=highest)
    rows, cols = np.nonzero(highest >= threshold)
    return rows, cols, np.pad(brightness, 1, mode="edge")


def fxaa(image: np.ndarray) -> np.ndarray:
    """The antialiased picture: (H, W, C) uint8 in, a new (H, W, C) uint8 out."""
    if image.shape[0] < 2 or image.shape[1] < 2:
        return image.copy()
    brightness = luma(image)
    rows, cols, padded = edge_pixels(brightness)
    out = image.copy()
    if not len(rows):
        return out
    across, offset = blend_offsets(brightness, padded, rows, cols)
    height, width = brightness.shape
    other_rows = np.clip(rows + across[0], 0, height - 1)
    other_cols = np.clip(cols + across[1], 0, width - 1)
    mine = image[rows, cols].astype(np.float32)
    theirs = image[other_rows, other_cols].astype(np.float32)
    out[rows, cols] = np.rint(mine + (theirs - mine) * offset[:, None]).astype(np.uint8)
    return out


def blend_offsets(brightness, padded, rows, cols):
    """For each edge pixel: the step (d_row, d_col) to the neighbour across its edge,
    and how far (0..1) towards that neighbour its colour moves."""
    def at(d_row, d_col):
        return padded[rows + 1 + d_row, cols + 1 + d_col]

    m = at(0, 0)
    n, s, w, e = at(-1, 0), at(1, 0), at(0, -1), at(0, 1)
    nw, ne, sw, se = at(-1, -1), at(-1, 1), at(1, -1), at(1, 1)
    value_range = np.maximum.reduce([m, n, s, w, e]) - np.minimum.reduce([m, n, s, w, e])
    # Second differences across rows (a horizontal edge) against across columns.
    horizontal = (np.abs(nw - 2 * w + sw) + 2 * np.abs(n - 2 * m + s) + np.abs(ne - 2 * e + se)
                  >= np.abs(nw - 2 * n + ne) + 2 * np.abs(w - 2 * m + e) + np.abs(sw - 2 * s + se))
    # Sub-pixel aliasing: how much the centre stands out from its 3x3 neighbourhood.
    neighbourhood = (2 * (n + s + w + e) + nw + ne + sw + se) / 12
    lone = np.clip(np.abs(neighbourhood - m) / value_range, 0, 1)
    subpix_offset = ((3 - 2 * lone) * lone * lone) ** 2 * SUBPIX

    # The side across the edge with the larger step in luma: -1 (up/left) or +1.
    before, after = np.where(horizontal, n, w), np.where(horizontal, s, e)
    first = np.abs(before - m) >= np.abs(after - m)
    side = np.where(first, -1, 1)
    gradient = 0.25 * np.maximum(np.abs(before - m), np.abs(after - m))
    local_average = 0.5 * (np.where(first, before, after) + m)

    # Walk along the edge, half a pixel across it, both ways until its ends.
    def luma_along(t):
        half = 0.5 * side
        return bilinear(brightness, rows + np.where(horizontal, half, t),
                        cols + np.where(horizontal, t, half)) - local_average

    ends = []
    for direction in (-1, 1):
        position = np.full(len(rows), direction * SEARCH_STEPS[0], dtype=np.float32)
        end = luma_along(position)
        done = np.abs(end) >= gradient
        for step in SEARCH_STEPS[1:]:
            if done.all():
                break
            position = np.where(done, position, position + direction * step)
            end = np.where(done, end, luma_along(position))
            done = np.abs(end) >= gradient
        ends.append((np.abs(position), end))
    (distance_1, end_1), (distance_2, end_2) = ends
    nearer_first = distance_1 < distance_2
    nearest = np.minimum(distance_1, distance_2)
    # Blend only towards the end where the edge turns the right way.
    centre_darker = m - local_average < 0
    good = (np.where(nearer_first, end_1, end_2) < 0) != centre_darker
    edge_offset = np.where(good, 0.5 - nearest / (distance_1 + distance_2), 0.0)
    offset = np.maximum(edge_offset, subpix_offset).astype(np.float32)
    across = (np.where(horizontal, side, 0), np.where(horizontal, 0, side))
    return across, offset
