"""FXAA on synthetic pictures whose true coverage is known in closed form: a straight
edge at a slant, drawn aliased (each pixel takes the colour at its centre)."""

import numpy as np
import pytest

from skincli.render.fxaa import bilinear, edge_pixels, fxaa, luma

DARK, LIGHT = np.array([40, 50, 60]), np.array([230, 225, 220])


def half_plane(slope: float, intercept: float, size=(64, 80), samples: int = 1):
    """(H, W, 3) float picture, LIGHT above the line row = slope * col + intercept
    and DARK below, each pixel the mean of samples x samples points inside it."""
    height, width = size
    offsets = (np.arange(samples) + 0.5) / samples - 0.5
    rows = np.arange(height)[:, None, None, None] + offsets[None, None, :, None]
    cols = np.arange(width)[None, :, None, None] + offsets[None, None, None, :]
    below = (rows > slope * cols + intercept).mean(axis=(2, 3))[..., None]
    return LIGHT * (1 - below) + DARK * below


def edge_errors(slope: float, intercept: float):
    """Mean absolute error against the true coverage over the edge pixels, before and
    after FXAA, of an aliased straight edge."""
    aliased = np.rint(half_plane(slope, intercept)).astype(np.uint8)
    coverage = half_plane(slope, intercept, samples=16)
    smoothed = fxaa(aliased)
    rows, cols, _ = edge_pixels(luma(aliased))
    before = np.abs(aliased[rows, cols] - coverage[rows, cols]).mean()
    after = np.abs(smoothed[rows, cols] - coverage[rows, cols]).mean()
    return before, after


@pytest.mark.parametrize("slope", [0.08, 0.3, -0.2, 3.5, -6.0])
def test_a_slanted_edge_comes_near_its_area_coverage(slope):
    # The edge crosses pixels at eleven sub-pixel offsets: no single lucky placement.
    ratios = []
    for shift in np.linspace(-0.5, 0.5, 11):
        before, after = edge_errors(slope, 32 + shift - slope * 40)
        ratios.append(after / before)
    assert max(ratios) < 0.6
    assert np.mean(ratios) < 0.5


def test_luma_is_the_exact_rec601_sum():
    rgb = np.array([[[255, 255, 255], [0, 0, 0], [255, 0, 0], [1, 2, 3], [17, 200, 91]]], np.uint8)
    expected = np.array([(299 * r + 587 * g + 114 * b) / 255000 for r, g, b in rgb[0].tolist()])
    np.testing.assert_array_equal(luma(rgb)[0], expected.astype(np.float32))


def test_pixels_away_from_an_edge_keep_their_exact_colour():
    aliased = np.rint(half_plane(0.3, 20.0)).astype(np.uint8)
    smoothed = fxaa(aliased)
    rows, cols = np.mgrid[0:64, 0:80]
    far = np.abs(rows - (0.3 * cols + 20.0)) > 3
    np.testing.assert_array_equal(smoothed[far], aliased[far])
    flat = np.full((30, 40, 3), 123, dtype=np.uint8)
    np.testing.assert_array_equal(fxaa(flat), flat)


def test_blends_stay_between_the_two_colours_and_alpha_follows():
    aliased = np.rint(half_plane(0.3, 20.0)).astype(np.uint8)
    rgba = np.concatenate([aliased, np.full(aliased.shape[:2] + (1,), 255, np.uint8)], axis=-1)
    smoothed = fxaa(rgba)
    assert smoothed.shape == rgba.shape and smoothed.dtype == np.uint8
    assert (smoothed[..., :3] >= DARK.min()).all() and (smoothed[..., :3] <= LIGHT.max()).all()
    np.testing.assert_array_equal(smoothed[..., 3], 255)
    np.testing.assert_array_equal(smoothed[..., :3], fxaa(aliased))


def test_faint_steps_are_not_edges():
    ramp = np.repeat(np.linspace(100, 110, 50)[None, :], 20, axis=0)
    picture = np.repeat(np.rint(ramp)[..., None], 3, axis=-1).astype(np.uint8)
    rows, _, _ = edge_pixels(luma(picture))
    assert len(rows) == 0
    np.testing.assert_array_equal(fxaa(picture), picture)


def test_tiny_pictures_pass_through():
    for shape in [(1, 5, 3), (5, 1, 3), (2, 2, 3)]:
        picture = np.arange(np.prod(shape), dtype=np.uint8).reshape(shape) * 40
        assert fxaa(picture).shape == shape


def test_bilinear_sampling_matches_the_closed_form():
    values = np.add.outer(2.0 * np.arange(4), 3.0 * np.arange(5))  # 2 r + 3 c
    rows, cols = np.array([0.25, 1.5, 2.9, -1.0, 9.0]), np.array([0.5, 3.25, 0.0, 2.0, 9.0])
    expected = 2 * np.clip(rows, 0, 3) + 3 * np.clip(cols, 0, 4)
    np.testing.assert_allclose(bilinear(values, rows, cols), expected)


def test_the_compiled_filter_gives_the_same_bytes():
    pytest.importorskip("numba", reason="the compiled filter needs numba (skincli[fast])")
    from skincli.render.fxaa import fxaa_compiled

    rng = np.random.default_rng(4)
    pictures = [np.rint(half_plane(slope, 32 + shift - slope * 40)).astype(np.uint8)
                for slope in (0.08, 0.3, -0.2, 3.5, -6.0, 1.0) for shift in (-0.4, 0.0, 0.3)]
    pictures.append((rng.random((90, 130, 3)) * 255).astype(np.uint8))  # edges everywhere
    pictures.append((rng.random((33, 47, 4)) * 255).astype(np.uint8))  # RGBA, odd sizes
    pictures.append(np.full((20, 30, 3), 77, np.uint8))  # no edge at all
    pictures.append((rng.random((2, 9, 3)) * 255).astype(np.uint8))  # the smallest filtered
    for picture in pictures:
        np.testing.assert_array_equal(fxaa_compiled(picture), fxaa(picture))


def test_the_compiled_filter_gives_the_same_bytes_on_a_rendered_frame(arm_rig):
    pytest.importorskip("numba", reason="the compiled filter needs numba (skincli[fast])")
    from skincli.render import render_frames
    from skincli.render.fxaa import fxaa_compiled
    from tests.helpers import plan_for

    poser, plan = plan_for(arm_rig, [0.0, 0.5], size=(200, 150), animation="bend",
                           antialias="off", floor="grid", skeleton=True)
    for frame in render_frames(poser, plan):
        np.testing.assert_array_equal(fxaa_compiled(frame), fxaa(frame))
