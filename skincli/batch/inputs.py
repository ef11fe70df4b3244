"""What a job's inputs are, and their hashes.

Contract:

- ``input_files(path)``: the files a rig path stands for: a folder's files (hidden ones
  aside), a ``.gltf`` and the buffer and image files it names (as the reader finds them,
  ``formats.gltf.referenced_files``), or the file itself.
- ``Hasher``: sha256 of files (``files.file_sha256``), remembered by (size, mtime) in a
  table the manifest keeps between runs, so a rerun hashes only the files whose size or
  time changed. A file modified within ``RECENT_SECONDS`` of being hashed is hashed again
  next time (its time may not have ticked since).
- ``describe(job, hasher)``: a parsed job's rig paths, input digests, ``key`` (the row
  and the bytes of its inputs) and ``rig_key`` (what loading its rig depends on).
- ``unchanged(...)``: whether recorded inputs still hold, from sizes and times first.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

from ..files import file_sha256
from .joblist import Job, hash_text

RECENT_SECONDS = 2.0


def input_files(path: Path) -> list[Path]:
    """The files a rig path stands for (see the module)."""
    path = Path(path)
    if path.is_dir():
        return sorted(p for p in path.rglob("*") if p.is_file()
                      and not any(part.startswith(".") for part in p.relative_to(path).parts))
    if path.suffix.lower() == ".gltf" and path.is_file():
        from ..formats.gltf import referenced_files

        return referenced_files(path)
    return [path]


class Hasher:
    """File -> sha256, from ``table`` (path -> [size, mtime_ns, sha256]) where the size
    and time still match; ``hashed`` counts the files actually read."""

    def __init__(self, table: dict):
        self.table = table
        self.hashed = 0
        self._listed: dict = {}  # rig path -> its files, once per run
        self._this_run: dict = {}  # (file, size, mtime) -> sha256: a file is read once a run

    def digest(self, path) -> str:
        """sha256 of the file, or "missing"."""
        key = str(path)
        try:
            stat = os.stat(key)
        except OSError:
            return "missing"
        known = self.table.get(key)
        if known and known[0] == stat.st_size and known[1] == stat.st_mtime_ns:
            return known[2]
        seen = (key, stat.st_size, stat.st_mtime_ns)
        if seen not in self._this_run:
            self._this_run[seen] = file_sha256(key)
            self.hashed += 1
        sha = self._this_run[seen]
        settled = time.time_ns() - stat.st_mtime_ns > RECENT_SECONDS * 1e9
        self.table[key] = [stat.st_size, stat.st_mtime_ns if settled else -1, sha]
        return sha

    def files_of(self, path) -> list[str]:
        key = str(path)
        if key not in self._listed:
            self._listed[key] = [str(f) for f in input_files(Path(key))] if Path(key).exists() else []
        return self._listed[key]

    def inputs(self, rig_paths) -> dict:
        """{input file: sha256} of rig paths; a path that is absent is "missing"."""
        found = {}
        for path in rig_paths:
            files = self.files_of(path)
            if not files:
                found[str(path)] = "missing"
            for file in files:
                found[file] = self.digest(file)
        return found


def describe(job: Job, hasher: Hasher) -> None:
    """Fill a parsed job's rig paths, inputs, key and rig key."""
    motion = getattr(job.request, "motion", None)  # what --motion retargets onto the rig
    job.rig_paths = [str(p) for p in job.request.rig.paths() + (motion.paths() if motion else [])]
    job.inputs = hasher.inputs(job.rig_paths)
    inputs = json.dumps(job.inputs, sort_keys=True)
    job.key = hash_text(job.row_key + inputs)
    job.rig_key = hash_text(repr(job.request.rig) + repr(motion) + inputs)


def missing_inputs(job: Job) -> list[str]:
    return [path for path, sha in job.inputs.items() if sha == "missing"]


def unchanged(recorded: dict, rig_paths, hasher: Hasher) -> bool:
    """Whether the inputs recorded for a job ({file: sha256}) are still its rig paths'
    files with those bytes (hashing only files whose size or time changed)."""
    return bool(recorded) and hasher.inputs(rig_paths) == recorded
