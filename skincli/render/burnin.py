"""Burn-in: a band of text drawn into each frame, as a playblast's heads-up display,
so a shared video or picture still says what it shows.

    burnin = Burnin(rig="cat", clip="walk", method="lbs", rate=24.0)
    burnin.apply(image, frame=12, time=0.5, width=plan.render_size[0])

The band lies along the bottom of the rendered part of the frame (``width`` columns
from the left: a colour bar at the right keeps its strip) and holds, on one line, the
rig, clip, skinning method (and influence limit) and rate at the left and the frame's
number and clip time at the right; ``label`` (``--hud-text``) adds a line above with
{rig} {clip} {frame} {time} {method} filled in. The band depends on nothing but these
values and the frame's number and time, so every worker draws the same pixels for the
same frame. Text is Pillow's, in the font the legends use (``colormap._font``).
"""

from __future__ import annotations

import functools
import string
from dataclasses import dataclass

import numpy as np

# The fields --hud-text may name.
FIELDS = ("rig", "clip", "frame", "time", "method")
# A dark translucent band with light text reads over any background and any mesh.
BAND_RGBA = (16, 18, 22, 168)
INK_RGBA = (242, 243, 245, 255)
# Height of one line of the band, as a share of the frame's height (at least MIN_LINE px).
LINE_SHARE = 0.05
MIN_LINE = 13
SEPARATOR = "  \u00b7  "


def check_label(text: str) -> None:
    """Raise ValueError (one line) when ``text`` names a field other than FIELDS, or
    formats one in a way it cannot take (``{frame:.2f}`` works, ``{rig:d}`` does not)."""
    try:
        parts = list(string.Formatter().parse(text))
    except ValueError as error:
        raise ValueError(f"{text!r}: {error} (write {{{{ and }}}} for braces)") from None
    for _, name, _, _ in parts:
        if name is not None and name not in FIELDS:
            fields = " ".join("{" + f + "}" for f in FIELDS)
            raise ValueError(f"unknown field {{{name}}}: use {fields}")
    try:
        text.format(**_sample_values())
    except (ValueError, TypeError) as error:
        raise ValueError(f"{text!r}: {error}") from None


def _sample_values() -> dict:
    return {"rig": "rig", "clip": "clip", "frame": 0, "time": 0.0, "method": "lbs"}


@dataclass(frozen=True)
class Burnin:
    """What a render's band says: rig and clip names, the skinning method as the
    command line spells it (``method``, the label's {method}) and as the band shows it
    (``method_label``; None where nothing is skinned), the output rate, the influence
    limit; ``standard``: the standard line (``--hud``); ``label``: the free line
    (``--hud-text``), or None."""

    rig: str
    clip: str
    method: str
    rate: float
    method_label: str | None = None
    max_influences: int | None = None
    standard: bool = True
    label: str | None = None

    def lines(self, frame: int, time: float) -> list[tuple[list[str], str]]:
        """The band's lines, top first: (left items, right text) each."""
        lines = []
        if self.label is not None:
            values = {"rig": self.rig, "clip": self.clip, "frame": int(frame),
                      "time": float(time), "method": self.method}
            lines.append(([self.label.format(**values)], ""))
        if self.standard:
            left = [self.rig, self.clip] + [self.method_label] * (self.method_label is not None)
            if self.max_influences is not None:
                left.append(f"max {self.max_influences} influences")
            left.append(f"{self.rate:.4g} fps")
            lines.append((left, f"frame {int(frame)}   {float(time):.2f} s"))
        return lines

    def band_height(self, height: int) -> int:
        """Rows of the band in a frame ``height`` rows high."""
        return len(self.lines(0, 0.0)) * line_height(height)

    def band(self, width: int, height: int, frame: int, time: float) -> np.ndarray:
        """(band_height, width, 4) uint8 RGBA: the band of ``frame`` at clip ``time``
        for a frame ``height`` rows high."""
        from PIL import Image, ImageDraw

        line = line_height(height)
        lines = self.lines(frame, time)
        image = Image.new("RGBA", (width, line * len(lines)), BAND_RGBA)
        draw = ImageDraw.Draw(image)
        pad = max(3, round(0.4 * line))
        for row, (left, right) in enumerate(lines):
            font, left_text, right_text = _fitted(draw, left, right, width - 2 * pad, line)
            middle = row * line + line / 2
            draw.text((pad, middle), left_text, fill=INK_RGBA, font=font, anchor="lm")
            if right_text:
                draw.text((width - pad, middle), right_text, fill=INK_RGBA, font=font, anchor="rm")
        return np.asarray(image)

    def apply(self, image: np.ndarray, frame: int, time: float, width: int | None = None) -> np.ndarray:
        """Blend the band of ``frame`` into the bottom rows of ``image`` (H, W, 3) uint8,
        its first ``width`` columns (default all), in place; returns the image."""
        height = image.shape[0]
        width = image.shape[1] if width is None else min(int(width), image.shape[1])
        band = self.band(width, height, frame, time)
        rows = min(len(band), height)
        part = image[height - rows:, :width]
        rgba = band[len(band) - rows:].astype(np.float32)
        alpha = rgba[..., 3:] / 255.0
        part[...] = np.rint(rgba[..., :3] * alpha + part * (1 - alpha)).astype(np.uint8)
        return image


def line_height(height: int) -> int:
    return max(MIN_LINE, round(LINE_SHARE * height))


@functools.lru_cache(maxsize=16)
def _font_of(size: int):
    from ..colormap import _font

    return _font(size)


def _fitted(draw, left: list[str], right: str, room: float, line: int):
    """(font, left text, right text) that fit ``room`` pixels: the font shrinks to 8 px
    at the least, then the left items go from the last (the frame and time stay)."""
    gap = line
    for size in range(max(8, round(0.66 * line)), 7, -1):
        font = _font_of(size)
        if _width(draw, SEPARATOR.join(left), font) + gap + _width(draw, right, font) <= room:
            return font, SEPARATOR.join(left), right
    font = _font_of(8)
    kept = list(left)
    while kept and _width(draw, SEPARATOR.join(kept), font) + gap + _width(draw, right, font) > room:
        kept.pop()
    return font, SEPARATOR.join(kept), right


def _width(draw, text: str, font) -> float:
    return draw.textlength(text, font=font) if text else 0.0
