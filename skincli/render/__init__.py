"""Offscreen rendering of a rig's frames with pyrender: one GL context and one scene per
run; per frame only the deformed vertex data is rewritten.

    plan = plan_render(rig, times, options)       # camera, floor, sizes for the whole clip
    for image in render_frames(rig, plan):        # (H, W, 3) uint8, one frame at a time
        writer.write(image)

The modules, from the bottom up (each opens with its contract):

- ``backend``: OSMesa or EGL, and pyrender imported bound to it;
- ``camera``: cameras fitted to a whole clip; ``fxaa``: antialiasing of a finished picture;
- ``geometry``: bones, joint spheres and surface samples, pure numpy;
- ``shadow``: the floor and its soft shadow, pure numpy;
- ``pyrender_ext``: pyrender's renderer, offscreen context and scene, subclassed;
- ``gl``: ``Renderer``, the GL context and scene skincli draws with;
- ``frames``: ``RenderOptions``, ``plan_render`` and ``render_frames``.

Importing the package imports no OpenGL: pyrender is loaded when a ``Renderer`` is
made (``backend.import_pyrender``), so ``skincli inspect`` works without a GL library.
The names below are those the rest of skincli, the tests and the benchmarks import from
``skincli.render``; callers look them up here at call time, so a test may replace one here
(``render_frames``). Anything else is imported from its module.
"""

from .backend import choose_backend, gpu_present, import_pyrender
from .frames import (ANTIALIAS, RenderOptions, RenderPlan, clip_points, dominant_colors, facing_shaded,
                     frame_geometry, plan_render, render_frames, renderer_for)
from .geometry import RING_AT, bone_geometry, is_closed_outward, skeleton_bones, surface_samples
from .gl import BONE_COLOR, SKIN_COLOR, Renderer, _add_lights, srgb_to_linear
from .shadow import ShadowGrid, shadow_field

__all__ = [
    "ANTIALIAS", "BONE_COLOR", "RING_AT", "SKIN_COLOR", "RenderOptions", "RenderPlan", "Renderer",
    "ShadowGrid", "_add_lights", "bone_geometry", "choose_backend", "clip_points", "dominant_colors",
    "facing_shaded", "frame_geometry", "gpu_present", "import_pyrender", "is_closed_outward",
    "plan_render", "render_frames", "renderer_for", "shadow_field", "skeleton_bones", "srgb_to_linear",
    "surface_samples",
]
