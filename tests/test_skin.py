"""Linear blend skinning against the textbook per-vertex formula."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from skincli.skinning import limit_influences, linear_blend, normalize_weights
from tests.helpers import random_unit_quaternions, trs_matrix

seeds = st.integers(0, 2**32 - 1)


def textbook_lbs(vertices, indices, weights, matrices):
    out = np.zeros_like(vertices)
    for v, p in enumerate(vertices):
        for i, w in zip(indices[v], weights[v]):
            out[v] += w * (matrices[i] @ np.append(p, 1.0))[:3]
    return out


@given(seeds, st.integers(1, 6))
@settings(max_examples=40)
def test_lbs_equals_textbook_formula(seed, influences):
    rng = np.random.default_rng(seed)
    bones, count = 5, 20
    matrices = np.array([trs_matrix(rng.normal(size=3), q) for q in random_unit_quaternions(rng, (bones,))])
    vertices = rng.normal(size=(count, 3))
    indices = rng.integers(0, bones, size=(count, influences)).astype(np.int32)
    weights = normalize_weights(rng.uniform(size=(count, influences)))
    positions, _ = linear_blend(vertices, None, indices, weights, matrices)
    np.testing.assert_allclose(positions, textbook_lbs(vertices, indices, weights, matrices), atol=1e-10)


def test_rigid_bone_rotates_normals():
    rng = np.random.default_rng(3)
    q = random_unit_quaternions(rng, (1,))
    m = trs_matrix([1.0, 2.0, 3.0], q[0])[None]
    normals = rng.normal(size=(4, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    _, skinned = linear_blend(rng.normal(size=(4, 3)), normals, np.zeros((4, 1), np.int32),
                              np.ones((4, 1)), m)
    np.testing.assert_allclose(skinned, normals @ m[0, :3, :3].T, atol=1e-12)


def test_bind_pose_reproduces_rest_mesh(arm_rig):
    positions, normals = arm_rig.deform(arm_rig.rest_pose(), normals=True)
    np.testing.assert_allclose(positions, arm_rig.mesh.vertices, atol=1e-6)
    np.testing.assert_allclose(normals, arm_rig.mesh.normals, atol=1e-6)


def test_frame_zero_of_a_clip_in_bind_pose_reproduces_rest(arm_rig):
    # The arm's "bend" clip starts in its bind pose.
    np.testing.assert_allclose(arm_rig.deform(arm_rig.sample(0.0)), arm_rig.mesh.vertices, atol=1e-6)


@given(seeds, st.integers(1, 8), st.integers(1, 8))
def test_max_influences_keeps_largest_and_sums_to_one(seed, influences, keep):
    rng = np.random.default_rng(seed)
    weights = normalize_weights(rng.uniform(size=(30, influences)))
    indices = np.tile(np.arange(influences, dtype=np.int32), (30, 1))
    kept_indices, kept = limit_influences(indices, weights, keep)
    assert kept.shape[1] == min(keep, influences)
    np.testing.assert_allclose(kept.sum(axis=1), 1.0, atol=1e-12)
    for v in range(30):
        largest = np.sort(weights[v])[::-1][: kept.shape[1]]
        np.testing.assert_allclose(np.sort(weights[v, kept_indices[v]])[::-1], largest)


def test_all_zero_weights_do_not_divide_by_zero():
    result = normalize_weights(np.array([[0.0, 0.0], [1.0, 3.0]]))
    np.testing.assert_allclose(result, [[1.0, 0.0], [0.25, 0.75]])
