"""Wavefront OBJ meshes: ``v``, ``vn``, ``vt`` and ``f`` (polygons fanned into triangles).

The vertex order is the file's ``v`` order, which the weights file follows. Normals are
taken from ``vn`` when each vertex uses one normal throughout; otherwise they are
computed from the faces.
"""

from __future__ import annotations

import numpy as np

from .. import validate
from ..errors import SkincliError
from ..model import Mesh, vertex_normals
from .text import atomic_write_text, read_text

MAX_ELEMENTS = 2**27


def read_obj(path) -> Mesh:
    text = read_text(path)
    positions, normals, faces, face_normals = [], [], [], []
    vertex_lines, face_lines = [], []
    for line_no, raw in enumerate(text.splitlines(), start=1):
        fields = raw.split("#", 1)[0].split()
        if not fields:
            continue
        kind = fields[0]
        try:
            if kind in ("v", "vn"):
                if len(fields) < 4:
                    raise ValueError("fewer than 3 numbers")
                (positions if kind == "v" else normals).append([float(x) for x in fields[1:4]])
                if kind == "v":
                    vertex_lines.append(line_no)
            elif kind == "f":
                corners = [c.split("/") for c in fields[1:]]
                if len(corners) < 3:
                    raise SkincliError("face with fewer than 3 corners", path, f"line {line_no}",
                                       "MESH_SYNTAX")
                v = [_index(c[0], len(positions)) for c in corners]
                n = [_index(c[2], len(normals)) if len(c) > 2 and c[2] else -1 for c in corners]
                for i in range(1, len(v) - 1):
                    faces.append((v[0], v[i], v[i + 1]))
                    face_normals.append((n[0], n[i], n[i + 1]))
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
    if faces.min() < 0 or faces.max() >= len(vertices):
        bad = int(np.argwhere((faces < 0) | (faces >= len(vertices)))[0, 0])
        raise SkincliError(f"face uses a vertex that does not exist (the file has "
                           f"{len(vertices)})", path, f"line {face_lines[bad]}", "MESH_INDEX_OOB")
    return Mesh(vertices, faces.astype(np.int32), _normals(vertices, faces, normals, face_normals))


def _index(word: str, count: int) -> int:
    i = int(word)
    if abs(i) > MAX_ELEMENTS:
        raise ValueError("index too large to be real")
    return i - 1 if i > 0 else count + i  # OBJ counts from 1; negative counts back


def _normals(vertices, faces, normals, face_normals):
    """Per-vertex normals from vn when they are consistent, else from the geometry."""
    face_normals = np.array(face_normals, dtype=np.int64)
    if normals and face_normals.min() >= 0:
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
