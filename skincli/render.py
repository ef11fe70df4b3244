"""Offscreen rendering of a rig's frames with pyrender: one GL context and one scene per
run; per frame only the deformed vertex data is rewritten.

    plan = plan_render(rig, times, options)       # camera, floor, sizes for the whole clip
    for image in render_frames(rig, plan):        # (H, W, 3) uint8, one frame at a time
        writer.write(image)

``Renderer`` is the reusable part (a context, lights, camera, a mesh and a skeleton whose
vertex buffers are rewritten with ``draw``); ``render_frames`` feeds it sampled, skinned
frames in chunks, so memory does not grow with the clip. A ``RenderPlan`` covers the
whole clip and ``plan.part(frames)`` a slice of it with the same camera, so frames can be
rendered by several workers or panels.

pyrender uploads a primitive's vertices once, on its first draw. Rather than building a
new mesh every frame (new buffers, index upload, Python-side validation), ``Renderer``
rewrites the primitive's interleaved vertex buffer with glBufferSubData: measured faster
(see the report in the rendering issue). pyrender reads integer colours on a 0-255
scale, so every colour handed to it here is float.
"""

from __future__ import annotations

import glob
import math
import os
import sys
from dataclasses import dataclass, field, replace
from typing import Callable, Iterator

import numpy as np

from .camera import Shot, View, extreme_points, frame_points, view_directions
from .errors import SkincliError
from .fxaa import fxaa

BACKENDS = ("auto", "osmesa", "egl")
# Kernel drivers of render nodes that give EGL a real GPU (llvmpipe has none: vgem,
# virtio without virgl and the like fall back to software, where OSMesa is faster).
GPU_DRIVERS = {"i915", "xe", "amdgpu", "radeon", "nouveau", "nvidia", "nvidia-drm"}

MODES = ("skin", "bind", "skeleton", "weights")
FLOORS = ("shadow", "grid", "none")
# fxaa: a filter over each read-back picture that blends across edges (fxaa.py); msaa: 4x
# multisampling, the most exact and in software GL about twice as slow; off: aliased edges.
ANTIALIAS = ("fxaa", "msaa", "off")
MSAA_SAMPLES = 4

BACKGROUND = (0.925, 0.93, 0.94)
# sRGB colours of what skincli draws itself.
SKIN_COLOR = (0.76, 0.75, 0.73)
BONE_COLOR = (0.22, 0.56, 1.0)
JOINT_COLOR = (0.95, 0.97, 1.0)
# Where the key light comes from, in camera space (x right, y up, z towards the viewer).
KEY_LIGHT = (-0.5, 0.75, 0.45)
# Opacity of the skeleton where the mesh hides it (it is drawn over the mesh, this dim).
HIDDEN_BONE_OPACITY = 0.6


# ----------------------------------------------------------------------------------------
# Backend


def gpu_present() -> bool:
    """Whether EGL would get a GPU: an NVIDIA device node with its EGL library, or a DRM
    render node bound to a GPU driver. Unsure means no."""
    from ctypes.util import find_library

    if find_library("EGL") is None:
        return False
    if glob.glob("/dev/nvidia[0-9]*"):
        return bool(find_library("EGL_nvidia") or glob.glob("/usr/share/glvnd/egl_vendor.d/*nvidia*"))
    for node in glob.glob("/dev/dri/renderD*"):
        driver = os.path.realpath(f"/sys/class/drm/{os.path.basename(node)}/device/driver")
        if os.path.basename(driver) in GPU_DRIVERS:
            return True
    return False


def choose_backend(requested: str = "auto") -> str:
    """osmesa or egl. auto: $PYOPENGL_PLATFORM when it names one, else EGL on a GPU and
    OSMesa (software) otherwise."""
    if requested not in BACKENDS:
        raise SkincliError(f"unknown backend {requested!r}; choose from {', '.join(BACKENDS)}")
    if requested != "auto":
        return requested
    preset = os.environ.get("PYOPENGL_PLATFORM", "")
    if preset in ("osmesa", "egl"):
        return preset
    return "egl" if gpu_present() else "osmesa"


def import_pyrender(backend: str = "auto"):
    """pyrender with PyOpenGL bound to ``backend``. PyOpenGL fixes its platform on first
    import, so it is chosen here, before that; a process already bound to another
    platform cannot switch."""
    chosen = choose_backend(backend)
    if "OpenGL.platform" in sys.modules:
        current = os.environ.get("PYOPENGL_PLATFORM", "")
        if current != chosen:
            raise SkincliError(f"OpenGL is already set up for {current or 'a window system'} "
                               f"in this process; cannot switch to {chosen}")
    os.environ["PYOPENGL_PLATFORM"] = chosen
    if "OpenGL.platform" not in sys.modules:
        _check_library(chosen)
    try:
        import pyrender
    except (ImportError, OSError, AttributeError) as error:  # PyOpenGL fails in all three ways
        raise SkincliError(f"cannot load OpenGL for --backend {chosen}: {error}",
                           code="RENDER_BACKEND") from None
    return pyrender


# backend -> (library, Debian package, what to try instead)
GL_LIBRARIES = {
    "osmesa": ("OSMesa", "libosmesa6", "--backend egl on a machine with a GPU"),
    "egl": ("EGL", "libegl1", "--backend osmesa (software rendering)"),
}


def _check_library(backend: str) -> None:
    """Name the missing system library and its package before PyOpenGL fails on it
    with an AttributeError deep inside its platform module."""
    import ctypes
    from ctypes.util import find_library

    library, package, instead = GL_LIBRARIES[backend]
    found = find_library(library)
    try:
        if found is None:
            raise OSError(f"lib{library} not found")
        ctypes.CDLL(found)
    except OSError:
        raise SkincliError(f"--backend {backend} needs the {library} library (lib{library}), "
                           f"which is missing: install the package {package} "
                           f"(sudo apt-get install {package}) or use {instead}",
                           code="RENDER_BACKEND") from None


# ----------------------------------------------------------------------------------------
# Skeleton geometry (pure numpy; shapes in the docstrings)

# A unit octahedral bone: head, tail, and a square ring where the bone is widest.
_RING = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
_BONE_FACES = np.array([[0, 2 + k, 2 + (k + 1) % 4] for k in range(4)]
                       + [[1, 2 + (k + 1) % 4, 2 + k] for k in range(4)])
RING_AT = 0.18  # where along the bone the ring sits


def perpendicular_frames(axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (N, 3) perpendicular to each axis (N, 3) and to each other."""
    length = np.linalg.norm(axes, axis=-1, keepdims=True)
    unit = axes / np.where(length > 0, length, 1.0)
    helper = np.where(np.abs(unit[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    first = np.cross(unit, helper)
    first /= np.maximum(np.linalg.norm(first, axis=-1, keepdims=True), 1e-12)
    return first, np.cross(unit, first)


def bone_geometry(heads: np.ndarray, tails: np.ndarray, widths: np.ndarray):
    """Tapered octahedra from heads (B, 3) to tails (B, 3), widest (half-width
    widths (B,)) near the head. Returns positions (B*24, 3) and face normals (B*24, 3)
    for flat shading, three vertices per face; faces are ``bone_faces(B)``."""
    axis = tails - heads
    first, second = perpendicular_frames(axis)
    ring_centre = heads + RING_AT * axis
    ring = ring_centre[:, None] + widths[:, None, None] * (
        _RING[None, :, :1] * first[:, None] + _RING[None, :, 1:] * second[:, None])
    corners = np.concatenate([heads[:, None], tails[:, None], ring], axis=1)  # (B, 6, 3)
    triangles = corners[:, _BONE_FACES]  # (B, 8, 3, 3)
    normals = np.cross(triangles[:, :, 1] - triangles[:, :, 0], triangles[:, :, 2] - triangles[:, :, 0])
    # Point every face away from the bone's axis, whatever the winding came out as.
    outward = triangles.mean(axis=2) - ring_centre[:, None]
    normals *= np.where(np.sum(normals * outward, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
    positions = triangles.reshape(-1, 3)
    return positions, np.repeat(normals.reshape(-1, 3), 3, axis=0)


def bone_faces(count: int) -> np.ndarray:
    """(count*8, 3) triangles of ``bone_geometry``'s vertices."""
    return np.arange(count * 24, dtype=np.int32).reshape(-1, 3)


def unit_sphere(subdivisions: int = 1):
    """An icosphere: vertices (N, 3) on the unit sphere, faces (T, 3)."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int32)


def joint_geometry(centres: np.ndarray, radius: float, sphere):
    """Spheres of ``radius`` at centres (J, 3): positions and normals (J*N, 3)."""
    unit, _ = sphere
    positions = centres[:, None, :] + radius * unit[None]
    return positions.reshape(-1, 3), np.broadcast_to(unit, (len(centres),) + unit.shape).reshape(-1, 3)


def skeleton_bones(parents: np.ndarray, rest_positions: np.ndarray, scale: float,
                   deforming: np.ndarray | None = None):
    """The (parent, child) joint pairs drawn as bones, (B, 2), their half-widths (B,)
    and the joints drawn as spheres (N,). With ``deforming`` (J,) bool, only bones out of
    joints that move vertices are drawn (not the armature's root helpers), and spheres
    at their ends. Bones of (nearly) zero length in the rest pose are left out. Widths
    follow the length as Blender's octahedral bones do, within limits set by the rig's
    size, so short bones stay visible and long ones do not swallow the mesh."""
    children = np.flatnonzero(parents >= 0)
    pairs = np.stack([parents[children], children], axis=1).reshape(-1, 2)
    length = np.linalg.norm(rest_positions[pairs[:, 1]] - rest_positions[pairs[:, 0]], axis=1)
    keep = length > 1e-4 * scale
    if deforming is not None:
        keep &= deforming[pairs[:, 0]]
        shown = deforming.copy()
        shown[pairs[keep, 1]] = True
    else:
        shown = np.ones(len(parents), dtype=bool)
    widths = np.clip(0.1 * length[keep], 0.004 * scale, 0.016 * scale)
    return pairs[keep], widths, np.flatnonzero(shown)


# ----------------------------------------------------------------------------------------
# Ground shadow (pure numpy): a soft shadow straight down, as product viewers draw it


def is_closed_outward(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether the surface is closed and consistently wound with normals outward, so
    back faces can be culled (half the shading work) without opening holes. Vertices
    split at texture seams are merged by position first."""
    if len(faces) == 0:
        return False
    low, span = vertices.min(axis=0), np.ptp(vertices) or 1.0
    cells = np.rint((vertices - low) / span * 1e6).astype(np.int64)  # < 2**20 per axis
    f = _ranks((cells[:, 0] << 40) | (cells[:, 1] << 20) | cells[:, 2])[faces]
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    count = int(f.max()) + 1
    forward = np.sort(edges[:, 0] * count + edges[:, 1])
    backward = edges[:, 1] * count + edges[:, 0]
    # Closed and consistent: every directed edge once, and its reverse present.
    if (forward[1:] == forward[:-1]).any():
        return False
    found = np.minimum(np.searchsorted(forward, backward), len(forward) - 1)
    if not (forward[found] == backward).all():
        return False
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->", a, np.cross(b, c))) > 0  # 6 x signed volume


def _ranks(keys: np.ndarray) -> np.ndarray:
    """Equal keys -> equal small integers (a sort; numpy's hashed unique is slower)."""
    order = np.argsort(keys, kind="stable")
    ordered = keys[order]
    ids = np.cumsum(np.concatenate([[0], ordered[1:] != ordered[:-1]]))
    ranks = np.empty(len(keys), dtype=np.int64)
    ranks[order] = ids
    return ranks


def surface_samples(vertices: np.ndarray, faces: np.ndarray, count: int = 20000, seed: int = 0):
    """Points spread over a mesh by area: (S, 3) vertex indices and (S, 3) barycentric
    weights, so the points of any pose are ``(weights[..., None] * P[indices]).sum(1)``.
    Deterministic (seeded), so every render of a rig gets the same shadow."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    if area.sum() <= 0:
        return faces[:1].repeat(1, axis=0), np.full((1, 3), 1 / 3)
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(faces), size=count, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    weights = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], axis=1)
    return faces[chosen], weights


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
    height = points[:, 1] - grid.height
    closeness = np.clip(1.0 - height / grid.reach, 0.0, 1.0)
    x = points[:, 0] + grid.slant[0] * height
    z = points[:, 2] + grid.slant[1] * height
    col = np.floor((x - grid.origin[0]) / grid.cell).astype(np.int64)
    row = np.floor((z - grid.origin[1]) / grid.cell).astype(np.int64)
    rows, cols = grid.shape
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols) & (closeness > 0)
    field = np.zeros(rows * cols)
    np.maximum.at(field, row[inside] * cols + col[inside], closeness[inside])
    field = _dilate(field.reshape(rows, cols))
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
    for axis in (0, 1):
        padded = np.pad(field, [(radius, radius) if a == axis else (0, 0) for a in (0, 1)])
        length = field.shape[axis]
        field = sum(w * np.take(padded, np.arange(i, i + length), axis=axis)
                    for i, w in enumerate(kernel))
    return field


# ----------------------------------------------------------------------------------------
# Options and the plan for a whole clip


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
    from .skinning import deform

    mesh = uses_mesh(rig, options)
    for start in range(0, len(times), options.chunk):
        chunk = times[start:start + options.chunk]
        if options.mode == "bind":
            pose = rig.bind_pose()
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
    from .colormap import categorical, distinct_labels, dominant_joints, touching_labels
    from .skinning import limit_influences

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


def render_frames(rig, plan: RenderPlan, renderer: "Renderer | None" = None) -> Iterator[np.ndarray]:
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


def renderer_for(rig, plan: RenderPlan) -> "Renderer":
    """A Renderer set up for ``plan``: mesh (unless skeleton mode), skeleton, floor."""
    options = plan.options
    renderer = Renderer(options.render_size, options.backend, options.background, options.lit,
                        antialias=options.antialias)
    show_mesh = uses_mesh(rig, options)
    if show_mesh:
        renderer.set_mesh(rig.mesh, colored=options.vertex_colors is not None)
    if options.skeleton or options.mode == "skeleton":
        rest = rig.bind_pose().translations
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


# ----------------------------------------------------------------------------------------
# The GL side


class _DynamicGeometry:
    """pyrender primitives sharing one set of vertices that is rewritten each frame:
    one primitive per face list (a mesh's material groups), each with its own copy of
    the vertex buffer, since pyrender gives every primitive its own.

    pyrender interleaves a primitive's attributes in one buffer, in the order position,
    normal, (uv), (colour); ``update`` fills that layout once and writes it into each
    primitive's buffer with glBufferSubData (cheaper than gathering each group's
    vertices, and than new primitives, whose index buffers would be uploaded again)."""

    def __init__(self, pyrender, face_lists, materials, positions, normals, uv=None, colors=None):
        self.has_colors = colors is not None
        width = 6 + (0 if uv is None else 2) + (4 if self.has_colors else 0)
        self.data = np.zeros((len(positions), width), dtype=np.float32)
        self.data[:, 0:3], self.data[:, 3:6] = positions, normals
        if uv is not None:
            self.data[:, 6:8] = uv
        if self.has_colors:
            self.data[:, -4:] = _rgba(colors)
        self.primitives = [pyrender.Primitive(
            positions=self.data[:, 0:3], normals=self.data[:, 3:6], indices=faces, material=material,
            texcoord_0=None if uv is None else self.data[:, 6:8],
            color_0=self.data[:, -4:] if self.has_colors else None)
            for faces, material in zip(face_lists, materials)]

    @property
    def primitive(self):
        return self.primitives[0]

    def update(self, positions, normals, colors=None) -> None:
        """New vertex data (V, 3), (V, 3), (V, 3|4) or None; the context must be current."""
        from OpenGL import GL

        self.data[:, 0:3] = positions
        self.data[:, 3:6] = normals
        if self.has_colors and colors is not None:
            self.data[:, -4:] = _rgba(colors)
        for primitive in self.primitives:
            if primitive._vaid is None:
                # Not drawn yet: pyrender uploads these on the first draw.
                primitive.positions, primitive.normals = self.data[:, 0:3], self.data[:, 3:6]
                if self.has_colors:
                    primitive.color_0 = self.data[:, -4:]
                continue
            GL.glBindBuffer(GL.GL_ARRAY_BUFFER, primitive._buffers[0])
            GL.glBufferSubData(GL.GL_ARRAY_BUFFER, 0, self.data.nbytes, self.data)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)


def _rgba(colors) -> np.ndarray:
    colors = np.asarray(colors, dtype=np.float32)
    if colors.shape[-1] == 4:
        return colors
    return np.concatenate([colors, np.ones(colors.shape[:-1] + (1,), np.float32)], axis=-1)


def srgb_to_linear(colors) -> np.ndarray:
    """sRGB [0, 1] -> linear light, for colours the lit shader treats as linear."""
    colors = np.asarray(colors, dtype=np.float64)
    return np.where(colors <= 0.04045, colors / 12.92, ((colors + 0.055) / 1.055) ** 2.4)


class Renderer:
    """One offscreen GL context and one scene, drawn again and again with new vertex
    data. size = (W, H). Lights follow the camera, so every view is lit alike.

    Set up with set_mesh / set_skeleton / set_floor / set_lens, then per frame
    set_camera and draw. The floor and its shadow are drawn unlit (exact colours, so the
    floor melts into the background); everything else is lit unless lit=False."""

    def __init__(self, size=(640, 480), backend: str = "auto", background=BACKGROUND,
                 lit: bool = True, antialias: str = "fxaa"):
        self.pyrender = pr = import_pyrender(backend)
        self.size = (int(size[0]), int(size[1]))
        self.background = tuple(float(c) for c in background[:3])
        self.lit = lit
        self.antialias = antialias
        try:
            self._offscreen = pr.OffscreenRenderer(*self.size)
        except Exception as error:  # the platforms raise a mix of types
            raise SkincliError(f"cannot create an OpenGL context with {choose_backend(backend)}: "
                               f"{error}; try --backend osmesa", code="RENDER_BACKEND") from None
        # ids of primitives drawn unlit, and of those drawn in front of everything.
        self._unlit: set[int] = set()
        self._in_front: set[int] = set()
        _patch_renderer(self._offscreen._renderer, self._unlit, self._in_front, antialias)
        self.scene = _ordered_scene(pr)(bg_color=self.background + (1.0,), ambient_light=(0.16, 0.16, 0.17))
        self._camera = pr.PerspectiveCamera(yfov=0.6, aspectRatio=self.size[0] / self.size[1])
        self._camera_node = self.scene.add(self._camera)
        self._lights = _add_lights(pr, self.scene)
        self.mesh_geometry: _DynamicGeometry | None = None
        self._mesh_node = self._skeleton_node = None
        self._floor_nodes: list = []
        self._skeleton = None
        self._shadow = None
        self._samples = None

    # -- set-up ----------------------------------------------------------------------

    def set_mesh(self, mesh, colored: bool = False) -> None:
        """The mesh to draw: one primitive per material group, each over the vertices its
        faces use. colored: vertex colours (given to ``draw``) replace the materials.
        Mesh.uv is OpenGL's (v = 0 at the image's bottom row), as pyrender samples it."""
        pr = self.pyrender
        closed = is_closed_outward(mesh.vertices, mesh.faces)
        groups = [g for g in mesh.groups if g.stop > g.start]
        textured = [mesh.uv is not None and g.texture is not None and not colored for g in groups]
        self.mesh_geometry = _DynamicGeometry(
            pr, [mesh.faces[g.start:g.stop] for g in groups],
            [self._group_material(g, colored, t, closed) for g, t in zip(groups, textured)],
            mesh.vertices, mesh.normals, mesh.uv if any(textured) else None,
            np.ones((mesh.vertex_count, 4)) if colored else None)
        if not self.lit:
            self._unlit.update(id(p) for p in self.mesh_geometry.primitives)
        self._mesh_node = self.scene.add(pr.Mesh(self.mesh_geometry.primitives))
        self._samples = surface_samples(mesh.vertices, mesh.faces)

    def _group_material(self, group, colored: bool, textured: bool, closed: bool):
        pr = self.pyrender
        color = (1.0, 1.0, 1.0, 1.0) if colored else tuple(float(c) for c in group.base_color)
        if not colored and not textured and color == (0.8, 0.8, 0.8, 1.0):
            color = tuple(srgb_to_linear(SKIN_COLOR)) + (1.0,)  # the format's default grey
        texture = None
        if textured:
            image = np.ascontiguousarray(group.texture)
            texture = pr.Texture(source=image, source_channels="RGBA" if image.shape[-1] == 4 else "RGB")
        return pr.MetallicRoughnessMaterial(
            baseColorFactor=color, baseColorTexture=texture, metallicFactor=0.0,
            roughnessFactor=0.7, doubleSided=not closed,
            alphaMode="BLEND" if color[3] < 1.0 else "OPAQUE")

    def set_skeleton(self, pairs: np.ndarray, widths: np.ndarray, spheres: np.ndarray,
                     joint_radius: float, overlay: bool = True, color=BONE_COLOR) -> None:
        """Bones between joint pairs (B, 2) of half-widths (B,), spheres on the joints
        ``spheres`` (N,), in ``color`` (sRGB).

        overlay: seen through the mesh. The skeleton is drawn twice in the same pass:
        once normally (opaque where nothing hides it) and once translucent with its
        depth range squeezed to the front, so hidden parts show dimmed over the mesh."""
        pr = self.pyrender
        self._skeleton = dict(pairs=pairs, widths=widths, spheres=np.asarray(spheres),
                              radius=joint_radius, sphere=unit_sphere(1), layers=[])
        layers = [(1.0, False)] + ([(HIDDEN_BONE_OPACITY, True)] if overlay else [])
        primitives = []
        for opacity, in_front in layers:
            bones, joints = self._skeleton_layer(pairs, widths, len(spheres), opacity, color)
            self._skeleton["layers"].append((bones, joints))
            parts = ([bones.primitive] if len(pairs) else []) + ([joints.primitive] if len(spheres) else [])
            if in_front:
                self._in_front.update(id(p) for p in parts)
            primitives += parts
        if primitives:  # a rig of one joint and no bones has nothing to draw
            self._skeleton_node = self.scene.add(pr.Mesh(primitives))

    def _skeleton_layer(self, pairs, widths, joint_count: int, opacity: float, color):
        pr = self.pyrender
        unit, faces = self._skeleton["sphere"]
        bones_p, bones_n = bone_geometry(np.zeros((len(pairs), 3)), np.ones((len(pairs), 3)), widths)
        bones = _DynamicGeometry(pr, [bone_faces(len(pairs))], [_plain(pr, color, opacity)],
                                 bones_p, bones_n)
        sphere_faces = faces[None] + len(unit) * np.arange(joint_count)[:, None, None]
        joints = _DynamicGeometry(pr, [sphere_faces.reshape(-1, 3).astype(np.int32)],
                                  [_plain(pr, JOINT_COLOR, opacity)],
                                  np.zeros((len(unit) * joint_count, 3)), np.tile(unit, (joint_count, 1)))
        return bones, joints

    def set_floor(self, bounds: np.ndarray, scale: float, kind: str = "shadow",
                  slant=(0.0, 0.0)) -> None:
        """A floor under ``bounds`` (2, 3) that fades into the background, with a soft
        shadow (see ShadowGrid for ``slant``). kind: shadow (the shadow alone shows) or
        grid."""
        pr = self.pyrender
        height = float(bounds[0][1])
        primitives = []
        if kind == "grid":
            centre, half = (bounds[0] + bounds[1]) / 2, 2.0 * scale
            # Enough texels for one-pixel lines near the camera at this picture size.
            texels = 1024 if max(self.size) <= 400 else 2048
            texture = floor_texture(self.background, cells=2 * half / grid_step(scale), size=texels)
            primitives.append(_flat_quad(
                pr, (centre[0] - half, centre[2] - half, centre[0] + half, centre[2] + half),
                height, pr.Texture(source=texture, source_channels="RGB"), opaque=True))
        # Where the floor is the background colour, the shadow alone needs drawing.
        grid = ShadowGrid.around(bounds, scale, slant)
        shadow_texture = _DynamicTexture(pr, grid.shape)
        # Just above the floor so the depth test keeps it; far below what a pixel shows.
        primitives.append(_flat_quad(pr, grid.extent(), height + 2e-4 * scale,
                                     shadow_texture.texture, opaque=False))
        self._floor_nodes = [self.scene.add(pr.Mesh([p])) for p in primitives]
        self._unlit.update(id(p) for p in primitives)
        self._shadow = dict(grid=grid, texture=shadow_texture)

    def set_lens(self, shot: Shot) -> None:
        self._camera.yfov = shot.yfov
        self._camera.aspectRatio = shot.aspect
        self._camera.znear, self._camera.zfar = shot.znear, shot.zfar

    def set_camera(self, pose: np.ndarray) -> None:
        """Camera-to-world pose (4, 4); the lights move with it."""
        self.scene.set_pose(self._camera_node, pose)
        for node, offset in self._lights:
            self.scene.set_pose(node, pose @ offset)

    # -- drawing ---------------------------------------------------------------------

    def draw(self, positions=None, normals=None, colors=None, joints=None,
             shadow_points=None) -> np.ndarray:
        """One picture (H, W, 3) uint8 of the mesh at positions/normals (V, 3) with
        optional colours (V, 3|4), the skeleton at joint positions (J, 3), and the floor
        shadow of ``shadow_points`` (N, 3) (default: the mesh, else the skeleton)."""
        self._offscreen._platform.make_current()
        if positions is not None:
            shown = None if colors is None else (srgb_to_linear(colors) if self.lit else colors)
            self.mesh_geometry.update(positions, normals, shown)
        skeleton_points = None
        if self._skeleton_node is not None and joints is not None:
            skeleton_points = self._update_skeleton(joints)
        if self._shadow is not None:
            points = shadow_points
            if points is None and positions is not None:
                indices, weights = self._samples
                points = np.einsum("sk,skd->sd", weights, positions[indices])
            if points is None:
                points = skeleton_points
            if points is not None:
                self._shadow["texture"].update(shadow_field(points, self._shadow["grid"]))
        color, _ = self._render(self.pyrender.RenderFlags.NONE)
        return fxaa(color) if self.antialias == "fxaa" else color

    def _render(self, flags):
        """pyrender's own renderer into its multisampled framebuffer, on every platform.
        (OffscreenRenderer draws OSMesa frames into the window buffer instead: no
        antialiasing, no alpha, and a depth read-back it always converts.)"""
        renderer = self._offscreen._renderer
        renderer.viewport_width, renderer.viewport_height = self.size
        return renderer.render(self.scene, flags | self.pyrender.RenderFlags.OFFSCREEN)

    def _update_skeleton(self, joints: np.ndarray) -> np.ndarray:
        """Move the bones and joint spheres; returns their vertices for the shadow."""
        s = self._skeleton
        pairs = s["pairs"]
        bones_p, bones_n = bone_geometry(joints[pairs[:, 0]], joints[pairs[:, 1]], s["widths"])
        joints_p, joints_n = joint_geometry(joints[s["spheres"]], s["radius"], s["sphere"])
        for bones, spheres in s["layers"]:
            if len(pairs):
                bones.update(bones_p, bones_n)
            if len(s["spheres"]):
                spheres.update(joints_p, joints_n)
        return np.concatenate([bones_p, joints_p])

    def close(self) -> None:
        if getattr(self, "_offscreen", None) is not None:
            self._offscreen.delete()
            self._offscreen = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def _ordered_scene(pr):
    """A pyrender Scene class that lists its mesh and light nodes in the order they were
    added. pyrender keeps nodes in sets, ordered by memory address, so the order it drew
    transparent meshes at equal distances (the skeleton, the shadow) and summed the lights
    changed from one run to the next, and with it some pixels; now every run (and every
    --jobs worker) draws the same picture."""

    class OrderedScene(pr.Scene):
        def add_node(self, node, parent_node=None):
            order = self.__dict__.setdefault("_added", {})
            order.setdefault(node, len(order))
            return super().add_node(node, parent_node)

        def _in_order(self, nodes):
            return sorted(nodes, key=self.__dict__.get("_added", {}).__getitem__)

        @property
        def mesh_nodes(self):
            return self._in_order(self._mesh_nodes)

        @property
        def light_nodes(self):
            return self._in_order(self._point_light_nodes | self._spot_light_nodes
                                  | self._directional_light_nodes)

    return OrderedScene


class _DynamicTexture:
    """A single-channel darkness map shown as black with that alpha, re-uploaded with
    glTexSubImage2D each frame (no mipmaps to rebuild: linear filtering only)."""

    def __init__(self, pr, shape: tuple[int, int]):
        rows, cols = shape
        self.rgba = np.zeros((rows, cols, 4), dtype=np.uint8)
        # Not fully transparent, so pyrender files the decal with the blended meshes.
        self.rgba[..., 3] = 0
        self.rgba[0, 0, 3] = 1
        sampler = pr.Sampler(magFilter=pr.GLTF.LINEAR, minFilter=pr.GLTF.LINEAR,
                             wrapS=pr.GLTF.CLAMP_TO_EDGE, wrapT=pr.GLTF.CLAMP_TO_EDGE)
        # Row order: pyrender flips rows on upload; _flat_quad's uv undo that.
        self.texture = pr.Texture(source=self.rgba.copy(), source_channels="RGBA", sampler=sampler)

    def update(self, darkness: np.ndarray) -> None:
        from OpenGL import GL

        self.rgba[..., 3] = np.rint(np.clip(darkness, 0.0, 1.0) * (255 * SHADOW_STRENGTH))
        if self.texture._texid is None:
            self.texture.source = self.rgba.copy()
            return
        rows, cols = darkness.shape
        GL.glBindTexture(GL.GL_TEXTURE_2D, self.texture._texid)
        # pyrender uploaded the source flipped; upload the same way.
        GL.glTexSubImage2D(GL.GL_TEXTURE_2D, 0, 0, 0, cols, rows, GL.GL_RGBA, GL.GL_UNSIGNED_BYTE,
                           np.ascontiguousarray(self.rgba[::-1]))
        GL.glBindTexture(GL.GL_TEXTURE_2D, 0)


SHADOW_STRENGTH = 0.5


def _flat_quad(pr, extent, height: float, texture, opaque: bool):
    """A horizontal textured square x0..x1, z0..z1 at ``height`` facing up. Texture row r
    of the source array lies at z0 + (r + 0.5) * cell: pyrender flips rows on upload, so
    v runs from 1 at z0 to 0 at z1."""
    x0, z0, x1, z1 = extent
    corners = np.array([[x0, height, z0], [x1, height, z0], [x1, height, z1], [x0, height, z1]])
    uv = np.array([[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]])
    material = pr.MetallicRoughnessMaterial(
        baseColorFactor=(1.0, 1.0, 1.0, 1.0), baseColorTexture=texture, metallicFactor=0.0,
        doubleSided=True, alphaMode="OPAQUE" if opaque else "BLEND")
    return pr.Primitive(positions=corners, normals=np.tile([0.0, 1.0, 0.0], (4, 1)), texcoord_0=uv,
                        indices=np.array([[0, 2, 1], [0, 3, 2]]), material=material)


def _plain(pr, rgb, opacity: float = 1.0):
    return pr.MetallicRoughnessMaterial(
        baseColorFactor=tuple(srgb_to_linear(rgb)) + (opacity,), metallicFactor=0.0,
        roughnessFactor=0.45, alphaMode="OPAQUE" if opacity >= 1 else "BLEND")


def _patch_renderer(renderer, unlit: set, in_front: set, antialias: str) -> None:
    """Five changes to one pyrender Renderer (private methods of pyrender 0.1.45 /
    pyrender-maintained 1.0, which skincli pins):

    - shader cache: pyrender keys its program cache on PyOpenGL's context object, and
      under OSMesa that is a fresh pointer object on every call that never compares
      equal, so every primitive's shaders were compiled again on every frame (and the
      cache grew without end); programs are cached here per renderer, by shader files
      and defines;
    - framebuffer: multisampled only for ``antialias`` "msaa" (pyrender always takes
      4x, which llvmpipe shades per sample: twice the time of a plain frame in
      software; "fxaa" filters the plain frame afterwards, in fxaa.py);
    - read-back: pyrender always reads the depth buffer too and converts it to linear
      depth in numpy (several ms a frame); this reads the colour alone;
    - unlit primitives: the ids in ``unlit`` get the flat shader inside a lit pass, so
      the floor shows its exact colours (and the background's) under any lights, and
      weight maps theirs;
    - in front: the ids in ``in_front`` are drawn with their depth squeezed into the
      front thousandth of the range, over everything else yet still depth-sorted among
      themselves (the see-through skeleton)."""
    from OpenGL import GL
    from pyrender import RenderFlags

    def read(scene, flags):
        width, height = renderer._main_fb_dims
        if renderer._main_fb_ms != renderer._main_fb:  # resolve the multisamples
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, renderer._main_fb_ms)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, renderer._main_fb)
            GL.glBlitFramebuffer(0, 0, width, height, 0, 0, width, height,
                                 GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, renderer._main_fb)
        channels, layout = (4, GL.GL_RGBA) if flags & RenderFlags.RGBA else (3, GL.GL_RGB)
        buffer = GL.glReadPixels(0, 0, width, height, layout, GL.GL_UNSIGNED_BYTE)
        color = np.frombuffer(buffer, dtype=np.uint8).reshape(height, width, channels)[::-1]
        return np.ascontiguousarray(color), None

    program_for = renderer._get_primitive_program

    def program(primitive, flags, program_flags):
        if id(primitive) in unlit and not flags & RenderFlags.DEPTH_ONLY:
            flags |= RenderFlags.FLAT
        return program_for(primitive, flags, program_flags)

    draw_primitive = renderer._bind_and_draw_primitive

    def draw(primitive, pose, program, flags):
        if id(primitive) not in in_front:
            return draw_primitive(primitive, pose, program, flags)
        GL.glDepthRange(0.0, 1e-3)
        try:
            return draw_primitive(primitive, pose, program, flags)
        finally:
            GL.glDepthRange(0.0, 1.0)

    def configure():
        if renderer._main_fb is not None:
            return
        width, height = renderer.viewport_width, renderer.viewport_height
        plain = _framebuffer(width, height, 0)
        renderer._main_fb, renderer._main_cb, renderer._main_db = plain
        # Without multisampling pyrender draws straight into the framebuffer read back
        # (it deletes both sets of ids; GL ignores a name deleted twice).
        multisampled = _framebuffer(width, height, MSAA_SAMPLES) if antialias == "msaa" else plain
        renderer._main_fb_ms, renderer._main_cb_ms, renderer._main_db_ms = multisampled
        renderer._main_fb_dims = (width, height)

    programs = {}
    get_program = renderer._program_cache.get_program

    def cached_program(vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        key = (vertex_shader, fragment_shader, geometry_shader, tuple(sorted((defines or {}).items())))
        if key not in programs:
            programs[key] = get_program(vertex_shader, fragment_shader, geometry_shader, defines)
        return programs[key]

    renderer._program_cache.get_program = cached_program
    renderer._configure_main_framebuffer = configure
    renderer._read_main_framebuffer = read
    renderer._get_primitive_program = program
    renderer._bind_and_draw_primitive = draw


def _framebuffer(width: int, height: int, samples: int):
    """(framebuffer, colour, depth) ids: RGBA8 and 24-bit depth, multisampled if asked."""
    from OpenGL import GL

    color, depth = GL.glGenRenderbuffers(2)
    for buffer, layout in ((color, GL.GL_RGBA), (depth, GL.GL_DEPTH_COMPONENT24)):
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, buffer)
        if samples:
            GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, samples, layout, width, height)
        else:
            GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, layout, width, height)
    framebuffer = GL.glGenFramebuffers(1)
    GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, framebuffer)
    GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0,
                                 GL.GL_RENDERBUFFER, color)
    GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT,
                                 GL.GL_RENDERBUFFER, depth)
    return framebuffer, color, depth


def _add_lights(pr, scene):
    """Key, fill and rim directional lights as (node, pose relative to the camera):
    the key from above left, a weak fill from the right, a rim from behind."""
    lights = []
    for towards_light, intensity in ((KEY_LIGHT, 2.6),
                                     ((0.75, 0.1, 0.55), 0.9),
                                     ((0.15, 0.55, -0.8), 1.6)):
        light = pr.DirectionalLight(color=np.ones(3), intensity=intensity)
        lights.append((scene.add(light), light_pose(np.array(towards_light))))
    return lights


def light_pose(towards_light: np.ndarray) -> np.ndarray:
    """A pose (4, 4) in camera space whose -Z axis shines away from ``towards_light``."""
    z = towards_light / np.linalg.norm(towards_light)
    x = np.cross([0.0, 1.0, 0.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2] = x, np.cross(z, x), z
    return pose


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
