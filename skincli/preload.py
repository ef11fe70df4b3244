"""Imported once by the fork server that starts rendering workers
(``parallel.prepare_render_workers``): what every worker needs, so that each forked
worker starts with it loaded. Nothing here may fail: the fork server dies with the
first error of a preloaded module, and every worker with it. A module that cannot load
is left for the worker to import, which then reports the error as one line. When the
server's last client has gone, it ends at once (``_exit_at_once``). Only the fork server
imports this module."""

import atexit
import importlib
import os
import sys


def _load() -> None:
    for name in ("numpy", "skincli.render", "skincli.kernels", "numba"):
        try:
            importlib.import_module(name)
        except Exception:
            pass
    try:
        from skincli.render import import_pyrender

        import_pyrender(os.environ.get("PYOPENGL_PLATFORM", "auto"))
        importlib.import_module("skincli.render.pyrender_ext")  # only once pyrender is bound
    except Exception:
        pass
    # The compiled skinning kernel, FXAA and shadow blur, loaded from numba's cache (not
    # run: no thread pool starts here): ~0.7 s each worker would otherwise spend on its own.
    for module in ("skincli.kernels", "skincli.render.fxaa", "skincli.render.shadow"):
        try:
            importlib.import_module(module).warm_up()
        except Exception:
            pass


def _exit_at_once() -> None:
    """The fork server's end (its last client, the render, has gone): no interpreter
    shutdown. Tearing down numba's, pyrender's and numpy's modules took the server
    0.4-0.7 s after the render had exited, and it holds the render's stderr open until it
    is gone, so a caller reading that pipe waited as long. Registered last, this atexit
    handler runs first. Forked workers never run it: multiprocessing ends them with
    os._exit."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except Exception:
            pass
    os._exit(0)


_load()
atexit.register(_exit_at_once)
