"""OUTDIR's record of the jobs (the manifest) and the lock that keeps one batch per OUTDIR.

Contract:

- ``Manifest``: job name -> its entry (state, row key, inputs, outputs with their sha256,
  size and time, frames, error), and a table of input files' (size, time, sha256) shared
  by every job. ``manifest.json`` is the compacted document, written atomically;
  ``manifest.journal`` beside it is appended one JSON line per change while a batch runs,
  and replayed on opening (a torn last line, from a killed batch, is ignored), so a batch
  that dies keeps what it finished. ``compact()`` writes the document and removes the
  journal (at the end of every run, an interrupted one too).
- ``finished(job, outdir, hasher)``: whether a job is done with the same row, the same
  input bytes and its outputs as written, deciding from sizes and times first and
  hashing only the files whose size or time changed.
- ``Lock``: ``.skincli-batch.lock`` made with O_EXCL (atomic on NFS too, where an
  advisory lock is not enough), holding host, pid and the process's start time; stale,
  and taken over, only when that pid is gone (or is another process) on this host; a
  lock of another host is reported with its host and pid. Removed when the batch ends.
"""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

from ..errors import SkincliError
from ..files import atomic_write_text, file_sha256
from .inputs import Hasher, unchanged

MANIFEST = "manifest.json"
JOURNAL = "manifest.journal"
LOCK = ".skincli-batch.lock"
VERSION = 2


def now_text() -> str:
    return time.strftime("%Y-%m-%dT%H:%M:%S%z")


class Manifest:
    def __init__(self, outdir: Path):
        self.path, self.journal_path = outdir / MANIFEST, outdir / JOURNAL
        self.jobs: dict = {}
        self.files: dict = {}  # input file -> [size, mtime_ns, sha256]
        self.note = None
        self._journal = None
        self._read()

    def _read(self) -> None:
        if self.path.exists():
            try:
                document = json.loads(self.path.read_text(encoding="utf-8"))
                if document.get("version") == VERSION:
                    self.jobs, self.files = dict(document["jobs"]), dict(document.get("files", {}))
                else:
                    self.note = f"{self.path}: a manifest of an older skincli; every job runs again"
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as error:
                self.note = f"{self.path}: unreadable manifest ({error}); every job runs again"
        try:
            lines = self.journal_path.read_text(encoding="utf-8").splitlines()
        except OSError:
            return
        for line in lines:
            try:
                change = json.loads(line)
                if "job" in change:
                    self.jobs[change["job"]] = change["entry"]
                else:
                    self.files.update(change["files"])
            except (ValueError, KeyError, TypeError):
                continue  # torn by a kill mid-write: what came before it holds

    def finished(self, job, outdir: Path, hasher: Hasher) -> bool:
        entry = self.jobs.get(job.name)
        if (not entry or entry.get("state") != "done" or entry.get("row") != job.row_key
                or not entry.get("outputs")):
            return False
        if not unchanged(entry.get("inputs") or {}, entry.get("rig_paths") or [], hasher):
            return False
        return all(_output_holds(outdir / name, recorded) for name, recorded in entry["outputs"].items())

    def record(self, job, **values) -> None:
        """Change a job's entry (and journal it)."""
        entry = self.jobs.setdefault(job.name, {})
        entry.update(command=job.command, output=job.output, row=job.row_key, key=job.key,
                     inputs=job.inputs, rig_paths=job.rig_paths, updated=now_text())
        entry.update(values)
        self._append({"job": job.name, "entry": entry})

    def record_files(self, table: dict) -> None:
        changed = {k: v for k, v in table.items() if self.files.get(k) != v}
        if changed:
            self.files.update(changed)
            self._append({"files": changed})

    def _append(self, change: dict) -> None:
        if self._journal is None:
            self._journal = open(self.journal_path, "a", encoding="utf-8")
        self._journal.write(json.dumps(change, sort_keys=True) + "\n")
        self._journal.flush()

    def compact(self) -> None:
        """The whole document, written atomically; the journal it replaces removed."""
        document = {"format": "skincli batch manifest", "version": VERSION,
                    "files": self.files, "jobs": self.jobs}
        atomic_write_text(self.path, json.dumps(document, indent=1, sort_keys=True) + "\n")
        if self._journal is not None:
            self._journal.close()
            self._journal = None
        self.journal_path.unlink(missing_ok=True)


def _output_holds(path: Path, recorded) -> bool:
    """Whether an output is as written: same size and time, else the same bytes (then
    its new time is taken)."""
    sha, size, mtime = recorded
    try:
        stat = path.stat()
    except OSError:
        return False
    if stat.st_size != size:
        return False
    if stat.st_mtime_ns == mtime:
        return True
    if file_sha256(path) != sha:
        return False
    recorded[2] = stat.st_mtime_ns
    return True


# ----------------------------------------------------------------------------------------
# The lock


def _started(pid: int) -> str | None:
    """When process ``pid`` started (clock ticks since boot), to tell a reused pid."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[19]
    except (OSError, IndexError):
        return None


def _alive(pid: int, started) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        pass
    return started is None or _started(pid) in (None, started)


class Lock:
    """One batch at a time in OUTDIR (see the module)."""

    def __init__(self, outdir: Path):
        self.path = outdir / LOCK
        self.mine = json.dumps({"host": socket.gethostname(), "pid": os.getpid(),
                                "started": _started(os.getpid())})

    def __enter__(self):
        for _ in range(3):
            try:
                descriptor = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
            except FileExistsError:
                self._refuse_unless_stale()
                continue
            with os.fdopen(descriptor, "w") as stream:
                stream.write(self.mine + "\n")
            return self
        raise SkincliError("cannot take the batch lock", self.path, code="BATCH_LOCKED")

    def _refuse_unless_stale(self) -> None:
        try:
            text = self.path.read_text()
        except FileNotFoundError:
            return  # released meanwhile: try again
        try:
            holder = json.loads(text)
            name, pid, started = holder["host"], int(holder["pid"]), holder.get("started")
        except (ValueError, KeyError, TypeError, AttributeError):
            if time.time() - self._mtime() < 10:  # being written by the batch that made it
                raise SkincliError("another skincli batch is starting in this folder",
                                   self.path.parent, code="BATCH_LOCKED") from None
            name, pid, started = socket.gethostname(), -1, None  # unreadable and old: nobody's
        if name != socket.gethostname():
            raise SkincliError(f"another skincli batch is writing to this folder (host {name}, "
                               f"pid {pid}); if it is gone, remove {self.path}",
                               self.path.parent, code="BATCH_LOCKED")
        if pid > 0 and _alive(pid, started):
            raise SkincliError(f"another skincli batch is writing to this folder (pid {pid})",
                               self.path.parent, code="BATCH_LOCKED")
        try:  # its process is gone: the lock is stale (unless another batch took it meanwhile)
            if self.path.read_text() == text:
                self.path.unlink()
        except FileNotFoundError:
            pass

    def _mtime(self) -> float:
        try:
            return self.path.stat().st_mtime
        except OSError:
            return 0.0

    def __exit__(self, *exc):
        try:
            if self.path.read_text().strip() == self.mine:
                self.path.unlink()
        except OSError:
            pass
        return False
