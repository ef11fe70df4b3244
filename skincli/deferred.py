"""Packages registered without running them, to keep start-up short.

    defer_package("trimesh")   # before pyrender's import (render.backend)

Some packages skincli's dependencies import cost a large part of a process's start and
are never used by most runs: pyrender imports trimesh, which imports scipy.spatial and
most of itself (0.8 of pyrender's 1.7 s on an AMD EPYC znver1), though skincli hands
pyrender plain arrays; numba's first compile or cache load imports scipy.linalg
(~0.15 s) only to see that ``scipy.linalg.cython_blas`` exists. A deferred package is in
``sys.modules`` but its ``__init__`` has not run: its submodules still import as usual
(pyrender's nodes need only ``trimesh.transformations``, numba only ``cython_blas``),
and the first attribute read from the package itself (``trimesh.Trimesh``,
``from scipy.linalg import inv``) runs its ``__init__`` in place, under a lock, so
every reader, in any thread, sees the whole package.
"""

from __future__ import annotations

import importlib.util
import sys
import threading

# Reentrant: running one deferred package may import another (trimesh -> scipy.linalg).
_LOCK = threading.RLock()


def defer_package(name: str) -> None:
    """Register package ``name`` (dotted names too) without running it, unless it is
    imported already or cannot be found (its own import then reports that)."""
    if name in sys.modules:
        return
    try:
        spec = importlib.util.find_spec(name)  # imports a dotted name's parents
    except ImportError:
        return
    if spec is None or spec.loader is None or spec.submodule_search_locations is None:
        return  # missing, or a plain module: nothing to gain
    package = importlib.util.module_from_spec(spec)
    started = False

    def run_package(attribute: str):
        nonlocal started
        with _LOCK:  # another thread reading meanwhile waits here for the whole package
            if not started:
                started = True
                try:
                    spec.loader.exec_module(package)
                except BaseException:
                    sys.modules.pop(name, None)  # as a failed import leaves it
                    raise
                finally:
                    if package.__dict__.get("__getattr__") is run_package:
                        del package.__dict__["__getattr__"]
            elif package.__dict__.get("__getattr__") is run_package:  # its own body reading
                raise AttributeError(f"partially initialized module {name!r} has no "
                                     f"attribute {attribute!r}")
        return getattr(package, attribute)

    package.__getattr__ = run_package  # module __getattr__: only for names not set yet
    sys.modules[name] = package
    parent, _, child = name.rpartition(".")
    if parent:
        setattr(sys.modules[parent], child, package)  # as the import system binds it
