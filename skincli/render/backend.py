"""Which OpenGL skincli renders with, and pyrender bound to it.

    pyrender = import_pyrender("auto")   # OSMesa or EGL, chosen once per process

``choose_backend`` turns "auto", "osmesa" or "egl" into "osmesa" or "egl": auto follows
``$PYOPENGL_PLATFORM`` when it names one, else EGL where a GPU is (``gpu_present``) and
OSMesa (software GL) otherwise. ``import_pyrender`` is the only place pyrender is
imported: PyOpenGL fixes its platform on first import, so the choice must be made (and
the system library found, ``GL_LIBRARIES``) before it. A process already bound to one
platform cannot switch; asking for another raises SkincliError. Every failure to load
OpenGL is a SkincliError with code RENDER_BACKEND naming what to install or try.

Nothing here imports OpenGL at module level, so ``skincli inspect`` works without it.

``import_pyrender`` defers trimesh, which pyrender imports at module level and skincli
draws nothing through (``deferred.defer_package``, which says why): what reads from it
(pyrender's ``Mesh.from_trimesh``, ``Scene.bounds``, skincli's joint spheres) still gets
all of it.
"""

from __future__ import annotations

import glob
import os
import sys

from ..deferred import defer_package
from ..errors import SkincliError

BACKENDS = ("auto", "osmesa", "egl")
# Kernel drivers of render nodes that give EGL a real GPU (llvmpipe has none: vgem,
# virtio without virgl and the like fall back to software, where OSMesa is faster).
GPU_DRIVERS = {"i915", "xe", "amdgpu", "radeon", "nouveau", "nvidia", "nvidia-drm"}

# backend -> (library, Debian package, what to try instead)
GL_LIBRARIES = {
    "osmesa": ("OSMesa", "libosmesa6", "--backend egl on a machine with a GPU"),
    "egl": ("EGL", "libegl1", "--backend osmesa (software rendering)"),
}


def gpu_present() -> bool:
    """Whether EGL would get a GPU: an NVIDIA device node with its EGL library, or a DRM
    render node bound to a GPU driver. Unsure means no."""
    from ctypes.util import find_library

    if find_library("EGL") is None:
        return False
    if glob.glob("/dev/nvidia[0-9]*"):
        return bool(find_library("EGL_nvidia") or glob.glob("/usr/share/glvnd/egl_vendor.d/*nvidia*"))
    for node in glob.glob("/dev/dri/renderD*"):
        driver = os.path.realpath(f"/sys/class/drm/{os.path.basename(node)}/device/driver")
        if os.path.basename(driver) in GPU_DRIVERS:
            return True
    return False


def choose_backend(requested: str = "auto") -> str:
    """osmesa or egl. auto: $PYOPENGL_PLATFORM when it names one, else EGL on a GPU and
    OSMesa (software) otherwise."""
    if requested not in BACKENDS:
        raise SkincliError(f"unknown backend {requested!r}; choose from {', '.join(BACKENDS)}")
    if requested != "auto":
        return requested
    preset = os.environ.get("PYOPENGL_PLATFORM", "")
    if preset in ("osmesa", "egl"):
        return preset
    return "egl" if gpu_present() else "osmesa"


def import_pyrender(backend: str = "auto"):
    """pyrender with PyOpenGL bound to ``backend``. PyOpenGL fixes its platform on first
    import, so it is chosen here, before that; a process already bound to another
    platform cannot switch."""
    chosen = choose_backend(backend)
    if "OpenGL.platform" in sys.modules:
        current = os.environ.get("PYOPENGL_PLATFORM", "")
        if current != chosen:
            raise SkincliError(f"OpenGL is already set up for {current or 'a window system'} "
                               f"in this process; cannot switch to {chosen}")
    os.environ["PYOPENGL_PLATFORM"] = chosen
    if "OpenGL.platform" not in sys.modules:
        _check_library(chosen)
    defer_package("trimesh")
    try:
        import pyrender
    except (ImportError, OSError, AttributeError) as error:  # PyOpenGL fails in all three ways
        raise SkincliError(f"cannot load OpenGL for --backend {chosen}: {error}",
                           code="RENDER_BACKEND") from None
    return pyrender


def _check_library(backend: str) -> None:
    """Name the missing system library and its package before PyOpenGL fails on it
    with an AttributeError deep inside its platform module."""
    import ctypes
    from ctypes.util import find_library

    library, package, instead = GL_LIBRARIES[backend]
    found = find_library(library)
    try:
        if found is None:
            raise OSError(f"lib{library} not found")
        ctypes.CDLL(found)
    except OSError:
        raise SkincliError(f"--backend {backend} needs the {library} library (lib{library}), "
                           f"which is missing: install the package {package} "
                           f"(sudo apt-get install {package}) or use {instead}",
                           code="RENDER_BACKEND") from None
