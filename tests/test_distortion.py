"""The distortion view: per-vertex area ratios against closed forms, the diverging map's
shape, and pictures of the twist rig (bind pose all white; the LBS candy wrapper blue,
dual quaternions not)."""

import numpy as np
import pytest

import skincli
from skincli import colormap
from skincli.cli import main
from skincli.distortion import (AreaColors, area_ratio, ratio_colors, ratio_scale, scale_labels,
                               vertex_areas)
from skincli.skinning import deform
from tests.conftest import ROOT
from tests.helpers import quat_to_matrix_reference, random_unit_quaternions

TWIST = ROOT / "assets" / "twist"
DARK = (0.15, 0.15, 0.15)


def sphere():
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=2)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


# ----------------------------------------------------------------------------------------
# Closed forms


def test_uniform_scale_s_gives_s_squared_everywhere_for_every_frame():
    vertices, faces = sphere()
    scales = np.array([0.5, 1.0, 1.7, 3.0])
    posed = scales[:, None, None] * vertices[None] + [0.3, -2.0, 5.0]  # (F, V, 3)
    ratio = area_ratio(vertices, posed, faces)
    assert ratio.shape == (4, len(vertices))
    np.testing.assert_allclose(ratio, np.broadcast_to(scales[:, None] ** 2, ratio.shape), rtol=1e-12)


def test_rigid_motions_keep_every_ratio_at_one():
    rng = np.random.default_rng(7)
    vertices, faces = sphere()
    vertices = vertices * rng.uniform(0.5, 2.0, size=3)  # an ellipsoid: unequal triangles
    rotations = np.array([quat_to_matrix_reference(q) for q in random_unit_quaternions(rng, (5,))])
    posed = np.einsum("fij,vj->fvi", rotations, vertices) + rng.normal(size=(5, 1, 3)) * 10
    np.testing.assert_allclose(area_ratio(vertices, posed, faces), 1.0, atol=1e-12)


def test_a_stretched_triangle_by_hand():
    # The unit square as triangles abc and acd. Moving b from (1, 0) to (2, 0) doubles
    # abc (base 2, height 1: area 1 instead of 0.5) and leaves acd (0.5) alone, so
    # a and c: (1 + 0.5) / (0.5 + 0.5) = 1.5, b: 1 / 0.5 = 2, d: 0.5 / 0.5 = 1.
    square = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    stretched = square.copy()
    stretched[1, 0] = 2.0
    np.testing.assert_allclose(vertex_areas(square, faces), [1.0, 0.5, 1.0, 0.5])
    np.testing.assert_allclose(area_ratio(square, stretched, faces), [1.5, 2.0, 1.5, 1.0])


def test_a_vertex_without_faces_reads_no_change():
    square = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5]])
    faces = np.array([[0, 1, 2]])
    posed = square * 2.0
    np.testing.assert_allclose(area_ratio(square, posed, faces), [4.0, 4.0, 4.0, 1.0])


def test_frames_at_once_equal_frames_one_by_one():
    rng = np.random.default_rng(3)
    vertices, faces = sphere()
    posed = vertices + rng.normal(scale=0.05, size=(3,) + vertices.shape)
    together = area_ratio(vertices, posed, faces)
    for frame, ratio in zip(posed, together):
        np.testing.assert_allclose(area_ratio(vertices, frame, faces), ratio, rtol=1e-13)


# ----------------------------------------------------------------------------------------
# The colour scale


def test_no_change_is_white_and_the_ends_are_the_maps_ends():
    colors = ratio_colors(np.array([1.0, 0.5, 0.1, 0.0, 2.0, 9.0]))
    np.testing.assert_array_equal(colors[0], [1.0, 1.0, 1.0])
    for shrunk in colors[1:4]:  # x0.5 and anything smaller (a collapse too) saturate blue
        np.testing.assert_allclose(shrunk, colormap.DIVERGING[0])
    for grown in colors[4:]:
        np.testing.assert_allclose(grown, colormap.DIVERGING[-1])
    # Halving and doubling lie the same distance either side of no change.
    np.testing.assert_allclose(ratio_scale(np.array([0.8, 1.25])), [-np.log2(1.25), np.log2(1.25)])


def test_diverging_map_darkens_evenly_from_white_towards_both_ends():
    values = np.linspace(0.0, 1.0, 50)
    lightness = lambda c: c @ [0.2126, 0.7152, 0.0722]  # noqa: E731 (relative luminance)
    blue, red = lightness(colormap.diverging(-values)), lightness(colormap.diverging(values))
    assert np.all(np.diff(blue) < 0) and np.all(np.diff(red) < 0)
    blue_hue, red_hue = colormap.diverging(-0.5), colormap.diverging(0.5)
    assert blue_hue[2] > blue_hue[0] and red_hue[0] > red_hue[2]


def test_scale_labels_run_from_one_over_span_to_span_evenly_in_log():
    labels = scale_labels(2.0, 5)
    assert labels[0] == "x0.5" and labels[2] == "x1" and labels[-1] == "x2"
    factors = np.array([float(label[1:]) for label in labels])
    np.testing.assert_allclose(np.log2(factors), np.linspace(-1, 1, 5), atol=0.03)  # 2 digits


def test_area_colours_of_a_doubled_area_are_the_red_end_and_survive_pickling():
    import pickle

    vertices, faces = sphere()
    colors = AreaColors(vertices, faces)
    posed = np.stack([vertices, np.sqrt(2.0) * vertices])  # areas x1 and x2
    shown = colors(posed, None)
    assert shown.shape == (2, len(vertices), 3)
    np.testing.assert_allclose(shown[0], 1.0)
    np.testing.assert_allclose(shown[1], np.broadcast_to(colormap.DIVERGING[-1], shown[1].shape))
    # Render options travel to worker processes pickled.
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(colors))(posed), shown)


# ----------------------------------------------------------------------------------------
# The twist rig


@pytest.fixture(scope="module")
def twist():
    if not TWIST.is_dir():
        pytest.skip("assets/twist is not built")
    return skincli.load(TWIST)


def middle_ring(rig):
    vertices = rig.mesh.vertices
    return (vertices[:, 0] == 0.5) & (np.linalg.norm(vertices[:, 1:], axis=1) > 0.05)


def twisted_ratio(rig, method, tmp_path):
    pose = rig.sample(rig.clip("twist").times[-1], animation="twist")
    positions, _ = deform(rig.mesh, rig.skin, pose, method, with_normals=False)
    return area_ratio(rig.mesh.vertices, positions, rig.mesh.faces)


def test_half_turn_shrinks_the_middle_under_lbs_and_hardly_anything_under_dqs_or_cor(twist, tmp_path):
    ring = middle_ring(twist)
    ratios = {m: twisted_ratio(twist, m, tmp_path) for m in ("lbs", "dqs", "cor")}
    print("area ratio at the middle ring after 180 degrees of twist:",
          {m: round(float(r[ring].mean()), 4) for m, r in ratios.items()},
          "| extremes over the mesh:",
          {m: (round(float(r.min()), 4), round(float(r.max()), 4)) for m, r in ratios.items()})
    assert ratios["lbs"][ring].mean() < 0.25  # the candy wrapper: the ring nearly collapses
    for method in ("dqs", "cor"):
        # Turning rings about the axis shears the surface, which keeps its area.
        assert np.abs(np.log2(ratios[method])).max() < np.log2(1.03)


def distortion_picture(capsys, tmp_path, method, frame, camera="front"):
    from PIL import Image

    out = tmp_path / f"{method}-{frame}.png"
    status = main([str(a) for a in ("render", TWIST, "-a", "twist", "--frames", frame,
                                    "--mode", "distortion", "--skinning", method,
                                    "--camera", camera, "--size", "240x120",
                                    "--floor", "none", "--background", "#262626",
                                    "--backend", "osmesa", "-o", out)])
    err = capsys.readouterr().err
    assert status == 0, err
    return np.asarray(Image.open(out).convert("RGB")).astype(int)


def mesh_mask(image, tolerance=24):
    """(H, W') bool: the mesh in the part of a distortion picture left of its colour bar,
    told from the dark background."""
    body = image[:, : image.shape[1] * 3 // 5]  # the bar and its title keep to the right
    return np.abs(body - round(DARK[0] * 255)).max(axis=-1) > tolerance


def mesh_pixels(image):
    """(N, 3) ints: the mesh's pixels."""
    mask = mesh_mask(image)
    return image[:, :mask.shape[1]][mask]


def blue_mask(image):
    mask = mesh_mask(image)
    body = image[:, :mask.shape[1]]
    return mask & (body[..., 2] - body[..., 0] > 60)


def test_bind_pose_is_drawn_in_the_maps_centre_colour(capsys, tmp_path, twist):
    pixels = mesh_pixels(distortion_picture(capsys, tmp_path, "lbs", 0))
    assert len(pixels) > 2000
    # Unlit white, darkened only towards the silhouette: every pixel a neutral grey and
    # the ones facing the camera exactly white.
    assert np.abs(pixels - pixels.mean(axis=1, keepdims=True)).max() <= 3
    assert pixels.min(axis=1).max() >= 252 and (pixels.min(axis=1) >= 252).sum() > 0.3 * len(pixels)


def test_lbs_twist_shows_blue_at_the_waist_where_dqs_shows_none(capsys, tmp_path, twist):
    lbs = distortion_picture(capsys, tmp_path, "lbs", 24, camera="three-quarter")
    dqs = distortion_picture(capsys, tmp_path, "dqs", 24, camera="three-quarter")
    counts = {name: (int(blue_mask(image).sum()), int(mesh_mask(image).sum()))
              for name, image in (("lbs", lbs), ("dqs", dqs))}
    print(f"blue pixels of the mesh's at 180 degrees (blue, all): {counts}")
    assert counts["lbs"][0] > 0.04 * counts["lbs"][1]
    assert counts["dqs"][0] < 0.002 * counts["dqs"][1]
    # The blue lies at the waist: the middle of the cylinder's extent across the picture.
    columns = np.flatnonzero(mesh_mask(lbs).any(axis=0))
    blue_columns = np.flatnonzero(blue_mask(lbs).any(axis=0))
    middle = (columns[0] + columns[-1]) / 2
    assert np.abs(blue_columns - middle).max() < 0.25 * (columns[-1] - columns[0])


def test_distortion_picture_has_its_colour_bar(capsys, tmp_path, twist):
    image = distortion_picture(capsys, tmp_path, "dqs", 0)
    strip = image[:, image.shape[1] * 3 // 4:].reshape(-1, 3)
    for end in (colormap.DIVERGING[0], colormap.DIVERGING[-1]):
        assert (np.abs(strip - np.rint(end * 255)).max(axis=1) <= 10).sum() >= 6  # a bar row
