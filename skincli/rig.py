"""``Rig``: a skeleton with its clips, mesh and skin, and the three calls of the Python
API on top of the pipeline's steps:

    >>> rig = skincli.load("assets/cat")
    >>> pose = rig.sample(0.5, animation=0)      # sample.sample_clip, then pose FK
    >>> vertices = rig.deform(pose)              # skinning.deform

The data lives in ``skincli.model``; this façade only gathers it and forwards.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from . import validate
from .errors import Finding, SkincliError, match_name
from .model import Clip, Mesh, Pose, Skeleton, Skin
from .pose import forward_kinematics
from .sample import sample_clip, sample_morph_weights
from .skinning import deform


@dataclass(eq=False)
class Rig:
    """A skeleton with optional mesh and skin, and its clips. The Python API:

    >>> rig = skincli.load("assets/cat")
    >>> pose = rig.sample(0.5, animation=0)
    >>> vertices = rig.deform(pose)
    """

    skeleton: Skeleton
    animations: list[Clip] = field(default_factory=list)
    mesh: Mesh | None = None
    skin: Skin | None = None
    name: str = "rig"
    source: str | None = None
    findings: list[Finding] = field(default_factory=list)
    # What the file declares about itself, for inspect: e.g. {"format": "FBX 7.4",
    # "unit": "cm", "up": "+Y", "front": "+Z"}. Coordinates are never converted.
    metadata: dict = field(default_factory=dict)
    # Readers validate while decoding and say so; a rig built through the Python API is
    # checked here once (validate.check_rig), so nothing is validated twice.
    checked: bool = field(default=False, repr=False)

    def __post_init__(self):
        if not self.checked:
            validate.check_rig(self)
            self.checked = True

    def clip(self, animation: int | str | Clip = 0) -> Clip:
        """A clip by index or name (or the clip itself). A name matches exactly, or else
        ignoring case when only one clip has it so; unknown names list close matches,
        ambiguous ones the candidates."""
        if isinstance(animation, Clip):
            return animation
        if not self.animations:
            raise SkincliError("has no animations", self.source, code="NO_ANIMATION")
        if isinstance(animation, str) and not animation.lstrip("-").isdigit():
            names = [clip.name for clip in self.animations]
            return self.animations[match_name("animation", animation, names, self.source)]
        index = int(animation)
        if not -len(self.animations) <= index < len(self.animations):
            raise SkincliError(f"animation index {index} out of range "
                               f"0..{len(self.animations) - 1}", self.source,
                               code="UNKNOWN_ANIMATION")
        return self.animations[index]

    def sample(self, time, animation: int | str | Clip = 0, interpolation: str | None = None,
               loop: bool = False) -> Pose:
        """Global joint transforms at ``time`` seconds (a scalar or an array of F times),
        with the mesh's morph target weights."""
        clip = self.clip(animation)
        local = sample_clip(clip, time, interpolation, loop)
        pose = forward_kinematics(self.skeleton, *local, times=np.asarray(time, float))
        if self.mesh is not None and self.mesh.morphs is not None:
            pose.morph_weights = sample_morph_weights(clip, time, self.mesh.morphs.defaults,
                                                      interpolation, loop)
        return pose

    def rest_pose(self) -> Pose:
        """The skeleton's own rest transforms posed (the default pose: a glTF's node
        transforms, a native rig's or BVH's rest pose), morph targets at their defaults.
        It is not always the pose the mesh was bound in: that one is the inverse bind
        matrices' (``--mode bind`` draws the mesh as stored)."""
        s = self.skeleton
        pose = forward_kinematics(s, s.rest_translations, s.rest_rotations, s.rest_scales)
        if self.mesh is not None and self.mesh.morphs is not None:
            pose.morph_weights = self.mesh.morphs.defaults.copy()
        return pose

    def deform(self, pose: Pose, method: str = "lbs", max_influences: int | None = None,
               normals: bool = False):
        """Skinned vertex positions (V, 3), or (F, V, 3) for a pose of F frames; with
        ``normals=True`` a (positions, normals) pair."""
        if self.mesh is None or self.skin is None:
            raise SkincliError("has no skinned mesh to deform", self.source, code="NO_MESH")
        positions, skinned_normals = deform(self.mesh, self.skin, pose, method, max_influences,
                                            with_normals=normals, morph_weights=pose.morph_weights)
        return (positions, skinned_normals) if normals else positions
