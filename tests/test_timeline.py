"""Which clip times a render draws, and at what output rate (issue 21): a video stays
a video whether its clip has few keys or mocap's 120 a second."""

import numpy as np
import pytest

from skincli.cli import main
from skincli.timeline import output_rate
from tests.conftest import ARM, CAT

ASSET_GENERATOR = "fixtures/gltf/AssetGenerator/Animation_Skin_01.gltf"
SIMPLE_SKIN = "fixtures/gltf/SimpleSkin/glTF/SimpleSkin.gltf"
CMU_WALK = "fixtures/bvh/cmu_12_01_walk.bvh"


@pytest.mark.parametrize("key_rate, gif, expected", [
    (24, False, 24), (30, False, 30), (60, False, 60), (25, True, 25),  # video rates stay
    (1, False, 30), (2, False, 30), (12, True, 30),                     # sparse: 30
    (120, False, 60), (100, False, 50), (90, False, 45), (120, True, 30),  # dense: keys kept
    (120.00048, False, 60), (119.9995, False, 60),                        # rounded frame times
])
def test_default_output_rate(key_rate, gif, expected):
    assert output_rate(key_rate, gif=gif) == pytest.approx(expected, rel=2e-5)


def test_an_asked_rate_wins_and_key_restores_the_key_rate():
    assert output_rate(1.0, 12.5) == 12.5
    assert output_rate(120.0, "key") == 120.0 and output_rate(1.0, "key") == 1.0


def exported_times(capsys, tmp_path, *arguments):
    out = tmp_path / "times.npz"
    assert main(["-q", "export", *map(str, arguments), "-o", str(out)]) == 0, capsys.readouterr().err
    return np.load(out)["times"]


@pytest.mark.parametrize("fixture, seconds", [(ASSET_GENERATOR, 2.0), (SIMPLE_SKIN, 5.5)])
def test_sparse_glTF_clips_play_at_30_fps(shared, tmp_path, capsys, fixture, seconds):
    times = exported_times(capsys, tmp_path, shared / fixture)
    assert len(times) == round(seconds * 30) + 1
    np.testing.assert_allclose(np.diff(times), 1 / 30)
    key = exported_times(capsys, tmp_path, shared / fixture, "--fps", "key")
    assert len(key) < 13  # the key rate: 1 or 2 frames a second


def test_the_cat_stays_at_24_fps_with_every_frame_a_key(tmp_path, capsys):
    import skincli

    times = exported_times(capsys, tmp_path, CAT, "-a", "walk")
    assert len(times) == 49
    np.testing.assert_array_equal(times, skincli.load(CAT).clip("walk").times)


def test_mocap_plays_at_60_fps_on_its_keys(shared, tmp_path, capsys):
    import skincli

    clip = skincli.load(shared / CMU_WALK).clip(0)
    times = exported_times(capsys, tmp_path, shared / CMU_WALK)
    assert len(times) == (clip.frame_count - 1) // 2 + 1
    np.testing.assert_allclose(times, clip.times[::2], atol=1e-9)


def test_the_chosen_rate_is_said(tmp_path, capsys, shared):
    assert main(["render", str(shared / CMU_WALK), "--frames", "0:8", "--size", "32x24",
                 "-o", str(tmp_path / "walk.gif")]) == 0
    assert "3 frames, 32x24, 30 fps" in capsys.readouterr().err  # 8 keys at 120 Hz
    assert main(["render", str(ARM), "-a", "wave", "--size", "32x24", "-o", str(tmp_path / "a.mp4")]) == 0
    assert "31 frames, 32x24, 30 fps" in capsys.readouterr().err  # keys at 2 a second, 1 s


def test_inspect_gives_the_output_rate_beside_the_key_rate(shared, capsys):
    assert main(["inspect", "animation", str(shared / CMU_WALK)]) == 0
    assert "524 keys at 120 fps (rendered at 60 fps)" in capsys.readouterr().out
