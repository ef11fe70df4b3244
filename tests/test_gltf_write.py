"""GLB writer: native -> .glb -> skincli's import reproduces the skinned positions; the
file's structure checked by parsing it independently (struct + json) and by trimesh."""

from __future__ import annotations

import json
import struct
from pathlib import Path

import numpy as np
import pytest

import skincli
from skincli.errors import SkincliError
from skincli.formats.gltf import read_gltf, write_glb
from skincli.model import CUBICSPLINE, LINEAR, STEP, Clip, Mesh, MeshGroup, Skeleton, Skin
from skincli.rig import Rig

ROOT = Path(__file__).resolve().parents[1]
ARM = ROOT / "tests" / "data" / "arm"
CAT = ROOT / "assets" / "cat"


def diagonal(points):
    flat = np.asarray(points).reshape(-1, 3)
    return float(np.linalg.norm(flat.max(0) - flat.min(0)))


def assert_same_motion(original: Rig, imported: Rig, samples=41, tolerance=1e-6):
    """Skinned positions of every clip, at times that include both clamped ends, agree
    within ``tolerance`` of the bounding-box diagonal."""
    assert [c.name for c in imported.animations] == [c.name for c in original.animations]
    for index, clip in enumerate(original.animations):
        times = np.linspace(clip.start - 0.2, clip.start + clip.duration + 0.2, samples)
        expected = original.deform(original.sample(times, animation=index))
        got = imported.deform(imported.sample(times, animation=index))
        error = np.abs(got - expected).max()
        assert error <= tolerance * diagonal(expected), f"clip {clip.name}: {error}"


def parse_glb(path):
    """-> (json, bin) read with struct, checking the container as the spec states it."""
    data = Path(path).read_bytes()
    magic, version, length = struct.unpack_from("<4sII", data)
    assert (magic, version, length) == (b"glTF", 2, len(data)) and length % 4 == 0
    json_length, json_type = struct.unpack_from("<II", data, 12)
    assert json_type == 0x4E4F534A and json_length % 4 == 0
    document = json.loads(data[20:20 + json_length])
    bin_length, bin_type = struct.unpack_from("<II", data, 20 + json_length)
    assert bin_type == 0x004E4942 and bin_length % 4 == 0
    blob = data[28 + json_length:28 + json_length + bin_length]
    assert 28 + json_length + bin_length == length
    return document, blob


def accessor_values(document, blob, index):
    accessor = document["accessors"][index]
    view = document["bufferViews"][accessor["bufferView"]]
    dtype = {5126: "<f4", 5123: "<u2", 5125: "<u4"}[accessor["componentType"]]
    width = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}[accessor["type"]]
    assert "byteStride" not in view
    values = np.frombuffer(blob, dtype, accessor["count"] * width,
                           view["byteOffset"] + accessor.get("byteOffset", 0))
    return values.reshape(accessor["count"], width)


# ---------------------------------------------------------------- round trips


def test_arm_round_trip_reproduces_skinned_positions(tmp_path):
    rig = skincli.load(ARM)
    write_glb(rig, tmp_path / "arm.glb")
    imported = read_gltf(tmp_path / "arm.glb")
    assert imported.findings == []
    assert imported.skeleton.names[:3] == rig.skeleton.names  # joint j is node j
    assert_same_motion(rig, imported)
    np.testing.assert_allclose(imported.mesh.normals, rig.mesh.normals, atol=1e-6)
    np.testing.assert_array_equal(imported.mesh.faces, rig.mesh.faces)


@pytest.mark.skipif(not CAT.is_dir(), reason="assets/cat is not built yet")
def test_cat_round_trip_reproduces_skinned_positions(tmp_path):
    rig = skincli.load(CAT)
    write_glb(rig, tmp_path / "cat.glb")
    assert_same_motion(rig, read_gltf(tmp_path / "cat.glb"), samples=25)


def test_file_structure_is_glb_2_with_the_formats_the_issue_names(tmp_path):
    rig = skincli.load(ARM)
    write_glb(rig, tmp_path / "arm.glb")
    document, blob = parse_glb(tmp_path / "arm.glb")
    assert document["asset"] == {"version": "2.0", "generator": "skincli"}
    assert all(view["byteOffset"] % 4 == 0 for view in document["bufferViews"])
    nodes = document["nodes"]
    for j, name in enumerate(rig.skeleton.names):
        assert nodes[j]["name"] == name
        np.testing.assert_allclose(nodes[j].get("translation", [0, 0, 0]),
                                   rig.skeleton.rest_translations[j])
    skin = document["skins"][0]
    assert skin["joints"] == [0, 1, 2]
    ibm = document["accessors"][skin["inverseBindMatrices"]]
    assert (ibm["componentType"], ibm["type"]) == (5126, "MAT4")
    np.testing.assert_allclose(accessor_values(document, blob, skin["inverseBindMatrices"])
                               .reshape(-1, 4, 4).transpose(0, 2, 1), rig.skin.inverse_bind,
                               atol=1e-6)
    attributes = document["meshes"][0]["primitives"][0]["attributes"]
    position = document["accessors"][attributes["POSITION"]]
    np.testing.assert_allclose(position["min"], rig.mesh.vertices.min(0), atol=1e-6)
    np.testing.assert_allclose(position["max"], rig.mesh.vertices.max(0), atol=1e-6)
    assert document["accessors"][attributes["JOINTS_0"]]["componentType"] == 5123
    weights = accessor_values(document, blob, attributes["WEIGHTS_0"])
    assert weights.shape == (52, 4)  # K = 3 padded to 4
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)
    for animation in document["animations"]:
        for sampler in animation["samplers"]:
            assert sampler["interpolation"] in ("LINEAR", "STEP", "CUBICSPLINE")
            assert "min" in document["accessors"][sampler["input"]]


def test_trimesh_reads_the_mesh(tmp_path):
    import trimesh

    rig = skincli.load(ARM)
    write_glb(rig, tmp_path / "arm.glb")
    scene = trimesh.load(tmp_path / "arm.glb", force="scene", process=False)
    (geometry,) = scene.geometry.values()
    np.testing.assert_allclose(geometry.vertices, rig.mesh.vertices, atol=1e-6)
    np.testing.assert_array_equal(geometry.faces, rig.mesh.faces)


# ---------------------------------------------------------------- synthetic rigs


def chain_rig(clip: Clip, scales=None, influences=2) -> Rig:
    """Three joints up the y axis with a 6-vertex strip; each vertex has ``influences``
    random weights on joints 0, 1, 2, 0, ... (a joint may repeat in a row)."""
    skeleton = Skeleton(["a", "b", "c"], [-1, 0, 1], np.array([[0, 0, 0], [0, 1, 0], [0, 1, 0]], float),
                        np.tile([0, 0, 0, 1.0], (3, 1)), scales)
    vertices = np.array([[0, 0.5, 0], [1, 0.5, 0], [0, 1.5, 0], [1, 1.5, 0], [0, 2.2, 0], [1, 2.2, 0]],
                        float)
    faces = np.array([[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4]])
    mesh = Mesh(vertices, faces)
    weights = np.random.default_rng(3).uniform(0.1, 1, (6, influences))
    weights /= weights.sum(axis=1, keepdims=True)
    indices = np.tile(np.arange(influences) % 3, (6, 1)).astype(np.int32)
    bind = rig_bind(skeleton)
    skin = Skin(indices, weights, np.arange(3, dtype=np.int32), np.linalg.inv(bind))
    return Rig(skeleton, [clip], mesh, skin, "chain")


def rig_bind(skeleton):
    from skincli.pose import forward_kinematics

    return forward_kinematics(skeleton, skeleton.rest_translations, skeleton.rest_rotations,
                              skeleton.rest_scales).matrices


def axis_angle(axis, angles):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    angles = np.asarray(angles, float)[..., None]
    return np.concatenate([axis * np.sin(angles / 2), np.cos(angles / 2)], axis=-1)


def test_step_linear_and_cubic_channels_survive(tmp_path):
    times = np.array([0.0, 0.4, 1.0, 1.7])
    F = len(times)
    translations = np.tile([[0, 0, 0], [0, 1, 0], [0, 1, 0]], (F, 1, 1)).astype(float)
    translations[:, 0, 0] = [0, 1, 0.5, 2]          # joint a: STEP
    rotations = np.tile([0, 0, 0, 1.0], (F, 3, 1))
    rotations[:, 1] = axis_angle([0, 0, 1], [0, 0.5, 1.2, 0.3])  # joint b: LINEAR (slerp)
    rotations[:, 2] = axis_angle([1, 0, 0], [0, 0.4, -0.2, 0.6])  # joint c: CUBICSPLINE
    interpolation = np.zeros((3, 3), np.uint8)
    interpolation[0, 0], interpolation[1, 1], interpolation[2, 1] = STEP, LINEAR, CUBICSPLINE
    tangent_in = np.zeros((F, 3, 4))
    tangent_out = np.zeros((F, 3, 4))
    tangent_in[:, 2] = [[0, 0, 0, 0], [0.3, 0, 0, -0.1], [-0.2, 0.1, 0, 0], [0.1, 0, 0, 0]]
    tangent_out[:, 2] = [[0.4, 0, 0, 0], [0.1, 0.2, 0, 0], [0, 0, 0.1, 0], [0, 0, 0, 0]]
    clip = Clip("mixed", times, translations, rotations, None, 10.0, interpolation,
                {"rotation": (tangent_in, tangent_out)})
    rig = chain_rig(clip)
    write_glb(rig, tmp_path / "mixed.glb")
    imported = read_gltf(tmp_path / "mixed.glb")
    assert_same_motion(rig, imported, samples=97)
    document, _ = parse_glb(tmp_path / "mixed.glb")
    modes = {(c["target"]["node"], c["target"]["path"]):
             document["animations"][0]["samplers"][c["sampler"]]["interpolation"]
             for c in document["animations"][0]["channels"]}
    assert modes == {(0, "translation"): "STEP", (1, "rotation"): "LINEAR",
                     (2, "rotation"): "CUBICSPLINE"}  # channels at rest are left out


def test_non_uniform_scale_rest_and_animation_survive(tmp_path):
    times = np.array([0.0, 1.0])
    translations = np.tile([[0, 0, 0], [0, 1, 0], [0, 1, 0]], (2, 1, 1)).astype(float)
    rotations = np.tile([0, 0, 0, 1.0], (2, 3, 1))
    rotations[:, 1] = axis_angle([0, 0, 1], [0.2, 0.9])
    scales = np.tile([[2, 1, 0.5], [1, 1, 1], [1, 3, 1]], (2, 1, 1)).astype(float)
    scales[1, 1] = [1, 0.5, 2]
    clip = Clip("stretch", times, translations, rotations, scales, 30.0)
    rest_scales = np.array([[2, 1, 0.5], [1, 1, 1], [1, 3, 1]], float)
    rig = chain_rig(clip, scales=rest_scales)
    write_glb(rig, tmp_path / "scaled.glb")
    imported = read_gltf(tmp_path / "scaled.glb")
    np.testing.assert_allclose(imported.skeleton.rest_scales[:3], rest_scales)
    assert_same_motion(rig, imported)


def test_six_influences_use_two_joint_sets(tmp_path):
    clip = Clip("still", np.array([0.0, 1.0]), np.tile([[0, 0, 0], [0, 1, 0], [0, 1, 0]], (2, 1, 1))
                .astype(float), np.tile(axis_angle([0, 0, 1], 0.3), (2, 3, 1)))
    rig = chain_rig(clip, influences=6)
    write_glb(rig, tmp_path / "six.glb")
    document, _ = parse_glb(tmp_path / "six.glb")
    attributes = document["meshes"][0]["primitives"][0]["attributes"]
    assert {"JOINTS_0", "JOINTS_1", "WEIGHTS_0", "WEIGHTS_1"} <= set(attributes)
    imported = read_gltf(tmp_path / "six.glb")
    assert imported.skin.influence_count == 8
    assert_same_motion(rig, imported)


def test_bones_sharing_a_joint_get_helper_nodes(tmp_path):
    """Two bones on joint b with different inverse binds (as a rigidly attached mesh
    part next to a skin gives): glTF lists a node once per skin, so one gets a helper."""
    clip = Clip("turn", np.array([0.0, 1.0]), np.tile([[0, 0, 0], [0, 1, 0], [0, 1, 0]], (2, 1, 1))
                .astype(float), np.tile([0, 0, 0, 1.0], (2, 3, 1)))
    clip.rotations[1, 1] = axis_angle([0, 0, 1], 0.8)
    rig = chain_rig(clip)
    skin = rig.skin
    rig.skin = Skin(np.where(np.arange(6)[:, None] < 3, skin.indices, 3), skin.weights,
                    np.array([0, 1, 2, 1], np.int32),
                    np.concatenate([skin.inverse_bind, np.eye(4)[None]]))
    write_glb(rig, tmp_path / "shared.glb")
    imported = read_gltf(tmp_path / "shared.glb")
    assert len(parse_glb(tmp_path / "shared.glb")[0]["skins"][0]["joints"]) == 4
    assert_same_motion(rig, imported)


def test_materials_textures_and_uv_survive(tmp_path):
    rig = skincli.load(ARM)
    half = len(rig.mesh.faces) // 2
    texture = np.arange(4 * 8 * 3, dtype=np.uint8).reshape(4, 8, 3)
    rig.mesh.groups = [MeshGroup(0, half, (1.0, 0.5, 0.25, 1.0), texture, "skin"),
                       MeshGroup(half, len(rig.mesh.faces), (0.1, 0.2, 0.3, 1.0), None, "bone")]
    rig.mesh.uv = np.random.default_rng(0).uniform(0, 1, (rig.mesh.vertex_count, 2))
    write_glb(rig, tmp_path / "materials.glb")
    imported = read_gltf(tmp_path / "materials.glb")
    assert imported.mesh.vertex_count == rig.mesh.vertex_count  # primitives share vertices
    groups = imported.mesh.groups
    assert [(g.start, g.stop, g.name) for g in groups] == [(0, half, "skin"),
                                                          (half, len(rig.mesh.faces), "bone")]
    assert groups[0].base_color == (1.0, 0.5, 0.25, 1.0) and groups[1].texture is None
    np.testing.assert_array_equal(groups[0].texture, texture)
    np.testing.assert_allclose(imported.mesh.uv, rig.mesh.uv, atol=1e-6)


def test_skeleton_only_rig(tmp_path):
    rig = skincli.load(ARM)
    rig.mesh = rig.skin = None
    write_glb(rig, tmp_path / "bones.glb")
    imported = read_gltf(tmp_path / "bones.glb")
    assert imported.mesh is None and imported.skeleton.names == rig.skeleton.names
    for index, clip in enumerate(rig.animations):
        times = np.linspace(clip.start, clip.start + clip.duration, 9)
        np.testing.assert_allclose(imported.sample(times, index).matrices,
                                   rig.sample(times, index).matrices, atol=1e-6)


def test_a_failed_write_leaves_the_existing_file_whole(tmp_path):
    target = tmp_path / "out.glb"
    target.write_bytes(b"previous contents")
    rig = skincli.load(ARM)
    rig.mesh.vertices[0, 0] = np.nan
    with pytest.raises(SkincliError) as caught:
        write_glb(rig, target)
    assert caught.value.code == "ACCESSOR_NON_FINITE"
    assert target.read_bytes() == b"previous contents"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.glb"]
    with pytest.raises(SkincliError):
        write_glb(skincli.load(ARM), tmp_path / "missing-folder" / "out.glb")
