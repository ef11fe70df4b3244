"""Files skincli writes, and the one way it writes them: every output, cache entry,
manifest and report appears whole or not at all.

A file is written under a hidden temporary name beside its target
(``.NAME.<random>.partial``) and renamed into place when complete, so an error, Ctrl-C
or ``kill`` leaves nothing half-written under the final name and an existing file of
that name stays as it was until then. Folders made for an output that then fails are
removed again (``made_folders``). Outputs that cannot be written are refused before any
work (``check_writable``). Inputs are identified by content (``file_sha256``).
"""

from __future__ import annotations

import hashlib
import os
import secrets
from contextlib import contextmanager
from pathlib import Path

from .errors import SkincliError

# Temporary names end so: a batch run sweeps what a killed process left (``is_temporary``).
TEMPORARY_MARK = ".partial"


def temporary_beside(target, suffix: str = "") -> Path:
    """A hidden name beside ``target`` that no other writer picks; ``suffix`` keeps an
    extension some tools need (ffmpeg picks the container by it)."""
    target = Path(target)
    return target.parent / f".{target.name}.{secrets.token_hex(4)}{TEMPORARY_MARK}{suffix}"


def is_temporary(path) -> bool:
    """Whether ``path`` is a name ``temporary_beside`` makes."""
    name = Path(path).name
    return name.startswith(".") and TEMPORARY_MARK in name


def publish(temporary, target) -> None:
    """Rename a finished temporary file into place, with the permissions a plain open()
    would have given it (mkstemp-style files are 0600)."""
    mask = os.umask(0)
    os.umask(mask)
    try:
        os.chmod(temporary, 0o666 & ~mask)
    except OSError:
        pass  # a folder, or a file system without modes: the rename is what matters
    os.replace(temporary, target)


def publish_folder(temporary, folder) -> None:
    """Put a finished temporary folder in place of ``folder``: renamed when ``folder``
    does not exist, else its files moved in one by one (other files there are left
    alone) and the temporary folder removed."""
    temporary, folder = Path(temporary), Path(folder)
    if not folder.exists():
        os.replace(temporary, folder)
        return
    for file in sorted(temporary.iterdir()):
        os.replace(file, folder / file.name)
    temporary.rmdir()


def atomic_write_bytes(path, data: bytes) -> None:
    """``data`` into ``path``, whole or not at all."""
    with atomic_stream(path) as stream:
        stream.write(data)


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


@contextmanager
def atomic_stream(path, suffix: str = ""):
    """A binary stream into a temporary file beside ``path``, renamed to ``path`` when
    the block ends and removed if it raises (or on Ctrl-C): for outputs too large to
    build in memory first."""
    path = Path(path)
    temporary = temporary_beside(path, suffix)
    try:
        with open(temporary, "xb") as stream:
            yield stream
        publish(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise


@contextmanager
def staged_files():
    """``write(path, data)`` for the block: each file goes to a temporary name beside its
    path, and all are renamed into place when the block ends; if it raises every
    temporary is removed, so a sequence is never left half-written and files of the same
    names stay as they were."""
    staged: list[tuple[Path, Path]] = []

    def write(path, data: bytes) -> None:
        path = Path(path)
        temporary = temporary_beside(path)
        staged.append((temporary, path))  # before writing: cleanup covers it from here
        with open(temporary, "xb") as stream:
            stream.write(data)

    try:
        yield write
        for temporary, path in staged:
            publish(temporary, path)
    except BaseException:
        for temporary, _ in staged:
            temporary.unlink(missing_ok=True)
        raise


def check_writable(paths) -> None:
    """Refuse, before any work, outputs that cannot be written: a name that is a folder,
    a parent that is a file or cannot be created, a folder without write permission."""
    paths = [Path(p) for p in paths]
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


def make_folders(folders) -> list[Path]:
    """Create ``folders`` (and their parents); -> the folders this created, deepest first."""
    created = []
    for folder in dict.fromkeys(Path(f) for f in folders):
        missing = [f for f in [folder, *folder.parents] if not f.exists()]
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as error:
            raise SkincliError(f"cannot create the output folder: {error.strerror}", folder,
                               code="OUTPUT_UNWRITABLE") from None
        created += missing
    return created


def remove_folders(folders: list[Path]) -> None:
    """Remove folders ``make_folders`` created, deepest first, while they are empty."""
    for folder in folders:
        try:
            folder.rmdir()
        except OSError:
            pass  # not empty: something else is in it now


@contextmanager
def made_folders(folders):
    """The folders exist for the block; if it raises (or on Ctrl-C), those it created are
    removed again when still empty."""
    created = make_folders(folders)
    try:
        yield
    except BaseException:
        remove_folders(created)
        raise


def file_sha256(path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as stream:
        for block in iter(lambda: stream.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()
