"""skincli weights: exact colour-map colours where the weight is known, the colour bar,
the dominant-joint and influence views, errors for unknown bones and wrong option sets,
and animation with --frames."""

import numpy as np
import pytest
from PIL import Image

from skincli import colormap
from skincli.cli import main
from tests.conftest import ARM

LOOK = ["--size", "200x120", "--backend", "osmesa", "--floor", "none"]


def weights(capsys, *args):
    status = main(["weights", *map(str, args)])
    return status, capsys.readouterr().err


def picture(path):
    return np.asarray(Image.open(path).convert("RGB")).astype(int)


def count_colour(image, rgb, tolerance=1):
    return int((np.abs(image - np.rint(np.asarray(rgb) * 255)).max(axis=-1) <= tolerance).sum())


def test_bone_weights_show_the_maps_ends_and_a_colour_bar(tmp_path, capsys):
    out = tmp_path / "wrist.png"
    status, err = weights(capsys, ARM, "--bone", "wrist", "--flat", *LOOK, "-o", out)
    assert status == 0, err
    image = picture(out)
    left, bar = image[:, :120], image[:, 150:]
    # Weight 1 (the last quarter of the arm) and weight 0 (the first half), exactly.
    assert count_colour(left, colormap.VIRIDIS[-1]) > 60
    assert count_colour(left, colormap.VIRIDIS[0]) > 60
    # The colour bar on the right holds the whole map, top to bottom.
    for stop in colormap.VIRIDIS[[0, 5, 10]]:
        assert count_colour(bar, stop, tolerance=3) > 0


def test_bone_by_index_is_the_same_picture_as_by_name(tmp_path, capsys):
    for bone in ("2", "wrist"):
        status, err = weights(capsys, ARM, "--bone", bone, *LOOK, "-o", tmp_path / f"{bone}.png")
        assert status == 0, err
    np.testing.assert_array_equal(picture(tmp_path / "2.png"), picture(tmp_path / "wrist.png"))


def test_shading_keeps_the_exact_colour_on_surfaces_facing_the_camera(tmp_path, capsys):
    flat, shaded = tmp_path / "flat.png", tmp_path / "shaded.png"
    # Pixel by pixel, so without antialiasing (which may pick other edge pixels in each).
    plain = ("--antialias", "off")
    assert weights(capsys, ARM, "--bone", "wrist", "--flat", *LOOK, *plain, "-o", flat)[0] == 0
    assert weights(capsys, ARM, "--bone", "wrist", *LOOK, *plain, "-o", shaded)[0] == 0
    a, b = picture(flat)[:, :120], picture(shaded)[:, :120]
    assert (b <= a + 1).all()  # shading only darkens
    assert (b < a - 10).any()  # and does darken the sides turned away


def test_unknown_bone_lists_close_names(tmp_path, capsys):
    status, err = weights(capsys, ARM, "--bone", "wirst", *LOOK, "-o", tmp_path / "x.png")
    assert status == 1
    assert "no joint named 'wirst'" in err and "'wrist'" in err
    assert not (tmp_path / "x.png").exists()
    status, err = weights(capsys, ARM, "--bone", "7", *LOOK, "-o", tmp_path / "x.png")
    assert status == 1 and "out of range 0..2" in err


def test_exactly_one_view_must_be_chosen(tmp_path, capsys):
    status, err = weights(capsys, ARM, *LOOK, "-o", tmp_path / "x.png")
    assert status == 2 and "give one of" in err
    status, err = weights(capsys, ARM, "--bone", "0", "--dominant", *LOOK, "-o", tmp_path / "x.png")
    assert status == 2 and "--bone, --dominant" in err


def test_dominant_colours_each_joint_region_and_draws_the_skeleton(tmp_path, capsys, arm_rig):
    from skincli.views import dominant_colors

    colors = dominant_colors(arm_rig)
    strongest = arm_rig.skin.joints[np.take_along_axis(
        arm_rig.skin.indices, np.argmax(arm_rig.skin.weights, axis=1)[:, None], axis=1)[:, 0]]
    # One colour per joint, and the three touching regions all differ.
    per_joint = {j: {tuple(c) for c in colors[strongest == j]} for j in range(3)}
    assert all(len(v) == 1 for v in per_joint.values())
    assert len({next(iter(v)) for v in per_joint.values()}) == 3
    out = tmp_path / "dominant.png"
    status, err = weights(capsys, ARM, "--dominant", "--flat", *LOOK, "-o", out)
    assert status == 0, err
    image = picture(out)
    for rgb in {next(iter(v)) for v in per_joint.values()}:
        assert count_colour(image, rgb) > 30
    # The skeleton is drawn over the regions (seen through the mesh): charcoal bones.
    plain = tmp_path / "plain.png"
    assert weights(capsys, ARM, "--dominant", "--no-skeleton", "--flat", *LOOK, "-o", plain)[0] == 0
    darkened = (picture(plain) - image).min(axis=-1) > 20
    assert darkened.sum() > 20


def test_influence_counts_with_a_legend(tmp_path, capsys, arm_rig):
    counts = colormap.influence_counts(arm_rig.skin.weights)
    assert set(counts.tolist()) == {1, 2}  # the arm blends at most two joints
    out = tmp_path / "influences.png"
    status, err = weights(capsys, ARM, "--influences", "--flat", *LOOK, "-o", out)
    assert status == 0, err
    image = picture(out)
    # Two levels: the map's two ends, on the mesh and in the legend's swatches.
    assert count_colour(image[:, :100], colormap.VIRIDIS[0]) > 30
    assert count_colour(image[:, :100], colormap.VIRIDIS[-1]) > 30
    assert count_colour(image[:, 120:], colormap.VIRIDIS[0]) > 20


def test_max_influences_one_leaves_a_single_influence_everywhere(tmp_path, capsys):
    out = tmp_path / "one.png"
    status, err = weights(capsys, ARM, "--influences", "--flat", "--max-influences", "1", *LOOK,
                          "-o", out)
    assert status == 0, err
    image = picture(out)
    # One level only: the bottom colour, and no top colour on the mesh.
    assert count_colour(image[:, :100], colormap.VIRIDIS[0]) > 30
    assert count_colour(image[:, :100], colormap.VIRIDIS[-1]) == 0


def test_frames_animate_the_weights(tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "bend.gif"
    status, err = weights(capsys, ARM, "--bone", "elbow", "-a", "bend", "--frames", "0:4",
                          *LOOK, "-o", out)
    assert status == 0, err
    frames = iio.imread(out, index=None)
    assert len(frames) == 31  # 1 s of the bend (keyed at 4 a second) at 30 fps
    # The weights ride on the bending arm: every sampled frame differs from the one
    # before, while the area in the map's top colour (vertices all elbow) stays the same
    # size: the colours follow the vertices, they are not recomputed from the pose.
    samples = frames[::6]
    for a, b in zip(samples, samples[1:]):
        assert not np.array_equal(a, b)
    top = [(np.abs(f[..., :3].astype(int) - np.rint(colormap.VIRIDIS[-1] * 255)).max(axis=-1) < 40).sum()
           for f in samples]
    assert min(top) > 50 and max(top) < 1.5 * min(top), top


def test_bind_pose_default_is_one_png(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    status, err = weights(capsys, ARM, "--bone", "0", "--flat", *LOOK)
    assert status == 0, err
    image = picture(tmp_path / "arm-weights.png")
    assert image.shape[:2] == (120, 200)  # LOOK's size, one picture
    # The shoulder's weight: full (the map's top) at the shoulder end, none along the rest
    # of the arm; the colour bar at the right shows both ends of the map.
    assert count_colour(image[:, :140], colormap.VIRIDIS[-1], tolerance=40) > 5
    assert count_colour(image[:, :140], colormap.VIRIDIS[0]) > 100
    assert count_colour(image[:, 150:], colormap.VIRIDIS[-1]) > 0


@pytest.mark.parametrize("value, expected", [(0.0, 0), (1.0, 10), (0.5, 5)])
def test_sequential_map_hits_its_stops(value, expected):
    np.testing.assert_allclose(colormap.sequential(value), colormap.VIRIDIS[expected])


def test_sequential_map_brightens_steadily():
    """Perceptual: lightness rises monotonically from 0 to 1."""
    colors = colormap.sequential(np.linspace(0, 1, 101))
    luminance = colors @ [0.2126, 0.7152, 0.0722]
    assert np.all(np.diff(luminance) > 0)


def test_distinct_labels_differ_across_every_edge():
    rng = np.random.default_rng(1)
    edges = rng.integers(0, 30, size=(60, 2))
    labels = colormap.distinct_labels(30, edges)
    assert all(labels[a] != labels[b] for a, b in edges if a != b)
    assert labels.min() >= 0 and labels.max() < len(colormap.CATEGORICAL)


def test_touching_labels_come_from_shared_edges():
    faces = np.array([[0, 1, 2], [2, 1, 3]])
    labels = np.array([5, 5, 7, 9])
    assert colormap.touching_labels(labels, faces).tolist() == [[5, 7], [5, 9], [7, 9]]


def test_overlay_blends_only_its_box():
    rgba = np.zeros((10, 10, 4), np.uint8)
    rgba[2:4, 5:8] = (255, 0, 0, 255)
    rgba[3, 6, 3] = 128
    frame = np.full((10, 10, 3), 100, np.uint8)
    colormap.Overlay(rgba).apply(frame)
    assert (frame[2, 5] == (255, 0, 0)).all()
    assert (frame[3, 6] == np.rint(np.array([255, 0, 0]) * 128 / 255 + 100 * (1 - 128 / 255))).all()
    frame[2:4, 5:8] = 100
    assert (frame == 100).all()
