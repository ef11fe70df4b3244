"""Export: a rig's skinned vertices at chosen times, as files.

The frames come from the one frame path (``frames.Poser``), chunk by chunk, so any
number of frames fits in memory. A rig without a mesh (BVH) exports its global joint
positions as the vertices, in skeleton order, with no faces; its bones (parent, child)
become the line elements of OBJ/PLY files.

Writers, chosen by the output's extension, all write through ``skincli.files`` (a
temporary file renamed into place), so nothing half-written ever has the final name:

- ``.npz``: every frame in one file (``npz_header`` and ``write_npz`` give the fields),
  positions streamed chunk by chunk;
- ``.obj`` / ``.ply``: one file per frame, named by a printf-style pattern
  (``out/%04d.obj``, counted from 0); PLY is binary little-endian;
- ``.glb``: the whole rig, by ``skincli.formats.gltf.write_glb``.
"""

from __future__ import annotations

import re
import zipfile
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path

import numpy as np

from .errors import SkincliError
from .files import atomic_stream, staged_files, temporary_beside

FORMATS = (".npz", ".obj", ".ply", ".glb")
PER_FRAME_FORMATS = (".obj", ".ply")
_CONVERSION = re.compile(r"%[-+ #0]*\d*(?:\.\d+)?[a-zA-Z]")


def vertex_count(rig) -> int:
    return rig.mesh.vertex_count if rig.mesh is not None else rig.skeleton.joint_count


def faces(rig) -> np.ndarray:
    """(F, 3) int32 triangles; (0, 3) for a skeleton-only rig."""
    if rig.mesh is None:
        return np.zeros((0, 3), np.int32)
    return rig.mesh.faces.astype(np.int32)


def bones(rig) -> np.ndarray:
    """(E, 2) int32 (parent, child) vertex pairs of a skeleton-only rig; (0, 2) with a mesh."""
    if rig.mesh is not None:
        return np.zeros((0, 2), np.int32)
    parents = rig.skeleton.parents
    children = np.flatnonzero(parents >= 0)
    return np.stack([parents[children], children], axis=1).astype(np.int32)


def exported(frames):
    """The vertices a chunk exports: the skinned mesh, or the joints without a mesh."""
    return frames.positions if frames.positions is not None else frames.joints


# ---------------------------------------------------------------- output paths


def output_format(output) -> str:
    """The lower-case extension of OUT, refused unless skincli can write it."""
    suffix = Path(str(output)).suffix.lower()
    if suffix not in FORMATS:
        raise SkincliError(f"unknown output type {suffix or '(none)'!r}: use "
                           + ", ".join(FORMATS), output, code="OUTPUT_FORMAT")
    return suffix


def output_paths(output, count: int) -> list[Path]:
    """The file of each of ``count`` frames. Per-frame formats take a printf-style
    pattern with one integer field (``out/%04d.obj`` -> out/0000.obj, out/0001.obj, ...);
    a plain name is accepted for one frame. Other formats write one file, as named."""
    output = str(output)
    if Path(output).suffix.lower() not in PER_FRAME_FORMATS:
        return [Path(output)]
    fields = _CONVERSION.findall(output.replace("%%", ""))
    if not fields:
        if count == 1:
            return [Path(output)]
        plain = Path(output)
        example = plain.with_name(f"{plain.stem}_%04d{plain.suffix}")
        raise SkincliError(f"{count} frames need a numbered name such as {str(example)!r}",
                           output, code="OUTPUT_PATTERN")
    if len(fields) != 1 or fields[0][-1] not in "diu":
        raise SkincliError("the name pattern needs exactly one integer field such as %04d "
                           "(write %% for a literal %)", output, code="OUTPUT_PATTERN")
    return [Path(output % index) for index in range(count)]


# ---------------------------------------------------------------- writers


def npz_header(rig, times: np.ndarray, animation_name: str, method: str) -> dict:
    """The fields of an ``.npz`` export besides positions and joints: times (T,), faces
    (F, 3) int32, joint_names (J,) str, joint_parents (J,) int32, animation_name and method
    (0-d str; method "joints" for a rig without a mesh)."""
    return {
        "times": times,
        "faces": faces(rig),
        "joint_names": np.array(rig.skeleton.names, dtype=str),
        "joint_parents": rig.skeleton.parents.astype(np.int32),
        "animation_name": np.array(animation_name),
        "method": np.array(method if rig.mesh is not None else "joints"),
    }


def write_npz(path, rig, times, chunks: Iterable, animation_name: str, method: str,
              advance: Callable[[int], None] | None = None) -> None:
    """An ``.npz`` that ``np.load`` reads: the header fields, positions (T, V, 3)
    float64 streamed into the archive chunk by chunk (``chunks``: ``frames.Frames`` of
    these times, in order), so memory stays at one chunk whatever the number of frames,
    and joints (T, J, 3). ``advance(n)`` is called after each chunk."""
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    header = npz_header(rig, times, animation_name, method)
    joints = np.empty((len(times), rig.skeleton.joint_count, 3))
    with atomic_stream(path) as stream, zipfile.ZipFile(stream, "w", allowZip64=True) as archive:
        for name, array in header.items():
            _write_npy(archive, name, array)
        shape = (len(times), vertex_count(rig), 3)
        with archive.open("positions.npy", "w", force_zip64=True) as entry:
            np.lib.format.write_array_header_1_0(entry, {"descr": "<f8", "fortran_order": False,
                                                         "shape": shape})
            for frames in chunks:
                entry.write(np.ascontiguousarray(exported(frames), dtype="<f8").tobytes())
                joints[frames.start:frames.start + len(frames)] = frames.joints
                if advance:
                    advance(len(frames))
        _write_npy(archive, "joints", joints)


def _write_npy(archive: zipfile.ZipFile, name: str, array: np.ndarray) -> None:
    with archive.open(f"{name}.npy", "w", force_zip64=True) as entry:
        np.lib.format.write_array(entry, np.asarray(array), allow_pickle=False)


def obj_bytes(positions: np.ndarray, normals: np.ndarray | None, triangles: np.ndarray,
              lines: np.ndarray, comment: str = "") -> bytes:
    """A Wavefront OBJ of one frame: positions (V, 3) at full float64 precision (shortest
    round-trip text), normals (V, 3) or None, triangles (F, 3), lines (E, 2) 0-based."""
    parts = [f"# {comment}\n" if comment else ""]
    parts.append(("v %r %r %r\n" * len(positions)) % tuple(positions.ravel().tolist()))
    corners = triangles + 1
    if normals is not None:
        parts.append(("vn %r %r %r\n" * len(normals)) % tuple(normals.ravel().tolist()))
        parts.append(("f %d//%d %d//%d %d//%d\n" * len(corners))
                     % tuple(np.repeat(corners, 2, axis=1).ravel().tolist()))
    else:
        parts.append(("f %d %d %d\n" * len(corners)) % tuple(corners.ravel().tolist()))
    parts.append(("l %d %d\n" * len(lines)) % tuple((lines + 1).ravel().tolist()))
    return "".join(parts).encode("ascii")


def ply_bytes(positions: np.ndarray, normals: np.ndarray | None, triangles: np.ndarray,
              lines: np.ndarray, comment: str = "") -> bytes:
    """A binary little-endian PLY of one frame: double x y z, float nx ny nz when
    normals are given, triangles as 'face' and lines (E, 2) as 'edge' elements."""
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if normals is not None:
        fields += [("nx", "<f4"), ("ny", "<f4"), ("nz", "<f4")]
    vertices = np.empty(len(positions), dtype=fields)
    for axis, name in enumerate("xyz"):
        vertices[name] = positions[:, axis]
        if normals is not None:
            vertices["n" + name] = normals[:, axis]
    header = ["ply", "format binary_little_endian 1.0"]
    header += [f"comment {comment}"] if comment else []
    header += [f"element vertex {len(positions)}"]
    header += [f"property {'double' if kind == '<f8' else 'float'} {name}" for name, kind in fields]
    body = [vertices.tobytes()]
    if len(triangles):
        face_rows = np.empty(len(triangles), dtype=[("count", "u1"), ("corners", "<i4", (3,))])
        face_rows["count"] = 3
        face_rows["corners"] = triangles
        header += [f"element face {len(triangles)}", "property list uchar int vertex_indices"]
        body.append(face_rows.tobytes())
    if len(lines):
        header += [f"element edge {len(lines)}", "property int vertex1", "property int vertex2"]
        body.append(np.ascontiguousarray(lines, dtype="<i4").tobytes())
    header.append("end_header")
    return ("\n".join(header) + "\n").encode("ascii") + b"".join(body)


def frame_file_bytes(poser, times, paths: list[Path], first: int = 0) -> Iterator[bytes]:
    """The contents of each time's OBJ or PLY file (the format from its path's
    extension), in order; ``first``: the frame number of times[0], which the files'
    comments give. ``paths`` are the files of these times."""
    encode = {".obj": obj_bytes, ".ply": ply_bytes}
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    triangles, lines = faces(poser.rig), bones(poser.rig)
    for frames in poser.chunks(times, normals=poser.rig.mesh is not None):
        for offset in range(len(frames)):
            index = frames.start + offset
            comment = f"skincli export: frame {first + index}, t = {float(times[index])!r} s"
            normals = None if frames.normals is None else frames.normals[offset]
            yield encode[paths[index].suffix.lower()](exported(frames)[offset], normals,
                                                      triangles, lines, comment)


def write_frame_files(paths: list[Path], files: Iterable[bytes],
                      advance: Callable[[int], None] | None = None) -> None:
    """One OBJ or PLY file per path with the given contents, all renamed into place once
    the last is written (``files.staged_files``)."""
    with staged_files() as write:
        for path, data in zip(paths, files):
            write(path, data)
            if advance:
                advance(1)


def write_glb_file(rig, path) -> None:
    """The whole rig as glTF 2.0 binary, written under a temporary name and renamed,
    whatever the writer does itself."""
    import os

    from .formats.gltf import write_glb

    path = Path(path)
    temporary = temporary_beside(path, ".glb")
    try:
        write_glb(rig, temporary)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
