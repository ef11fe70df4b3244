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
- ``Mesh.uv`` follows OBJ / OpenGL: v = 0 at the image's bottom row (glTF's v is
  flipped here); texture arrays keep the image's top row first.

Every accessor goes through :func:`_Document.accessor`, which validates format, bounds,
alignment and finiteness before numpy views the bytes; codes follow the Khronos
glTF-Validator where one exists.
"""

from __future__ import annotations

import base64
import binascii
import json
import posixpath
import struct
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from .. import quat, validate
from ..errors import Findings, SkincliError
from ..model import (CUBICSPLINE, LINEAR, ROTATION, SCALE, STEP, TRANSLATION, Clip, Mesh,
                     MeshGroup, Skeleton, Skin, vertex_normals)
from ..rig import Rig
from ..sample import key_interval
from .text import read_bytes

GLB_MAGIC = b"glTF"
CHUNK_JSON, CHUNK_BIN = 0x4E4F534A, 0x004E4942
BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT, UNSIGNED_INT, FLOAT = 5120, 5121, 5122, 5123, 5125, 5126
COMPONENT_DTYPES = {BYTE: "<i1", UNSIGNED_BYTE: "<u1", SHORT: "<i2", UNSIGNED_SHORT: "<u2",
                    UNSIGNED_INT: "<u4", FLOAT: "<f4"}
COMPONENT_NAMES = {BYTE: "BYTE", UNSIGNED_BYTE: "UNSIGNED_BYTE", SHORT: "SHORT",
                   UNSIGNED_SHORT: "UNSIGNED_SHORT", UNSIGNED_INT: "UNSIGNED_INT", FLOAT: "FLOAT"}
# type -> (columns, rows): matrices are stored column by column.
ACCESSOR_SHAPES = {"SCALAR": (1, 1), "VEC2": (1, 2), "VEC3": (1, 3), "VEC4": (1, 4),
                   "MAT2": (2, 2), "MAT3": (3, 3), "MAT4": (4, 4)}
INTERPOLATIONS = {"LINEAR": LINEAR, "STEP": STEP, "CUBICSPLINE": CUBICSPLINE}
PATHS = {"translation": (TRANSLATION, 3), "rotation": (ROTATION, 4), "scale": (SCALE, 3)}
# Declared sizes above these are refused before anything is allocated.
MAX_ACCESSOR_COUNT = 2**27
MAX_ZERO_FILLED = 2**26  # components of an accessor with no bufferView (zeros + sparse)
MAX_CLIP_VALUES = 2**25  # key times x joints of one clip
MAX_BUFFER_BYTES = 2**33
# Required extensions that change geometry and that this reader cannot decode.
UNSUPPORTED_EXTENSIONS = {"KHR_draco_mesh_compression", "EXT_meshopt_compression",
                          "KHR_meshopt_compression"}
_REQUIRED = object()

# Allowed (componentType, normalized) pairs per use. KHR_mesh_quantization's integer
# forms are accepted everywhere the extension allows them.
_FLOAT = {(FLOAT, False)}
_NORM8_16 = {(UNSIGNED_BYTE, True), (UNSIGNED_SHORT, True)}
_SNORM8_16 = {(BYTE, True), (SHORT, True)}
_INTS8_16 = {(c, n) for c in (BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT) for n in (False, True)}
FORMATS = {
    "POSITION": _FLOAT | _INTS8_16, "NORMAL": _FLOAT | _SNORM8_16, "TEXCOORD": _FLOAT | _INTS8_16,
    "COLOR": _FLOAT | _NORM8_16, "JOINTS": {(UNSIGNED_BYTE, False), (UNSIGNED_SHORT, False)},
    "WEIGHTS": _FLOAT | _NORM8_16,
    "indices": {(UNSIGNED_BYTE, False), (UNSIGNED_SHORT, False), (UNSIGNED_INT, False)},
    "inverseBindMatrices": _FLOAT, "input": _FLOAT,
    "translation": _FLOAT | _INTS8_16, "scale": _FLOAT | _INTS8_16,
    "rotation": _FLOAT | _NORM8_16 | _SNORM8_16,
}


def read_gltf(path) -> Rig:
    """Read a ``.glb`` or ``.gltf`` file; see the module docstring for the model."""
    path = Path(path)
    findings = Findings(str(path))
    root, binary = _parse_container(path)
    doc = _Document(path, root, binary, findings)
    try:
        with validate.keep_warnings(findings):
            return validate.check_rig(_build_rig(doc), findings)
    except (KeyError, TypeError, ValueError, IndexError, AttributeError, OverflowError) as error:
        # A last net for structure no explicit check foresaw: still one line, never a trace.
        raise SkincliError(f"malformed glTF ({type(error).__name__}: {error})", path,
                           code="GLTF_MALFORMED") from error


def _build_rig(doc: "_Document") -> Rig:
    doc.check_asset()
    scene = _scene_graph(doc)
    skeleton = _skeleton(doc, scene)
    clips = [_clip(doc, scene, skeleton, a) for a in range(len(doc.array("animations")))]
    _unique_clip_names(clips)
    mesh, skin = _mesh_and_skin(doc, scene)
    return Rig(skeleton, clips, mesh, skin, doc.path.stem, str(doc.path), doc.findings.items)


# ---------------------------------------------------------------- container


def _parse_container(path: Path):
    """-> (JSON root dict, GLB BIN chunk bytes or None), from the file's content: a GLB
    starts with the magic "glTF", a .gltf with "{"."""
    data = read_bytes(path)
    if data[:4] == GLB_MAGIC:
        return _parse_glb(data, path)
    if path.suffix.lower() == ".glb" and not data.lstrip()[:1] == b"{":
        raise SkincliError(f"not a GLB file: the first 4 bytes are {data[:4]!r}, expected "
                           "b'glTF'", path, code="GLB_INVALID_MAGIC")
    return _parse_json(data, path, ""), None


def _parse_glb(data: bytes, path: Path):
    if len(data) < 12:
        raise SkincliError("file ends inside the 12-byte GLB header", path,
                           code="GLB_UNEXPECTED_END_OF_HEADER")
    _, version, length = struct.unpack_from("<4sII", data)
    if version != 2:
        raise SkincliError(f"GLB version {version}; this reader reads glTF 2.0 (version 2)",
                           path, code="GLB_INVALID_VERSION")
    if length != len(data):
        what = "truncated" if length > len(data) else "longer than its header says"
        raise SkincliError(f"file is {what}: the GLB header says {length} bytes, the file has "
                           f"{len(data)}", path, code="GLB_LENGTH_MISMATCH")
    chunks, offset = [], 12
    while offset < length:
        if offset + 8 > length:
            raise SkincliError(f"file ends inside a chunk header at byte {offset}", path,
                               code="GLB_UNEXPECTED_END_OF_CHUNK_HEADER")
        size, kind = struct.unpack_from("<II", data, offset)
        if offset + 8 + size > length:
            raise SkincliError(f"chunk at byte {offset} claims {size} bytes, past the end of the "
                               "file", path, code="GLB_CHUNK_TOO_BIG")
        chunks.append((kind, data[offset + 8: offset + 8 + size], offset))
        offset += 8 + size + (-size % 4)  # tolerate a missing last padding
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise SkincliError("the first GLB chunk must be JSON", path,
                           code="GLB_UNEXPECTED_FIRST_CHUNK")
    binary = None
    for kind, payload, at in chunks[1:]:
        if kind == CHUNK_BIN:
            if binary is not None:
                raise SkincliError(f"second BIN chunk at byte {at}", path, code="GLB_DUPLICATE_CHUNK")
            binary = payload
        elif kind == CHUNK_JSON:
            raise SkincliError(f"second JSON chunk at byte {at}", path, code="GLB_DUPLICATE_CHUNK")
    return _parse_json(chunks[0][1], path, "JSON chunk "), binary


def _reject_constant(name):
    raise ValueError(f"{name} is not valid JSON")


def _parse_json(data: bytes, path: Path, where: str) -> dict:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        raise SkincliError(f"{where}is not UTF-8 text (byte {error.start})", path,
                           code="INVALID_JSON") from None
    try:
        root = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as error:
        raise SkincliError(f"{where}JSON syntax error: {error.msg}", path,
                           f"line {error.lineno} column {error.colno}", "INVALID_JSON") from None
    except (ValueError, RecursionError) as error:
        raise SkincliError(f"{where}JSON error: {error}", path, code="INVALID_JSON") from None
    if not isinstance(root, dict):
        raise SkincliError(f"{where}JSON root must be an object", path,
                           code="INVALID_JSON_ROOT_OBJECT")
    return root


# ---------------------------------------------------------------- document access


_SINGULAR = {"accessors": "accessor", "bufferViews": "bufferView", "buffers": "buffer",
             "nodes": "node", "meshes": "mesh", "skins": "skin", "animations": "animation",
             "materials": "material", "textures": "texture", "images": "image",
             "scenes": "scene", "samplers": "sampler", "cameras": "camera"}


class _Document:
    """The parsed JSON with type-checked access, lazily loaded buffers and validated
    accessors. Every problem raises a SkincliError naming the file and the place."""

    def __init__(self, path: Path, root: dict, binary: bytes | None, findings: Findings):
        self.path, self.root, self.binary, self.findings = path, root, binary, findings
        self._buffers: dict[int, bytes] = {}
        self._accessors: dict[tuple, np.ndarray] = {}

    def error(self, code: str, message: str, place=None) -> SkincliError:
        return SkincliError(message, self.path, place, code)

    def field(self, obj: dict, key: str, kind, place: str, default=_REQUIRED):
        """obj[key] checked to be of ``kind``: "index" (int >= 0), "int", "number",
        "string", "object", "array", "bool", or an int n (a list of n numbers)."""
        if key not in obj:
            if default is _REQUIRED:
                raise self.error("UNDEFINED_PROPERTY", f"missing required property {key!r}", place)
            return default
        value = obj[key]
        checks = {"index": lambda v: _is_int(v) and v >= 0, "int": _is_int,
                  "number": _is_number, "string": lambda v: isinstance(v, str),
                  "object": lambda v: isinstance(v, dict), "array": lambda v: isinstance(v, list),
                  "bool": lambda v: isinstance(v, bool)}
        if isinstance(kind, int):
            ok = isinstance(value, list) and len(value) == kind and all(map(_is_number, value))
            expected = f"an array of {kind} numbers"
        else:
            ok = checks[kind](value)
            expected = {"index": "a non-negative integer", "int": "an integer",
                        "array": "an array", "object": "an object"}.get(kind, f"a {kind}")
        if not ok:
            raise self.error("TYPE_MISMATCH", f"{key!r} must be {expected}, found "
                             f"{_short(value)}", place)
        if isinstance(kind, int) and not all(map(_is_finite, value)):
            raise self.error("ACCESSOR_NON_FINITE", f"{key!r} holds NaN or infinity", place)
        return int(value) if kind in ("index", "int") else value

    def array(self, key: str) -> list:
        """A top-level array of objects (empty when absent)."""
        items = self.field(self.root, key, "array", "the JSON root", [])
        for i, item in enumerate(items):
            if not isinstance(item, dict):
                raise self.error("TYPE_MISMATCH", f"must be an object, found {_short(item)}",
                                 f"{_SINGULAR.get(key, key)} {i}")
        return items

    def reference(self, obj: dict, key: str, collection: str, place: str, default=_REQUIRED):
        """obj[key] as a valid index into the top-level ``collection``."""
        index = self.field(obj, key, "index", place, default)
        if index is default and default is not _REQUIRED:
            return default
        count = len(self.array(collection))
        if index >= count:
            raise self.error("UNRESOLVED_REFERENCE", f"{key!r} refers to "
                             f"{_SINGULAR[collection]} {index}, but the file has {count}", place)
        return index

    def entry(self, collection: str, index: int) -> dict:
        return self.array(collection)[index]

    def check_asset(self) -> None:
        asset = self.field(self.root, "asset", "object", "the JSON root")
        version = self.field(asset, "version", "string", "asset")
        if version.split(".")[0] != "2":
            raise self.error("UNKNOWN_ASSET_MAJOR_VERSION", f"glTF version {version!r}; this "
                             "reader reads glTF 2.0", "asset")
        required = self.field(self.root, "extensionsRequired", "array", "the JSON root", [])
        blocked = sorted(set(map(str, required)) & UNSUPPORTED_EXTENSIONS)
        if blocked:
            raise self.error("UNSUPPORTED_EXTENSION", f"needs extension {blocked[0]}, which "
                             "skincli cannot decode (re-export without compression)",
                             "extensionsRequired")

    # ------------------------------------------------------------ buffers

    def buffer(self, index: int) -> bytes:
        if index not in self._buffers:
            self._buffers[index] = self._load_buffer(index)
        return self._buffers[index]

    def _load_buffer(self, index: int) -> bytes:
        place = f"buffer {index}"
        buffer = self.entry("buffers", index)
        declared = self.field(buffer, "byteLength", "index", place)
        if declared > MAX_BUFFER_BYTES:
            raise self.error("FILE_SIZE_LIMIT", f"byteLength {declared} is too large to be real",
                             place)
        uri = self.field(buffer, "uri", "string", place, None)
        if uri is None:
            if self.binary is None or index != 0:
                raise self.error("BUFFER_MISSING_GLB_DATA", "buffer has no uri and there is no "
                                 "GLB BIN chunk for it", place)
            data = self.binary
        else:
            data = self.read_uri(uri, place, declared)
        if len(data) < declared:
            raise self.error("BUFFER_BYTE_LENGTH_MISMATCH", f"holds {len(data)} bytes, but "
                             f"byteLength says {declared}", place)
        return data

    def read_uri(self, uri: str, place: str, expected_size: int | None = None) -> bytes:
        """The bytes of a data: URI or of a file beside the model (never outside its folder)."""
        if uri.startswith("data:"):
            header, comma, payload = uri.partition(",")
            if not comma or not header.endswith(";base64"):
                raise self.error("INVALID_URI", "malformed data: URI (expected "
                                 "'data:<type>;base64,<data>')", place)
            if expected_size is not None and len(payload) * 3 // 4 > expected_size + 3 + 2**20:
                raise self.error("BUFFER_BYTE_LENGTH_MISMATCH", "data: URI is much longer than "
                                 f"byteLength {expected_size}", place)
            try:
                return base64.b64decode(payload, validate=True)
            except (binascii.Error, ValueError):
                raise self.error("INVALID_URI", "data: URI holds invalid base64", place) from None
        if ":" in uri.split("/")[0]:
            raise self.error("INVALID_URI", f"URI {uri!r}: only relative file names and data: "
                             "URIs are supported", place)
        relative = unquote(uri)
        normal = posixpath.normpath(relative.replace("\\", "/"))
        if relative.startswith(("/", "\\")) or normal == ".." or normal.startswith("../"):
            raise self.error("URI_OUTSIDE_FOLDER", f"URI {uri!r} points outside the model's "
                             "folder", place)
        target = self.path.parent / normal
        try:
            size = target.stat().st_size
            if expected_size is not None and size < expected_size:
                raise self.error("BUFFER_BYTE_LENGTH_MISMATCH", f"{uri} holds {size} bytes, but "
                                 f"byteLength says {expected_size}", place)
            return target.read_bytes()
        except FileNotFoundError:
            raise self.error("FILE_NOT_FOUND", f"missing file {uri!r} (looked in "
                             f"{self.path.parent})", place) from None
        except OSError as error:
            raise self.error("IO_ERROR", f"cannot read {uri!r}: {error.strerror}", place) from None

    def buffer_view(self, index: int) -> tuple[bytes, int, int, int | None]:
        """-> (buffer bytes, byte offset, byte length, byteStride or None), bounds-checked."""
        place = f"bufferView {index}"
        view = self.entry("bufferViews", index)
        buffer_index = self.reference(view, "buffer", "buffers", place)
        offset = self.field(view, "byteOffset", "index", place, 0)
        length = self.field(view, "byteLength", "index", place)
        stride = self.field(view, "byteStride", "int", place, None)
        if stride is not None and not (4 <= stride <= 252 and stride % 4 == 0):
            raise self.error("BUFFER_VIEW_INVALID_BYTE_STRIDE", f"byteStride {stride} must be a "
                             "multiple of 4 in 4..252", place)
        declared = self.field(self.entry("buffers", buffer_index), "byteLength", "index",
                              f"buffer {buffer_index}")
        if offset + length > declared:
            raise self.error("BUFFER_VIEW_TOO_LONG", f"bytes {offset}..{offset + length} lie "
                             f"outside buffer {buffer_index} ({declared} bytes)", place)
        return self.buffer(buffer_index), offset, length, stride

    # ------------------------------------------------------------ accessors

    def accessor(self, index: int, use: str, types: tuple[str, ...], place: str,
                 decode: bool = True) -> np.ndarray:
        """Accessor ``index`` as a read-only array (count, n) or (count, n, n) for
        matrices, checked against the formats allowed for ``use`` (a FORMATS key) and
        ``types``. ``decode``: floats (normalized integers mapped to [0, 1] / [-1, 1]);
        otherwise the integers as stored."""
        key = (index, use, types, decode)  # the checks depend on the use, so does the cache
        if key not in self._accessors:
            values = self._read_accessor(index, use, types, place, decode)
            values.flags.writeable = False
            self._accessors[key] = values
        return self._accessors[key]

    def _read_accessor(self, index, use, types, place, decode) -> np.ndarray:
        where = f"accessor {index}"
        accessor = self.entry("accessors", index)
        component = self.field(accessor, "componentType", "int", where)
        kind = self.field(accessor, "type", "string", where)
        normalized = self.field(accessor, "normalized", "bool", where, False)
        count = self.field(accessor, "count", "index", where)
        if component not in COMPONENT_DTYPES or kind not in ACCESSOR_SHAPES:
            raise self.error("VALUE_NOT_IN_LIST", f"unknown componentType {component} or type "
                             f"{kind!r}", where)
        if (component, normalized) not in FORMATS[use] or kind not in types:
            allowed = ", ".join(sorted({("normalized " if n else "") + COMPONENT_NAMES[c]
                                        for c, n in FORMATS[use]}))
            raise self.error("ACCESSOR_INVALID_FORMAT", f"{place} must be {'/'.join(types)} of "
                             f"{allowed}; found {'normalized ' if normalized else ''}"
                             f"{COMPONENT_NAMES[component]} {kind}", where)
        if count < 1 or count > MAX_ACCESSOR_COUNT:
            raise self.error("FILE_SIZE_LIMIT" if count else "INVALID_VALUE",
                             f"count {count} is {'too large to be real' if count else 'zero'}",
                             where)
        columns, rows = ACCESSOR_SHAPES[kind]
        view = self.reference(accessor, "bufferView", "bufferViews", where, None)
        if view is None:
            if count * columns * rows > MAX_ZERO_FILLED:
                raise self.error("FILE_SIZE_LIMIT", f"count {count} is too large to be real", where)
            values = np.zeros((count, columns, rows), COMPONENT_DTYPES[component])
        else:
            offset = self.field(accessor, "byteOffset", "index", where, 0)
            values = self._view_elements(view, offset, count, component, columns, rows, where)
        if "sparse" in accessor:
            values = self._apply_sparse(accessor, values, component, where)
        values = np.swapaxes(values, 1, 2) if columns > 1 else values[:, 0, :]
        if decode:
            values = _decode(values, component, normalized)
            bad = ~np.isfinite(values)
            if bad.any():
                element = int(np.argwhere(bad)[0, 0])
                raise self.error("ACCESSOR_NON_FINITE", f"element {element} is NaN or infinite",
                                 where)
        return values

    def _view_elements(self, view: int, offset: int, count: int, component: int, columns: int,
                       rows: int, where: str) -> np.ndarray:
        """(count, columns, rows) of the bytes of ``view``, honouring byteStride and the
        4-byte alignment of matrix columns."""
        dtype = np.dtype(COMPONENT_DTYPES[component])
        size = dtype.itemsize
        column_bytes = -(-rows * size // 4) * 4 if columns > 1 else rows * size
        element_bytes = columns * column_bytes
        data, view_offset, view_length, stride = self.buffer_view(view)
        stride = stride or element_bytes
        if offset % size or (view_offset + offset) % size:
            raise self.error("ACCESSOR_TOTAL_OFFSET_ALIGNMENT", f"byte offset "
                             f"{view_offset + offset} is not a multiple of the component size "
                             f"{size}", where)
        if stride < element_bytes:
            raise self.error("ACCESSOR_SMALL_BYTESTRIDE", f"byteStride {stride} of bufferView "
                             f"{view} is smaller than an element ({element_bytes} bytes)", where)
        end = offset + stride * (count - 1) + element_bytes
        if end > view_length:
            raise self.error("ACCESSOR_TOO_LONG", f"{count} elements need {end} bytes of "
                             f"bufferView {view}, which has {view_length}", where)
        elements = np.ndarray((count, columns, rows), dtype, data, view_offset + offset,
                              (stride, column_bytes, size))
        return np.array(elements)  # a compact copy, free of the file's bytes

    def _apply_sparse(self, accessor: dict, values: np.ndarray, component: int,
                      where: str) -> np.ndarray:
        place = f"{where} sparse"
        sparse = self.field(accessor, "sparse", "object", where)
        count = self.field(sparse, "count", "index", place)
        indices_info = self.field(sparse, "indices", "object", place)
        values_info = self.field(sparse, "values", "object", place)
        if not 1 <= count <= len(values):
            raise self.error("ACCESSOR_SPARSE_COUNT_OUT_OF_RANGE", f"sparse count {count} is not "
                             f"in 1..{len(values)}", place)
        index_type = self.field(indices_info, "componentType", "int", place)
        if index_type not in (UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT):
            raise self.error("ACCESSOR_INVALID_FORMAT", "sparse indices must be UNSIGNED_BYTE, "
                             "UNSIGNED_SHORT or UNSIGNED_INT", place)
        indices = self._view_elements(
            self.reference(indices_info, "bufferView", "bufferViews", place),
            self.field(indices_info, "byteOffset", "index", place, 0), count, index_type, 1, 1,
            place).ravel().astype(np.int64)
        if np.any(np.diff(indices) <= 0):
            raise self.error("ACCESSOR_SPARSE_INDICES_NON_INCREASING", "sparse indices must "
                             "strictly increase", place)
        if indices[-1] >= len(values):
            raise self.error("ACCESSOR_SPARSE_INDEX_OOB", f"sparse index {indices[-1]} is past "
                             f"the accessor's {len(values)} elements", place)
        replaced = self._view_elements(
            self.reference(values_info, "bufferView", "bufferViews", place),
            self.field(values_info, "byteOffset", "index", place, 0), count, component,
            values.shape[1], values.shape[2], place)
        values = values.copy()
        values[indices] = replaced
        return values


def _decode(values: np.ndarray, component: int, normalized: bool) -> np.ndarray:
    """Stored components -> float64; normalized integers as the spec maps them
    (unsigned c / (2^n - 1), signed max(c / (2^(n-1) - 1), -1))."""
    if not normalized:
        return values.astype(np.float64)
    info = np.iinfo(values.dtype)
    decoded = values.astype(np.float64) / info.max
    return np.maximum(decoded, -1.0) if info.min < 0 else decoded


def _is_int(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) or (
        isinstance(value, float) and value.is_integer() and abs(value) < 2**53)


def _is_finite(value) -> bool:
    """A JSON number that fits a float64 (JSON integers may be any size)."""
    try:
        return bool(np.isfinite(float(value)))
    except OverflowError:
        return False


def _is_number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _short(value) -> str:
    text = json.dumps(value)
    return text if len(text) <= 40 else text[:37] + "..."


# ---------------------------------------------------------------- scene and skeleton


class _SceneGraph:
    """The default scene's nodes in skeleton order. order: node indices, parents
    first; joint_of: node index -> joint index; parents (J,) int32."""

    def __init__(self, order: list[int], parent_of: dict[int, int]):
        self.order = order
        self.joint_of = {node: j for j, node in enumerate(order)}
        self.parents = np.array([self.joint_of.get(parent_of.get(n, -1), -1) for n in order],
                                np.int32)


def _scene_graph(doc: _Document) -> _SceneGraph:
    nodes = doc.array("nodes")
    children, parent_of = _node_children(doc, nodes)
    roots = _scene_roots(doc, parent_of, len(nodes))
    for skin_node in _reachable(roots, children):
        # A skin's joints must be drawn even when they hang outside the scene.
        if "skin" in nodes[skin_node] and "mesh" in nodes[skin_node]:
            skin = doc.entry("skins", doc.reference(nodes[skin_node], "skin", "skins",
                                                    f"node {skin_node}"))
            for joint in _skin_joint_nodes(doc, skin, len(nodes), f"node {skin_node} skin"):
                top = joint
                while top in parent_of:
                    top = parent_of[top]
                if top not in roots:
                    roots.append(top)
    order = _reachable(roots, children)
    if all(parent_of[n] < n for n in order if n in parent_of):
        order = sorted(order)  # already parents first: keep joint j = node j
    return _SceneGraph(order, parent_of)


def _node_children(doc: _Document, nodes: list[dict]):
    """-> (children lists, parent of each child); a node with two parents or a cycle is
    an error."""
    children, parent_of = [], {}
    for i, node in enumerate(nodes):
        place = f"node {i}"
        kids = doc.field(node, "children", "array", place, [])
        for child in kids:
            if not _is_int(child) or not 0 <= child < len(nodes):
                raise doc.error("UNRESOLVED_REFERENCE", f"child {_short(child)} is not a node "
                                f"index (0..{len(nodes) - 1})", place)
            child = int(child)
            if child in parent_of or child == i:
                raise doc.error("NODE_PARENT_OVERRIDE" if child != i else "NODE_LOOP",
                                f"node {child} has more than one parent", place)
            parent_of[child] = i
        children.append([int(c) for c in kids])
    parents = [parent_of.get(i, -1) for i in range(len(nodes))]
    validate.parents_first(parents, [f"node{i}" for i in range(len(nodes))], doc.path,
                           lambda i: f"node {i}", "NODE_LOOP", "node")
    return children, parent_of


def _scene_roots(doc: _Document, parent_of: dict, node_count: int) -> list[int]:
    scenes = doc.array("scenes")
    if not scenes:  # no scene: every root node
        return [i for i in range(node_count) if i not in parent_of]
    scene = doc.reference(doc.root, "scene", "scenes", "the JSON root", 0)
    place = f"scene {scene}"
    roots = []
    for node in doc.field(scenes[scene], "nodes", "array", place, []):
        if not _is_int(node) or not 0 <= node < node_count:
            raise doc.error("UNRESOLVED_REFERENCE", f"{_short(node)} is not a node index", place)
        if int(node) in parent_of:
            raise doc.error("SCENE_NON_ROOT_NODE", f"node {node} is listed as a root but has a "
                            "parent", place)
        if int(node) not in roots:
            roots.append(int(node))
    return roots


def _reachable(roots: list[int], children: list[list[int]]) -> list[int]:
    """Depth-first order (pre-order, children in listed order) of the trees at roots."""
    order, stack = [], list(reversed(roots))
    while stack:
        node = stack.pop()
        order.append(node)
        stack.extend(reversed(children[node]))
    return order


def _skeleton(doc: _Document, scene: _SceneGraph) -> Skeleton:
    nodes = doc.array("nodes")
    transforms = [_node_trs(doc, nodes[n], f"node {n}") for n in scene.order]
    translations = np.array([t for t, _, _ in transforms]).reshape(-1, 3)
    rotations = np.array([q for _, q, _ in transforms]).reshape(-1, 4)
    scales = np.array([s for _, _, s in transforms]).reshape(-1, 3)
    names = _unique_names([nodes[n].get("name") for n in scene.order], scene.order)
    has_scale = not np.all(scales == 1.0)
    return Skeleton(names, scene.parents, translations, rotations, scales if has_scale else None)


def _unique_names(given: list, node_indices: list[int]) -> list[str]:
    """node.name (or node<i>); a name met again gets ".<i>" so lookups stay unambiguous."""
    names, seen = [], set()
    for name, node in zip(given, node_indices):
        name = name if isinstance(name, str) and name else f"node{node}"
        if name in seen:
            name = f"{name}.{node}"
        seen.add(name)
        names.append(name)
    return names


def _node_trs(doc: _Document, node: dict, place: str):
    """-> (t (3,), unit q (4,), s (3,)) of a node's TRS or its decomposed matrix."""
    if "matrix" in node:
        if any(key in node for key in ("translation", "rotation", "scale")):
            doc.findings.warn("NODE_MATRIX_TRS", "has both matrix and TRS; the matrix is used",
                              place)
        matrix = np.array(doc.field(node, "matrix", 16, place), float).reshape(4, 4).T
        return _decompose(doc, matrix, place)
    t = doc.field(node, "translation", 3, place, [0.0, 0.0, 0.0])
    q = doc.field(node, "rotation", 4, place, [0.0, 0.0, 0.0, 1.0])
    s = doc.field(node, "scale", 3, place, [1.0, 1.0, 1.0])
    q = _unit_quaternions(doc, np.array([q], float), place, "NODE_ROTATION_NON_UNIT")[0]
    return np.array(t, float), q, np.array(s, float)


def _decompose(doc: _Document, matrix: np.ndarray, place: str):
    """T R S of a 4x4 matrix; a mirroring matrix gets a negative x scale. Shear or a
    projective row cannot be kept: warned."""
    linear = matrix[:3, :3]
    scale = np.linalg.norm(linear, axis=0)
    if np.linalg.det(linear) < 0:
        scale[0] = -scale[0]
    if np.any(scale == 0):
        rotation = np.array([0.0, 0.0, 0.0, 1.0])
    else:
        rotation = quat.from_matrix(linear / scale)
    rebuilt = quat.to_matrix(rotation) * scale
    tolerance = 1e-5 * max(1.0, float(np.abs(linear).max()))
    if (np.abs(rebuilt - linear).max() > tolerance
            or not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0])):
        doc.findings.warn("NODE_MATRIX_NON_TRS", "matrix has shear or a projective row, which "
                          "a T R S transform cannot hold; kept its nearest T R S", place)
    return matrix[:3, 3].copy(), rotation, scale


def _unit_quaternions(doc: _Document, q: np.ndarray, place: str, code: str,
                      tolerance: float = validate.QUATERNION_TOLERANCE) -> np.ndarray:
    """q (N, 4) normalized; a zero quaternion is an error, a non-unit one a warning."""
    return validate.unit_quaternions(q, str(doc.path), doc.findings, place, code,
                                     "key" if len(q) > 1 else "rotation", tolerance)


# ---------------------------------------------------------------- animations


def _clip(doc: _Document, scene: _SceneGraph, skeleton: Skeleton, index: int) -> Clip:
    """One glTF animation as a Clip on the union of its channels' key times."""
    place = f"animation {index}"
    animation = doc.entry("animations", index)
    samplers = doc.field(animation, "samplers", "array", place)
    channels = []
    for c, channel in enumerate(doc.field(animation, "channels", "array", place)):
        found = _channel(doc, channel, samplers, scene, f"{place} channel {c}")
        if found is not None:
            channels.append(found)
    union = np.unique(np.concatenate([c[2] for c in channels])) if channels else np.zeros(1)
    if len(union) * skeleton.joint_count > MAX_CLIP_VALUES:
        raise doc.error("FILE_SIZE_LIMIT", f"{len(union)} key times x {skeleton.joint_count} "
                        "nodes is too large to be real", place)
    values = _rest_tracks(skeleton, len(union), any(c[1] == "scale" for c in channels))
    interpolation = np.full((skeleton.joint_count, 3), LINEAR, np.uint8)
    tangents: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    targets = set()
    for joint, path, times, keys, mode, key_tangents in channels:
        column, _ = PATHS[path]
        if (joint, path) in targets:
            doc.findings.warn("ANIMATION_DUPLICATE_TARGETS", f"{path} of node "
                              f"{scene.order[joint]} is animated twice; the last channel wins",
                              place)
        targets.add((joint, path))
        track, track_tangents = _resample(times, keys, mode, union, path == "rotation",
                                          key_tangents)
        values[path][:, joint] = track
        interpolation[joint, column] = mode
        if track_tangents is not None:
            if path not in tangents:
                tangents[path] = (np.zeros_like(values[path]), np.zeros_like(values[path]))
            tangents[path][0][:, joint], tangents[path][1][:, joint] = track_tangents
    name = animation.get("name")
    return Clip(name if isinstance(name, str) and name else f"animation{index}", union,
                values["translation"], values["rotation"], values.get("scale"),
                _nominal_fps(union), interpolation, tangents or None)


def _rest_tracks(skeleton: Skeleton, frames: int, scaled: bool) -> dict[str, np.ndarray]:
    """The rest pose repeated at every key: what unanimated channels hold."""
    tracks = {"translation": np.repeat(skeleton.rest_translations[None], frames, 0),
              "rotation": np.repeat(skeleton.rest_rotations[None], frames, 0)}
    if scaled or skeleton.rest_scales is not None:
        rest = (skeleton.rest_scales if skeleton.rest_scales is not None
                else np.ones((skeleton.joint_count, 3)))
        tracks["scale"] = np.repeat(rest[None], frames, 0)
    return tracks


def _nominal_fps(times: np.ndarray) -> float:
    """round(1 / median key spacing), within 1..1e9; 30 for a clip of one key."""
    if len(times) < 2:
        return 30.0
    spacing = float(np.median(np.diff(times)))
    return float(min(max(1, round(1.0 / max(spacing, 1e-9))), 10**9))


def _channel(doc: _Document, channel: dict, samplers: list, scene: _SceneGraph, place: str):
    """-> (joint, path, key times, key values, mode, (in, out) tangents or None), or None
    for a channel skincli does not animate (morph weights, a node outside the scene)."""
    if not isinstance(channel, dict):
        raise doc.error("TYPE_MISMATCH", "channel must be an object", place)
    sampler_index = doc.field(channel, "sampler", "index", place)
    if sampler_index >= len(samplers) or not isinstance(samplers[sampler_index], dict):
        raise doc.error("UNRESOLVED_REFERENCE", f"sampler {sampler_index} does not exist in "
                        f"this animation ({len(samplers)} samplers)", place)
    target = doc.field(channel, "target", "object", place)
    path = doc.field(target, "path", "string", place)
    node = doc.reference(target, "node", "nodes", place, None)
    if path == "weights":
        doc.findings.warn("ANIMATION_MORPH_WEIGHTS_IGNORED", "morph target weights are not "
                          "animated by skincli", place)
        return None
    if path not in PATHS:
        raise doc.error("VALUE_NOT_IN_LIST", f"unknown target path {path!r} (translation, "
                        "rotation, scale or weights)", place)
    if node is None or node not in scene.joint_of:
        if node is not None:
            doc.findings.warn("ANIMATION_CHANNEL_TARGET_NODE_OUTSIDE_SCENE",
                              f"node {node} is not in the default scene; ignored", place)
        return None
    times, values, mode, tangents = _sampler(doc, samplers[sampler_index], path,
                                             place.rsplit(" channel", 1)[0] + f" sampler {sampler_index}")
    return scene.joint_of[node], path, times, values, mode, tangents


def _sampler(doc: _Document, sampler: dict, path: str, place: str):
    """-> (times (N,), values (N, n), mode, (in, out) tangents (N, n) or None)."""
    name = doc.field(sampler, "interpolation", "string", place, "LINEAR")
    if name not in INTERPOLATIONS:
        raise doc.error("ANIMATION_SAMPLER_INVALID_INTERPOLATION", f"unknown interpolation "
                        f"{name!r} (LINEAR, STEP or CUBICSPLINE)", place)
    mode = INTERPOLATIONS[name]
    input_index = doc.reference(sampler, "input", "accessors", place)
    output_index = doc.reference(sampler, "output", "accessors", place)
    times = validate.increasing_times(
        doc.accessor(input_index, "input", ("SCALAR",), f"{place} input")[:, 0], str(doc.path),
        f"accessor {input_index}")
    _, width = PATHS[path]
    values = doc.accessor(output_index, path, (f"VEC{width}",), f"{place} output ({path})")
    per_key = 3 if mode == CUBICSPLINE else 1
    if len(values) != per_key * len(times):
        raise doc.error("ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT", f"output accessor "
                        f"{output_index} has {len(values)} elements for {len(times)} key times "
                        f"({name} needs {per_key} per key)", place)
    tangents = None
    if mode == CUBICSPLINE:
        # Each key stores (in-tangent, value, out-tangent), tangents per second.
        tangents = (values[0::3], values[2::3])
        values = values[1::3]
    if path == "rotation" and mode != CUBICSPLINE:
        values = _unit_quaternions(doc, values, f"accessor {output_index}", "ACCESSOR_NON_UNIT",
                                   _rotation_tolerance(doc, output_index))
    elif path == "rotation":  # raw spline values: normalized after sampling, never zero
        validate.unit_quaternions(values, str(doc.path), None, f"accessor {output_index}",
                                  what="key")
    return times, values, mode, tangents


def _rotation_tolerance(doc: _Document, accessor: int) -> float:
    """How far from unit length a stored rotation may be: quantized ones carry the
    rounding of their type."""
    component = doc.entry("accessors", accessor).get("componentType")
    quantum = {BYTE: 1 / 127, UNSIGNED_BYTE: 1 / 255, SHORT: 1 / 32767,
               UNSIGNED_SHORT: 1 / 65535}.get(component, 0.0)
    return max(1e-3, 2.0 * quantum)


def _resample(times, values, mode, union, is_rotation, tangents):
    """A channel's curve evaluated at the union key times ``union`` (F,): -> values
    (F, n) and, for CUBICSPLINE, (in, out) tangents (F, n) that make the Hermite
    segments between union keys the exact restriction of the original cubic. Times
    outside the channel's keys hold its first or last value (zero tangents there)."""
    last = len(times) - 1
    held = np.clip(np.searchsorted(times, union, side="right") - 1, 0, last)
    if mode == STEP or last == 0:
        constant = np.zeros_like(values[held]) if mode == CUBICSPLINE else None
        return values[held], None if constant is None else (constant, constant)
    index, u = key_interval(times, np.clip(union, times[0], times[-1]))
    a, b = values[index], values[index + 1]
    if mode == LINEAR:
        if is_rotation:
            return quat.slerp(a, b, u), None
        return a + (b - a) * u[:, None], None
    span = (times[index + 1] - times[index])[:, None]
    m0, m1 = tangents[1][index] * span, tangents[0][index + 1] * span
    uu = u[:, None]
    curve = ((2 * uu**3 - 3 * uu**2 + 1) * a + (uu**3 - 2 * uu**2 + uu) * m0
             + (-2 * uu**3 + 3 * uu**2) * b + (uu**3 - uu**2) * m1)
    slope = ((6 * uu**2 - 6 * uu) * a + (3 * uu**2 - 4 * uu + 1) * m0
             + (-6 * uu**2 + 6 * uu) * b + (3 * uu**2 - 2 * uu) * m1) / span
    on_key = times[held] == union
    slope_in = np.where(on_key[:, None], tangents[0][held], slope)
    slope_out = np.where(on_key[:, None], tangents[1][held], slope)
    outside = ((union < times[0]) | (union > times[-1]))[:, None]
    slope_in = np.where(outside | (union == times[0])[:, None] & (union[0] < times[0]), 0.0,
                        slope_in)
    slope_out = np.where(outside | (union == times[-1])[:, None] & (union[-1] > times[-1]),
                         0.0, slope_out)
    return curve, (slope_in, slope_out)


def _unique_clip_names(clips: list[Clip]) -> None:
    seen = set()
    for i, clip in enumerate(clips):
        if clip.name in seen:
            clip.name = f"{clip.name}.{i}"
        seen.add(clip.name)


# ---------------------------------------------------------------- mesh and skin


class _Bones:
    """The bones of the one Skin: each skin's (joint, inverse bind) pairs, concatenated
    once per skin, and a weight-1 bone per rigidly moved node (identity inverse bind)."""

    def __init__(self):
        self.joints: list[int] = []
        self.inverse_bind: list[np.ndarray] = []
        self._skins: dict[int, tuple[int, int]] = {}
        self._rigid: dict[int, int] = {}

    def rigid(self, joint: int) -> tuple[int, int]:
        if joint not in self._rigid:
            self._rigid[joint] = len(self.joints)
            self.joints.append(joint)
            self.inverse_bind.append(np.eye(4)[None])
        return self._rigid[joint], 1

    def skin(self, doc: _Document, index: int, scene: _SceneGraph) -> tuple[int, int]:
        """-> (first bone, bone count) of skin ``index``."""
        if index not in self._skins:
            place = f"skin {index}"
            skin = doc.entry("skins", index)
            joints = _skin_joint_nodes(doc, skin, len(doc.array("nodes")), place)
            ibm = doc.reference(skin, "inverseBindMatrices", "accessors", place, None)
            matrices = (np.repeat(np.eye(4)[None], len(joints), 0) if ibm is None else
                        _inverse_binds(doc, ibm, len(joints), place))
            self._skins[index] = (len(self.joints), len(joints))
            self.joints.extend(scene.joint_of[j] for j in joints)
            self.inverse_bind.append(matrices)
        return self._skins[index]


def _skin_joint_nodes(doc: _Document, skin: dict, node_count: int, place: str) -> list[int]:
    joints = doc.field(skin, "joints", "array", place)
    if not joints:
        raise doc.error("INVALID_VALUE", "skin has no joints", place)
    for joint in joints:
        if not _is_int(joint) or not 0 <= joint < node_count:
            raise doc.error("UNRESOLVED_REFERENCE", f"joint {_short(joint)} is not a node index",
                            place)
    return [int(j) for j in joints]


def _inverse_binds(doc: _Document, accessor: int, count: int, place: str) -> np.ndarray:
    matrices = np.array(doc.accessor(accessor, "inverseBindMatrices", ("MAT4",),
                                     f"{place} inverseBindMatrices"))
    if len(matrices) < count:
        raise doc.error("INVALID_IBM_ACCESSOR_COUNT", f"{len(matrices)} inverse bind matrices "
                        f"for {count} joints", place)
    matrices = matrices[:count]
    if not np.allclose(matrices[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        doc.findings.warn("ACCESSOR_INVALID_IBM", "an inverse bind matrix's last row is not "
                          "(0, 0, 0, 1); it is set so", place)
        matrices[:, 3] = [0.0, 0.0, 0.0, 1.0]
    return validate.inverse_bind_matrices(matrices, str(doc.path), place)


class _MeshBuilder:
    """Vertex blocks and face groups gathered primitive by primitive."""

    def __init__(self):
        self.blocks: list[dict] = []  # vertices, normals, uv, colors, indices, weights
        self.faces: list[np.ndarray] = []
        self.groups: list[MeshGroup] = []
        self.vertex_count = 0
        self.face_count = 0

    def add_block(self, block: dict) -> int:
        offset = self.vertex_count
        self.blocks.append(block)
        self.vertex_count += len(block["vertices"])
        return offset

    def add_faces(self, faces: np.ndarray, group: MeshGroup) -> None:
        group.start, group.stop = self.face_count, self.face_count + len(faces)
        self.faces.append(faces)
        self.groups.append(group)
        self.face_count += len(faces)


def _mesh_and_skin(doc: _Document, scene: _SceneGraph):
    """The one Mesh and Skin of every mesh node of the default scene (node-index order)."""
    nodes = doc.array("nodes")
    bones, builder, textures = _Bones(), _MeshBuilder(), {}
    for n in sorted(n for n in scene.order if "mesh" in nodes[n]):
        place = f"node {n}"
        mesh_index = doc.reference(nodes[n], "mesh", "meshes", place)
        skin_index = doc.reference(nodes[n], "skin", "skins", place, None)
        shared: dict[str, tuple[int, int]] = {}  # attributes -> (vertex offset, count)
        primitives = doc.field(doc.entry("meshes", mesh_index), "primitives", "array",
                               f"mesh {mesh_index}")
        for p, primitive in enumerate(primitives):
            where = f"mesh {mesh_index} primitive {p}"
            if not isinstance(primitive, dict):
                raise doc.error("TYPE_MISMATCH", "primitive must be an object", where)
            attributes = doc.field(primitive, "attributes", "object", where)
            skinned = _is_skinned(doc, skin_index, attributes, n, where)
            key = json.dumps(attributes, sort_keys=True)
            if key not in shared:
                first, count = (bones.skin(doc, skin_index, scene) if skinned
                                else bones.rigid(scene.joint_of[n]))
                block = _vertex_block(doc, attributes, skinned, count, where)
                block["indices"] = block["indices"] + first
                shared[key] = (builder.add_block(block), len(block["vertices"]))
            offset, size = shared[key]
            faces = _faces(doc, primitive, size, where) + offset
            builder.add_faces(faces, _group(doc, primitive, where, textures))
    if not builder.blocks:
        return None, None
    return _assemble(builder, bones)


def _is_skinned(doc: _Document, skin_index, attributes: dict, node: int, where: str) -> bool:
    """Whether a primitive binds to its node's skin; otherwise it moves rigidly with it."""
    if skin_index is not None and "JOINTS_0" not in attributes:
        doc.findings.warn("MESH_PRIMITIVE_NO_JOINTS", "skinned node's primitive has no "
                          "JOINTS_0; drawn rigidly with the node", where)
    elif skin_index is None and "JOINTS_0" in attributes:
        doc.findings.warn("NODE_SKINNED_MESH_WITHOUT_SKIN", f"node {node} has no skin; its "
                          "JOINTS/WEIGHTS are ignored and it moves rigidly", where)
    return skin_index is not None and "JOINTS_0" in attributes


def _vertex_block(doc: _Document, attributes: dict, skinned: bool, bone_count: int,
                  where: str) -> dict:
    """One primitive's vertex attributes, checked to agree in count."""
    def attribute(name, use, types, decode=True):
        index = doc.reference(attributes, name, "accessors", where, None)
        return None if index is None else doc.accessor(index, use, types, f"{where} {name}",
                                                       decode)

    vertices = attribute("POSITION", "POSITION", ("VEC3",))
    if vertices is None:
        raise doc.error("MESH_PRIMITIVE_NO_POSITION", "primitive has no POSITION attribute", where)
    block = {"vertices": vertices, "normals": attribute("NORMAL", "NORMAL", ("VEC3",)),
             "uv": attribute("TEXCOORD_0", "TEXCOORD", ("VEC2",)),
             "colors": attribute("COLOR_0", "COLOR", ("VEC3", "VEC4"))}
    if skinned:
        block["indices"], block["weights"] = _influences(doc, attributes, bone_count, where)
    else:
        block["indices"] = np.zeros((len(vertices), 1), np.int32)
        block["weights"] = np.ones((len(vertices), 1))
    for name, values in block.items():
        if values is not None and len(values) != len(vertices):
            raise doc.error("MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT", f"{name} has {len(values)} "
                            f"elements, POSITION has {len(vertices)}", where)
    return block


def _influences(doc: _Document, attributes: dict, bone_count: int, where: str):
    """All JOINTS_n / WEIGHTS_n sets -> indices (V, 4 * sets) int32, weights (V, 4 * sets)
    summing to 1 per vertex."""
    joint_sets, weight_sets, tolerance = [], [], 2e-3
    while f"JOINTS_{len(joint_sets)}" in attributes:
        n = len(joint_sets)
        if f"WEIGHTS_{n}" not in attributes:
            raise doc.error("MESH_PRIMITIVE_JOINTS_WITHOUT_WEIGHTS", f"JOINTS_{n} has no "
                            f"WEIGHTS_{n}", where)
        joint_index = doc.reference(attributes, f"JOINTS_{n}", "accessors", where)
        weight_index = doc.reference(attributes, f"WEIGHTS_{n}", "accessors", where)
        joint_sets.append(doc.accessor(joint_index, "JOINTS", ("VEC4",), f"{where} JOINTS_{n}",
                                       decode=False))
        weight_sets.append(doc.accessor(weight_index, "WEIGHTS", ("VEC4",),
                                        f"{where} WEIGHTS_{n}"))
        component = doc.entry("accessors", weight_index).get("componentType")
        quantum = {UNSIGNED_BYTE: 1 / 255, UNSIGNED_SHORT: 1 / 65535}.get(component, 0.0)
        tolerance = max(tolerance, 2 * quantum)
    if any(len(s) != len(joint_sets[0]) for s in joint_sets + weight_sets):
        raise doc.error("MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT", "JOINTS_n / WEIGHTS_n counts "
                        "differ", where)
    indices = np.concatenate(joint_sets, axis=1).astype(np.int64)
    weights = np.concatenate(weight_sets, axis=1)
    return validate.skin_weights(indices, weights, bone_count, str(doc.path), doc.findings, where,
                                 tolerance * indices.shape[1] / 4, unused_may_be_out_of_range=True)


def _faces(doc: _Document, primitive: dict, vertex_count: int, where: str) -> np.ndarray:
    """(T, 3) triangles of a primitive (strips and fans unrolled; points and lines have none)."""
    mode = doc.field(primitive, "mode", "int", where, 4)
    index = doc.reference(primitive, "indices", "accessors", where, None)
    if index is None:
        corners = np.arange(vertex_count, dtype=np.int64)
    else:
        corners = doc.accessor(index, "indices", ("SCALAR",), f"{where} indices",
                               decode=False)[:, 0].astype(np.int64)
        if corners.size and corners.max() >= vertex_count:
            bad = int(np.flatnonzero(corners >= vertex_count)[0])
            raise doc.error("ACCESSOR_INDEX_OOB", f"index {bad} is {corners[bad]}, but the "
                            f"primitive has {vertex_count} vertices", f"accessor {index}")
    if mode == 4:
        if len(corners) % 3:
            doc.findings.warn("MESH_PRIMITIVE_INCOMPATIBLE_MODE", f"{len(corners)} indices are not "
                              "a multiple of 3; the rest is dropped", where)
        return corners[: len(corners) // 3 * 3].reshape(-1, 3)
    if mode in (5, 6) and len(corners) >= 3:
        i = np.arange(len(corners) - 2)
        if mode == 5:  # strip: every other triangle flips to keep the winding
            return np.stack([corners[i], corners[i + 1 + i % 2], corners[i + 2 - i % 2]], 1)
        return np.stack([corners[i + 1], corners[i + 2], np.full_like(i, corners[0])], 1)
    if mode not in range(7):
        raise doc.error("VALUE_NOT_IN_LIST", f"unknown primitive mode {mode}", where)
    doc.findings.warn("MESH_PRIMITIVE_NOT_TRIANGLES", f"mode {mode} (points or lines) has no "
                      "triangles to draw", where)
    return np.zeros((0, 3), np.int64)


def _assemble(builder: _MeshBuilder, bones: _Bones):
    blocks = builder.blocks
    vertices = np.concatenate([b["vertices"] for b in blocks])
    faces = np.concatenate(builder.faces).astype(np.int32)
    width = max(b["indices"].shape[1] for b in blocks)
    indices = np.concatenate([_pad(b["indices"], width, 0) for b in blocks])
    weights = np.concatenate([_pad(b["weights"], width, 0.0) for b in blocks])
    computed = None
    if any(b["normals"] is None for b in blocks):
        computed = vertex_normals(vertices, faces)
    normal_parts, start = [], 0
    for b in blocks:
        stop = start + len(b["vertices"])
        normal_parts.append(computed[start:stop] if b["normals"] is None else b["normals"])
        start = stop
    normals = np.concatenate(normal_parts)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = normals / np.where(length > 0, length, 1.0)
    uv = _optional(blocks, "uv", 2, 0.0)
    if uv is not None:
        uv[:, 1] = 1.0 - uv[:, 1]  # glTF's v runs down the image; skincli's runs up (OBJ)
    colors = _optional(blocks, "colors", 4, 1.0)
    mesh = Mesh(vertices, faces, normals, uv, colors, builder.groups)
    skin = Skin(indices, weights, np.array(bones.joints, np.int32),
                np.concatenate(bones.inverse_bind))
    return mesh, skin


def _pad(values: np.ndarray, width: int, fill) -> np.ndarray:
    extra = width - values.shape[1]
    return values if not extra else np.pad(values, ((0, 0), (0, extra)), constant_values=fill)


def _optional(blocks: list[dict], key: str, width: int, fill: float):
    """One attribute over all blocks, or None when no block has it; blocks without it
    (and RGB colours' alpha) are filled with ``fill``."""
    if all(b[key] is None for b in blocks):
        return None
    parts = []
    for b in blocks:
        part = np.full((len(b["vertices"]), width), fill)
        if b[key] is not None:
            part[:, : b[key].shape[1]] = b[key]
        parts.append(part)
    return np.concatenate(parts)


# ---------------------------------------------------------------- materials


def _group(doc: _Document, primitive: dict, where: str, textures: dict) -> MeshGroup:
    material_index = doc.reference(primitive, "material", "materials", where, None)
    if material_index is None:
        return MeshGroup(0, 0)
    place = f"material {material_index}"
    material = doc.entry("materials", material_index)
    pbr = doc.field(material, "pbrMetallicRoughness", "object", place, {})
    color = doc.field(pbr, "baseColorFactor", 4, place, [1.0, 1.0, 1.0, 1.0])
    info = doc.field(pbr, "baseColorTexture", "object", place, None)
    texture = None
    if info is not None:
        texture_index = doc.reference(info, "index", "textures", place)
        if texture_index not in textures:
            textures[texture_index] = _texture(doc, texture_index)
        texture = textures[texture_index]
    name = material.get("name")
    return MeshGroup(0, 0, tuple(float(c) for c in color), texture,
                     name if isinstance(name, str) else "")


def _texture(doc: _Document, index: int) -> np.ndarray | None:
    """A texture's image as (H, W, 3|4) uint8, or None with a warning when it cannot be
    read (the base colour is still drawn)."""
    place = f"texture {index}"
    source = doc.reference(doc.entry("textures", index), "source", "images", place, None)
    if source is None:
        return None
    place = f"image {source}"
    image = doc.entry("images", source)
    try:
        view = doc.reference(image, "bufferView", "bufferViews", place, None)
        if view is not None:
            data, offset, length, _ = doc.buffer_view(view)
            encoded = data[offset: offset + length]
        else:
            encoded = doc.read_uri(doc.field(image, "uri", "string", place), place)
        return _decode_image(encoded)
    except SkincliError as error:
        doc.findings.warn("IMAGE_UNREADABLE", f"texture not drawn: {error.finding.message}", place)
    except Exception as error:  # imageio raises many kinds for a bad image
        doc.findings.warn("IMAGE_UNREADABLE", f"texture not drawn: cannot decode the image "
                          f"({type(error).__name__})", place)
    return None


def _decode_image(encoded: bytes) -> np.ndarray:
    import imageio.v3 as iio

    pixels = np.asarray(iio.imread(encoded))
    if pixels.dtype == np.uint16:
        pixels = (pixels >> 8).astype(np.uint8)
    elif pixels.dtype != np.uint8:
        pixels = np.clip(np.asarray(pixels, float) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.shape[-1] in (1, 2):  # grey (+ alpha) -> RGB(A)
        grey = np.repeat(pixels[..., :1], 3, axis=-1)
        pixels = np.concatenate([grey, pixels[..., 1:]], axis=-1)
    return np.ascontiguousarray(pixels[..., :4])
