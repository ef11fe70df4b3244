"""glTF 2.0 reader (``.glb`` and ``.gltf`` with external or ``data:`` buffers) -> Rig.

The model it builds:

- Skeleton: every node of the default scene (joint or not), parents first: in
  node-index order when the file's order already puts parents first (then joint j is
  node j), else depth first from the scene's roots; names from ``node.name`` or ``node<i>``
  (a repeated name gets ``.<i>`` appended so that names stay unique); rest pose =
  the node's TRS (a ``matrix`` is decomposed).
- Clips: one per glTF animation. Key times are the sorted union of all of its channels'
  input times; each channel is evaluated at those times so that sampling the Clip
  reproduces the file's curves exactly (LINEAR: lerp / slerp on the same geodesic;
  STEP: the held key; CUBICSPLINE: a cubic restricted to a sub-interval is the Hermite
  of its end values and derivatives, so inserted keys carry the curve's derivative as
  both tangents). Unanimated channels hold the node's rest TRS. ``Clip.fps`` is a
  nominal key rate, round(1 / median key spacing) (at least 1; 30 for a one-key clip):
  it only defines "frame" units. The clip starts at its first key; earlier times hold it.
- Mesh and Skin: one Mesh of every primitive of the default scene's mesh nodes in
  node-index order (a mesh used by several nodes once per node), then primitive order,
  then vertex order (primitives that share all their attribute accessors share their
  vertices). A skinned node's primitives bind to its skin's (joint, inverse bind matrix)
  bones, the node's own transform ignored as the spec requires; an unskinned node's
  vertices bind with weight 1 to a bone on that node with an identity inverse bind,
  so they move rigidly with it.
- Morph targets: each mesh node's targets (a mesh used by two nodes: twice) concatenated in
  the same node order as ``Mesh.morphs``, defaults from ``node.weights`` or ``mesh.weights``;
  a ``weights`` channel fills its node's columns of ``Clip.morph_weights``.
- ``Mesh.uv`` follows OBJ / OpenGL: v = 0 at the image's bottom row (glTF's v is
  flipped here); texture arrays keep the image's top row first.

Every accessor goes through :func:`_Document.accessor`, which validates format, bounds,
alignment and finiteness before numpy views the bytes; codes follow the Khronos
glTF-Validator where one exists.

The package converts glTF's conventions into skincli's here and only here. Its modules:
``constants`` (component types, names, GLB ids, limits), ``container`` (GLB / JSON ->
root and BIN chunk), ``document`` (typed fields, buffers, URIs, accessors), ``scene``
(nodes -> Skeleton), ``animation`` (-> Clips), ``mesh`` (-> Mesh and Skin), ``morphs``
(morph targets and the slots clips fill), ``materials`` (colours, textures, doubleSided)
and ``writer`` (Rig -> GLB). The public face:

- :func:`read_gltf` (path) -> Rig; every problem is a SkincliError with a code.
- :func:`write_glb` (rig, path): the GLB writer (:mod:`.writer`), imported on first use.
- :func:`referenced_files` (path) -> the file and the external files it names.
"""

from __future__ import annotations

from pathlib import Path

from ... import validate
from ...errors import Findings, SkincliError
from ...rig import Rig
from .animation import _clip, _unique_clip_names
from .container import parse_container
from .document import _Document, file_uri_path
from .mesh import _mesh_and_skin
from .morphs import morph_slots
from .scene import _scene_graph, _skeleton

__all__ = ["read_gltf", "referenced_files", "write_glb"]


def read_gltf(path) -> Rig:
    """Read a ``.glb`` or ``.gltf`` file; see the module docstring for the model."""
    path = Path(path)
    findings = Findings(str(path))
    root, binary = parse_container(path)
    doc = _Document(path, root, binary, findings)
    try:
        with validate.keep_warnings(findings):
            return _build_rig(doc)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as error:
        # A last net for structure no explicit check foresaw: still one line, never a trace.
        raise SkincliError(f"malformed glTF ({type(error).__name__}: {error})", path,
                           code="GLTF_MALFORMED") from error


def _build_rig(doc: _Document) -> Rig:
    doc.check_asset()
    scene = _scene_graph(doc)
    if not scene.order:
        raise doc.error("SKELETON_EMPTY", "has no joints (no nodes in its scene)")
    skeleton = _skeleton(doc, scene)
    slots = morph_slots(doc, scene)  # from the JSON alone: clips and the mesh fill them
    clips = [_clip(doc, scene, skeleton, a, slots) for a in range(len(doc.array("animations")))]
    _unique_clip_names(clips)
    mesh, skin = _mesh_and_skin(doc, scene, slots)
    # Every accessor, node and sampler was validated while decoding.
    return Rig(skeleton, clips, mesh, skin, doc.path.stem, str(doc.path), doc.findings.items,
               checked=True)


def write_glb(rig: Rig, path) -> None:
    """Write ``rig`` as a GLB file at ``path`` (atomically: a temporary file renamed);
    see :mod:`.writer` for the layout. The writer is imported here, on first use, so
    that reading needs nothing of it."""
    from .writer import write_glb as write

    write(rig, path)


def referenced_files(path) -> list[Path]:
    """The files a glTF model stands for: ``path`` itself, then each file beside it that
    its buffers' and images' URIs name, in file order (buffers first), resolved as
    :func:`read_gltf` resolves them (percent-escapes decoded, relative to the model's
    folder), whether they exist or not. ``data:`` URIs, URIs the reader would refuse (a
    scheme, a path outside the folder) and URIs that name a folder name no file. A file
    that cannot be read or parsed gives just ``[path]``: this never raises."""
    path = Path(path)
    try:
        root, _ = parse_container(path)
    except (SkincliError, MemoryError):
        return [path]
    files = [path]
    for collection in ("buffers", "images"):
        items = root.get(collection)
        for item in items if isinstance(items, list) else []:
            uri = item.get("uri") if isinstance(item, dict) else None
            if isinstance(uri, str) and not uri.startswith("data:"):
                target = file_uri_path(path.parent, uri)
                if target is not None and not target.is_dir():
                    files.append(target)
    return files
