"""The pixel labels' arithmetic (skincli.render.labels) against closed forms and brute
force: a plane at a known depth, weights interpolated densely, exact camera inverses;
and the variation's draws (skincli.variation)."""

import numpy as np
import pytest

from skincli.render import labels
from skincli.variation import Jitter, parse_jitter, turned


def test_world_to_camera_inverts_the_pose_exactly_and_flips_y_and_z():
    from skincli.render.camera import camera_axes, pose_matrix

    pose = pose_matrix(camera_axes(np.array([37.0]), 21.0)[0], np.array([0.1, 0.4, -0.2]), 2.5)
    matrix = labels.world_to_camera(pose)
    np.testing.assert_allclose(matrix @ pose, np.diag([1.0, -1.0, -1.0, 1.0]), atol=1e-15)
    # The camera looks down its -z in pyrender: a point in front has positive OpenCV z.
    ahead = pose[:3, 3] - 2.0 * pose[:3, 2]
    np.testing.assert_allclose(labels.transform_points(matrix, ahead[None]), [[0, 0, 2.0]], atol=1e-12)


def test_intrinsics_map_the_field_of_view_to_the_picture_edges():
    K = labels.intrinsics(np.radians(50.0), 640 / 480, (640, 480))
    edge = np.tan(np.radians(25.0))
    points = np.array([[0.0, edge, 1.0], [edge * 640 / 480, 0.0, 1.0], [0.0, 0.0, 3.0]])
    np.testing.assert_allclose(labels.project(K, points), [[320, 480], [640, 240], [320, 240]], atol=1e-9)


def plane_hits(depth=2.0, size=(40, 30)):
    """A square at camera z = ``depth`` that covers the whole picture, as two triangles;
    the face pass's answer made by hand (left/right halves by the diagonal)."""
    width, height = size
    K = labels.intrinsics(np.radians(60.0), width / height, size)
    reach = 2 * depth
    corners = np.array([[-reach, -reach, depth], [reach, -reach, depth], [reach, reach, depth],
                        [-reach, reach, depth]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    rows, cols = np.mgrid[0:height, 0:width]
    x = (cols + 0.5 - K[0, 2]) / K[0, 0]
    y = (rows + 0.5 - K[1, 2]) / K[1, 1]
    face_ids = np.where(y < x, 0, 1).astype(np.int32)  # the diagonal x = y splits them
    face_ids[0, 0] = -1  # one pixel left uncovered
    return labels.surface_hits(face_ids, corners, faces, K), corners, faces, K


def test_a_plane_gives_its_depth_and_barycentrics_that_rebuild_the_hit():
    hits, corners, faces, K = plane_hits()
    assert len(hits.face) == 40 * 30 - 1
    np.testing.assert_allclose(hits.depth, 2.0, rtol=1e-14)
    bary = hits.barycentric()
    points = np.einsum("pc,pci->pi", bary, corners[faces[hits.face]])
    rays = np.column_stack([(hits.cols + 0.5 - K[0, 2]) / K[0, 0], (hits.rows + 0.5 - K[1, 2]) / K[1, 1],
                            np.ones(len(hits.face))])
    np.testing.assert_allclose(points, rays * 2.0, atol=1e-12)
    assert bary.min() >= 0 and np.allclose(bary.sum(axis=1), 1.0)
    depth = labels.depth_image(hits, (30, 40))
    assert np.isinf(depth[0, 0]) and depth.dtype == np.float32


def random_skin(rng, vertices=60, joints=7, influences=3):
    vertex_joints = rng.integers(0, joints, (vertices, influences))
    weights = rng.random((vertices, influences)) ** 3
    weights /= weights.sum(axis=1, keepdims=True)
    return vertex_joints, weights


def test_part_labels_are_the_argmax_of_densely_interpolated_weights():
    rng = np.random.default_rng(4)
    vertex_joints, weights = random_skin(rng)
    faces = rng.integers(0, 60, (200, 3))
    table = labels.face_weights(faces, vertex_joints, weights)
    count = 5000
    face = rng.integers(0, 200, count)
    bary = rng.dirichlet(np.ones(3), count)
    hits = labels.SurfaceHits(np.zeros(count, int), np.arange(count), face, np.ones(count),
                              np.zeros((count, 2)), face, np.zeros((200, 8)))
    hits.barycentric = lambda pixels=slice(None): bary[pixels]  # the hits, given directly
    parts = labels.part_image(hits, table, (1, count))[0]
    dense = np.zeros((60, 7))
    np.add.at(dense, (np.repeat(np.arange(60), 3), vertex_joints.ravel()), weights.ravel())
    interpolated = np.einsum("pc,pcj->pj", bary, dense[faces[face]])
    np.testing.assert_array_equal(parts, np.argmax(interpolated, axis=1))
    # Faces called uniform are won by one joint wherever on them.
    uniform = table.uniform[face] >= 0
    assert uniform.any()
    np.testing.assert_array_equal(parts[uniform], table.uniform[face][uniform])


def test_joints_hidden_behind_a_surface_are_not_visible():
    depth = np.full((10, 10), np.inf, np.float32)
    depth[:, :5] = 1.0  # a wall over the left half, 1 unit away
    joints_camera = np.array([[0, 0, 1.05], [0, 0, 3.0], [0, 0, 3.0], [0, 0, 2.0], [0, 0, -1.0]])
    joints_2d = np.array([[2.5, 5.5], [2.5, 5.5], [7.5, 5.5], [12.0, 5.0], [2.5, 5.5]])
    inside, visible = labels.joint_visibility(joints_camera, joints_2d, depth, np.full(5, 0.1), 0.01)
    np.testing.assert_array_equal(inside, [True, True, True, False, False])
    np.testing.assert_array_equal(visible, [True, False, True, False, False])


def test_joint_radii_are_the_median_distance_to_the_vertices_they_dominate():
    rest = np.array([[0.0, 0, 0], [5.0, 0, 0]])
    vertices = np.array([[1.0, 0, 0], [0, 2.0, 0], [0, 0, 3.0], [5, 0, 0.5]])
    radii = labels.joint_radii(rest, vertices, np.array([0, 0, 0, 1]), fallback=9.0)
    np.testing.assert_allclose(radii, [2.0, 0.5])
    assert labels.joint_radii(rest, vertices, np.zeros(4, int), 9.0)[1] == 9.0


def test_archives_are_the_same_bytes_for_the_same_arrays():
    from skincli.annotations import npz_bytes

    arrays = {"depth": np.full((8, 8), np.inf, np.float32), "frame": np.int64(3)}
    first = npz_bytes(arrays)
    assert first == npz_bytes({k: v.copy() for k, v in arrays.items()})
    import io

    with np.load(io.BytesIO(first)) as archive:
        assert archive["frame"] == 3 and np.isinf(archive["depth"]).all()


def test_the_light_turns_by_at_most_the_range_and_stays_unit():
    rng = np.random.default_rng(0)
    start = np.array([-0.5, 0.75, 0.45])
    start /= np.linalg.norm(start)
    angles = []
    for _ in range(200):
        moved = turned(start, rng, 30.0)
        assert abs(np.linalg.norm(moved) - 1) < 1e-12
        angles.append(np.degrees(np.arccos(np.clip(moved @ start, -1, 1))))
    assert max(angles) <= 30.0 + 1e-9 and max(angles) > 25.0


def test_a_seed_draws_the_same_look_every_time_within_the_ranges():
    from skincli.render import Look

    jitter = Jitter(azimuth=40, elevation=10, distance=0.2, background=(0.3, 0.6), light=15)
    first, drawn = jitter.applied(Look(), 9)
    again, _ = jitter.applied(Look(), 9)
    other, _ = jitter.applied(Look(), 10)
    assert first == again and first != other
    assert abs((drawn.azimuth - 35.0 + 180) % 360 - 180) <= 40 and abs(drawn.elevation - 18) <= 10
    assert 1.0 <= drawn.distance_scale <= 1.2 and all(0.3 <= c <= 0.6 for c in drawn.background)
    assert first.background == drawn.background and first.distance_scale == drawn.distance_scale


@pytest.mark.parametrize("text, message", [
    ("zoom=2", "expected NAME=VALUE"), ("azimuth=-3", "azimuth must be 0 or more"),
    ("background=0.9:0.2", "background needs"), ("light", "expected NAME=VALUE"),
])
def test_bad_jitter_specs_say_what_is_wrong(text, message):
    with pytest.raises(ValueError, match=message):
        parse_jitter(text)


def test_jitter_specs_keep_the_defaults_they_do_not_name():
    assert parse_jitter("azimuth=0, background=0.5") == Jitter(azimuth=0.0, background=(0.5, 0.5))
