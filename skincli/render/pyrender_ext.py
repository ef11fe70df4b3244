"""pyrender, adapted to how skincli draws, by subclassing three of its classes:

- ``Renderer`` (pyrender.renderer.Renderer): the changes, each explained at its method
  (the shader cache in ``ProgramCache``): unlit primitives, primitives drawn in front,
  a framebuffer multisampled only when asked, a colour-only read-back, shader programs
  compiled once per renderer, the lit shader compiled for the scene's lights, meshes
  drawn in the order they were added, back faces lit from behind (``TwoSidedProgram``),
  and pixels labelled with faces, in the lit pass itself or in a pass of their own;
- ``OffscreenRenderer`` (pyrender.OffscreenRenderer): pyrender's offscreen context
  (OSMesa or EGL) whose renderer is that ``Renderer``, drawn with ``render_offscreen``;
- ``OrderedScene`` (pyrender.Scene): mesh and light nodes in the order they were added.

The overridden methods are private ones of pyrender 0.1.45 / pyrender-maintained 1.0,
which skincli pins: a new pyrender must be checked against them.

Import this module only after ``backend.import_pyrender``. It imports pyrender and
PyOpenGL at its top, and PyOpenGL binds its platform (OSMesa, EGL, a window system) on
first import, so importing it first would bind the wrong one, or fail where no GL library
is installed, where ``skincli inspect`` must still work. ``gl.Renderer`` imports it just
after choosing the backend and nothing imports it at module level; importing it before
pyrender raises ImportError. Classes at module level, rather than classes built inside a
function from the pyrender module it is given, keep these ordinary subclasses that read
(and are documented and tested) like any other class.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

if "pyrender" not in sys.modules:
    raise ImportError("skincli.render.pyrender_ext is imported only after "
                      "skincli.render.backend.import_pyrender, which binds OpenGL first")

import os  # noqa: E402

import numpy as np  # noqa: E402
import pyrender  # noqa: E402
from OpenGL import GL  # noqa: E402
from pyrender import RenderFlags  # noqa: E402
from pyrender.shader_program import ShaderProgram, ShaderProgramCache  # noqa: E402

# The line of pyrender's mesh.frag that takes the surface normal, and what follows it here.
_SHADED_NORMAL = "vec3 n = normalize(get_normal());"
_FACING_NORMAL = _SHADED_NORMAL + "\n    if (!gl_FrontFacing) n = -n;"


# What mesh.frag and flat.frag become when they also label pixels with faces (the define
# FACE_LABELS, Renderer.faces_alongside): a second output at location 1 takes each
# triangle's code, spelled as shaders/faces.frag spells it, after pyrender's own main.
_COLOR_OUTPUT = "out vec4 frag_color;"
_COLOR_AND_FACE_OUTPUTS = """layout(location = 0) out vec4 frag_color;
layout(location = 1) out vec4 face_code;
uniform int face_offset;"""
_MAIN = "void main()"
_MAIN_THEN_FACE = """
void main()
{
    shade();
    int code = gl_PrimitiveID + face_offset + 1;
    face_code = vec4(float(code & 255), float((code >> 8) & 255), float((code >> 16) & 255),
                     255.0) / 255.0;
}
"""
FACE_LABELLED_SHADERS = ("mesh.frag", "flat.frag")

# The lit shader's three light loops, bounded by uniforms in pyrender's mesh.frag, and the
# defines that bound them instead when it is compiled for a scene's lights (ProgramCache).
LIGHT_LOOPS = {"N_DIRECTIONAL_LIGHTS": "i < n_directional_lights;",
               "N_POINT_LIGHTS": "i < n_point_lights;",
               "N_SPOT_LIGHTS": "i < n_spot_lights;"}


class TwoSidedProgram(ShaderProgram):
    """pyrender's shader program with one line added to the lit mesh shader: a back
    face is lit with its normal flipped. Only faces of double-sided materials reach the
    shader from behind (pyrender culls the others), and glTF asks that they be lit as
    seen from their own side, as the Khronos sample viewer does; pyrender lit them with
    the front's normal, so a plane seen from behind was black."""

    def _load(self, shader_filename):
        text = super()._load(shader_filename)
        name = os.path.basename(shader_filename)
        if name == "mesh.frag":
            if _SHADED_NORMAL not in text:
                raise RuntimeError("pyrender's mesh.frag has changed: skincli's back-face "
                                   "lighting (pyrender_ext.TwoSidedProgram) must be checked")
            text = text.replace(_SHADED_NORMAL, _FACING_NORMAL)
            text = _light_loops_bounded(text, self.defines)
        if "FACE_LABELS" in self.defines and name in FACE_LABELLED_SHADERS:
            if text.count(_COLOR_OUTPUT) != 1 or text.count(_MAIN) != 1:
                raise RuntimeError(f"pyrender's {name} has changed: skincli's face labels "
                                   "(pyrender_ext.TwoSidedProgram) must be checked")
            text = text.replace(_COLOR_OUTPUT, _COLOR_AND_FACE_OUTPUTS).replace(_MAIN, "void shade()")
            text += _MAIN_THEN_FACE
        return text


def _light_loops_bounded(text: str, defines: dict) -> str:
    """mesh.frag with each light loop bounded by its define's count, where ``defines``
    has it: written into the text, as pyrender's defines only switch ``#ifdef`` blocks."""
    for define, bound in LIGHT_LOOPS.items():
        if define not in defines:
            continue
        if text.count(bound) != 1:
            raise RuntimeError("pyrender's mesh.frag has changed: skincli's light loops "
                               "(pyrender_ext.LIGHT_LOOPS) must be checked")
        text = text.replace(bound, f"i < {int(defines[define])};")
    return text


# The face pass's shaders (see Renderer.labelling), by absolute path: pyrender's cache
# joins its shader folder with a name, which leaves an absolute path as it is.
FACE_SHADERS = tuple(str(Path(__file__).with_name("shaders") / name)
                     for name in ("faces.vert", "faces.frag"))


class ProgramCache(ShaderProgramCache):
    """pyrender's shader program cache, keyed by shader files and defines alone.

    pyrender keys its cache on PyOpenGL's context object as well, and under OSMesa that
    is a fresh pointer object on every call that never compares equal, so every
    primitive's shaders were compiled again on every frame (and the cache grew without
    end). Each renderer has its own cache, used in its one context, so the context adds
    nothing to the key. ``hits`` and ``misses`` count the look-ups.

    The lit shader (mesh.frag) is compiled for the number of lights of each kind that the
    renderer sets in ``light_counts`` before a pass: its loops over directional, point and
    spot lights run to those constants instead of to uniforms. llvmpipe (software GL)
    runs the shader with uniform bounds far slower, the two loops that run no times (no
    point or spot light) included: the 241-frame cat video drawn in one thread took 10.5 s
    with pyrender's shader and 6.3 s with this one, the same bytes. The counts are in the
    key, so a scene that changes its lights gets a program of its own."""

    def __init__(self):
        super().__init__()
        self._programs: dict = {}
        self.hits = self.misses = 0
        # (vertex, fragment) shader files used instead of those asked for, while set.
        self.substitute: tuple[str, str] | None = None
        self.face_labels = False  # the lit and flat shaders also write face codes
        self.light_counts: dict[str, int] = {}  # LIGHT_LOOPS define -> count, for mesh.frag

    def get_program(self, vertex_shader, fragment_shader, geometry_shader=None, defines=None):
        if self.substitute is not None:
            vertex_shader, fragment_shader = self.substitute
        else:
            if fragment_shader == "mesh.frag":
                defines = {**(defines or {}), **self.light_counts}
            if self.face_labels and fragment_shader in FACE_LABELLED_SHADERS:
                defines = {**(defines or {}), "FACE_LABELS": 1}
        key = (vertex_shader, fragment_shader, geometry_shader, tuple(sorted((defines or {}).items())))
        if key in self._programs:
            self.hits += 1
        else:
            self.misses += 1
            files = [None if name is None else os.path.join(self.shader_dir, name)
                     for name in (vertex_shader, fragment_shader, geometry_shader)]
            program = TwoSidedProgram(*files, defines=defines or {})
            # Kept where pyrender's clear() (on delete) frees its programs.
            self._program_cache[key] = self._programs[key] = program
        return self._programs[key]

    def clear(self):
        super().clear()
        self._programs = {}  # freed with pyrender's: never hand them out again


class Renderer(pyrender.renderer.Renderer):
    """pyrender's renderer for skincli's scenes. ``unlit`` and ``in_front`` are sets of
    ``id(primitive)``, shared with the caller, who fills them as it adds primitives;
    ``samples``: 0 for a plain framebuffer, else multisampling with that many samples."""

    def __init__(self, viewport_width, viewport_height, unlit: set, in_front: set, samples: int = 0):
        super().__init__(viewport_width, viewport_height)
        self.unlit = unlit
        self.in_front = in_front
        self.samples = samples
        self._program_cache = ProgramCache()
        # The face pass: while ``labelling``, the primitives in ``face_offsets`` (id ->
        # the mesh index of their first triangle) are drawn by the face shaders.
        self.face_offsets: dict[int, int] = {}
        self.labelling = False
        # Or, set before the first render, faces labelled alongside every lit pass: a
        # second colour target that only those primitives write, read back into
        # ``face_codes`` (H, W, 4) uint8 with the picture.
        self.faces_alongside = False
        self.face_codes: np.ndarray | None = None
        self._faces_cleared = False

    @property
    def faces_alongside(self) -> bool:
        return self._faces_alongside

    @faces_alongside.setter
    def faces_alongside(self, on: bool) -> None:
        self._faces_alongside = self._program_cache.face_labels = bool(on)

    def render(self, scene, flags, seg_node_map=None):
        self._faces_cleared = False
        self._program_cache.light_counts = self._light_counts(scene, flags)
        return super().render(scene, flags, seg_node_map)

    def _light_counts(self, scene, flags) -> dict[str, int]:
        """The lights of each kind that pyrender's _bind_lighting gives the lit shader:
        the scene's, up to the most it allows with these flags."""
        most_directional, most_spot, most_point = self._compute_max_n_lights(flags)
        return {"N_DIRECTIONAL_LIGHTS": min(len(scene.directional_light_nodes), most_directional),
                "N_POINT_LIGHTS": min(len(scene.point_light_nodes), most_point),
                "N_SPOT_LIGHTS": min(len(scene.spot_light_nodes), most_spot)}

    def _get_primitive_program(self, primitive, flags, program_flags):
        if self.labelling and id(primitive) in self.face_offsets:
            # pyrender works out the attribute locations (the defines); the face shaders
            # take them in place of its own: no vertex data of their own to upload.
            self._program_cache.substitute = FACE_SHADERS
            try:
                return super()._get_primitive_program(primitive, flags | RenderFlags.FLAT, program_flags)
            finally:
                self._program_cache.substitute = None
        # Unlit primitives get the flat shader inside a lit pass, so the floor shows its
        # exact colours (and the background's) under any lights, and weight maps theirs.
        if id(primitive) in self.unlit and not flags & RenderFlags.DEPTH_ONLY:
            flags |= RenderFlags.FLAT
        return super()._get_primitive_program(primitive, flags, program_flags)

    def _sorted_mesh_nodes(self, scene):
        # pyrender sorts each group (opaque, then transparent) far to near by the nodes'
        # poses. skincli's nodes sit at the origin, where that sort kept the order they
        # were added in, until a following camera moves the floor's nodes (gl.move_floor):
        # the sort would then draw the shadow layer (blended, yet opaque to pyrender's
        # test) before the grid under it, hiding the grid. The order added, always.
        meshes = scene.mesh_nodes
        return ([n for n in meshes if not n.mesh.is_transparent]
                + [n for n in meshes if n.mesh.is_transparent])

    def _bind_and_draw_primitive(self, primitive, pose, program, flags):
        if self.faces_alongside:
            self._write_faces_of(primitive)
        if (self.labelling or self.faces_alongside) and id(primitive) in self.face_offsets:
            program.set_uniform("face_offset", self.face_offsets[id(primitive)])
        if id(primitive) not in self.in_front:
            return super()._bind_and_draw_primitive(primitive, pose, program, flags)
        # Depth squeezed into the front thousandth of the range: drawn over everything
        # else, yet still depth-sorted among themselves (the see-through skeleton).
        GL.glDepthRange(0.0, 1e-3)
        try:
            return super()._bind_and_draw_primitive(primitive, pose, program, flags)
        finally:
            GL.glDepthRange(0.0, 1.0)

    def _write_faces_of(self, primitive) -> None:
        """The face target written by the mesh's primitives alone (the floor, shadow and
        skeleton change the picture, not the faces); cleared to 0 (no face) before the
        pass's first draw, as pyrender's clear filled it with the background."""
        if not self._faces_cleared:
            GL.glColorMaski(1, GL.GL_TRUE, GL.GL_TRUE, GL.GL_TRUE, GL.GL_TRUE)
            GL.glClearBufferfv(GL.GL_COLOR, 1, np.zeros(4, np.float32))
            self._faces_cleared = True
        written = GL.GL_TRUE if id(primitive) in self.face_offsets else GL.GL_FALSE
        GL.glColorMaski(1, written, written, written, written)

    def _configure_main_framebuffer(self):
        # Made once: skincli never resizes a renderer.
        if self._main_fb is not None:
            return
        width, height = self.viewport_width, self.viewport_height
        plain = _framebuffer(width, height, 0, faces=self.faces_alongside)
        self._main_fb, self._main_cb, self._main_db = plain
        # pyrender always takes 4x multisampling, which llvmpipe shades per sample: twice
        # the time of a plain frame in software (--antialias fxaa filters the plain frame
        # afterwards, in fxaa.py). Without multisampling pyrender draws straight into the
        # framebuffer read back (it deletes both sets of ids; GL ignores a name deleted twice).
        multisampled = _framebuffer(width, height, self.samples) if self.samples else plain
        self._main_fb_ms, self._main_cb_ms, self._main_db_ms = multisampled
        self._main_fb_dims = (width, height)

    def _read_main_framebuffer(self, scene, flags):
        """(colour (H, W, 3|4) uint8, None). pyrender always reads the depth buffer too and
        converts it to linear depth in numpy (several ms a frame); this reads the colour
        alone."""
        width, height = self._main_fb_dims
        if self._main_fb_ms != self._main_fb:  # resolve the multisamples
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb_ms)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
            GL.glBlitFramebuffer(0, 0, width, height, 0, 0, width, height,
                                 GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
        if self.faces_alongside:
            GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT1)
            self.face_codes = _read_pixels(width, height, 4, GL.GL_RGBA)
            GL.glReadBuffer(GL.GL_COLOR_ATTACHMENT0)
        channels, layout = (4, GL.GL_RGBA) if flags & RenderFlags.RGBA else (3, GL.GL_RGB)
        return _read_pixels(width, height, channels, layout), None


def _read_pixels(width: int, height: int, channels: int, layout) -> np.ndarray:
    """(H, W, channels) uint8 of the read buffer, row 0 at the top."""
    buffer = GL.glReadPixels(0, 0, width, height, layout, GL.GL_UNSIGNED_BYTE)
    color = np.frombuffer(buffer, dtype=np.uint8).reshape(height, width, channels)[::-1]
    return np.ascontiguousarray(color)


def _framebuffer(width: int, height: int, samples: int, faces: bool = False):
    """(framebuffer, colour, depth) ids: RGBA8 and 24-bit depth, multisampled if asked;
    faces: a second RGBA8 target for face codes (freed with the context)."""
    layouts = [(GL.GL_RGBA, GL.GL_COLOR_ATTACHMENT0), (GL.GL_DEPTH_COMPONENT24, GL.GL_DEPTH_ATTACHMENT)]
    if faces:
        layouts.append((GL.GL_RGBA8, GL.GL_COLOR_ATTACHMENT1))
    buffers = np.atleast_1d(GL.glGenRenderbuffers(len(layouts)))
    targets = [(int(buffer), layout, attachment) for buffer, (layout, attachment) in zip(buffers, layouts)]
    color, depth = targets[0][0], targets[1][0]
    for buffer, layout, _ in targets:
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, buffer)
        if samples:
            GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, samples, layout, width, height)
        else:
            GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, layout, width, height)
    framebuffer = GL.glGenFramebuffers(1)
    GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, framebuffer)
    for buffer, _, attachment in targets:
        GL.glFramebufferRenderbuffer(GL.GL_DRAW_FRAMEBUFFER, attachment, GL.GL_RENDERBUFFER, buffer)
    if faces:
        GL.glDrawBuffers(2, [GL.GL_COLOR_ATTACHMENT0, GL.GL_COLOR_ATTACHMENT1])
    return framebuffer, color, depth


class OffscreenRenderer(pyrender.OffscreenRenderer):
    """pyrender's offscreen context (the platform $PYOPENGL_PLATFORM names, which
    ``import_pyrender`` set) of ``width`` x ``height`` pixels, whose renderer is
    ``Renderer(width, height, unlit, in_front, samples)``."""

    def __init__(self, width: int, height: int, unlit: set, in_front: set, samples: int = 0):
        self._renderer_settings = (unlit, in_front, samples)  # read by _create, which __init__ calls
        super().__init__(width, height)

    def _create(self):
        # pyrender's own _create picks the platform, makes its context current and builds a
        # plain Renderer, which holds no GL object before its first render: ours replaces it.
        super()._create()
        self._renderer = Renderer(self.viewport_width, self.viewport_height, *self._renderer_settings)

    def make_current(self) -> None:
        """Make the context current, as GL calls outside ``render_offscreen`` need."""
        self._platform.make_current()

    @contextlib.contextmanager
    def labelling(self, face_offsets: dict[int, int]):
        """The face pass for the block (see ``Renderer``), drawn into the plain
        framebuffer even under --antialias msaa: resolving samples would average the
        colours that label faces."""
        renderer = self._renderer
        renderer._configure_main_framebuffer()
        multisampled = renderer._main_fb_ms
        renderer._main_fb_ms = renderer._main_fb
        renderer.face_offsets, renderer.labelling = face_offsets, True
        try:
            yield
        finally:
            renderer._main_fb_ms = multisampled
            renderer.labelling = False

    def delete(self) -> None:
        """pyrender's delete without its closing ``gc.collect()`` (0.1-0.2 s a context,
        paid by every batch job): the GL objects are freed by the renderer's delete and
        the context's destruction, and nothing waits on Python's collector for them."""
        if self._renderer is not None:
            self._platform.make_current()
            self._renderer.delete()
            self._platform.delete_context()
        self._renderer = self._platform = None

    def render_offscreen(self, scene, flags=RenderFlags.NONE):
        """(colour (H, W, 3) uint8, None) of ``scene``: pyrender's own renderer into its
        framebuffer, on every platform; the context must be current. (``render`` draws
        OSMesa frames into the window buffer instead: no antialiasing, no alpha, and a
        depth read-back it always converts.)"""
        self._renderer.viewport_width = self.viewport_width
        self._renderer.viewport_height = self.viewport_height
        return self._renderer.render(scene, flags | RenderFlags.OFFSCREEN)


class UploadedTexture(pyrender.Texture):
    """A texture allocated and uploaded without mipmaps, for one sampled with linear
    filtering only (the floor's shadow decal): pyrender builds mipmaps for any texture
    given a source, and on llvmpipe the first ``glGenerateMipmap`` of a context costs
    ~0.2 s (Mesa compiles its blit shaders), more than drawing a small frame."""

    def _add_to_context(self):
        source, self.source = self.source, None  # pyrender then allocates, without mipmaps
        self.width, self.height = source.shape[1], source.shape[0]
        try:
            super()._add_to_context()
        finally:
            self.source = source
        GL.glBindTexture(self.tex_type, self._texid)
        # Rows flipped as pyrender uploads a source, so the quads' uv read it alike.
        GL.glTexSubImage2D(self.tex_type, 0, 0, 0, self.width, self.height, GL.GL_RGBA,
                           GL.GL_UNSIGNED_BYTE, np.ascontiguousarray(source[::-1]))
        GL.glBindTexture(self.tex_type, 0)


class OrderedScene(pyrender.Scene):
    """A Scene that lists its mesh and light nodes in the order they were added.
    pyrender keeps nodes in sets, ordered by memory address, so the order it drew
    transparent meshes at equal distances (the skeleton, the shadow) and summed the
    lights changed from one run to the next, and with it some pixels; now every run (and
    every --jobs worker) draws the same picture."""

    def __init__(self, *args, **kwargs):
        self._added: dict = {}  # node -> rank; first, as pyrender's __init__ may add nodes
        super().__init__(*args, **kwargs)

    def add_node(self, node, parent_node=None):
        self._added.setdefault(node, len(self._added))
        return super().add_node(node, parent_node)

    def _in_order(self, nodes):
        return sorted(nodes, key=self._added.__getitem__)

    @property
    def mesh_nodes(self):
        return self._in_order(self._mesh_nodes)

    @property
    def light_nodes(self):
        return self._in_order(self._point_light_nodes | self._spot_light_nodes
                              | self._directional_light_nodes)
