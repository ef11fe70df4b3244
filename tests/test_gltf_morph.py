"""glTF morph targets (glTF 2.0, 3.7.2.2 and 3.11): files written here with the tests'
own glTF builder, each compared with the blend computed by hand, bind + Σ w_m offset_m,
moved by plain 4x4 matrices (tests/helpers.py), never with skincli's sampling or
skinning code. Weights from mesh.weights, node.weights and animated weights channels
(LINEAR, STEP, CUBICSPLINE); sparse and quantized accessors; meshes used by two nodes;
the GLB writer's round trip; export and inspect."""

from __future__ import annotations

import json
import struct

import numpy as np
import pytest

from skincli.cli import main
from skincli.errors import SkincliError
from skincli.formats.gltf import read_gltf, write_glb
from tests.helpers import trs_matrix
from tests.test_gltf import FLOAT, SHORT, UBYTE, USHORT, Builder, codes, expect_error, hermite

TRIANGLE = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
# Target 0 moves vertex 0 along x, target 1 lifts vertex 1 in z (and tilts its normal).
OFFSETS = np.array([[[1, 0, 0], [0, 0, 0], [0, 0, 0]],
                    [[0, 0, 0], [0, 0, 2], [0, 0, 0]]], float)
NORMAL_OFFSETS = np.array([[[0, 0, 0]] * 3, [[0, 0, 0], [1, 0, 0], [0, 0, 0]]], float)
NORMALS = np.tile([0, 0, 1.0], (3, 1))
KEY_TIMES = [0.0, 1.0, 2.0]
KEY_WEIGHTS = np.array([[0.0, 0.0], [1.0, 0.5], [0.25, 1.0]])
TANGENTS_IN = np.array([[9.0, 9.0], [0.5, -1.0], [2.0, 0.0]])  # the first is never used
TANGENTS_OUT = np.array([[1.5, 0.25], [-2.0, 1.0], [9.0, 9.0]])  # the last is never used


def apply(matrix, points):
    return np.asarray(points, float) @ matrix[:3, :3].T + matrix[:3, 3]


def blend(weights, offsets=OFFSETS, base=TRIANGLE):
    """bind + Σ_m w_m offset_m, for weights (..., M): the spec's formula, written out."""
    weights = np.asarray(weights, float)
    result = np.broadcast_to(base, weights.shape[:-1] + base.shape).copy()
    for m in range(offsets.shape[0]):
        result += weights[..., m, None, None] * offsets[m]
    return result


def add_targets(b, mesh, offsets=OFFSETS, normals=None, names=None, weights=None):
    primitive = b.doc["meshes"][mesh]["primitives"][0]
    targets = []
    for m in range(len(offsets)):
        target = {"POSITION": b.accessor(offsets[m])}
        if normals is not None:
            target["NORMAL"] = b.accessor(normals[m])
        targets.append(target)
    primitive["targets"] = targets
    if names is not None:
        b.doc["meshes"][mesh]["extras"] = {"targetNames": names}
    if weights is not None:
        b.doc["meshes"][mesh]["weights"] = weights


def cubic_output(values, tangents_in=TANGENTS_IN, tangents_out=TANGENTS_OUT):
    """CUBICSPLINE weights: per key every target's in-tangent, value, out-tangent."""
    return np.stack([tangents_in, values, tangents_out], axis=1).ravel()


def weights_by_hand(times, mode):
    """The weight curves of KEY_WEIGHTS at ``times`` as glTF defines each mode; times
    outside the keys hold the ends."""
    t = np.clip(times, 0.0, 2.0)[:, None]
    k = np.minimum(np.floor(t[:, 0]).astype(int), 1)
    a, b, u = KEY_WEIGHTS[k], KEY_WEIGHTS[k + 1], t - k[:, None]
    if mode == "LINEAR":
        return a + (b - a) * u
    if mode == "STEP":
        return np.where(t >= 2.0, KEY_WEIGHTS[2], np.where(u >= 1.0, b, a))
    return hermite(t, k[:, None], k[:, None] + 1.0, a, TANGENTS_OUT[k], b, TANGENTS_IN[k + 1])


# ---------------------------------------------------------------- a skinned, animated case


def skinned_morph_file(tmp_path, mode="LINEAR", name="morph.glb"):
    """A triangle bound with weight 1 to a joint 1 up the y axis that turns about z by
    0 -> 90° over 0..2 s; two targets (normals too) whose weights the mode animates."""
    b = Builder()
    bone = b.node(name="bone", translation=[0, 1, 0])
    mesh = b.mesh(TRIANGLE, [[0, 1, 2]], NORMAL=b.accessor(NORMALS),
                  JOINTS_0=b.accessor([[0, 0, 0, 0]] * 3, UBYTE),
                  WEIGHTS_0=b.accessor([[1, 0, 0, 0]] * 3))
    add_targets(b, mesh, normals=NORMAL_OFFSETS, names=["slide", "lift"])
    b.doc["skins"] = [{"joints": [bone], "inverseBindMatrices":
                       b.matrices([np.linalg.inv(trs_matrix([0, 1, 0], [0, 0, 0, 1]))])}]
    node = b.node(name="body", mesh=mesh, skin=0)
    half = np.sqrt(0.5)
    output = cubic_output(KEY_WEIGHTS) if mode == "CUBICSPLINE" else KEY_WEIGHTS.ravel()
    b.animation([(bone, "rotation", [0.0, 2.0], [[0, 0, 0, 1], [0, 0, half, half]], "LINEAR"),
                 (node, "weights", KEY_TIMES, output, mode)])
    return b.glb(tmp_path / name)


def skinned_by_hand(times, weights):
    """Skin matrix G(t) B^-1 = T(0,1,0) Rz(45° t) T(0,-1,0) applied to the blend, and
    the blended normals, renormalized, turned by Rz."""
    positions, normals = [], []
    for t, w in zip(times, weights):
        angle = np.pi / 4 * np.clip(t, 0.0, 2.0)
        rotation = [0, 0, np.sin(angle / 2), np.cos(angle / 2)]
        skin = trs_matrix([0, 1, 0], rotation) @ np.linalg.inv(trs_matrix([0, 1, 0], [0, 0, 0, 1]))
        positions.append(apply(skin, blend(w)))
        n = blend(w, NORMAL_OFFSETS, NORMALS)
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        normals.append(n @ skin[:3, :3].T)
    return np.array(positions), np.array(normals)


TIMES = np.array([-0.5, 0.0, 0.3, 0.5, 1.0, 1.2, 1.75, 2.0, 2.5])


@pytest.mark.parametrize("mode", ["LINEAR", "STEP", "CUBICSPLINE"])
@pytest.mark.parametrize("method", ["lbs", "dqs", "cor"])
def test_animated_weights_blend_before_skinning(tmp_path, mode, method):
    rig = read_gltf(skinned_morph_file(tmp_path, mode))
    assert rig.findings == []
    weights = weights_by_hand(TIMES, mode)
    pose = rig.sample(TIMES)
    np.testing.assert_allclose(pose.morph_weights, weights, atol=1e-6)
    positions, normals = rig.deform(pose, method=method, normals=True)
    expected_positions, expected_normals = skinned_by_hand(TIMES, weights)
    np.testing.assert_allclose(positions, expected_positions, atol=1e-6)
    np.testing.assert_allclose(normals, expected_normals, atol=1e-6)


def test_cubic_weights_between_inserted_union_keys(tmp_path):
    """A rotation keyed at 0.5 and 1.5 s splits the weights' cubic segments: the curve
    sampled must still be the file's Hermite."""
    b = Builder()
    node = b.node(name="m", mesh=b.mesh(TRIANGLE, [[0, 1, 2]]))
    add_targets(b, 0)
    b.animation([(node, "weights", KEY_TIMES, cubic_output(KEY_WEIGHTS), "CUBICSPLINE"),
                 (node, "rotation", [0.5, 1.5], [[0, 0, 0, 1]] * 2, "STEP")])
    rig = read_gltf(b.glb(tmp_path / "split.glb"))
    np.testing.assert_allclose(rig.clip(0).times, [0.0, 0.5, 1.0, 1.5, 2.0])
    times = np.linspace(-0.25, 2.25, 51)
    np.testing.assert_allclose(rig.sample(times).morph_weights,
                               weights_by_hand(times, "CUBICSPLINE"), atol=1e-6)


# ---------------------------------------------------------------- default weights, instancing


def test_defaults_come_from_mesh_weights_and_node_weights_override_them(tmp_path):
    """One mesh used by two nodes: node "plain" uses mesh.weights, node "own" its
    node.weights; each gets its own run of targets, in node-index order."""
    b = Builder()
    mesh = b.mesh(TRIANGLE, [[0, 1, 2]])
    add_targets(b, mesh, names=["slide", "lift"], weights=[0.5, 0.25])
    b.node(name="plain", mesh=mesh, translation=[0, 0, 5])
    b.node(name="own", mesh=mesh, translation=[3, 0, 0], weights=[1.0, -0.5])
    rig = read_gltf(b.glb(tmp_path / "instances.glb"))
    morphs = rig.mesh.morphs
    assert morphs.names == ["slide", "lift", "slide", "lift"]
    np.testing.assert_array_equal(morphs.defaults, [0.5, 0.25, 1.0, -0.5])
    expected = np.concatenate([blend([0.5, 0.25]) + [0, 0, 5], blend([1.0, -0.5]) + [3, 0, 0]])
    np.testing.assert_allclose(rig.deform(rig.rest_pose()), expected, atol=1e-12)


def test_a_weights_channel_animates_its_own_node_only(tmp_path):
    """Two nodes, two meshes with their own targets: the Mesh's targets are the
    concatenation, and the channel of node "b" moves b's slice; a's keep its defaults."""
    b = Builder()
    first = b.mesh(TRIANGLE, [[0, 1, 2]])
    add_targets(b, first, weights=[0.5, 0.0])
    second = b.mesh(TRIANGLE + [0, 0, 1], [[0, 1, 2]])
    add_targets(b, second, OFFSETS[:1] * 3)
    b.node(name="a", mesh=first)
    node_b = b.node(name="b", mesh=second)
    b.animation([(node_b, "weights", [0.0, 1.0], [0.0, 1.0], "LINEAR")])
    rig = read_gltf(b.glb(tmp_path / "two.glb"))
    assert rig.mesh.morphs.count == 3 and rig.findings == []
    times = np.array([0.0, 0.25, 1.0])
    got = rig.deform(rig.sample(times))
    for t, frame in zip(times, got):
        np.testing.assert_allclose(frame[:3], blend([0.5, 0.0]), atol=1e-12)
        np.testing.assert_allclose(frame[3:], blend([t], OFFSETS[:1] * 3, TRIANGLE + [0, 0, 1]),
                                   atol=1e-7)


def test_a_clip_without_weights_channels_keeps_the_defaults(tmp_path):
    b = Builder()
    node = b.node(name="m", mesh=b.mesh(TRIANGLE, [[0, 1, 2]]), weights=[0.25, 1.0])
    add_targets(b, 0)
    b.animation([(node, "translation", [0.0, 1.0], [[0, 0, 0], [0, 2, 0]], "LINEAR")])
    rig = read_gltf(b.glb(tmp_path / "held.glb"))
    assert rig.clip(0).morph_weights is None
    np.testing.assert_allclose(rig.deform(rig.sample(0.5)), blend([0.25, 1.0]) + [0, 1, 0],
                               atol=1e-7)


# ---------------------------------------------------------------- accessor forms


def sparse_accessor(b, count, indices, values):
    """A VEC3 float accessor without a bufferView (zeros) but for ``values`` at ``indices``."""
    index_view = b.view(np.asarray(indices, "<u2").tobytes())
    value_view = b.view(np.asarray(values, "<f4").tobytes())
    b.doc["accessors"].append({"componentType": FLOAT, "count": count, "type": "VEC3",
                               "sparse": {"count": len(indices),
                                          "indices": {"bufferView": index_view,
                                                      "componentType": USHORT},
                                          "values": {"bufferView": value_view}}})
    return len(b.doc["accessors"]) - 1


def test_sparse_and_quantized_offsets_and_weights(tmp_path):
    """Target 0 sparse (vertex 2 only), target 1 a normalized SHORT accessor
    (KHR_mesh_quantization: c / 32767), weights animated as normalized UNSIGNED_BYTE."""
    b = Builder()
    node = b.node(name="m", mesh=b.mesh(TRIANGLE, [[0, 1, 2]]))
    stored = np.array([[0, 0, 0], [16384, -32767, 0], [0, 0, 0]])
    b.doc["meshes"][0]["primitives"][0]["targets"] = [
        {"POSITION": sparse_accessor(b, 3, [2], [[0.5, 0.5, 0.5]])},
        {"POSITION": b.accessor(stored, SHORT, normalized=True)}]
    keys = b.accessor(np.array([[0, 255], [255, 51]]).ravel(), UBYTE, normalized=True)
    b.doc["animations"] = [{"samplers": [{"input": b.accessor(np.array([0.0, 1.0])),
                                          "output": keys}],
                            "channels": [{"sampler": 0, "target": {"node": node, "path": "weights"}}]}]
    rig = read_gltf(b.glb(tmp_path / "forms.glb"))
    offsets = np.array([[[0, 0, 0], [0, 0, 0], [0.5, 0.5, 0.5]], stored / 32767])
    assert rig.mesh.morphs.vertices.tolist() == [1, 2]  # vertex 0 moves in no target
    for t in (0.0, 0.5, 1.0):
        weights = (1 - t) * np.array([0, 1.0]) + t * np.array([1.0, 51 / 255])
        np.testing.assert_allclose(rig.deform(rig.sample(t)), blend(weights, offsets), atol=1e-12)


# ---------------------------------------------------------------- problems


def simple_morph_builder():
    b = Builder()
    node = b.node(name="m", mesh=b.mesh(TRIANGLE, [[0, 1, 2]]))
    add_targets(b, 0)
    return b, node


def test_bad_morph_data_is_named(tmp_path):
    b, node = simple_morph_builder()
    b.doc["nodes"][node]["weights"] = [1.0]
    expect_error(b.glb(tmp_path / "node_weights.glb"), "NODE_WEIGHTS_INVALID")

    b, node = simple_morph_builder()
    b.animation([(node, "weights", [0.0, 1.0], [0.0, 1.0, 0.5], "LINEAR")])  # 3 for 2 x 2
    error = expect_error(b.glb(tmp_path / "count.glb"), "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT")
    assert error.finding.place == "animation 0 sampler 0" and "needs 2 per key" in str(error)

    b, _ = simple_morph_builder()
    b.doc["meshes"][0]["primitives"][0]["targets"][1]["POSITION"] = b.accessor(OFFSETS[1][:2])
    expect_error(b.glb(tmp_path / "short.glb"), "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT")


def test_names_that_do_not_fit_are_numbered_with_a_warning(tmp_path):
    b, _ = simple_morph_builder()
    b.doc["meshes"][0]["extras"] = {"targetNames": ["only one"]}
    rig = read_gltf(b.glb(tmp_path / "names.glb"))
    assert rig.mesh.morphs.names == ["target0", "target1"]
    assert codes(rig) == ["MESH_TARGET_NAMES_INVALID"]


def test_weights_of_a_mesh_without_targets_are_ignored_with_a_warning(tmp_path):
    b = Builder()
    b.node(name="m", mesh=b.mesh(TRIANGLE, [[0, 1, 2]]), weights=[0.5])
    rig = read_gltf(b.glb(tmp_path / "no_targets.glb"))
    assert rig.mesh.morphs is None and codes(rig) == ["NODE_WEIGHTS_INVALID"]


def test_targets_times_vertices_are_refused_before_the_offsets_are_allocated(tmp_path, monkeypatch):
    """With the limit lowered to 5 offsets: 2 targets x 3 moved vertices is refused."""
    from skincli.formats.gltf import morphs

    monkeypatch.setattr(morphs, "MAX_MORPH_VALUES", 5)
    b, _ = simple_morph_builder()
    b.doc["meshes"][0]["primitives"][0]["targets"][0]["POSITION"] = b.accessor(np.ones((3, 3)))
    error = expect_error(b.glb(tmp_path / "big.glb"), "FILE_SIZE_LIMIT")
    assert error.finding.place == "mesh 0" and "2 morph targets x 3" in str(error)
    monkeypatch.setattr(morphs, "MAX_MORPH_VALUES", 6)
    assert read_gltf(tmp_path / "big.glb").mesh.morphs.count == 2


# ---------------------------------------------------------------- the GLB writer


@pytest.mark.parametrize("mode", ["LINEAR", "STEP", "CUBICSPLINE"])
def test_written_glb_reads_back_with_its_targets_weights_and_channel(tmp_path, mode):
    rig = read_gltf(skinned_morph_file(tmp_path, mode))
    write_glb(rig, tmp_path / "copy.glb")
    again = read_gltf(tmp_path / "copy.glb")
    assert again.findings == []
    assert again.mesh.morphs.names == ["slide", "lift"]
    np.testing.assert_array_equal(again.mesh.morphs.defaults, [0.0, 0.0])
    times = np.linspace(-0.5, 2.5, 31)
    np.testing.assert_allclose(again.deform(again.sample(times)), rig.deform(rig.sample(times)),
                               atol=1e-6)  # float32 keys
    document = json.loads(_json_chunk(tmp_path / "copy.glb"))
    mesh = document["meshes"][0]
    assert mesh["extras"]["targetNames"] == ["slide", "lift"] and mesh["weights"] == [0, 0]
    assert all(set(t) == {"POSITION", "NORMAL"} for t in mesh["primitives"][0]["targets"])
    samplers = document["animations"][0]["samplers"]
    channels = [c for c in document["animations"][0]["channels"] if c["target"]["path"] == "weights"]
    assert len(channels) == 1 and document["nodes"][channels[0]["target"]["node"]]["mesh"] == 0
    assert samplers[channels[0]["sampler"]]["interpolation"] == mode


def _json_chunk(path) -> str:
    data = path.read_bytes()
    length = struct.unpack_from("<I", data, 12)[0]
    return data[20:20 + length].decode()


def test_mixed_linear_and_cubic_targets_are_written_as_one_cubic_channel(tmp_path):
    """Two nodes, one animated LINEAR and one CUBICSPLINE: glTF's one channel on the
    written mesh node is cubic, a straight segment being a cubic with the chord's slope."""
    b = Builder()
    for offset in (0, 5):
        node = b.node(name=f"m{offset}", mesh=b.mesh(TRIANGLE + offset, [[0, 1, 2]]))
        add_targets(b, len(b.doc["meshes"]) - 1)
    b.animation([(0, "weights", KEY_TIMES, KEY_WEIGHTS.ravel(), "LINEAR"),
                 (node, "weights", KEY_TIMES, cubic_output(KEY_WEIGHTS), "CUBICSPLINE")])
    rig = read_gltf(b.glb(tmp_path / "mixed.glb"))
    write_glb(rig, tmp_path / "copy.glb")
    again = read_gltf(tmp_path / "copy.glb")
    times = np.linspace(0, 2, 41)
    expected = np.concatenate([weights_by_hand(times, "LINEAR"), weights_by_hand(times, "CUBICSPLINE")],
                              axis=1)
    np.testing.assert_allclose(again.sample(times).morph_weights, expected, atol=1e-6)


def test_mixed_step_and_linear_targets_cannot_be_written(tmp_path):
    b = Builder()
    for offset in (0, 5):
        node = b.node(name=f"m{offset}", mesh=b.mesh(TRIANGLE + offset, [[0, 1, 2]]))
        add_targets(b, len(b.doc["meshes"]) - 1)
    b.animation([(0, "weights", KEY_TIMES, KEY_WEIGHTS.ravel(), "LINEAR"),
                 (node, "weights", KEY_TIMES, KEY_WEIGHTS.ravel(), "STEP")])
    rig = read_gltf(b.glb(tmp_path / "mixed.glb"))
    with pytest.raises(SkincliError) as caught:
        write_glb(rig, tmp_path / "copy.glb")
    assert caught.value.code == "ANIMATION_MIXED_MORPH_INTERPOLATION"
    assert not (tmp_path / "copy.glb").exists()


# ---------------------------------------------------------------- commands


def test_export_writes_the_morphed_skinned_vertices(tmp_path, capsys):
    path = skinned_morph_file(tmp_path, "LINEAR")
    times = [0.0, 0.5, 1.25, 2.0]
    out = tmp_path / "out.npz"
    assert main(["export", str(path), "--times", ",".join(map(str, times)), "-o", str(out)]) in (0, None)
    with np.load(out) as exported:
        positions = exported["positions"]
    expected, _ = skinned_by_hand(np.array(times), weights_by_hand(np.array(times), "LINEAR"))
    np.testing.assert_allclose(positions, expected, atol=1e-6)


def test_obj_export_of_the_default_pose_uses_the_default_weights(tmp_path, capsys):
    b = Builder()
    b.node(name="m", mesh=b.mesh(TRIANGLE, [[0, 1, 2]]), weights=[1.0, 0.5])
    add_targets(b, 0)
    out = tmp_path / "pose.obj"
    assert main(["export", str(b.glb(tmp_path / "still.glb")), "-o", str(out)]) in (0, None)
    vertices = [list(map(float, line.split()[1:4])) for line in out.read_text().splitlines()
                if line.startswith("v ")]
    np.testing.assert_allclose(vertices, blend([1.0, 0.5]), atol=1e-6)


def test_inspect_lists_the_targets(tmp_path, capsys):
    path = skinned_morph_file(tmp_path, "LINEAR")
    assert main(["inspect", "mesh", "--json", str(path)]) in (0, None)
    report = json.loads(capsys.readouterr().out)
    assert report["morph_targets"] == [
        {"name": "slide", "default_weight": 0.0, "vertices_moved": 1},
        {"name": "lift", "default_weight": 0.0, "vertices_moved": 1}]
    assert main(["inspect", str(path)]) in (0, None)
    text = capsys.readouterr().out
    assert "morph targets: 2" in text and "[1] lift: default weight 0" in text
    assert "morph targets animated: slide, lift" in text
