"""The floor and its soft shadow, in numpy: a shadow straight down (slanted away
from the key light) as product viewers draw it, and the faded grid floor.

    grid = ShadowGrid.around(bounds, scale, slant)   # the floor area, once per clip
    darkness = shadow_field(points, grid)            # (rows, cols) in [0, 1], per frame
    darkness = surface_shadow(positions, indices, weights, grid)   # of a mesh's samples

``shadow_field`` turns the points that cast (N, 3) into a darkness map on ``grid``; the
GL side (gl.py) lays it just above the floor as black with alpha ``darkness *
SHADOW_STRENGTH``. The plain floor is the background colour, so there the shadow alone is
drawn; the grid floor is ``floor_texture``, lines ``grid_step`` apart. Deterministic to
the bit on every CPU: the blur kernel uses the C library's exp (see ``_blur``). Once numba
is loaded (the skinning of any sizeable mesh loads it) the blur, and the gathering and
casting of a mesh's sample points, run compiled in numpy's order of operations, so the
bytes are the same either way (the cat's shadow: 0.5 ms a frame, against 0.95 with the
blur alone compiled and 1.0 in numpy, on the AMD EPYC of the README).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import numpy as np

# Opacity of a full shadow (darkness 1): black at half opacity, so the floor shows through.
SHADOW_STRENGTH = 0.5


@dataclass(frozen=True)
class ShadowGrid:
    """The floor area a shadow can fall on: origin (x, z) of cell (0, 0), cell size,
    shape (rows along z, columns along x), the floor height, how high above it a point
    still casts (``reach``) and the light's slant: a point h above the floor casts at
    (x, z) + h * slant, as under a sun that is not straight overhead."""

    origin: tuple[float, float]
    cell: float
    shape: tuple[int, int]
    height: float
    reach: float
    slant: tuple[float, float] = (0.0, 0.0)

    @classmethod
    def around(cls, bounds: np.ndarray, scale: float, slant=(0.0, 0.0),
               resolution: int = 128) -> "ShadowGrid":
        """A grid that catches every shadow of something inside ``bounds`` (2, 3)."""
        reach = 0.4 * scale
        margin = 0.12 * scale
        offset = np.array([slant[0], 0.0, slant[1]]) * min(reach, bounds[1][1] - bounds[0][1])
        low = np.minimum(bounds[0], bounds[0] + offset) - margin
        high = np.maximum(bounds[1], bounds[1] + offset) + margin
        cell = max(high[0] - low[0], high[2] - low[2]) / resolution
        shape = (int(np.ceil((high[2] - low[2]) / cell)), int(np.ceil((high[0] - low[0]) / cell)))
        return cls((float(low[0]), float(low[2])), float(cell), shape, float(bounds[0][1]),
                   reach, (float(slant[0]), float(slant[1])))

    def extent(self) -> tuple[float, float, float, float]:
        """x0, z0, x1, z1 of the covered area."""
        x0, z0 = self.origin
        return x0, z0, x0 + self.shape[1] * self.cell, z0 + self.shape[0] * self.cell


def shadow_slant(camera_pose: np.ndarray, towards_light_camera, length: float = 0.45):
    """The floor offset per unit height of a shadow cast away from a light given in
    camera space: the light's horizontal direction in the world, ``length`` long (the
    light about 65 degrees high whatever the camera's elevation)."""
    world = camera_pose[:3, :3] @ np.asarray(towards_light_camera, dtype=np.float64)
    horizontal = np.array([world[0], world[2]])
    norm = np.linalg.norm(horizontal)
    return tuple(-length * horizontal / norm) if norm > 1e-9 else (0.0, 0.0)


def shadow_field(points: np.ndarray, grid: ShadowGrid) -> np.ndarray:
    """(rows, cols) shadow darkness in [0, 1] cast by points (N, 3): each point darkens
    the cell below it (along the slant) by how close it is to the floor; a tight blur
    makes the contact shadow under feet and a wide one the soft shadow of the body."""
    return _soften(_cast(points, grid))


def surface_shadow(positions: np.ndarray, indices: np.ndarray, weights: np.ndarray,
                   grid: ShadowGrid) -> np.ndarray:
    """``shadow_field`` of the points sum_k weights[:, k] * positions[indices[:, k]] (the
    samples of ``geometry.surface_samples`` on the mesh at ``positions`` (V, 3)). Once
    numba is loaded, gathered and cast in one compiled pass without the points array,
    to the same bits (the cat's 20,000 samples: 0.5 ms for the whole shadow against 0.95
    with the einsum and the cast in numpy)."""
    compiled = _loaded("cast")
    if compiled is None:
        points = np.einsum("sk,skd->sd", weights, np.take(positions, indices, axis=0))
        return shadow_field(points, grid)
    from ..kernels import run_compiled

    field = np.zeros(grid.shape)
    settings = np.array([grid.height, grid.reach, *grid.slant, *grid.origin, grid.cell])
    run_compiled(compiled, np.ascontiguousarray(positions, dtype=np.float64),
                 np.ascontiguousarray(indices, dtype=np.int32),
                 np.ascontiguousarray(weights, dtype=np.float64), settings, field)
    return _soften(field)


def _cast(points: np.ndarray, grid: ShadowGrid) -> np.ndarray:
    """(rows, cols): the greatest closeness to the floor of the points over each cell."""
    height = points[:, 1] - grid.height
    closeness = np.clip(1.0 - height / grid.reach, 0.0, 1.0)
    x = points[:, 0] + grid.slant[0] * height
    z = points[:, 2] + grid.slant[1] * height
    with np.errstate(invalid="ignore"):  # NaN (and beyond int64) become INT64_MIN: outside
        col = np.floor((x - grid.origin[0]) / grid.cell).astype(np.int64)
        row = np.floor((z - grid.origin[1]) / grid.cell).astype(np.int64)
    rows, cols = grid.shape
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols) & (closeness > 0)
    field = np.zeros(rows * cols)
    np.maximum.at(field, row[inside] * cols + col[inside], closeness[inside])
    return field.reshape(rows, cols)


def _soften(field: np.ndarray) -> np.ndarray:
    """Darkness from ``_cast``'s closeness: gaps closed, blurred tight and wide."""
    field = _dilate(field)
    contact = _blur(field ** 4, 1.0)
    body = _blur(field, 3.5)
    return np.clip(0.5 * contact + 0.75 * body, 0.0, 1.0)


def _dilate(field: np.ndarray) -> np.ndarray:
    """3x3 maximum: closes the gaps between sample points."""
    padded = np.pad(field, 1)
    rows, cols = field.shape
    return np.max([padded[i:i + rows, j:j + cols] for i in range(3) for j in range(3)], axis=0)


def _blur(field: np.ndarray, sigma: float) -> np.ndarray:
    """Separable Gaussian blur (sigma in cells), zero outside."""
    radius = int(np.ceil(2.5 * sigma))
    # math.exp, not np.exp: numpy's AVX-512 exp rounds differently from the C library's.
    kernel = np.array([math.exp(-0.5 * (i / sigma) ** 2) for i in range(-radius, radius + 1)])
    kernel /= kernel.sum()
    compiled = _loaded("blur")
    if compiled is not None:
        from ..kernels import run_compiled

        rows, cols = field.shape
        across, out = np.empty((rows, cols)), np.empty((rows, cols))
        run_compiled(compiled, np.ascontiguousarray(field, dtype=np.float64), kernel, across, out)
        return out
    for axis in (0, 1):
        padded = np.pad(field, [(radius, radius) if a == axis else (0, 0) for a in (0, 1)])
        length = field.shape[axis]
        field = sum(w * np.take(padded, np.arange(i, i + length), axis=axis)
                    for i, w in enumerate(kernel))
    return field


_kernels = None  # the compiled _blur_kernel and _cast_kernel by name, {} without numba


def _blur_kernel(field, weights, across, out):
    """``_blur``'s two passes, down the rows into ``across`` then along them into
    ``out``: each sum from 0 in the weights' order, as numpy's loop adds them, with the
    innermost loop over a row's cells (independent sums, so it vectorizes without
    reordering any). Taps outside the field are skipped: they add w * 0 = +0, which
    leaves a sum unchanged."""
    rows, cols = field.shape
    radius = len(weights) // 2
    across[:] = 0.0
    out[:] = 0.0
    for r in range(rows):
        for i in range(max(0, radius - r), min(len(weights), rows + radius - r)):
            source = r + i - radius
            for c in range(cols):
                across[r, c] += weights[i] * field[source, c]
    for r in range(rows):
        for i in range(len(weights)):
            shift = i - radius
            for c in range(max(0, -shift), min(cols, cols - shift)):
                out[r, c] += weights[i] * across[r, c + shift]


def _cast_kernel(positions, indices, weights, settings, field):
    """``_cast`` of the points ``surface_shadow`` names, each point summed from 0 in the
    weights' order as numpy's einsum adds them, then the same operations in the same
    order as ``_cast``'s (no fused multiply-adds: numba_jit keeps IEEE arithmetic). A
    cell index is tested as a float before it becomes an integer: NaN and values far
    outside, which numpy's astype turns into INT64_MIN (then outside), are skipped."""
    floor, reach, slant_x, slant_z = settings[0], settings[1], settings[2], settings[3]
    origin_x, origin_z, cell = settings[4], settings[5], settings[6]
    rows, cols = field.shape
    for s in range(indices.shape[0]):
        x, y, z = 0.0, 0.0, 0.0
        for k in range(indices.shape[1]):
            vertex = indices[s, k]
            x += weights[s, k] * positions[vertex, 0]
            y += weights[s, k] * positions[vertex, 1]
            z += weights[s, k] * positions[vertex, 2]
        height = y - floor
        closeness = 1.0 - height / reach
        if not closeness > 0.0:  # clipped to 0 (or NaN): casts nothing
            continue
        closeness = min(closeness, 1.0)
        col = np.floor(((x + slant_x * height) - origin_x) / cell)
        row = np.floor(((z + slant_z * height) - origin_z) / cell)
        if 0.0 <= row < rows and 0.0 <= col < cols:
            r, c = int(row), int(col)
            field[r, c] = max(field[r, c], closeness)


def _loaded(name: str):
    """The compiled kernel ``name`` when numba is loaded in this process already (the
    skinning of any sizeable mesh loads it), else None: numpy then does the same."""
    return _compiled().get(name) if "numba" in sys.modules else None


def _compiled() -> dict:
    """The compiled kernels by name ("blur", "cast"), or {} without numba."""
    global _kernels
    if _kernels is None:
        from ..kernels import numba_jit

        # Serial: the field is ~6,000 cells and the samples 20,000, less than a parallel
        # launch costs.
        jit = numba_jit(parallel=False)
        _kernels = {} if jit is None else {"blur": jit(_blur_kernel), "cast": jit(_cast_kernel)}
    return _kernels


def warm_up() -> None:
    """Load the compiled blur and cast from numba's disk cache now, without running them
    (the fork server's preload, so that workers start with them)."""
    kernels = _compiled()
    if kernels:
        from ..kernels import load_compiled

        load_compiled(kernels["blur"], (np.float64, 2), (np.float64, 1), (np.float64, 2),
                      (np.float64, 2))
        load_compiled(kernels["cast"], (np.float64, 2), (np.int32, 2), (np.float64, 2),
                      (np.float64, 1), (np.float64, 2))


def grid_step(scale: float) -> float:
    """A round grid spacing (1, 2 or 5 times a power of ten) near an eighth of the rig."""
    target = scale / 8
    power = 10 ** np.floor(np.log10(target))
    return float(min((1, 2, 5, 10), key=lambda m: abs(np.log(m * power / target))) * power)


def floor_texture(background, cells: float, size: int = 2048) -> np.ndarray:
    """(size, size, 3) uint8 grid floor: the background colour with grid lines that fade
    out towards the edge, so the floor's edge never shows."""
    base = np.asarray(background[:3], dtype=np.float64)
    coordinate = (np.arange(size) + 0.5) / size
    pixels = np.abs((coordinate * cells + 0.5) % 1.0 - 0.5) / cells * size
    line_1d = np.clip(1.2 - pixels, 0.0, 1.0)  # about a texel wide, antialiased
    line = np.maximum(line_1d[:, None], line_1d[None, :])
    radius = np.hypot(coordinate[:, None] - 0.5, coordinate[None, :] - 0.5) * 2  # 1 mid-edge
    fade = np.clip((0.85 - radius) / 0.6, 0.0, 1.0) ** 2
    ink = base * 0.7 if base.mean() > 0.5 else base + (1 - base) * 0.3
    rgb = base + (ink - base) * (line * fade)[..., None]
    return np.rint(rgb * 255).astype(np.uint8)
