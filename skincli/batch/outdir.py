"""What batch keeps in OUTDIR besides the outputs, and the sweeps that keep it tidy.

Contract:

- ``PARTS`` (``.skincli-parts/<job key>/<start>-<stop>.npy``): raw frames of a job's
  parts, until its output is assembled; an interrupted job's stay for the rerun.
- ``POSTERS`` (``.skincli-posters/<job key>.png``): the gallery's small pictures.
- ``sweep_temporaries(outdir)``: removes every file or folder under OUTDIR with a
  temporary name (``files.is_temporary``): what a killed writer left. Run when no task
  of this batch runs (before dispatching and after the engine stopped), so none of them
  belongs to a running task.
- ``sweep_parts(outdir, keep)``: removes the parts folders of jobs not in ``keep``
  (finished, failed, gone from the job list: parts of no running task), and the parts
  folder itself once empty.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from ..files import is_temporary

PARTS = ".skincli-parts"
POSTERS = ".skincli-posters"


def parts_folder(outdir: Path, key: str) -> Path:
    return outdir / PARTS / key[:24]


def poster_path(outdir: Path, key: str) -> Path:
    return outdir / POSTERS / f"{key[:24]}.png"


def sweep_temporaries(outdir: Path) -> list[Path]:
    """Remove what killed writers left under ``outdir``; -> what was removed."""
    removed = []
    for folder, folders, files in os.walk(outdir):
        for name in [n for n in folders if is_temporary(n)]:
            shutil.rmtree(Path(folder) / name, ignore_errors=True)
            folders.remove(name)
            removed.append(Path(folder) / name)
        for name in files:
            if is_temporary(name):
                (Path(folder) / name).unlink(missing_ok=True)
                removed.append(Path(folder) / name)
    return removed


def sweep_parts(outdir: Path, keep) -> list[Path]:
    """Remove parts folders whose job key (its first 24 characters) is not in ``keep``."""
    root = outdir / PARTS
    kept = {key[:24] for key in keep}
    removed = []
    if root.is_dir():
        for folder in root.iterdir():
            if folder.name not in kept:
                shutil.rmtree(folder, ignore_errors=True) if folder.is_dir() else folder.unlink()
                removed.append(folder)
        remove_if_empty(root)
    return removed


def remove_if_empty(folder: Path) -> None:
    try:
        folder.rmdir()
    except OSError:
        pass  # not empty, or gone
