"""Imported once by the fork server that starts rendering workers
(``parallel.prepare_render_workers``): what every worker needs, so that each forked
worker starts with it loaded. Nothing here may fail: the fork server dies with the
first error of a preloaded module, and every worker with it. A module that cannot load
is left for the worker to import, which then reports the error as one line."""

import importlib
import os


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


_load()
