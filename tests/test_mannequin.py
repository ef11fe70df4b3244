"""The bundled mannequin (assets/mannequin): a neutral 1.75 m humanoid in a T-pose with
the retargeter's canonical joint names, checked on the files as shipped.

Shape checks measure the mesh itself (cross-sections, extents, winding numbers), not
the generator's tables: a joint is "at the knee" because the leg is narrowest there,
the feet "on the ground" because the lowest vertices are at y = 0, and so on.
"""

import subprocess
import sys

import numpy as np
import pytest

import skincli
from skincli import quat
from skincli.cli import main
from skincli.model import Clip
from tests.conftest import ROOT
from tests.helpers import angle_between
from tests.test_cat import segment_distance, triangle_areas, winding_numbers

MANNEQUIN = ROOT / "assets" / "mannequin"
HEIGHT = 1.75
SIDES = {"l": 1.0, "r": -1.0}
SPINE = ["hips", "spine_01", "spine_02", "spine_03", "neck", "head"]
ARM = ["upper_arm", "forearm", "hand"]
LEG = ["thigh", "shin", "foot", "toes"]
PARENT = {"spine_01": "hips", "spine_02": "spine_01", "spine_03": "spine_02",
          "neck": "spine_03", "head": "neck"}
for _s in SIDES:
    PARENT.update({f"shoulder_{_s}": "spine_03", f"upper_arm_{_s}": f"shoulder_{_s}",
                   f"forearm_{_s}": f"upper_arm_{_s}", f"hand_{_s}": f"forearm_{_s}",
                   f"thigh_{_s}": "hips", f"shin_{_s}": f"thigh_{_s}",
                   f"foot_{_s}": f"shin_{_s}", f"toes_{_s}": f"foot_{_s}"})


@pytest.fixture(scope="module")
def rig():
    return skincli.load(MANNEQUIN)


@pytest.fixture(scope="module")
def at(rig):
    """Bind position (3,) of a joint by name."""
    names, bind = rig.skeleton.names, rig.rest_pose().translations
    return lambda name: bind[names.index(name)]


@pytest.fixture(scope="module")
def dense_weights(rig):
    """(V, J) weight of every joint on every vertex, from the skin's (V, K) table."""
    skin = rig.skin
    dense = np.zeros((rig.mesh.vertex_count, rig.skeleton.joint_count))
    rows = np.repeat(np.arange(len(skin.indices))[:, None], skin.influence_count, axis=1)
    np.add.at(dense, (rows, skin.joints[skin.indices]), skin.weights)
    return dense


@pytest.fixture(scope="module")
def surface(rig):
    import trimesh

    return trimesh.Trimesh(rig.mesh.vertices, rig.mesh.faces, process=False)


def section_points(surface, origin, normal, keep=None):
    """Points (N, 3) where the plane through ``origin`` with ``normal`` cuts the surface
    (both ends of every cut segment), and the cut's length, optionally only the segments
    whose middle passes ``keep``."""
    import trimesh

    segments = trimesh.intersections.mesh_plane(surface, normal, origin)
    if keep is not None:
        segments = segments[keep(segments.mean(axis=1))]
    length = np.linalg.norm(segments[:, 0] - segments[:, 1], axis=1).sum()
    return segments.reshape(-1, 3), length


def limb_group(name: str) -> str | None:
    """arm_l, leg_r, ... for the joints of a limb (not the clavicle), None otherwise."""
    stem, _, side = name.rpartition("_")
    if stem in ARM:
        return f"arm_{side}"
    return f"leg_{side}" if stem in LEG else None


def pose_with(rig, rotations: dict) -> "skincli.model.Pose":
    """The bind pose with some joints' local rotations replaced, sampled from a
    one-key clip through the public API."""
    skeleton = rig.skeleton
    local = skeleton.rest_rotations.copy()
    for name, q in rotations.items():
        local[skeleton.names.index(name)] = q
    clip = Clip("test_pose", np.zeros(1), skeleton.rest_translations[None].copy(), local[None])
    rig.animations.append(clip)
    try:
        return rig.sample(0.0, "test_pose")
    finally:
        rig.animations.remove(clip)


# ---------------------------------------------------------------- mesh


def test_mesh_is_one_closed_outward_component(rig, surface):
    assert surface.is_watertight
    assert surface.is_winding_consistent
    assert surface.body_count == 1
    assert surface.volume > 0  # counter-clockwise seen from outside
    assert 15_000 <= len(rig.mesh.faces) <= 30_000
    assert np.all(np.sum(surface.vertex_normals * rig.mesh.normals, axis=1) > 0.5)
    np.testing.assert_allclose(np.linalg.norm(rig.mesh.normals, axis=1), 1.0, atol=1e-5)
    # An adult's volume is about 65-75 litres (a density near water's, 65-75 kg).
    assert 0.055 < surface.volume < 0.085


def test_inspect_reports_a_watertight_single_component(capsys):
    assert main(["inspect", "mesh", str(MANNEQUIN)]) == 0
    out = capsys.readouterr().out
    assert "watertight: yes, components: 1, winding consistent: yes" in out


def test_stands_on_the_ground_175_tall(rig, dense_weights):
    vertices = rig.mesh.vertices
    assert vertices[:, 1].min() == 0.0
    assert abs(vertices[:, 1].max() - HEIGHT) <= 0.01
    # What touches the ground is the soles (foot and toes), flat: a wide patch of them.
    names = rig.skeleton.names
    strongest = np.array(names)[dense_weights.argmax(axis=1)]
    on_ground = vertices[:, 1] < 1e-3
    assert set(strongest[on_ground]) <= {"foot_l", "toes_l", "foot_r", "toes_r"}
    for side in SIDES:
        sole = on_ground & np.isin(strongest, [f"foot_{side}", f"toes_{side}"])
        assert np.ptp(vertices[sole, 2]) > 0.15, "the sole is not flat along the foot"


def test_faces_z_with_its_left_at_x(rig, at, surface):
    for side, s in SIDES.items():
        assert s * at(f"hand_{side}")[0] > 0.5
        assert s * at(f"thigh_{side}")[0] > 0.05
        # Toes point forward: the foot reaches farther ahead of the ankle than behind it.
        ankle = at(f"foot_{side}")
        foot, _ = section_points(surface, ankle * [1, 0, 1] + [0, 0.02, 0], [0, 1, 0],
                                 keep=lambda p, s=s: s * p[:, 0] > 0.02)
        assert foot[:, 2].max() - ankle[2] > 1.5 * (ankle[2] - foot[:, 2].min())
    # The chin juts forward of the neck, the back of the skull back: the face is at +z.
    neck, _ = section_points(surface, [0, 1.50, 0], [0, 1, 0])
    jaw, _ = section_points(surface, [0, 1.56, 0], [0, 1, 0])
    assert jaw[:, 2].max() > neck[:, 2].max() + 0.03


# ---------------------------------------------------------------- proportions


def test_proportions_are_human(rig, surface, at):
    vertices = rig.mesh.vertices
    height = vertices[:, 1].max()
    # Arm span, finger tip to finger tip, about the height.
    assert abs(np.ptp(vertices[:, 0]) / height - 1.0) < 0.03
    # Legs about half the height: hip joints at 0.47-0.55 H, the crotch below them.
    crotch = vertices[(np.abs(vertices[:, 0]) < 0.01) & (vertices[:, 1] > 0.3), 1].min()
    for side in SIDES:
        assert 0.47 < at(f"thigh_{side}")[1] / height < 0.55
    assert 0.42 < crotch / height < 0.49
    # Head about 1/7.5 of the height: crown to chin, the chin being where the profile
    # leaves the neck's front (the slice above the neck's narrowest that juts forward).
    heights = np.arange(1.40, 1.62, 0.005)
    fronts, lengths = [], []
    for y in heights:
        points, length = section_points(surface, [0, y, 0], [0, 1, 0],
                                        keep=lambda p: np.abs(p[:, 0]) < 0.13)
        fronts.append(points[:, 2].max())
        lengths.append(length)
    narrowest = int(np.argmin(lengths))
    chin = heights[narrowest + np.argmax(np.array(fronts[narrowest:]) > fronts[narrowest] + 0.01)]
    assert 6.8 < height / (height - chin) < 8.2
    # Shoulders: joints about 0.35 apart; across the deltoids with the arms down (the idle)
    # about 0.45, a man's bideltoid breadth.
    assert 0.32 < at("upper_arm_l")[0] - at("upper_arm_r")[0] < 0.40
    posed = rig.deform(rig.sample(0.0, "idle"))
    top = rig.sample(0.0, "idle").translations[rig.skeleton.names.index("upper_arm_l"), 1]
    band = np.abs(posed[:, 1] - top) < 0.01
    assert 0.40 < np.ptp(posed[band, 0]) < 0.50


def test_bound_in_a_t_pose(rig, at, surface):
    vertices = rig.mesh.vertices
    for side, s in SIDES.items():
        # Arms straight out along x: shoulder, elbow, wrist and finger tip on one line.
        shoulder = at(f"upper_arm_{side}")
        tip = vertices[np.argmax(s * vertices[:, 0])]
        for point in [at(f"{n}_{side}") for n in ARM] + [tip]:
            np.testing.assert_allclose(point[1:], shoulder[1:], atol=0.02)
        # Palms down: the hand is a flat mitten lying in the horizontal plane.
        hand = vertices[s * vertices[:, 0] > s * at(f"hand_{side}")[0] + 0.03]
        assert np.ptp(hand[:, 1]) < 0.6 * np.ptp(hand[:, 2])
        # Legs straight: hip, knee and ankle in line, vertical within 3 degrees.
        hip, knee, ankle = (at(f"{n}_{side}") for n in LEG[:3])
        for a, b in ((hip, knee), (knee, ankle)):
            direction = (b - a) / np.linalg.norm(b - a)
            assert np.degrees(np.arccos(-direction[1])) < 3.0
    # Feet slightly apart: a gap of 5-20 cm between them, less than a foot's length.
    left = vertices[(vertices[:, 1] < 0.05) & (vertices[:, 0] > 0)]
    right = vertices[(vertices[:, 1] < 0.05) & (vertices[:, 0] < 0)]
    assert 0.05 < left[:, 0].min() - right[:, 0].max() < 0.20
    # Below the crotch the legs are apart: every horizontal slice cuts two separate
    # loops, the left one all at x > 0.
    for y in np.arange(0.15, 0.72, 0.05):
        points, _ = section_points(surface, [0, y, 0], [0, 1, 0])
        assert points[:, 0].min() < -0.03 and points[:, 0].max() > 0.03
        assert not np.any(np.abs(points[:, 0]) < 0.01), f"the legs touch at y = {y:.2f}"


def test_hands_are_mittens_with_a_thumb_and_feet_have_heel_and_toes(rig, at, surface):
    vertices = rig.mesh.vertices
    for side, s in SIDES.items():
        wrist = at(f"hand_{side}")
        hand = vertices[s * (vertices[:, 0] - wrist[0]) > 0.01]
        # The thumb stands out forward (palm down: the thumb is at +z).
        assert hand[:, 2].max() - wrist[2] > wrist[2] - hand[:, 2].min() + 0.015
        # Heel: the foot reaches well behind the back of the leg just above the ankle.
        ankle = at(f"foot_{side}")
        leg, _ = section_points(surface, ankle + [0, 0.06, 0], [0, 1, 0],
                                keep=lambda p, s=s: s * p[:, 0] > 0.02)
        foot = vertices[(vertices[:, 1] < ankle[1]) & (s * vertices[:, 0] > 0.02)]
        assert leg[:, 2].min() - foot[:, 2].min() > 0.03
        # Toes: a toe box reaches ahead of the ball joint, lower than the instep.
        ball = at(f"toes_{side}")
        toes = foot[foot[:, 2] > ball[2] + 0.02]
        instep = foot[np.abs(foot[:, 2] - ankle[2] - 0.04) < 0.01]
        assert toes[:, 2].max() > ball[2] + 0.05
        assert toes[:, 1].max() < instep[:, 1].max() - 0.01


# ---------------------------------------------------------------- skeleton


def test_skeleton_has_the_canonical_joints(rig):
    names = rig.skeleton.names
    expected = SPINE + [f"{n}_{s}" for s in SIDES for n in ["shoulder"] + ARM + LEG]
    assert sorted(names) == sorted(expected)
    assert len(names) == 22
    parents = rig.skeleton.parents
    assert parents[names.index("hips")] == -1
    for child, parent in PARENT.items():
        assert names[parents[names.index(child)]] == parent, child


def test_rest_pose_is_the_t_pose_with_identity_rotations(rig):
    """Each bone's local axes are the world axes in the bind pose: rest rotations and
    inverse bind rotations are the identity, and the rest translations are the
    offsets between bind positions."""
    skeleton = rig.skeleton
    np.testing.assert_allclose(np.abs(skeleton.rest_rotations[:, 3]), 1.0, atol=1e-12)
    np.testing.assert_allclose(rig.skin.inverse_bind[:, :3, :3],
                               np.broadcast_to(np.eye(3), (skeleton.joint_count, 3, 3)), atol=1e-12)
    bind = -rig.skin.inverse_bind[:, :3, 3]
    np.testing.assert_allclose(rig.rest_pose().translations, bind, atol=1e-12)


def test_every_joint_lies_inside_the_body(rig):
    bind = rig.rest_pose().translations
    winding = winding_numbers(bind, rig.mesh.vertices, rig.mesh.faces)
    outside = [n for n, w in zip(rig.skeleton.names, winding) if abs(w - 1) > 1e-6]
    assert not outside


def waist(surface, start, end, keep, samples=41):
    """Where the limb from start to end (3,) is narrowest between its two bulges: the
    shortest cut perpendicular to the segment between the longest cut of its first half
    and the longest of its second (the cuts kept to the segments passing ``keep``)."""
    direction = (end - start) / np.linalg.norm(end - start)
    points = [start + t * (end - start) for t in np.linspace(0, 1, samples)]
    lengths = np.array([section_points(surface, p, direction, keep)[1] for p in points])
    half = samples // 2
    first, second = np.argmax(lengths[:half]), half + np.argmax(lengths[half:])
    return points[first + np.argmin(lengths[first:second + 1])]


@pytest.mark.parametrize("joint, start, end, tolerance", [
    ("forearm", "upper_arm", "hand", 0.03),       # elbow: between biceps and forearm
    ("hand", "forearm", "hand_tip", 0.03),        # wrist: between forearm and palm
    ("shin", "thigh", "foot", 0.03),              # knee: between thigh and calf
    ("foot", "shin", "ground", 0.04)])            # ankle: between calf and foot
def test_joints_sit_where_the_limbs_narrow(rig, at, surface, joint, start, end, tolerance):
    """Elbows, wrists, knees and ankles are where the limb is thinnest between the
    bulges around them, measured on the mesh alone. (The ankle joint sits a little
    below the leg's narrowest, in the foot, as the talus does.)"""
    vertices = rig.mesh.vertices
    for side, s in SIDES.items():
        ends = {"hand_tip": vertices[np.argmax(s * vertices[:, 0])],
                "ground": at(f"shin_{side}") * [1, 0, 1]}
        a, b = (ends[n] if n in ends else at(f"{n}_{side}") for n in (start, end))
        found = waist(surface, a, b, keep=lambda p, s=s: s * p[:, 0] > 0.03)
        assert np.linalg.norm(found - at(f"{joint}_{side}")) < tolerance, f"{joint}_{side}: {found}"


def test_joints_sit_at_anatomical_places(rig, at, surface):
    vertices = rig.mesh.vertices
    for side, s in SIDES.items():
        # Shoulder joints at the arm's root: just outside the chest's side below the arm.
        shoulder = at(f"upper_arm_{side}")
        chest, _ = section_points(surface, shoulder - [0, 0.12, 0], [0, 1, 0])
        assert 0.0 < s * shoulder[0] - np.max(s * chest[:, 0]) < 0.06
        # The clavicle joint between the spine and the shoulder, at shoulder height.
        clavicle = at(f"shoulder_{side}")
        assert 0 < s * clavicle[0] < 0.5 * s * shoulder[0]
        assert abs(clavicle[1] - shoulder[1]) < 0.03
        # Hip joints at the top of the thighs: within 15 cm above the crotch.
        crotch = vertices[(np.abs(vertices[:, 0]) < 0.01) & (vertices[:, 1] > 0.3), 1].min()
        assert 0 < at(f"thigh_{side}")[1] - crotch < 0.15
        # Toes at the ball of the foot: near the ground, 60-80 % of the way from the
        # back of the heel to the tip of the toes.
        foot = vertices[(vertices[:, 1] < 0.1) & (s * vertices[:, 0] > 0.02)]
        ball = at(f"toes_{side}")
        heel, tip = foot[:, 2].min(), foot[:, 2].max()
        assert 0.6 < (ball[2] - heel) / (tip - heel) < 0.8
        assert ball[1] < 0.05
    # Spine joints in order up the back, the hips at the pelvis.
    heights = [at(n)[1] for n in SPINE]
    assert heights == sorted(heights)
    assert abs(at("hips")[1] - at("thigh_l")[1]) < 0.1


# ---------------------------------------------------------------- weights


def test_weights_sum_to_one_with_at_most_four_influences(rig):
    assert not rig.findings  # nothing was renormalized or repaired on loading
    lines = (MANNEQUIN / "mannequin.weights").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("influences")) + 1
    table = np.array([line.split() for line in lines[start:]], dtype=float)
    assert table.shape == (rig.mesh.vertex_count, 8)  # 4 (joint, weight) pairs
    weights = table[:, 1::2]
    assert weights.min() >= 0
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)


def test_every_joint_drives_some_skin(rig, dense_weights):
    counts = np.bincount(dense_weights.argmax(axis=1), minlength=rig.skeleton.joint_count)
    idle = [n for n, count in zip(rig.skeleton.names, counts) if count < 10]
    assert not idle


def test_no_vertex_follows_two_limbs(rig, dense_weights):
    """Not both legs, not an arm and a leg (and not both arms either)."""
    groups = np.array([limb_group(n) or "" for n in rig.skeleton.names])
    touched = {g: (dense_weights[:, groups == g] > 0).any(axis=1) for g in set(groups) - {""}}
    assert not np.any(touched["leg_l"] & touched["leg_r"])
    assert not np.any(touched["arm_l"] & touched["arm_r"])
    for arm in ("arm_l", "arm_r"):
        for leg in ("leg_l", "leg_r"):
            assert not np.any(touched[arm] & touched[leg]), f"{arm} and {leg} share vertices"


def test_each_vertex_follows_a_joint_near_it(rig, dense_weights):
    """Every vertex lies within 20 cm of its strongest joint's bone (the bone from the
    joint to each child; a leaf is a point): about the torso's half width. Limb skin
    lies within 12 cm of its bone (about the thigh's diameter), the hands' and toes'
    within 20 cm of their joint (a hand's length). No vertex on one side follows a
    joint of the other side."""
    skeleton = rig.skeleton
    bind = rig.rest_pose().translations
    strongest = dense_weights.argmax(axis=1)
    vertices = rig.mesh.vertices
    distance = np.linalg.norm(vertices - bind[strongest], axis=1)
    for joint in range(skeleton.joint_count):
        mine = strongest == joint
        for child in skeleton.children(joint):
            distance[mine] = np.minimum(distance[mine], segment_distance(
                vertices[mine], bind[joint], bind[child]))
    assert distance.max() < 0.20
    leaf = np.array([len(skeleton.children(j)) == 0 for j in range(skeleton.joint_count)])
    on_limb = np.array([limb_group(n) is not None for n in skeleton.names])[strongest]
    assert distance[on_limb & ~leaf[strongest]].max() < 0.12
    assert distance[on_limb & leaf[strongest]].max() < 0.20
    side = np.array([1 if n.endswith("_l") else -1 if n.endswith("_r") else 0 for n in skeleton.names])
    assert not np.any(side[strongest] * vertices[:, 0] < -0.01)


@pytest.mark.parametrize("joint, reach", [("upper_arm", 0.15), ("forearm", 0.15), ("hand", 0.15),
                                          ("thigh", 0.20), ("shin", 0.15)])
def test_weights_fall_off_smoothly_across_joints(rig, at, dense_weights, surface, joint, reach):
    """Across a joint (shoulder, elbow, wrist, hip, knee) the weight of the limb beyond it
    (the joint and its descendants), averaged over 2 cm rings along the limb, rises
    from under 0.15 to over 0.85 within ``reach`` of the joint (20 cm at the hip, where
    the inside of the thigh's top stays with the pelvis), over a band at least 6 cm wide
    (no hard seam), and is a half within 4 cm of the joint; no mesh edge there changes
    a weight by 0.33 or more (a quarter of the crotch's 1.3 cm edges apart)."""
    names = rig.skeleton.names
    vertices = rig.mesh.vertices
    for side, s in SIDES.items():
        j = names.index(f"{joint}_{side}")
        beyond = [j] + [k for k in range(len(names)) if j in ancestors(rig.skeleton, k)]
        w = dense_weights[:, beyond].sum(axis=1)
        centre = at(f"{joint}_{side}")
        axis = np.array([s, 0.0, 0.0]) if joint in ARM else np.array([0.0, -1.0, 0.0])
        along = (vertices - centre) @ axis
        radial = np.linalg.norm(vertices - centre - np.outer(along, axis), axis=1)
        near = (radial < 0.12) & (s * vertices[:, 0] > 0.02) & (np.abs(along) < reach + 0.01)
        levels = np.arange(-reach, reach + 0.001, 0.01)
        mean = np.array([w[near & (np.abs(along - a) < 0.01)].mean() for a in levels])
        assert mean[0] < 0.15 and mean[-1] > 0.85
        low, high = levels[np.argmax(mean > 0.15)], levels[np.argmax(mean > 0.85)]
        assert high - low >= 0.06
        assert abs(levels[np.argmax(mean > 0.5)]) <= 0.04
        edges = surface.edges_unique[near[surface.edges_unique].all(axis=1)]
        assert np.abs(dense_weights[edges[:, 0]] - dense_weights[edges[:, 1]]).max() < 0.33


def ancestors(skeleton, joint):
    found = []
    while skeleton.parents[joint] >= 0:
        joint = skeleton.parents[joint]
        found.append(joint)
    return found


# ---------------------------------------------------------------- bending


def face_normals(vertices, faces):
    a, b, c = (vertices[..., faces[:, i], :] for i in range(3))
    n = np.cross(b - a, c - a)
    return n / np.linalg.norm(n, axis=-1, keepdims=True)


@pytest.mark.parametrize("joint, axis", [("shin_l", (1, 0, 0)), ("shin_r", (1, 0, 0)),
                                         ("forearm_l", (0, -1, 0)), ("forearm_r", (0, 1, 0))])
def test_90_degree_knee_and_elbow_bends_keep_the_surface_sound(rig, at, dense_weights, joint, axis):
    """Linear blend skinning of a 90 degree bend (knee: the shin swings back; elbow:
    the forearm swings forward). A triangle is inverted when its skinned normal points
    against its bind normal turned by the blend of its joints' rotations (what skinning
    does to a small patch with constant weights). None is inverted, or shrinks below a
    quarter or grows past 1.5x its area, except in a crease within 10 cm of the joint,
    where none shrinks below 0.1x. The bend stays local: beyond 15 cm areas change by
    less than 15 % (the front of the thigh stretching a little), beyond 30 cm by less
    than 1 %."""
    pose = pose_with(rig, {joint: quat.from_axis_angle(np.array(axis, float), np.pi / 2)})
    vertices, faces = rig.mesh.vertices, rig.mesh.faces
    skinned = rig.deform(pose)
    # The bend happened: the joint's child moved 90 degrees about the joint.
    child = rig.skeleton.names[rig.skeleton.children(rig.skeleton.names.index(joint))[0]]
    turned = quat.rotate(pose.rotations[rig.skeleton.names.index(joint)], at(child) - at(joint))
    np.testing.assert_allclose(pose.translations[rig.skeleton.names.index(child)], at(joint) + turned,
                               atol=1e-12)
    blend = np.einsum("fj,jab->fab", dense_weights[faces].mean(axis=1), quat.to_matrix(pose.rotations))
    expected = np.einsum("fab,fb->fa", blend, face_normals(vertices, faces))
    inverted = np.sum(expected * face_normals(skinned, faces), axis=1) <= 0
    ratio = triangle_areas(skinned, faces) / triangle_areas(vertices, faces)
    distance = np.linalg.norm(vertices[faces].mean(axis=1) - at(joint), axis=1)
    crease = distance < 0.10
    assert not np.any(inverted[~crease])
    assert inverted[crease].mean() < 0.01
    assert ratio[crease].min() > 0.1
    assert 0.25 < ratio[~crease].min() and ratio[~crease].max() < 1.5
    assert 0.85 < ratio[distance > 0.15].min() and ratio[distance > 0.15].max() < 1.15
    assert 0.99 < ratio[distance > 0.30].min() and ratio[distance > 0.30].max() < 1.01


# ---------------------------------------------------------------- clips


def test_clips_are_idle_then_tpose(rig):
    assert [clip.name for clip in rig.animations] == ["idle", "tpose"]
    idle, tpose = rig.animations
    assert idle.fps == 30 and abs(idle.duration - 4.0) < 1e-9
    np.testing.assert_allclose(idle.times, np.arange(idle.frame_count) / 30)
    # The last key is the first again, exactly, so the loop has no jump.
    np.testing.assert_array_equal(idle.translations[-1], idle.translations[0])
    np.testing.assert_array_equal(idle.rotations[-1], idle.rotations[0])
    assert len(idle.animated_joints()) >= 16
    # tpose: one key, the bind pose.
    assert tpose.frame_count == 1
    np.testing.assert_allclose(rig.deform(rig.sample(0.0, "tpose")), rig.mesh.vertices, atol=1e-12)


@pytest.fixture(scope="module")
def idle(rig):
    """(pose, skinned vertices (F, V, 3)) at every key of the idle."""
    clip = rig.clip("idle")
    pose = rig.sample(clip.times, "idle")
    return pose, rig.deform(pose)


def test_idle_rests_the_arms_at_the_sides(rig, at, idle, dense_weights):
    pose, skinned = idle
    names = rig.skeleton.names
    groups = np.array([limb_group(n) or "" for n in names])
    body = np.isin(groups[dense_weights.argmax(axis=1)], ["", "leg_l", "leg_r"])
    for side, s in SIDES.items():
        shoulder = pose.translations[:, names.index(f"upper_arm_{side}")]
        wrist = pose.translations[:, names.index(f"hand_{side}")]
        arm = wrist - shoulder
        # Down, 10 to 35 degrees out from the vertical (an A-pose-like rest, not a T).
        from_vertical = np.degrees(np.arctan2(s * arm[:, 0], -arm[:, 1]))
        assert np.all((from_vertical > 10) & (from_vertical < 35))
        # The hand and forearm stay clear of the body: 1.5 cm of air at least.
        hand = dense_weights[:, [names.index(f"hand_{side}"), names.index(f"forearm_{side}")]].sum(1) > 0.5
        for frame in range(0, len(skinned), 10):
            points = skinned[frame]
            low, high = points[hand].min(axis=0) - 0.05, points[hand].max(axis=0) + 0.05
            around = body & np.all((points >= low) & (points <= high), axis=1)
            gap = np.linalg.norm(points[hand][:, None] - points[around][None], axis=-1)
            assert gap.min(initial=np.inf) > 0.015


def test_idle_breathes_shifts_its_weight_and_turns_its_head(rig, at, idle):
    pose, skinned = idle
    names = rig.skeleton.names
    forward = pose.matrices[:, names.index("head"), :3, 2]
    heading = np.degrees(np.arctan2(forward[:, 0], forward[:, 2]))
    assert heading.max() > 15 and heading.min() < -15
    assert np.ptp(pose.translations[:, names.index("hips"), 0]) > 0.03
    for joint in ("spine_02", "spine_03", "shoulder_l", "shoulder_r"):
        q = rig.clip("idle").rotations[:, names.index(joint)]
        angle = np.degrees(angle_between(q, q[:1]))
        assert 0.3 < angle.max() < 10, f"{joint} does not breathe subtly"
    # Feet planted: ankles and balls of the feet do not move; nothing sinks into the floor.
    for joint in ("foot_l", "foot_r", "toes_l", "toes_r"):
        assert np.ptp(pose.translations[:, names.index(joint)], axis=0).max() < 1e-3
    assert skinned[..., 1].min() > -0.002
    # It loops: the first and last keys skin to the same vertices.
    np.testing.assert_array_equal(skinned[-1], skinned[0])


def test_idle_neither_tears_nor_collapses_the_skin(rig, idle):
    """Lowering the arms 70 degrees from the T-pose squeezes the armpits: no triangle
    shrinks below 0.15x or grows past 2.5x its bind area at any key, and fewer than
    2 % leave 0.5x to 1.5x."""
    _, skinned = idle
    ratio = triangle_areas(skinned, rig.mesh.faces) / triangle_areas(rig.mesh.vertices, rig.mesh.faces)
    assert 0.15 < ratio.min() and ratio.max() < 2.5
    assert np.mean((ratio.min(axis=0) < 0.5) | (ratio.max(axis=0) > 1.5)) < 0.02


# ---------------------------------------------------------------- generator


@pytest.mark.slow
def test_generator_rebuilds_the_files_bit_for_bit(tmp_path):
    pytest.importorskip("skimage", reason="the mannequin generator needs the 'generate' extra")
    pytest.importorskip("scipy", reason="the mannequin generator needs the 'generate' extra")
    subprocess.run([sys.executable, str(ROOT / "tools" / "make_mannequin.py"), str(tmp_path)],
                   check=True, capture_output=True)
    for name in ("mannequin.obj", "mannequin.skel", "mannequin.anim", "mannequin.weights"):
        assert (tmp_path / name).read_bytes() == (MANNEQUIN / name).read_bytes(), name
