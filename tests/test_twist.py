"""The twist rig (assets/twist, made by tools/make_twist.py): regenerated bit for bit,
shaped as documented, and showing the candy wrapper of linear blend skinning that dual
quaternions and centers of rotation avoid."""

import importlib.util

import numpy as np
import pytest

import skincli
from skincli import quat
from skincli.skinning import deform
from tests.conftest import ROOT
from tests.helpers import angle_between

TWIST = ROOT / "assets" / "twist"
RADIUS = 0.1


@pytest.fixture(scope="module")
def rig():
    return skincli.load(TWIST)


def make_twist_module():
    spec = importlib.util.spec_from_file_location("make_twist", ROOT / "tools" / "make_twist.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_regenerates_bit_for_bit(tmp_path):
    assert make_twist_module().main([str(tmp_path)]) == 0
    written = sorted(p.name for p in tmp_path.iterdir())
    assert written == ["twist.anim", "twist.obj", "twist.skel", "twist.weights"]
    for name in written:
        assert (tmp_path / name).read_bytes() == (TWIST / name).read_bytes(), name


def test_shape_joints_weights_and_clips(rig):
    vertices = rig.mesh.vertices
    assert np.ptp(vertices[:, 0]) == 1.0
    np.testing.assert_allclose(np.abs(np.linalg.norm(vertices[:, 1:], axis=1)).max(), RADIUS)
    np.testing.assert_allclose(rig.rest_pose().translations, [[0, 0, 0], [0.5, 0, 0], [1, 0, 0]], atol=1e-12)
    middle = rig.skin.joint_weights(1)
    np.testing.assert_allclose(middle[vertices[:, 0] <= 0.3], 0.0, atol=1e-8)
    np.testing.assert_allclose(middle[vertices[:, 0] >= 0.7], 1.0, atol=1e-8)
    np.testing.assert_allclose(middle[vertices[:, 0] == 0.5], 0.5, atol=1e-8)
    # Outward normals: each agrees with the area-weighted normal of its faces.
    from skincli.model import vertex_normals

    assert np.min(np.sum(vertex_normals(vertices, rig.mesh.faces) * rig.mesh.normals, axis=1)) > 0.99
    for name, axis, degrees in (("twist", [1, 0, 0], 180.0), ("bend", [0, 0, 1], 120.0)):
        clip = rig.clip(name)
        assert clip.frame_count == 25 and clip.fps == 24
        angles = np.degrees(angle_between(clip.rotations[:, 1], quat.identity()))
        np.testing.assert_allclose(angles, np.linspace(0.0, degrees, 25), atol=1e-9)
        turning = clip.rotations[1:, 1, :3]
        np.testing.assert_allclose(turning / np.linalg.norm(turning, axis=1, keepdims=True),
                                   np.tile(axis, (24, 1)), atol=1e-12)


def distance_to_bones(points, joints):
    """(V,) distance of each point to the polyline through the posed joints."""
    best = np.full(len(points), np.inf)
    for a, b in zip(joints[:-1], joints[1:]):
        u = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + u[:, None] * (b - a)), axis=1))
    return best


def posed(rig, clip, method, tmp_path):
    pose = rig.sample(rig.clip(clip).times[-1], animation=clip)
    positions, normals = deform(rig.mesh, rig.skin, pose, method)
    return positions, normals, distance_to_bones(positions, pose.translations)


def test_half_turn_twist_collapses_lbs_but_not_dqs_or_cor(rig, tmp_path):
    vertices = rig.mesh.vertices
    ring = (vertices[:, 0] == 0.5) & (np.linalg.norm(vertices[:, 1:], axis=1) > RADIUS / 2)
    assert ring.sum() == 32
    radius = {m: float(posed(rig, "twist", m, tmp_path)[2][ring].mean() / RADIUS)
              for m in ("lbs", "dqs", "cor")}
    print(f"mean radius at the middle joint after 180 degrees of twist, share of rest: {radius}")
    assert radius["lbs"] < 0.3
    assert radius["dqs"] > 0.9 and radius["cor"] > 0.9


def test_bend_bulges_less_with_centers_of_rotation_than_with_dqs(rig, tmp_path):
    side = np.linalg.norm(rig.mesh.vertices[:, 1:], axis=1) > RADIUS * (1 - 1e-9)
    bulge = {m: float(posed(rig, "bend", m, tmp_path)[2][side].max() / RADIUS - 1) for m in ("dqs", "cor")}
    print(f"largest bulge beyond the rest radius after a 120 degree bend, share of radius: {bulge}")
    assert bulge["dqs"] > 0.05  # the bulge DQS is known for
    assert 0.0 <= bulge["cor"] < bulge["dqs"]


def test_skinned_normals_stay_unit(rig, tmp_path):
    for method in ("dqs", "cor"):
        _, normals, _ = posed(rig, "bend", method, tmp_path)
        np.testing.assert_allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-12)
