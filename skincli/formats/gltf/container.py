"""The glTF container: a file's bytes -> (JSON root object, GLB BIN chunk or None).

A GLB is recognized by its content (it starts with the magic "glTF"), whatever its name;
anything else is read as .gltf JSON text, unless it is named .glb and does not even
start with "{". Checked here, each with its glTF-Validator code: the 12-byte header
(version 2, total length equal to the file's), every chunk header and length, one JSON
chunk first and at most one BIN chunk after it, UTF-8 text (a byte-order mark allowed),
JSON syntax (NaN and Infinity refused) and an object at the root. Nothing past the root's
type is looked at: that is :class:`~.document._Document`'s work.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

from ...errors import SkincliError
from ..text import read_bytes
from .constants import (CHUNK_BIN, CHUNK_HEADER_BYTES, CHUNK_JSON, GLB_HEADER_BYTES, GLB_MAGIC,
                        GLB_VERSION)


def parse_container(path: Path) -> tuple[dict, bytes | None]:
    """-> (JSON root dict, GLB BIN chunk bytes or None), from the file's content: a GLB
    starts with the magic "glTF", a .gltf with "{"."""
    data = read_bytes(path)
    if data[:4] == GLB_MAGIC:
        return _parse_glb(data, path)
    if path.suffix.lower() == ".glb" and not data.lstrip()[:1] == b"{":
        raise SkincliError(f"not a GLB file: the first 4 bytes are {data[:4]!r}, expected "
                           "b'glTF'", path, code="GLB_INVALID_MAGIC")
    return _parse_json(data, path, ""), None


def _parse_glb(data: bytes, path: Path) -> tuple[dict, bytes | None]:
    length = _glb_length(data, path)
    chunks = _glb_chunks(data, length, path)
    if not chunks or chunks[0][0] != CHUNK_JSON:
        raise SkincliError("the first GLB chunk must be JSON", path,
                           code="GLB_UNEXPECTED_FIRST_CHUNK")
    binary = _bin_chunk(chunks[1:], path)  # its errors come before the JSON's
    return _parse_json(chunks[0][1], path, "JSON chunk "), binary


def _glb_length(data: bytes, path: Path) -> int:
    """The total length the 12-byte header declares, checked against the file's."""
    if len(data) < GLB_HEADER_BYTES:
        raise SkincliError(f"file ends inside the {GLB_HEADER_BYTES}-byte GLB header", path,
                           code="GLB_UNEXPECTED_END_OF_HEADER")
    _, version, length = struct.unpack_from("<4sII", data)
    if version != GLB_VERSION:
        raise SkincliError(f"GLB version {version}; this reader reads glTF 2.0 (version "
                           f"{GLB_VERSION})", path, code="GLB_INVALID_VERSION")
    if length != len(data):
        what = "truncated" if length > len(data) else "longer than its header says"
        raise SkincliError(f"file is {what}: the GLB header says {length} bytes, the file has "
                           f"{len(data)}", path, code="GLB_LENGTH_MISMATCH")
    return length


def _glb_chunks(data: bytes, length: int, path: Path) -> list[tuple[int, bytes, int]]:
    """-> [(chunk type, payload, byte offset of its header)], in file order."""
    chunks, offset = [], GLB_HEADER_BYTES
    while offset < length:
        if offset + CHUNK_HEADER_BYTES > length:
            raise SkincliError(f"file ends inside a chunk header at byte {offset}", path,
                               code="GLB_UNEXPECTED_END_OF_CHUNK_HEADER")
        size, kind = struct.unpack_from("<II", data, offset)
        start = offset + CHUNK_HEADER_BYTES
        if start + size > length:
            raise SkincliError(f"chunk at byte {offset} claims {size} bytes, past the end of the "
                               "file", path, code="GLB_CHUNK_TOO_BIG")
        chunks.append((kind, data[start: start + size], offset))
        offset = start + size + (-size % 4)  # tolerate a missing last padding
    return chunks


def _bin_chunk(chunks: list[tuple[int, bytes, int]], path: Path) -> bytes | None:
    """The one BIN chunk among those after the JSON chunk (unknown chunk types skipped)."""
    binary = None
    for kind, payload, at in chunks:
        if kind == CHUNK_BIN:
            if binary is not None:
                raise SkincliError(f"second BIN chunk at byte {at}", path, code="GLB_DUPLICATE_CHUNK")
            binary = payload
        elif kind == CHUNK_JSON:
            raise SkincliError(f"second JSON chunk at byte {at}", path, code="GLB_DUPLICATE_CHUNK")
    return binary


def _reject_constant(name):
    raise ValueError(f"{name} is not valid JSON")


def _parse_json(data: bytes, path: Path, where: str) -> dict:
    """UTF-8 JSON text (``where`` names the GLB chunk in messages) -> its root object."""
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
