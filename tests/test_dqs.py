"""Dual quaternion skinning: closed forms, a per-vertex transcription of Blender's
"Preserve Volume" code, and Blender's own results on the shared glTF models."""

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.linalg import polar
from scipy.spatial.transform import Rotation

from skincli.skinning.dqs import dual_quaternion_blend
from skincli.skinning import linear_blend, normalize_weights
from tests.helpers import quat_to_matrix_reference, random_unit_quaternions, trs_matrix

seeds = st.integers(0, 2**32 - 1)


# ---------------------------------------------------------------- an independent DQS


def hamilton(a, b):
    """Quaternion product in (w, x, y, z) order, written out."""
    aw, av, bw, bv = a[0], np.asarray(a[1:]), b[0], np.asarray(b[1:])
    return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])


def blender_dual_quaternion(basemat, mat, pivot):
    """Blender's mat4_to_dquat(basemat, mat) followed by add_weighted_dq_dq_pivot's scale
    correction at ``pivot``, transcribed per bone: returns (q0, qe) in (w, x, y, z)."""
    base_rs = mat @ basemat
    base_r = np.eye(4)
    base_r[:3, :3] = base_rs[:3, :3] / np.linalg.norm(base_rs[:3, :3], axis=0)  # unsheared scale
    base_r[:3, 3] = base_rs[:3, 3]
    rigid = base_r @ np.linalg.inv(basemat)
    scale = basemat @ (np.linalg.inv(base_r) @ base_rs) @ np.linalg.inv(basemat)
    x, y, z, w = Rotation.from_matrix(rigid[:3, :3]).as_quat()
    q0 = np.array([w, x, y, z])
    moved = (scale @ np.append(pivot, 1.0))[:3] - pivot
    translation = rigid[:3, 3] + rigid[:3, :3] @ moved
    return q0, 0.5 * hamilton(np.concatenate([[0.0], translation]), q0)


def reference_dqs(vertices, indices, weights, bind, pose, normals=None):
    """Per-vertex DLB (Kavan et al. 2008) over Blender's per-bone dual quaternions, each
    aligned with the vertex's strongest bone. bind, pose: (B, 4, 4) bone rest and posed
    matrices (the skinning matrix is pose @ inv(bind)). Returns positions and the
    normals turned by each vertex's blended rotation."""
    out, turned = np.zeros_like(vertices), np.zeros_like(vertices)
    for v, p in enumerate(vertices):
        dqs = [blender_dual_quaternion(bind[i], pose[i] @ np.linalg.inv(bind[i]), p) for i in indices[v]]
        pivot = dqs[int(np.argmax(weights[v]))][0]
        real, dual = np.zeros(4), np.zeros(4)
        for (q0, qe), w in zip(dqs, weights[v]):
            sign = 1.0 if q0 @ pivot >= 0 else -1.0
            real += sign * w * q0
            dual += sign * w * qe
        length = np.linalg.norm(real)
        real, dual = real / length, dual / length
        rotation = quat_to_matrix_reference(np.append(real[1:], real[0]))
        conjugate = real * np.array([1.0, -1.0, -1.0, -1.0])
        out[v] = rotation @ p + 2.0 * hamilton(dual, conjugate)[1:]
        if normals is not None:
            turned[v] = rotation @ normals[v]
    return out, turned


def random_rigid(rng, count):
    return np.array([trs_matrix(rng.normal(size=3), q) for q in random_unit_quaternions(rng, (count,))])


def random_skin(rng, vertex_count, bones, influences):
    indices = np.array([rng.choice(bones, influences, replace=False) for _ in range(vertex_count)], np.int32)
    return indices, normalize_weights(rng.uniform(0.05, 1.0, size=(vertex_count, influences)))


# ---------------------------------------------------------------- closed forms


@given(seeds, st.integers(1, 4))
@settings(max_examples=30)
def test_single_joint_is_the_rigid_transform(seed, influences):
    # Every influence names the same joint, with any weights: one rigid motion.
    rng = np.random.default_rng(seed)
    matrix = random_rigid(rng, 1)
    vertices = rng.normal(size=(15, 3))
    normals = rng.normal(size=(15, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    indices = np.zeros((15, influences), np.int32)
    weights = normalize_weights(rng.uniform(size=(15, influences)))
    positions, skinned_normals = dual_quaternion_blend(vertices, normals, indices, weights, matrix)
    np.testing.assert_allclose(positions, vertices @ matrix[0, :3, :3].T + matrix[0, :3, 3], atol=1e-12)
    np.testing.assert_allclose(skinned_normals, normals @ matrix[0, :3, :3].T, atol=1e-12)


@given(seeds)
@settings(max_examples=30)
def test_equal_rotations_blend_like_lbs(seed):
    # Same rotation, different translations: LBS is exact (R p + Σ w t) and DQS agrees.
    rng = np.random.default_rng(seed)
    rotation = random_unit_quaternions(rng, ())
    matrices = np.array([trs_matrix(rng.normal(size=3), rotation) for _ in range(4)])
    vertices = rng.normal(size=(25, 3))
    indices, weights = random_skin(rng, 25, 4, 3)
    expected, _ = linear_blend(vertices, None, indices, weights, matrices)
    positions, _ = dual_quaternion_blend(vertices, None, indices, weights, matrices)
    np.testing.assert_allclose(positions, expected, atol=1e-12)


def test_half_way_between_two_turns_about_one_axis_is_the_mean_turn():
    pivot, axis = np.array([0.3, -1.0, 2.0]), np.array([1.0, 2.0, 2.0]) / 3.0
    turns = []
    for angle in (0.4, 1.9):
        m = np.eye(4)
        m[:3, :3] = Rotation.from_rotvec(angle * axis).as_matrix()
        m[:3, 3] = pivot - m[:3, :3] @ pivot
        turns.append(m)
    vertices = np.random.default_rng(1).normal(size=(10, 3))
    indices = np.tile([0, 1], (10, 1)).astype(np.int32)
    positions, _ = dual_quaternion_blend(vertices, None, indices, np.full((10, 2), 0.5), np.array(turns))
    mean_turn = Rotation.from_rotvec(1.15 * axis).as_matrix()
    np.testing.assert_allclose(positions, (vertices - pivot) @ mean_turn.T + pivot, atol=1e-12)


def test_turns_either_side_of_half_a_turn_blend_the_short_way():
    # +170 and -170 degrees are 20 degrees apart through 180: the blend must be 180, not 0.
    axis = np.array([0.0, 0.0, 1.0])
    turns = np.tile(np.eye(4), (2, 1, 1))
    for m, angle in zip(turns, np.radians([170.0, -170.0])):
        m[:3, :3] = Rotation.from_rotvec(angle * axis).as_matrix()
    vertices = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 1.0]])
    positions, _ = dual_quaternion_blend(vertices, None, np.array([[0, 1], [0, 1]], np.int32),
                                         np.full((2, 2), 0.5), turns)
    np.testing.assert_allclose(positions, vertices * [-1.0, -1.0, 1.0], atol=1e-12)


def test_blend_of_identity_and_a_screw_is_the_closed_form_screw():
    # Identity (weight a) and a screw (turn theta about n through c, slide d along n),
    # weight b: with r = cos(theta/2) + sin(theta/2) n the blend is (a + b r) + e b (d/2) n r,
    # so it turns by phi = 2 atan2(b sin(theta/2), a + b cos(theta/2)) about the same
    # axis and slides d b (a cos(theta/2) + b) / |a + b r|^2 along it (worked by hand).
    n, c, theta, d = np.array([0.0, 0.6, 0.8]), np.array([1.0, 0.0, -0.5]), 2.0, 0.7
    screw = np.eye(4)
    screw[:3, :3] = Rotation.from_rotvec(theta * n).as_matrix()
    screw[:3, 3] = c - screw[:3, :3] @ c + d * n
    a, b = 0.7, 0.3
    vertices = np.random.default_rng(4).normal(size=(6, 3))
    positions, _ = dual_quaternion_blend(vertices, None, np.tile([0, 1], (6, 1)).astype(np.int32),
                                         np.tile([a, b], (6, 1)), np.array([np.eye(4), screw]))
    cos, sin = np.cos(theta / 2), np.sin(theta / 2)
    phi = 2 * np.arctan2(b * sin, a + b * cos)
    slide = d * b * (a * cos + b) / (a * a + b * b + 2 * a * b * cos)
    turn = Rotation.from_rotvec(phi * n).as_matrix()
    np.testing.assert_allclose(positions, (vertices - c) @ turn.T + c + slide * n, atol=1e-12)


# ---------------------------------------------------------------- scale, as Blender does


@given(seeds)
@settings(max_examples=25)
def test_matches_blenders_preserve_volume_with_scaled_bones(seed):
    rng = np.random.default_rng(seed)
    bones = 4
    bind = random_rigid(rng, bones)
    pose = random_rigid(rng, bones) @ np.array([np.diag(np.append(rng.uniform(0.5, 2.0, 3), 1.0))
                                                for _ in range(bones)])
    vertices = rng.normal(size=(12, 3))
    indices, weights = random_skin(rng, 12, bones, 3)
    skinning = pose @ np.linalg.inv(bind)
    positions, _ = dual_quaternion_blend(vertices, None, indices, weights, skinning)
    np.testing.assert_allclose(positions, reference_dqs(vertices, indices, weights, bind, pose)[0],
                               atol=1e-9)


@pytest.mark.parametrize("scale", [(2.0, 0.5, 1.5), (-1.0, 1.0, 1.0), (0.7, 0.7, 0.7)])
def test_a_single_scaled_or_mirrored_bone_moves_vertices_like_its_matrix(scale):
    rng = np.random.default_rng(7)
    matrix = random_rigid(rng, 1) @ np.diag(np.append(scale, 1.0)) @ random_rigid(rng, 1)
    vertices = rng.normal(size=(10, 3))
    positions, _ = dual_quaternion_blend(vertices, None, np.zeros((10, 2), np.int32),
                                         np.full((10, 2), 0.5), matrix)
    np.testing.assert_allclose(positions, vertices @ matrix[0, :3, :3].T + matrix[0, :3, 3], atol=1e-12)


@given(seeds)
@settings(max_examples=25)
def test_rigid_bones_match_the_textbook_blend_and_normals_turn_with_it(seed):
    rng = np.random.default_rng(seed)
    bind, pose = random_rigid(rng, 5), random_rigid(rng, 5)
    vertices = rng.normal(size=(20, 3))
    normals = rng.normal(size=(20, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    indices, weights = random_skin(rng, 20, 5, 4)
    skinning = pose @ np.linalg.inv(bind)
    positions, skinned_normals = dual_quaternion_blend(vertices, normals, indices, weights, skinning)
    expected, expected_normals = reference_dqs(vertices, indices, weights, bind, pose, normals)
    np.testing.assert_allclose(positions, expected, atol=1e-9)
    np.testing.assert_allclose(skinned_normals, expected_normals, atol=1e-9)


def test_frames_are_vectorized():
    rng = np.random.default_rng(11)
    frames = np.array([random_rigid(rng, 3) for _ in range(4)])  # (F, B, 4, 4)
    vertices = rng.normal(size=(9, 3))
    indices, weights = random_skin(rng, 9, 3, 2)
    together, _ = dual_quaternion_blend(vertices, None, indices, weights, frames)
    one_by_one = [dual_quaternion_blend(vertices, None, indices, weights, f)[0] for f in frames]
    np.testing.assert_allclose(together, np.array(one_by_one), atol=1e-14)


def test_polar_rotation_matches_scipy():
    from skincli.skinning.dqs import bone_rotations

    rng = np.random.default_rng(5)
    scales = [np.diag(np.append(rng.uniform(0.3, 3, 3), 1)) for _ in range(6)]
    matrices = random_rigid(rng, 6) @ np.array(scales)
    matrices[..., :3, :3] += 0.1 * rng.normal(size=(6, 3, 3))  # shear too
    rotations, rigid = bone_rotations(matrices)
    assert not rigid
    for m, r in zip(matrices, rotations):
        u, _ = polar(m[:3, :3])
        np.testing.assert_allclose(r, u * np.sign(np.linalg.det(u)), atol=1e-12)


# ---------------------------------------------------------------- whole rigs


def test_arm_deforms_end_to_end(arm_rig):
    pose = arm_rig.sample(np.linspace(0.0, 1.0, 5), animation="bend")
    positions, normals = arm_rig.deform(pose, method="dqs", normals=True)
    assert positions.shape == (5, arm_rig.mesh.vertex_count, 3)
    np.testing.assert_allclose(arm_rig.deform(arm_rig.rest_pose(), method="dqs"), arm_rig.mesh.vertices,
                               atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-12)
    # A vertex bound to one bone moves rigidly whatever the method.
    single = arm_rig.skin.weights.max(axis=1) > 1 - 1e-12
    assert single.any() and not single.all()
    lbs = arm_rig.deform(pose)
    np.testing.assert_allclose(positions[:, single], lbs[:, single], atol=1e-9)
    assert np.abs(positions[:, ~single] - lbs[:, ~single]).max() > 1e-3


MODELS = {"Fox": "Fox.glb", "RiggedSimple": "RiggedSimple.glb"}


def load_gltf_or_skip(path):
    try:
        from skincli.formats.gltf import read_gltf
    except ImportError as error:
        pytest.skip(f"glTF reader not available: {error}")
    return read_gltf(path)


def reference_files():
    folder = Path(__file__).resolve().parent.parent.parent / "shared" / "fixtures" / "reference"
    return sorted(p.name for p in folder.glob("*_dqs.npz")) or ["(none)"]


@pytest.mark.parametrize("name", reference_files())
def test_matches_blender_preserve_volume(shared, name):
    path = shared / "fixtures" / "reference" / name
    if not path.is_file():
        pytest.skip("no *_dqs.npz references in ../shared")
    reference = np.load(path)
    rig = load_gltf_or_skip(shared / "fixtures" / "gltf" / MODELS[name.split("_")[0]])
    pose = rig.sample(reference["times"], animation=int(reference["animation_index"]))
    positions = rig.deform(pose, method="dqs")
    expected = reference["positions"]
    diagonal = np.linalg.norm(np.ptp(expected.reshape(-1, 3), axis=0))
    assert positions.shape == expected.shape
    assert np.abs(positions - expected).max() < 1e-4 * diagonal


def test_fox_deforms_end_to_end(shared):
    rig = load_gltf_or_skip(shared / "fixtures" / "gltf" / "Fox.glb")
    pose = rig.sample(np.linspace(0.0, 1.0, 3), animation="Walk")
    positions, normals = rig.deform(pose, method="dqs", normals=True)
    assert positions.shape == (3, rig.mesh.vertex_count, 3) and np.all(np.isfinite(positions))
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-9)
