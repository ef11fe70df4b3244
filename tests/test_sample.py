"""Sampling a clip: keys, step/linear/cubic, clamp/loop, output time plans."""

import numpy as np
import pytest

from skincli import quat
from skincli.model import CUBICSPLINE, STEP, Clip
from skincli.sample import hermite, hermite_slope, sample_clip
from skincli.timeline import output_times, parse_frames
from tests.helpers import random_unit_quaternions


def make_clip(frames=5, joints=3, fps=10.0, seed=0):
    rng = np.random.default_rng(seed)
    return Clip("c", np.arange(frames) / fps, rng.normal(size=(frames, joints, 3)),
                random_unit_quaternions(rng, (frames, joints)), None, fps)


def test_exactly_on_keys_returns_the_keys():
    clip = make_clip()
    for mode in ("linear", "step"):
        t, q, s = sample_clip(clip, clip.times, mode)
        np.testing.assert_allclose(t, clip.translations, atol=1e-12)
        np.testing.assert_allclose(np.abs(np.sum(q * clip.rotations, axis=-1)), 1.0, atol=1e-12)
        assert s is None


def test_linear_midpoint_lerps_and_slerps():
    clip = make_clip()
    t, q, _ = sample_clip(clip, 0.15)  # halfway between keys 1 and 2
    np.testing.assert_allclose(t, 0.5 * (clip.translations[1] + clip.translations[2]), atol=1e-12)
    expected = quat.slerp(clip.rotations[1], clip.rotations[2], np.full(3, 0.5))
    np.testing.assert_allclose(np.abs(np.sum(q * expected, axis=-1)), 1.0, atol=1e-12)


def test_step_holds_the_previous_key():
    clip = make_clip()
    t, _, _ = sample_clip(clip, [0.1, 0.1999, 0.2], "step")
    np.testing.assert_allclose(t[0], clip.translations[1])
    np.testing.assert_allclose(t[1], clip.translations[1])
    np.testing.assert_allclose(t[2], clip.translations[2])


def test_clamp_and_loop_at_the_ends():
    clip = make_clip()
    t, _, _ = sample_clip(clip, [-1.0, 0.4, 5.0])
    np.testing.assert_allclose(t[0], clip.translations[0])
    np.testing.assert_allclose(t[1], clip.translations[-1])
    np.testing.assert_allclose(t[2], clip.translations[-1])
    looped, _, _ = sample_clip(clip, [0.4 + 0.1, -0.3], loop=True)
    np.testing.assert_allclose(looped[0], clip.translations[1], atol=1e-12)
    np.testing.assert_allclose(looped[1], clip.translations[1], atol=1e-12)


def test_per_channel_modes_mix_in_one_clip():
    clip = make_clip()
    clip.interpolation[0, 0] = STEP
    t, _, _ = sample_clip(clip, 0.15)
    np.testing.assert_allclose(t[0], clip.translations[1, 0])  # joint 0 steps
    np.testing.assert_allclose(t[1], 0.5 * (clip.translations[1, 1] + clip.translations[2, 1]))


def test_cubic_channel_is_a_hermite_curve():
    # One joint, translation x(t) = t^3 on keys 0 and 2: values 0, 8; derivatives 0, 12.
    times = np.array([0.0, 2.0])
    values = np.zeros((2, 1, 3))
    values[:, 0, 0] = [0.0, 8.0]
    tangent_in = np.zeros_like(values)
    tangent_out = np.zeros_like(values)
    tangent_in[1, 0, 0] = 12.0
    tangent_out[1, 0, 0] = 12.0
    clip = Clip("cubic", times, values, quat.identity((2, 1)), None, 1.0,
                tangents={"translation": (tangent_in, tangent_out)})
    clip.interpolation[0, 0] = CUBICSPLINE
    t, _, _ = sample_clip(clip, [0.5, 1.0, 1.5])
    np.testing.assert_allclose(t[:, 0, 0], [0.125, 1.0, 3.375], atol=1e-12)


def test_hermite_and_its_slope_per_second():
    # x(t) = t^3 on an interval from t = 1 to t = 3 (span 2): values 1, 27; x' = 3, 27.
    u = np.linspace(0.0, 1.0, 9)
    t = 1.0 + 2.0 * u
    np.testing.assert_allclose(hermite(1.0, 3.0, 27.0, 27.0, u, 2.0), t**3, atol=1e-12)
    np.testing.assert_allclose(hermite_slope(1.0, 3.0, 27.0, 27.0, u, 2.0), 3 * t**2, atol=1e-12)


def test_single_key_clip_is_constant():
    clip = make_clip(frames=1)
    t, _, _ = sample_clip(clip, [-1.0, 0.0, 3.0])
    np.testing.assert_allclose(t, np.repeat(clip.translations, 3, axis=0))


def test_frame_specs():
    assert parse_frames("3") == ([3.0], None)
    assert parse_frames("1,4,9") == ([1.0, 4.0, 9.0], None)
    assert parse_frames("0:10") == (None, (0.0, 10.0))
    assert parse_frames("0:10:5")[0] == [0.0, 5.0, 10.0]
    for bad in ("a", "5:1", "0:4:0", "1:2:3:4"):
        with pytest.raises(ValueError):
            parse_frames(bad)


def test_output_times_resample_and_loop():
    clip = make_clip(frames=31, fps=30.0)  # one second
    assert len(output_times(clip)) == 31
    fast = output_times(clip, fps=120.0)
    assert len(fast) == 121  # four output frames per key, both ends included
    np.testing.assert_allclose(np.diff(fast), 1 / 120)
    looped = output_times(clip, loop=True)
    assert len(looped) == 30 and looped[-1] < clip.times[-1]
    np.testing.assert_allclose(output_times(clip, "10:20"), clip.times[10:21])
    assert len(output_times(clip, speed=2.0)) == 16
