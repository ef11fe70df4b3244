import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skincli import quat
from tests.helpers import angle_between, quat_to_matrix_reference, random_unit_quaternions

seeds = st.integers(0, 2**32 - 1)


@given(seeds)
def test_to_matrix_matches_rodrigues(seed):
    q = random_unit_quaternions(np.random.default_rng(seed), (5,))
    for qi, m in zip(q, quat.to_matrix(q)):
        np.testing.assert_allclose(m, quat_to_matrix_reference(qi), atol=1e-12)


@given(seeds)
def test_product_is_matrix_product_and_rotate_is_matrix_vector(seed):
    rng = np.random.default_rng(seed)
    a, b = random_unit_quaternions(rng, (2, 6))
    v = rng.normal(size=(6, 3))
    np.testing.assert_allclose(quat.to_matrix(quat.multiply(a, b)),
                               quat.to_matrix(a) @ quat.to_matrix(b), atol=1e-12)
    np.testing.assert_allclose(quat.rotate(a, v), np.einsum("nij,nj->ni", quat.to_matrix(a), v),
                               atol=1e-12)


@given(seeds)
def test_conjugate_inverts_and_from_matrix_round_trips(seed):
    q = random_unit_quaternions(np.random.default_rng(seed), (8,))
    np.testing.assert_allclose(quat.multiply(q, quat.conjugate(q)), quat.identity(8), atol=1e-12)
    back = quat.from_matrix(quat.to_matrix(q))
    # same rotation: q or -q
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=-1)), 1.0, atol=1e-12)
    assert np.all(back[:, 3] >= 0)


def test_from_matrix_near_180_degrees():
    q = quat.from_axis_angle(np.array([[1.0, 1.0, 0.0], [0, 0, 1.0]]), np.array([np.pi, np.pi - 1e-9]))
    back = quat.from_matrix(quat.to_matrix(q))
    np.testing.assert_allclose(quat.to_matrix(back), quat.to_matrix(q), atol=1e-9)


@given(seeds)
@settings(max_examples=50)
def test_slerp_endpoints_unit_norm_constant_speed(seed):
    rng = np.random.default_rng(seed)
    a, b = random_unit_quaternions(rng, (2,))
    u = np.linspace(0, 1, 11)
    path = quat.slerp(np.broadcast_to(a, (11, 4)), np.broadcast_to(b, (11, 4)), u)
    np.testing.assert_allclose(np.linalg.norm(path, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(quat.to_matrix(path[0]), quat.to_matrix(a), atol=1e-9)
    np.testing.assert_allclose(quat.to_matrix(path[-1]), quat.to_matrix(b), atol=1e-9)
    steps = angle_between(path[:-1], path[1:])
    total = angle_between(a, b)
    np.testing.assert_allclose(steps, total / 10, atol=1e-7)


def test_slerp_takes_the_short_way():
    a = quat.from_axis_angle(np.array([0, 0, 1.0]), np.array(0.0))
    # The same rotation as +30 degrees, written in the far hemisphere.
    b = -quat.from_axis_angle(np.array([0, 0, 1.0]), np.array(np.radians(30)))
    mid = quat.slerp(a, b, 0.5)
    assert np.degrees(angle_between(a, mid)) == pytest.approx(15, abs=1e-9)


def test_slerp_small_angle_is_stable():
    a = quat.identity()
    b = quat.from_axis_angle(np.array([0, 1.0, 0]), np.array(1e-9))
    mid = quat.slerp(a, b, 0.5)
    assert np.all(np.isfinite(mid))
    assert angle_between(a, mid) == pytest.approx(0.5e-9, abs=1e-12)


def test_euler_orders_compose_intrinsically():
    angles = np.radians([30.0, 45.0, 60.0])
    q = quat.from_euler(angles, "ZXY")
    rz = quat_to_matrix_reference(quat.from_axis_angle(np.array([0, 0, 1.0]), angles[0]))
    rx = quat_to_matrix_reference(quat.from_axis_angle(np.array([1.0, 0, 0]), angles[1]))
    ry = quat_to_matrix_reference(quat.from_axis_angle(np.array([0, 1.0, 0]), angles[2]))
    np.testing.assert_allclose(quat.to_matrix(q), rz @ rx @ ry, atol=1e-12)
