"""Which source joint drives which target joint: ``JointMap``, found automatically
(``auto_map``) or read from a two-column file (``read_map_file``).

A map holds each skeleton's roles (``names.ROLES``: hips, neck, head, the limbs), which
the solver matches as chains, and extra pairs: joints both skeletons name alike that no
role covers (fingers of two Mixamo rigs, every joint of a rig retargeted onto itself),
which follow their source joint's rotation.
"""

from __future__ import annotations

import shlex
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import SkincliError, unknown_name
from ..model import Skeleton
from .names import ESSENTIAL, ROLES, name_keys, path_between, roles_by_name, valid_roles
from .topology import roles_by_topology


@dataclass(frozen=True)
class JointMap:
    """source_roles, target_roles: role -> joint index, for the roles both skeletons
    have; extras: (source joint, target joint) pairs beyond them; how: how each side's
    roles were found, e.g. "names (mixamo) -> names (skincli)"."""

    source_roles: dict
    target_roles: dict
    extras: tuple = ()
    how: str = ""

    def pairs(self) -> list[tuple[int, int]]:
        """(source, target) of every role and extra, roles first in ROLES order."""
        roles = [(self.source_roles[r], self.target_roles[r]) for r in ROLES if r in self.target_roles]
        return roles + list(self.extras)


def find_roles(skeleton: Skeleton, positions: np.ndarray) -> tuple[str, dict[str, int]]:
    """(how, role -> joint): by the naming schemes, else by topology; ("none", {}) when
    neither finds a humanoid."""
    scheme, roles = roles_by_name(skeleton)
    if roles:
        return f"names ({scheme})", roles
    roles = roles_by_topology(skeleton, positions)
    if roles and all(r in roles for r in ESSENTIAL) and valid_roles(skeleton, roles):
        return "topology", roles
    return "none", {}


def auto_map(source: Skeleton, source_positions, target: Skeleton, target_positions,
             source_file=None) -> JointMap:
    """Roles on both sides, plus every joint the two skeletons name alike (by
    ``names.split_name``) that no role or chain of the target covers."""
    source_how, source_roles = find_roles(source, source_positions)
    target_how, target_roles = find_roles(target, target_positions)
    common = [r for r in ROLES if r in source_roles and r in target_roles]
    source_roles = {r: source_roles[r] for r in common}
    target_roles = {r: target_roles[r] for r in common}
    taken = set(chain_joints(target, target_roles)) | set(target_roles.values())
    extras = same_names(source, target, set(source_roles.values()), taken)
    if not common and not extras:
        raise SkincliError(f"cannot map {_describe(source)} onto {_describe(target)}: neither "
                           "looks like a humanoid (by its names or its hierarchy) and they share "
                           "no joint names; give a map file (--map FILE)", source_file,
                           code="RETARGET_NO_MAP")
    return JointMap(source_roles, target_roles, tuple(extras), f"{source_how} -> {target_how}")


def same_names(source: Skeleton, target: Skeleton, used_source, taken) -> list[tuple[int, int]]:
    """(source, target) pairs of joints named alike, each joint at most once."""
    keys = {}
    for j, key in enumerate(name_keys(source)):
        keys.setdefault(key, j)
    pairs = []
    for t, key in enumerate(name_keys(target)):
        s = keys.get(key)
        if t not in taken and s is not None and s not in used_source:
            pairs.append((s, t))
    return pairs


def chain_joints(skeleton: Skeleton, roles: dict[str, int]) -> list[int]:
    """The joints between the roles that the solver drives as chains: the spine (between
    hips and neck, or head) and the joints between one limb role and the next."""
    found = []
    for upper, lower in role_links(roles):
        found += path_between(skeleton.parents, roles[upper], roles[lower])[1:-1]
    return found


def role_links(roles: dict[str, int]) -> list[tuple[str, str]]:
    """(upper role, lower role) pairs, each a run of bones the solver treats as one."""
    torso_top = "neck" if "neck" in roles else "head"
    links = [("hips", torso_top), ("neck", "head")]
    for side in ("l", "r"):
        limb = ["shoulder", "upper_arm", "forearm", "hand"], ["thigh", "shin", "foot", "toes"]
        for chain in limb:
            named = [f"{r}_{side}" for r in chain]
            links += list(zip(named, named[1:]))
    return [(a, b) for a, b in links if a in roles and b in roles]


def _describe(skeleton: Skeleton) -> str:
    return f"a skeleton of {skeleton.joint_count} joints ({', '.join(skeleton.names[:3])}, ...)"


# ---------------------------------------------------------------- map files


def read_map_file(path, source: Skeleton, source_positions, target: Skeleton,
                  target_positions) -> JointMap:
    """A map file: one pair a line, ``SOURCE_JOINT TARGET_JOINT`` (names with spaces in
    double quotes), ``#`` comments. The roles are the target's (by names or topology)
    where the file maps their joints, else the source's carried over by the file; every
    other pair is an extra."""
    pairs = _read_pairs(Path(path), source, target)
    how, target_roles = find_roles(target, target_positions)
    by_target = {t: s for s, t in pairs}
    roles = {r: (by_target[j], j) for r, j in target_roles.items() if j in by_target}
    if not roles:
        how, source_roles = find_roles(source, source_positions)
        by_source = {s: t for s, t in pairs}
        roles = {r: (j, by_source[j]) for r, j in source_roles.items() if j in by_source}
    role_targets = {t for _, t in roles.values()}
    extras = tuple((s, t) for s, t in pairs if t not in role_targets)
    return JointMap({r: s for r, (s, _) in roles.items()}, {r: t for r, (_, t) in roles.items()},
                    extras, f"file {Path(path).name} (roles by {how})")


def _read_pairs(path: Path, source: Skeleton, target: Skeleton) -> list[tuple[int, int]]:
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise SkincliError("no such map file", path, code="FILE_NOT_FOUND") from None
    except (OSError, UnicodeDecodeError) as error:
        raise SkincliError(f"cannot read the map file: {error}", path, code="FILE_UNREADABLE") from None
    pairs, seen = [], {}
    for line_no, line in enumerate(text.splitlines(), start=1):
        place = f"line {line_no}"
        try:
            fields = shlex.split(line, comments=True)
        except ValueError as error:
            raise SkincliError(f"{error}", path, place, "MAP_SYNTAX") from None
        if not fields:
            continue
        if len(fields) != 2:
            raise SkincliError(f"expected 'SOURCE_JOINT TARGET_JOINT', found {len(fields)} "
                               "names (quote names with spaces)", path, place, "MAP_SYNTAX")
        s, t = (_joint(skeleton, name, side, path, place)
                for skeleton, name, side in ((source, fields[0], "source"), (target, fields[1], "target")))
        if t in seen:
            raise SkincliError(f"target joint {fields[1]!r} is mapped twice (first on line "
                               f"{seen[t]})", path, place, "MAP_DUPLICATE")
        seen[t] = line_no
        pairs.append((s, t))
    if not pairs:
        raise SkincliError("the map file maps no joints", path, code="MAP_EMPTY")
    return pairs


def _joint(skeleton: Skeleton, name: str, side: str, path, place) -> int:
    if name in skeleton.names:
        return skeleton.names.index(name)
    message = unknown_name("joint", name, skeleton.names).finding.message
    raise SkincliError(message.replace("no joint", f"the {side} has no joint", 1), path, place,
                       "MAP_UNKNOWN_JOINT")
