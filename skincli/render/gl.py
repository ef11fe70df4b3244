"""The GL side: one offscreen GL context and one scene per run, drawn again and again
with new vertex data.

    renderer = Renderer((640, 480), "auto")          # the context, lights, a camera
    renderer.set_mesh(mesh); renderer.set_skeleton(...); renderer.set_floor(...)
    renderer.set_lens(shot)
    renderer.set_camera(pose)                        # per frame: camera-to-world (4, 4)
    image = renderer.draw(positions, normals, ...)   # (H, W, 3) uint8

pyrender uploads a primitive's vertices once, on its first draw. Rather than building a
new mesh every frame (new buffers, index upload, Python-side validation), ``Renderer``
rewrites the primitive's interleaved vertex buffer with glBufferData
(``_DynamicGeometry``; the shadow's texture likewise, ``_DynamicTexture``): measured
faster (see the report in the rendering issue). pyrender reads integer colours on a
0-255 scale, so every colour handed to it here is float. Colours given as sRGB are made
linear (``srgb_to_linear``) for the lit shader.

pyrender is imported when a Renderer is made, not when this module is: through
``backend.import_pyrender``, then its adaptations (pyrender_ext.py).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..errors import SkincliError
from .backend import choose_backend, import_pyrender
from .camera import Shot
from .fxaa import antialiased
from .look import BACKGROUND, BONE_COLOR, KEY_LIGHT
from .geometry import (bone_faces, bone_geometry, is_closed_outward, joint_geometry, surface_samples,
                       unit_sphere)
from .shadow import (SHADOW_STRENGTH, ShadowGrid, floor_texture, grid_step, shadow_field,
                     surface_shadow)

# 4x multisampling for --antialias msaa.
MSAA_SAMPLES = 4

# sRGB colours of what skincli draws itself.
SKIN_COLOR = (0.76, 0.75, 0.73)
JOINT_COLOR = (0.95, 0.97, 1.0)
# Opacity of the skeleton where the mesh hides it (it is drawn over the mesh, this dim).
HIDDEN_BONE_OPACITY = 0.6


class Renderer:
    """One offscreen GL context and one scene, drawn again and again with new vertex
    data. size = (W, H). Lights follow the camera, so every view is lit alike.

    Set up with set_mesh / set_skeleton / set_floor / set_lens, then per frame
    set_camera and draw. The floor and its shadow are drawn unlit (exact colours, so the
    floor melts into the background); everything else is lit unless lit=False.
    key_light: the direction towards the key light in camera space."""

    def __init__(self, size=(640, 480), backend: str = "auto", background=BACKGROUND,
                 lit: bool = True, antialias: str = "fxaa", key_light=KEY_LIGHT):
        self.pyrender = pr = import_pyrender(backend)
        # Only now: pyrender_ext imports pyrender, which must be bound to the backend first.
        from .pyrender_ext import OffscreenRenderer, OrderedScene

        self.size = (int(size[0]), int(size[1]))
        self.background = tuple(float(c) for c in background[:3])
        self.lit = lit
        self.antialias = antialias
        # ids of primitives drawn unlit, and of those drawn in front of everything.
        self._unlit: set[int] = set()
        self._in_front: set[int] = set()
        samples = MSAA_SAMPLES if antialias == "msaa" else 0
        try:
            self._offscreen = OffscreenRenderer(*self.size, self._unlit, self._in_front, samples)
        except Exception as error:  # the platforms raise a mix of types
            raise SkincliError(f"cannot create an OpenGL context with {choose_backend(backend)}: "
                               f"{error}; try --backend osmesa", code="RENDER_BACKEND") from None
        self.scene = OrderedScene(bg_color=self.background + (1.0,), ambient_light=(0.16, 0.16, 0.17))
        self._camera = pr.PerspectiveCamera(yfov=0.6, aspectRatio=self.size[0] / self.size[1])
        self._camera_node = self.scene.add(self._camera)
        self._lights = _add_lights(pr, self.scene, key_light)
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
        self._mesh_source = mesh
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
            roughnessFactor=0.7, doubleSided=draws_back_faces(group, closed, color[3]),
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
        # What move_floor slides each floor node by: whole grid cells, whole shadow texels.
        self._floor_steps = ([grid_step(scale)] if kind == "grid" else []) + [grid.cell]
        self._floor_grid = grid

    def move_floor(self, offset) -> None:
        """Slide the floor (x, z) ``offset`` from where set_floor laid it, under a camera
        that follows: the grid by whole grid cells, so its lines stay where they are in
        the world and the motion reads against them; the shadow's area by whole texels
        (its texture then samples the same way in every frame), re-centred on the
        character."""
        if not self._floor_nodes:
            return
        offset = np.asarray(offset, dtype=np.float64)
        for node, step in zip(self._floor_nodes, self._floor_steps):
            shift = np.round(offset / step) * step
            pose = np.eye(4)
            pose[0, 3], pose[2, 3] = shift
            self.scene.set_pose(node, pose)
        grid = self._floor_grid
        x, z = np.round(offset / grid.cell) * grid.cell
        self._shadow["grid"] = replace(grid, origin=(grid.origin[0] + x, grid.origin[1] + z))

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
        self._offscreen.make_current()
        if positions is not None:
            shown = None if colors is None else (srgb_to_linear(colors) if self.lit else colors)
            self.mesh_geometry.update(positions, normals, shown)
        skeleton_points = None
        if self._skeleton_node is not None and joints is not None:
            skeleton_points = self._update_skeleton(joints)
        if self._shadow is not None:
            grid, points = self._shadow["grid"], shadow_points
            if points is None and positions is not None:
                darkness = surface_shadow(positions, *self._samples, grid)
            else:
                points = skeleton_points if points is None else points
                darkness = None if points is None else shadow_field(points, grid)
            if darkness is not None:
                self._shadow["texture"].update(darkness)
        color, _ = self._offscreen.render_offscreen(self.scene)
        # The read-back picture is this frame's own array: filtered in place.
        return antialiased(color, in_place=True) if self.antialias == "fxaa" else color

    # -- the face pass (annotations) ---------------------------------------------------

    def set_face_labels(self, alongside: bool = True) -> None:
        """Prepare ``draw_faces`` (set_mesh first, before the first draw): the first
        triangle of each of the mesh's primitives (one per material group).

        alongside: label faces in each ``draw`` itself (a second colour target) rather
        than in a pass of their own, where that gives the same labels: one sample a
        pixel (not --antialias msaa) and an opaque mesh, which is then the first thing
        each pass draws (opaque nodes are drawn in the order added, the mesh first), so
        what is drawn after it cannot hide a face the mesh alone would show."""
        mesh = self._mesh_source
        if len(mesh.faces) >= (1 << 24) - 1:
            raise SkincliError(f"a mesh of {len(mesh.faces)} faces is too many to label "
                               f"(at most {(1 << 24) - 2})")
        groups = [g for g in mesh.groups if g.stop > g.start]
        self._face_offsets = {id(p): g.start for p, g in zip(self.mesh_geometry.primitives, groups)}
        renderer = self._offscreen._renderer
        renderer.face_offsets = self._face_offsets
        renderer.faces_alongside = (alongside and self.antialias != "msaa" and renderer._main_fb is None
                                    and not self._mesh_node.mesh.is_transparent
                                    and self.scene.mesh_nodes[0] is self._mesh_node)

    @property
    def faces_alongside(self) -> bool:
        """Whether each ``draw`` labels the faces too (``set_face_labels``)."""
        return self._offscreen is not None and self._offscreen._renderer.faces_alongside

    def draw_faces(self) -> np.ndarray:
        """(H, W) int32: the index of the mesh face covering each pixel centre in the last
        ``draw``, -1 where none does. The same mesh, camera and culling, each triangle
        in a flat colour spelling its index (shaders/faces.frag), nothing else shown:
        read with the picture when labelled alongside it, else drawn now."""
        from .pyrender_ext import RenderFlags

        if self.faces_alongside:
            return decode_faces(self._offscreen._renderer.face_codes)
        self._offscreen.make_current()
        nodes = [n for n in self.scene.mesh_nodes if n is not self._mesh_node]
        shown = [n.mesh.is_visible for n in nodes]
        background = self.scene.bg_color.copy()
        try:
            for node in nodes:
                node.mesh.is_visible = False
            self.scene.bg_color = (0.0, 0.0, 0.0, 1.0)
            with self._offscreen.labelling(self._face_offsets):
                color, _ = self._offscreen.render_offscreen(self.scene, RenderFlags.FLAT | RenderFlags.RGBA)
        finally:
            for node, visible in zip(nodes, shown):
                node.mesh.is_visible = visible
            self.scene.bg_color = background
        return decode_faces(color)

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


class _DynamicGeometry:
    """pyrender primitives sharing one set of vertices that is rewritten each frame:
    one primitive per face list (a mesh's material groups), each with its own copy of
    the vertex buffer, since pyrender gives every primitive its own.

    pyrender interleaves a primitive's attributes in one buffer, in the order position,
    normal, (uv), (colour); ``update`` fills that layout once and writes it into each
    primitive's buffer with glBufferData (cheaper than gathering each group's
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
            # New storage marked dynamic: pyrender made the buffer GL_STATIC_DRAW, and
            # Mesa reports every rewrite of such a buffer as a performance problem,
            # through PyOpenGL's debug callback, Python that a signal can land in.
            GL.glBufferData(GL.GL_ARRAY_BUFFER, self.data.nbytes, self.data, GL.GL_DYNAMIC_DRAW)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, 0)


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
        from .pyrender_ext import UploadedTexture

        self.texture = UploadedTexture(source=self.rgba.copy(), source_channels="RGBA", sampler=sampler)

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


def draws_back_faces(group, closed: bool, opacity: float) -> bool:
    """Whether a group's back faces are drawn (lit from their own side): glTF's
    doubleSided, or always for a format without the flag (OBJ), except where culling them
    cannot change the picture and halves the shading: an opaque surface that is closed
    and wound outward, seen from outside, shows no back face."""
    if group.double_sided is False:
        return False  # single-sided: culled, as the Khronos sample viewer does
    return not (closed and opacity >= 1.0)


def _plain(pr, rgb, opacity: float = 1.0):
    return pr.MetallicRoughnessMaterial(
        baseColorFactor=tuple(srgb_to_linear(rgb)) + (opacity,), metallicFactor=0.0,
        roughnessFactor=0.45, alphaMode="OPAQUE" if opacity >= 1 else "BLEND")


def _add_lights(pr, scene, key_light=KEY_LIGHT):
    """Key, fill and rim directional lights as (node, pose relative to the camera):
    the key from ``key_light`` (above left), a weak fill from the right, a rim from behind."""
    lights = []
    for towards_light, intensity in ((key_light, 2.6),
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


def decode_faces(color: np.ndarray) -> np.ndarray:
    """(H, W) int32 face indices from the face pass's RGBA picture (H, W, 4) uint8:
    each pixel's bytes read as one little-endian integer (red lowest, as faces.frag
    writes them), alpha masked off, less the background's 1."""
    packed = np.ascontiguousarray(color).view("<u4")[..., 0]
    return (packed & 0xFFFFFF).astype(np.int32) - 1


def _rgba(colors) -> np.ndarray:
    colors = np.asarray(colors, dtype=np.float32)
    if colors.shape[-1] == 4:
        return colors
    return np.concatenate([colors, np.ones(colors.shape[:-1] + (1,), np.float32)], axis=-1)


def srgb_to_linear(colors) -> np.ndarray:
    """sRGB [0, 1] -> linear light, for colours the lit shader treats as linear."""
    colors = np.asarray(colors, dtype=np.float64)
    return np.where(colors <= 0.04045, colors / 12.92, ((colors + 0.055) / 1.055) ** 2.4)
