"""Hold-out cases: glTF files written here for each kind the reader must get right
beyond animated single skins (default poses of unanimated skins, one mesh on two nodes,
two skins on one mesh, morph-target animation with default weights, STEP and
CUBICSPLINE skins, non-unit and non-normalized data), each within 1e-5 of the bounding
box diagonal of the glTF 2.0 answer computed here independently: node transforms as
plain 4x4 T R S matrices (tests/helpers.py, a quaternion's matrix by Rodrigues' formula),
globals as products down the hierarchy, skinning as Σ w_k G_k IBM_k v, morphs as
bind + Σ w_m offset_m, slerp and the Hermite written out. Nothing of skincli's math is
used for an expected value."""

from __future__ import annotations

import numpy as np
import pytest

from skincli.formats.gltf import read_gltf
from tests.helpers import trs_matrix
from tests.test_gltf import UBYTE, SHORT, Builder, codes, hermite

TOLERANCE = 1e-5  # of the bounding-box diagonal of the expected positions


def q_axis(axis, angle):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.append(axis * np.sin(angle / 2), np.cos(angle / 2))


def slerp(a, b, u):
    """The spherical interpolation glTF's LINEAR rotations use, on the shorter arc."""
    a, b = np.asarray(a, float) / np.linalg.norm(a), np.asarray(b, float) / np.linalg.norm(b)
    dot = a @ b
    if dot < 0:
        b, dot = -b, -dot
    theta = np.arccos(min(dot, 1.0))
    if theta < 1e-9:
        return a
    return (np.sin((1 - u) * theta) * a + np.sin(u * theta) * b) / np.sin(theta)


def keyed(times, values, t, mode="LINEAR", rotation=False, tangents=None):
    """A sampler's value at time t as glTF 2.0 defines it (clamped outside the keys)."""
    times, values = np.asarray(times, float), np.asarray(values, float)
    if t <= times[0]:
        return values[0]
    if t >= times[-1]:
        return values[-1]
    k = int(np.searchsorted(times, t, side="right") - 1)
    u = (t - times[k]) / (times[k + 1] - times[k])
    if mode == "STEP":
        return values[k]
    if mode == "CUBICSPLINE":
        tangent_in, tangent_out = tangents
        value = hermite(t, times[k], times[k + 1], values[k], tangent_out[k], values[k + 1],
                        tangent_in[k + 1])
        return value / np.linalg.norm(value) if rotation else value
    return slerp(values[k], values[k + 1], u) if rotation else values[k] + u * (values[k + 1] - values[k])


class Scene:
    """The reference: nodes with a parent and a T R S that may depend on time."""

    def __init__(self):
        self.parent, self.trs = {}, {}

    def add(self, node, parent=None, t=(0, 0, 0), r=(0, 0, 0, 1), s=(1, 1, 1)):
        self.parent[node] = parent
        self.trs[node] = lambda time, t=t, r=r, s=s: (t, r, s)

    def animate(self, node, function):
        """function(time, (t, r, s) at rest) -> (t, r, s)."""
        rest = self.trs[node]
        self.trs[node] = lambda time: function(time, rest(time))

    def world(self, node, time):
        t, r, s = self.trs[node](time)
        local = trs_matrix(t, r, s)
        parent = self.parent[node]
        return local if parent is None else self.world(parent, time) @ local


def skinned(vertices, joints, weights, bone_matrices):
    """Σ_k w_k (G_k IBM_k) v for every vertex, weights normalized to sum 1."""
    weights = np.asarray(weights, float) / np.sum(weights, axis=1, keepdims=True)
    out = np.zeros_like(vertices, dtype=float)
    for v, point in enumerate(np.asarray(vertices, float)):
        for joint, weight in zip(joints[v], weights[v]):
            m = bone_matrices[joint]
            out[v] += weight * (m[:3, :3] @ point + m[:3, 3])
    return out


def measured(got, expected) -> float:
    """max |error| / diagonal of the expected positions."""
    flat = np.asarray(expected).reshape(-1, 3)
    return float(np.abs(got - expected).max() / np.linalg.norm(flat.max(0) - flat.min(0)))


STRIP = np.array([[0, 0, 0], [0.5, 0, 0], [0, 1, 0], [0.5, 1, 0], [0, 2, 0], [0.5, 2, 0.2]], float)
STRIP_FACES = [[0, 1, 2], [1, 3, 2], [2, 3, 4], [3, 5, 4]]
JOINTS = [[0, 1, 0, 0], [0, 1, 0, 0], [0, 1, 2, 0], [1, 2, 0, 0], [2, 1, 0, 0], [2, 0, 0, 0]]
WEIGHTS = [[0.8, 0.2, 0, 0], [0.6, 0.4, 0, 0], [0.2, 0.5, 0.3, 0], [0.5, 0.5, 0, 0],
           [0.7, 0.3, 0, 0], [1, 0, 0, 0]]


def three_joint_chain(b, scene, ibm_time=None):
    """Joints 0 -> 1 -> 2 up y, each with a rest turn; inverse binds from the chain at a
    different, bent pose (so the default pose is not the bind pose). Returns the
    joints' node indices."""
    rests = [((0.1, 0, 0), q_axis([0, 0, 1], 0.3), (1, 1, 1)),
             ((0, 1, 0), q_axis([1, 0, 1], -0.4), (1, 1, 1)),
             ((0, 1, 0), q_axis([0, 1, 0], 0.7), (1, 1, 1))]
    nodes = []
    for j in (2, 1, 0):  # children first in the file: node indices are not joint order
        t, r, s = rests[j]
        fields = {"name": f"j{j}", "translation": list(t), "rotation": list(r)}
        if nodes:
            fields["children"] = [nodes[-1]]
        nodes.append(b.node(root=(j == 0), **fields))
    nodes = nodes[::-1]
    bind = Scene()
    for j, node in enumerate(nodes):
        scene.add(node, nodes[j - 1] if j else None, *rests[j])
        bind.add(node, nodes[j - 1] if j else None, rests[j][0], q_axis([0, 0, 1], 0.2 * j), (1, 1, 1))
    ibm = [np.linalg.inv(bind.world(n, 0.0)) for n in nodes]
    return nodes, ibm


def add_skin(b, nodes, ibm, mesh_fields=None):
    mesh = b.mesh(STRIP, STRIP_FACES, JOINTS_0=b.accessor(JOINTS, UBYTE),
                  WEIGHTS_0=b.accessor(WEIGHTS), **(mesh_fields or {}))
    b.doc.setdefault("skins", []).append({"joints": nodes, "inverseBindMatrices": b.matrices(ibm)})
    return mesh, len(b.doc["skins"]) - 1


def expected_skin(scene, nodes, ibm, times, vertices=STRIP, weights=WEIGHTS):
    frames = []
    for t in times:
        bones = [scene.world(n, t) @ m for n, m in zip(nodes, ibm)]
        frames.append(skinned(vertices, JOINTS, weights, bones))
    return np.array(frames)


# ---------------------------------------------------------------- the cases


def default_pose_of_an_unanimated_skin(tmp_path):
    b, scene = Builder(), Scene()
    nodes, ibm = three_joint_chain(b, scene)
    mesh, skin = add_skin(b, nodes, ibm)
    b.node(name="body", mesh=mesh, skin=skin, translation=[9, 9, 9])  # ignored: skinned
    return b.glb(tmp_path / "default.glb"), None, expected_skin(scene, nodes, ibm, [0.0])


def one_mesh_on_two_nodes(tmp_path):
    """An unskinned mesh under an animated carrier and again on a scaled root node."""
    b, scene = Builder(), Scene()
    mesh = b.mesh(STRIP, STRIP_FACES)
    child = b.node(root=False, name="first", mesh=mesh, translation=[1, 0, 0],
                   rotation=list(q_axis([0, 1, 0], 0.5)))
    carrier = b.node(name="carrier", children=[child])
    second = b.node(name="second", mesh=mesh, translation=[0, 0, 3], scale=[2, 0.5, 1])
    scene.add(carrier)
    scene.add(child, carrier, (1, 0, 0), q_axis([0, 1, 0], 0.5))
    scene.add(second, None, (0, 0, 3), (0, 0, 0, 1), (2, 0.5, 1))
    keys_t = [[0, 0, 0], [0, 2, 0]]
    keys_r = [q_axis([0, 0, 1], 0), q_axis([1, 1, 0], 1.2)]
    b.animation([(carrier, "translation", [0.0, 1.0], keys_t, "LINEAR"),
                 (carrier, "rotation", [0.0, 1.0], keys_r, "LINEAR")])
    scene.animate(carrier, lambda t, rest: (keyed([0, 1], keys_t, t), keyed([0, 1], keys_r, t, rotation=True),
                                            rest[2]))
    times = [0.0, 0.3, 0.75, 1.0]
    expected = [np.concatenate([apply(scene.world(child, t), STRIP), apply(scene.world(second, t), STRIP)])
                for t in times]
    return b.glb(tmp_path / "instanced.glb"), times, np.array(expected)


def apply(m, points):
    return np.asarray(points, float) @ m[:3, :3].T + m[:3, 3]


def two_skins_on_one_mesh(tmp_path):
    """Asset Generator 11's case: one mesh, two nodes, each with its own skin (its own
    chain of joints), both chains animated differently."""
    b, scene = Builder(), Scene()
    first, ibm_first = three_joint_chain(b, scene)
    second, ibm_second = three_joint_chain(b, scene)
    mesh, skin_first = add_skin(b, first, ibm_first)
    b.doc["skins"].append({"joints": second, "inverseBindMatrices": b.matrices(ibm_second)})
    b.node(name="a", mesh=mesh, skin=skin_first)
    b.node(name="b", mesh=mesh, skin=1)
    turn = [q_axis([1, 0, 0], 0), q_axis([1, 0, 0], 1.0)]
    lift = [[0, 1, 0], [0.5, 1.5, -0.5]]
    b.animation([(first[1], "rotation", [0.0, 2.0], turn, "LINEAR"),
                 (second[2], "translation", [0.5, 1.5], lift, "LINEAR")])
    scene.animate(first[1], lambda t, rest: (rest[0], keyed([0, 2], turn, t, rotation=True), rest[2]))
    scene.animate(second[2], lambda t, rest: (keyed([0.5, 1.5], lift, t), rest[1], rest[2]))
    times = [0.0, 0.5, 1.0, 1.7, 2.0]
    expected = np.concatenate([expected_skin(scene, first, ibm_first, times),
                               expected_skin(scene, second, ibm_second, times)], axis=1)
    return b.glb(tmp_path / "two_skins.glb"), times, expected


OFFSETS = np.zeros((2, 6, 3))
OFFSETS[0, 4:] = [[0.3, 0, 0], [0.3, 0, -0.2]]
OFFSETS[1, 1:4] = [[0, 0, 0.5], [0, 0.1, 0.5], [0.2, 0, 0.5]]


def morph_animation_and_default_weights(tmp_path):
    """A skinned mesh with two targets on two nodes: node "a" animated by a cubic weights
    channel, node "b" at its node.weights (overriding mesh.weights), under a turning joint."""
    b, scene = Builder(), Scene()
    nodes, ibm = three_joint_chain(b, scene)
    mesh, skin = add_skin(b, nodes, ibm)
    primitive = b.doc["meshes"][mesh]["primitives"][0]
    primitive["targets"] = [{"POSITION": b.accessor(OFFSETS[m])} for m in range(2)]
    b.doc["meshes"][mesh]["weights"] = [0.5, 0.5]
    node_a = b.node(name="a", mesh=mesh, skin=skin)
    b.node(name="b", mesh=mesh, skin=skin, weights=[1.0, 0.25])
    values = np.array([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5]])
    tangents_in, tangents_out = np.array([[0, 0], [-1, 2], [0.5, 0]]), np.array([[3, -1], [0, 1], [0, 0]])
    output = np.stack([tangents_in, values, tangents_out], axis=1).ravel()
    turn = [q_axis([0, 0, 1], 0.3), q_axis([0, 0, 1], -0.5)]
    b.animation([(node_a, "weights", [0.0, 1.0, 2.0], output, "CUBICSPLINE"),
                 (nodes[0], "rotation", [0.0, 2.0], turn, "LINEAR")])
    scene.animate(nodes[0], lambda t, rest: (rest[0], keyed([0, 2], turn, t, rotation=True), rest[2]))
    times = [0.0, 0.4, 1.0, 1.5, 2.0, 2.5]
    frames = []
    for t in times:
        w_a = keyed([0, 1, 2], values, t, "CUBICSPLINE", tangents=(tangents_in, tangents_out))
        morphed_a = STRIP + np.tensordot(w_a, OFFSETS, axes=1)
        morphed_b = STRIP + np.tensordot([1.0, 0.25], OFFSETS, axes=1)
        frames.append(np.concatenate([expected_skin(scene, nodes, ibm, [t], morphed_a)[0],
                                      expected_skin(scene, nodes, ibm, [t], morphed_b)[0]]))
    return b.glb(tmp_path / "morphs.glb"), times, np.array(frames)


def step_skin(tmp_path):
    b, scene = Builder(), Scene()
    nodes, ibm = three_joint_chain(b, scene)
    mesh, skin = add_skin(b, nodes, ibm)
    b.node(name="body", mesh=mesh, skin=skin)
    key_times = [0.0, 0.5, 1.25]
    turns = [q_axis([0, 0, 1], a) for a in (0.0, 0.8, -0.4)]
    moves = [[0, 1, 0], [0.3, 1, 0], [0, 1.4, 0.2]]
    b.animation([(nodes[1], "rotation", key_times, turns, "STEP"),
                 (nodes[2], "translation", key_times, moves, "STEP")])
    scene.animate(nodes[1], lambda t, rest: (rest[0], keyed(key_times, turns, t, "STEP"), rest[2]))
    scene.animate(nodes[2], lambda t, rest: (keyed(key_times, moves, t, "STEP"), rest[1], rest[2]))
    times = [-0.5, 0.0, 0.25, 0.4999, 0.5, 1.0, 1.25, 3.0]
    return b.glb(tmp_path / "step.glb"), times, expected_skin(scene, nodes, ibm, times)


def cubicspline_skin(tmp_path):
    """Cubic rotation (raw Hermite of quaternions, normalized after), translation and
    non-uniform scale, keyed at times another channel splits."""
    b, scene = Builder(), Scene()
    nodes, ibm = three_joint_chain(b, scene)
    mesh, skin = add_skin(b, nodes, ibm)
    b.node(name="body", mesh=mesh, skin=skin)
    key_times = [0.0, 1.0, 2.0]
    q = np.array([q_axis([0, 0, 1], 0.0), q_axis([0, 1, 1], 0.9), q_axis([1, 0, 0], -0.3)])
    q_in, q_out = np.array([[0, 0, 0, 0], [0.2, -0.1, 0.3, 0], [0, 0.1, 0, 0.2]]), np.array(
        [[0.1, 0, 0.4, 0], [0, 0.3, -0.2, 0.1], [0, 0, 0, 0]])
    s = np.array([[1, 1, 1], [1.5, 0.7, 1], [0.8, 1.2, 2]])
    s_in = np.array([[0, 0, 0], [1, -1, 0.5], [0, 0, 1]])
    s_out = np.array([[0.5, 0, 0], [0, 1, 0], [0, 0, 0]])
    tr = np.array([[0, 1, 0], [0.2, 1.3, 0], [-0.1, 0.9, 0.4]])
    t_in, t_out = np.zeros((3, 3)), np.array([[1, 0, 0], [0, -1, 0.5], [0, 0, 0]])

    def cubic(values, tangent_in, tangent_out):
        return np.stack([tangent_in, values, tangent_out], axis=1).reshape(-1, values.shape[1])

    b.animation([(nodes[1], "rotation", key_times, cubic(q, q_in, q_out), "CUBICSPLINE"),
                 (nodes[1], "scale", key_times, cubic(s, s_in, s_out), "CUBICSPLINE"),
                 (nodes[2], "translation", key_times, cubic(tr, t_in, t_out), "CUBICSPLINE"),
                 (nodes[0], "translation", [0.3, 1.6], [[0.1, 0, 0]] * 2, "STEP")])
    scene.animate(nodes[1], lambda t, rest: (
        rest[0], keyed(key_times, q, t, "CUBICSPLINE", True, (q_in, q_out)),
        keyed(key_times, s, t, "CUBICSPLINE", tangents=(s_in, s_out))))
    scene.animate(nodes[2], lambda t, rest: (
        keyed(key_times, tr, t, "CUBICSPLINE", tangents=(t_in, t_out)), rest[1], rest[2]))
    times = np.linspace(-0.25, 2.25, 26)
    return b.glb(tmp_path / "cubic.glb"), times, expected_skin(scene, nodes, ibm, times)


def non_unit_and_non_normalized_data(tmp_path):
    """A node rotation of length 2, LINEAR key rotations of lengths 3 and 0.5 stored as
    floats and a second channel's as normalized SHORTs, weights as normalized UNSIGNED_BYTE
    summing to 200 / 255, non-uniform rest scale: the answer normalizes each quaternion
    and each vertex's weights (skincli says so in warnings)."""
    b, scene = Builder(), Scene()
    nodes, ibm = three_joint_chain(b, scene)
    b.doc["nodes"][nodes[1]]["rotation"] = list(2 * q_axis([1, 0, 1], -0.4))
    b.doc["nodes"][nodes[2]]["scale"] = [1.5, 0.5, 1.0]
    scene.add(nodes[2], nodes[1], (0, 1, 0), q_axis([0, 1, 0], 0.7), (1.5, 0.5, 1.0))
    stored = np.array([[100, 50, 50, 0], [100, 50, 50, 0], [60, 80, 60, 0], [100, 100, 0, 0],
                       [120, 80, 0, 0], [200, 0, 0, 0]])
    mesh = b.mesh(STRIP, STRIP_FACES, JOINTS_0=b.accessor(JOINTS, UBYTE),
                  WEIGHTS_0=b.accessor(stored, UBYTE, normalized=True))
    b.doc["skins"] = [{"joints": nodes, "inverseBindMatrices": b.matrices(ibm)}]
    b.node(name="body", mesh=mesh, skin=0)
    turns = [3 * q_axis([0, 0, 1], 0.2), 0.5 * q_axis([0, 0, 1], 1.4)]
    short_turns = np.round(np.array([q_axis([1, 0, 0], 0.0), q_axis([1, 0, 0], -0.9)]) * 32767)
    b.animation([(nodes[0], "rotation", [0.0, 1.0], turns, "LINEAR")])
    times_accessor = b.doc["animations"][0]["samplers"][0]["input"]
    b.doc["animations"][0]["samplers"].append(
        {"input": times_accessor, "output": b.accessor(short_turns, SHORT, normalized=True)})
    b.doc["animations"][0]["channels"].append({"sampler": 1, "target": {"node": nodes[2],
                                                                         "path": "rotation"}})
    decoded = np.maximum(short_turns / 32767, -1.0)
    scene.animate(nodes[0], lambda t, rest: (rest[0], keyed([0, 1], turns, t, rotation=True), rest[2]))
    scene.animate(nodes[2], lambda t, rest: (rest[0], keyed([0, 1], decoded, t, rotation=True), rest[2]))
    times = [0.0, 0.2, 0.5, 1.0]
    expected = expected_skin(scene, nodes, ibm, times, weights=stored / 255)
    return b.glb(tmp_path / "non_unit.glb"), times, expected


CASES = {"default pose of an unanimated skin": default_pose_of_an_unanimated_skin,
         "one mesh on two nodes": one_mesh_on_two_nodes,
         "two skins on one mesh": two_skins_on_one_mesh,
         "morph animation and default weights": morph_animation_and_default_weights,
         "STEP skin": step_skin, "CUBICSPLINE skin": cubicspline_skin,
         "non-unit and non-normalized data": non_unit_and_non_normalized_data}
EXPECTED_FINDINGS = {"non-unit and non-normalized data": {"NODE_ROTATION_NON_UNIT", "ACCESSOR_NON_UNIT",
                                                          "ACCESSOR_WEIGHTS_NON_NORMALIZED"}}


def positions_of(rig, times):
    if times is None:  # no animation: the default pose
        assert rig.animations == []
        return rig.deform(rig.rest_pose())[None]
    return rig.deform(rig.sample(np.asarray(times, float)))


@pytest.mark.parametrize("name", list(CASES))
def test_matches_the_gltf_answer(tmp_path, name):
    path, times, expected = CASES[name](tmp_path)
    rig = read_gltf(path)
    assert set(codes(rig)) == EXPECTED_FINDINGS.get(name, set())
    assert measured(positions_of(rig, times), expected) < TOLERANCE


def test_the_default_pose_is_not_the_bind_pose(tmp_path):
    """The unanimated case would pass unnoticed if the default pose were the mesh as
    bound: it is not, by far."""
    path, _, expected = default_pose_of_an_unanimated_skin(tmp_path)
    assert measured(read_gltf(path).mesh.vertices[None], expected) > 0.05
