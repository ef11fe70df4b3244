"""Skinning with optimized centers of rotation: closed forms, the centers against a
direct per-vertex, per-triangle evaluation of Le and Hodgins' integral, and the cache."""

import shutil

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from skincli.skinning import cor
from skincli.skinning import linear_blend, normalize_weights
from tests.conftest import ARM
from tests.helpers import random_unit_quaternions, trs_matrix

seeds = st.integers(0, 2**32 - 1)


@pytest.fixture(autouse=True)
def user_cache(tmp_path, monkeypatch):
    """Keep every cache write of these tests in a temporary user cache."""
    folder = tmp_path / "user-cache"
    monkeypatch.setenv("SKINCLI_CACHE_DIR", str(folder))
    return folder


# ---------------------------------------------------------------- the integral, directly


def similarity(wp, wv, sigma):
    """Le and Hodgins' equation 1, term by term over ordered bone pairs j != k."""
    total = 0.0
    for j in range(len(wp)):
        for k in range(len(wp)):
            if j != k:
                kernel = np.exp(-((wp[j] * wv[k] - wp[k] * wv[j]) ** 2) / sigma**2)
                total += wp[j] * wp[k] * wv[j] * wv[k] * kernel
    return total


def pieces(corners, weights, epsilon):
    """Split a triangle at its edge midpoints (weights interpolated) until the weights
    across every edge differ by at most epsilon; yields (centroid, area, mean weights)."""
    if max(np.linalg.norm(weights[a] - weights[(a + 1) % 3]) for a in range(3)) <= epsilon:
        area = 0.5 * np.linalg.norm(np.cross(corners[1] - corners[0], corners[2] - corners[0]))
        yield corners.mean(0), area, weights.mean(0)
        return
    mid_p = [(corners[a] + corners[(a + 1) % 3]) / 2 for a in range(3)]
    mid_w = [(weights[a] + weights[(a + 1) % 3]) / 2 for a in range(3)]
    for p, w in (([corners[0], mid_p[0], mid_p[2]], [weights[0], mid_w[0], mid_w[2]]),
                 ([mid_p[0], corners[1], mid_p[1]], [mid_w[0], weights[1], mid_w[1]]),
                 ([mid_p[2], mid_p[1], corners[2]], [mid_w[2], mid_w[1], weights[2]]),
                 ([mid_p[0], mid_p[1], mid_p[2]], mid_w)):
        yield from pieces(np.array(p), np.array(w), epsilon)


def direct_centers(vertices, faces, dense, sigma=0.1, epsilon=0.1):
    quadrature = [q for f in faces for q in pieces(vertices[f], dense[f], epsilon)]
    centers = vertices.copy()
    for i, wi in enumerate(dense):
        numerator, denominator = np.zeros(3), 0.0
        for centroid, area, wt in quadrature:
            s = similarity(wi, wt, sigma) * area
            numerator += s * centroid
            denominator += s
        if denominator > 0:
            centers[i] = numerator / denominator
    return centers


def bumpy_grid(rng, n=5):
    """An n x n height field with smooth weights over three bones plus a few one-bone
    vertices; returns vertices, faces, indices (V, 3), weights (V, 3)."""
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n), indexing="ij")
    vertices = np.stack([x.ravel(), y.ravel(), 0.1 * rng.normal(size=n * n)], axis=1)
    quad = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    faces = np.concatenate([np.stack([quad, quad + n, quad + 1], 1),
                            np.stack([quad + 1, quad + n, quad + n + 1], 1)])
    raw = np.stack([1 - x.ravel(), x.ravel() * y.ravel(), x.ravel() * (1 - y.ravel())], axis=1)
    raw += 0.3 * rng.uniform(size=raw.shape) ** 3
    raw[rng.choice(n * n, 3, replace=False)] = [1.0, 0.0, 0.0]
    return vertices, faces, np.tile(np.arange(3, dtype=np.int32), (n * n, 1)), normalize_weights(raw)


@pytest.mark.parametrize("seed", [0, 1])
@pytest.mark.parametrize("epsilon", [0.1, 10.0])  # refined as the paper says; one point per triangle
def test_centers_equal_the_direct_evaluation_of_the_integral(seed, epsilon):
    rng = np.random.default_rng(seed)
    vertices, faces, indices, weights = bumpy_grid(rng)
    dense = cor.dense_weights(indices, weights)
    expected = direct_centers(vertices, faces, dense, epsilon=epsilon)
    np.testing.assert_allclose(cor.optimized_centers(vertices, faces, indices, weights, epsilon=epsilon),
                               expected, atol=1e-12)


def test_sparse_slots_in_any_order_give_the_same_centers():
    rng = np.random.default_rng(2)
    vertices, faces, indices, weights = bumpy_grid(rng)
    order = np.argsort(rng.uniform(size=indices.shape), axis=1)
    shuffled = cor.optimized_centers(vertices, faces, np.take_along_axis(indices, order, 1),
                                     np.take_along_axis(weights, order, 1))
    np.testing.assert_allclose(shuffled, cor.optimized_centers(vertices, faces, indices, weights), atol=1e-14)


@given(seeds)
@settings(max_examples=10, deadline=None)
def test_centers_move_with_the_mesh(seed):
    rng = np.random.default_rng(seed)
    vertices, faces, indices, weights = bumpy_grid(np.random.default_rng(3))
    turn, shift = Rotation.random(random_state=seed).as_matrix(), rng.normal(size=3)
    moved = cor.optimized_centers(vertices @ turn.T + shift, faces, indices, weights)
    original = cor.optimized_centers(vertices, faces, indices, weights)
    np.testing.assert_allclose(moved, original @ turn.T + shift, atol=1e-12)


def test_one_bone_vertices_are_their_own_centers():
    vertices, faces, indices, weights = bumpy_grid(np.random.default_rng(4))
    single = weights.max(axis=1) == 1.0
    centers = cor.optimized_centers(vertices, faces, indices, weights)
    np.testing.assert_array_equal(centers[single], vertices[single])


# ---------------------------------------------------------------- skinning closed forms


def random_mesh_skin(rng, bones):
    vertices, faces, _, _ = bumpy_grid(rng)
    indices = np.array([rng.choice(bones, 3, replace=False) for _ in vertices], np.int32)
    return vertices, faces, indices, normalize_weights(rng.uniform(0.05, 1, size=indices.shape))


@given(seeds)
@settings(max_examples=20, deadline=None)
def test_single_joint_is_the_rigid_transform(seed):
    rng = np.random.default_rng(seed)
    vertices, faces, indices, weights = random_mesh_skin(rng, 3)
    matrix = trs_matrix(rng.normal(size=3), random_unit_quaternions(rng, ()))
    normals = rng.normal(size=vertices.shape)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    centers = cor.optimized_centers(vertices, faces, indices, weights)
    # Three bones, one transform: a single joint as far as the motion goes.
    positions, turned = cor.center_of_rotation_skin(vertices, normals, centers, indices, weights,
                                                    np.tile(matrix, (3, 1, 1)))
    np.testing.assert_allclose(positions, vertices @ matrix[:3, :3].T + matrix[:3, 3], atol=1e-12)
    np.testing.assert_allclose(turned, normals @ matrix[:3, :3].T, atol=1e-12)


@given(seeds)
@settings(max_examples=20, deadline=None)
def test_equal_rotations_blend_like_lbs(seed):
    rng = np.random.default_rng(seed)
    vertices, faces, indices, weights = random_mesh_skin(rng, 4)
    rotation = random_unit_quaternions(rng, ())
    matrices = np.array([trs_matrix(rng.normal(size=3), rotation) for _ in range(4)])
    centers = cor.optimized_centers(vertices, faces, indices, weights)
    positions, _ = cor.center_of_rotation_skin(vertices, None, centers, indices, weights, matrices)
    np.testing.assert_allclose(positions, linear_blend(vertices, None, indices, weights, matrices)[0],
                               atol=1e-12)


def test_formula_per_vertex():
    # p' = R (p - c) + Σ w M c, with R the normalized, hemisphere-aligned quaternion blend.
    rng = np.random.default_rng(9)
    vertices, faces, indices, weights = random_mesh_skin(rng, 4)
    quaternions = random_unit_quaternions(rng, (4,))
    matrices = np.array([trs_matrix(rng.normal(size=3), q) for q in quaternions])
    centers = cor.optimized_centers(vertices, faces, indices, weights)
    positions, _ = cor.center_of_rotation_skin(vertices, None, centers, indices, weights, matrices)
    for v in range(len(vertices)):
        strongest = quaternions[indices[v, np.argmax(weights[v])]]
        influences = list(zip(indices[v], weights[v]))
        q = sum(w * np.sign(quaternions[i] @ strongest) * quaternions[i] for i, w in influences)
        rotation = Rotation.from_quat(q / np.linalg.norm(q)).as_matrix()
        moved_center = sum(w * (matrices[i] @ np.append(centers[v], 1))[:3] for i, w in influences)
        expected = rotation @ (vertices[v] - centers[v]) + moved_center
        np.testing.assert_allclose(positions[v], expected, atol=1e-12)


# ---------------------------------------------------------------- cache


@pytest.fixture
def counted(monkeypatch):
    calls = []
    compute = cor.optimized_centers

    def counting(*args, **kwargs):
        calls.append(1)
        return compute(*args, **kwargs)

    monkeypatch.setattr(cor, "optimized_centers", counting)
    return calls


def cached_centers(vertices, faces, indices, weights):
    from skincli.model import Mesh
    from skincli.skinning.deformer import centers_of_rotation

    return centers_of_rotation(Mesh(vertices, faces), indices, weights)


def cache_entries(folder):
    return sorted((folder / "cor").glob("*.npz"))


def test_second_call_reads_the_cache(counted, user_cache):
    vertices, faces, indices, weights = bumpy_grid(np.random.default_rng(5))
    first = cached_centers(vertices, faces, indices, weights)
    second = cached_centers(vertices, faces, indices, weights)
    assert len(counted) == 1
    np.testing.assert_array_equal(first, second)
    assert len(cache_entries(user_cache)) == 1


def test_the_cache_folder_follows_xdg_when_not_set(tmp_path, counted, monkeypatch):
    from skincli import cache

    monkeypatch.delenv("SKINCLI_CACHE_DIR")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache.folder() == tmp_path / "xdg" / "skincli"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache.folder() == tmp_path / "home" / ".cache" / "skincli"
    vertices, faces, indices, weights = bumpy_grid(np.random.default_rng(9))
    cached_centers(vertices, faces, indices, weights)
    assert len(cache_entries(tmp_path / "home" / ".cache" / "skincli")) == 1


def test_changed_weights_or_mesh_recompute(counted, user_cache):
    vertices, faces, indices, weights = bumpy_grid(np.random.default_rng(6))
    first = cached_centers(vertices, faces, indices, weights)
    changed = weights.copy()
    changed[0] = [0.5, 0.25, 0.25]
    second = cached_centers(vertices, faces, indices, changed)
    assert len(counted) == 2 and not np.array_equal(first[0], second[0])
    cached_centers(vertices * 2.0, faces, indices, weights)
    assert len(counted) == 3
    assert len(cache_entries(user_cache)) == 3


def test_unwritable_cache_computes_and_says_so_once(tmp_path, counted, monkeypatch, capsys):
    from skincli import cache

    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("SKINCLI_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(cache, "_warned", set())
    vertices, faces, indices, weights = bumpy_grid(np.random.default_rng(7))
    first = cached_centers(vertices, faces, indices, weights)
    second = cached_centers(vertices, faces, indices, weights)
    np.testing.assert_array_equal(first, second)
    assert len(counted) == 2
    notes = [line for line in capsys.readouterr().err.splitlines() if "cache" in line]
    assert len(notes) == 1 and "cannot write the cache folder" in notes[0]


def test_damaged_cache_entry_is_recomputed(counted, user_cache):
    vertices, faces, indices, weights = bumpy_grid(np.random.default_rng(8))
    expected = cached_centers(vertices, faces, indices, weights)
    (entry,) = cache_entries(user_cache)
    entry.write_bytes(b"not a numpy file")
    np.testing.assert_array_equal(cached_centers(vertices, faces, indices, weights), expected)
    assert len(counted) == 2
    np.testing.assert_array_equal(cached_centers(vertices, faces, indices, weights), expected)
    assert len(counted) == 2


# ---------------------------------------------------------------- whole rigs


def test_arm_deforms_end_to_end(tmp_path, user_cache):
    import skincli

    shutil.copytree(ARM, tmp_path / "arm")
    rig = skincli.load(tmp_path / "arm")
    pose = rig.sample(np.linspace(0.0, 1.0, 5), animation="bend")
    positions, normals = rig.deform(pose, method="cor", normals=True)
    assert positions.shape == (5, rig.mesh.vertex_count, 3)
    assert len(cache_entries(user_cache)) == 1
    assert sorted(p.name for p in (tmp_path / "arm").iterdir()) == sorted(p.name for p in ARM.iterdir())
    np.testing.assert_allclose(rig.deform(rig.rest_pose(), method="cor"), rig.mesh.vertices, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-12)
    single = rig.skin.weights.max(axis=1) > 1 - 1e-12
    np.testing.assert_allclose(positions[:, single], rig.deform(pose)[:, single], atol=1e-9)


def test_fox_deforms_end_to_end(shared, user_cache):
    try:
        from skincli.formats.gltf import read_gltf
    except ImportError as error:
        pytest.skip(f"glTF reader not available: {error}")
    rig = read_gltf(shared / "fixtures" / "gltf" / "Fox.glb")
    pose = rig.sample(np.linspace(0.0, 1.0, 3), animation="Walk")
    positions, normals = rig.deform(pose, method="cor", normals=True)
    assert positions.shape == (3, rig.mesh.vertex_count, 3) and np.all(np.isfinite(positions))
    np.testing.assert_allclose(np.linalg.norm(normals, axis=-1), 1.0, atol=1e-9)
    # The centers went to the user cache, never beside the model.
    assert len(cache_entries(user_cache)) == 1
    assert not list((shared / "fixtures" / "gltf").glob(".skincli-*"))
