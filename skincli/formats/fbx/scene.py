"""Opening an FBX file with the ufbx binding and closing it again without crashing.

ufbx 0.0.5 (the Python binding of the ufbx C loader) keeps one Python wrapper per
scene element in a cache, but hands out the cached pointer without taking a reference
for it: every call that produces an element (``scene.nodes[i]``, the first
``node.parent`` of a wrapper, ...) returns one reference too few. Two accesses of one
element then free it twice, and the scene's teardown decrements wrappers that are
already gone. Its garbage-collector hooks are broken too: a scene collected as a
cycle crashes in its destructor, and a freed scene's context walks a freed array.

The protocol here makes the counts right and ends every scene the one safe way:

- :class:`Access` takes the missing reference once for every call that produced an
  element: always for sequence items, once per (object, attribute) for attributes,
  which the binding caches on the wrapper (later reads return the cached object with
  a proper reference). So the element cache owns its wrappers, as the binding's own
  ``free()`` assumes. Whether the reference is missing is measured on the scene
  (:func:`_element_reference_missing`), so a fixed binding is not over-counted.
- Everything is copied into numpy arrays and plain values inside :func:`read_scene`'s
  callback; when it returns or raises, the frames it leaves behind are cleared, the
  access memo is dropped, ``scene.free()`` releases the cache and the scene wrapper is
  deleted with no other wrapper alive, so the binding's context is deallocated at
  once, never by the collector. Garbage collection is paused meanwhile.

ufbx is imported here only, when an FBX file is read.
"""

from __future__ import annotations

import gc
import struct
import sys
import traceback
from collections.abc import Callable
from pathlib import Path

from ...errors import SkincliError
from ..text import read_bytes

INSTALL_HINT = "pip install 'skincli[fbx]'"

# ufbx error class name -> (skincli code, what the message says first).
_UFBX_ERRORS = {
    "TruncatedFileError": ("FBX_TRUNCATED", "file is truncated"),
    "EmptyFileError": ("FBX_TRUNCATED", "file is empty"),
    "UnrecognizedFileFormatError": ("FBX_INVALID", "not an FBX file"),
    "UnsupportedVersionError": ("FBX_UNSUPPORTED_VERSION", "unsupported FBX version"),
    "OutOfMemoryError": ("FILE_SIZE_LIMIT", "declares more data than memory holds"),
    "MemoryLimitError": ("FILE_SIZE_LIMIT", "declares more data than memory holds"),
    "AllocationLimitError": ("FILE_SIZE_LIMIT", "declares more data than memory holds"),
    "NodeDepthLimitError": ("FBX_INVALID", "node hierarchy too deep"),
    "InvalidUtf8Error": ("FBX_INVALID", "invalid UTF-8 text"),
    "BadIndexError": ("FBX_INVALID", "index out of range"),
    "FileNotFoundError": ("FILE_NOT_FOUND", "cannot open the file"),
    "IoError": ("IO_ERROR", "cannot read the file"),
}
# Load options: keep the file's axes and units (no conversion), clamp bad indices (a
# warning, as ufbx reports it), and let ufbx fold FBX's "ignore parent scale" inherit
# types into ordinary T R S inheritance, adding helper nodes only where it must.
LOAD_OPTIONS = {"inherit_mode_handling": 2,  # ufbx.InheritModeHandling.COMPENSATE
                "load_external_files": False, "ignore_embedded": False,
                # keep skin clusters whose bone is missing, so the reader can name them
                "connect_broken_elements": True}


def import_ufbx(path):
    try:
        import ufbx
    except ImportError:
        raise SkincliError(f"reading FBX needs the ufbx package: {INSTALL_HINT}", path,
                           code="FBX_SUPPORT_MISSING") from None
    return ufbx


class Access:
    """Reads elements off ufbx wrappers with the reference the binding forgets (see the
    module docstring). ``item(seq, i)`` and ``attr(obj, name)`` for anything that may
    be an element; plain values (numbers, strings, vector lists) are read directly."""

    def __init__(self, ufbx, missing_reference: bool):
        import ctypes

        self._element_type = ufbx.Element
        self._incref = ctypes.pythonapi.Py_IncRef if missing_reference else None
        if self._incref is not None:
            self._incref.argtypes = [ctypes.py_object]
        self._memo: dict[tuple[int, str], tuple[object, object]] = {}
        self._buffer_types: dict[type, bool] = {}

    def _owned(self, value):
        if self._incref is not None and isinstance(value, self._element_type):
            self._incref(value)
        return value

    def item(self, sequence, index: int):
        """sequence[index]; a plain tuple's elements were taken care of by attr()."""
        if isinstance(sequence, (tuple, list)):
            return sequence[index]
        return self._owned(sequence[index])

    def items(self, sequence) -> list:
        return [self.item(sequence, i) for i in range(len(sequence))]

    def attr(self, obj, name: str):
        """obj.name, read once per wrapper: the memo keeps ``obj`` alive, so its id is
        not reused while the memo holds the answer."""
        key = (id(obj), name)
        if key not in self._memo:
            value = self._owned(getattr(obj, name))
            if isinstance(value, tuple) and not hasattr(value, "_fields"):
                for element in value:  # AnimValue.curves: a tuple of elements, each short
                    self._owned(element)
            self._memo[key] = (obj, value)
        return self._memo[key][1]

    def array(self, obj, name: str, dtype):
        """obj.name (a ufbx list) copied into a numpy array. The binding's buffer
        export drops a reference of the list each time numpy reads it; the drop is
        measured and given back, so a fixed binding is left alone."""
        import numpy as np

        values = self.attr(obj, name)
        before = sys.getrefcount(values)
        if self._exports_buffer(values):
            array = np.array(values, dtype)
        else:  # element by element: list() is several times faster than numpy's walk
            array = np.array(list(values), dtype)
        for _ in range(before - sys.getrefcount(values)):
            self._incref_any(values)
        return array

    def _exports_buffer(self, values) -> bool:
        kind = type(values)
        if kind not in self._buffer_types:
            try:
                memoryview(values).release()
                self._buffer_types[kind] = True
            except TypeError:
                self._buffer_types[kind] = False
        return self._buffer_types[kind]

    def _incref_any(self, value) -> None:
        import ctypes

        incref = ctypes.pythonapi.Py_IncRef
        incref.argtypes = [ctypes.py_object]
        incref(value)

    def release(self) -> None:
        self._memo.clear()


def _element_reference_missing(scene) -> bool:
    """Whether sequence items come back one reference short (ufbx 0.0.5 does): two
    reads of one element must add one reference, not none. The probe's two reads are
    then owned by the element cache, as every later read will be."""
    first = scene.nodes[0]
    before = sys.getrefcount(first)
    second = scene.nodes[0]
    missing = sys.getrefcount(first) == before
    if missing:
        import ctypes

        incref = ctypes.pythonapi.Py_IncRef
        incref.argtypes = [ctypes.py_object]
        incref(first)
        incref(second)
    del first, second
    return missing


def read_scene(path: Path, extract: Callable, options: dict | None = None):
    """Load ``path`` with ufbx, run ``extract(ufbx, scene, access)`` and return what it
    returns (plain data only), closing the scene safely however ``extract`` ends."""
    ufbx = import_ufbx(path)
    scene = _load(ufbx, path, {**LOAD_OPTIONS, **(options or {})})
    collecting = gc.isenabled()
    gc.disable()  # the binding must never meet the collector mid-scene (module docstring)
    access = None
    try:
        access = Access(ufbx, _element_reference_missing(scene))
        return extract(ufbx, scene, access)
    except BaseException as error:
        traceback.clear_frames(error.__traceback__)  # frames hold wrappers: drop them first
        raise
    finally:
        if access is not None:
            access.release()
        _free(scene)
        del scene
        if collecting:
            gc.enable()


_UNFREED: list = []  # scenes the binding refused to free: kept, never collected (crash)


def _free(scene) -> None:
    """scene.free(); should the binding refuse (it does while a buffer it exported is
    alive), the scene is kept for good rather than left to the collector."""
    try:
        scene.free()
    except Exception:
        _UNFREED.append(scene)


def _load(ufbx, path: Path, options: dict):
    data = read_bytes(path)
    _check_binary_records(data, path)
    try:
        return ufbx.load_memory(data, **options, filename=str(path))
    except ufbx.UfbxError as error:
        code, what = _UFBX_ERRORS.get(type(error).__name__, ("FBX_INVALID", "cannot read FBX"))
        raise SkincliError(f"{what}: {_one_line(error)}", path, code=code) from None


BINARY_MAGIC = b"Kaydara FBX Binary  \x00"
_HEADER = 27  # magic, 0x1a 0x00, uint32 version


def _check_binary_records(data: bytes, path: Path) -> None:
    """A binary file cut short, named as such (ufbx says only "Failed to load"): the
    header and every top-level record must end inside the file."""
    if not data.startswith(BINARY_MAGIC[:min(len(data), len(BINARY_MAGIC))]) or not data:
        return
    if len(data) < _HEADER + 13:
        raise SkincliError(f"file is truncated: {len(data)} bytes, inside the FBX header", path,
                           code="FBX_TRUNCATED")
    version = struct.unpack_from("<I", data, 23)[0]
    wide = version >= 7500  # 64-bit record offsets from FBX 7.5 on
    at = _HEADER
    for _ in range(100_000):
        size = 25 if wide else 13
        if at + size > len(data):
            raise SkincliError(f"file is truncated: it ends inside the record header at byte {at}",
                               path, code="FBX_TRUNCATED")
        end = struct.unpack_from("<Q" if wide else "<I", data, at)[0]
        if end == 0:  # the null record that closes the top level
            return
        if end > len(data):
            raise SkincliError(f"file is truncated: the record at byte {at} ends at byte {end}, "
                               f"past the file's {len(data)} bytes", path, code="FBX_TRUNCATED")
        if end <= at:
            return  # malformed: ufbx's own checks name it
        at = end


def _one_line(error: Exception) -> str:
    text = " ".join(str(error).split())
    return text if len(text) <= 300 else text[:297] + "..."
