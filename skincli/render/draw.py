"""Drawing a plan's frames: posed geometry in, pictures out.

    plan = plan_render(poser, times, look, style)       # camera, floor, the whole clip
    for image in render_frames(poser, plan):            # (H, W, 3) uint8, one at a time
        writer.write(image)

``renderer_for`` sets up a ``gl.Renderer`` (one GL context: the mesh, the skeleton,
the floor, the lens) for a plan; ``render_frames`` feeds it the plan's frames (the
geometry kept from the fit, or posed again chunk by chunk), with each view's colours,
legends, burn-in band and the facing shade of unlit views, and slides the floor under a
camera that follows.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from ..frames import Poser
from ..products import dot, norm
from .fxaa import prefer_compiled
from .geometry import skeleton_bones
from .gl import Renderer
from .plan import RenderPlan
from .shadow import shadow_slant


def render_frames(poser: Poser, plan: RenderPlan, renderer: Renderer | None = None) -> Iterator[np.ndarray]:
    """The frames of ``plan``, (H, W, 3) uint8 each, rendered one at a time. A
    ``renderer`` built by ``renderer_for`` may be passed to reuse its context."""
    for image, _ in _drawn(poser, plan, renderer, None):
        yield image


def render_annotated(poser: Poser, plan: RenderPlan, annotator,
                     renderer: Renderer | None = None) -> Iterator[tuple]:
    """(picture, annotations.Record) per frame of ``plan``: what ``render_frames`` gives,
    with what each picture shows (``annotations.Annotator``) from a flat pass that
    labels pixels with the mesh's faces. A passed ``renderer`` needs ``faces=True``."""
    yield from _drawn(poser, plan, renderer, annotator)


def _drawn(poser: Poser, plan: RenderPlan, renderer: Renderer | None, annotator):
    style = plan.style
    own = renderer is None
    renderer = renderer or renderer_for(poser, plan, faces=annotator is not None)
    if plan.look.antialias == "fxaa" and len(plan) >= COMPILED_FXAA_FROM:
        prefer_compiled()
    canvas = None
    if plan.render_size != plan.look.size:
        width, height = plan.look.size
        canvas = np.empty((height, width, 3), np.uint8)
        canvas[...] = np.rint(np.asarray(plan.look.background[:3]) * 255)
    try:
        chunks = plan.frames if plan.frames is not None else poser.chunks(plan.times)
        for frames in chunks:
            colors = frame_colors(style, frames)
            for i in range(len(frames)):
                camera = plan.shot.poses[frames.start + i]
                renderer.set_camera(camera)
                positions = None if frames.positions is None else frames.positions[i]
                normals = None if frames.normals is None else frames.normals[i]
                if plan.follow is not None:
                    renderer.move_floor(plan.follow[frames.start + i])
                shown = None if colors is None else colors[i]
                if shown is not None and style.facing_shade and not style.lit:
                    shown = facing_shaded(shown, positions, normals, camera[:3, 3], style.facing_shade)
                image = renderer.draw(positions, normals, shown, frames.joints[i])
                if canvas is not None:
                    image = widen(image, canvas)
                for overlay in style.overlays:
                    overlay.apply(image)
                if style.burnin is not None:
                    style.burnin.apply(image, plan.first + frames.start + i, frames.times[i],
                                       plan.render_size[0])
                record = None
                if annotator is not None:
                    face_ids = None if positions is None else renderer.draw_faces()
                    record = annotator.frame(plan.first + frames.start + i, frames.times[i], camera,
                                             positions, normals, frames.joints[i], face_ids)
                yield image, record
    finally:
        if own:
            renderer.close()


# Frames from which compiling FXAA (~0.4 s to load numba) repays itself.
COMPILED_FXAA_FROM = 60


def frame_colors(style, frames):
    """(C, V, 3|4) colours of a chunk, or None when the mesh keeps its materials."""
    colors = style.vertex_colors
    if colors is None or frames.positions is None:
        return None
    if callable(colors):
        return colors(frames.positions, frames.normals)
    colors = np.asarray(colors, dtype=np.float64)
    return np.broadcast_to(colors, (len(frames),) + colors.shape)


def widen(image: np.ndarray, canvas: np.ndarray, blend: int = 32) -> np.ndarray:
    """``image`` (H, w, 3) on the left of a copy of ``canvas`` (H, W, 3), its last
    ``blend`` columns faded into the canvas so a shadow running off the rendered part
    does not end in a hard edge."""
    result = canvas.copy()
    width = image.shape[1]
    result[:, :width] = image
    blend = min(blend, width)
    ramp = np.linspace(1.0, 0.0, blend)[None, :, None]
    edge = slice(width - blend, width)
    result[:, edge] = np.rint(image[:, edge] * ramp + canvas[:, edge] * (1 - ramp))
    return result


def facing_shaded(colors: np.ndarray, positions: np.ndarray, normals: np.ndarray,
                  eye: np.ndarray, amount: float) -> np.ndarray:
    """Colours (V, 3|4) darkened where the surface turns away from the eye (3,):
    factor 1 - amount * (1 - n·v)^2, so surfaces facing the camera keep their exact
    colour and the silhouette darkens by ``amount``; the shape reads without lights."""
    towards = eye - positions
    towards /= np.maximum(norm(towards), 1e-12)[:, None]
    facing = np.clip(np.abs(dot(normals, towards)), 0.0, 1.0)
    factor = 1.0 - amount * (1.0 - facing) ** 2
    shaded = np.array(colors, dtype=np.float64)
    shaded[:, :3] *= factor[:, None]
    return shaded


def renderer_for(poser: Poser, plan: RenderPlan, faces: bool = False) -> Renderer:
    """A Renderer set up for ``plan``: the mesh (unless only joints are drawn), the
    skeleton, the floor, the lens; faces: the pass that labels pixels with the mesh's
    faces (``Renderer.draw_faces``, for annotations)."""
    rig, look, style = poser.rig, plan.look, plan.style
    renderer = Renderer(plan.render_size, look.backend, look.background, style.lit,
                        antialias=look.antialias, key_light=look.light)
    if poser.draws_mesh:
        renderer.set_mesh(rig.mesh, colored=style.vertex_colors is not None)
        if faces:
            renderer.set_face_labels()
    if style.skeleton or not poser.draws_mesh:
        rest = rig.rest_pose().translations
        deforming = None
        if rig.skin is not None:
            deforming = np.zeros(rig.skeleton.joint_count, dtype=bool)
            deforming[rig.skin.joints[rig.skin.indices[rig.skin.weights > 0]]] = True
        pairs, widths, spheres = skeleton_bones(rig.skeleton.parents, rest, plan.scale, deforming)
        renderer.set_skeleton(pairs, widths, spheres, 0.0075 * plan.scale, overlay=poser.draws_mesh,
                              color=style.bone_color)
    if look.floor != "none":
        renderer.set_floor(plan.bounds, plan.scale, look.floor,
                           shadow_slant(plan.shot.poses[0], look.light))
    renderer.set_lens(plan.shot)
    return renderer
