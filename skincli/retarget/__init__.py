"""Retargeting: one skeleton's clip played on another skeleton.

    >>> walk = skincli.load("walk.bvh")
    >>> body = skincli.load("mannequin")
    >>> clip = retarget(walk, walk.clip(0), body)      # a Clip on the mannequin's joints
    >>> body.sample(0.5, clip)

What it promises (docs/retarget.md): mapped target bones point the way the mapped source
bones point in world space once the source's up and forward axes are turned onto the
target's, whatever either rest pose is; the twist about each bone follows the source;
the hips move as the source's do, scaled by the ratio of the standing hip heights;
unmapped target joints keep their rest pose. The retargeted clip keeps the source clip's
key times and rate.

The steps: ``mapping`` (which joint drives which: roles by ``names`` or ``topology``, or
a map file), ``units`` (axes, standing hip heights, units), ``solve`` (chains by
direction, the rest by rotation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..model import LINEAR, STEP, Clip
from ..rig import Rig
from . import units
from .mapping import JointMap, auto_map, read_map_file
from .names import ESSENTIAL, ROLES
from .solve import Solver, build_solver

__all__ = ["retarget", "prepare", "Retargeting", "JointMap", "ROLES"]

# The mesh's vertices this close to its soles (in standing hip heights) are the sole's
# points that foot planting puts on the floor.
SOLE_DEPTH = 0.02


@dataclass
class Side:
    """What was measured on one skeleton: its axes (3, 3) (left, up, forward columns) or
    None, its proportions or None, its unit (metres per unit, name)."""

    axes: np.ndarray | None
    size: units.Proportions | None
    unit: tuple[float, str]


@dataclass
class Retargeting:
    """A source rig prepared for a target rig: the map, the axes and scale, the solver.
    ``clip(source_clip)`` retargets one clip; ``report()`` says what was found."""

    source: Rig
    target: Rig
    joint_map: JointMap
    axes: np.ndarray
    scale: float
    sides: tuple[Side, Side]
    solver: Solver
    notes: list[str] = field(default_factory=list)

    def clip(self, clip: Clip | int | str = 0, plant_feet: bool = False) -> Clip:
        """``clip`` of the source (a Clip, an index or a name) on the target's skeleton,
        keyed at the source clip's key times, interpolated linearly (or stepped where
        the source steps everywhere); with ``plant_feet``, the feet held where the
        source's rest (``feet``)."""
        clip = self.source.clip(clip)
        pose = self.source.sample(clip.times, clip)
        translations, rotations = self.solver.solve(pose.translations, pose.rotations)
        if plant_feet:
            translations, rotations = self._planted(clip, pose.translations, translations, rotations)
        target = self.target.skeleton
        scales = None
        if target.rest_scales is not None:
            scales = np.broadcast_to(target.rest_scales, translations.shape).copy()
        step = bool(np.all(clip.interpolation[:, 1] == STEP))
        interpolation = np.full((target.joint_count, 3), STEP if step else LINEAR, np.uint8)
        return Clip(clip.name, clip.times.copy(), translations, rotations, scales, clip.fps,
                    interpolation)

    def _planted(self, clip, source_positions, translations, rotations):
        from .feet import plant

        legs = self.legs()
        if not legs or self.solver.root is None:
            self.notes.append("no legs to plant: thigh, shin and foot must follow each other")
            return translations, rotations
        unplanted = Clip(clip.name, clip.times, translations, rotations, fps=clip.fps)
        aligned = self.scale * source_positions @ self.axes.T
        return plant(self.target.skeleton, unplanted, legs, self.solver.root[1], aligned,
                     self.sides[1].axes[:, 1], self.sides[1].size.hip_height)

    def legs(self) -> list:
        """The target's legs for foot planting (``feet.Leg``): thigh, shin and foot, each
        the parent of the next, on both skeletons' maps."""
        from .feet import Leg

        roles, size = self.joint_map.target_roles, self.sides[1].size
        parents = self.target.skeleton.parents
        if size is None:
            return []
        up = self.sides[1].axes[:, 1]
        legs = []
        for side in "lr":
            joints = [roles.get(f"{r}_{side}") for r in ("thigh", "shin", "foot")]
            if None in joints or parents[joints[1]] != joints[0] or parents[joints[2]] != joints[1]:
                continue
            carriers = [joints[2]] + ([roles[f"toes_{side}"]] if f"toes_{side}" in roles else [])
            soles, by = self._soles(carriers, up, size)
            legs.append(Leg(*joints, self.joint_map.source_roles[f"foot_{side}"], soles, by))
        return legs

    def _soles(self, carriers: list[int], up, size, most: int = 400):
        """Points of a foot's sole at rest and the joint carrying each: the mesh's vertices
        within SOLE_DEPTH of its soles that the foot or toes move most; without a mesh,
        the points of the soles under the ankle and the toes."""
        rest = self.solver.rest_positions
        mesh, skin = self.target.mesh, self.target.skin
        if mesh is not None and skin is not None:
            vertices = self.target.deform(self.target.rest_pose())
            strongest = skin.joints[np.take_along_axis(skin.indices, np.argmax(skin.weights, axis=1)[:, None],
                                                       axis=1)[:, 0]]
            near = (vertices @ up - size.sole < SOLE_DEPTH * size.hip_height) & np.isin(strongest, carriers)
            chosen = np.flatnonzero(near)[::max(1, int(np.count_nonzero(near)) // most + 1)]
            if len(chosen):
                return vertices[chosen], strongest[chosen].astype(np.int64)
        points = np.array([rest[j] - (rest[j] @ up - size.sole) * up for j in carriers])
        return points, np.array(carriers, np.int64)

    def report(self) -> dict:
        """The map, the unmapped joints on both sides, the axes, sizes, units and scale."""
        from .report import report

        return report(self)


def prepare(source: Rig, target: Rig, mapping: JointMap | str | Path | None = None) -> Retargeting:
    """Measure both rigs and map the source's joints onto the target's. mapping: None or
    "auto" (``mapping.auto_map``), a map file's path, or a JointMap."""
    source_rest, target_rest = source.rest_pose(), target.rest_pose()
    if mapping is None or str(mapping) == "auto":
        joint_map = auto_map(source.skeleton, source_rest.translations, target.skeleton,
                             target_rest.translations, source.source)
    elif isinstance(mapping, JointMap):
        joint_map = mapping
    else:
        joint_map = read_map_file(mapping, source.skeleton, source_rest.translations,
                                  target.skeleton, target_rest.translations)
    sides = measure(source, source_rest, joint_map.source_roles), measure(
        target, target_rest, joint_map.target_roles)
    axes, scale, notes = _alignment(*sides, source_rest, target_rest)
    solver = build_solver(source.skeleton, source_rest, target.skeleton, target_rest, joint_map,
                          axes, scale)
    return Retargeting(source, target, joint_map, axes, scale, sides, solver, notes)


def retarget(source: Rig, clip, target: Rig, mapping: JointMap | str | Path | None = None) -> Clip:
    """``clip`` (a Clip of ``source``, an index or a name) on ``target``'s skeleton."""
    return prepare(source, target, mapping).clip(clip)


def measure(rig: Rig, rest, roles: dict[str, int]) -> Side:
    """A rig's axes and proportions where its roles allow, and its unit."""
    positions = rest.translations
    axes = units.body_axes(positions, roles) if all(r in roles for r in ESSENTIAL) else None
    size = None
    if axes is not None:
        size = units.proportions(positions, roles, axes[:, 1], _descendants(rig.skeleton),
                                 _mesh_extent(rig, rest, axes[:, 1]))
    height = size.height if size is not None else float(np.ptp(positions[:, 1])) or 1.0
    return Side(axes, size, units.unit_guess(height, rig.metadata.get("unit_meters")))


def _alignment(source: Side, target: Side, source_rest, target_rest):
    """(axes, scale, notes): the source's axes onto the target's and the ratio of standing
    hip heights; the identity and the ratio of heights where a side has no legs to
    measure (the same skeleton on both sides gets 1)."""
    if source.size is not None and target.size is not None:
        return units.alignment(source.axes, target.axes), target.size.hip_height / source.size.hip_height, []
    heights = [float(np.ptp(rest.translations[:, 1])) for rest in (source_rest, target_rest)]
    scale = heights[1] / heights[0] if heights[0] > 0 and heights[1] > 0 else 1.0
    return np.eye(3), scale, ["no humanoid legs on both sides: axes kept, scaled by the "
                              "skeletons' heights"]


def _descendants(skeleton):
    children = [[] for _ in range(skeleton.joint_count)]
    for j, p in enumerate(skeleton.parents):
        if p >= 0:
            children[p].append(j)

    def under(joint):
        found, stack = [], [joint]
        while stack:
            found.append(stack.pop())
            stack.extend(children[found[-1]])
        return found
    return under


def _mesh_extent(rig: Rig, rest, up) -> tuple[float, float] | None:
    """The lowest and highest points of the rig's skinned mesh in the rest pose, along up."""
    if rig.mesh is None or rig.skin is None:
        return None
    heights = rig.deform(rest) @ up
    return float(heights.min()), float(heights.max())
