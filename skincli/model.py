"""The model at the bottom of skincli: plain arrays for a skeleton, its clips, a skin,
a mesh and a pose, and the interpolation codes of clip channels.

Nothing here knows a file format or an algorithm: readers in ``skincli.formats``
convert into these classes, the pipeline's steps (``sample``, ``pose``, ``skinning``)
compute with them, and this module imports none of them. Conventions:
``skincli.conventions``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .errors import SkincliError, match_name

# Per-channel interpolation codes in Clip.interpolation.
LINEAR, STEP, CUBICSPLINE = 0, 1, 2
INTERPOLATION_NAMES = {"linear": LINEAR, "step": STEP, "cubicspline": CUBICSPLINE}
# Channel columns of Clip.interpolation.
TRANSLATION, ROTATION, SCALE = 0, 1, 2


@dataclass(eq=False)
class Skeleton:
    """A joint hierarchy with each joint's rest transform relative to its parent.

    names: J joint names. parents: (J,) int32, parents[j] < j, roots -1.
    rest_translations (J, 3), rest_rotations (J, 4) unit (x, y, z, w),
    rest_scales (J, 3) or None for no scale. The rest pose is what a clip falls back to
    for joints it does not animate.
    """

    names: list[str]
    parents: np.ndarray
    rest_translations: np.ndarray
    rest_rotations: np.ndarray
    rest_scales: np.ndarray | None = None

    def __post_init__(self):
        self.parents = np.asarray(self.parents, dtype=np.int32)
        if np.any(self.parents >= np.arange(len(self.parents))):
            raise ValueError("skeleton parents must come before their children")

    @property
    def joint_count(self) -> int:
        return len(self.names)

    @cached_property
    def depth_levels(self) -> list[np.ndarray]:
        """Joint indices grouped by depth (roots first): forward kinematics handles one
        level per numpy step, so its Python loop runs over depth, not joints."""
        depth = np.zeros(self.joint_count, dtype=np.int32)
        for j, p in enumerate(self.parents):
            if p >= 0:
                depth[j] = depth[p] + 1
        return [np.flatnonzero(depth == d) for d in range(depth.max(initial=0) + 1)]

    def children(self, joint: int) -> np.ndarray:
        return np.flatnonzero(self.parents == joint)

    def index(self, joint: int | str, file: str | None = None) -> int:
        """A joint's index from its index or name; unknown names list close matches."""
        if isinstance(joint, (int, np.integer)) or (isinstance(joint, str) and joint.isdigit()):
            j = int(joint)
            if not 0 <= j < self.joint_count:
                raise SkincliError(f"joint index {j} out of range 0..{self.joint_count - 1}",
                                   file, code="UNKNOWN_JOINT")
            return j
        return match_name("joint", str(joint), self.names, file)


@dataclass(eq=False)
class Clip:
    """One animation: local joint transforms at key times.

    times (F,) seconds, strictly increasing. translations (F, J, 3), rotations (F, J, 4),
    scales (F, J, 3) or None. fps: the nominal key rate, which defines "frame" units.
    interpolation (J, 3) uint8: per joint, the LINEAR/STEP/CUBICSPLINE code of its
    translation, rotation and scale channel. tangents: for CUBICSPLINE channels,
    {"translation"|"rotation"|"scale": (in, out)}, each shaped like the values, in units
    per second; rotation values on such channels are raw spline values, normalized only
    after sampling, as glTF specifies.
    """

    name: str
    times: np.ndarray
    translations: np.ndarray
    rotations: np.ndarray
    scales: np.ndarray | None = None
    fps: float = 30.0
    interpolation: np.ndarray | None = None
    tangents: dict[str, tuple[np.ndarray, np.ndarray]] | None = None
    # Morph target weights (F, M) at the key times, for the mesh's M targets (see
    # MorphTargets), or None when the clip leaves them at their defaults; the mode of each
    # target's channel (M,) uint8, and for CUBICSPLINE ones (in, out) tangents (F, M).
    morph_weights: np.ndarray | None = None
    morph_interpolation: np.ndarray | None = None
    morph_tangents: tuple[np.ndarray, np.ndarray] | None = None

    def __post_init__(self):
        self.times = np.asarray(self.times, dtype=np.float64)
        if self.interpolation is None:
            self.interpolation = np.full((self.translations.shape[1], 3), LINEAR, np.uint8)
        if self.morph_weights is not None and self.morph_interpolation is None:
            self.morph_interpolation = np.full(self.morph_weights.shape[1], LINEAR, np.uint8)

    @property
    def frame_count(self) -> int:
        return len(self.times)

    @property
    def joint_count(self) -> int:
        return self.translations.shape[1]

    @property
    def start(self) -> float:
        return float(self.times[0])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0])

    def animated_joints(self, tolerance: float = 1e-9) -> np.ndarray:
        """Indices of joints whose local transform changes during the clip."""
        moves = np.ptp(self.translations, axis=0).max(axis=-1) > tolerance
        # q and -q are the same rotation: compare |dot| with the first key.
        dots = np.abs(np.sum(self.rotations * self.rotations[:1], axis=-1))
        moves |= (1.0 - dots.min(axis=0)) > tolerance
        if self.scales is not None:
            moves |= np.ptp(self.scales, axis=0).max(axis=-1) > tolerance
        return np.flatnonzero(moves)


@dataclass(eq=False)
class Skin:
    """Per-vertex joint influences.

    indices (V, K) int32 into the skin's bones; weights (V, K) float64, each row summing
    to 1. joints (B,) int32: the skeleton joint of each bone. inverse_bind (B, 4, 4):
    each bone's inverse bind matrix, taking mesh (bind) space into the bone's space.
    For native rigs bones and joints are the same list; glTF scenes with several skins,
    or meshes moved rigidly by a node, add bones of their own.
    """

    indices: np.ndarray
    weights: np.ndarray
    joints: np.ndarray
    inverse_bind: np.ndarray

    @property
    def influence_count(self) -> int:
        return self.indices.shape[1]

    @property
    def bone_count(self) -> int:
        return len(self.joints)

    def joint_weights(self, joint: int) -> np.ndarray:
        """(V,) total weight of one skeleton joint on every vertex."""
        vertex_joint = self.joints[self.indices]
        return np.sum(np.where(vertex_joint == joint, self.weights, 0.0), axis=1)


@dataclass(eq=False)
class MeshGroup:
    """A run of triangles with one material: faces[start:stop]. double_sided: back
    faces are drawn (lit with the flipped normal); False: they are culled, as glTF's
    doubleSided false asks. None: the format does not say (OBJ, FBX), drawn double-sided.
    (Where culling cannot change the picture, a closed opaque surface, it is culled anyway:
    ``render.gl.draws_back_faces``.)"""

    start: int
    stop: int
    base_color: tuple[float, float, float, float] = (0.8, 0.8, 0.8, 1.0)
    texture: np.ndarray | None = None  # (H, W, 3|4) uint8, sampled with Mesh.uv
    name: str = ""
    double_sided: bool | None = None


@dataclass(eq=False)
class MorphTargets:
    """A mesh's morph targets (blend shapes), stored over the vertices any of them moves:
    vertices (N,) int32 indices into the mesh, positions (M, N, 3) position offsets and
    normals (M, N, 3) normal offsets or None, for M targets with names (M,) and
    defaults (M,) weights used where no clip animates them. A posed mesh is
    bind + Σ_m w_m positions[m] before skinning (glTF 2.0, 3.7.2.2)."""

    vertices: np.ndarray
    positions: np.ndarray
    normals: np.ndarray | None = None
    names: list[str] = field(default_factory=list)
    defaults: np.ndarray | None = None

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.int32)
        self.positions = np.asarray(self.positions, dtype=np.float64)
        count = len(self.positions)
        if not self.names:
            self.names = [f"target{m}" for m in range(count)]
        self.defaults = (np.zeros(count) if self.defaults is None
                         else np.asarray(self.defaults, dtype=np.float64))

    @property
    def count(self) -> int:
        return len(self.positions)

    @classmethod
    def from_dense(cls, positions, normals=None, names=(), defaults=None) -> "MorphTargets":
        """From offsets of every vertex, positions (M, V, 3) and normals or None: only
        the vertices some target moves are kept."""
        positions = np.asarray(positions, dtype=np.float64)
        moved = np.any(positions != 0, axis=(0, 2))
        if normals is not None:
            normals = np.asarray(normals, dtype=np.float64)
            moved |= np.any(normals != 0, axis=(0, 2))
        kept = np.flatnonzero(moved)
        return cls(kept, positions[:, kept], None if normals is None else normals[:, kept],
                   list(names), defaults)


@dataclass(eq=False)
class Mesh:
    """A triangle mesh in bind pose. vertices (V, 3), faces (T, 3) int32, normals (V, 3)
    unit; uv (V, 2) and colors (V, 4) optional; groups split the faces by material;
    morphs: its morph targets or None."""

    vertices: np.ndarray
    faces: np.ndarray
    normals: np.ndarray | None = None
    uv: np.ndarray | None = None
    colors: np.ndarray | None = None
    groups: list[MeshGroup] = field(default_factory=list)
    morphs: MorphTargets | None = None

    def __post_init__(self):
        self.vertices = np.asarray(self.vertices, dtype=np.float64)
        self.faces = np.asarray(self.faces, dtype=np.int32).reshape(-1, 3)
        if self.normals is None:
            self.normals = vertex_normals(self.vertices, self.faces)
        if not self.groups:
            self.groups = [MeshGroup(0, len(self.faces))]

    @property
    def vertex_count(self) -> int:
        return len(self.vertices)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Area-weighted vertex normals, (..., V, 3) for vertices (..., V, 3)."""
    a, b, c = (vertices[..., faces[:, i], :] for i in range(3))
    face_normals = np.cross(b - a, c - a)  # length = 2 * area: the area weighting
    normals = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(normals, (..., faces[:, i], slice(None)), face_normals)
    length = np.linalg.norm(normals, axis=-1, keepdims=True)
    return normals / np.where(length > 0, length, 1.0)


@dataclass(eq=False)
class Pose:
    """Global joint transforms of one or more frames: matrices (..., J, 4, 4);
    translations (..., J, 3) and rotations (..., J, 4) are their rigid parts;
    morph_weights (..., M) the mesh's morph target weights, or None for the defaults."""

    matrices: np.ndarray
    translations: np.ndarray
    rotations: np.ndarray
    times: np.ndarray | None = None
    morph_weights: np.ndarray | None = None
