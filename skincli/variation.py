"""Variation for data sets (``--seed N``): the camera's azimuth, elevation and distance,
the background colour and the key light's direction drawn at random within ranges, the
same for the same seed on every machine.

    jitter = Jitter(azimuth=180, elevation=20)        # the ranges (``parse_jitter``)
    look, drawn = jitter.applied(look, seed=7)         # a Look to render, and what was drawn

The draws come from numpy's PCG64 generator seeded with the seed alone, in a fixed
order (azimuth, elevation, distance, background, light), so adding a range later never
changes the values drawn before it. Every value drawn goes into the annotations
(``Drawn.arrays``), so a data set records how each picture was made.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace

import numpy as np

from .render.look import KEY_LIGHT, Look

# The order values are drawn in: never reorder (the same seed must give the same data set).
DRAW_ORDER = ("azimuth", "elevation", "distance", "background", "light")


@dataclass(frozen=True)
class Jitter:
    """The ranges: azimuth ± degrees about the view's; elevation ± degrees (kept within
    ±85); distance: up to this share farther than the fitted distance (never nearer,
    so nothing leaves the picture); background: each sRGB channel drawn in [low, high];
    light: the key light turned by up to this many degrees about a random axis."""

    azimuth: float = 180.0
    elevation: float = 20.0
    distance: float = 0.3
    background: tuple[float, float] = (0.15, 0.95)
    light: float = 30.0

    def applied(self, look: Look, seed: int) -> tuple[Look, "Drawn"]:
        """``look`` with values drawn for ``seed``, and those values."""
        rng = np.random.default_rng(seed)
        view = look.view()
        azimuth = view.azimuth + rng.uniform(-1, 1) * self.azimuth
        elevation = float(np.clip(view.elevation + rng.uniform(-1, 1) * self.elevation, -85.0, 85.0))
        farther = 1.0 + rng.uniform(0, 1) * self.distance
        low, high = self.background
        background = tuple(float(c) for c in rng.uniform(low, high, 3))
        light = turned(np.asarray(look.light, dtype=np.float64), rng, self.light)
        drawn = Drawn(seed, float(azimuth % 360.0), elevation, farther, background, tuple(light))
        return replace(look, azimuth=drawn.azimuth, elevation=elevation, distance_scale=farther,
                       background=background, light=drawn.light), drawn

    def describe(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


@dataclass(frozen=True)
class Drawn:
    """The values one seed drew: degrees, the distance factor, sRGB floats, and the
    direction towards the key light in pyrender's camera space (x right, y up, z
    towards the viewer)."""

    seed: int
    azimuth: float
    elevation: float
    distance_scale: float
    background: tuple[float, float, float]
    light: tuple[float, float, float]

    def arrays(self) -> dict:
        """The values as arrays for each frame's annotations."""
        return {"seed": np.int64(self.seed), "azimuth": np.float64(self.azimuth),
                "elevation": np.float64(self.elevation),
                "distance_scale": np.float64(self.distance_scale),
                "background": np.array(self.background), "light": np.array(self.light)}

    def describe(self) -> dict:
        return {f.name: getattr(self, f.name) for f in fields(self)}


def turned(direction: np.ndarray, rng: np.random.Generator, degrees: float) -> np.ndarray:
    """``direction`` (3,) made unit and rotated by an angle drawn in [0, degrees] about an
    axis drawn uniformly perpendicular to it (Rodrigues' formula; the axis is
    perpendicular, so the angle is exactly how far the light moves)."""
    direction = direction / np.linalg.norm(direction)
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(direction, helper)
    first /= np.linalg.norm(first)
    second = np.cross(direction, first)
    spin = rng.uniform(0.0, 2 * np.pi)
    axis = np.cos(spin) * first + np.sin(spin) * second
    angle = np.radians(rng.uniform(0.0, 1.0) * degrees)
    return direction * np.cos(angle) + np.cross(axis, direction) * np.sin(angle)


def parse_jitter(text: str) -> Jitter:
    """'azimuth=90,elevation=10,distance=0.2,background=0.3:0.9,light=15' -> Jitter; names
    left out keep their defaults, 0 switches one off."""
    values = {}
    names = [f.name for f in fields(Jitter)]
    for item in filter(None, (part.strip() for part in str(text).split(","))):
        name, _, value = item.partition("=")
        name = name.strip().lower()
        if name not in names or not value:
            raise ValueError(f"{item!r}: expected NAME=VALUE with NAME one of {', '.join(names)}")
        try:
            if name == "background":
                low, _, high = value.partition(":")
                values[name] = (float(low), float(high or low))
            else:
                values[name] = float(value)
        except ValueError:
            raise ValueError(f"{item!r}: {value!r} is not a number"
                             + (" or LOW:HIGH" if name == "background" else "")) from None
    jitter = Jitter(**values)
    check_jitter(jitter)
    return jitter


def check_jitter(jitter: Jitter) -> None:
    for name in ("azimuth", "elevation", "distance", "light"):
        if not getattr(jitter, name) >= 0:
            raise ValueError(f"{name} must be 0 or more")
    low, high = jitter.background
    if not 0.0 <= low <= high <= 1.0:
        raise ValueError("background needs 0 <= LOW <= HIGH <= 1")


__all__ = ["DRAW_ORDER", "KEY_LIGHT", "Drawn", "Jitter", "parse_jitter", "turned"]
