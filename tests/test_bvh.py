"""BVH reader: the two shared fixtures against joint positions composed by hand from the
files' own numbers, per-joint channel orders against 4x4 matrices, line endings and
indentation, and one-line errors naming the line."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import skincli
from skincli.cli import main
from skincli.errors import SkincliError
from skincli.formats.bvh import read_bvh

# ---------------------------------------------------------------- independent reference


def rotation_matrix(axis, degrees):
    c, s = np.cos(np.radians(degrees)), np.sin(np.radians(degrees))
    m = np.eye(4)
    i, j = {"X": (1, 2), "Y": (2, 0), "Z": (0, 1)}[axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def translation_matrix(t):
    m = np.eye(4)
    m[:3, 3] = t
    return m


def parse_by_hand(path):
    """Joints straight from the file's lines: (names, parents, offsets, channels) and
    the frame lines' numbers. Plain Python, sharing nothing with the reader."""
    names, parents, offsets, channels, stack, last = [], [], [], [], [], None
    lines = path.read_text().splitlines()
    for number, line in enumerate(lines):
        words = line.split()
        if not words:
            continue
        if words[0] in ("ROOT", "JOINT", "End"):
            names.append(words[1] if words[0] != "End" else names[stack[-1]] + "_end")
            parents.append(stack[-1] if stack else -1)
            channels.append([])
            offsets.append(None)
            last = len(names) - 1
        elif words[0] == "{":
            stack.append(last)
        elif words[0] == "}":
            stack.pop()
        elif words[0] == "OFFSET":
            offsets[stack[-1]] = [float(w) for w in words[1:4]]
        elif words[0] == "CHANNELS":
            channels[stack[-1]] = words[2:]
        elif words[0] == "MOTION":
            frames = [[float(w) for w in row.split()] for row in lines[number + 3:] if row.strip()]
            return names, parents, offsets, channels, frames
    raise AssertionError("no MOTION")


def global_positions_by_hand(path, frame):
    """Every joint's world position at one frame: G_j = G_parent T(offset, position
    channels replacing their component) R(first listed) R(second) R(third)."""
    names, parents, offsets, channels, frames = parse_by_hand(path)
    values = iter(frames[frame])
    world = []
    for j, joint_channels in enumerate(channels):
        translation = list(offsets[j])
        rotation = np.eye(4)
        for channel in joint_channels:
            value = next(values)
            if channel.endswith("position"):
                translation["XYZ".index(channel[0])] = value
            else:
                rotation = rotation @ rotation_matrix(channel[0], value)
        local = translation_matrix(translation) @ rotation
        world.append(local if parents[j] < 0 else world[parents[j]] @ local)
    return names, np.array([m[:3, 3] for m in world])


# ---------------------------------------------------------------- shared fixtures

FIXTURES = [
    # file, joints with End Sites, End Sites, frames, frame time, frames checked by hand
    ("pybvh_bvh_example.bvh", 29, 5, 75, 0.033333, (0, 40, 74)),
    ("cmu_12_01_walk.bvh", 38, 7, 524, 0.0083333, (0, 301, 523)),
]


@pytest.mark.parametrize("name, joints, end_sites, frames, frame_time, checked", FIXTURES)
def test_shared_fixture(shared, name, joints, end_sites, frames, frame_time, checked):
    path = shared / "fixtures" / "bvh" / name
    rig = skincli.load(path)
    clip = rig.clip(0)
    assert rig.skeleton.joint_count == joints
    assert sum(n.endswith("_end") for n in rig.skeleton.names) == end_sites
    assert clip.frame_count == frames
    assert clip.fps == pytest.approx(1 / frame_time, rel=1e-12)
    assert clip.times[1] - clip.times[0] == pytest.approx(frame_time, rel=1e-9)
    assert clip.name == path.stem and rig.mesh is None and rig.skin is None
    for frame in checked:
        names, expected = global_positions_by_hand(path, frame)
        assert rig.skeleton.names == names
        pose = rig.sample(clip.times[frame])
        scale = np.ptp(expected, axis=0).max()
        np.testing.assert_allclose(pose.translations, expected, rtol=0, atol=1e-9 * scale)


def test_fixture_has_several_channel_orders(shared):
    """The pybvh file is the one that mixes orders; if it stopped doing so, the
    per-joint order would no longer be exercised by the fixture test."""
    _, _, _, channels, _ = parse_by_hand(shared / "fixtures" / "bvh" / "pybvh_bvh_example.bvh")
    orders = {"".join(c[0] for c in joint if c.endswith("rotation")) for joint in channels}
    assert {"XZY", "YZX", "ZYX"} <= orders


# ---------------------------------------------------------------- channel orders

TINY = """HIERARCHY
ROOT root
{
  OFFSET 0.5 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT upper
  {
    OFFSET 1 0 0
    CHANNELS 3 Xrotation Yrotation Zrotation
    JOINT lower
    {
      OFFSET 0 2 0
      CHANNELS 3 Yrotation Xposition Zrotation
      End Site
      {
        OFFSET 0 0 3
      }
    }
  }
}
MOTION
Frames: 2
Frame Time: .5
1 2 3 30 45 60 10 20 30 40 7 50
0 0 0 0 0 0 0 0 0 0 0 0
"""


def write(tmp_path, text, name="tiny.bvh", newline="\n"):
    path = tmp_path / name
    path.write_bytes(text.replace("\n", newline).encode())
    return path


def test_each_joint_has_its_own_rotation_order(tmp_path):
    rig = read_bvh(write(tmp_path, TINY))
    R, T = rotation_matrix, translation_matrix
    root = T([1, 2, 3]) @ R("Z", 30) @ R("X", 45) @ R("Y", 60)
    upper = root @ T([1, 0, 0]) @ R("X", 10) @ R("Y", 20) @ R("Z", 30)
    lower = upper @ T([7, 2, 0]) @ R("Y", 40) @ R("Z", 50)  # Xposition replaces offset x
    tip = lower @ T([0, 0, 3])
    expected = np.array([m[:3, 3] for m in (root, upper, lower, tip)])
    pose = rig.sample(0.0)
    np.testing.assert_allclose(pose.translations, expected, atol=1e-12)
    np.testing.assert_allclose(pose.matrices[2], lower, atol=1e-12)
    # The same angles in the other orders land elsewhere, so order really matters here.
    wrong = root @ T([1, 0, 0]) @ R("Z", 30) @ R("Y", 20) @ R("X", 10) @ T([7, 2, 0])
    assert np.linalg.norm(wrong[:3, 3] - expected[2]) > 0.1


def test_rest_pose_is_offsets_and_end_sites_are_leaves(tmp_path):
    rig = read_bvh(write(tmp_path, TINY))
    assert rig.skeleton.names == ["root", "upper", "lower", "lower_end"]
    assert rig.skeleton.parents.tolist() == [-1, 0, 1, 2]
    np.testing.assert_array_equal(rig.skeleton.rest_translations,
                                  [[0.5, 0, 0], [1, 0, 0], [0, 2, 0], [0, 0, 3]])
    clip = rig.clip("tiny")
    np.testing.assert_array_equal(clip.times, [0.0, 0.5])
    assert clip.fps == 2.0


def test_tabs_crlf_and_lone_cr_read_the_same(tmp_path):
    reference = read_bvh(write(tmp_path, TINY)).clip(0)
    for newline in ("\r\n", "\r"):
        text = TINY.replace("  ", "\t")
        clip = read_bvh(write(tmp_path, text, "other.bvh", newline)).clip(0)
        np.testing.assert_array_equal(clip.translations, reference.translations)
        np.testing.assert_array_equal(clip.rotations, reference.rotations)


def test_zero_frames_gives_a_rig_without_clips(tmp_path):
    text = TINY.split("Frames:")[0] + "Frames: 0\nFrame Time: 0.1\n"
    rig = read_bvh(write(tmp_path, text))
    assert rig.animations == [] and rig.skeleton.joint_count == 4


def test_duplicate_joint_names_are_renamed_with_a_warning(tmp_path):
    rig = read_bvh(write(tmp_path, TINY.replace("JOINT lower", "JOINT upper")))
    assert rig.skeleton.names[:3] == ["root", "upper", "upper2"]
    assert [f.code for f in rig.findings] == ["BVH_DUPLICATE_JOINT"]


# ---------------------------------------------------------------- errors


def line_of(text, fragment):
    return next(n for n, line in enumerate(text.split("\n"), 1) if fragment in line)


FRAME0 = "1 2 3 30 45 60 10 20 30 40 7 50"
ERRORS = [
    # (what, replace this, with this, code, line containing)
    ("no hierarchy", "HIERARCHY", "HIERARCH", "BVH_MISSING_HIERARCHY", "HIERARCH"),
    ("unknown channel", "Xrotation Yrotation Zrotation", "Xrotation Yrotation Wrotation",
     "BVH_UNKNOWN_CHANNEL", "Wrotation"),
    ("channel count", "CHANNELS 3 Xrotation", "CHANNELS 4 Xrotation", "BVH_CHANNEL_COUNT",
     "CHANNELS 4"),
    ("extra brace", "    }\n  }\n}", "    }\n  }\n}\n}", "BVH_UNBALANCED_BRACES", None),
    ("missing brace", "      }\n    }\n", "      }\n", "BVH_UNBALANCED_BRACES", "MOTION"),
    ("too few values", FRAME0, FRAME0.rsplit(" ", 1)[0], "BVH_FRAME_VALUES", "1 2 3 30"),
    ("too many values", FRAME0, FRAME0 + " 9", "BVH_FRAME_VALUES", "1 2 3 30"),
    ("not a number", FRAME0, FRAME0.replace("45", "4x5"), "FILE_SYNTAX", "4x5"),
    ("nan", FRAME0, FRAME0.replace("45", "nan"), "ACCESSOR_NON_FINITE", "nan"),
    ("zero frame time", "Frame Time: .5", "Frame Time: 0", "BVH_FRAME_TIME", "Frame Time"),
    ("negative frame time", "Frame Time: .5", "Frame Time: -0.1", "BVH_FRAME_TIME", "Frame Time"),
    ("frame time text", "Frame Time: .5", "Frame Time: fast", "FILE_SYNTAX", "Frame Time"),
    ("more frames declared", "Frames: 2", "Frames: 3", "BVH_FRAME_COUNT", "0 0 0 0"),
    ("fewer frames declared", "Frames: 2", "Frames: 1", "BVH_FRAME_COUNT", "0 0 0 0"),
    ("huge frame count", "Frames: 2", "Frames: 1000000000", "FILE_SIZE_LIMIT", "Frames:"),
    ("short offset", "OFFSET 1 0 0", "OFFSET 1 0", "BVH_SYNTAX", "OFFSET 1 0"),
    ("unknown keyword", "OFFSET 1 0 0", "OFSET 1 0 0", "BVH_SYNTAX", "OFSET"),
    ("no frames header", "Frames: 2", "Frame 2", "BVH_SYNTAX", "Frame 2"),
]


@pytest.mark.parametrize("what, old, new, code, fragment", ERRORS, ids=[e[0] for e in ERRORS])
@pytest.mark.parametrize("newline", ["\n", "\r\n"])
def test_bad_files_name_code_and_line(tmp_path, what, old, new, code, fragment, newline):
    assert old in TINY
    text = TINY.replace(old, new, 1)
    path = write(tmp_path, text, newline=newline)
    with pytest.raises(SkincliError) as caught:
        read_bvh(path)
    assert caught.value.code == code
    assert caught.value.finding.file == str(path)
    if fragment is None:  # the extra brace: the last '}' of the file
        expected_line = next(n for n, line in enumerate(text.split("\n"), 1)
                             if n > 1 and line == "}" and text.split("\n")[n - 2] == "}")
    else:
        expected_line = line_of(text, fragment)
    assert caught.value.finding.place == f"line {expected_line}"


def test_missing_motion(tmp_path):
    path = write(tmp_path, TINY.split("MOTION")[0])
    with pytest.raises(SkincliError) as caught:
        read_bvh(path)
    assert caught.value.code == "BVH_MISSING_MOTION"


@pytest.mark.parametrize("data", [b"", b"\x00\x01binary", b"MOTION\nFrames: 1\n"])
def test_empty_binary_or_headless_files_are_refused(tmp_path, data):
    path = tmp_path / "bad.bvh"
    path.write_bytes(data)
    with pytest.raises(SkincliError):
        read_bvh(path)


def test_cli_prints_one_line_and_writes_nothing(tmp_path, capsys):
    bad = write(tmp_path, TINY.replace("Zrotation\n", "Qrotation\n", 1))
    out = tmp_path / "out.npz"
    assert main(["export", str(bad), "-o", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err == [f"skincli: error: {bad}:line {line_of(bad.read_text(), 'Qrotation')}: "
                   "unknown channel 'Qrotation': expected X/Y/Z followed by 'position' or "
                   "'rotation'"]
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


def test_several_roots_and_braces_on_the_declaration_line(tmp_path):
    text = ("HIERARCHY\nROOT a {\n OFFSET 1 0 0\n CHANNELS 1 Zrotation\n}\n"
            "ROOT b\n{\n OFFSET 0 1 0\n CHANNELS 1 Yposition\n End Site {\n  OFFSET 0 0 1\n }\n}\n"
            "MOTION\nFrames: 1\nFrame Time: 0.1\n90 5\n")
    rig = read_bvh(write(tmp_path, text))
    assert rig.skeleton.names == ["a", "b", "b_end"]
    assert rig.skeleton.parents.tolist() == [-1, -1, 1]
    np.testing.assert_allclose(rig.sample(0.0).translations, [[1, 0, 0], [0, 5, 0], [0, 5, 1]],
                               atol=1e-12)


# ---------------------------------------------------------------- fuzzing

WORDS = ["nan", "inf", "-1", "1e999", "0", "99999999999999999999", "{", "}", "End", "x", "²", ""]


@st.composite
def mutated_tiny(draw):
    data = bytearray(TINY.encode())
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["flip", "truncate", "word", "delete_line"]))
        if kind == "flip" and data:
            # Mostly printable bytes, so flips reach past the UTF-8 check into the parser.
            data[draw(st.integers(0, len(data) - 1))] = draw(st.one_of(st.integers(32, 126),
                                                                       st.integers(0, 255)))
        elif kind == "truncate":
            data = data[:draw(st.integers(0, len(data)))]
        elif kind == "word":
            words = data.split(b" ")
            words[draw(st.integers(0, len(words) - 1))] = draw(st.sampled_from(WORDS)).encode()
            data = bytearray(b" ".join(words))
        elif kind == "delete_line":
            lines = data.split(b"\n")
            del lines[draw(st.integers(0, len(lines) - 1))]
            data = bytearray(b"\n".join(lines))
    return bytes(data)


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=mutated_tiny())
def test_mutated_files_fail_only_with_skincli_errors(tmp_path, data):
    path = tmp_path / "fuzz.bvh"
    path.write_bytes(data)
    try:
        rig = read_bvh(path)
    except SkincliError as error:
        assert error.finding.file == str(path) and "\n" not in str(error)
        return
    for clip in rig.animations:
        assert np.all(np.isfinite(clip.translations)) and np.all(np.isfinite(clip.rotations))
        np.testing.assert_allclose(np.linalg.norm(clip.rotations, axis=-1), 1.0, atol=1e-9)
