"""Rendering a rig's frames: a plan fixed for the whole clip, then the frame loop.

    plan = plan_render(rig, times, options)       # camera, floor, sizes for the whole clip
    for image in render_frames(rig, plan):        # (H, W, 3) uint8, one frame at a time
        writer.write(image)

``render_frames`` feeds a ``Renderer`` (gl.py: one context, per frame only the deformed
vertex data rewritten) sampled, skinned frames in chunks (``frame_geometry``), so memory
does not grow with the clip. A ``RenderPlan`` covers the whole clip and
``plan.part(frames)`` a slice of it with the same camera, so frames can be rendered by
several workers or panels and come out the same bytes.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Iterator

import numpy as np

from ..errors import SkincliError
from .camera import Shot, View, extreme_points, frame_points, view_directions
from .geometry import skeleton_bones
from .gl import BACKGROUND, BONE_COLOR, KEY_LIGHT, Renderer
from .shadow import shadow_slant

MODES = ("skin", "bind", "skeleton", "weights")
FLOORS = ("shadow", "grid", "none")
# fxaa: a filter over each read-back picture that blends across edges (fxaa.py); msaa: 4x
# multisampling, the most exact and in software GL about twice as slow; off: aliased edges.
ANTIALIAS = ("fxaa", "msaa", "off")


@dataclass
class RenderOptions:
    """What to render and how. vertex_colors: None, (V, 3|4) floats in [0, 1], or a
    function of (positions (F, V, 3), normals (F, V, 3)) returning (F, V, 3|4), for
    colours that change per frame. lit=False draws colours exactly (no shading).
    overlays: legends (colormap.Overlay) laid over every frame, and reserve_right the
    pixels kept free for them at the right (the rig is framed in the rest).
    facing_shade: for unlit colours, how much surfaces turned away from the camera
    darken (0: none; colours stay exact where the surface faces the camera).
    antialias: one of ANTIALIAS. chunk: frames posed and skinned per batch."""

    size: tuple[int, int] = (640, 480)
    mode: str = "skin"
    skeleton: bool = False
    view: View = field(default_factory=View)
    background: tuple[float, float, float] = BACKGROUND
    floor: str = "shadow"
    backend: str = "auto"
    skinning: str = "lbs"
    max_influences: int | None = None
    animation: int | str = 0
    interpolation: str | None = None
    loop: bool = False
    vertex_colors: np.ndarray | Callable | None = None
    lit: bool = True
    overlays: list = field(default_factory=list)
    reserve_right: int = 0
    facing_shade: float = 0.0
    bone_color: tuple[float, float, float] = BONE_COLOR
    antialias: str = "fxaa"
    chunk: int = 32

    def __post_init__(self):
        if self.mode not in MODES:
            raise SkincliError(f"unknown mode {self.mode!r}; choose from {', '.join(MODES)}")
        if self.floor not in FLOORS:
            raise SkincliError(f"unknown floor {self.floor!r}; choose from {', '.join(FLOORS)}")
        if self.antialias not in ANTIALIAS:
            raise SkincliError(f"unknown antialias {self.antialias!r}; choose from "
                               f"{', '.join(ANTIALIAS)}")

    @property
    def render_size(self) -> tuple[int, int]:
        """(W, H) of the rendered part of each frame: the size less the legend's strip."""
        width, height = self.size
        return max(width - self.reserve_right, 16), height


@dataclass
class RenderPlan:
    """Everything fixed for a whole clip: times (F,) seconds, the cameras, the bounds
    (2, 3) of everything drawn over the clip (the floor lies at their lowest y), the
    rig's size (their diagonal) and the options."""

    times: np.ndarray
    shot: Shot
    bounds: np.ndarray
    scale: float
    options: RenderOptions

    def part(self, frames: slice) -> "RenderPlan":
        """The same plan for a slice of the frames (a worker's share)."""
        return replace(self, times=self.times[frames], shot=self.shot.part(frames))

    def __len__(self) -> int:
        return len(self.times)


def uses_mesh(rig, options: RenderOptions) -> bool:
    if options.mode == "skeleton":
        return False
    if rig.mesh is None:
        raise SkincliError("has no mesh to render; use --mode skeleton", rig.source, code="NO_MESH")
    return True


def plan_render(rig, times, options: RenderOptions, points: np.ndarray | None = None) -> RenderPlan:
    """Fit the camera to every requested frame. ``points`` (N, 3): what the camera
    must keep in view, by default ``clip_points`` of this rig and options; pass the
    points of several renders (e.g. one per skinning method) to give them one camera."""
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    width, height = options.render_size
    if points is None:
        points = clip_points(rig, times, options)
    # The points include each frame's extremes along the six axes: these are the bounds.
    low, high = points.min(axis=0), points.max(axis=0)
    scale = float(np.linalg.norm(high - low)) or 1.0
    if not uses_mesh(rig, options):
        # Joints are points; their spheres and bones reach a little farther.
        points = np.concatenate([points + d * 0.03 * scale for d in np.concatenate([np.eye(3), -np.eye(3)])])
    shot = frame_points(points, options.view, len(times), width / height)
    return RenderPlan(times, shot, np.array([low, high]), scale, options)


def clip_points(rig, times, options: RenderOptions) -> np.ndarray:
    """(N, 3) the extreme vertices (joints, in skeleton mode) of every frame along the
    directions the camera fit needs: the clip is posed and skinned once, in chunks."""
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    width, height = options.render_size
    directions = view_directions(options.view, width / height)
    points = [extreme_points(positions if positions is not None else joints, directions)
              for positions, _, joints in frame_geometry(rig, times, options, with_normals=False)]
    return np.concatenate(points)


def frame_geometry(rig, times: np.ndarray, options: RenderOptions, with_normals: bool = True
                   ) -> Iterator[tuple]:
    """Chunks of posed geometry: (positions (C, V, 3) or None, normals (C, V, 3) or None,
    joint positions (C, J, 3)) for ``options.chunk`` times at a time. Bind mode poses
    the rest mesh and the bind skeleton for every time."""
    from ..skinning import deform

    mesh = uses_mesh(rig, options)
    for start in range(0, len(times), options.chunk):
        chunk = times[start:start + options.chunk]
        if options.mode == "bind":
            pose = rig.rest_pose()
            joints = np.broadcast_to(pose.translations, (len(chunk),) + pose.translations.shape)
            positions = normals = None
            if mesh:
                positions = np.broadcast_to(rig.mesh.vertices, (len(chunk),) + rig.mesh.vertices.shape)
                normals = np.broadcast_to(rig.mesh.normals, positions.shape)
            yield positions, normals, joints
            continue
        pose = rig.sample(chunk, options.animation, options.interpolation, options.loop)
        positions = normals = None
        if mesh:
            if rig.skin is None:
                raise SkincliError("has no skin: use --mode bind", rig.source, code="NO_SKIN")
            positions, normals = deform(rig.mesh, rig.skin, pose, options.skinning,
                                        options.max_influences, with_normals=with_normals)
        yield positions, normals, pose.translations


def dominant_colors(rig, max_influences: int | None = None) -> np.ndarray:
    """(V, 3) each vertex in the palette colour of its strongest joint; joints whose
    regions touch get different colours."""
    from ..colormap import categorical, distinct_labels, dominant_joints, touching_labels
    from ..skinning import limit_influences

    skin = _require_skin(rig)
    indices, weights = limit_influences(skin.indices, skin.weights, max_influences)
    joints = dominant_joints(indices, weights, skin.joints)
    labels = distinct_labels(rig.skeleton.joint_count, touching_labels(joints, rig.mesh.faces))
    return categorical(labels[joints])


def _require_skin(rig):
    if rig.mesh is None or rig.skin is None:
        raise SkincliError("has no skinned mesh", rig.source, code="NO_MESH")
    return rig.skin


def frame_colors(options: RenderOptions, positions, normals, count: int):
    """(C, V, 3|4) colours of a chunk, or None when the mesh keeps its materials."""
    colors = options.vertex_colors
    if colors is None:
        return None
    if callable(colors):
        return colors(positions, normals)
    colors = np.asarray(colors, dtype=np.float64)
    return np.broadcast_to(colors, (count,) + colors.shape)


def render_frames(rig, plan: RenderPlan, renderer: Renderer | None = None) -> Iterator[np.ndarray]:
    """The frames of ``plan``, (H, W, 3) uint8 each, rendered one at a time. A
    ``renderer`` built by ``renderer_for`` may be passed to reuse its context."""
    options = plan.options
    own = renderer is None
    renderer = renderer or renderer_for(rig, plan)
    canvas = None
    if options.render_size != options.size:
        width, height = options.size
        canvas = np.empty((height, width, 3), np.uint8)
        canvas[...] = np.rint(np.asarray(options.background[:3]) * 255)
    try:
        index = 0
        for positions, normals, joints in frame_geometry(rig, plan.times, options):
            colors = None if positions is None else frame_colors(options, positions, normals, len(joints))
            for i in range(len(joints)):
                pose = plan.shot.poses[index]
                renderer.set_camera(pose)
                shown = colors[i] if colors is not None else None
                if shown is not None and options.facing_shade and not options.lit:
                    shown = facing_shaded(shown, positions[i], normals[i], pose[:3, 3],
                                          options.facing_shade)
                image = renderer.draw(
                    None if positions is None else positions[i],
                    None if normals is None else normals[i], shown, joints[i])
                if canvas is not None:
                    image = widen(image, canvas)
                for overlay in options.overlays:
                    overlay.apply(image)
                index += 1
                yield image
    finally:
        if own:
            renderer.close()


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
    towards /= np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-12)
    facing = np.clip(np.abs(np.sum(normals * towards, axis=1)), 0.0, 1.0)
    factor = 1.0 - amount * (1.0 - facing) ** 2
    shaded = np.array(colors, dtype=np.float64)
    shaded[:, :3] *= factor[:, None]
    return shaded


def renderer_for(rig, plan: RenderPlan) -> Renderer:
    """A Renderer set up for ``plan``: mesh (unless skeleton mode), skeleton, floor."""
    options = plan.options
    renderer = Renderer(options.render_size, options.backend, options.background, options.lit,
                        antialias=options.antialias)
    show_mesh = uses_mesh(rig, options)
    if show_mesh:
        renderer.set_mesh(rig.mesh, colored=options.vertex_colors is not None)
    if options.skeleton or options.mode == "skeleton":
        rest = rig.rest_pose().translations
        deforming = None
        if rig.skin is not None:
            deforming = np.zeros(rig.skeleton.joint_count, dtype=bool)
            deforming[rig.skin.joints[rig.skin.indices[rig.skin.weights > 0]]] = True
        pairs, widths, spheres = skeleton_bones(rig.skeleton.parents, rest, plan.scale, deforming)
        renderer.set_skeleton(pairs, widths, spheres, 0.0075 * plan.scale, overlay=show_mesh,
                              color=options.bone_color)
    if options.floor != "none":
        renderer.set_floor(plan.bounds, plan.scale, options.floor,
                           shadow_slant(plan.shot.poses[0], KEY_LIGHT))
    renderer.set_lens(plan.shot)
    return renderer
