"""How skinning stretches or shrinks the surface: the local change of area against the
rest pose, per vertex, and its colours on a diverging map.

A vertex's area is the sum of the areas of the triangles around it (its one-ring), so

    ratio_i = Σ_{t ∋ i} area_t(posed) / Σ_{t ∋ i} area_t(rest)

is 1 where the surface keeps its size, s² under a uniform scale by s, and near 0 where
linear blend skinning collapses a twisted joint (the candy wrapper). Colours show
log2(ratio) so that halving and doubling lie the same distance either side of white.
"""

from __future__ import annotations

import numpy as np

# The colour scale saturates at this factor either way (x0.5 blue .. x2 red).
SPAN = 2.0
# The colour bar's title.
TITLE = "surface area"


def triangle_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(..., T) areas of faces (T, 3) over vertices (..., V, 3)."""
    a, b, c = (vertices[..., faces[:, i], :] for i in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=-1)


def vertex_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(..., V) the summed area of the triangles around each vertex of vertices
    (..., V, 3); 0 for a vertex no face uses. One bincount over every frame at once."""
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    count = vertices.shape[-2]
    areas = triangle_areas(vertices, faces)  # (..., T)
    frames = areas.reshape(-1, len(faces))
    # Frame f's corner c goes to bin f * V + vertex: each frame sums into its own row.
    bins = (np.arange(len(frames))[:, None] * count + faces.reshape(-1)[None, :]).reshape(-1)
    sums = np.bincount(bins, weights=np.repeat(frames, 3, axis=-1).reshape(-1),
                       minlength=len(frames) * count)
    return sums.reshape(vertices.shape[:-1])


def area_ratio(rest_vertices: np.ndarray, posed_vertices: np.ndarray, faces: np.ndarray,
               rest_areas: np.ndarray | None = None) -> np.ndarray:
    """(..., V) posed one-ring area over rest one-ring area for rest_vertices (V, 3) and
    posed_vertices (..., V, 3). A vertex with no rest area (used by no face, or by
    degenerate ones only) has nothing to compare and reads 1. ``rest_areas`` (V,):
    ``vertex_areas`` of the rest mesh, when already known."""
    rest = vertex_areas(rest_vertices, faces) if rest_areas is None else rest_areas
    posed = vertex_areas(posed_vertices, faces)
    usable = rest > 0
    return np.where(usable, posed / np.where(usable, rest, 1.0), 1.0)


def ratio_scale(ratio: np.ndarray, span: float = SPAN) -> np.ndarray:
    """(...,) log2(ratio) / log2(span) clipped to [-1, 1]: 0 unchanged, -1 shrunk to
    1/span or less, 1 grown to span or more. A collapsed vertex (ratio 0) reads -1."""
    with np.errstate(divide="ignore"):
        scaled = np.log2(np.asarray(ratio, dtype=np.float64)) / np.log2(span)
    return np.clip(scaled, -1.0, 1.0)


def ratio_colors(ratio: np.ndarray, span: float = SPAN) -> np.ndarray:
    """(..., 3) diverging colours of area ratios (...,): blue shrinks, white unchanged,
    red grows, saturating at 1/span and span."""
    from .colormap import diverging

    return diverging(ratio_scale(ratio, span))


class AreaColors:
    """A ``RenderOptions.vertex_colors`` function: (positions (F, V, 3), normals) ->
    (F, V, 3) colours of each frame's area ratio to the rest mesh (rest_vertices (V, 3),
    faces (T, 3)); the rest areas are computed once. A class rather than a closure so
    render options stay picklable for worker processes."""

    def __init__(self, rest_vertices: np.ndarray, faces: np.ndarray, span: float = SPAN):
        self.rest_vertices = np.asarray(rest_vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64)
        self.rest_areas = vertex_areas(self.rest_vertices, self.faces)
        self.span = span

    def __call__(self, positions, normals=None) -> np.ndarray:
        ratio = area_ratio(self.rest_vertices, positions, self.faces, self.rest_areas)
        return ratio_colors(ratio, self.span)


def scale_labels(span: float = SPAN, count: int = 5) -> tuple[str, ...]:
    """Colour bar labels from 1/span (bottom) to span (top), evenly spaced in log2:
    x0.5, x0.71, x1, x1.4, x2 for span 2 and 5 labels."""
    factors = span ** np.linspace(-1.0, 1.0, count)
    return tuple(f"x{f:.2g}" for f in factors)
