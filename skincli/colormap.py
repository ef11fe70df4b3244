"""Colours for data on a mesh: a perceptual sequential map, a categorical palette, and
the colour bar and legend that explain them (drawn with Pillow, which pyrender already
needs; no matplotlib).

Colours are float RGB in [0, 1] (sRGB); arrays end in a 3 axis.
"""

from __future__ import annotations

import numpy as np

# Viridis (van der Walt and Smith, matplotlib's default map) at 11 even stops, the
# table viridisLite publishes; linear interpolation between them stays within about
# 1/255 of the full 256-entry map's lightness ramp, which is what makes it perceptual.
VIRIDIS_HEX = ("440154", "482475", "414487", "355f8d", "2a788e", "21918c", "22a884",
               "44bf70", "7ad151", "bddf26", "fde725")
# Tableau 10: distinct hues of similar weight, readable on light and dark grounds.
CATEGORICAL_HEX = ("4e79a7", "f28e2b", "e15759", "76b7b2", "59a14f", "edc948", "b07aa1",
                   "ff9da7", "9c755f", "bab0ac")


def hex_colors(codes) -> np.ndarray:
    """(N, 3) floats from hex strings 'rrggbb'."""
    return np.array([[int(c[i:i + 2], 16) for i in (0, 2, 4)] for c in codes]) / 255.0


VIRIDIS = hex_colors(VIRIDIS_HEX)
CATEGORICAL = hex_colors(CATEGORICAL_HEX)
# ColorBrewer's RdBu (Brewer, colorbrewer2.org, 11 classes) from blue to red, its
# near-white middle (f7f7f7) made pure white so "no change" is exactly white; lightness
# falls evenly towards both ends, so neither side looks stronger than the other.
DIVERGING_HEX = ("053061", "2166ac", "4393c3", "92c5de", "d1e5f0", "ffffff", "fddbc7",
                 "f4a582", "d6604d", "b2182b", "67001f")
DIVERGING = hex_colors(DIVERGING_HEX)


def sequential(values, stops: np.ndarray = VIRIDIS) -> np.ndarray:
    """(..., 3) colours of values (...,) in [0, 1] (clipped) on a piecewise-linear map;
    1 is exactly the last stop, 0 the first."""
    scaled = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0) * (len(stops) - 1)
    low = np.minimum(scaled.astype(np.int64), len(stops) - 2)
    fraction = (scaled - low)[..., None]
    return stops[low] * (1 - fraction) + stops[low + 1] * fraction


def diverging(values, stops: np.ndarray = DIVERGING) -> np.ndarray:
    """(..., 3) colours of signed values (...,) in [-1, 1] (clipped): -1 the first stop
    (blue), 0 exactly the middle one (white), 1 the last (red)."""
    return sequential((np.asarray(values, dtype=np.float64) + 1.0) / 2.0, stops)


def categorical(labels, palette: np.ndarray = CATEGORICAL) -> np.ndarray:
    """(..., 3) palette colours of integer labels (...,), cycling through the palette."""
    return palette[np.asarray(labels) % len(palette)]


def distinct_labels(count: int, neighbours: np.ndarray, palette_size: int = len(CATEGORICAL)
                    ) -> np.ndarray:
    """(count,) palette indices such that the pairs in ``neighbours`` (E, 2) differ where
    the palette allows it: greedy colouring, busiest items first. Used so that touching
    regions of a dominant-joint picture never share a colour."""
    adjacency = [set() for _ in range(count)]
    for a, b in np.asarray(neighbours, dtype=np.int64).reshape(-1, 2):
        if a != b:
            adjacency[a].add(b)
            adjacency[b].add(a)
    labels = np.full(count, -1, dtype=np.int64)
    usage = np.zeros(palette_size, dtype=np.int64)
    for item in sorted(range(count), key=lambda i: -len(adjacency[i])):
        taken = {labels[n] for n in adjacency[item] if labels[n] >= 0}
        free = [c for c in range(palette_size) if c not in taken]
        # When the palette runs out, reuse the colour least used by the neighbours.
        choice = min(free, key=lambda c: usage[c]) if free else min(
            range(palette_size), key=lambda c: sum(labels[n] == c for n in adjacency[item]))
        labels[item] = choice
        usage[choice] += 1
    return labels


# ----------------------------------------------------------------------------------------
# Skin data as per-vertex values


def dominant_joints(indices: np.ndarray, weights: np.ndarray, bone_joints: np.ndarray) -> np.ndarray:
    """(V,) the skeleton joint with the largest weight on each vertex, from a skin's
    indices and weights (V, K) into bones whose joints are bone_joints (B,)."""
    strongest = np.argmax(weights, axis=1)
    return bone_joints[np.take_along_axis(indices, strongest[:, None], axis=1)[:, 0]]


def touching_labels(labels: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(E, 2) distinct pairs of vertex labels (V,) that meet along a mesh edge."""
    corners = labels[faces]  # (T, 3)
    pairs = np.concatenate([corners[:, [0, 1]], corners[:, [1, 2]], corners[:, [2, 0]]])
    pairs = np.sort(pairs[pairs[:, 0] != pairs[:, 1]], axis=1)
    return np.unique(pairs, axis=0) if len(pairs) else pairs.reshape(0, 2)


def influence_counts(weights: np.ndarray) -> np.ndarray:
    """(V,) number of non-zero weights per vertex."""
    return np.count_nonzero(weights > 0, axis=1)


# ----------------------------------------------------------------------------------------
# Legends: an RGBA layer drawn once, composited over every frame.


class Overlay:
    """An RGBA picture (H, W, 4) uint8 laid over frames of the same size. Only its
    non-transparent box is blended, so laying it over a frame costs little."""

    def __init__(self, rgba: np.ndarray):
        alpha = rgba[..., 3]
        rows, cols = np.flatnonzero(alpha.any(axis=1)), np.flatnonzero(alpha.any(axis=0))
        if len(rows) == 0:
            self.box = (slice(0, 0), slice(0, 0))
        else:
            self.box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
        region = rgba[self.box].astype(np.float32)
        self.alpha = region[..., 3:] / 255.0
        self.premultiplied = region[..., :3] * self.alpha
        self.size = rgba.shape[1], rgba.shape[0]

    def apply(self, frame: np.ndarray) -> np.ndarray:
        """Blend onto ``frame`` (H, W, 3) uint8 in place; returns it."""
        part = frame[self.box]
        part[...] = np.rint(self.premultiplied + part * (1 - self.alpha)).astype(np.uint8)
        return frame


def _font(size: int):
    """pyrender's bundled Open Sans, found without importing pyrender (which would
    choose an OpenGL platform); Pillow's own font if it is missing."""
    import importlib.util
    from pathlib import Path

    from PIL import ImageFont

    spec = importlib.util.find_spec("pyrender")
    if spec and spec.submodule_search_locations:
        path = Path(spec.submodule_search_locations[0]) / "fonts" / "OpenSans-Semibold.ttf"
        if path.exists():
            return ImageFont.truetype(str(path), size)
    return ImageFont.load_default(size)


def _ink(background) -> tuple[int, int, int]:
    """Text colour that reads on ``background`` (RGB floats)."""
    luminance = np.dot(np.asarray(background[:3], dtype=float), (0.2126, 0.7152, 0.0722))
    return (30, 30, 34) if luminance > 0.5 else (235, 235, 240)


def _panel(draw, box, background, scale):
    fill = tuple(int(round(255 * c)) for c in background[:3]) + (205,)
    draw.rounded_rectangle(box, radius=int(6 * scale), fill=fill)


def colorbar(size: tuple[int, int], title: str, stops: np.ndarray = VIRIDIS,
             labels=("0", "0.5", "1"), background=(1.0, 1.0, 1.0)) -> Overlay:
    """A vertical colour bar at the right edge: ``stops``' map from 0 (bottom) to 1
    (top), ``labels`` evenly spaced beside it, ``title`` above it. size = (W, H)."""
    from PIL import Image, ImageDraw

    width, height = size
    scale = height / 480
    font, title_font = _font(max(9, round(13 * scale))), _font(max(10, round(15 * scale)))
    image = Image.new("RGBA", size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    bar_w, bar_h = max(6, round(14 * scale)), round(0.42 * height)
    pad = round(10 * scale)
    label_w = max(draw.textlength(t, font=font) for t in labels)
    title_w = draw.textlength(title, font=title_font)
    text_h = title_font.size + pad
    x1 = width - 2 * pad
    x0 = x1 - bar_w
    y0 = (height - bar_h) // 2
    panel_w = max(bar_w + label_w + pad, title_w) + 2 * pad
    _panel(draw, (x1 + pad - panel_w, y0 - text_h - pad, x1 + pad, y0 + bar_h + pad),
           background, scale)
    ramp = sequential(np.linspace(1.0, 0.0, bar_h), stops)
    bar = (np.rint(ramp * 255).astype(np.uint8)[:, None, :]).repeat(bar_w, axis=1)
    image.paste(Image.fromarray(bar, "RGB"), (x0, y0))
    ink = _ink(background)
    for i, text in enumerate(labels):
        y = y0 + bar_h - bar_h * i / max(len(labels) - 1, 1)
        draw.text((x0 - pad // 2, y), text, fill=ink, font=font, anchor="rm")
    draw.text((x1, y0 - pad), title, fill=ink, font=title_font, anchor="rd")
    return Overlay(np.asarray(image))


def legend(size: tuple[int, int], title: str, entries, background=(1.0, 1.0, 1.0)) -> Overlay:
    """Colour swatches with labels at the right edge: entries [(label, rgb floats)]."""
    from PIL import Image, ImageDraw

    width, height = size
    scale = height / 480
    font, title_font = _font(max(9, round(13 * scale))), _font(max(10, round(15 * scale)))
    image = Image.new("RGBA", size, (0, 0, 0, 0))
    draw = ImageDraw.Draw(image)
    pad, swatch = round(10 * scale), max(8, round(14 * scale))
    row = swatch + round(6 * scale)
    label_w = max([draw.textlength(label, font=font) for label, _ in entries] + [0])
    title_w = draw.textlength(title, font=title_font)
    panel_w = max(swatch + pad + label_w, title_w) + 2 * pad
    panel_h = title_font.size + pad + row * len(entries) + pad
    x1, y0 = width - pad, (height - panel_h) // 2
    x0 = x1 - panel_w
    _panel(draw, (x0, y0, x1, y0 + panel_h), background, scale)
    ink = _ink(background)
    draw.text((x0 + pad, y0 + pad // 2), title, fill=ink, font=title_font, anchor="lt")
    y = y0 + pad + title_font.size + pad // 2
    for label, rgb in entries:
        fill = tuple(int(round(255 * c)) for c in rgb[:3])
        draw.rectangle((x0 + pad, y, x0 + pad + swatch, y + swatch), fill=fill)
        draw.text((x0 + 2 * pad + swatch, y + swatch / 2), label, fill=ink, font=font, anchor="lm")
        y += row
    return Overlay(np.asarray(image))


def caption(size: tuple[int, int], texts, background=(1.0, 1.0, 1.0)) -> np.ndarray:
    """(H, W, 3) uint8: the first of ``texts`` that fits centred on the background,
    size = (W, H) (a panel's title band; later texts are shorter fallbacks)."""
    from PIL import Image, ImageDraw

    width, height = size
    fill = tuple(int(round(255 * c)) for c in background[:3])
    image = Image.new("RGB", size, fill)
    draw = ImageDraw.Draw(image)
    font = _font(max(8, round(0.62 * height)))
    fitting = [t for t in texts if draw.textlength(t, font=font) <= 0.94 * width]
    draw.text((width / 2, height / 2), (fitting or list(texts)[-1:])[0], fill=_ink(background),
              font=font, anchor="mm")
    return np.asarray(image)
