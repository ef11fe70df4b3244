"""Which joint drives which: the naming schemes, the topology fallback, map files."""

import numpy as np
import pytest

import skincli
from skincli.errors import SkincliError
from skincli.model import Clip, Skeleton
from skincli.retarget import prepare, retarget
from skincli.retarget.mapping import auto_map, find_roles, read_map_file
from skincli.retarget.names import roles_by_name, split_name
from skincli.rig import Rig
from tests.conftest import ARM

CANONICAL = ["hips", "neck", "head"] + [
    f"{r}_{s}"
    for s in "lr"
    for r in ("shoulder", "upper_arm", "forearm", "hand", "thigh", "shin", "foot", "toes")
]


@pytest.mark.parametrize(
    "name, expected",
    [
        ("mixamorig:LeftUpLeg", ("l", "upleg")),
        ("mixamorig1:RightHand", ("r", "hand")),
        ("DEF-upper_arm.L.001", ("l", "upperarm001")),
        ("DEF-spine.004", (None, "spine004")),
        ("thigh_l", ("l", "thigh")),
        ("calf_r", ("r", "calf")),
        ("lThighBend", ("l", "thighbend")),
        ("rShldr", ("r", "shldr")),
        ("LHipJoint", ("l", "hipjoint")),
        ("LowerBack", (None, "lowerback")),
        ("L_Hip", ("l", "hip")),
        ("left_shoulder", ("l", "shoulder")),
        ("Bip01 L Thigh", ("l", "thigh")),
        ("Armature|Hips", (None, "hips")),
        ("HeadTop_End", (None, "headtopend")),
        ("Root", (None, "root")),
        ("upperarm_twist_01_l", ("l", "upperarmtwist01")),
        ("hand_left", ("l", "hand")),
    ],
)
def test_names_are_split_into_side_and_base(name, expected):
    assert split_name(name) == expected


# ---------------------------------------------------------------- synthetic humanoids


def humanoid(torso, arm, leg) -> Skeleton:
    """A T-posed humanoid of any naming: torso [hips, spine..., neck..., head, end?] as
    (name, kind) with kind hips/spine/neck/head/end; arm and leg: functions of the side
    ("l"/"r") giving [(name, kind)] along the limb, kinds clavicle/upper/twist/fore/hand/
    end and thigh/twist/shin/foot/toes/end. Positions follow the mannequin's layout."""
    names, parents, positions = [], [], []

    def add(name, parent, at):
        names.append(name)
        parents.append(-1 if parent is None else names.index(parent))
        positions.append(np.asarray(at, float))

    kinds = [k for _, k in torso]
    spine = [n for n, k in torso if k == "spine"]
    necks = [n for n, k in torso if k == "neck"]
    heights = {
        "hips": [0.95],
        "spine": np.linspace(1.02, 1.32, len(spine)),
        "neck": np.linspace(1.45, 1.52, len(necks)),
        "head": [1.58],
        "end": [1.75],
    }
    counters = {k: 0 for k in kinds}
    previous = None
    for name, kind in torso:
        add(name, previous, (0.0, heights[kind][counters[kind]], 0.0))
        counters[kind] += 1
        previous = name
    chest = spine[-1] if spine else torso[0][0]
    arm_at = {"clavicle": 0.03, "upper": 0.17, "fore": 0.45, "hand": 0.70, "end": 0.85}
    leg_at = {
        "thigh": (0.90, 0.0),
        "shin": (0.49, 0.0),
        "foot": (0.085, 0.0),
        "toes": (0.03, 0.11),
        "end": (0.02, 0.18),
    }
    for side, x in (("l", 1.0), ("r", -1.0)):
        parent = chest
        for k, (name, kind) in enumerate(arm(side)):
            along = (
                arm_at[kind]
                if kind != "twist"
                else 0.5 * (arm_at[arm(side)[k - 1][1]] + arm_at[arm(side)[k + 1][1]])
            )
            add(name, parent, (x * along, 1.40, 0.0))
            parent = name
        parent = torso[0][0]
        for k, (name, kind) in enumerate(leg(side)):
            if kind == "twist":
                a, b = (leg_at[leg(side)[k + d][1]] for d in (-1, 1))
                height, forward = 0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1])
            else:
                height, forward = leg_at[kind]
            add(name, parent, (x * 0.10, height, forward))
            parent = name
    parents = np.array(parents)
    positions = np.array(positions)
    local = positions - np.where(parents[:, None] >= 0, positions[np.maximum(parents, 0)], 0.0)
    return Skeleton(names, parents, local, np.tile([0, 0, 0, 1.0], (len(names), 1)))


def mixamo(side):
    s = {"l": "Left", "r": "Right"}[side]
    return [
        (f"mixamorig:{s}Shoulder", "clavicle"),
        (f"mixamorig:{s}Arm", "upper"),
        (f"mixamorig:{s}ForeArm", "fore"),
        (f"mixamorig:{s}Hand", "hand"),
    ]


def mixamo_leg(side):
    s = {"l": "Left", "r": "Right"}[side]
    return [
        (f"mixamorig:{s}UpLeg", "thigh"),
        (f"mixamorig:{s}Leg", "shin"),
        (f"mixamorig:{s}Foot", "foot"),
        (f"mixamorig:{s}ToeBase", "toes"),
        (f"mixamorig:{s}Toe_End", "end"),
    ]


SCHEMES = {
    "mixamo": (
        [
            ("mixamorig:Hips", "hips"),
            ("mixamorig:Spine", "spine"),
            ("mixamorig:Spine1", "spine"),
            ("mixamorig:Spine2", "spine"),
            ("mixamorig:Neck", "neck"),
            ("mixamorig:Head", "head"),
            ("mixamorig:HeadTop_End", "end"),
        ],
        mixamo,
        mixamo_leg,
    ),
    "poser": (
        [
            ("hip", "hips"),
            ("abdomenLower", "spine"),
            ("abdomenUpper", "spine"),
            ("chestLower", "spine"),
            ("chestUpper", "spine"),
            ("neckLower", "neck"),
            ("neckUpper", "neck"),
            ("head", "head"),
        ],
        lambda s: [
            (f"{s}Collar", "clavicle"),
            (f"{s}ShldrBend", "upper"),
            (f"{s}ShldrTwist", "twist"),
            (f"{s}ForearmBend", "fore"),
            (f"{s}ForearmTwist", "twist"),
            (f"{s}Hand", "hand"),
        ],
        lambda s: [
            (f"{s}ThighBend", "thigh"),
            (f"{s}ThighTwist", "twist"),
            (f"{s}Shin", "shin"),
            (f"{s}Foot", "foot"),
            (f"{s}Toe", "toes"),
        ],
    ),
    "unreal": (
        [
            ("pelvis", "hips"),
            ("spine_01", "spine"),
            ("spine_02", "spine"),
            ("spine_03", "spine"),
            ("neck_01", "neck"),
            ("head", "head"),
        ],
        lambda s: [
            (f"clavicle_{s}", "clavicle"),
            (f"upperarm_{s}", "upper"),
            (f"lowerarm_{s}", "fore"),
            (f"hand_{s}", "hand"),
        ],
        lambda s: [
            (f"thigh_{s}", "thigh"),
            (f"calf_{s}", "shin"),
            (f"foot_{s}", "foot"),
            (f"ball_{s}", "toes"),
        ],
    ),
    "rigify": (
        [
            ("DEF-spine", "hips"),
            ("DEF-spine.001", "spine"),
            ("DEF-spine.002", "spine"),
            ("DEF-spine.003", "spine"),
            ("DEF-spine.004", "neck"),
            ("DEF-spine.005", "neck"),
            ("DEF-spine.006", "head"),
        ],
        lambda s: [
            (f"DEF-shoulder.{s.upper()}", "clavicle"),
            (f"DEF-upper_arm.{s.upper()}", "upper"),
            (f"DEF-upper_arm.{s.upper()}.001", "twist"),
            (f"DEF-forearm.{s.upper()}", "fore"),
            (f"DEF-forearm.{s.upper()}.001", "twist"),
            (f"DEF-hand.{s.upper()}", "hand"),
        ],
        lambda s: [
            (f"DEF-thigh.{s.upper()}", "thigh"),
            (f"DEF-thigh.{s.upper()}.001", "twist"),
            (f"DEF-shin.{s.upper()}", "shin"),
            (f"DEF-shin.{s.upper()}.001", "twist"),
            (f"DEF-foot.{s.upper()}", "foot"),
            (f"DEF-toe.{s.upper()}", "toes"),
        ],
    ),
    "smpl": (
        [
            ("pelvis", "hips"),
            ("spine1", "spine"),
            ("spine2", "spine"),
            ("spine3", "spine"),
            ("neck", "neck"),
            ("head", "head"),
        ],
        lambda s: [
            (f"{'left' if s == 'l' else 'right'}_{n}", k)
            for n, k in (
                ("collar", "clavicle"),
                ("shoulder", "upper"),
                ("elbow", "fore"),
                ("wrist", "hand"),
                ("hand", "end"),
            )
        ],
        lambda s: [
            (f"{'left' if s == 'l' else 'right'}_{n}", k)
            for n, k in (("hip", "thigh"), ("knee", "shin"), ("ankle", "foot"), ("foot", "toes"))
        ],
    ),
    "biped": (
        [
            ("Bip01 Pelvis", "hips"),
            ("Bip01 Spine", "spine"),
            ("Bip01 Spine1", "spine"),
            ("Bip01 Neck", "neck"),
            ("Bip01 Head", "head"),
        ],
        lambda s: [
            (f"Bip01 {s.upper()} {n}", k)
            for n, k in (
                ("Clavicle", "clavicle"),
                ("UpperArm", "upper"),
                ("Forearm", "fore"),
                ("Hand", "hand"),
            )
        ],
        lambda s: [
            (f"Bip01 {s.upper()} {n}", k)
            for n, k in (("Thigh", "thigh"), ("Calf", "shin"), ("Foot", "foot"), ("Toe0", "toes"))
        ],
    ),
}
KIND_OF_ROLE = {
    "shoulder": "clavicle",
    "upper_arm": "upper",
    "forearm": "fore",
    "hand": "hand",
    "thigh": "thigh",
    "shin": "shin",
    "foot": "foot",
    "toes": "toes",
}


def expected_roles(torso, arm, leg) -> dict:
    """role -> name, read off the layout: the first joint of each kind."""
    found = {
        "hips": torso[0][0],
        "head": next(n for n, k in torso if k == "head"),
        "neck": next(n for n, k in torso if k == "neck"),
    }
    for side in "lr":
        for role, kind in KIND_OF_ROLE.items():
            found[f"{role}_{side}"] = next(n for n, k in arm(side) + leg(side) if k == kind)
    return found


@pytest.mark.parametrize("scheme", list(SCHEMES))
def test_each_naming_scheme_finds_every_role(scheme):
    layout = SCHEMES[scheme]
    skeleton = humanoid(*layout)
    found, roles = roles_by_name(skeleton)
    assert found == scheme
    assert {role: skeleton.names[j] for role, j in roles.items()} == expected_roles(*layout)


def test_bvh_files_use_the_mixamo_motionbuilder_names(shared):
    for name in ("cmu_12_01_walk.bvh", "pybvh_bvh_example.bvh"):
        rig = skincli.load(shared / "fixtures" / "bvh" / name)
        scheme, roles = roles_by_name(rig.skeleton)
        assert scheme == "mixamo" and len(roles) == 19
        assert rig.skeleton.names[roles["thigh_l"]] == "LeftUpLeg"
        assert rig.skeleton.names[roles["neck"]] == "Neck"  # not CMU's Neck1


def test_every_scheme_retargets_onto_every_other_exactly():
    """A motion made up on the mannequin, retargeted onto each scheme's humanoid (twist
    joints, two-joint necks, five spine joints) and back: the bones point as before."""
    mannequin = skincli.load("mannequin")
    idle = mannequin.clip("idle")
    expected = mannequin.sample(idle.times, idle).translations
    keep = [
        mannequin.skeleton.names.index(n)
        for n in ("hips", "neck", "head", "hand_l", "hand_r", "foot_l", "foot_r", "shin_l", "forearm_r")
    ]
    for scheme, layout in SCHEMES.items():
        body = Rig(humanoid(*layout), name=scheme)
        there = Rig(body.skeleton, [retarget(mannequin, idle, body)], name=scheme)
        back = retarget(there, 0, mannequin)
        got = mannequin.sample(idle.times, back).translations
        # The hips travel scaled twice by inverse ratios; the limbs' directions come back.
        directions = [_unit(p[:, keep[1:]] - p[:, keep[:1]]) for p in (expected, got)]
        assert np.degrees(np.arccos(np.clip(np.sum(directions[0] * directions[1], -1), -1, 1))).max() < 0.5, (
            scheme
        )


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


# ---------------------------------------------------------------- topology


def anonymous(skeleton: Skeleton) -> Skeleton:
    return Skeleton(
        [f"j{k}" for k in range(skeleton.joint_count)],
        skeleton.parents,
        skeleton.rest_translations,
        skeleton.rest_rotations,
    )


@pytest.mark.parametrize("scheme", ["unreal", "biped", "smpl"])
def test_topology_finds_the_roles_names_would(scheme):
    """Without usable names, the hierarchy's shape gives the same roles (left from right
    told by the toes). Not for limbs with twist joints in the chain (Poser's, Rigify's):
    their shape does not say which joint is the elbow."""
    named = humanoid(*SCHEMES[scheme])
    if scheme == "smpl":  # its hands have an extra joint: a leaf topology cannot tell from a hand
        named = _without(named, ["left_hand", "right_hand"])
    _, by_name = roles_by_name(named)
    positions = Rig(named).rest_pose().translations
    how, by_shape = find_roles(anonymous(named), positions)
    assert how == "topology"
    assert by_shape == by_name


def _without(skeleton, names):
    keep = [j for j, n in enumerate(skeleton.names) if n not in names]
    remap = {old: new for new, old in enumerate(keep)}
    parents = [remap.get(int(skeleton.parents[j]), -1) for j in keep]
    return Skeleton(
        [skeleton.names[j] for j in keep],
        parents,
        skeleton.rest_translations[keep],
        skeleton.rest_rotations[keep],
    )


def test_topology_agrees_with_the_names_on_real_files(shared):
    from skincli.retarget.topology import roles_by_topology

    for path in ("bvh/cmu_12_01_walk.bvh", "bvh/pybvh_bvh_example.bvh", "fbx/Flair.fbx"):
        rig = skincli.load(shared / "fixtures" / path)
        assert roles_by_topology(rig.skeleton, rig.rest_pose().translations) == roles_by_name(rig.skeleton)[1]


# ---------------------------------------------------------------- map files and refusals


def test_a_map_file_gives_what_the_names_give(tmp_path, shared):
    walk = skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")
    mannequin = skincli.load("mannequin")
    automatic = auto_map(
        walk.skeleton, walk.rest_pose().translations, mannequin.skeleton, mannequin.rest_pose().translations
    )
    lines = ["# CMU onto the mannequin", ""] + [
        f'"{walk.skeleton.names[s]}" {mannequin.skeleton.names[t]}  # {role}'
        for role, s in automatic.source_roles.items()
        for t in [automatic.target_roles[role]]
    ]
    (tmp_path / "cmu.map").write_text("\n".join(lines) + "\n")
    by_file = prepare(walk, mannequin, tmp_path / "cmu.map")
    assert by_file.joint_map.source_roles == automatic.source_roles
    np.testing.assert_array_equal(by_file.clip(0).rotations, retarget(walk, 0, mannequin).rotations)
    assert by_file.report()["how"].startswith("file cmu.map")


@pytest.mark.parametrize(
    "text, message",
    [
        (
            "Hips hips\nLeftUpLeg thigh_left\n",
            r"cmu.map:line 2: the target has no joint named 'thigh_left'; did you mean 'thigh_l'",
        ),
        ("Hipps hips\n", r"cmu.map:line 1: the source has no joint named 'Hipps'; did you mean 'Hips'"),
        (
            "Hips hips\nSpine hips\n",
            r"cmu.map:line 2: target joint 'hips' is mapped twice \(first on line 1\)",
        ),
        ("Hips hips spine_01\n", r"cmu.map:line 1: expected 'SOURCE_JOINT TARGET_JOINT', found 3 names"),
        ("# nothing\n", r"cmu.map: the map file maps no joints"),
        ('"Hips hips\n', r"cmu.map:line 1: No closing quotation"),
    ],
)
def test_bad_map_files_are_refused_naming_file_and_line(tmp_path, shared, text, message):
    walk = skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")
    mannequin = skincli.load("mannequin")
    (tmp_path / "cmu.map").write_text(text)
    with pytest.raises(SkincliError, match=message):
        read_map_file(
            tmp_path / "cmu.map",
            walk.skeleton,
            walk.rest_pose().translations,
            mannequin.skeleton,
            mannequin.rest_pose().translations,
        )


def test_skeletons_with_nothing_in_common_are_refused():
    arm = skincli.load(ARM)
    mannequin = skincli.load("mannequin")
    with pytest.raises(SkincliError, match="cannot map .* onto .*: neither looks like a humanoid"):
        prepare(arm, mannequin)
    assert arm.animations and isinstance(arm.animations[0], Clip)
