"""Measurements of retargeted motion made from joint positions alone, independent of the
solver: the angle between matching segments of two skeletons after one fitted turn
about the vertical, and hip heights over standing hip heights."""

from pathlib import Path

import numpy as np

# Segments measured (issue 16): (name, upper role, lower role).
SEGMENTS = [
    ("thigh", "thigh", "shin"),
    ("shin", "shin", "foot"),
    ("upper arm", "upper_arm", "forearm"),
    ("forearm", "forearm", "hand"),
]
TORSO = [("spine", "hips", "neck"), ("neck", "neck", "head")]


def segment_pairs(source_joints: dict, target_joints: dict) -> list:
    """[(label, (source a, source b), (target a, target b))] for the segments both
    skeletons have; the joint dicts map role names (as in SEGMENTS, sides _l/_r) to
    joint indices."""
    pairs = []
    for label, upper, lower in [
        (f"{n} {s}", f"{a}_{s}", f"{b}_{s}") for n, a, b in SEGMENTS for s in "lr"
    ] + TORSO:
        if all(r in d for r in (upper, lower) for d in (source_joints, target_joints)):
            pairs.append(
                (
                    label,
                    (source_joints[upper], source_joints[lower]),
                    (target_joints[upper], target_joints[lower]),
                )
            )
    return pairs


def segment_angles(source_positions, target_positions, pairs, axes=None):
    """(F, S) degrees between each segment of the target and the source, after the
    source's positions (F, Js, 3) are turned by ``axes`` (3, 3) into the target's
    axes and one turn about Y, fitted over all segments and frames, is removed; and that
    turn in degrees."""
    source = np.asarray(source_positions) @ (np.eye(3) if axes is None else np.asarray(axes)).T
    s = np.stack([source[:, b] - source[:, a] for _, (a, b), _ in pairs], axis=1)
    t = np.stack([target_positions[:, b] - target_positions[:, a] for _, _, (a, b) in pairs], axis=1)
    s /= np.linalg.norm(s, axis=-1, keepdims=True)
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    # The turn about Y that best carries the source's horizontal parts onto the target's.
    cross = np.sum(s[..., 2] * t[..., 0] - s[..., 0] * t[..., 2])
    dot = np.sum(s[..., 0] * t[..., 0] + s[..., 2] * t[..., 2])
    yaw = np.arctan2(cross, dot)
    c, n = np.cos(yaw), np.sin(yaw)
    turned = np.stack([c * s[..., 0] + n * s[..., 2], s[..., 1], -n * s[..., 0] + c * s[..., 2]], axis=-1)
    cosine = np.clip(np.sum(turned * t, axis=-1), -1.0, 1.0)
    return np.degrees(np.arccos(cosine)), np.degrees(yaw)


def statistics(angles) -> dict:
    return {
        "mean": float(np.mean(angles)),
        "p95": float(np.percentile(angles, 95)),
        "max": float(np.max(angles)),
    }


def standing_hip_height(rest_positions, joints: dict, up=None, sole=None):
    """Hips over the thigh roots + thigh + shin + ankle over the sole (the lowest of the
    foot's joints given, or ``sole``), in the rest pose, averaged over the legs; up: the
    vertical (default +Y)."""
    up = np.array([0.0, 1.0, 0.0]) if up is None else np.asarray(up, float)
    heights = []
    for side in "lr":
        hips, thigh, shin, foot = (
            rest_positions[joints[r]] for r in ("hips", f"thigh_{side}", f"shin_{side}", f"foot_{side}")
        )
        lowest = sole if sole is not None else min(rest_positions[j] @ up for j in joints[f"sole_{side}"])
        heights.append(
            (hips - thigh) @ up
            + np.linalg.norm(shin - thigh)
            + np.linalg.norm(foot - shin)
            + foot @ up
            - lowest
        )
    return float(np.mean(heights))


# ---------------------------------------------------------------- hold-out characters

# An A-pose humanoid in centimetres with Poser/DAZ names: arms 40 degrees below the
# T-pose, feet 30 cm apart, two spine joints and two neck joints (where the mannequin has
# three and one), longer legs and shorter arms than the mannequin. (name, parent, offset).
_DOWN = np.radians(40.0)
_ARM = np.array([np.cos(_DOWN), -np.sin(_DOWN), 0.0])
A_POSE = [
    ("hip", None, (0.0, 0.0, 0.0)),
    ("abdomen", "hip", (0, 14, -1)),
    ("chest", "abdomen", (0, 24, 0)),
    ("neckLower", "chest", (0, 18, -1)),
    ("neckUpper", "neckLower", (0, 6, 1)),
    ("head", "neckUpper", (0, 7, 1)),
    ("head_end", "head", (0, 20, 0)),
]
for _side, _x in (("l", 1.0), ("r", -1.0)):
    A_POSE += [
        (f"{_side}Collar", "chest", (_x * 3, 14, -2)),
        (f"{_side}Shldr", f"{_side}Collar", (_x * 15, 0, 0)),
        (f"{_side}ForeArm", f"{_side}Shldr", tuple(26 * _ARM * (_x, 1, 1))),
        (f"{_side}Hand", f"{_side}ForeArm", tuple(24 * _ARM * (_x, 1, 1))),
        (f"{_side}Hand_end", f"{_side}Hand", tuple(16 * _ARM * (_x, 1, 1))),
        (f"{_side}Thigh", "hip", (_x * 10, -8, 0)),
        (f"{_side}Shin", f"{_side}Thigh", (_x * 3, -47, 1)),
        (f"{_side}Foot", f"{_side}Shin", (_x * 2, -45, -2)),
        (f"{_side}Toe", f"{_side}Foot", (0, -7, 14)),
        (f"{_side}Toe_end", f"{_side}Toe", (0, 0, 6)),
    ]
A_POSE_ROLES = {
    "hips": "hip",
    "neck": "neckLower",
    "head": "head",
    "sole_l": ["lToe_end"],
    "sole_r": ["rToe_end"],
    **{
        f"{role}_{s}": f"{s}{name}"
        for s in "lr"
        for role, name in (
            ("thigh", "Thigh"),
            ("shin", "Shin"),
            ("foot", "Foot"),
            ("upper_arm", "Shldr"),
            ("forearm", "ForeArm"),
            ("hand", "Hand"),
        )
    },
}


def a_pose_bvh(path, frames: int = 90, fps: float = 30.0, seed: int = 3) -> None:
    """Write the A_POSE humanoid with a synthetic motion: the hips walk forward and bob,
    every joint turns on all three axes along smooth random curves (twists about the
    bones included), the thighs and upper arms swing, the knees and elbows bend."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames) / fps
    children = {}
    for name, parent, _ in A_POSE:
        children.setdefault(parent, []).append(name)
    moving = [name for name, _, _ in A_POSE if not name.endswith("_end")]
    columns = [np.stack([5 * np.sin(t), 98 + 2 * np.cos(4 * t), 60 * t], axis=1)]
    for name in moving:
        phase = rng.uniform(0, 2 * np.pi, 3)
        angles = 12 * np.sin(2.0 * t[:, None] + phase) + 6 * np.sin(5.3 * t[:, None] + 2 * phase)
        if name[1:] in ("Thigh", "Shldr"):  # swing forward and back, opposite sides apart
            angles[:, 1] += (25 if name[0] == "l" else -25) * np.sin(3 * t)
        if name[1:] in ("Shin", "ForeArm"):  # bend the knees back, the elbows forward
            angles[:, 1] += 30 + 25 * np.sin(3 * t)
        columns.append(angles)
    lines = (
        ["HIERARCHY"]
        + _bvh_joint("hip", 0, children)
        + ["MOTION", f"Frames: {frames}", f"Frame Time: {1 / fps:.8f}"]
    )
    values = np.concatenate(columns, axis=1)
    lines += [" ".join(f"{v:.6f}" for v in row) for row in values]
    Path(path).write_text("\n".join(lines) + "\n")


def _bvh_joint(name, depth, children):
    offsets = {n: o for n, _, o in A_POSE}
    pad = "  " * depth
    if name.endswith("_end"):
        return [
            f"{pad}End Site",
            f"{pad}{{",
            f"{pad}  OFFSET {' '.join(map(str, offsets[name]))}",
            f"{pad}}}",
        ]
    keyword = "ROOT" if depth == 0 else "JOINT"
    channels = "6 Xposition Yposition Zposition" if depth == 0 else "3"
    lines = [
        f"{pad}{keyword} {name}",
        f"{pad}{{",
        f"{pad}  OFFSET {' '.join(map(str, offsets[name]))}",
        f"{pad}  CHANNELS {channels} Zrotation Xrotation Yrotation",
    ]
    for child in children.get(name, []):
        lines += _bvh_joint(child, depth + 1, children)
    return lines + [f"{pad}}}"]


MIXAMO_NAMES = {
    "hips": "Hips",
    "spine_01": "Spine",
    "spine_02": "Spine1",
    "spine_03": "Spine2",
    "neck": "Neck",
    "head": "Head",
    **{
        f"{a}_{s}": f"{side}{b}"
        for s, side in (("l", "Left"), ("r", "Right"))
        for a, b in (
            ("shoulder", "Shoulder"),
            ("upper_arm", "Arm"),
            ("forearm", "ForeArm"),
            ("hand", "Hand"),
            ("thigh", "UpLeg"),
            ("shin", "Leg"),
            ("foot", "Foot"),
            ("toes", "ToeBase"),
        )
    },
}


def mixamo_copy(rig):
    """The mannequin renamed as Mixamo names its joints (mixamorig:LeftUpLeg, ...) and
    rebuilt with Mixamo's kind of rest rotations: each joint's local +Y along its bone
    (to its first child; leaves keep their parent's frame). Joint positions, mesh and
    skin are the mannequin's, bound by inverse binds of the new rest pose."""
    from skincli.model import Skeleton, Skin
    from skincli.rig import Rig

    s = rig.skeleton
    positions = rig.rest_pose().translations
    world = np.empty((s.joint_count, 3, 3))
    for j in range(s.joint_count):
        kids = s.children(j)
        if len(kids) == 0:
            world[j] = world[s.parents[j]]
            continue
        y = positions[kids[0]] - positions[j]
        y /= np.linalg.norm(y)
        x = np.cross(y, [0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.cross(y, [1.0, 0.0, 0.0])
        x /= np.linalg.norm(x)
        world[j] = np.column_stack([x, y, np.cross(x, y)])
    local_t, local_r = np.empty((s.joint_count, 3)), np.empty((s.joint_count, 3, 3))
    for j, p in enumerate(s.parents):
        parent = np.eye(3) if p < 0 else world[p]
        origin = np.zeros(3) if p < 0 else positions[p]
        local_t[j] = parent.T @ (positions[j] - origin)
        local_r[j] = parent.T @ world[j]
    from skincli import quat

    names = [f"mixamorig:{MIXAMO_NAMES[n]}" for n in s.names]
    skeleton = Skeleton(names, s.parents, local_t, quat.from_matrix(local_r))
    bind = np.tile(np.eye(4), (s.joint_count, 1, 1))
    bind[:, :3, :3], bind[:, :3, 3] = world, positions
    skin = Skin(rig.skin.indices, rig.skin.weights, rig.skin.joints, np.linalg.inv(bind))
    return Rig(skeleton, [], rig.mesh, skin, "mixamo-mannequin")
