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

import sys
import threading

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


# ---------------------------------------------------------------- the compiled filter
#
# The same filter as ``fxaa`` above, one pixel at a time in a compiled loop (numba):
# about 1 ms for a 640x480 frame instead of 4-7 ms. Every operation is written in the
# dtype numpy uses above (float32 luma and offsets, float64 bilinear sampling, float32
# blend), in the same order, without fast-math, so the two give the same bytes; a test
# compares them on synthetic pictures and rendered frames.

_prange = range  # numba.prange once compiled (``_compiled``)
_kernel = None


def antialiased(image: np.ndarray, in_place: bool = False) -> np.ndarray:
    """``fxaa(image)``: compiled when numba is loaded in this process already (the
    skinning of any mesh of a few thousand vertices loads it), else in numpy; the same
    bytes either way. ``prefer_compiled`` loads it for long renders of small meshes.
    in_place: the compiled filter may write the result into ``image`` (a C-contiguous
    picture the caller owns), which saves allocating a new one every frame."""
    if _kernel is not None or "numba" in sys.modules:
        result = fxaa_compiled(image, in_place)
        if result is not None:
            return result
    return fxaa(image)


def prefer_compiled() -> None:
    """Compile (or load from the cache) the filter now: worth it for a render of more
    than a few dozen frames, where it saves 3-10 ms a frame."""
    _compiled()


def warm_up() -> None:
    """Load the compiled filter for RGB pictures from numba's disk cache now, without
    running it (the fork server's preload, so that workers start with it)."""
    kernel = _compiled()
    if kernel is not None:
        from ..kernels import load_compiled

        load_compiled(kernel, (np.uint8, 3), (np.uint8, 3), (np.float32, 2), (np.uint8, 2),
                      (np.bool_, 2), (np.uint8, 1), (np.float32, 1))


def fxaa_compiled(image: np.ndarray, in_place: bool = False) -> np.ndarray | None:
    """``fxaa(image)`` by the compiled loop; None when numba is unavailable. in_place:
    the result goes into ``image`` itself when it is a writable C-contiguous array."""
    kernel = _compiled()
    if kernel is None:
        return None
    if image.shape[0] < 2 or image.shape[1] < 2:
        return np.array(image)
    scratch = _scratch(image.shape, image.dtype)
    if in_place and image.flags.c_contiguous and image.flags.writeable:
        source, out = scratch["source"], image  # the filter reads the picture as drawn
        np.copyto(source, image)
    else:
        source, out = np.ascontiguousarray(image), np.array(image, order="C")
    from ..kernels import run_compiled

    run_compiled(kernel, source, out, scratch["brightness"], scratch["levels"], scratch["edges"],
                 EDGE_LEVELS, np.asarray(SEARCH_STEPS[1:], np.float32))
    return out


_buffers = threading.local()


def _scratch(shape, dtype) -> dict:
    """This thread's working arrays for pictures of ``shape`` and ``dtype``, kept between frames: new
    ones each frame cost more in page faults (~640 for 640x480, about a millisecond)
    than the filter's own work."""
    kept = getattr(_buffers, "arrays", None)
    if kept is None or kept["source"].shape != tuple(shape) or kept["source"].dtype != dtype:
        height, width = shape[:2]
        kept = {"source": np.empty(shape, dtype),
                "brightness": np.empty((height, width), np.float32),
                "levels": np.empty((height, width), np.uint8),
                "edges": np.empty((height, width), np.bool_)}
        _buffers.arrays = kept
    return kept


# The per-pixel helpers of the kernel, compiled inline into it.
_HELPERS = ("_luma_row", "_edge_row", "_is_edge", "_level", "_luma_at", "_bilinear_at",
            "_search_end", "_along", "_blend_pixel")


def _compiled():
    global _kernel, _prange
    if _kernel is None:
        from ..kernels import numba_jit

        jit = numba_jit()
        if jit is None:
            _kernel = False
        else:
            # The kernel's edge test computes the table EDGE_LEVELS (a lookup would stop
            # its loop from being vectorized); the two must agree at every level.
            levels = np.arange(256)
            if not np.array_equal(np.maximum((levels + 7) >> 3, 8), EDGE_LEVELS):
                raise RuntimeError("fxaa: _edge_row's threshold no longer matches EDGE_LEVELS")
            import numba

            _prange = numba.prange
            for name in _HELPERS:
                globals()[name] = numba.njit(inline="always", fastmath=False)(globals()[name])
            _kernel = jit(_fxaa_kernel)
    return _kernel or None


def _fxaa_kernel(image, out, brightness, levels, edges, edge_levels, steps):
    height, width = levels.shape
    for y in _prange(height):
        _luma_row(image[y], brightness[y], levels[y])
    for row in _prange(height):
        y = np.int64(row)  # prange's index is unsigned: y - 1 would become a float
        flags = edges[y]
        if 0 < y < height - 1:
            _edge_row(levels[y - 1], levels[y], levels[y + 1], flags)
            for x in (0, width - 1):  # the picture's border repeated outside
                flags[x] = _is_edge(levels, y, x, edge_levels)
        else:
            for x in range(width):
                flags[x] = _is_edge(levels, y, x, edge_levels)
        for x in range(width):
            if flags[x]:
                _blend_pixel(image, out, brightness, y, x, steps)


# The two whole-picture loops are written so that LLVM vectorizes them (~0.3 ms of the
# ~1.5 ms a frame took): a row at a time with indices that never go negative (numba's
# wrap-around test for a negative index had kept the loops scalar), and the channels of
# RGB pixels at constant offsets.

def _luma_row(pixels, brightness, levels):
    """``luma`` and its 1/255 steps of one row of (W, C) pixels."""
    scale = np.float32(255 * 1000)
    flat = pixels.reshape(-1)
    if pixels.shape[1] == 3:
        for x in range(pixels.shape[0]):
            total = (np.int32(flat[3 * x]) * 299 + np.int32(flat[3 * x + 1]) * 587
                     + np.int32(flat[3 * x + 2]) * 114)
            value = np.float32(total) / scale
            brightness[x] = value
            levels[x] = np.uint8(np.rint(value * np.float32(255)))
    else:
        for x in range(pixels.shape[0]):
            total = (np.int32(pixels[x, 0]) * 299 + np.int32(pixels[x, 1]) * 587
                     + np.int32(pixels[x, 2]) * 114)
            value = np.float32(total) / scale
            brightness[x] = value
            levels[x] = np.uint8(np.rint(value * np.float32(255)))


def _edge_row(above, levels, below, flags):
    """flags[1:-1] of an inner row: ``edge_pixels``'s test with EDGE_LEVELS computed,
    max(ceil(h / 8), 8) for the brightest level h (checked against the table)."""
    for x in range(1, levels.shape[0] - 1):
        centre = levels[x]
        highest = max(max(max(max(above[x], below[x]), levels[x - 1]), levels[x + 1]), centre)
        lowest = min(min(min(min(above[x], below[x]), levels[x - 1]), levels[x + 1]), centre)
        threshold = max((np.int32(highest) + 7) >> 3, 8)
        flags[x] = np.int32(highest) - np.int32(lowest) >= threshold


def _level(levels, y, x):
    """A pixel's luma in 1/255 steps, the picture's border repeated outside."""
    y = min(max(y, 0), levels.shape[0] - 1)
    x = min(max(x, 0), levels.shape[1] - 1)
    return levels[y, x]


def _is_edge(levels, y, x, edge_levels):
    centre = _level(levels, y, x)
    north, south = _level(levels, y - 1, x), _level(levels, y + 1, x)
    west, east = _level(levels, y, x - 1), _level(levels, y, x + 1)
    highest = max(max(max(max(north, south), west), east), centre)
    lowest = min(min(min(min(north, south), west), east), centre)
    return np.int64(highest) - np.int64(lowest) >= np.int64(edge_levels[highest])


def _luma_at(brightness, y, x):
    y = min(max(y, 0), brightness.shape[0] - 1)
    x = min(max(x, 0), brightness.shape[1] - 1)
    return brightness[y, x]


def _bilinear_at(values, row, col):
    """``bilinear`` for one float64 (row, col)."""
    height, width = values.shape
    row = min(max(row, 0.0), height - 1.0)
    col = min(max(col, 0.0), width - 1.0)
    row0 = min(int(row), height - 2)
    col0 = min(int(col), width - 2)
    fr, fc = row - row0, col - col0
    top = values[row0, col0] * (1 - fc) + values[row0, col0 + 1] * fc
    bottom = values[row0 + 1, col0] * (1 - fc) + values[row0 + 1, col0 + 1] * fc
    return top * (1 - fr) + bottom * fr


def _search_end(brightness, y, x, horizontal, half, local_average, gradient, direction, steps):
    """(distance, luma difference) where the edge ends in ``direction`` (-1 or 1): the
    first step is 1 pixel, then ``steps`` until the luma leaves the edge's."""
    position = np.float32(direction)
    end = _along(brightness, y, x, horizontal, half, position) - local_average
    for s in range(steps.shape[0]):
        if abs(end) >= gradient:
            break
        position = np.float32(position + np.float32(direction * steps[s]))
        end = _along(brightness, y, x, horizontal, half, position) - local_average
    return abs(position), end


def _along(brightness, y, x, horizontal, half, position):
    """The luma half a pixel across the edge, ``position`` pixels along it."""
    if horizontal:
        return _bilinear_at(brightness, y + half, x + np.float64(position))
    return _bilinear_at(brightness, y + np.float64(position), x + half)


def _blend_pixel(image, out, brightness, y, x, steps):
    two, twelve = np.float32(2), np.float32(12)
    m = _luma_at(brightness, y, x)
    n, s = _luma_at(brightness, y - 1, x), _luma_at(brightness, y + 1, x)
    w, e = _luma_at(brightness, y, x - 1), _luma_at(brightness, y, x + 1)
    nw, ne = _luma_at(brightness, y - 1, x - 1), _luma_at(brightness, y - 1, x + 1)
    sw, se = _luma_at(brightness, y + 1, x - 1), _luma_at(brightness, y + 1, x + 1)
    value_range = max(m, n, s, w, e) - min(m, n, s, w, e)
    horizontal = (abs(nw - two * w + sw) + two * abs(n - two * m + s) + abs(ne - two * e + se)
                  >= abs(nw - two * n + ne) + two * abs(w - two * m + e) + abs(sw - two * s + se))
    neighbourhood = (two * (n + s + w + e) + nw + ne + sw + se) / twelve
    lone = min(max(abs(neighbourhood - m) / value_range, np.float32(0)), np.float32(1))
    shaped = (np.float32(3) - two * lone) * lone * lone
    subpix_offset = shaped * shaped * np.float32(SUBPIX)
    before, after = (n, s) if horizontal else (w, e)
    first = abs(before - m) >= abs(after - m)
    side = -1 if first else 1
    gradient = np.float32(0.25) * max(abs(before - m), abs(after - m))
    local_average = np.float32(0.5) * ((before if first else after) + m)
    half = 0.5 * side
    distance_1, end_1 = _search_end(brightness, y, x, horizontal, half, local_average, gradient,
                                    -1, steps)
    distance_2, end_2 = _search_end(brightness, y, x, horizontal, half, local_average, gradient,
                                    1, steps)
    nearest = min(distance_1, distance_2)
    centre_darker = m - local_average < 0
    good = ((end_1 if distance_1 < distance_2 else end_2) < 0) != centre_darker
    edge_offset = np.float32(0.5) - nearest / (distance_1 + distance_2) if good else np.float32(0)
    offset = max(edge_offset, subpix_offset)
    other_y = min(max(y + (side if horizontal else 0), 0), image.shape[0] - 1)
    other_x = min(max(x + (0 if horizontal else side), 0), image.shape[1] - 1)
    for c in range(image.shape[2]):
        mine = np.float32(image[y, x, c])
        theirs = np.float32(image[other_y, other_x, c])
        out[y, x, c] = np.uint8(np.rint(mine + (theirs - mine) * offset))
