"""Forward kinematics and T B^-1 against plain 4x4 matrix products."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from skincli import pose, quat
from skincli.model import Skeleton, Skin
from tests.helpers import random_parents, random_unit_quaternions, trs_matrix

seeds = st.integers(0, 2**32 - 1)


def reference_globals(parents, t, q, s=None):
    """G_j = G_parent @ L_j by an explicit loop over joints of one frame."""
    out = []
    for j, p in enumerate(parents):
        local = trs_matrix(t[j], q[j], (1, 1, 1) if s is None else s[j])
        out.append(local if p < 0 else out[p] @ local)
    return np.array(out)


def random_skeleton(rng, joints):
    parents = random_parents(rng, joints)
    return Skeleton([f"j{i}" for i in range(joints)], parents, rng.normal(size=(joints, 3)),
                    random_unit_quaternions(rng, (joints,)))


@given(seeds, st.integers(1, 30))
@settings(max_examples=60)
def test_fk_equals_matrix_composition(seed, joints):
    rng = np.random.default_rng(seed)
    skeleton = random_skeleton(rng, joints)
    frames = 3
    t = rng.normal(size=(frames, joints, 3))
    q = random_unit_quaternions(rng, (frames, joints))
    result = pose.forward_kinematics(skeleton, t, q)
    for f in range(frames):
        expected = reference_globals(skeleton.parents, t[f], q[f])
        np.testing.assert_allclose(result.matrices[f], expected, atol=1e-10)
        np.testing.assert_allclose(result.translations[f], expected[:, :3, 3], atol=1e-10)
    np.testing.assert_allclose(np.linalg.norm(result.rotations, axis=-1), 1.0, atol=1e-12)


@given(seeds, st.integers(1, 12))
@settings(max_examples=40)
def test_fk_with_non_uniform_scale_equals_matrix_composition(seed, joints):
    rng = np.random.default_rng(seed)
    skeleton = random_skeleton(rng, joints)
    t = rng.normal(size=(joints, 3))
    q = random_unit_quaternions(rng, (joints,))
    s = rng.uniform(0.5, 2.0, size=(joints, 3))
    result = pose.forward_kinematics(skeleton, t, q, s)
    np.testing.assert_allclose(result.matrices, reference_globals(skeleton.parents, t, q, s),
                               atol=1e-10)


@given(seeds)
def test_skinning_matrices_pick_each_bones_joint(seed):
    rng = np.random.default_rng(seed)
    skeleton = random_skeleton(rng, 6)
    posed = pose.forward_kinematics(skeleton, skeleton.rest_translations, skeleton.rest_rotations)
    bones = np.array([5, 0, 3], np.int32)
    inverse_bind = np.array([trs_matrix(rng.normal(size=3), random_unit_quaternions(rng, ())) for _ in bones])
    skin = Skin(np.zeros((1, 1), np.int32), np.ones((1, 1)), bones, inverse_bind)
    result = pose.skinning_matrices(posed, skin)
    for b, j in enumerate(bones):
        np.testing.assert_allclose(result[b], posed.matrices[j] @ inverse_bind[b], atol=1e-12)


def test_depth_levels_cover_every_joint_once():
    parents = np.array([-1, 0, 1, 0, 3, -1, 5])
    skeleton = Skeleton(list("abcdefg"), parents, np.zeros((7, 3)), quat.identity(7))
    levels = skeleton.depth_levels
    assert sorted(np.concatenate(levels).tolist()) == list(range(7))
    assert [sorted(level.tolist()) for level in levels] == [[0, 5], [1, 3, 6], [2, 4]]
