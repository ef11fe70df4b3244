"""glTF 2.0 reader: Blender's results on real models, hand-computed expectations on
the AssetGenerator files and on files these tests write themselves, and one test per
kind of bad input.

Expected values are computed here from the numbers written into each file with
explicit cos/sin matrices, never with skincli's quaternion or pose code.
"""

from __future__ import annotations

import base64
import json
import struct
from pathlib import Path

import numpy as np
import pytest

from skincli.errors import SkincliError
from skincli.formats.gltf import read_gltf, referenced_files
from tests.helpers import pack_glb

SHARED = Path(__file__).resolve().parents[2] / "shared" / "fixtures"
GLTF = SHARED / "gltf"
REFERENCE = SHARED / "reference"
FLOAT, UBYTE, USHORT, UINT, SHORT, BYTE = 5126, 5121, 5123, 5125, 5122, 5120
DTYPES = {FLOAT: "<f4", UBYTE: "<u1", USHORT: "<u2", UINT: "<u4", SHORT: "<i2", BYTE: "<i1"}
TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}

needs_shared = pytest.mark.skipif(not SHARED.is_dir(), reason="../shared/fixtures is absent")


# ---------------------------------------------------------------- independent math


def rot_x(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_z(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def affine(linear=None, translation=(0, 0, 0)):
    m = np.eye(4)
    m[:3, :3] = np.eye(3) if linear is None else linear
    m[:3, 3] = translation
    return m


def apply(matrix, points):
    points = np.asarray(points, float)
    return points @ matrix[:3, :3].T + matrix[:3, 3]


def q_axis(axis, angle):
    axis = np.asarray(axis, float)
    return list(np.append(axis * np.sin(angle / 2), np.cos(angle / 2)))


def diagonal(points):
    flat = np.asarray(points).reshape(-1, 3)
    return float(np.linalg.norm(flat.max(0) - flat.min(0)))


# ---------------------------------------------------------------- a tiny glTF writer for tests


class Builder:
    """Builds glTF JSON + one binary buffer, independently of skincli's writer."""

    def __init__(self):
        self.doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": []}],
                    "nodes": [], "meshes": [], "accessors": [], "bufferViews": [],
                    "buffers": []}
        self.blob = bytearray()

    def view(self, data: bytes, stride=None) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if stride:
            view["byteStride"] = stride
        self.blob += data
        self.doc["bufferViews"].append(view)
        return len(self.doc["bufferViews"]) - 1

    def accessor(self, values, component=FLOAT, normalized=False, kind=None, **extra) -> int:
        values = np.asarray(values)
        values = values.reshape(len(values), -1)
        if component == FLOAT:
            stored = values.astype("<f4")
        else:
            stored = values.astype(DTYPES[component])
        accessor = {"bufferView": self.view(stored.tobytes()), "componentType": component,
                    "count": len(values), "type": kind or TYPES[values.shape[1]], **extra}
        if normalized:
            accessor["normalized"] = True
        self.doc["accessors"].append(accessor)
        return len(self.doc["accessors"]) - 1

    def matrices(self, matrices) -> int:
        column_major = np.transpose(np.asarray(matrices, float), (0, 2, 1)).reshape(-1, 16)
        return self.accessor(column_major, kind="MAT4")

    def node(self, root=True, **fields) -> int:
        self.doc["nodes"].append(fields)
        index = len(self.doc["nodes"]) - 1
        if root:
            self.doc["scenes"][0]["nodes"].append(index)
        return index

    def mesh(self, positions, faces=None, **attributes) -> int:
        attrs = {"POSITION": self.accessor(positions)}
        attrs.update(attributes)
        primitive = {"attributes": attrs}
        if faces is not None:
            primitive["indices"] = self.accessor(np.asarray(faces).ravel(), UINT)
        self.doc["meshes"].append({"primitives": [primitive]})
        return len(self.doc["meshes"]) - 1

    def animation(self, channels, name=None) -> None:
        """channels: (node, path, times, values, interpolation)."""
        samplers, chans = [], []
        for node, path, times, values, mode in channels:
            samplers.append({"input": self.accessor(np.asarray(times, float)),
                             "output": self.accessor(values), "interpolation": mode})
            chans.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})
        animation = {"samplers": samplers, "channels": chans}
        if name:
            animation["name"] = name
        self.doc.setdefault("animations", []).append(animation)

    def glb(self, path) -> Path:
        self.doc["buffers"] = [{"byteLength": len(self.blob)}]
        Path(path).write_bytes(pack_glb(json.dumps(self.doc).encode(), self.blob))
        return Path(path)

    def gltf(self, path, embedded=False) -> Path:
        path = Path(path)
        if embedded:
            uri = "data:application/octet-stream;base64," + base64.b64encode(self.blob).decode()
        else:
            uri = path.stem + ".bin"
            (path.parent / uri).write_bytes(bytes(self.blob))
        self.doc["buffers"] = [{"uri": uri, "byteLength": len(self.blob)}]
        path.write_text(json.dumps(self.doc, indent=1))
        return path


def codes(rig):
    return [finding.code for finding in rig.findings]


def expect_error(path, code):
    with pytest.raises(SkincliError) as caught:
        read_gltf(path)
    assert caught.value.code == code, str(caught.value)
    assert str(path) in str(caught.value)
    return caught.value


# ---------------------------------------------------------------- Blender references


REFERENCE_CASES = [
    ("Fox.glb", "Fox_Survey_lbs"), ("Fox.glb", "Fox_Walk_lbs"), ("Fox.glb", "Fox_Run_lbs"),
    ("RiggedSimple.glb", "RiggedSimple_Anim_0_lbs"),
    ("SimpleSkin/glTF/SimpleSkin.gltf", "SimpleSkin_Anim_0_lbs"),
    ("SimpleSkin/glTF-Embedded/SimpleSkin.gltf", "SimpleSkin_Anim_0_lbs"),
]


@needs_shared
@pytest.mark.parametrize("model, reference", REFERENCE_CASES)
def test_lbs_matches_blender_at_every_stored_time(model, reference):
    expected = np.load(REFERENCE / f"{reference}.npz")
    rig = read_gltf(GLTF / model)
    clip = int(expected["animation_index"])
    assert rig.clip(clip).name == str(expected["animation_name"]) or model != "Fox.glb"
    positions = rig.deform(rig.sample(expected["times"], animation=clip))
    error = np.abs(positions - expected["positions"]).max()
    assert error <= 1e-5 * diagonal(expected["positions"])


@needs_shared
def test_fox_structure_and_texture():
    rig = read_gltf(GLTF / "Fox.glb")
    assert [c.name for c in rig.animations] == ["Survey", "Walk", "Run"]
    assert rig.skeleton.joint_count == 26  # every node, the mesh node and "root" included
    assert rig.mesh.vertex_count == 1728 and len(rig.mesh.faces) == 576
    texture = rig.mesh.groups[0].texture
    assert texture.dtype == np.uint8 and texture.shape[2] in (3, 4)
    assert rig.mesh.uv.shape == (1728, 2) and rig.findings == []


# ---------------------------------------------------------------- AssetGenerator files


PLANE = np.array([[-0.25, 0, -0.2], [0.25, 0, -0.2], [-0.25, 0, 0], [0.25, 0, 0],
                  [-0.25, 0, 0.2], [0.25, 0, 0.2]])


def plane_by_hand(joint1_angle, joint0_ibm_z):
    """The AssetGenerator plane: joint0 = T(0,-0.2,0) Rx(-90°); joint1 = joint0 T(0,0,0.2)
    Rx(angle). Vertices 0-1 follow joint0 through IBM T(0,0,joint0_ibm_z); the rest
    follow joint1 with an identity IBM."""
    joint0 = affine(rot_x(-np.pi / 2), (0, -0.2, 0))
    joint1 = joint0 @ affine(translation=(0, 0, 0.2)) @ affine(rot_x(joint1_angle))
    ibm0 = affine(translation=(0, 0, joint0_ibm_z))
    return np.concatenate([apply(joint0 @ ibm0, PLANE[:2]), apply(joint1, PLANE[2:])])


@needs_shared
@pytest.mark.parametrize("name, peak", [("Animation_Skin_01", -np.pi / 4),
                                        ("Animation_SkinType_01", np.pi / 2)])
def test_asset_generator_rotation_animation(name, peak):
    """joint1's rotation goes 0 -> peak -> 0 over keys at 0, 1, 2 s (slerp: the angle is
    linear in time); times outside the keys clamp."""
    rig = read_gltf(GLTF / "AssetGenerator" / f"{name}.gltf")
    times = np.array([-1.0, 0.0, 0.5, 1.0, 1.25, 2.0, 3.0])
    angles = peak * np.clip(1 - np.abs(np.clip(times, 0, 2) - 1), 0, 1)
    positions = rig.deform(rig.sample(times))
    for t, angle, got in zip(times, angles, positions):
        np.testing.assert_allclose(got, plane_by_hand(angle, 0.2), atol=1e-6, err_msg=f"t={t}")


@needs_shared
def test_asset_generator_skin_without_inverse_bind_matrices_uses_identity():
    rig = read_gltf(GLTF / "AssetGenerator" / "Animation_Skin_03.gltf")
    assert rig.animations == []
    np.testing.assert_allclose(rig.deform(rig.rest_pose()), plane_by_hand(-np.pi / 6, 0.0),
                               atol=1e-6)


# ---------------------------------------------------------------- files written here


def two_bone_chain(builder, rest_rotation=None):
    """Root joint at the origin, child joint 1 up the y axis; a 4-vertex strip whose
    upper two vertices follow the child. Returns (root, child) node indices."""
    child = builder.node(root=False, name="child", translation=[0, 1, 0],
                         **({"rotation": rest_rotation} if rest_rotation else {}))
    root = builder.node(name="root", children=[child])
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    joints = builder.accessor([[0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]], USHORT)
    weights = builder.accessor([[1, 0, 0, 0]] * 4)
    mesh = builder.mesh(positions, [[0, 1, 2], [1, 3, 2]], JOINTS_0=joints, WEIGHTS_0=weights)
    ibm = builder.matrices([np.eye(4), affine(translation=(0, -1, 0))])
    builder.doc["skins"] = [{"joints": [root, child], "inverseBindMatrices": ibm}]
    builder.node(name="body", mesh=mesh, skin=0)
    return root, child


def test_step_holds_each_key_until_the_next(tmp_path):
    b = Builder()
    root, _ = two_bone_chain(b)
    keys = np.array([[0, 0, 0], [2, 0, 0], [5, 0, 0]], float)
    b.animation([(root, "translation", [0.0, 1.0, 2.0], keys, "STEP")])
    rig = read_gltf(b.glb(tmp_path / "step.glb"))
    times = np.array([-0.5, 0.0, 0.5, 0.999, 1.0, 1.5, 2.0, 9.0])
    held = keys[[0, 0, 0, 0, 1, 1, 2, 2]]
    vertex0 = rig.deform(rig.sample(times))[:, 0]
    np.testing.assert_allclose(vertex0, held, atol=1e-12)


def hermite(t, t0, t1, p0, out0, p1, in1):
    """glTF's CUBICSPLINE between two keys, tangents per second scaled by the interval."""
    d = t1 - t0
    u = (t - t0) / d
    return ((2 * u**3 - 3 * u**2 + 1) * p0 + (u**3 - 2 * u**2 + u) * d * out0
            + (-2 * u**3 + 3 * u**2) * p1 + (u**3 - u**2) * d * in1)


def test_cubicspline_matches_hand_hermite_with_inserted_union_keys(tmp_path):
    """A cubic translation with keys 0, 2 s; another channel (STEP) keys 0.5 and 1.3 s
    split its segment. Sampling must still follow the original cubic."""
    b = Builder()
    root, child = two_bone_chain(b)
    p = np.array([[0, 0, 0], [4, 1, -2]], float)
    tin = np.array([[9, 9, 9], [1, -3, 0.5]], float)  # first in-tangent unused by the spec
    tout = np.array([[3, 2, 1], [9, 9, 9]], float)    # last out-tangent unused
    output = np.stack([tin, p, tout], axis=1).reshape(-1, 3)
    b.animation([(root, "translation", [0.0, 2.0], output, "CUBICSPLINE"),
                 (child, "rotation", [0.5, 1.3], [q_axis([0, 0, 1], 0)] * 2, "STEP")])
    rig = read_gltf(b.glb(tmp_path / "cubic.glb"))
    clip = rig.clip(0)
    np.testing.assert_allclose(clip.times, [0.0, 0.5, 1.3, 2.0])
    times = np.linspace(-0.5, 2.5, 61)
    expected = hermite(np.clip(times, 0, 2)[:, None], 0.0, 2.0, p[0], tout[0], p[1], tin[1])
    got = rig.sample(times).translations[:, 0]
    np.testing.assert_allclose(got, expected, atol=1e-6)


def test_cubicspline_rotation_is_normalized_after_the_hermite(tmp_path):
    b = Builder()
    root, _ = two_bone_chain(b)
    q0, q1 = np.array(q_axis([0, 0, 1], 0)), np.array(q_axis([0, 0, 1], 1.0))
    zero = np.zeros(4)
    output = np.array([zero, q0, zero, zero, q1, zero])
    b.animation([(root, "rotation", [0.0, 1.0], output, "CUBICSPLINE")])
    rig = read_gltf(b.glb(tmp_path / "cubic_rot.glb"))
    t = 0.3
    raw = hermite(t, 0.0, 1.0, q0, zero, q1, zero)
    expected = raw / np.linalg.norm(raw)
    got = rig.sample(t).rotations[0]
    np.testing.assert_allclose(np.abs(got @ expected), 1.0, atol=1e-6)


def test_linear_channels_with_different_keys_reproduce_each_curve(tmp_path):
    """Rotation about z from 0 to 90° over 0..2 s (slerp: angle linear in time) and a
    translation keyed at 0.3, 0.7 s; the clip's keys are the union of both."""
    b = Builder()
    root, child = two_bone_chain(b)
    b.animation([(root, "rotation", [0.0, 2.0], [q_axis([0, 0, 1], 0), q_axis([0, 0, 1], np.pi / 2)],
                  "LINEAR"),
                 (child, "translation", [0.3, 0.7], [[0, 1, 0], [0, 3, 0]], "LINEAR")])
    rig = read_gltf(b.glb(tmp_path / "linear.glb"))
    np.testing.assert_allclose(rig.clip(0).times, [0.0, 0.3, 0.7, 2.0], atol=1e-7)
    times = np.linspace(0, 2, 41)
    pose = rig.sample(times)
    child_rise = 1 + 2 * np.clip((times - 0.3) / 0.4, 0, 1)
    for t, rise, child_matrix in zip(times, child_rise, pose.matrices[:, 1]):
        expected = affine(rot_z(np.pi / 4 * t)) @ affine(translation=(0, rise, 0))
        np.testing.assert_allclose(child_matrix, expected, atol=1e-6)


def test_skinned_mesh_node_transform_is_ignored(tmp_path):
    plain, moved = Builder(), Builder()
    for b in (plain, moved):
        root, _ = two_bone_chain(b)
        b.animation([(root, "rotation", [0.0, 1.0], [q_axis([1, 0, 0], 0), q_axis([1, 0, 0], 1)],
                      "LINEAR")])
    moved.doc["nodes"][-1].update(translation=[5, 6, 7], scale=[2, 2, 2])
    a = read_gltf(plain.glb(tmp_path / "plain.glb"))
    c = read_gltf(moved.glb(tmp_path / "moved.glb"))
    times = np.linspace(0, 1, 5)
    np.testing.assert_allclose(c.deform(c.sample(times)), a.deform(a.sample(times)), atol=1e-12)
    # and by hand: upper vertices rotate about x by the animated angle around the child
    upper = np.array([[0, 1, 0], [1, 1, 0]], float)
    np.testing.assert_allclose(a.deform(a.sample(0.5))[2:], upper @ rot_x(0.5).T, atol=1e-6)


def test_unskinned_mesh_node_moves_rigidly_with_its_animation(tmp_path):
    b = Builder()
    parent = b.node(name="carrier", translation=[0, 0, 1], children=[1])
    mesh = b.mesh(np.array([[1, 0, 0], [0, 1, 0], [0, 0, 0]], float), [[0, 1, 2]])
    box = b.node(root=False, name="box", mesh=mesh, translation=[1, 0, 0])
    b.animation([(box, "rotation", [0.0, 1.0], [q_axis([0, 0, 1], 0), q_axis([0, 0, 1], np.pi / 2)],
                  "LINEAR"),
                 (parent, "translation", [0.0, 1.0], [[0, 0, 1], [0, 2, 1]], "LINEAR")])
    rig = read_gltf(b.glb(tmp_path / "rigid.glb"))
    assert rig.skin.joints.tolist() == [rig.skeleton.names.index("box")]
    local = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 0]], float)
    for t in (0.0, 0.25, 1.0):
        world = affine(translation=(0, 2 * t, 1)) @ affine(rot_z(np.pi / 2 * t), (1, 0, 0))
        np.testing.assert_allclose(rig.deform(rig.sample(t)), apply(world, local), atol=1e-6)


def eight_joint_star(b, weights_0, weights_1, component=FLOAT, normalized=False):
    """Eight joints translated along distinct directions; one vertex at the origin
    influenced by all eight through JOINTS_0/WEIGHTS_0 and JOINTS_1/WEIGHTS_1."""
    offsets = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 0, -1],
                        [2, 2, 0], [0, 2, 2]], float)
    joints = [b.node(name=f"j{i}") for i in range(8)]
    mesh = b.mesh(np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0]], float), [[0, 1, 2]],
                  JOINTS_0=b.accessor([[0, 1, 2, 3]] * 3, UBYTE),
                  JOINTS_1=b.accessor([[4, 5, 6, 7]] * 3, UBYTE),
                  WEIGHTS_0=b.accessor([weights_0] * 3, component, normalized),
                  WEIGHTS_1=b.accessor([weights_1] * 3, component, normalized))
    b.doc["skins"] = [{"joints": joints}]
    b.node(mesh=mesh, skin=0)
    b.animation([(j, "translation", [0.0, 1.0], [[0, 0, 0], offsets[i]], "LINEAR")
                 for i, j in enumerate(joints)])
    return offsets


def test_eight_influences_through_joints_1_and_weights_1(tmp_path):
    b = Builder()
    w = np.array([0.3, 0.1, 0.05, 0.05, 0.1, 0.1, 0.2, 0.1])
    offsets = eight_joint_star(b, w[:4], w[4:])
    rig = read_gltf(b.glb(tmp_path / "eight.glb"))
    assert rig.skin.influence_count == 8
    np.testing.assert_allclose(rig.deform(rig.sample(1.0))[0], w @ offsets, atol=1e-6)


def test_quantized_weights_are_decoded_and_renormalized(tmp_path):
    """Normalized UNSIGNED_SHORT weights: c / 65535, then scaled to sum 1; a sum far from 1
    is reported."""
    b = Builder()
    stored_0, stored_1 = [30000, 10000, 0, 0], [5000, 0, 0, 0]
    offsets = eight_joint_star(b, stored_0, stored_1, USHORT, normalized=True)
    rig = read_gltf(b.glb(tmp_path / "quantized.glb"))
    decoded = np.array(stored_0 + stored_1) / 65535
    weights = decoded / decoded.sum()
    np.testing.assert_allclose(rig.deform(rig.sample(1.0))[0], weights @ offsets, atol=1e-9)
    assert "ACCESSOR_WEIGHTS_NON_NORMALIZED" in codes(rig)


def test_quantized_byte_weights_that_sum_to_255_raise_no_warning(tmp_path):
    b = Builder()
    eight_joint_star(b, [128, 64, 63, 0], [0, 0, 0, 0], UBYTE, normalized=True)
    rig = read_gltf(b.glb(tmp_path / "bytes.glb"))
    assert rig.findings == []
    np.testing.assert_allclose(rig.skin.weights[0, :3], np.array([128, 64, 63]) / 255, atol=1e-12)


def test_non_uniform_joint_scale_matches_matrix_products(tmp_path):
    """Parent scaled (2, 1, 0.5) and rotated; the child rotates under it (a sheared
    frame): skinning must equal the 4x4 products."""
    b = Builder()
    child = b.node(root=False, name="child", translation=[0, 1, 0],
                   rotation=q_axis([0, 0, 1], 0.3), scale=[1, 3, 1])
    root = b.node(name="root", children=[child], scale=[2, 1, 0.5], rotation=q_axis([0, 1, 0], 0.4))
    positions = np.array([[0.2, 0.3, 0.1], [1, 2, 3], [-1, 0.5, 2]], float)
    mesh = b.mesh(positions, [[0, 1, 2]], JOINTS_0=b.accessor([[0, 1, 0, 0]] * 3, UBYTE),
                  WEIGHTS_0=b.accessor([[0.25, 0.75, 0, 0]] * 3))
    ibm_root = np.linalg.inv(affine(translation=(0, 0.5, 0)))
    ibm_child = np.linalg.inv(affine(translation=(0, 1.5, 0)))
    b.doc["skins"] = [{"joints": [root, child], "inverseBindMatrices": b.matrices([ibm_root, ibm_child])}]
    b.node(mesh=mesh, skin=0)
    b.animation([(child, "rotation", [0.0, 1.0], [q_axis([0, 0, 1], 0.3), q_axis([0, 0, 1], 1.3)],
                  "LINEAR")])
    rig = read_gltf(b.glb(tmp_path / "scaled.glb"))
    ry = np.array([[np.cos(0.4), 0, np.sin(0.4)], [0, 1, 0], [-np.sin(0.4), 0, np.cos(0.4)]])
    g_root = affine(ry @ np.diag([2, 1, 0.5]))
    for t in (0.0, 0.5):
        g_child = g_root @ affine(rot_z(0.3 + t) @ np.diag([1, 3, 1]), (0, 1, 0))
        m = 0.25 * (g_root @ ibm_root) + 0.75 * (g_child @ ibm_child)
        np.testing.assert_allclose(rig.deform(rig.sample(t)), apply(m, positions), atol=1e-6)  # float32 file


def test_node_matrix_is_decomposed(tmp_path):
    b = Builder()
    m = affine(rot_z(0.7) @ np.diag([1.5, 0.5, 2.0]), (1, 2, 3))
    b.node(name="m", matrix=list(m.T.ravel()))
    rig = read_gltf(b.glb(tmp_path / "matrix.glb"))
    np.testing.assert_allclose(rig.rest_pose().matrices[0], m, atol=1e-9)
    assert rig.findings == []


def test_mesh_order_node_index_then_primitive_instanced_mesh_once_per_node(tmp_path):
    """Vertex order: mesh nodes by node index (a mesh used twice appears twice), then
    primitive order; primitives sharing their attribute accessors share vertices."""
    b = Builder()
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    shared = b.accessor(tri)
    b.doc["meshes"].append({"primitives": [
        {"attributes": {"POSITION": shared}, "indices": b.accessor([0, 1, 2], UINT)},
        {"attributes": {"POSITION": shared}, "indices": b.accessor([2, 1, 0], UINT)},
        {"attributes": {"POSITION": b.accessor(tri + 10)}}]})
    second = b.node(root=False, name="second", mesh=0, translation=[0, 0, 5])
    b.node(name="first", mesh=0, children=[second], translation=[0, 0, 1])
    rig = read_gltf(b.gltf(tmp_path / "order.gltf"))
    # node 0 ("second", translated 1 + 5) comes before node 1 ("first", translated 1)
    expected = np.concatenate([tri, tri + 10]) + [0, 0, 6]
    expected = np.concatenate([expected, np.concatenate([tri, tri + 10]) + [0, 0, 1]])
    np.testing.assert_allclose(rig.deform(rig.rest_pose()), expected, atol=1e-12)
    assert len(rig.mesh.groups) == 6 and rig.mesh.faces[:2].tolist() == [[0, 1, 2], [2, 1, 0]]


def test_two_skins_concatenate_their_bones(tmp_path):
    b = Builder()
    a_joint = b.node(name="a", translation=[1, 0, 0])
    c_joint = b.node(name="c", translation=[0, 1, 0])
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    for _ in range(2):
        b.mesh(tri, [[0, 1, 2]], JOINTS_0=b.accessor([[0, 0, 0, 0]] * 3, UBYTE),
               WEIGHTS_0=b.accessor([[1, 0, 0, 0]] * 3))
    b.doc["skins"] = [{"joints": [a_joint]}, {"joints": [c_joint]}]
    b.node(mesh=0, skin=0)
    b.node(mesh=1, skin=1)
    rig = read_gltf(b.glb(tmp_path / "skins.glb"))
    assert rig.skin.bone_count == 2
    np.testing.assert_allclose(rig.deform(rig.rest_pose()),
                               np.concatenate([tri + [1, 0, 0], tri + [0, 1, 0]]), atol=1e-12)


def test_interleaved_strided_sparse_and_normalized_rotation_accessors(tmp_path):
    b = Builder()
    positions = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], float)
    normals = np.tile([0, 0, 1.0], (4, 1))
    interleaved = np.concatenate([positions, normals], axis=1).astype("<f4").tobytes()
    view = b.view(interleaved, stride=24)
    b.doc["accessors"] += [
        {"bufferView": view, "componentType": FLOAT, "count": 4, "type": "VEC3"},
        {"bufferView": view, "byteOffset": 12, "componentType": FLOAT, "count": 4, "type": "VEC3"}]
    # sparse: replace element 2 of an all-zero (no bufferView) translation accessor
    sparse_indices = b.view(np.array([2], "<u2").tobytes())
    sparse_values = b.view(np.array([0, 0, 3], "<f4").tobytes())
    b.doc["accessors"].append({"componentType": FLOAT, "count": 3, "type": "VEC3", "sparse": {
        "count": 1, "indices": {"bufferView": sparse_indices, "componentType": USHORT},
        "values": {"bufferView": sparse_values}}})
    node = b.node(name="n", mesh=0)
    b.doc["meshes"].append({"primitives": [{"attributes": {"POSITION": 0, "NORMAL": 1},
                                            "indices": b.accessor([0, 1, 2, 1, 3, 2], USHORT)}]})
    times = b.accessor(np.array([0.0, 1.0, 2.0]))
    rotation = np.round(np.array([q_axis([0, 0, 1], 0), q_axis([0, 0, 1], 0.5),
                                  q_axis([0, 0, 1], 1.0)]) * 32767)
    rotations = b.accessor(rotation, SHORT, normalized=True)
    b.doc["animations"] = [{"samplers": [{"input": times, "output": 2},
                                         {"input": times, "output": rotations}],
                            "channels": [{"sampler": 0, "target": {"node": node, "path": "translation"}},
                                         {"sampler": 1, "target": {"node": node, "path": "rotation"}}]}]
    rig = read_gltf(b.glb(tmp_path / "accessors.glb"))
    np.testing.assert_allclose(rig.mesh.vertices, positions)
    np.testing.assert_allclose(rig.mesh.normals, normals)
    np.testing.assert_allclose(rig.sample([1.0, 2.0]).translations[:, 0], [[0, 0, 0], [0, 0, 3]])
    angle = 2 * np.arctan2(rig.sample(1.0).rotations[0, 2], rig.sample(1.0).rotations[0, 3])
    assert abs(angle - 0.5) < 1e-4 and rig.findings == []


def test_materials_texture_colors_and_uv(tmp_path):
    import imageio.v3 as iio

    b = Builder()
    pixels = np.zeros((2, 4, 3), np.uint8)
    pixels[0] = [255, 0, 0]  # top row red
    png = iio.imwrite("<bytes>", pixels, extension=".png")
    b.doc["images"] = [{"uri": "data:image/png;base64," + base64.b64encode(png).decode()}]
    b.doc["textures"] = [{"source": 0}]
    b.doc["materials"] = [{"name": "paint", "pbrMetallicRoughness": {
        "baseColorFactor": [0.5, 0.25, 1, 1], "baseColorTexture": {"index": 0}}}]
    uv = np.array([[0, 0], [1, 0], [0, 1]], float)
    b.mesh(np.eye(3), [[0, 1, 2]], TEXCOORD_0=b.accessor(uv),
           COLOR_0=b.accessor([[255, 0, 0], [0, 255, 0], [0, 0, 255]], UBYTE, normalized=True))
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.node(mesh=0)
    rig = read_gltf(b.gltf(tmp_path / "material.gltf", embedded=True))
    group = rig.mesh.groups[0]
    assert group.base_color == (0.5, 0.25, 1.0, 1.0) and group.name == "paint"
    np.testing.assert_array_equal(group.texture, pixels)
    np.testing.assert_allclose(rig.mesh.uv, [[0, 1], [1, 1], [0, 0]])  # v flipped (OBJ)
    np.testing.assert_allclose(rig.mesh.colors, [[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1]])


def test_normals_computed_when_absent(tmp_path):
    b = Builder()
    b.mesh(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], float), [[0, 1, 2]])
    b.node(mesh=0)
    rig = read_gltf(b.glb(tmp_path / "normals.glb"))
    np.testing.assert_allclose(rig.mesh.normals, np.tile([0, 0, 1.0], (3, 1)))


def test_skeleton_is_every_node_parents_first_with_names(tmp_path):
    b = Builder()
    leaf = b.node(root=False)  # node 0, unnamed
    b.node(root=False, name="mid", children=[leaf])
    b.node(name="top", children=[1])
    b.node(name="top")  # a repeated name
    rig = read_gltf(b.glb(tmp_path / "names.glb"))
    assert rig.skeleton.names == ["top", "mid", "node0", "top.3"]
    assert rig.skeleton.parents.tolist() == [-1, 0, 1, -1]
    assert rig.mesh is None and rig.skin is None


def test_parents_first_node_order_is_kept_so_joint_j_is_node_j(tmp_path):
    b = Builder()
    b.node(name="root", children=[2, 1])  # depth first would give root, c, a
    b.node(root=False, name="a")
    b.node(root=False, name="c")
    rig = read_gltf(b.glb(tmp_path / "order.glb"))
    assert rig.skeleton.names == ["root", "a", "c"]
    assert rig.skeleton.parents.tolist() == [-1, 0, 0]


# ---------------------------------------------------------------- bad input


def simple_file(tmp_path, name="model.glb", mutate=None):
    b = Builder()
    root, _ = two_bone_chain(b)
    b.animation([(root, "rotation", [0.0, 1.0], [q_axis([0, 0, 1], 0), q_axis([0, 0, 1], 1)],
                  "LINEAR")])
    if mutate:
        mutate(b)
    path = tmp_path / name
    return b.glb(path) if name.endswith(".glb") else b.gltf(path)


def position_accessor(b):
    return b.doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"]


def test_bad_glb_magic_version_and_length(tmp_path):
    good = simple_file(tmp_path).read_bytes()
    cases = {"GLB_INVALID_MAGIC": b"glTX" + good[4:],
             "GLB_INVALID_VERSION": good[:4] + struct.pack("<I", 1) + good[8:],
             "GLB_LENGTH_MISMATCH": good[:-8],
             "GLB_UNEXPECTED_END_OF_HEADER": good[:9],
             "GLB_CHUNK_TOO_BIG": good[:12] + struct.pack("<I", 10**6) + good[16:]}
    for code, data in cases.items():
        path = tmp_path / f"{code}.glb"
        path.write_bytes(data)
        expect_error(path, code)
    (tmp_path / "empty.glb").write_bytes(b"")
    expect_error(tmp_path / "empty.glb", "FILE_EMPTY")


def test_json_syntax_error_names_line_and_column(tmp_path):
    path = tmp_path / "broken.gltf"
    path.write_text('{\n  "asset": {"version": "2.0"},\n  "nodes": [ {"name": "a"}, ]\n}\n')
    error = expect_error(path, "INVALID_JSON")
    assert error.finding.place == "line 3 column 29"  # the "]" after the trailing comma


def test_buffer_uri_problems(tmp_path):
    def uri(value):
        return lambda b: b.doc.update(buffers=[{"uri": value, "byteLength": len(b.blob)}])

    path = simple_file(tmp_path, "external.gltf")
    (tmp_path / "external.bin").unlink()
    expect_error(path, "FILE_NOT_FOUND")
    for code, value in [("INVALID_URI", "data:application/octet-stream;base64,@@@@"),
                        ("INVALID_URI", "data:application/octet-stream,plain"),
                        ("URI_OUTSIDE_FOLDER", "../outside.bin"),
                        ("URI_OUTSIDE_FOLDER", "sub/../../outside.bin"),
                        ("INVALID_URI", "https://example.com/x.bin")]:
        path = tmp_path / "uri.gltf"
        document = json.loads(simple_file(tmp_path, "uri.gltf").read_text())
        document["buffers"][0]["uri"] = value
        path.write_text(json.dumps(document))
        expect_error(path, code)


def test_accessor_problems(tmp_path):
    def edit(**changes):
        def mutate(b):
            b.doc["accessors"][position_accessor(b)].update(changes)
        return mutate

    cases = [("ACCESSOR_TOO_LONG", edit(count=1000)),
             ("ACCESSOR_INVALID_FORMAT", edit(componentType=UINT)),
             ("ACCESSOR_TOTAL_OFFSET_ALIGNMENT", edit(byteOffset=2)),
             ("VALUE_NOT_IN_LIST", edit(type="VEC9")),
             ("FILE_SIZE_LIMIT", edit(count=2**40)),
             ("UNRESOLVED_REFERENCE", edit(bufferView=99)),
             ("TYPE_MISMATCH", edit(count="four"))]
    for code, mutate in cases:
        expect_error(simple_file(tmp_path, mutate=mutate), code)


def test_nan_values_are_refused(tmp_path):
    def mutate(b):
        view = b.doc["bufferViews"][b.doc["accessors"][position_accessor(b)]["bufferView"]]
        b.blob[view["byteOffset"] + 16:view["byteOffset"] + 20] = struct.pack("<f", float("nan"))
    error = expect_error(simple_file(tmp_path, mutate=mutate), "ACCESSOR_NON_FINITE")
    assert error.finding.place == "accessor 2" and "element 1 " in error.finding.message


def test_animation_problems(tmp_path):
    def sampler(**changes):
        return lambda b: b.doc["animations"][0]["samplers"][0].update(changes)

    def sampler_data(key, values):
        """Overwrite the start of the first sampler's input or output accessor."""
        def mutate(b):
            accessor = b.doc["accessors"][b.doc["animations"][0]["samplers"][0][key]]
            start = b.doc["bufferViews"][accessor["bufferView"]]["byteOffset"]
            data = np.array(values, "<f4").tobytes()
            b.blob[start:start + len(data)] = data
        return mutate

    def times(values):
        return sampler_data("input", values)

    def rotations(values):
        return sampler_data("output", values)

    expect_error(simple_file(tmp_path, mutate=times([1.0, 1.0])),
                 "ACCESSOR_ANIMATION_INPUT_NON_INCREASING")
    expect_error(simple_file(tmp_path, mutate=sampler(interpolation="SMOOTH")),
                 "ANIMATION_SAMPLER_INVALID_INTERPOLATION")
    expect_error(simple_file(tmp_path, mutate=sampler(interpolation="CUBICSPLINE")),
                 "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT")
    expect_error(simple_file(tmp_path, mutate=rotations([0, 0, 0, 0, 0, 0, 0, 1])),
                 "QUATERNION_ZERO")
    rig = read_gltf(simple_file(tmp_path, mutate=rotations([0, 0, 0, 2, 0, 0, 0, 1])))
    assert codes(rig) == ["ACCESSOR_NON_UNIT"]
    np.testing.assert_allclose(rig.clip(0).rotations[0, 0], [0, 0, 0, 1])


def test_an_accessor_is_checked_for_each_use(tmp_path):
    """The rotation output (VEC4) reused as a translation output must fail even though
    it was read (and cached) once as a valid rotation."""
    def mutate(b):
        output = b.doc["animations"][0]["samplers"][0]["output"]
        b.doc["animations"][0]["samplers"].append({"input": 1, "output": output})
        b.doc["animations"][0]["samplers"][1]["input"] = b.doc["animations"][0]["samplers"][0]["input"]
        b.doc["animations"][0]["channels"].append(
            {"sampler": 1, "target": {"node": 1, "path": "translation"}})
    expect_error(simple_file(tmp_path, mutate=mutate), "ACCESSOR_INVALID_FORMAT")


def test_skin_problems(tmp_path):
    def ibm(matrix):
        def mutate(b):
            accessor = b.doc["accessors"][b.doc["skins"][0]["inverseBindMatrices"]]
            view = b.doc["bufferViews"][accessor["bufferView"]]
            b.blob[view["byteOffset"]:view["byteOffset"] + 64] = (
                np.asarray(matrix, "<f4").T.tobytes())
        return mutate

    def joint_index(value):
        def mutate(b):
            accessor = b.doc["meshes"][0]["primitives"][0]["attributes"]["JOINTS_0"]
            view = b.doc["bufferViews"][b.doc["accessors"][accessor]["bufferView"]]
            b.blob[view["byteOffset"]:view["byteOffset"] + 2] = struct.pack("<H", value)
        return mutate

    expect_error(simple_file(tmp_path, mutate=ibm(np.diag([1, 0, 1, 1.0]))), "SKIN_IBM_SINGULAR")
    error = expect_error(simple_file(tmp_path, mutate=joint_index(7)), "ACCESSOR_JOINTS_INDEX_OOB")
    assert "vertex 0" in str(error)


def test_node_hierarchy_problems(tmp_path):
    def loop(b):
        b.doc["nodes"].append({"children": [len(b.doc["nodes"]) + 1]})
        b.doc["nodes"].append({"children": [len(b.doc["nodes"]) - 1]})

    def two_parents(b):
        b.doc["nodes"].append({"children": [0]})

    expect_error(simple_file(tmp_path, mutate=loop), "NODE_LOOP")
    expect_error(simple_file(tmp_path, mutate=two_parents), "NODE_PARENT_OVERRIDE")


def test_only_skincli_errors_escape_on_truncation(tmp_path):
    """Every prefix of a valid GLB fails with SkincliError (coarse here; fuzzing is
    issue 7's)."""
    good = simple_file(tmp_path).read_bytes()
    path = tmp_path / "cut.glb"
    for size in range(0, len(good), max(1, len(good) // 97)):
        path.write_bytes(good[:size])
        with pytest.raises(SkincliError):
            read_gltf(path)


def test_same_model_in_glb_gltf_and_embedded_forms_reads_the_same(tmp_path):
    rigs = [read_gltf(simple_file(tmp_path, name)) for name in
            ("a.glb", "b.gltf")]
    b = Builder()
    root, _ = two_bone_chain(b)
    b.animation([(root, "rotation", [0.0, 1.0], [q_axis([0, 0, 1], 0), q_axis([0, 0, 1], 1)],
                  "LINEAR")])
    rigs.append(read_gltf(b.gltf(tmp_path / "c.gltf", embedded=True)))
    results = [r.deform(r.sample(np.linspace(0, 1, 4))) for r in rigs]
    for other in results[1:]:
        np.testing.assert_array_equal(other, results[0])


def test_referenced_files_are_the_files_the_reader_opens(tmp_path):
    """An external buffer named with %20, an image in a sub-folder, a data: image and
    one outside the folder (listed by no texture, so the reader never opens it)."""
    import imageio.v3 as iio

    from skincli.batch import input_files

    b = Builder()
    two_bone_chain(b)
    (tmp_path / "textures").mkdir()
    pixels = np.full((2, 2, 3), 200, np.uint8)
    (tmp_path / "textures" / "skin.png").write_bytes(iio.imwrite("<bytes>", pixels,
                                                                 extension=".png"))
    b.doc["images"] = [{"uri": "textures/skin.png"}, {"uri": "data:image/png;base64,AAAA"},
                       {"uri": "../outside.png"}, {"bufferView": 0, "mimeType": "image/png"}]
    b.doc["textures"] = [{"source": 0}]
    b.doc["materials"] = [{"pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}]
    b.doc["meshes"][0]["primitives"][0]["material"] = 0
    (tmp_path / "my mesh.bin").write_bytes(bytes(b.blob))
    b.doc["buffers"] = [{"uri": "my%20mesh.bin", "byteLength": len(b.blob)}]
    path = tmp_path / "model.gltf"
    path.write_text(json.dumps(b.doc))
    expected = [path, tmp_path / "my mesh.bin", tmp_path / "textures" / "skin.png"]
    assert referenced_files(path) == expected
    assert input_files(path) == expected  # what batch hashes for a job's rig
    np.testing.assert_array_equal(read_gltf(path).mesh.groups[0].texture, pixels)
    (tmp_path / "my mesh.bin").unlink()  # a named file that is absent is still listed
    assert referenced_files(path) == expected
    # Malformed JSON, a root that is no object, fields of the wrong type: the file alone.
    for broken in (path.read_text()[:-7], "[1, 2]", '{"buffers": 3, "images": [7, {"uri": 5}]}'):
        path.write_text(broken)
        assert referenced_files(path) == [path]
    assert referenced_files(tmp_path / "absent.gltf") == [tmp_path / "absent.gltf"]

