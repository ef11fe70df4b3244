"""The one frame path from requested times to posed geometry, shared by every command:

    poser = Poser(rig, Posing(animation="walk", method="dqs"))
    for frames in poser.chunks(times):        # CHUNK times at a time
        frames.positions, frames.normals      # (C, V, 3) skinned mesh, or None
        frames.joints                         # (C, J, 3) global joint positions

Each chunk is sampled (``sample``), posed (``pose``: forward kinematics, skinning
matrices) and skinned (``skinning.Deformer``, prepared once per render). A chunk is
``chunk_size`` frames (at most CHUNK, fewer for big meshes so its arrays stay near
CHUNK_BYTES), counted from the first requested time, so memory stays at one chunk
whatever the clip's length. A frame's bytes do not depend on which chunk it falls in
(the deformer chooses its code path once for the whole render), so workers may be given
any parts; they are still given whole chunks, which costs nothing.

``Posing`` says how: which clip (None: the rig's default pose, its skeleton's own rest
transforms), an interpolation override, looping, the skinning method and influence
limit, ``bind`` for the mesh as stored with the rest skeleton (``--mode bind``), and
``mesh`` False for joints alone (``--mode skeleton``, or a rig without a mesh).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterator

import numpy as np

from .errors import SkincliError
from .pose import skinning_matrices

CHUNK = 32
# The numpy skinning path builds (frames, V, 3, 4) float64 blends: 96 bytes a vertex-frame.
CHUNK_BYTES = 64 * 2**20


def chunk_size(vertex_count: int) -> int:
    """Frames posed and skinned at once for a mesh of ``vertex_count`` vertices."""
    return max(1, min(CHUNK, CHUNK_BYTES // (96 * max(vertex_count, 1))))


@dataclass(frozen=True)
class Posing:
    animation: int | str | None = 0
    interpolation: str | None = None
    loop: bool = False
    method: str = "lbs"
    max_influences: int | None = None
    bind: bool = False
    mesh: bool = True


@dataclass
class Frames:
    """One chunk: frames ``start`` .. ``start + len(times)`` of the request."""

    start: int
    times: np.ndarray
    positions: np.ndarray | None
    normals: np.ndarray | None
    joints: np.ndarray

    def __len__(self) -> int:
        return len(self.times)


class Poser:
    """A rig and a Posing, prepared once (the clip looked up, the deformer built) for a
    render of ``frame_count`` frames in all."""

    def __init__(self, rig, posing: Posing, frame_count: int = 1):
        from .skinning import Deformer

        self.rig, self.posing = rig, posing
        self.clip = None if posing.animation is None else rig.clip(posing.animation)
        counted = rig.mesh.vertex_count if rig.mesh is not None and posing.mesh else rig.skeleton.joint_count
        self.chunk = chunk_size(counted)
        self.deformer = None
        if posing.mesh and not posing.bind:
            if rig.mesh is None:
                raise SkincliError("has no mesh to render; use --mode skeleton", rig.source,
                                   code="NO_MESH")
            if rig.skin is None:
                raise SkincliError("has no skin: use --mode bind", rig.source, code="NO_SKIN")
            self.deformer = Deformer(rig.mesh, rig.skin, posing.method, posing.max_influences,
                                     frame_count)

    @property
    def draws_mesh(self) -> bool:
        return self.posing.mesh

    def pose(self, times: np.ndarray):
        """The rig's Pose at ``times`` (T,): the clip sampled, or the default pose."""
        if self.clip is None:
            return _repeated(self.rig.rest_pose(), len(times))
        return self.rig.sample(times, self.clip, self.posing.interpolation, self.posing.loop)

    def frames(self, times: np.ndarray, start: int = 0, normals: bool = True) -> Frames:
        """One chunk of posed geometry at ``times``."""
        count = len(times)
        if self.posing.bind:
            rest = self.rig.rest_pose().translations
            joints = np.broadcast_to(rest, (count,) + rest.shape)
            positions = normal_vectors = None
            if self.posing.mesh:
                mesh = self.rig.mesh
                positions = np.broadcast_to(mesh.vertices, (count,) + mesh.vertices.shape)
                normal_vectors = np.broadcast_to(mesh.normals, positions.shape)
            return Frames(start, times, positions, normal_vectors, joints)
        pose = self.pose(times)
        positions = normal_vectors = None
        if self.deformer is not None:
            positions, normal_vectors = self.deformer(skinning_matrices(pose, self.rig.skin),
                                                      pose.morph_weights, normals)
        return Frames(start, times, positions, normal_vectors, pose.translations)

    def chunks(self, times, normals: bool = True, first: int = 0) -> Iterator[Frames]:
        """``frames`` of ``chunk`` times at a time. ``Frames.start`` counts from
        ``first`` at times[0]: 0 within a render plan (or a part of one), the part's first
        frame for a worker's share of an export."""
        times = np.atleast_1d(np.asarray(times, dtype=np.float64))
        for start in range(0, len(times), self.chunk):
            yield self.frames(times[start:start + self.chunk], first + start, normals)


def _repeated(pose, count: int):
    """A single pose repeated for ``count`` frames."""
    from .model import Pose

    def many(array):
        return None if array is None else np.broadcast_to(array, (count,) + np.shape(array))

    return Pose(many(pose.matrices), many(pose.translations), many(pose.rotations), None,
                many(pose.morph_weights))
