"""Loading: any supported file or folder -> a :class:`~skincli.rig.Rig`.

The reader is chosen by what the path is: a folder is a native rig, ``.glb``/``.gltf``
is glTF 2.0, ``.bvh`` is motion capture, ``.fbx`` is FBX (the optional extra
``skincli[fbx]``; its reader imports ufbx only when an FBX file is read). Readers
convert their format's conventions into skincli's (``skincli.conventions``) and
nothing after them knows the format.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from .errors import SkincliError

if TYPE_CHECKING:  # the rig model imports numpy; `import skincli` stays light
    from .rig import Rig

READERS = {".glb": "gltf", ".gltf": "gltf", ".bvh": "bvh", ".fbx": "fbx"}


# Rigs that ship with skincli, named on the command line like files ("skincli render
# mannequin"); a file or folder of the same name in the current folder wins.
BUNDLED = ("cat", "mannequin", "twist")
DEFAULT_RIG = "cat"


def assets_folder() -> Path:
    """Where the bundled rigs are: ``assets`` beside the package, or ``SKINCLI_ASSETS``."""
    return Path(os.environ.get("SKINCLI_ASSETS", Path(__file__).resolve().parent.parent / "assets"))


def default_rig_path() -> Path:
    """The bundled cat (``assets/cat``)."""
    return assets_folder() / DEFAULT_RIG


def rig_path(path) -> Path:
    """The file or folder a RIG argument names: itself when it exists, else a bundled
    rig of that name, and the bundled cat for None."""
    if path is None:
        return default_rig_path()
    path = Path(path)
    if not path.exists() and str(path) in BUNDLED and (assets_folder() / str(path)).exists():
        return assets_folder() / str(path)
    return path


def load(path=None, **files) -> Rig:
    """Load a rig. ``path`` is a rig folder, a .glb/.gltf, .bvh or .fbx file, or the name
    of a bundled rig (``BUNDLED``; None: the cat). Native parts can be named one by one
    with ``mesh=``, ``skeleton=``, ``animations=[...]`` and ``weights=``."""
    from .formats import native

    if files and any(files.values()):
        return native.load_rig(path, **files)
    path = rig_path(path)
    if path.is_dir():
        return native.load_rig(path)
    if not path.exists():
        raise SkincliError("no such file or folder", path, code="FILE_NOT_FOUND")
    reader = READERS.get(path.suffix.lower())
    if reader == "gltf":
        from .formats.gltf import read_gltf

        return read_gltf(path)
    if reader == "bvh":
        from .formats.bvh import read_bvh

        return read_bvh(path)
    if reader == "fbx":
        from .formats.fbx import read_fbx

        return read_fbx(path)
    raise SkincliError(f"unknown file type {path.suffix!r}: give a rig folder, .glb, .gltf, "
                       ".bvh or .fbx", path, code="FILE_WRONG_FORMAT")
