"""Native rig files: round trips, reordering, and one-line errors with line numbers."""

import numpy as np
import pytest

import skincli
from skincli.errors import SkincliError
from skincli.formats.native import read_skeleton, save_rig
from tests.conftest import ARM


def test_round_trip_is_exact(arm_rig, tmp_path):
    save_rig(arm_rig, tmp_path, "copy")
    again = skincli.load(tmp_path)
    assert again.skeleton.names == arm_rig.skeleton.names
    times = np.linspace(0, 1, 7)
    np.testing.assert_array_equal(again.deform(again.sample(times)),
                                  arm_rig.deform(arm_rig.sample(times)))
    for name in ("copy.skel", "copy.anim", "copy.weights", "copy.obj"):
        assert (tmp_path / name).read_bytes() == (ARM / name.replace("copy", "arm")).read_bytes()


def test_parts_named_one_by_one(arm_rig):
    rig = skincli.load(mesh=ARM / "arm.obj", skeleton=ARM / "arm.skel",
                       animations=[ARM / "arm.anim"], weights=ARM / "arm.weights")
    np.testing.assert_array_equal(rig.deform(rig.sample(0.3)), arm_rig.deform(arm_rig.sample(0.3)))


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_children_listed_first_are_reordered(tmp_path):
    path = write(tmp_path, "s.skel", "skincli-skeleton 1\njoints 3\n"
                 "joint tip mid 0 -2 0 0 0 0 1\njoint mid root 0 -1 0 0 0 0 1\n"
                 "joint root - 0 0 0 0 0 0 1\n")
    skeleton, inverse_bind = read_skeleton(path)
    assert skeleton.names == ["root", "mid", "tip"]
    assert skeleton.parents.tolist() == [-1, 0, 1]
    np.testing.assert_allclose(skeleton.rest_translations, [[0, 0, 0], [0, 1, 0], [0, 1, 0]], atol=1e-12)
    np.testing.assert_allclose(inverse_bind[2][:3, 3], [0, -2, 0])


@pytest.mark.parametrize("body, code, where", [
    ("joints 2\njoint a b 0 0 0 0 0 0 1\njoint b a 0 0 0 0 0 0 1\n", "SKELETON_CYCLE", None),
    ("joints 1\njoint a - 0 0 0 0 0 0 0\n", "QUATERNION_ZERO", "line 3"),
    ("joints 1\njoint a - 0 0 x 0 0 0 1\n", "FILE_SYNTAX", "line 3"),
    ("joints 2\njoint a - 0 0 0 0 0 0 1\n", "FILE_TRUNCATED", "line 3"),
    ("joints 1\njoint a zz 0 0 0 0 0 0 1\n", "SKELETON_UNKNOWN_PARENT", "line 3"),
    ("joints 99999999\n", "FILE_SIZE_LIMIT", "line 2"),
])
def test_bad_skeletons_name_the_line(tmp_path, body, code, where):
    path = write(tmp_path, "bad.skel", "skincli-skeleton 1\n" + body)
    with pytest.raises(SkincliError) as error:
        read_skeleton(path)
    assert error.value.code == code
    assert error.value.finding.place == where
    assert str(path) in str(error.value) and "\n" not in str(error.value)


def test_weights_off_one_are_renormalized_with_a_warning(tmp_path):
    for name in ("arm.skel", "arm.obj", "arm.anim"):
        (tmp_path / name).write_bytes((ARM / name).read_bytes())
    lines = (ARM / "arm.weights").read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("influences")) + 1
    lines[first] = "0 0.5 1 0.25 2 0.25".replace("0.25", "0.5")
    (tmp_path / "arm.weights").write_text("\n".join(lines) + "\n")
    rig = skincli.load(tmp_path)
    np.testing.assert_allclose(rig.skin.weights.sum(axis=1), 1.0)
    assert [f.code for f in rig.findings] == ["ACCESSOR_WEIGHTS_NON_NORMALIZED"]
    assert rig.findings[0].place == f"line {first + 1}, vertex 0"


def test_weights_for_the_wrong_vertex_count(tmp_path):
    for name in ("arm.skel", "arm.anim", "arm.weights"):
        (tmp_path / name).write_bytes((ARM / name).read_bytes())
    write(tmp_path, "arm.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    with pytest.raises(SkincliError, match="SKIN_VERTEX_COUNT_MISMATCH|52 vertices") as error:
        skincli.load(tmp_path)
    assert error.value.code == "SKIN_VERTEX_COUNT_MISMATCH"


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(SkincliError, match="no such file"):
        skincli.load(tmp_path / "nothing.bvh")
    path = tmp_path / "garbage.skel"
    path.write_bytes(b"\x00\x01\x02garbage")
    with pytest.raises(SkincliError, match="binary"):
        read_skeleton(path)
