"""skincli: forward kinematics, skinning and offscreen rendering of rigged characters.

    import skincli
    rig = skincli.load("assets/cat")        # rig folder, .glb/.gltf or .bvh
    pose = rig.sample(0.5, animation=0)     # global joint transforms at t = 0.5 s
    vertices = rig.deform(pose)             # (V, 3) skinned positions

Conventions (quaternion order, column vectors, Y up) are in ``skincli.conventions``.
"""

from .errors import SkincliError
from .load import default_rig_path, load
from .rig import Clip, Mesh, Pose, Rig, Skeleton, Skin

__all__ = ["load", "default_rig_path", "Rig", "Skeleton", "Clip", "Skin", "Mesh", "Pose",
           "SkincliError"]
__version__ = "0.1.0"
