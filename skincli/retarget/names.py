"""Joint names -> the canonical roles of a humanoid, by the naming schemes in use.

A role is one of ``ROLES``, named as the bundled mannequin's joints are (``hips``,
``neck``, ``head``, then ``shoulder``, ``upper_arm``, ``forearm``, ``hand``, ``thigh``,
``shin``, ``foot``, ``toes`` with ``_l``/``_r``). The spine and the neck are not roles
joint by joint: they are the chains between ``hips``, ``neck`` and ``head`` in the
hierarchy, however many joints each skeleton divides them into.

A name is normalised before it is compared: a namespace (``mixamorig:``, ``Armature|``)
and a Rigify ``DEF-`` or 3ds Max ``Bip01`` prefix are dropped, the side is read off
(``Left``/``Right`` before or after, ``_l``/``.L`` after, ``L_``/``l `` before, Poser's
``lThigh``), and what is left is lower case letters and digits: ``mixamorig:LeftUpLeg``
is (l, ``upleg``), ``DEF-upper_arm.L.001`` is (l, ``upperarm001``), ``thigh_l`` is
(l, ``thigh``). Each scheme lists, per role, the normalised names it uses.
"""

from __future__ import annotations

import re

import numpy as np

from ..model import Skeleton

CENTRE_ROLES = ("hips", "neck", "head")
LIMB_ROLES = ("shoulder", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toes")
SIDES = ("l", "r")
ROLES = CENTRE_ROLES + tuple(f"{role}_{side}" for side in SIDES for role in LIMB_ROLES)
# Without these a skeleton is not a humanoid the retargeter can drive.
ESSENTIAL = ("hips", "thigh_l", "shin_l", "thigh_r", "shin_r", "upper_arm_l", "forearm_l",
             "upper_arm_r", "forearm_r")

# scheme -> role (limb roles without their side) -> the normalised names it goes by,
# preferred first.
SCHEMES = {
    "skincli": {"hips": ("hips",), "neck": ("neck",), "head": ("head",),
                "shoulder": ("shoulder",), "upper_arm": ("upperarm",), "forearm": ("forearm",),
                "hand": ("hand",), "thigh": ("thigh",), "shin": ("shin",), "foot": ("foot",),
                "toes": ("toes",)},
    # Mixamo, and the CMU / MotionBuilder (HumanIK) names most BVH files use.
    "mixamo": {"hips": ("hips",), "neck": ("neck",), "head": ("head",),
               "shoulder": ("shoulder",), "upper_arm": ("arm",), "forearm": ("forearm",),
               "hand": ("hand",), "thigh": ("upleg",), "shin": ("leg",), "foot": ("foot",),
               "toes": ("toebase", "toe")},
    "poser": {"hips": ("hip",), "neck": ("neck", "necklower"), "head": ("head",),
              "shoulder": ("collar",), "upper_arm": ("shldr", "shldrbend"),
              "forearm": ("forearm", "forearmbend"), "hand": ("hand",),
              "thigh": ("thigh", "thighbend"), "shin": ("shin",), "foot": ("foot",),
              "toes": ("toe",)},
    "unreal": {"hips": ("pelvis",), "neck": ("neck01", "neck"), "head": ("head",),
               "shoulder": ("clavicle",), "upper_arm": ("upperarm",), "forearm": ("lowerarm",),
               "hand": ("hand",), "thigh": ("thigh",), "shin": ("calf",), "foot": ("foot",),
               "toes": ("ball",)},
    # Blender Rigify's deform bones: DEF-spine is the hips, .004 the neck, .006 the head.
    "rigify": {"hips": ("spine",), "neck": ("spine004",), "head": ("spine006",),
               "shoulder": ("shoulder",), "upper_arm": ("upperarm",), "forearm": ("forearm",),
               "hand": ("hand",), "thigh": ("thigh",), "shin": ("shin",), "foot": ("foot",),
               "toes": ("toe",)},
    # SMPL's 24 joints: its "shoulder" is the upper arm, its "foot" the toes.
    "smpl": {"hips": ("pelvis",), "neck": ("neck",), "head": ("head",),
             "shoulder": ("collar",), "upper_arm": ("shoulder",), "forearm": ("elbow",),
             "hand": ("wrist",), "thigh": ("hip",), "shin": ("knee",), "foot": ("ankle",),
             "toes": ("foot",)},
    "biped": {"hips": ("pelvis",), "neck": ("neck",), "head": ("head",),
              "shoulder": ("clavicle",), "upper_arm": ("upperarm",), "forearm": ("forearm",),
              "hand": ("hand",), "thigh": ("thigh",), "shin": ("calf",), "foot": ("foot",),
              "toes": ("toe0", "toe")},
}

_NAMESPACE = re.compile(r"^.*[:|]")
_PREFIX = re.compile(r"^(?:DEF[-_.]|Bip0*1[ _]|CC_Base_)", re.IGNORECASE)
_SEP = r"[\W_]"
# (pattern, flags): each gives groups (side word, rest) or (rest, side word[, suffix]).
_SIDE_PATTERNS = (
    (re.compile(rf"^(left|right){_SEP}*(.+)$", re.IGNORECASE), "before"),
    (re.compile(rf"^(.+?){_SEP}*(left|right)$", re.IGNORECASE), "after"),
    (re.compile(rf"^([lr]){_SEP}+(.+)$", re.IGNORECASE), "before"),
    (re.compile(rf"^(.+?){_SEP}+([lr])((?:{_SEP}+\d+)?)$", re.IGNORECASE), "after"),
    (re.compile(r"^([LRlr])(?=[A-Z])(.+)$"), "before"),  # Poser's lThigh, CMU's LHipJoint
)


def split_name(name: str) -> tuple[str | None, str]:
    """(side "l"/"r" or None, normalised base) of a joint name; see the module text."""
    stripped = _PREFIX.sub("", _NAMESPACE.sub("", name.strip()))
    side, base = None, stripped
    for pattern, where in _SIDE_PATTERNS:
        match = pattern.match(stripped)
        if match:
            groups = match.groups()
            word, base = (groups[0], groups[1]) if where == "before" else (groups[1], groups[0])
            if where == "after" and len(groups) == 3:
                base += groups[2]
            side = word[0].lower()
            break
    return side, re.sub(r"[^a-z0-9]", "", base.lower())


def name_keys(skeleton: Skeleton) -> list[tuple[str | None, str]]:
    return [split_name(name) for name in skeleton.names]


def roles_by_scheme(skeleton: Skeleton, scheme: str) -> dict[str, int]:
    """The joints each role names in ``scheme``: where several joints fit, the name the
    scheme prefers, then the one nearest the root (CMU's Neck before its Neck1)."""
    keys = name_keys(skeleton)
    depth = joint_depths(skeleton.parents)
    found = {}
    for role in ROLES:
        base_role, _, side = role.rpartition("_") if role not in CENTRE_ROLES else (role, "", None)
        for base in SCHEMES[scheme][base_role]:
            joints = [j for j, key in enumerate(keys) if key == (side, base)]
            if joints:
                found[role] = min(joints, key=lambda j: depth[j])
                break
    return found


def roles_by_name(skeleton: Skeleton) -> tuple[str | None, dict[str, int]]:
    """(scheme, role -> joint) of the scheme whose names fit the skeleton best, if its
    roles cover ESSENTIAL and sit where a humanoid's do (``valid_roles``)."""
    best, best_roles = None, {}
    for scheme in SCHEMES:
        roles = roles_by_scheme(skeleton, scheme)
        if len(roles) > len(best_roles) and valid_roles(skeleton, roles):
            best, best_roles = scheme, roles
    if not all(role in best_roles for role in ESSENTIAL):
        return None, {}
    return best, best_roles


# Each pair: the first must be an ancestor of the second wherever both are present.
_ANCESTRY = [("hips", "neck"), ("neck", "head"), ("hips", "head")] + [
    (upper if upper == "hips" else f"{upper}_{side}", f"{lower}_{side}") for side in SIDES
    for upper, lower in [("hips", "thigh"), ("thigh", "shin"), ("shin", "foot"), ("foot", "toes"),
                         ("shoulder", "upper_arm"), ("upper_arm", "forearm"), ("forearm", "hand")]]


def valid_roles(skeleton: Skeleton, roles: dict[str, int]) -> bool:
    """Whether every pair of roles that must be ancestor and descendant is, and no joint
    plays two roles."""
    if len(set(roles.values())) != len(roles):
        return False
    return all(is_ancestor(skeleton.parents, roles[upper], roles[lower])
               for upper, lower in _ANCESTRY if upper in roles and lower in roles)


def is_ancestor(parents: np.ndarray, ancestor: int, joint: int) -> bool:
    while joint >= 0:
        joint = int(parents[joint])
        if joint == ancestor:
            return True
    return False


def path_between(parents: np.ndarray, upper: int, lower: int) -> list[int]:
    """The joints from ``upper`` down to ``lower``, both included, parents first."""
    path = [lower]
    while path[-1] != upper:
        path.append(int(parents[path[-1]]))
        if path[-1] < 0:
            raise ValueError(f"joint {upper} is not an ancestor of joint {lower}")
    return path[::-1]


def joint_depths(parents: np.ndarray) -> np.ndarray:
    depth = np.zeros(len(parents), np.int32)
    for j, p in enumerate(parents):
        if p >= 0:
            depth[j] = depth[p] + 1
    return depth
