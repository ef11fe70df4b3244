"""skincli.libm and skincli.products: the same values as the C library and as numpy's
own products, computed in an order that does not depend on the CPU."""

import math

import numpy as np
import pytest

from skincli import libm, products


@pytest.mark.parametrize("size", [7, 50_000])  # per element through math, and compiled
def test_libm_gives_the_c_library_s_values(size):
    x = np.random.default_rng(1).uniform(-2.0, 2.0, size)
    for ours, reference in ((libm.sin, math.sin), (libm.cos, math.cos), (libm.exp, math.exp)):
        assert np.array_equal(ours(x), [reference(v) for v in x])
    inside = np.clip(x, -1.0, 1.0)
    assert np.array_equal(libm.acos(inside), [math.acos(v) for v in inside])
    assert np.array_equal(libm.log2(np.abs(x) + 0.5), [math.log2(v) for v in np.abs(x) + 0.5])


def test_libm_edge_cases_follow_numpy():
    with np.errstate(invalid="ignore", divide="ignore"):
        for values in (np.array([1.5, -1.0, 1.0, np.nan]), np.full(5000, 2.0)):
            np.testing.assert_array_equal(np.isnan(libm.acos(values)), np.isnan(np.arccos(values)))
        np.testing.assert_array_equal(libm.log2(np.array([0.0, -1.0, 8.0])), [-np.inf, np.nan, 3.0])
    assert libm.sin(np.float64(0.5)).shape == () and libm.sin([[0.0]]).shape == (1, 1)


def test_products_agree_with_numpy_and_sum_in_order():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(5, 3, 4, 4)), rng.normal(size=(3, 4, 4))
    np.testing.assert_allclose(products.matmul(a, b), a @ b, rtol=1e-13, atol=1e-13)
    v = rng.normal(size=(5, 3, 3))
    np.testing.assert_allclose(products.transform_points(a, v),
                               np.einsum("...ij,...j->...i", a[..., :3, :3], v) + a[..., :3, 3],
                               rtol=1e-13, atol=1e-13)
    # The order is first to last: (big + 1) - big is 0 in that order, not 1.
    big = np.array([[1e16, 1.0, -1e16]])
    assert products.dot(big, np.ones((1, 3)))[0] == 0.0
    assert products.norm(np.array([3.0, 4.0])) == 5.0
