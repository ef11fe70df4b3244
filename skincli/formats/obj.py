"""Wavefront OBJ meshes: ``v``, ``vn``, ``vt`` and ``f`` (polygons fanned into triangles).

The vertex order is the file's ``v`` order, which the weights file follows. Normals are
taken from ``vn`` when each vertex uses one normal throughout; otherwise they are
computed from the faces. ``vt`` lines are counted (a corner's texture index must name
one) but texture coordinates are not kept. Every other statement (``mtllib``,
``usemtl``, ``o``, ``g``, ``s``, ``l``, ...) is ignored: a native mesh is one material,
drawn double-sided (OBJ has no such flag).

A regular file (exactly three numbers on each ``v``/``vn`` line, triangles all of one
corner form, positive indices) is read with whole-text regexes and numpy, to the same
mesh; any other file goes to the line-by-line parser, so every error comes from it.
"""

from __future__ import annotations

import re

import numpy as np

from .. import validate
from ..errors import SkincliError
from ..model import Mesh, vertex_normals
from .text import atomic_write_text, read_text

MAX_ELEMENTS = 2**27
NO_INDEX = -(2**62)  # a corner without a texture or normal index ("v" or "v/vt")


# The fast path's grammar. Each pattern takes one whole line, from the "\n" before it (the
# text is "\n" + file) to the next, and no two take the same line, so a file is regular
# when their matches add up to its lines. Other line breaks, which the full parser's
# splitlines() also splits at, are in no pattern: a file with one is declined.
_NUMBER = r"[-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?"  # no inf, nan or 1_0
_INDEX = r"[0-9]{1,10}"  # 0 and too large ones fail the range check: declined
_REST = r"[^\n\r\x0b\x0c\x1c-\x1e\x85\u2028\u2029]*"
_END = r"[ \t]*(?=\n|\Z)"
_XYZ = rf"[ \t]+({_NUMBER}[ \t]+{_NUMBER}[ \t]+{_NUMBER}){_END}"  # a 4th number: declined
_V_LINE = re.compile(rf"\nv{_XYZ}")
_VN_LINE = re.compile(rf"\nvn{_XYZ}")
_VT_LINE = re.compile(rf"\nvt(?:[ \t#]{_REST})?(?=\n|\Z)")
# Blank lines, comments and statements the full parser ignores too.
_SKIPPED_LINE = re.compile(rf"\n[ \t]*(?:#{_REST}|(?:mtllib|usemtl|o|g|s|l|p)(?:[ \t#]{_REST})?)?"
                           r"(?=\n|\Z)")
_FIRST_CORNER = re.compile(r"\nf[ \t]+([0-9/]+)")
# A corner's form, its numbers written 1 -> the kinds of line they index.
_CORNER_FORMS = {"1": ("v",), "1/1": ("v", "vt"), "1//1": ("v", "vn"), "1/1/1": ("v", "vt", "vn")}


def _face_line(form: str) -> re.Pattern:
    corner = form.replace("1", _INDEX)
    return re.compile(rf"\nf[ \t]+({corner}[ \t]+{corner}[ \t]+{corner}){_END}")


_F_LINES = {form: _face_line(form) for form in _CORNER_FORMS}  # triangles only: a quad declines


def read_obj(path) -> Mesh:
    text = read_text(path)
    mesh = _read_regular(text)
    return mesh if mesh is not None else _read_any(text, path)


def _read_regular(text: str) -> Mesh | None:
    """The mesh of a regular file, the one the full parser reads; None for any other file
    (including every one with an error, which the full parser then reports)."""
    text = "\n" + (text.replace("\r\n", "\n") if "\r" in text else text)
    first = _FIRST_CORNER.search(text)
    form = re.sub("[0-9]+", "1", first.group(1)) if first else None
    if form not in _CORNER_FORMS:
        return None
    v, vn, f = (p.findall(text) for p in (_V_LINE, _VN_LINE, _F_LINES[form]))
    counts = {"v": len(v), "vt": len(_VT_LINE.findall(text)), "vn": len(vn)}
    lines = len(v) + len(vn) + counts["vt"] + len(f) + len(_SKIPPED_LINE.findall(text))
    if lines != text.count("\n") or not v or not f or max(len(v), len(f)) > MAX_ELEMENTS:
        return None
    vertices = _numbers(v, np.float64).reshape(-1, 3)
    if not np.all(np.abs(vertices) <= validate.MAX_MAGNITUDE):  # 1e999 (inf), 1e101: errors
        return None
    slots = _CORNER_FORMS[form]
    indices = _numbers(f, np.int64).reshape(len(f), 3, len(slots)) - 1
    corners = dict(zip(slots, np.moveaxis(indices, 2, 0)))
    if any(c.min() < 0 or c.max() >= counts[kind] for kind, c in corners.items()):
        return None
    faces = np.ascontiguousarray(corners["v"])
    face_normals = corners.get("vn", np.full(faces.shape, NO_INDEX, np.int64))
    normals = _numbers(vn, np.float64).reshape(-1, 3)
    return Mesh(vertices, faces.astype(np.int32), _normals(vertices, faces, normals, face_normals))


def _numbers(fields: list[str], dtype) -> np.ndarray:
    # np.array of str parses each with float() / int(): the full parser's values, bit for bit
    return np.array(" ".join(fields).replace("/", " ").split(), dtype=dtype)


def _read_any(text: str, path) -> Mesh:
    """Any file the format allows; for any other, the error naming its line."""
    counts = {"v": 0, "vt": 0, "vn": 0}
    positions, normals, faces = [], [], []
    corners = {"vt": [], "vn": []}  # per triangle: the corners' vt / vn indices or NO_INDEX
    vertex_lines, face_lines = [], []
    for line_no, raw in enumerate(text.splitlines(), start=1):
        fields = raw.split("#", 1)[0].split()
        if not fields:
            continue
        kind = fields[0]
        try:
            if kind in counts:
                counts[kind] += 1
            if kind in ("v", "vn"):
                if len(fields) < 4:
                    raise ValueError("fewer than 3 numbers")
                # x y z; more numbers (a w, or a vertex colour) are not read
                (positions if kind == "v" else normals).append([_number(x) for x in fields[1:4]])
                if kind == "v":
                    vertex_lines.append(line_no)
            elif kind == "f":
                v, t, n = _face_corners(fields[1:], counts, path, line_no)
                for i in range(1, len(v) - 1):
                    faces.append((v[0], v[i], v[i + 1]))
                    corners["vt"].append((t[0], t[i], t[i + 1]))
                    corners["vn"].append((n[0], n[i], n[i + 1]))
                    face_lines.append(line_no)
        except (ValueError, IndexError):
            raise SkincliError(f"malformed {kind!r} line", path, f"line {line_no}",
                               "MESH_SYNTAX") from None
        if len(positions) > MAX_ELEMENTS or len(faces) > MAX_ELEMENTS:
            raise SkincliError("too many elements to be real", path, f"line {line_no}",
                               "FILE_SIZE_LIMIT")
    if not positions or not faces:
        raise SkincliError("no vertices or no faces", path, code="MESH_EMPTY")
    vertices = validate.finite(np.array(positions, dtype=np.float64), path,
                               lambda v: f"line {vertex_lines[v]}", "vertex position")
    faces = np.array(faces, dtype=np.int64)
    _check_indices(faces, len(vertices), "vertex", "v", path, face_lines)
    for kind, indices in corners.items():
        _check_indices(np.array(indices, np.int64), counts[kind], kind, kind, path, face_lines,
                       absent=NO_INDEX)
    return Mesh(vertices, faces.astype(np.int32),
                _normals(vertices, faces, normals, np.array(corners["vn"], np.int64)))


def _check_indices(indices, count: int, what: str, kind: str, path, face_lines, absent=None):
    """Every (triangle, corner) index within the file's ``count`` ``kind`` lines; an
    error names the line of the first face that is not (``absent``: the mark of a corner
    without this index)."""
    given = indices != absent if absent is not None else np.ones(indices.shape, bool)
    bad = given & ((indices < 0) | (indices >= count))
    if bad.any():
        triangle = int(np.argwhere(bad)[0, 0])
        raise SkincliError(f"face uses a {what} that does not exist (the file has {count} "
                           f"{kind} lines)", path, f"line {face_lines[triangle]}", "MESH_INDEX_OOB")


def _number(word: str) -> float:
    if "_" in word:  # float() reads "1_0" as 10: not a number of the OBJ grammar
        raise ValueError(word)
    return float(word)


def _face_corners(corners: list[str], counts: dict, path, line_no: int):
    """An ``f`` line's corners ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn`` -> 0-based
    (vertex, texture, normal) index lists, NO_INDEX where a corner gives none. A
    negative index counts back from the lines read so far."""
    if len(corners) < 3:
        raise SkincliError("face with fewer than 3 corners", path, f"line {line_no}",
                           "MESH_SYNTAX")
    parts = [corner.split("/") for corner in corners]
    if any(len(p) > 3 or not p[0] for p in parts):
        raise ValueError("malformed corner")

    def column(slot, kind):
        return [_index(p[slot], counts[kind]) if len(p) > slot and p[slot] else NO_INDEX
                for p in parts]

    return column(0, "v"), column(1, "vt"), column(2, "vn")


def _index(word: str, count: int) -> int:
    i = int(word)
    if abs(i) > MAX_ELEMENTS:
        raise ValueError("index too large to be real")
    if i == 0:
        raise ValueError("OBJ indices start at 1")
    return i - 1 if i > 0 else count + i  # OBJ counts from 1; negative counts back


def _normals(vertices, faces, normals, face_normals):
    """Per-vertex normals from vn when they are consistent, else from the geometry."""
    if len(normals) and face_normals.min() >= 0:
        per_vertex = np.full(len(vertices), -1, np.int64)
        per_vertex[faces.ravel()] = face_normals.ravel()
        consistent = np.array_equal(per_vertex[faces.ravel()], face_normals.ravel())
        if consistent and per_vertex.min() >= 0 and face_normals.max() < len(normals):
            n = np.array(normals, dtype=np.float64)[per_vertex]
            with np.errstate(over="ignore"):
                length = np.linalg.norm(n, axis=1, keepdims=True)
            if np.all(np.isfinite(length)) and np.all(length > 0):
                # Unit normals keep their exact bits, so a written mesh reads back equal.
                return np.where(np.abs(length - 1.0) > 1e-12, n / length, n)
    return vertex_normals(vertices, faces.astype(np.int32))


def write_obj(path, mesh: Mesh) -> None:
    lines = ["# skincli mesh: vertex order is the skin's vertex order"]
    lines += [f"v {x!r} {y!r} {z!r}" for x, y, z in mesh.vertices.tolist()]
    lines += [f"vn {x!r} {y!r} {z!r}" for x, y, z in mesh.normals.tolist()]
    lines += [f"f {a}//{a} {b}//{b} {c}//{c}" for a, b, c in (mesh.faces + 1).tolist()]
    atomic_write_text(path, "\n".join(lines) + "\n")
