"""Morph targets: weights sampled like any channel, applied before skinning, against a
blend computed by hand."""

import numpy as np
import pytest

from skincli.model import CUBICSPLINE, STEP, Clip, Mesh, MorphTargets, Skeleton, Skin
from skincli.rig import Rig
from skincli.sample import sample_morph_weights
from skincli.skinning import Deformer
from tests.helpers import trs_matrix


def square_rig(morph_weights=None, modes=None, tangents=None):
    """A unit square bound to two joints; target 0 lifts vertex 2 by 1 in z, target 1
    moves vertices 2 and 3 by (0.5, 0, 0)."""
    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    mesh = Mesh(vertices, [[0, 1, 2], [0, 2, 3]])
    dense = np.zeros((2, 4, 3))
    dense[0, 2] = [0, 0, 1]
    dense[1, 2:] = [0.5, 0, 0]
    mesh.morphs = MorphTargets.from_dense(dense, names=["lift", "shift"], defaults=[0.25, 0.0])
    skeleton = Skeleton(["root", "top"], [-1, 0], np.array([[0, 0, 0], [0, 1, 0]], float),
                        np.array([[0, 0, 0, 1.0]] * 2))
    skin = Skin(np.array([[0], [0], [1], [1]], np.int32), np.ones((4, 1)), np.array([0, 1], np.int32),
                np.stack([np.eye(4), np.linalg.inv(trs_matrix([0, 1, 0], [0, 0, 0, 1]))]))
    clips = []
    if morph_weights is not None:
        frames = len(morph_weights)
        clips.append(Clip("faces", np.arange(frames) / 2.0,
                          np.repeat(skeleton.rest_translations[None], frames, 0),
                          np.repeat(skeleton.rest_rotations[None], frames, 0), fps=2.0,
                          morph_weights=np.asarray(morph_weights, float),
                          morph_interpolation=modes, morph_tangents=tangents))
    return Rig(skeleton, clips, mesh, skin, name="square")


def test_only_moved_vertices_are_stored():
    rig = square_rig()
    assert rig.mesh.morphs.vertices.tolist() == [2, 3] and rig.mesh.morphs.positions.shape == (2, 2, 3)


def test_default_weights_deform_the_rest_pose():
    rig = square_rig()
    positions = rig.deform(rig.rest_pose())
    expected = rig.mesh.vertices.copy()
    expected[2] += 0.25 * np.array([0, 0, 1])
    np.testing.assert_allclose(positions, expected, atol=1e-15)


def test_animated_weights_interpolate_and_skin_after_morphing():
    rig = square_rig([[0.0, 0.0], [1.0, 0.5], [0.0, 1.0]])
    pose = rig.sample(np.array([0.0, 0.25, 0.5, 0.75]), "faces")
    np.testing.assert_allclose(pose.morph_weights, [[0, 0], [0.5, 0.25], [1, 0.5], [0.5, 0.75]])
    # Turn the top joint 90 degrees about z: vertices 2 and 3 rotate about (0, 1, 0).
    turned = rig.sample(0.5, "faces")
    bone = trs_matrix([0, 1, 0], [0, 0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    skin = rig.skin
    bones = np.stack([np.eye(4), bone @ skin.inverse_bind[1]])
    positions, _ = Deformer(rig.mesh, skin)(bones[None], turned.morph_weights[None])
    morphed = rig.mesh.vertices[2:] + np.array([[0.25, 0, 1.0], [0.25, 0, 0]])  # w = (1, 0.5)
    by_hand = (bones[1, :3, :3] @ morphed.T).T + bones[1, :3, 3]
    np.testing.assert_allclose(positions[0, 2:], by_hand, atol=1e-14)
    np.testing.assert_allclose(positions[0, :2], rig.mesh.vertices[:2], atol=1e-15)


@pytest.mark.parametrize("method", ["dqs", "cor"])
def test_every_method_morphs_before_skinning(method):
    rig = square_rig([[0.0, 0.0], [1.0, 1.0]])
    pose = rig.sample(0.5, "faces")
    lbs = rig.deform(pose)
    assert np.allclose(rig.deform(pose, method=method), lbs, atol=1e-12)  # one bone per vertex


def test_step_and_cubic_weight_channels():
    weights = np.array([[0.0, 0.0], [1.0, 1.0]])
    rig = square_rig(weights, modes=np.array([STEP, CUBICSPLINE], np.uint8),
                     tangents=(np.zeros((2, 2)), np.zeros((2, 2))))
    sampled = sample_morph_weights(rig.clip("faces"), np.array([0.25, 0.5]), rig.mesh.morphs.defaults)
    # step holds the first key until the next; cubic with flat tangents is smoothstep.
    np.testing.assert_allclose(sampled, [[0.0, 0.5], [1.0, 1.0]])


def test_a_clip_without_weight_channels_keeps_the_defaults():
    rig = square_rig()
    assert np.array_equal(sample_morph_weights(None, np.zeros(3), rig.mesh.morphs.defaults),
                          np.tile([0.25, 0.0], (3, 1)))
