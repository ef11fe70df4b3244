"""The retargeting solve: the source's world pose, frame by frame, onto the target's joints.

Every driven target joint j gets a world rotation C_j (F, 4) applied to its rest world
rotation: G_j = C_j ⊗ R_j. Two kinds of joints:

- Chains (the spine between hips and neck, the neck up to the head, upper arm, forearm,
  thigh, shin), matched by direction. The source's chain is a polyline through its joints;
  the target's joints are placed along it at their own fractions of the chain's length,
  so the bend is shared out however the two divide the chain (CMU's LowerBack, Spine and
  Spine1 against three spine joints). A last turn about the chain's first joint puts the
  chain's end on the ray the source's end lies on, seen from the chain's anchor (the
  hips for the spine): the end points match exactly. Twist comes with
  C = swing(C0 ⊗ Rc · d_rest -> d) ⊗ C0 ⊗ Rc: C0 the source joint's change of world
  rotation since its rest pose, Rc the rest correction (the swing that points the
  target's rest bone along the source's rest bone: T-pose onto A-pose), and the
  shortest swing that is left (none on a rigid source bone). The roll is the source's,
  continuous in time, so nothing flips where a direction alone would leave it open.
- Joints set by rotation alone (hips, head, clavicles, hands, feet, toes, extra pairs):
  C = C0 ⊗ Rc, where Rc keeps what the rest poses share: the pelvis frame for the hips;
  for feet the shin's Rc (a foot keeps its rest relation to the shin, wherever each
  skeleton puts its ankle), then the turn about up that matches the feet's headings;
  none for head and clavicles; the parent's for the rest.

Unmapped target joints keep their rest rotation relative to their parent; every joint
keeps its rest translation but the hips, which go where the source's go, turned onto the
target's axes and scaled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import quat
from .names import path_between

# Degenerate lengths and directions, relative to the chain's length.
TINY = 1e-9


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The shortest rotation taking directions a onto b, (..., 3) -> (..., 4). Opposite
    directions get a half turn about an axis perpendicular to a; zero vectors none."""
    a = _unit(a)
    b = _unit(b)
    dot = np.sum(a * b, axis=-1, keepdims=True)
    q = np.concatenate([np.cross(a, b), 1.0 + dot], axis=-1)
    opposite = (q[..., 3] < 1e-12) & (np.linalg.norm(a, axis=-1) > 0)
    if opposite.any():
        helper = np.where(np.abs(a[opposite][:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        q[opposite] = np.concatenate([_unit(np.cross(a[opposite], helper)),
                                      np.zeros((int(opposite.sum()), 1))], axis=-1)
    degenerate = np.linalg.norm(q, axis=-1) < 1e-300
    q[degenerate] = [0.0, 0.0, 0.0, 1.0]
    return quat.normalize(q)


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v, dtype=float), where=length > 0)


@dataclass
class Chain:
    """Target joints matched to a run of the source by direction (see the module text).

    target (n,): the driven joints, parents first, each moving the bone to the next (the
    last to the chain's end); anchor: the (source, target) joints the end is seen from;
    source_points (m,): the source's joints from its anchor to its end; segment, u
    (n + 1,): where the target's joints and end fall on the source's polyline; twist
    (n,): the source joint whose rotation each target joint follows; rest_directions
    (n, 3) and lengths (n,): the target's bones at rest; correction (n, 4): Rc."""

    target: np.ndarray
    anchor: tuple[int, int]
    source_points: np.ndarray
    segment: np.ndarray
    u: np.ndarray
    twist: np.ndarray
    rest_directions: np.ndarray
    lengths: np.ndarray
    correction: np.ndarray | None = None


def build_chain(source_parents, source_rest, target_parents, target_rest, source_link,
                target_link, anchor_driven: bool) -> Chain | None:
    """The chain from the anchor to the end of a link ((anchor, end) joints on each side);
    the target's anchor is driven too unless ``anchor_driven`` is False (the hips, set
    as a joint of its own, anchor the spine). None where either side has no length."""
    source_path = path_between(source_parents, *source_link)
    target_path = path_between(target_parents, *target_link)
    tau, source_length = _fractions(source_rest[source_path])
    sigma, target_length = _fractions(target_rest[target_path])
    first = 0 if anchor_driven else 1
    if source_length < TINY or target_length < TINY or len(target_path) - first < 2:
        return None
    sigma = sigma[first:]
    last = len(source_path) - 2
    segment = np.clip(np.searchsorted(tau, sigma, side="right") - 1, 0, last)
    span = tau[segment + 1] - tau[segment]
    u = np.where(span > 0, (sigma - tau[segment]) / np.where(span > 0, span, 1.0), 0.0)
    middle = np.clip(np.searchsorted(tau, 0.5 * (sigma[:-1] + sigma[1:]), side="right") - 1, 0, last)
    middle[-1] = last  # the last joint follows the one that carries what comes after
    bones = np.diff(target_rest[target_path[first:]], axis=0)
    return Chain(np.array(target_path[first:-1]), (source_link[0], target_link[0]),
                 np.array(source_path), segment, np.clip(u, 0.0, 1.0),
                 np.array(source_path)[middle], _unit(bones), np.linalg.norm(bones, axis=1))


def _fractions(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Cumulative arc length of a polyline as fractions of its length, and the length."""
    steps = np.linalg.norm(np.diff(points, axis=0), axis=1)
    total = float(steps.sum())
    return np.concatenate([[0.0], np.cumsum(steps)]) / (total if total > 0 else 1.0), total


def chain_directions(chain: Chain, source_positions, pivot, anchor) -> np.ndarray:
    """(F, n, 3) world directions of the chain's target bones: the source polyline
    sampled at the target's fractions, then turned about ``pivot`` (F, 3), the first
    joint's position, so the end lies on the source's ray from ``anchor`` (F, 3).
    source_positions: (F, Js, 3) in the target's axes."""
    points = source_positions[:, chain.source_points]
    start, stop = points[:, chain.segment], points[:, chain.segment + 1]
    sampled = start + chain.u[None, :, None] * (stop - start)
    directions = _unit(np.diff(sampled, axis=1))
    reach = np.einsum("n,fnk->fk", chain.lengths, directions)
    ray = _unit(points[:, -1] - source_positions[:, chain.anchor[0]])
    offset = anchor - pivot
    along = np.sum(offset * ray, axis=-1, keepdims=True)
    room = along**2 - np.sum(offset**2, axis=-1, keepdims=True) + np.sum(reach**2, axis=-1, keepdims=True)
    aim = offset + (np.sqrt(np.maximum(room, 0.0)) - along) * ray  # |aim| = |reach| when room >= 0
    turn = swing(reach, aim)
    return quat.rotate(turn[:, None], directions)


def chain_rotations(chain: Chain, source_positions, delta, pivot, anchor) -> np.ndarray:
    """(F, n, 4) world rotations C of the chain's joints (module text). delta: (F, Js, 4)
    the source joints' change of world rotation since rest, in the target's axes."""
    directions = chain_directions(chain, source_positions, pivot, anchor)
    base = quat.multiply(delta[:, chain.twist], chain.correction)
    current = quat.rotate(base, chain.rest_directions)
    return quat.multiply(swing(current, directions), base)


# ---------------------------------------------------------------- the whole skeleton

# Role links matched by direction; the other links (clavicle, foot) by rotation.
DIRECTION_LINKS = {("hips", "neck"), ("hips", "head"), ("neck", "head")} | {
    (f"{a}_{s}", f"{b}_{s}") for s in "lr"
    for a, b in [("upper_arm", "forearm"), ("forearm", "hand"), ("thigh", "shin"), ("shin", "foot")]}
# The rest correction of joints set by rotation, by role (without side); others inherit
# their parent's.
CORRECTIONS = {"hips": "frame", "foot": "heading", "shoulder": "none", "head": "none"}


@dataclass
class Solver:
    """A source and target pair prepared once (``build_solver``); ``solve`` per clip.

    parents (Jt,); rest_positions (Jt, 3), rest_rotations (Jt, 4): the target's rest pose
    in world space; rest_local (Jt, 4), rest_translations (Jt, 3): relative to the parents;
    joint_scales (Jt,): each joint's world scale at rest (1 without scale);
    source_rest_rotations (Js, 4); axes (3, 3): source axes -> target axes; scale;
    root: the (source, target) joints whose position is carried over, or None; chains:
    by their first joint; rest_joints: (targets, sources, corrections (K, 4)) of the joints
    set by rotation alone."""

    parents: np.ndarray
    rest_positions: np.ndarray
    rest_rotations: np.ndarray
    rest_local: np.ndarray
    rest_translations: np.ndarray
    joint_scales: np.ndarray
    source_rest_rotations: np.ndarray
    axes: np.ndarray
    scale: float
    root: tuple[int, int] | None
    chains: dict
    rest_joints: tuple

    @property
    def driven(self) -> np.ndarray:
        """The target joints the source moves, sorted."""
        joints = [c.target for c in self.chains.values()] + [self.rest_joints[0]]
        return np.unique(np.concatenate(joints)).astype(np.int64)

    def solve(self, positions: np.ndarray, rotations: np.ndarray):
        """The source's world pose (F, Js, 3), (F, Js, 4) -> the target's local
        translations (F, Jt, 3) and rotations (F, Jt, 4)."""
        aligned = positions @ self.axes.T
        spin = quat.from_matrix(self.axes)
        delta = quat.multiply(quat.multiply(spin, quat.multiply(
            rotations, quat.conjugate(self.source_rest_rotations))), quat.conjugate(spin))
        count, joints = len(positions), len(self.parents)
        change = np.empty((count, joints, 4))
        targets, sources, corrections = self.rest_joints
        change[:, targets] = quat.multiply(delta[:, sources], corrections)
        driven = np.zeros(joints, bool)
        driven[targets] = True
        root = None if self.root is None else self.scale * aligned[:, self.root[0]]
        world_t, world_q = np.empty((count, joints, 3)), np.empty((count, joints, 4))
        for j, p in enumerate(self.parents):
            world_t[:, j] = self._position(j, p, world_t, world_q, root)
            chain = self.chains.get(j)
            if chain is not None:
                change[:, chain.target] = chain_rotations(chain, aligned, delta, world_t[:, j],
                                                          world_t[:, chain.anchor[1]])
                driven[chain.target] = True
            if driven[j]:
                world_q[:, j] = quat.multiply(change[:, j], self.rest_rotations[j])
            else:
                world_q[:, j] = self.rest_rotations[j] if p < 0 else quat.multiply(
                    world_q[:, p], self.rest_local[j])
        return self._local(world_q, root, world_t)

    def _position(self, j, p, world_t, world_q, root):
        if self.root is not None and j == self.root[1]:
            return root
        if p < 0:
            return self.rest_positions[j]
        turned = quat.multiply(world_q[:, p], quat.conjugate(self.rest_rotations[p]))
        return world_t[:, p] + quat.rotate(turned, self.rest_positions[j] - self.rest_positions[p])

    def _local(self, world_q: np.ndarray, root, world_t):
        """Local transforms of a solved world pose: rest rotations kept exactly where the
        source moves nothing; the root's translation in its parent's space."""
        parents = self.parents
        rotations = np.broadcast_to(self.rest_local, world_q.shape).copy()
        driven = self.driven
        has_parent = driven[parents[driven] >= 0]
        roots = driven[parents[driven] < 0]
        rotations[:, has_parent] = quat.normalize(quat.multiply(
            quat.conjugate(world_q[:, parents[has_parent]]), world_q[:, has_parent]))
        rotations[:, roots] = world_q[:, roots]
        translations = np.broadcast_to(self.rest_translations, world_t.shape).copy()
        if self.root is not None:
            j = self.root[1]
            p = parents[j]
            translations[:, j] = root if p < 0 else quat.rotate(
                quat.conjugate(world_q[:, p]), root - world_t[:, p]) / self.joint_scales[p]
        return translations, rotations


def build_solver(source, source_rest, target, target_rest, joint_map, axes, scale) -> Solver:
    """A Solver for skeletons ``source`` and ``target`` with rest poses (``Pose``s of one
    frame), a ``mapping.JointMap``, the (3, 3) alignment of the source's axes onto the
    target's and the scale of the source's lengths onto the target's."""
    from .mapping import role_links

    source_roles, target_roles = joint_map.source_roles, joint_map.target_roles
    aligned = source_rest.translations @ axes.T
    target_positions = target_rest.translations
    chains, own = {}, {}
    for link in role_links(target_roles):
        if link not in DIRECTION_LINKS:
            continue
        chain = build_chain(source.parents, aligned, target.parents, target_positions,
                            [source_roles[r] for r in link], [target_roles[r] for r in link],
                            anchor_driven=link[0] != "hips")
        if chain is None:
            continue
        rest_directions = chain_directions(chain, aligned[None], target_positions[None, chain.target[0]],
                                           target_positions[None, chain.anchor[1]])[0]
        chain.correction = swing(chain.rest_directions, rest_directions)
        chains[int(chain.target[0])] = chain
        own.update({int(t): q for t, q in zip(chain.target, chain.correction)})
    pairs = _rotation_pairs(target, joint_map, chains)
    for role, (_, t) in pairs.items():
        kind = CORRECTIONS.get(role.rsplit("_", 1)[0] if role[-2:] in ("_l", "_r") else role)
        if kind is not None:
            parent = _inherited(target.parents, own)[target.parents[t]] if target.parents[t] >= 0 else None
            own[t] = _correction(kind, role, source_roles, target_roles, aligned, target_positions,
                                 axes[:, 1], parent)
    corrections = _inherited(target.parents, own)
    rest_targets = np.array([t for _, t in pairs.values()], np.int64)
    rest_sources = np.array([s for s, _ in pairs.values()], np.int64)
    root = ((source_roles["hips"], target_roles["hips"]) if "hips" in target_roles
            else _shallowest(target.parents, joint_map.extras))
    scales = np.linalg.norm(target_rest.matrices[:, :3, 0], axis=-1)
    return Solver(target.parents, target_positions, target_rest.rotations, target.rest_rotations,
                  target.rest_translations, scales, source_rest.rotations, axes, scale, root,
                  chains, (rest_targets, rest_sources, corrections[rest_targets]))


def _rotation_pairs(target, joint_map, chains) -> dict:
    """key -> (source, target) of the joints set by rotation alone: roles no chain drives
    (with the joints between a clavicle or foot and the next role), then the extras."""
    from .mapping import role_links

    chained = {int(t) for c in chains.values() for t in c.target}
    pairs = {}
    for role, t in sorted(joint_map.target_roles.items(), key=lambda item: item[1]):
        if t not in chained:
            pairs[role] = (joint_map.source_roles[role], t)
    for upper, lower in role_links(joint_map.target_roles):
        if (upper, lower) in DIRECTION_LINKS or upper not in pairs:
            continue
        between = path_between(target.parents, joint_map.target_roles[upper],
                               joint_map.target_roles[lower])[1:-1]
        pairs.update({f"{upper}:{t}": (joint_map.source_roles[upper], t) for t in between})
    pairs.update({f"extra:{t}": (s, t) for s, t in joint_map.extras if t not in chained})
    return pairs


def _correction(kind, role, source_roles, target_roles, aligned, target_positions, up, parent=None):
    """Rc of a joint set by rotation: "frame" (the hips: the frame of the thigh roots'
    line and the spine); "heading" (a foot: its parent's, the shin's, then the turn about
    up that brings the feet's headings together); "none"."""
    if kind == "frame":
        frames = [_frame(positions, roles) for positions, roles in
                  ((target_positions, target_roles), (aligned, source_roles))]
        if any(frame is None for frame in frames):
            return quat.identity()
        return quat.from_matrix(frames[1] @ frames[0].T)
    side = role[-1]
    toes, foot = f"toes_{side}", f"foot_{side}"
    if kind == "heading":
        # A foot keeps its rest relation to the shin, as a hand to the forearm: CMU's rest
        # splays the legs 20 degrees with the feet flat, and its ankles hold that relation
        # while it walks on vertical shins, its feet flat on the floor.
        shin = quat.identity() if parent is None else parent
        if toes not in target_roles:
            return shin
        target_foot = target_positions[target_roles[toes]] - target_positions[target_roles[foot]]
        flat = [quat.rotate(shin, target_foot), aligned[source_roles[toes]] - aligned[source_roles[foot]]]
        flat = [v - (v @ up) * up for v in flat]
        return quat.multiply(swing(flat[0], flat[1]), shin)
    return quat.identity()


def _frame(positions, roles) -> np.ndarray | None:
    """(3, 3) of the pelvis: x along the thigh roots (right to left), y toward the spine's
    top, z = x cross y."""
    top = roles.get("neck", roles.get("head"))
    if top is None or "thigh_l" not in roles or "thigh_r" not in roles:
        return None
    x = _unit(positions[roles["thigh_l"]] - positions[roles["thigh_r"]])
    y = positions[top] - positions[roles["hips"]]
    y = _unit(y - (y @ x) * x)
    return np.column_stack([x, y, np.cross(x, y)])


def _inherited(parents, own: dict) -> np.ndarray:
    """(J, 4): each joint's own correction, else its parent's (the identity at roots)."""
    corrections = quat.identity(len(parents))
    for j, p in enumerate(parents):
        corrections[j] = own[j] if j in own else (corrections[p] if p >= 0 else corrections[j])
    return corrections


def _shallowest(parents, extras) -> tuple[int, int] | None:
    """Without hips, the extra pair nearest the target's root carries the position."""
    from .names import joint_depths

    if not extras:
        return None
    depth = joint_depths(parents)
    return min(extras, key=lambda pair: depth[pair[1]])
