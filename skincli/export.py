"""Export: a rig's skinned vertices at chosen times, as arrays and as files.

The pure part samples and skins frames in chunks whose size bounds the memory of the
skinning temporaries, so any number of frames fits. A rig without a mesh (BVH) exports
its global joint positions as the vertices, in skeleton order, with no faces; its bones
(parent, child) become the line elements of OBJ/PLY files.

Writers, chosen by the output's extension, all write through a temporary file renamed
into place, so nothing half-written ever has the final name:

- ``.npz``: every frame in one file (see :func:`export_arrays` for the fields),
  streamed chunk by chunk;
- ``.obj`` / ``.ply``: one file per frame, named by a printf-style pattern
  (``out/%04d.obj``, counted from 0); PLY is binary little-endian;
- ``.glb``: the whole rig, delegated to ``skincli.formats.gltf.write_glb``.
"""

from __future__ import annotations

import os
import re
import tempfile
import zipfile
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from .errors import SkincliError
from .rig import Rig

FORMATS = (".npz", ".obj", ".ply", ".glb")
PER_FRAME_FORMATS = (".obj", ".ply")
# Skinning builds a (frames, V, 3, 4) float64 temporary: 96 bytes per vertex and frame.
CHUNK_BYTES = 64 * 2**20
_CONVERSION = re.compile(r"%[-+ #0]*\d*(?:\.\d+)?[a-zA-Z]")


# ---------------------------------------------------------------- computing frames


def chunk_frames(vertex_count: int) -> int:
    """Frames skinned per step, so one step's temporaries stay near CHUNK_BYTES."""
    return max(1, CHUNK_BYTES // (96 * max(vertex_count, 1)))


def vertex_count(rig: Rig) -> int:
    return rig.mesh.vertex_count if rig.mesh is not None else rig.skeleton.joint_count


def faces(rig: Rig) -> np.ndarray:
    """(F, 3) int32 triangles; (0, 3) for a skeleton-only rig."""
    if rig.mesh is None:
        return np.zeros((0, 3), np.int32)
    return rig.mesh.faces.astype(np.int32)


def bones(rig: Rig) -> np.ndarray:
    """(E, 2) int32 (parent, child) vertex pairs of a skeleton-only rig; (0, 2) with a mesh."""
    if rig.mesh is not None:
        return np.zeros((0, 2), np.int32)
    parents = rig.skeleton.parents
    children = np.flatnonzero(parents >= 0)
    return np.stack([parents[children], children], axis=1).astype(np.int32)


def deformed_chunks(rig: Rig, times: np.ndarray, animation=0, method: str = "lbs",
                    max_influences: int | None = None, interpolation: str | None = None,
                    loop: bool = False) -> Iterator[tuple[int, np.ndarray, np.ndarray | None,
                                                          np.ndarray]]:
    """Consecutive chunks of ``times`` (T,) as (start, positions (n, V, 3), normals
    (n, V, 3) or None, joints (n, J, 3)): positions = rig.deform(rig.sample(times)),
    or the global joint positions for a rig without a mesh. Times outside the clip
    clamp to its ends, or wrap with ``loop``."""
    times = np.asarray(times, dtype=np.float64)
    step = chunk_frames(vertex_count(rig))
    for start in range(0, len(times), step):
        pose = rig.sample(times[start:start + step], animation, interpolation, loop)
        if rig.mesh is None:
            yield start, pose.translations, None, pose.translations
        else:
            positions, normals = rig.deform(pose, method, max_influences, normals=True)
            yield start, positions, normals, pose.translations


def export_arrays(rig: Rig, times, animation=0, method: str = "lbs",
                  max_influences: int | None = None, interpolation: str | None = None,
                  loop: bool = False) -> dict:
    """The fields of an ``.npz`` export, in memory: times (T,), positions (T, V, 3)
    float64 world space, faces (F, 3) int32, joints (T, J, 3) global joint positions,
    joint_names (J,) str, joint_parents (J,) int32, animation_name and method (0-d str)."""
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    chunks = list(deformed_chunks(rig, times, animation, method, max_influences,
                                  interpolation, loop))
    return {**_npz_header(rig, times, animation, method),
            "positions": np.concatenate([c[1] for c in chunks]),
            "joints": np.concatenate([c[3] for c in chunks])}


def _npz_header(rig: Rig, times: np.ndarray, animation, method: str) -> dict:
    return {
        "times": times,
        "faces": faces(rig),
        "joint_names": np.array(rig.skeleton.names, dtype=str),
        "joint_parents": rig.skeleton.parents.astype(np.int32),
        "animation_name": np.array(rig.clip(animation).name),
        "method": np.array(method if rig.mesh is not None else "joints"),
    }


# ---------------------------------------------------------------- output paths


def output_format(output) -> str:
    """The lower-case extension of OUT, refused unless skincli can write it."""
    suffix = Path(str(output)).suffix.lower()
    if suffix not in FORMATS:
        raise SkincliError(f"unknown output type {suffix or '(none)'!r}: use "
                           + ", ".join(FORMATS), output, code="OUTPUT_FORMAT")
    if suffix == ".glb":
        import importlib.util

        # The package first: find_spec of a submodule raises when its package is absent.
        if (importlib.util.find_spec("skincli.formats.gltf") is None
                or importlib.util.find_spec("skincli.formats.gltf.writer") is None):
            raise SkincliError("writing .glb is not available in this build (no "
                               "skincli.formats.gltf.writer)", output, code="OUTPUT_FORMAT")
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


def check_writable(paths: list[Path]) -> None:
    """Refuse, before any work, outputs that cannot be written: a name that is a folder,
    a parent that is a file or cannot be created, a folder without write permission."""
    for path in paths:
        if path.is_dir():
            raise SkincliError("is a folder, not a file name", path, code="OUTPUT_UNWRITABLE")
    for folder in dict.fromkeys(path.parent for path in paths):
        existing = folder
        while not existing.exists() and existing != existing.parent:
            existing = existing.parent
        if not existing.is_dir():
            raise SkincliError(f"cannot create folder {str(folder)!r}: {str(existing)!r} is "
                               "not a folder", folder, code="OUTPUT_UNWRITABLE")
        if not os.access(existing, os.W_OK | os.X_OK):
            raise SkincliError("folder is not writable", existing, code="OUTPUT_UNWRITABLE")


def make_folders(paths: list[Path]) -> list[Path]:
    """Create the folders of ``paths``; -> the folders created, deepest first."""
    created = []
    for folder in dict.fromkeys(path.parent for path in paths):
        missing = [f for f in [folder, *folder.parents] if not f.exists()]
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise SkincliError(f"cannot create folder: {error.strerror}", folder,
                               code="OUTPUT_UNWRITABLE") from None
        created += missing
    return created


@contextmanager
def output_folders(paths: list[Path]):
    """Create the folders of ``paths`` for the block; if it raises (or on Ctrl-C), the
    folders it created are removed again when they are still empty."""
    created = make_folders(paths)
    try:
        yield
    except BaseException:
        for folder in created:
            try:
                folder.rmdir()
            except OSError:
                pass  # not empty: something else is in it now
        raise


# ---------------------------------------------------------------- writers


def write_npz(path, rig: Rig, times, animation=0, method: str = "lbs",
              max_influences: int | None = None, interpolation: str | None = None,
              loop: bool = False, advance: Callable[[int], None] | None = None,
              chunks: Iterable | None = None) -> None:
    """The arrays of :func:`export_arrays` as an ``.npz`` that ``np.load`` reads, with
    positions streamed into the archive chunk by chunk, so memory stays at one chunk
    whatever the number of frames. ``advance(n)`` is called after each chunk.
    ``chunks``: :func:`deformed_chunks` of these times computed elsewhere (by worker
    processes, skincli.parallel), in order."""
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    header = _npz_header(rig, times, animation, method)
    joints = np.empty((len(times), rig.skeleton.joint_count, 3))
    with atomic_stream(path) as stream, zipfile.ZipFile(stream, "w", allowZip64=True) as archive:
        for name, array in header.items():
            _write_npy(archive, name, array)
        shape = (len(times), vertex_count(rig), 3)
        with archive.open("positions.npy", "w", force_zip64=True) as entry:
            np.lib.format.write_array_header_1_0(entry, {"descr": "<f8", "fortran_order": False,
                                                         "shape": shape})
            if chunks is None:
                chunks = deformed_chunks(rig, times, animation, method, max_influences,
                                         interpolation, loop)
            for start, positions, _, chunk_joints in chunks:
                entry.write(np.ascontiguousarray(positions, dtype="<f8").tobytes())
                joints[start:start + len(positions)] = chunk_joints
                if advance:
                    advance(len(positions))
        _write_npy(archive, "joints", joints)


def _write_npy(archive: zipfile.ZipFile, name: str, array: np.ndarray) -> None:
    with archive.open(f"{name}.npy", "w", force_zip64=True) as entry:
        np.lib.format.write_array(entry, np.asarray(array), allow_pickle=False)


def _temporary_beside(path: Path) -> tuple[int, Path]:
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".part")
    return handle, Path(temporary)


def _publish(temporary: Path, path: Path) -> None:
    mask = os.umask(0)
    os.umask(mask)
    os.chmod(temporary, 0o666 & ~mask)  # mkstemp makes 0600; match a plain open()
    os.replace(temporary, path)


@contextmanager
def staged_files():
    """``write(path, data)`` for the block: each file goes to a temporary name beside its
    path, and all are renamed into place when the block ends; if it raises (or on
    Ctrl-C) every temporary is removed, so a sequence is never left half-written and
    files of the same names stay as they were."""
    staged: list[tuple[Path, Path]] = []

    def write(path, data: bytes) -> None:
        path = Path(path)
        handle, temporary = _temporary_beside(path)
        staged.append((temporary, path))  # before writing: cleanup covers it from here
        with os.fdopen(handle, "wb") as stream:
            stream.write(data)

    try:
        yield write
        for temporary, path in staged:
            _publish(temporary, path)
    except BaseException:
        for temporary, _ in staged:
            temporary.unlink(missing_ok=True)
        raise


@contextmanager
def atomic_stream(path):
    """A binary stream into a temporary file beside ``path``, renamed to ``path`` when
    the block ends and removed if it raises (or on Ctrl-C): as atomic_write_bytes, for
    outputs too large to build in memory first."""
    path = Path(path)
    handle, temporary = _temporary_beside(path)
    try:
        with os.fdopen(handle, "wb") as stream:
            yield stream
        _publish(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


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


def frame_file_bytes(rig: Rig, times, paths: list[Path], animation=0, method: str = "lbs",
                     max_influences: int | None = None, interpolation: str | None = None,
                     loop: bool = False, first: int = 0) -> Iterator[bytes]:
    """The contents of each time's OBJ or PLY file (the format from its path's extension),
    in order; ``first``: the frame number of times[0], which the files' comments give."""
    encode = {".obj": obj_bytes, ".ply": ply_bytes}
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    triangles, lines = faces(rig), bones(rig)
    for start, positions, normals, _ in deformed_chunks(rig, times, animation, method,
                                                        max_influences, interpolation, loop):
        for offset in range(len(positions)):
            index = start + offset
            comment = f"skincli export: frame {first + index}, t = {float(times[index])!r} s"
            yield encode[paths[index].suffix.lower()](
                positions[offset], None if normals is None else normals[offset],
                triangles, lines, comment)


def write_frame_files(rig: Rig, times, paths: list[Path], animation=0, method: str = "lbs",
                      max_influences: int | None = None, interpolation: str | None = None,
                      loop: bool = False, advance: Callable[[int], None] | None = None,
                      files: Iterable[bytes] | None = None) -> None:
    """One OBJ or PLY file per time (the format from each path's extension), all renamed
    into place once the last is written (see :func:`staged_files`). ``files``: their
    contents computed elsewhere (:func:`frame_file_bytes` in worker processes), in order."""
    if files is None:
        files = frame_file_bytes(rig, times, paths, animation, method, max_influences,
                                 interpolation, loop)
    with staged_files() as write:
        for path, data in zip(paths, files):
            write(path, data)
            if advance:
                advance(1)


def write_glb_file(rig: Rig, path) -> None:
    """The whole rig as glTF 2.0 binary, by skincli.formats.gltf.write_glb, written
    under a temporary name and renamed, whatever the writer does itself."""
    from .formats.gltf import write_glb

    path = Path(path)
    temporary = path.with_name(f".{path.name}.{os.getpid()}.part.glb")
    try:
        write_glb(rig, temporary)
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
