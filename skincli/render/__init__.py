"""Offscreen rendering of a rig's frames with pyrender: one GL context and one scene per
run; per frame only the deformed vertex data is rewritten.

    plan = plan_render(poser, times, look, style)   # camera, floor, for the whole clip
    for image in render_frames(poser, plan):        # (H, W, 3) uint8, one frame at a time
        writer.write(image)

The modules, from the bottom up (each opens with its contract):

- ``look``: ``Look`` and ``Style``, what pictures look like, as plain data;
- ``backend``: OSMesa or EGL, and pyrender imported bound to it;
- ``camera``: cameras fitted to a whole clip; ``fxaa``: antialiasing of a finished picture;
- ``geometry``: bones, joint spheres and surface samples, pure numpy;
- ``shadow``: the floor and its soft shadow, pure numpy;
- ``pyrender_ext``: pyrender's renderer, offscreen context and scene, subclassed;
- ``gl``: ``Renderer``, the GL context and scene skincli draws with;
- ``plan``: ``plan_render``, the camera fitted to the whole clip;
- ``labels``: what each pixel shows (depth, part, normal) from the pass that labels
  pixels with faces, pure numpy;
- ``draw``: ``renderer_for`` and ``render_frames`` (``render_annotated``), the frame loop.

Importing the package imports no OpenGL: pyrender is loaded when a ``Renderer`` is
made (``backend.import_pyrender``), so ``skincli inspect`` works without a GL library.
"""

from .backend import choose_backend, gpu_present, import_pyrender
from .draw import facing_shaded, render_annotated, render_frames, renderer_for
from .gl import BONE_COLOR, SKIN_COLOR, Renderer, srgb_to_linear
from .look import ANTIALIAS, BACKGROUND, Look, Style
from .plan import RenderPlan, framing_points, plan_render

__all__ = [
    "ANTIALIAS", "BACKGROUND", "BONE_COLOR", "SKIN_COLOR", "Look", "RenderPlan", "Renderer", "Style",
    "choose_backend", "facing_shaded", "framing_points", "gpu_present", "import_pyrender",
    "plan_render", "render_annotated", "render_frames", "renderer_for", "srgb_to_linear",
]
