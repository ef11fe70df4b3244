"""Retargeting (skincli.retarget) measured from joint positions and skinned vertices:
identity, bone directions across skeletons, hip heights, twist, unmapped joints, units."""

import numpy as np
import pytest

import skincli
from skincli.retarget import prepare, retarget
from tests.conftest import CAT
from tests.retarget_helpers import (
    A_POSE_ROLES,
    MIXAMO_NAMES,
    a_pose_bvh,
    mixamo_copy,
    segment_angles,
    segment_pairs,
    standing_hip_height,
    statistics,
)

# Issue 16's limits on the angle between matching segments, in degrees.
LIMITS = {"mean": 3.0, "p95": 8.0, "max": 15.0}
HIP_RATIO_TOLERANCE = 0.05

SIDES = (("l", "Left"), ("r", "Right"))
MANNEQUIN = {
    "hips": "hips",
    "neck": "neck",
    "head": "head",
    "sole_l": ["toes_l"],
    "sole_r": ["toes_r"],
    **{
        f"{r}_{s}": f"{r}_{s}"
        for s, _ in SIDES
        for r in ("thigh", "shin", "foot", "upper_arm", "forearm", "hand")
    },
}
# CMU's and Mixamo's names for the same segments (the BVH files and Flair share them).
MOCAP = {
    "hips": "Hips",
    "neck": "Neck",
    "head": "Head",
    **{
        f"{r}_{s}": f"{side}{name}"
        for s, side in SIDES
        for r, name in (
            ("thigh", "UpLeg"),
            ("shin", "Leg"),
            ("foot", "Foot"),
            ("upper_arm", "Arm"),
            ("forearm", "ForeArm"),
            ("hand", "Hand"),
        )
    },
    "sole_l": ["LeftToeBase", "LeftToeBase_end"],
    "sole_r": ["RightToeBase", "RightToeBase_end"],
}
MIXAMO = {
    k: ([f"mixamorig:{n}" for n in v] if isinstance(v, list) else f"mixamorig:{v}") for k, v in MOCAP.items()
}
MIXAMO["sole_l"], MIXAMO["sole_r"] = ["mixamorig:LeftToeBase"], ["mixamorig:RightToeBase"]
Y_UP = np.eye(3)
# pybvh's example is Z up, facing +Y, its left at -X: onto Y up, facing +Z, left +X.
Z_UP = np.array([[-1.0, 0, 0], [0, 0, 1], [0, 1, 0]])


def joints(rig, names: dict) -> dict:
    found = {}
    for role, name in names.items():
        found[role] = (
            [rig.skeleton.names.index(n) for n in name]
            if isinstance(name, list)
            else rig.skeleton.names.index(name)
        )
    return found


def diagonal(rig) -> float:
    return float(np.linalg.norm(np.ptp(rig.mesh.vertices, axis=0)))


# ---------------------------------------------------------------- identity


def identity_error(rig) -> float:
    """Largest distance between a clip's skinned vertices played directly and retargeted
    from the rig onto itself, over every clip and key, as a fraction of the diagonal."""
    prepared = prepare(rig, rig)
    worst = 0.0
    for clip in rig.animations:
        direct = rig.deform(rig.sample(clip.times, clip))
        moved = rig.deform(rig.sample(clip.times, prepared.clip(clip)))
        worst = max(worst, float(np.abs(direct - moved).max()))
    return worst / diagonal(rig)


def test_a_rig_onto_itself_plays_its_clips_unchanged(shared):
    for rig in (
        skincli.load("mannequin"),
        skincli.load(CAT),
        skincli.load(shared / "fixtures" / "gltf" / "Fox.glb"),
    ):
        assert identity_error(rig) <= 1e-6, rig.name


def test_the_identity_measure_sees_a_small_change():
    """The identity test can fail: one joint's clip turned by a hundredth of a degree."""
    rig = skincli.load("mannequin")
    clip = rig.clip("idle")
    turned = prepare(rig, rig).clip(clip)
    from skincli import quat

    turned.rotations[:, 8] = quat.multiply(
        turned.rotations[:, 8], quat.from_axis_angle([0, 0, 1.0], np.radians(0.01))
    )
    direct = rig.deform(rig.sample(clip.times, clip))
    moved = rig.deform(rig.sample(clip.times, turned))
    assert np.abs(direct - moved).max() / diagonal(rig) > 1e-6


def test_the_retargeted_clip_keeps_the_source_key_times_and_rate(shared):
    walk = skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")
    clip = retarget(walk, 0, skincli.load("mannequin"))
    assert np.array_equal(clip.times, walk.clip(0).times)
    assert clip.fps == walk.clip(0).fps and clip.name == walk.clip(0).name
    assert clip.joint_count == 22


# ---------------------------------------------------------------- across skeletons


def across(source, target, source_names, target_names, axes=Y_UP, clip=0, up=1):
    """(angle statistics, the per-segment statistics, the worst hip ratio difference) of
    ``source``'s clip retargeted onto ``target``."""
    clip = source.clip(clip)
    moved = retarget(source, clip, target)
    source_positions = source.sample(clip.times, clip).translations
    target_positions = target.sample(clip.times, moved).translations
    source_joints, target_joints = joints(source, source_names), joints(target, target_names)
    pairs = segment_pairs(source_joints, target_joints)
    angles, _ = segment_angles(source_positions, target_positions, pairs, axes)
    ratios = [
        positions[:, j["hips"], axis] / standing_hip_height(rig.rest_pose().translations, j, vertical, sole)
        for positions, j, rig, axis, vertical, sole in (
            (source_positions, source_joints, source, up, np.eye(3)[up], _sole(source, up)),
            (target_positions, target_joints, target, 1, np.eye(3)[1], _sole(target, 1)),
        )
    ]
    per_segment = {label: statistics(angles[:, k]) for k, (label, _, _) in enumerate(pairs)}
    return statistics(angles), per_segment, float(np.abs(ratios[0] - ratios[1]).max())


def _sole(rig, axis):
    """A mesh's lowest point in the rest pose (None for a skeleton: its foot joints)."""
    return None if rig.mesh is None else float(rig.deform(rig.rest_pose())[:, axis].min())


def assert_within_limits(measured, per_segment, hip_difference):
    for key, limit in LIMITS.items():
        assert measured[key] <= limit, (key, measured, per_segment)
    assert len(per_segment) == 10  # thighs, shins, upper arms, forearms, spine, neck
    assert hip_difference <= HIP_RATIO_TOLERANCE


@pytest.mark.parametrize(
    "source_file, names, axes, up",
    [
        ("bvh/cmu_12_01_walk.bvh", MOCAP, Y_UP, 1),
        ("bvh/pybvh_bvh_example.bvh", MOCAP, Z_UP, 2),
        ("fbx/Flair.fbx", MIXAMO, Y_UP, 1),
    ],
)
def test_shared_motion_onto_the_mannequin(shared, source_file, names, axes, up):
    source = skincli.load(shared / "fixtures" / source_file)
    assert_within_limits(*across(source, skincli.load("mannequin"), names, MANNEQUIN, axes, up=up))


def test_a_bvh_walk_onto_a_mixamo_character(shared):
    walk = skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")
    flair = skincli.load(shared / "fixtures" / "fbx" / "Flair.fbx")
    assert_within_limits(*across(walk, flair, MOCAP, MIXAMO))


def test_the_mannequin_idle_onto_a_mixamo_named_copy_skins_the_same():
    """Other names and other rest rotations (each bone's +Y along it, as Mixamo's), the
    same body: the idle's skinned vertices come out the same."""
    mannequin = skincli.load("mannequin")
    copy = mixamo_copy(mannequin)
    idle = mannequin.clip("idle")
    moved = retarget(mannequin, idle, copy)
    direct = mannequin.deform(mannequin.sample(idle.times, idle))
    assert np.abs(copy.deform(copy.sample(idle.times, moved)) - direct).max() / diagonal(mannequin) < 1e-9
    names = {
        role: f"mixamorig:{MIXAMO_NAMES[n]}"
        if isinstance(n, str)
        else [f"mixamorig:{MIXAMO_NAMES[k]}" for k in n]
        for role, n in MANNEQUIN.items()
    }
    assert_within_limits(*across(mannequin, copy, MANNEQUIN, names, clip="idle"))


def test_an_a_pose_humanoid_onto_the_mannequin_and_back(tmp_path, shared):
    """A BVH whose rest is an A-pose, with two spine and two neck joints, in
    centimetres: its motion onto the mannequin, and the mannequin's idle and the CMU
    walk onto it."""
    a_pose_bvh(tmp_path / "a.bvh")
    humanoid = skincli.load(tmp_path / "a.bvh")
    mannequin = skincli.load("mannequin")
    walk = skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")
    assert_within_limits(*across(humanoid, mannequin, A_POSE_ROLES, MANNEQUIN))
    assert_within_limits(*across(mannequin, humanoid, MANNEQUIN, A_POSE_ROLES, clip="idle"))
    assert_within_limits(*across(walk, humanoid, MOCAP, A_POSE_ROLES))


def test_the_segment_measure_sees_a_tilt_and_forgives_a_turn_about_up():
    """The angle measure is not blind: a 10 degree tilt of the target shows as 10
    degrees, a 30 degree turn about the vertical as none."""
    from skincli import quat

    rig = skincli.load("mannequin")
    clip = rig.clip("idle")
    positions = rig.sample(clip.times, clip).translations
    pairs = segment_pairs(joints(rig, MANNEQUIN), joints(rig, MANNEQUIN))
    for axis, angle, expected in (([1.0, 0, 0], 10.0, 10.0), ([0, 1.0, 0], 30.0, 0.0)):
        turned = quat.rotate(quat.from_axis_angle(axis, np.radians(angle)), positions)
        measured, yaw = segment_angles(positions, turned, pairs)
        assert measured.mean() == pytest.approx(expected, abs=0.3)


# ---------------------------------------------------------------- twist, unmapped joints


def carried(rig, clip, joint_index, reference, axes=Y_UP):
    """(F, 3) a world direction ``reference`` at rest, carried by the joint's change of
    world rotation since the rest pose (from the FK of the played clip), in the target's
    axes."""
    from skincli import quat

    posed = rig.sample(clip.times, clip).rotations[:, joint_index]
    rest = rig.rest_pose().rotations[joint_index]
    change = quat.multiply(posed, quat.conjugate(rest))
    return quat.rotate(change, reference) @ np.asarray(axes).T


def twist_difference(
    source, source_clip, source_joint, target, target_clip, target_joint, bone, reference, axes=Y_UP
):
    """(F,) degrees between the references carried by the two joints, about the target's
    bone (target joints (a, b)): their parts across the bone."""
    direction = target.sample(target_clip.times, target_clip).translations
    axis = direction[:, bone[1]] - direction[:, bone[0]]
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    carried_source = carried(source, source_clip, source_joint, reference, axes)
    carried_target = carried(target, target_clip, target_joint, reference)
    across = [v - np.sum(v * axis, axis=-1, keepdims=True) * axis for v in (carried_source, carried_target)]
    cosine = np.sum(across[0] * across[1], axis=-1) / np.prod(
        [np.linalg.norm(v, axis=-1) for v in across], axis=0
    )
    return np.degrees(np.arccos(np.clip(cosine, -1, 1)))


def test_twist_follows_the_source_from_an_a_pose(tmp_path):
    """The A-pose humanoid's arms roll about themselves as they swing: a forward-pointing
    line across each upper arm and forearm, and across each hand, turns with the source's
    on the T-posed mannequin (the rests differ by a turn about forward)."""
    a_pose_bvh(tmp_path / "a.bvh")
    source, target = skincli.load(tmp_path / "a.bvh"), skincli.load("mannequin")
    clip = source.clip(0)
    moved = retarget(source, clip, target)
    s, t = joints(source, A_POSE_ROLES), joints(target, MANNEQUIN)
    forward = np.array([0.0, 0.0, 1.0])
    for side in "lr":
        for joint, bone in (
            ("upper_arm", ("upper_arm", "forearm")),
            ("forearm", ("forearm", "hand")),
            ("hand", ("forearm", "hand")),
        ):
            role = f"{joint}_{side}"
            difference = twist_difference(
                source,
                clip,
                s[role],
                target,
                moved,
                t[role],
                (t[f"{bone[0]}_{side}"], t[f"{bone[1]}_{side}"]),
                forward,
            )
            assert difference.max() < 1.0, (role, difference.max())


def test_hands_and_feet_keep_their_roll_through_a_dance(shared):
    """Flair's breakdance onto the mannequin, whose hands and toes are leaves (no bone
    direction of their own): each hand and foot carries a line across it as the
    source's does, and never turns much more from one key to the next than the source's."""
    source = skincli.load(shared / "fixtures" / "fbx" / "Flair.fbx")
    target = skincli.load("mannequin")
    clip = source.clip(0)
    moved = retarget(source, clip, target)
    s, t = joints(source, MIXAMO), joints(target, MANNEQUIN)
    for role, reference in [(f"hand_{x}", [0.0, 0.0, 1.0]) for x in "lr"] + [
        (f"foot_{x}", [1.0, 0, 0]) for x in "lr"
    ]:
        a = carried(source, clip, s[role], np.array(reference))
        b = carried(target, moved, t[role], np.array(reference))
        apart = np.degrees(np.arccos(np.clip(np.sum(a * b, axis=-1), -1, 1)))
        assert apart.max() < 8.0, (role, apart.max())
        steps = [
            np.degrees(2 * np.arccos(np.clip(np.abs(np.sum(q[1:] * q[:-1], -1)), 0, 1)))
            for q in (
                source.sample(clip.times, clip).rotations[:, s[role]],
                target.sample(clip.times, moved).rotations[:, t[role]],
            )
        ]
        assert steps[1].max() <= steps[0].max() + 1.0, role


def test_unmapped_target_joints_keep_their_rest_pose(shared):
    """CMU's walk onto Flair: its fingers (beyond the index finger, which CMU has too)
    and toe ends stay exactly at rest."""
    walk = skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")
    flair = skincli.load(shared / "fixtures" / "fbx" / "Flair.fbx")
    prepared = prepare(walk, flair)
    clip = prepared.clip(0)
    still = [
        j
        for j, name in enumerate(flair.skeleton.names)
        if any(f in name for f in ("Middle", "Ring", "Pinky", "Thumb", "_End"))
    ]
    assert len(still) == 35 and set(flair.skeleton.names[j] for j in still) <= set(
        prepared.report()["unmapped_target"]
    )
    assert np.array_equal(
        clip.rotations[:, still],
        np.broadcast_to(flair.skeleton.rest_rotations[still], clip.rotations[:, still].shape),
    )
    assert np.array_equal(
        clip.translations[:, still],
        np.broadcast_to(flair.skeleton.rest_translations[still], clip.translations[:, still].shape),
    )


# ---------------------------------------------------------------- units and axes


def test_units_and_scale_come_from_the_standing_hip_heights(shared):
    """The scale is the ratio of the standing hip heights (measured here from the rest
    poses); the units are guessed from the heights, or read where the file declares
    them (Flair: cm)."""
    mannequin = skincli.load("mannequin")
    target_height = standing_hip_height(
        mannequin.rest_pose().translations, joints(mannequin, MANNEQUIN), sole=_sole(mannequin, 1)
    )
    cases = [
        ("bvh/cmu_12_01_walk.bvh", MOCAP, 1, "cm (guessed)", (0.06, 0.08)),
        ("bvh/pybvh_bvh_example.bvh", MOCAP, 2, "inch (guessed)", (0.0254, 0.0254)),
        ("fbx/Flair.fbx", MIXAMO, 1, "cm", (0.01, 0.01)),
    ]
    for path, names, up, unit, (low, high) in cases:
        source = skincli.load(shared / "fixtures" / path)
        found = prepare(source, mannequin).report()
        height = standing_hip_height(
            source.rest_pose().translations, joints(source, names), np.eye(3)[up], _sole(source, up)
        )
        assert found["scale"] == pytest.approx(target_height / height, rel=1e-9)
        assert found["source"]["unit"].endswith(unit)
        assert low * 0.999 <= found["source"]["meters_per_unit"] <= high * 1.001, path
    assert found["target"]["unit"] == "m (guessed)"


def test_a_z_up_source_stands_up_and_walks_forward(shared):
    """pybvh's example is Z up and faces +Y: on the mannequin the head is above the hips
    in every frame and the hips travel along the mapped direction, scaled."""
    source = skincli.load(shared / "fixtures" / "bvh" / "pybvh_bvh_example.bvh")
    target = skincli.load("mannequin")
    prepared = prepare(source, target)
    clip = source.clip(0)
    moved = prepared.clip(clip)
    head, hips = target.skeleton.names.index("head"), target.skeleton.names.index("hips")
    positions = target.sample(moved.times, moved).translations
    assert np.all(positions[:, head, 1] > positions[:, hips, 1] + 0.4)
    source_hips = source.sample(clip.times, clip).translations[:, 0]
    travel = (source_hips - source_hips[0]) @ Z_UP.T * prepared.scale
    np.testing.assert_allclose(positions[:, hips] - positions[0, hips], travel, atol=1e-9)


# ---------------------------------------------------------------- foot planting


def resting_frames(source, clip, foot, up, size):
    """(F,) where the source's ankle is within 5 % of its standing hip height of its
    lowest and moves slower than 30 % of it per second: measured here, not by the solver."""
    positions = source.sample(clip.times, clip).translations[:, foot]
    heights = positions @ up
    flat = positions - np.outer(heights, up)
    speed = np.linalg.norm(np.gradient(flat, clip.times, axis=0), axis=1)
    return (heights <= heights.min() + 0.05 * size) & (speed <= 0.3 * size)


def test_planted_feet_stay_put_on_the_floor(shared):
    """The CMU walk on the mannequin: while the source's foot rests, the mannequin's
    ankle slides 13 to 23 cm in all without planting (the source's own, scaled, 11 to 13)
    and under a centimetre with it, its sole on the floor within 5 mm."""
    walk = skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")
    mannequin = skincli.load("mannequin")
    clip = walk.clip(0)
    prepared = prepare(walk, mannequin)
    loose, planted = prepared.clip(clip), prepared.clip(clip, plant_feet=True)
    size = standing_hip_height(walk.rest_pose().translations, joints(walk, MOCAP))
    vertices = mannequin.deform(mannequin.sample(clip.times, planted))
    for side, name in (("l", "LeftFoot"), ("r", "RightFoot")):
        rest = resting_frames(walk, clip, walk.skeleton.names.index(name), np.eye(3)[1], size)
        rest[1:] &= rest[:-1]  # pairs of resting frames
        foot = mannequin.skeleton.names.index(f"foot_{side}")
        travel = {}
        for label, moved in (("loose", loose), ("planted", planted)):
            ankle = mannequin.sample(clip.times, moved).translations[:, foot]
            steps = np.linalg.norm(np.diff(ankle[:, [0, 2]], axis=0), axis=1)
            travel[label] = steps[rest[1:]].sum()
        assert travel["loose"] > 0.1 and travel["planted"] < 0.01, (side, travel)
        sole = vertices[rest][:, :, 1].min(axis=1)
        assert np.abs(sole).max() < 0.005, (side, sole.min(), sole.max())
    legs = [mannequin.skeleton.names.index(f"{r}_{s}") for r in ("thigh", "shin", "foot") for s in "lr"]
    others = [j for j in range(mannequin.skeleton.joint_count) if j not in legs]
    np.testing.assert_array_equal(planted.rotations[:, others], loose.rotations[:, others])
