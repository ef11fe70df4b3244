"""A parsed glTF document: typed field access, buffers, URIs, buffer views, accessors.

:class:`_Document` wraps the JSON root and the GLB BIN chunk. Every value the reader
uses goes through it: a field is checked to be of its kind, a reference to be a valid
index, a buffer to hold the bytes its byteLength declares, a bufferView to lie inside
its buffer, and an accessor (:meth:`_Document.accessor`) to have a format allowed for its
use and its elements to lie inside its bufferView, aligned, and finite once decoded,
before numpy views the bytes. Every problem raises a SkincliError naming the file, the
place and a glTF-Validator code; repairs are warnings on ``findings``.

URIs are ``data:`` (base64) or files beside the model; :func:`file_uri_path` is the one
rule for which file a URI names, and none outside the model's folder is ever opened.
"""

from __future__ import annotations

import base64
import binascii
import json
import posixpath
from pathlib import Path
from urllib.parse import unquote

import numpy as np

from ...errors import Findings, SkincliError
from .constants import (ACCESSOR_SHAPES, COMPONENT_DTYPES, COMPONENT_NAMES, FORMATS,
                        MAX_ACCESSOR_COUNT, MAX_BUFFER_BYTES, MAX_ZERO_FILLED, SPARSE_INDEX_TYPES,
                        UNSUPPORTED_EXTENSIONS)

_REQUIRED = object()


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


# kind of field -> (test of a value, what a message says it must be)
_FIELD_KINDS = {
    "index": (lambda v: _is_int(v) and v >= 0, "a non-negative integer"),
    "int": (_is_int, "an integer"), "number": (_is_number, "a number"),
    "string": (lambda v: isinstance(v, str), "a string"),
    "object": (lambda v: isinstance(v, dict), "an object"),
    "array": (lambda v: isinstance(v, list), "an array"),
    "bool": (lambda v: isinstance(v, bool), "a bool"),
}
_SINGULAR = {"accessors": "accessor", "bufferViews": "bufferView", "buffers": "buffer",
             "nodes": "node", "meshes": "mesh", "skins": "skin", "animations": "animation",
             "materials": "material", "textures": "texture", "images": "image",
             "scenes": "scene", "samplers": "sampler", "cameras": "camera"}


def _has_scheme(uri: str) -> bool:
    return ":" in uri.split("/")[0]


def file_uri_path(folder: Path, uri: str) -> Path | None:
    """The file that a URI other than ``data:`` names: percent-escapes decoded,
    backslashes read as "/", relative to ``folder``. None for a URI with a scheme
    (http:, file:, ...), an absolute path, or one that climbs out of ``folder``."""
    if _has_scheme(uri):
        return None
    relative = unquote(uri)
    normal = posixpath.normpath(relative.replace("\\", "/"))
    if relative.startswith(("/", "\\")) or normal == ".." or normal.startswith("../"):
        return None
    return folder / normal


def _decode(values: np.ndarray, component: int, normalized: bool) -> np.ndarray:
    """Stored components -> float64; normalized integers as the spec maps them
    (unsigned c / (2^n - 1), signed max(c / (2^(n-1) - 1), -1))."""
    if not normalized:
        return values.astype(np.float64)
    info = np.iinfo(values.dtype)
    decoded = values.astype(np.float64) / info.max
    return np.maximum(decoded, -1.0) if info.min < 0 else decoded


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
        if isinstance(kind, int):
            ok = isinstance(value, list) and len(value) == kind and all(map(_is_number, value))
            expected = f"an array of {kind} numbers"
        else:
            test, expected = _FIELD_KINDS[kind]
            ok = test(value)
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

    # ------------------------------------------------------------ buffers and URIs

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
            return self._read_data_uri(uri, place, expected_size)
        return self._read_file_uri(uri, place, expected_size)

    def _read_data_uri(self, uri: str, place: str, expected_size: int | None) -> bytes:
        header, comma, payload = uri.partition(",")
        if not comma or not header.endswith(";base64"):
            raise self.error("INVALID_URI", "malformed data: URI (expected "
                             "'data:<type>;base64,<data>')", place)
        # Refused before decoding: base64 is 4 characters per 3 bytes.
        if expected_size is not None and len(payload) * 3 // 4 > expected_size + 3 + 2**20:
            raise self.error("BUFFER_BYTE_LENGTH_MISMATCH", "data: URI is much longer than "
                             f"byteLength {expected_size}", place)
        try:
            return base64.b64decode(payload, validate=True)
        except (binascii.Error, ValueError):
            raise self.error("INVALID_URI", "data: URI holds invalid base64", place) from None

    def _read_file_uri(self, uri: str, place: str, expected_size: int | None) -> bytes:
        target = file_uri_path(self.path.parent, uri)
        if target is None and _has_scheme(uri):
            raise self.error("INVALID_URI", f"URI {uri!r}: only relative file names and data: "
                             "URIs are supported", place)
        if target is None:
            raise self.error("URI_OUTSIDE_FOLDER", f"URI {uri!r} points outside the model's "
                             "folder", place)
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
                 decode: bool = True, cache: bool = True) -> np.ndarray:
        """Accessor ``index`` as a read-only array (count, n) or (count, n, n) for
        matrices, checked against the formats allowed for ``use`` (a FORMATS key) and
        ``types``. ``decode``: floats (normalized integers mapped to [0, 1] / [-1, 1]);
        otherwise the integers as stored. ``cache``: keep the array for the next use of
        the accessor (False for big ones the caller only condenses, morph offsets)."""
        key = (index, use, types, decode)  # the checks depend on the use, so does the cache
        if key in self._accessors:
            return self._accessors[key]
        values = self._read_accessor(index, use, types, place, decode)
        values.flags.writeable = False
        if cache:
            self._accessors[key] = values
        return values

    def _read_accessor(self, index, use, types, place, decode) -> np.ndarray:
        where = f"accessor {index}"
        accessor = self.entry("accessors", index)
        component, kind, normalized, count = self._accessor_format(accessor, use, types, place,
                                                                   where)
        columns, rows = ACCESSOR_SHAPES[kind]
        values = self._stored_elements(accessor, count, component, columns, rows, where)
        if "sparse" in accessor:
            values = self._apply_sparse(accessor, values, component, where)
        values = np.swapaxes(values, 1, 2) if columns > 1 else values[:, 0, :]
        if not decode:
            return values
        values = _decode(values, component, normalized)
        bad = ~np.isfinite(values)
        if bad.any():
            element = int(np.argwhere(bad)[0, 0])
            raise self.error("ACCESSOR_NON_FINITE", f"element {element} is NaN or infinite", where)
        return values

    def _accessor_format(self, accessor: dict, use: str, types: tuple[str, ...], place: str,
                         where: str) -> tuple[int, str, bool, int]:
        """-> (componentType, type, normalized, count), checked against ``use`` and ``types``."""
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
        return component, kind, normalized, count

    def _stored_elements(self, accessor: dict, count: int, component: int, columns: int,
                         rows: int, where: str) -> np.ndarray:
        """(count, columns, rows) as stored, before sparse substitution: the bufferView's
        elements, or zeros for an accessor without one."""
        view = self.reference(accessor, "bufferView", "bufferViews", where, None)
        if view is None:
            if count * columns * rows > MAX_ZERO_FILLED:
                raise self.error("FILE_SIZE_LIMIT", f"count {count} is too large to be real", where)
            return np.zeros((count, columns, rows), COMPONENT_DTYPES[component])
        offset = self.field(accessor, "byteOffset", "index", where, 0)
        return self._view_elements(view, offset, count, component, columns, rows, where)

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
        """``values`` with the sparse elements substituted (a copy)."""
        place = f"{where} sparse"
        sparse = self.field(accessor, "sparse", "object", where)
        count = self.field(sparse, "count", "index", place)
        indices_info = self.field(sparse, "indices", "object", place)
        values_info = self.field(sparse, "values", "object", place)
        if not 1 <= count <= len(values):
            raise self.error("ACCESSOR_SPARSE_COUNT_OUT_OF_RANGE", f"sparse count {count} is not "
                             f"in 1..{len(values)}", place)
        indices = self._sparse_indices(indices_info, count, len(values), place)
        replaced = self._view_elements(
            self.reference(values_info, "bufferView", "bufferViews", place),
            self.field(values_info, "byteOffset", "index", place, 0), count, component,
            values.shape[1], values.shape[2], place)
        values = values.copy()
        values[indices] = replaced
        return values

    def _sparse_indices(self, info: dict, count: int, element_count: int,
                        place: str) -> np.ndarray:
        """(count,) int64 element indices, strictly increasing, each below element_count."""
        index_type = self.field(info, "componentType", "int", place)
        if index_type not in SPARSE_INDEX_TYPES:
            raise self.error("ACCESSOR_INVALID_FORMAT", "sparse indices must be UNSIGNED_BYTE, "
                             "UNSIGNED_SHORT or UNSIGNED_INT", place)
        indices = self._view_elements(
            self.reference(info, "bufferView", "bufferViews", place),
            self.field(info, "byteOffset", "index", place, 0), count, index_type, 1, 1,
            place).ravel().astype(np.int64)
        if np.any(np.diff(indices) <= 0):
            raise self.error("ACCESSOR_SPARSE_INDICES_NON_INCREASING", "sparse indices must "
                             "strictly increase", place)
        if indices[-1] >= element_count:
            raise self.error("ACCESSOR_SPARSE_INDEX_OOB", f"sparse index {indices[-1]} is past "
                             f"the accessor's {element_count} elements", place)
        return indices
