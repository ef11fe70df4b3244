"""Roles by the shape of the hierarchy, for skeletons whose names no scheme knows.

From the root of the largest tree, down single children to the first joint with three
or more branches: the hips. Its largest branch is the spine; the two branches most alike
in size that reach lowest are the legs. Up the spine, the first joint with three or more
branches is the chest: its two branches most alike are the arms, the one reaching highest
the neck and head. Along an a leg the two longest consecutive bones are the thigh and
shin, the joints after them the foot and toes; an arm is read from its end, where the
fingers branch or the chain stops: hand, forearm, upper arm, and the clavicle if one is
left. Left is told from right by the names where they
say it (``names.split_name``), else by the toes: a humanoid's feet point forward, and
left = up x forward.
"""

from __future__ import annotations

import re

import numpy as np

from ..model import Skeleton
from .names import SIDES, split_name

# A leaf named like this marks where a bone ends (BVH End Sites, Mixamo's *_End).
END_NAME = re.compile(r"(end|nub|tip|top|site)\d*$", re.IGNORECASE)


def roles_by_topology(skeleton: Skeleton, positions: np.ndarray) -> dict[str, int]:
    """role -> joint (see the module text), or {} where the skeleton has no humanoid shape.
    positions: (J, 3) rest positions in world space."""
    tree = _Tree(skeleton)
    hips = tree.first_branching(tree.largest_root(), 3)
    if hips is None:
        return {}
    branches = sorted(tree.children[hips], key=tree.size.__getitem__, reverse=True)
    spine, others = branches[0], branches[1:]
    up = positions[tree.descendants(spine)].mean(axis=0) - positions[hips]
    legs = _pair(tree, others, lambda j: -positions[tree.descendants(j)] @ up)
    chest = tree.first_branching(spine, 3)
    if legs is None or chest is None:
        return {}
    top = lambda j: positions[tree.descendants(j)] @ up  # noqa: E731
    arms = _pair(tree, tree.children[chest], lambda j: tree.size[j])
    if arms is None:
        return {}
    neck_branch = max((c for c in tree.children[chest] if c not in arms),
                      key=lambda j: top(j).max(), default=None)
    roles = {"hips": hips, **_head_roles(tree, neck_branch)}
    limbs = [_limb(tree, positions, j, arm=k >= 2) for k, j in enumerate(legs + arms)]
    if not all(limbs):
        return {}
    sides = _sides(skeleton, positions, limbs, up)
    if sides is None:
        return {}
    for limb, side in zip(limbs, sides):
        roles.update({f"{role}_{side}": joint for role, joint in limb.items()})
    return roles


class _Tree:
    """Children lists, subtree sizes and the joints of each subtree."""

    def __init__(self, skeleton: Skeleton):
        self.skeleton = skeleton
        count = skeleton.joint_count
        self.children = [[] for _ in range(count)]
        for j, p in enumerate(skeleton.parents):
            if p >= 0:
                self.children[p].append(j)
        self.size = np.ones(count, np.int64)
        for j in range(count - 1, -1, -1):  # parents come first, so children are summed first
            if skeleton.parents[j] >= 0:
                self.size[skeleton.parents[j]] += self.size[j]

    def largest_root(self) -> int:
        roots = np.flatnonzero(self.skeleton.parents < 0)
        return int(roots[np.argmax(self.size[roots])])

    def descendants(self, joint: int) -> list[int]:
        found, stack = [], [joint]
        while stack:
            j = stack.pop()
            found.append(j)
            stack.extend(self.children[j])
        return found

    def first_branching(self, joint: int, branches: int) -> int | None:
        """Down the largest child from ``joint`` to the first joint with ``branches``
        children of two joints or more."""
        while joint is not None:
            substantial = [c for c in self.children[joint] if self.size[c] >= 2]
            if len(substantial) >= branches:
                return joint
            joint = max(self.children[joint], key=self.size.__getitem__, default=None)
        return None

    def chain(self, joint: int) -> list[int]:
        """Down single children from ``joint`` to a branching joint or a leaf, leaving out a
        leaf named as an end."""
        chain = [joint]
        while len(self.children[chain[-1]]) == 1:
            chain.append(self.children[chain[-1]][0])
        last = chain[-1]
        if len(chain) > 1 and not self.children[last] and END_NAME.search(self.skeleton.names[last]):
            chain.pop()
        return chain


def _pair(tree: _Tree, candidates: list[int], lowness) -> tuple[int, int] | None:
    """Of the candidate branches, the two of equal size that score highest on ``lowness``."""
    best, best_score = None, -np.inf
    for i, a in enumerate(candidates):
        for b in candidates[i + 1:]:
            if tree.size[a] == tree.size[b] and tree.size[a] >= 3:
                score = min(np.max(lowness(a)), np.max(lowness(b)))
                if score > best_score:
                    best, best_score = (a, b), score
    return best


def _head_roles(tree: _Tree, branch: int | None) -> dict[str, int]:
    if branch is None:
        return {}
    chain = tree.chain(branch)
    return {"head": chain[-1]} if len(chain) == 1 else {"neck": chain[0], "head": chain[-1]}


def _limb(tree: _Tree, positions: np.ndarray, branch: int, arm: bool) -> dict[str, int]:
    """role -> joint along one limb. A leg: its two longest consecutive bones are the thigh
    and shin, then the foot and toes. An arm, from its end (the hand, where the fingers
    branch or the chain stops): forearm, upper arm and the clavicle before them."""
    chain = tree.chain(branch)
    if len(chain) < 3:
        return {}
    if arm:
        names = ("shoulder", "upper_arm", "forearm", "hand")[-len(chain):]
        return dict(zip(names, chain[-len(names):]))
    lengths = np.linalg.norm(np.diff(positions[chain], axis=0), axis=1)
    start = int(np.argmax(lengths[:-1] + lengths[1:]))
    names = ("thigh", "shin", "foot", "toes")
    return {name: chain[start + k] for k, name in enumerate(names) if start + k < len(chain)}


def _sides(skeleton: Skeleton, positions, limbs: list[dict], up) -> list[str] | None:
    """"l"/"r" for the two legs then the two arms: by the names, else by the feet."""
    said = []
    for limb in limbs:
        sides = {split_name(skeleton.names[j])[0] for j in limb.values()} - {None}
        said.append(sides.pop() if len(sides) == 1 else None)
    if all(said) and said[0] != said[1] and said[2] != said[3]:
        return said
    legs = limbs[:2]
    if not all("toes" in leg and "foot" in leg for leg in legs):
        return None
    forward = sum(positions[leg["toes"]] - positions[leg["foot"]] for leg in legs)
    left = np.cross(up, forward)
    order = []
    for pair in (limbs[:2], limbs[2:]):
        # A limb's mean, not its root: CMU's clavicles both start on the spine.
        across = [positions[list(limb.values())].mean(axis=0) @ left for limb in pair]
        order += list(SIDES) if across[0] > across[1] else list(SIDES[::-1])
    return order
