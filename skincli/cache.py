"""skincli's one cache folder: work worth keeping between runs (optimized centres of
rotation, numba's compiled kernels), never written beside a user's input or into the
installed package.

The folder is ``SKINCLI_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/skincli``, else
``~/.cache/skincli``. Entries are named by a hash of everything they depend on, so a
changed input never meets a stale entry. When the folder cannot be written, the work is
done without caching and one note says so.
"""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path

import numpy as np

_warned: set[str] = set()


def folder() -> Path:
    """The cache folder (it may not exist yet)."""
    if os.environ.get("SKINCLI_CACHE_DIR"):
        return Path(os.environ["SKINCLI_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "skincli"


def writable_folder(subfolder: str = "") -> Path | None:
    """The cache folder (or a subfolder of it), created if needed; None when it cannot be
    written, with one note on stderr per folder."""
    path = folder() / subfolder if subfolder else folder()
    try:
        path.mkdir(parents=True, exist_ok=True)
        probe = path / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return path
    except OSError as error:
        _note_once(str(path), f"skincli: note: cannot write the cache folder {path} "
                   f"({error.strerror or error}); working without a cache "
                   "(set SKINCLI_CACHE_DIR to use another folder)")
        return None


def load_arrays(kind: str, key: str) -> dict[str, np.ndarray] | None:
    """The arrays stored under ``kind``/``key``, or None when there is no valid entry (a
    damaged one counts as none and is overwritten by the next ``store_arrays``)."""
    path = folder() / kind / f"{key}.npz"
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as entry:
            if str(entry["key"]) != key:
                return None
            return {name: entry[name] for name in entry.files if name != "key"}
    except (OSError, ValueError, KeyError, EOFError):
        return None


def store_arrays(kind: str, key: str, **arrays: np.ndarray) -> bool:
    """Store ``arrays`` under ``kind``/``key`` (written whole or not at all); False when
    the cache cannot be written."""
    from .files import atomic_write_bytes

    target = writable_folder(kind)
    if target is None:
        return False
    buffer = io.BytesIO()
    np.savez(buffer, key=np.array(key), **arrays)
    try:
        atomic_write_bytes(target / f"{key}.npz", buffer.getvalue())
    except OSError as error:
        _note_once(str(target), f"skincli: note: cannot write the cache folder {target} "
                   f"({error.strerror or error}); working without a cache")
        return False
    return True


def _note_once(key: str, message: str) -> None:
    from .progress import is_quiet

    if key not in _warned:
        _warned.add(key)
        if not is_quiet():
            print(message, file=sys.stderr)
