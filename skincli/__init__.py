"""skincli: forward kinematics, skinning and offscreen rendering of rigged characters.

    import skincli
    rig = skincli.load("assets/cat")        # rig folder, .glb/.gltf, .bvh or .fbx
    pose = rig.sample(0.5, animation=0)     # global joint transforms at t = 0.5 s
    vertices = rig.deform(pose)             # (V, 3) skinned positions

Conventions (quaternion order, column vectors, Y up) are in ``skincli.conventions``.
The names below are imported on first use, so ``import skincli`` (and the command
line's start) costs no numpy import.
"""

import importlib

from .errors import SkincliError
from .load import default_rig_path, load

__all__ = ["load", "default_rig_path", "Rig", "Skeleton", "Clip", "Skin", "Mesh", "Pose",
           "SkincliError"]
__version__ = "0.1.0"

_HOMES = {"Rig": ".rig", "Skeleton": ".model", "Clip": ".model", "Skin": ".model",
          "Mesh": ".model", "Pose": ".model"}


def __getattr__(name):
    if name in _HOMES:
        return getattr(importlib.import_module(_HOMES[name], __name__), name)
    raise AttributeError(f"module 'skincli' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
