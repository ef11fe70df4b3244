"""docs/formats.md's answers, each checked against what skincli does: joint order (kept
when parents first, else reordered with a note), dense frames, the clip header, the
quaternion threshold, the slerp arc, loop period and negative times, scale in clips, the
number grammar, zero counts, duplicate and reserved names, missing and repeated files,
OBJ statements; and the messages and round trips that go with them. Expected positions
are computed here with plain 4x4 matrices (tests/helpers.py)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import skincli
from skincli.cli import main
from skincli.errors import SkincliError
from skincli.formats.native import read_skeleton, save_rig
from skincli.formats.obj import _read_any, _read_regular, read_obj
from skincli.formats.text import read_text
from skincli.model import Clip, Mesh, Skeleton, Skin
from skincli.rig import Rig
from tests.conftest import ARM, CAT
from tests.helpers import trs_matrix

SKEL_HEADER = "skincli-skeleton 1\n"
ANIM_HEADER = "skincli-animation 1\n"
WEIGHTS_HEADER = "skincli-weights 1\n"
Z90 = [0, 0, np.sqrt(0.5), np.sqrt(0.5)]


def numbers(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def write_rig(folder, skel=None, anim=None, weights=None, obj=None, name="r"):
    folder.mkdir(parents=True, exist_ok=True)
    for extension, text in (("skel", skel), ("anim", anim), ("weights", weights), ("obj", obj)):
        if text is not None:
            (folder / f"{name}.{extension}").write_text(text)
    return folder


def error_of(call, *args, **kwargs) -> SkincliError:
    with pytest.raises(SkincliError) as caught:
        call(*args, **kwargs)
    assert "\n" not in str(caught.value)
    return caught.value


# ---------------------------------------------------------------- joint order

# root at the origin; mid and side 1 along x and z; tip 1 above mid. Parents first, not
# depth first (depth first would be root, mid, tip, side).
BRANCHED = (SKEL_HEADER + "joints 4\n"
            "joint root - 0 0 0  0 0 0 1\n"
            "joint mid root -1 0 0  0 0 0 1\n"
            "joint side root 0 0 -1  0 0 0 1\n"
            "joint tip mid -1 -1 0  0 0 0 1\n")
BRANCHED_OBJ = "v 0 0 0\nv 1 0 0\nv 0 0 1\nv 1 1 0\nf 1 2 3\nf 2 4 3\n"
# Vertex k is bound to joint index k.
BRANCHED_WEIGHTS = WEIGHTS_HEADER + "vertices 4\ninfluences 1\n0 1\n1 1\n2 1\n3 1\n"


def branched_anim(order):
    """Frame 0 the rest pose, frame 1 with "side" turned 90° about z; joint lines in
    ``order``."""
    rest = {"root": "0 0 0", "mid": "1 0 0", "side": "0 0 1", "tip": "0 1 0"}
    text = ANIM_HEADER + "clip turn\nfps 1\nframes 2\ninterpolation linear\n"
    for frame in range(2):
        text += f"frame {frame}\n"
        for joint in order:
            turned = frame == 1 and joint == "side"
            rotation = numbers(Z90) if turned else "0 0 0 1"
            text += f"{joint} {rest[joint]} {rotation}\n"
    return text


def test_a_parents_first_skeleton_keeps_its_written_order(tmp_path):
    folder = write_rig(tmp_path / "rig", BRANCHED, branched_anim(["root", "mid", "side", "tip"]),
                       BRANCHED_WEIGHTS, BRANCHED_OBJ)
    rig = skincli.load(folder)
    assert rig.skeleton.names == ["root", "mid", "side", "tip"]
    assert rig.skeleton.parents.tolist() == [-1, 0, 0, 1]
    assert [f.code for f in rig.findings] == []
    # Vertex 2 (at side's origin) is bound to index 2, "side": turning side about its own
    # origin leaves it; the other vertices follow joints that do not move.
    moved = rig.deform(rig.sample(1.0))
    np.testing.assert_allclose(moved, rig.mesh.vertices, atol=1e-12)
    # Bind vertex 2 one unit off side's origin: now the turn moves it, by hand.
    shifted = BRANCHED_OBJ.replace("v 0 0 1\n", "v 1 0 1\n")
    rig = skincli.load(write_rig(tmp_path / "shifted", BRANCHED, branched_anim(
        ["root", "mid", "side", "tip"]), BRANCHED_WEIGHTS, shifted))
    side = trs_matrix([0, 0, 1], Z90) @ np.linalg.inv(trs_matrix([0, 0, 1], [0, 0, 0, 1]))
    np.testing.assert_allclose(rig.deform(rig.sample(1.0))[2], side[:3, :3] @ [1, 0, 1] + side[:3, 3],
                               atol=1e-12)


def test_the_clip_lines_follow_the_written_order(tmp_path):
    depth_first = branched_anim(["root", "mid", "tip", "side"])
    error = error_of(skincli.load, write_rig(tmp_path / "rig", BRANCHED, depth_first,
                                             BRANCHED_WEIGHTS, BRANCHED_OBJ))
    assert error.code == "ANIMATION_JOINT_MISMATCH" and "expected joint 'side'" in str(error)


def test_a_skeleton_not_parents_first_is_reordered_with_a_note(tmp_path):
    children_first = (SKEL_HEADER + "joints 4\n" + "".join(
        line + "\n" for line in reversed(BRANCHED.splitlines()[2:])))
    path = tmp_path / "r.skel"
    path.write_text(children_first)
    from skincli.errors import Findings

    findings = Findings()
    skeleton, _ = read_skeleton(path, findings)
    # Depth first from the roots, children in the order written (side before mid here).
    assert skeleton.names == ["root", "side", "mid", "tip"]
    assert [(f.severity, f.code) for f in findings.items] == [("note", "SKELETON_REORDERED")]
    assert "root, side, mid, tip" in findings.items[0].message


def test_save_rig_writes_a_rig_that_is_not_depth_first_and_reads_it_back(tmp_path):
    skeleton = Skeleton(["root", "mid", "side", "tip"], [-1, 0, 0, 1],
                        np.array([[0, 0, 0], [1, 0, 0], [0, 0, 1], [0, 1, 0]], float),
                        np.array([[0, 0, 0, 1.0]] * 4))
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1], [1, 1, 0]], float)
    binds = np.array([trs_matrix(t, [0, 0, 0, 1]) for t in
                      ([0, 0, 0], [1, 0, 0], [0, 0, 1], [1, 1, 0])])
    skin = Skin(np.arange(4, dtype=np.int32)[:, None], np.ones((4, 1)),
                np.arange(4, dtype=np.int32), np.linalg.inv(binds))
    rotations = np.tile([0, 0, 0, 1.0], (2, 4, 1))
    rotations[1, 2] = Z90
    clip = Clip("turn", [0.0, 1.0], np.repeat(skeleton.rest_translations[None], 2, 0), rotations,
                fps=1.0)
    rig = Rig(skeleton, [clip], Mesh(vertices, [[0, 1, 2], [1, 3, 2]]), skin, name="branch")
    save_rig(rig, tmp_path / "saved")
    again = skincli.load(tmp_path / "saved")
    assert again.skeleton.names == skeleton.names and again.findings == []
    np.testing.assert_array_equal(again.skeleton.parents, skeleton.parents)
    times = np.linspace(0, 1, 5)
    np.testing.assert_allclose(again.deform(again.sample(times)), rig.deform(rig.sample(times)),
                               atol=1e-12)


def test_a_scaled_skeleton_is_saved_with_its_scale_and_clips_keep_it(tmp_path):
    """A .skel scale shapes the bind pose; a .anim has none, so a frame that repeats the
    rest transforms reproduces the bind mesh (the rest scale is kept), and save_rig
    writes the scale back."""
    skel = SKEL_HEADER + "joints 2\njoint a - 0 0 0 0 0 0 1\njoint b a -1 0 0 0 0 0 1 2 2 2\n"
    rest = skincli.load(write_rig(tmp_path / "rig", skel, obj="v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n",
                                  weights=WEIGHTS_HEADER + "vertices 3\ninfluences 1\n0 1\n1 1\n1 1\n"))
    local = rest.rest_pose()
    anim = ANIM_HEADER + "clip hold\nfps 1\nframes 1\ninterpolation linear\nframe 0\n"
    for j, joint in enumerate(("a", "b")):
        t = rest.skeleton.rest_translations[j]
        anim += f"{joint} {numbers(t)} 0 0 0 1\n"
    (tmp_path / "rig" / "r.anim").write_text(anim)
    rig = skincli.load(tmp_path / "rig")
    np.testing.assert_allclose(rig.deform(rig.sample(0.0)), rig.mesh.vertices, atol=1e-12)
    np.testing.assert_allclose(rig.sample(0.0).matrices, local.matrices, atol=1e-12)
    save_rig(rig, tmp_path / "saved")
    assert "2.0 2.0 2.0" in (tmp_path / "saved" / "rig.skel").read_text()
    again = skincli.load(tmp_path / "saved")
    np.testing.assert_allclose(again.skin.inverse_bind, rig.skin.inverse_bind, atol=1e-12)


# ---------------------------------------------------------------- clips

ARM_SKEL = (ARM / "arm.skel").read_text()
ARM_ANIM = (ARM / "arm.anim").read_text()


def arm_with_anim(tmp_path, anim, name="arm"):
    folder = tmp_path / "arm"
    folder.mkdir(exist_ok=True)
    for part in ("arm.skel", "arm.obj", "arm.weights"):
        (folder / part).write_bytes((ARM / part).read_bytes())
    (folder / f"{name}.anim").write_text(anim)
    return folder


def one_joint_clip(frames, header=None):
    """A .anim for a one-joint skeleton: ``frames`` (quaternion text per frame)."""
    text = ANIM_HEADER + (header or f"clip c\nfps 1\nframes {len(frames)}\ninterpolation linear\n")
    for f, rotation in enumerate(frames):
        text += f"frame {f}\nroot 0 0 0 {rotation}\n"
    return text


def one_joint_rig(tmp_path, anim):
    skel = SKEL_HEADER + "joints 1\njoint root - 0 0 0 0 0 0 1\n"
    return skincli.load(write_rig(tmp_path / "one", skel, anim))


def z_angle(q):
    return 2 * np.arctan2(q[..., 2], q[..., 3])


def test_frames_are_dense_and_numbered_in_order(tmp_path):
    skipped = one_joint_clip(["0 0 0 1", "0 0 0 1"]).replace("frame 1", "frame 2")
    error = error_of(one_joint_rig, tmp_path, skipped)
    assert error.code == "ANIMATION_SYNTAX" and "expected 'frame 1'" in str(error)


@pytest.mark.parametrize("header, expected", [
    ("clip c\nframes 1\nfps 1\ninterpolation linear\n", "expected 'fps VALUE'"),
    ("clip c\nfps 1\nframes 1\n", "expected 'interpolation VALUE'"),
    ("clip two words\nfps 1\nframes 1\ninterpolation linear\n", "expected 'clip VALUE'"),
    ("clip c\nfps 1\nframes 1\nloop yes\ninterpolation linear\n", "expected 'interpolation VALUE'"),
])
def test_the_four_header_lines_are_required_in_order(tmp_path, header, expected):
    error = error_of(one_joint_rig, tmp_path, one_joint_clip(["0 0 0 1"], header))
    assert expected in str(error)


def test_interpolation_is_read_in_either_case(tmp_path):
    rig = one_joint_rig(tmp_path, one_joint_clip(
        ["0 0 0 1", numbers(Z90)], "clip c\nfps 1\nframes 2\ninterpolation STEP\n"))
    assert z_angle(rig.sample(0.9).rotations[0]) == 0.0


def test_slerp_takes_the_shorter_arc(tmp_path):
    """Keys 0° and 270° about z: 270° is -90° the short way, so halfway is -45°."""
    q270 = [0, 0, np.sin(3 * np.pi / 4), np.cos(3 * np.pi / 4)]
    rig = one_joint_rig(tmp_path, one_joint_clip(["0 0 0 1", numbers(q270)]))
    q = rig.sample(0.5).rotations[0]
    angle = z_angle(q if q[3] >= 0 else -q)
    np.testing.assert_allclose(angle, -np.pi / 4, atol=1e-12)


def test_loop_period_is_the_duration_and_negative_times_hold_or_wrap(tmp_path):
    """Three frames at 2 fps: 1 s long; angles 0, 30°, 60° about z."""
    frames = [numbers([0, 0, np.sin(a / 2), np.cos(a / 2)]) for a in np.radians([0, 30, 60])]
    rig = one_joint_rig(tmp_path, one_joint_clip(frames, "clip c\nfps 2\nframes 3\ninterpolation linear\n"))
    assert rig.clip(0).duration == 1.0

    def angles(times, loop):
        return np.degrees(z_angle(rig.sample(np.array(times), loop=loop).rotations[:, 0]))

    np.testing.assert_allclose(angles([-0.25, 1.5], loop=False), [0, 60], atol=1e-9)
    # period 1 s: 1.25 plays 0.25 (15°), -0.25 plays 0.75 (45°), 1.0 plays 0.0
    np.testing.assert_allclose(angles([1.25, -0.25, 1.0], loop=True), [15, 45, 0], atol=1e-9)


def test_a_clip_line_holds_seven_numbers_no_scale(tmp_path):
    error = error_of(one_joint_rig, tmp_path, one_joint_clip(["0 0 0 1 2 2 2"]))
    assert error.code == "ANIMATION_SYNTAX" and "expected 7 numbers" in str(error)


def test_two_clips_of_one_name_are_an_error_in_one_file_or_across_files(tmp_path):
    twice = ARM_ANIM + ARM_ANIM.split("\n", 1)[1]
    error = error_of(skincli.load, arm_with_anim(tmp_path, twice))
    assert error.code == "ANIMATION_DUPLICATE_NAME" and "defined twice (first at arm.anim line" in str(error)
    (tmp_path / "arm" / "arm.anim").write_text(ARM_ANIM)
    (tmp_path / "arm" / "more.anim").write_text(ARM_ANIM)
    error = error_of(skincli.load, tmp_path / "arm")
    assert error.code == "ANIMATION_DUPLICATE_NAME" and str(tmp_path / "arm" / "more.anim") in str(error)


def test_a_quaternion_finding_names_clip_frame_and_joint(tmp_path):
    anim = ARM_ANIM.replace("0 0 0.3826834323650898 0.9238795325112867", "0 0 0.5 0.5", 1)
    rig = skincli.load(arm_with_anim(tmp_path, anim))
    [finding] = rig.findings
    assert finding.code == "QUATERNION_NON_UNIT"
    # the fourth number line after the header: the elbow (second joint) of frame 2
    assert "clip 'bend' frame 2 joint 'elbow'" in finding.message, finding.message
    assert finding.place == "line 19"


# ---------------------------------------------------------------- quaternions and numbers


@pytest.mark.parametrize("w, warned", [(1.0005, False), (1.002, True)])
def test_quaternions_are_normalized_and_warned_beyond_a_thousandth(tmp_path, w, warned):
    path = tmp_path / "q.skel"
    path.write_text(SKEL_HEADER + f"joints 1\njoint a - 0 0 0 0 0 0 {w}\n")
    from skincli.errors import Findings

    findings = Findings()
    _, inverse_bind = read_skeleton(path, findings)
    np.testing.assert_allclose(inverse_bind[0], np.eye(4), atol=1e-15)
    assert [f.code for f in findings.items] == (["QUATERNION_NON_UNIT"] if warned else [])
    if warned:
        assert "first: joint 'a'" in findings.items[0].message


NOT_FINITE, SYNTAX = "ACCESSOR_NON_FINITE", "FILE_SYNTAX"


@pytest.mark.parametrize("word, code", [("nan", NOT_FINITE), ("inf", NOT_FINITE),
                                        ("-Infinity", NOT_FINITE), ("1e101", NOT_FINITE),
                                        ("1_0", SYNTAX), ("0x10", SYNTAX), ("1,5", SYNTAX)])
def test_numbers_are_decimal_and_finite(tmp_path, word, code):
    path = tmp_path / "n.skel"
    path.write_text(SKEL_HEADER + f"joints 1\njoint a - {word} 0 0 0 0 0 1\n")
    error = error_of(read_skeleton, path)
    assert error.code == code and error.finding.place == "line 3"


@pytest.mark.parametrize("word", ["1", "-0.5", ".5", "2.", "1e-3", "+2.5E4"])
def test_decimal_numbers_read(tmp_path, word):
    path = tmp_path / "n.skel"
    path.write_text(SKEL_HEADER + f"joints 1\njoint a - {word} 0 0 0 0 0 1\n")
    _, inverse_bind = read_skeleton(path)
    assert inverse_bind[0, 0, 3] == float(word)


def test_counts_are_plain_digits_and_long_ones_are_cut_in_the_message(tmp_path):
    path = tmp_path / "c.skel"
    for word in ("3.0", "+3", "٣"):  # the last is an Arabic-Indic three
        path.write_text(SKEL_HEADER + f"joints {word}\n")
        assert error_of(read_skeleton, path).code == "FILE_SYNTAX"
    path.write_text(SKEL_HEADER + "joints " + "9" * 300 + "\n")
    error = error_of(read_skeleton, path)
    assert error.code == "FILE_SIZE_LIMIT" and "(300 characters)" in str(error)
    assert len(str(error)) < 200


def test_a_joint_index_must_be_a_whole_number(tmp_path):
    weights = (ARM / "arm.weights").read_text().replace("influences 3\n0 1 1 0 2 0",
                                                       "influences 3\n0 1 1.5 0 2 0", 1)
    folder = arm_with_anim(tmp_path, ARM_ANIM)
    (folder / "arm.weights").write_text(weights)
    error = error_of(skincli.load, folder)
    assert error.code == "FILE_SYNTAX" and "joint index 1.5 is not a whole number" in str(error)
    (folder / "arm.weights").write_text(weights.replace("1.5", "1.0", 1))
    assert skincli.load(folder).skin.indices[0, 1] == 1


@pytest.mark.parametrize("part, old, new, code", [
    ("arm.skel", "joints 3\n", "joints 0\n", "SKELETON_EMPTY"),
    ("arm.anim", "frames 3", "frames 0", "ANIMATION_EMPTY"),
    ("arm.weights", "vertices 52", "vertices 0", "FILE_SYNTAX"),
    ("arm.weights", "influences 3", "influences 0", "FILE_SYNTAX"),
])
def test_a_count_of_zero_is_an_error(tmp_path, part, old, new, code):
    folder = arm_with_anim(tmp_path, ARM_ANIM)
    text = (folder / part).read_text()
    assert old in text
    (folder / part).write_text(text.replace(old, new, 1))
    assert error_of(skincli.load, folder).code == code


def test_a_joint_named_dash_or_twice_is_an_error(tmp_path):
    path = tmp_path / "d.skel"
    path.write_text(SKEL_HEADER + "joints 1\njoint - - 0 0 0 0 0 0 1\n")
    assert error_of(read_skeleton, path).code == "SKELETON_RESERVED_NAME"
    path.write_text(SKEL_HEADER + "joints 2\njoint a - 0 0 0 0 0 0 1\njoint a a 0 0 0 0 0 0 1\n")
    assert error_of(read_skeleton, path).code == "SKELETON_DUPLICATE_JOINT"


def test_a_byte_order_mark_and_crlf_line_ends_are_accepted(tmp_path):
    folder = tmp_path / "arm"
    folder.mkdir()
    for part in ("arm.skel", "arm.obj", "arm.weights", "arm.anim"):
        text = (ARM / part).read_text().replace("\n", "\r\n")
        (folder / part).write_bytes(b"\xef\xbb\xbf" + text.encode())
    rig, plain = skincli.load(folder), skincli.load(ARM)
    np.testing.assert_array_equal(rig.deform(rig.sample(0.7)), plain.deform(plain.sample(0.7)))


# ---------------------------------------------------------------- folders and OBJ


def test_missing_parts_load_and_inspect_check_says_so(tmp_path, capsys):
    folder = tmp_path / "arm"
    folder.mkdir()
    for part in ("arm.skel", "arm.obj"):
        (folder / part).write_bytes((ARM / part).read_bytes())
    rig = skincli.load(folder)
    assert rig.animations == [] and rig.skin is None
    assert [(f.severity, f.code) for f in rig.findings] == [("note", "RIG_NO_ANIMATION"),
                                                           ("note", "RIG_NO_WEIGHTS")]
    assert main(["inspect", "--check", str(folder)]) in (0, None)
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"note: {folder}: no .anim file: the rig has no clips")
    assert out[1].startswith(f"note: {folder}: no .weights file") and out[2].endswith("no problems found")
    (folder / "arm.obj").unlink()
    assert [f.code for f in skincli.load(folder).findings] == ["RIG_NO_ANIMATION", "RIG_NO_MESH"]


def test_default_pose_of_a_rig_without_clips_is_its_bind_pose(tmp_path):
    folder = tmp_path / "arm"
    folder.mkdir()
    for part in ("arm.skel", "arm.obj", "arm.weights"):
        (folder / part).write_bytes((ARM / part).read_bytes())
    rig = skincli.load(folder)
    np.testing.assert_allclose(rig.deform(rig.rest_pose()), rig.mesh.vertices, atol=1e-12)


@pytest.mark.parametrize("extra", ["other.skel", "other.obj", "other.weights"])
def test_two_files_of_one_part_in_a_folder_are_an_error(tmp_path, extra):
    folder = arm_with_anim(tmp_path, ARM_ANIM)
    (folder / extra).write_bytes((ARM / ("arm" + extra[5:])).read_bytes())
    error = error_of(skincli.load, folder)
    assert error.code == "RIG_AMBIGUOUS" and "other" in str(error)


def test_several_anim_files_load_in_name_order(tmp_path):
    def renamed(prefix):
        return ARM_ANIM.replace("clip bend", f"clip {prefix}1").replace("clip wave", f"clip {prefix}2")

    folder = arm_with_anim(tmp_path, renamed("zeta"), name="b")
    (folder / "a.anim").write_text(renamed("alpha"))
    assert [clip.name for clip in skincli.load(folder).animations] == ["alpha1", "alpha2", "zeta1",
                                                                       "zeta2"]


def test_obj_reads_xyz_ignores_other_statements_and_extra_numbers(tmp_path):
    path = tmp_path / "m.obj"
    path.write_text("mtllib m.mtl\no thing\ng part\ns 1\nusemtl red\n"
                    "v 0 0 0 1 0 0\nv 1 0 0 0.5 0.5 0.5\nv 0 1 0 1\n"
                    "vt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nl 1 2\nf 1/1/1 2/2/1 -1/-1/-1\n")
    from skincli.formats.obj import read_obj

    mesh = read_obj(path)
    np.testing.assert_array_equal(mesh.vertices, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    np.testing.assert_array_equal(mesh.faces, [[0, 1, 2]])
    assert len(mesh.groups) == 1 and mesh.groups[0].double_sided is None and mesh.uv is None


@pytest.mark.parametrize("face", ["f 1/4/1 2/2/1 3/3/1", "f 1//2 2//1 3//1", "f 1/-4 2/1 3/1",
                                  "f 1//0 2//1 3//1"])
def test_obj_texture_and_normal_indices_must_exist(tmp_path, face):
    path = tmp_path / "m.obj"
    path.write_text(f"v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\n\n{face}\n")
    from skincli.formats.obj import read_obj

    error = error_of(read_obj, path)
    assert error.code in ("MESH_INDEX_OOB", "MESH_SYNTAX") and error.finding.place == "line 9"


def test_an_obj_without_faces_is_an_error(tmp_path):
    path = tmp_path / "m.obj"
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    from skincli.formats.obj import read_obj

    assert error_of(read_obj, path).code == "MESH_EMPTY"


# read_obj reads a regular file with regexes and numpy (_read_regular) and any other with
# the line-by-line parser (_read_any): the two give the same mesh, bit for bit, and every
# error still comes from the full parser.

def assert_same_mesh(a: Mesh, b: Mesh):
    for name in ("vertices", "faces", "normals"):
        x, y = getattr(a, name), getattr(b, name)
        assert (x.dtype, x.shape, x.tobytes()) == (y.dtype, y.shape, y.tobytes()), name
    assert a.uv is b.uv is None and a.colors is b.colors is None and a.morphs is b.morphs is None
    assert [(g.start, g.stop, g.double_sided) for g in a.groups] == [
        (g.start, g.stop, g.double_sided) for g in b.groups]


def assert_fast_path_agrees(text: str):
    fast = _read_regular(text)
    assert fast is not None, "the fast path declined a regular file"
    assert_same_mesh(fast, _read_any(text, "m.obj"))


def test_obj_fast_path_reads_the_cat_as_the_full_parser_does():
    text = read_text(CAT / "cat.obj")
    assert_fast_path_agrees(text)
    assert_same_mesh(read_obj(CAT / "cat.obj"), _read_any(text, "m.obj"))


TETRA = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
VT = "vt 0 0\nvt 1 0\nvt 0 1\n"
REGULAR_OBJS = {
    "v": TETRA + "f 1 2 3\nf 1 3 4\nf 1 4 2\n",
    "v, vn lines unused": TETRA + "vn 0 0 1\nf 1 2 3\nf 1 3 4\n",
    "v/vt": TETRA + VT + "f 1/1 2/2 3/3\nf 1/1 3/3 4/2\n",
    "v//vn, one normal a vertex": TETRA + "vn 0 0 1\nvn 0 1 0\nvn 1 0 0\nvn 0 0 2\n"
                                  "f 1//1 2//2 3//3\nf 1//1 3//3 4//4\n",
    "v//vn, two normals on vertex 1": TETRA + "vn 0 0 1\nvn 0 1 0\nf 1//1 2//1 3//1\nf 1//2 3//2 4//2\n",
    "v//vn, a zero and an infinite normal": TETRA + "vn 0 0 0\nvn 1e999 0 0\n"
                                            "f 1//1 2//2 3//2\nf 1//1 3//2 4//2\n",
    "v/vt/vn": TETRA + VT + "vn 0 0 1\nf 1/1/1 2/2/1 3/3/1\nf 1/1/1 3/3/1 4/2/1\n",
    "comments, statements and blank lines": "# made by hand\nmtllib m.mtl\no thing\n\ng part one\n"
        "s off\nusemtl red # a comment\n  # indented\n\t\nl 1 2\np 3\nvt#\n" + TETRA + "#\no\n"
        "s 1\nf 1/1 2/1 3/1\n\n",
    "faces before vertices, leading zeros": "f 001 2 3\nf 1 03 4\n" + TETRA,
    "CRLF, tabs, exponents, no final newline": "v\t1e-3  +.5 5.\r\nv -0 1E+2 0.000 \r\n"
        "v 2.5e+10\t-7E-300 .25\r\nf 1 2 3\t\r\nf 3 2 1",
}


@pytest.mark.parametrize("text", REGULAR_OBJS.values(), ids=REGULAR_OBJS.keys())
def test_obj_fast_path_reads_regular_files_as_the_full_parser_does(text):
    assert_fast_path_agrees(text)


BASE = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvn 0 0 1\n"  # the next line is line 6
DECLINED_OBJS = {  # text, (code, place) of the full parser's error or None: it reads them
    "a quad": (BASE + "v 1 1 0\nf 1 2 4 3\n", None),
    "a negative index": (BASE + "f -3 -2 -1\n", None),
    "mixed corner forms": (BASE + "f 1//1 2//1 3//1\nf 1 2 3\n", None),
    "mixed forms in a face": (BASE + "f 1//1 2 3\n", None),
    "a comment after a face": (BASE + "f 1 2 3 # one\n", None),
    "an indented vertex": (" " + BASE + "f 1 2 3\n", None),
    "a fourth number": (BASE.replace("v 0 1 0", "v 0 1 0 1") + "f 1 2 3\n", None),
    "an unknown statement": (BASE + "curv 0 1 1 2\nf 1 2 3\n", None),
    "a line break in a comment": (BASE + "# note\x0bv 5 5 5\nf 1 2 3\n", None),
    "a lone carriage return": (BASE + "f 1 2 3\rf 3 2 1\n", None),
    "nan": (BASE.replace("v 1 0 0", "v nan 0 0") + "f 1 2 3\n", ("ACCESSOR_NON_FINITE", "line 2")),
    "inf": (BASE.replace("v 1 0 0", "v 0 -inf 0") + "f 1 2 3\n", ("ACCESSOR_NON_FINITE", "line 2")),
    "a number that overflows": (BASE.replace("v 1 0 0", "v 1e999 0 0") + "f 1 2 3\n",
                                ("ACCESSOR_NON_FINITE", "line 2")),
    "a number too large": (BASE.replace("v 1 0 0", "v 1e101 0 0") + "f 1 2 3\n",
                           ("ACCESSOR_NON_FINITE", "line 2")),
    "an underscore": (BASE.replace("v 1 0 0", "v 1_0 0 0") + "f 1 2 3\n", ("MESH_SYNTAX", "line 2")),
    "two numbers": (BASE.replace("v 1 0 0", "v 1 0") + "f 1 2 3\n", ("MESH_SYNTAX", "line 2")),
    "a vertex out of range": (BASE + "f 1 2 4\n", ("MESH_INDEX_OOB", "line 6")),
    "index 0": (BASE + "f 0 1 2\n", ("MESH_SYNTAX", "line 6")),
    "an 11-digit index": (BASE + "f 1 2 30000000000\n", ("MESH_SYNTAX", "line 6")),
    "a texture out of range": (BASE + "f 1/1 2/2 3/1\n", ("MESH_INDEX_OOB", "line 6")),
    "a normal out of range": (BASE + "f 1//1 2//1 3//2\n", ("MESH_INDEX_OOB", "line 6")),
    "no faces": (BASE, ("MESH_EMPTY", None)),
}


@pytest.mark.parametrize("text, error", DECLINED_OBJS.values(), ids=DECLINED_OBJS.keys())
def test_obj_fast_path_declines_irregular_files_and_errors_stay_the_full_parsers(tmp_path, text,
                                                                                 error):
    assert _read_regular(text) is None
    path = tmp_path / "m.obj"
    path.write_bytes(text.encode())
    if error is None:
        assert_same_mesh(read_obj(path), _read_any(text, path))
    else:
        got = error_of(read_obj, path)
        assert (got.code, got.finding.place) == error
        assert got.finding == error_of(_read_any, text, path).finding


def test_an_out_of_range_index_in_a_regular_obj_names_its_line(tmp_path):
    lines = read_text(CAT / "cat.obj").splitlines()
    line_no = max(i for i, line in enumerate(lines, start=1) if line.startswith("f "))
    lines[line_no - 1] = "f 1//1 2//2 99999//3"
    path = tmp_path / "m.obj"
    path.write_text("\n".join(lines) + "\n")
    error = error_of(read_obj, path)
    assert (error.code, error.finding.place) == ("MESH_INDEX_OOB", f"line {line_no}")
    assert error.finding.message == "face uses a vertex that does not exist (the file has 11356 v lines)"


CORNER_KINDS = {"1": ("v",), "1/1": ("v", "vt"), "1//1": ("v", "vn"), "1/1/1": ("v", "vt", "vn")}
SKIPPED_LINES = ["", "   ", "#", "# a comment", "\t# indented", "o thing", "o", "g a b", "s 1", "s off",
                 "usemtl red", "mtllib m.mtl", "l 1 2", "p 1", "vt", "vt 0.5 0.5 # uv"]
NUMBER_FORMS = [repr, "{:.3f}".format, "{:.6e}".format, "{:g}".format, "{:E}".format,
                lambda x: repr(x).replace("0.", ".", 1) if abs(x) < 1 else repr(x)]


@st.composite
def regular_objs(draw):
    """A random regular OBJ: triangles of one corner form over a few vertices, numbers
    written several ways, separators, skipped lines and line ends varied, lines shuffled."""
    form = draw(st.sampled_from(sorted(CORNER_KINDS)))
    counts = {kind: draw(st.integers(3 if kind == "v" else int(kind in CORNER_KINDS[form]), 6))
              for kind in ("v", "vt", "vn")}
    gap = draw(st.sampled_from([" ", "  ", "\t", " \t"]))
    coordinate = st.floats(-1e30, 1e30) | st.sampled_from([0.0, -0.0, 1.0, 0.5])

    def xyz(kind):
        return kind + gap + gap.join(draw(st.sampled_from(NUMBER_FORMS))(draw(coordinate))
                                     for _ in range(3))

    def corner():
        numbers = [str(draw(st.integers(1, counts[kind]))) for kind in CORNER_KINDS[form]]
        return "//".join(numbers) if form == "1//1" else "/".join(numbers)

    lines = [xyz("v") for _ in range(counts["v"])] + [xyz("vn") for _ in range(counts["vn"])]
    lines += ["vt 0 0"] * counts["vt"] + [
        "f" + gap + gap.join(corner() for _ in range(3)) for _ in range(draw(st.integers(1, 6)))]
    lines += draw(st.lists(st.sampled_from(SKIPPED_LINES), max_size=4))
    newline = draw(st.sampled_from(["\n", "\r\n"]))
    return newline.join(draw(st.permutations(lines))) + draw(st.sampled_from(["", newline]))


@given(regular_objs())
def test_obj_fast_path_agrees_with_the_full_parser_on_random_regular_files(text):
    assert_fast_path_agrees(text)


IRREGULAR_LINES = ["f 1 2 3 4", "f -1 -2 -3", "f 1 2 99", "f 0 1 2", "f 1/1 2/1 3/1",
                   "f 1//1 2//1 3//1", "f 1/1/1 2/1/1 3/1/1", "f 1 2 3", "f 1 2 3 # c", "v nan 0 0",
                   "v 1e999 0 0", "vn inf 0 0", "v 1 2", "v 1_0 0 0", " v 0 0 0", "v 0 0 0 1",
                   "v\u00a00 0 0", "# x\x0bv 0 0 0", "# x\u2028f 1 2 3", "vt", "curv 1 2"]


@given(regular_objs(), st.sampled_from(IRREGULAR_LINES), st.integers(0, 40), st.booleans())
def test_obj_fast_path_never_disagrees_with_the_full_parser(text, line, at, replace):
    lines = text.split("\n")
    lines[at % len(lines): at % len(lines) + replace] = [line]
    text = "\n".join(lines)
    fast = _read_regular(text)
    try:
        full = _read_any(text, "m.obj")
    except SkincliError:
        assert fast is None
    else:
        if fast is not None:
            assert_same_mesh(fast, full)


def test_inspect_json_lists_notes_with_their_severity(tmp_path, capsys):
    lines = ARM_SKEL.splitlines()
    joint_lines = [line for line in lines if line.startswith("joint ")]
    children_first = "\n".join([line for line in lines if not line.startswith("joint ")]
                               + joint_lines[::-1]) + "\n"
    folder = arm_with_anim(tmp_path, ARM_ANIM)
    (folder / "arm.skel").write_text(children_first)
    assert main(["inspect", "--check", "--json", str(folder)]) in (0, None)
    findings = json.loads(capsys.readouterr().out)["findings"]
    assert [(f["severity"], f["code"]) for f in findings] == [("note", "SKELETON_REORDERED")]
