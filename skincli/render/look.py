"""How pictures look, as plain data: ``Look`` (size, camera, background, floor, OpenGL
backend, antialiasing) and ``Style`` (what is drawn beyond the posed mesh: colours,
lighting, the skeleton, legends). A render request carries a Look; the pipeline builds
the Style of each view (``skincli.views``)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

BACKGROUND = (0.925, 0.93, 0.94)
BONE_COLOR = (0.22, 0.56, 1.0)
# Where the key light comes from, in camera space (x right, y up, z towards the viewer).
KEY_LIGHT = (-0.5, 0.75, 0.45)
VIEWS = ("three-quarter", "front", "side", "top")
FLOORS = ("shadow", "grid", "none")
BACKENDS = ("auto", "osmesa", "egl")
# fxaa: a filter over each read-back picture that blends across edges (fxaa.py); msaa: 4x
# multisampling, the most exact and in software GL about twice as slow; off: aliased edges.
ANTIALIAS = ("fxaa", "msaa", "off")


@dataclass(frozen=True)
class Look:
    """size (W, H) pixels; the camera: a named view (``camera.VIEWS``), optional azimuth
    and elevation in degrees and distance in the rig's units (None: fitted), a turntable
    (orbit); background sRGB floats; floor shadow, grid or none; backend auto, osmesa or
    egl; antialias fxaa, msaa or off. distance_scale: the fitted distance times this
    (``--seed``'s variation); light: the direction towards the key light in camera space
    (the fill and rim lights keep theirs). follow: the camera follows the character's root
    across the floor at a distance fitted to the character alone (``render.follow``);
    hud: a burn-in band naming rig, clip, frame, time, rate and method; hud_text: a free
    label in that band with {rig} {clip} {frame} {time} {method} fields
    (``render.burnin``)."""

    size: tuple[int, int] = (640, 480)
    camera: str = "three-quarter"
    azimuth: float | None = None
    elevation: float | None = None
    distance: float | None = None
    orbit: bool = False
    background: tuple[float, float, float] = BACKGROUND
    floor: str = "shadow"
    backend: str = "auto"
    antialias: str = "fxaa"
    distance_scale: float = 1.0
    light: tuple[float, float, float] = KEY_LIGHT
    follow: bool = False
    hud: bool = False
    hud_text: str | None = None

    def view(self):
        from .camera import View

        return View.named(self.camera, self.azimuth, self.elevation, self.distance, self.orbit,
                          self.distance_scale)


@dataclass(frozen=True, eq=False)
class Style:
    """What a picture shows beyond the posed mesh. skeleton: bones drawn over the mesh
    (always, without a mesh). vertex_colors: None (the materials), (V, 3|4) floats in
    [0, 1], or a picklable callable of (positions (C, V, 3), normals (C, V, 3)) returning
    (C, V, 3|4) for colours that change per frame. lit False draws colours exactly;
    facing_shade then darkens surfaces turned away from the camera (0: none).
    overlays: legends (colormap.Overlay) laid over every frame, reserve_right the
    pixels kept free for them at the right. burnin: the text band drawn into each frame
    with its number and time (``burnin.Burnin``), or None."""

    skeleton: bool = False
    vertex_colors: np.ndarray | Callable | None = None
    lit: bool = True
    facing_shade: float = 0.0
    overlays: tuple = ()
    reserve_right: int = 0
    bone_color: tuple[float, float, float] = BONE_COLOR
    burnin: object = None
