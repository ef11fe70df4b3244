"""The compiled kernels against the numpy paths and independent formulas.

Skinning: the reference gathers every influence's bone matrix, (V, K, 3, 4), and
contracts with einsum, the formula as written, sharing no code with either
implementation. Forward kinematics: the compiled kernel must give the numpy path's bits,
and both the chained 4x4 products. Sampling's slerp: quat.slerp.
"""

import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from skincli import kernels, pose, quat, sample
from skincli.skinning import lbs
from skincli.model import Skeleton
from tests.conftest import ROOT
from tests.helpers import random_parents, random_unit_quaternions, trs_matrix

numba = pytest.importorskip("numba", reason="the compiled kernel needs numba (extra 'fast')")

seeds = st.integers(0, 2**32 - 1)


def reference_lbs(vertices, normals, indices, weights, bone_matrices):
    """Σ_k w_k M_{i_k} [p; 1] by gather-then-einsum, in float64, for bone_matrices
    (..., B, 4, 4)."""
    gathered = np.asarray(bone_matrices, np.float64)[..., indices, :3, :]  # (..., V, K, 3, 4)
    blended = np.einsum("vk,...vkij->...vij", np.asarray(weights, np.float64), gathered)
    positions = np.einsum("...vij,vj->...vi", blended[..., :3], vertices) + blended[..., 3]
    skinned = np.einsum("...vij,vj->...vi", blended[..., :3], normals)
    length = np.linalg.norm(skinned, axis=-1, keepdims=True)
    return positions, skinned / np.where(length > 0, length, 1.0)


def random_rig(rng, vertex_count, influences, bone_count, frames=()):
    """Vertices, unit normals, indices, weights (rows sum to 1, about a quarter of the
    slots zero) and near-rigid affine bone matrices (frames..., B, 4, 4)."""
    vertices = rng.normal(size=(vertex_count, 3))
    normals = rng.normal(size=(vertex_count, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    indices = rng.integers(0, bone_count, size=(vertex_count, influences))
    weights = rng.uniform(size=(vertex_count, influences))
    weights[rng.uniform(size=weights.shape) < 0.25] = 0.0
    weights[:, 0] += 1e-3  # no all-zero rows here; those have their own test
    weights /= weights.sum(axis=1, keepdims=True)
    matrices = np.tile(np.eye(4), tuple(frames) + (bone_count, 1, 1))
    matrices[..., :3, :] += 0.3 * rng.normal(size=tuple(frames) + (bone_count, 3, 4))
    return vertices, normals, indices, weights, matrices


def numpy_path(monkeypatch, *arrays):
    monkeypatch.setenv("SKINCLI_NO_NUMBA", "1")
    try:
        return lbs.linear_blend(*arrays)
    finally:
        monkeypatch.delenv("SKINCLI_NO_NUMBA")


@given(seeds, st.integers(1, 8), st.integers(1, 40), st.sampled_from([(), (1,), (3,), (2, 2)]))
@settings(max_examples=60, deadline=None)  # the first example compiles or loads the kernel
def test_kernel_numpy_and_reference_agree_in_float64(seed, influences, bone_count, frames):
    rng = np.random.default_rng(seed)
    rig = random_rig(rng, 50, influences, bone_count, frames)
    expected_positions, expected_normals = reference_lbs(*rig)
    fast = kernels.linear_blend(*rig)
    with pytest.MonkeyPatch.context() as monkeypatch:
        plain = numpy_path(monkeypatch, *rig)
    for positions, normals in (fast, plain):
        assert positions.shape == normals.shape == tuple(frames) + (50, 3)
        np.testing.assert_allclose(positions, expected_positions, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(normals, expected_normals, rtol=1e-9, atol=1e-9)


@given(seeds, st.integers(1, 8), st.sampled_from([np.float32, np.float64]))
@settings(max_examples=40, deadline=None)
def test_float32_kernel_with_compact_arrays_agrees_to_1e4_relative(seed, influences, weight_dtype):
    rng = np.random.default_rng(seed)
    vertices, normals, indices, weights, matrices = random_rig(rng, 64, influences, 24, (2,))
    compact_indices, compact_weights = kernels.compact_influences(indices, weights, 24, weight_dtype)
    assert compact_indices.dtype == np.uint8 and compact_weights.dtype == weight_dtype
    positions, skinned = kernels.linear_blend(vertices.astype(np.float32), normals.astype(np.float32),
                                              compact_indices, compact_weights, matrices)
    assert positions.dtype == skinned.dtype == np.float32
    expected_positions, expected_normals = reference_lbs(vertices, normals, indices, weights, matrices)
    scale = np.abs(expected_positions).max()
    np.testing.assert_allclose(positions, expected_positions, rtol=1e-4, atol=1e-4 * scale)
    np.testing.assert_allclose(skinned, expected_normals, rtol=1e-4, atol=1e-4)


@pytest.mark.parametrize("vertex_dtype", [np.float32, np.float64])
@pytest.mark.parametrize("weight_dtype", [np.float32, np.float64])
def test_any_pairing_of_vertex_and_weight_dtypes_skins_as_exact_weights_in_the_vertex_dtype(
        vertex_dtype, weight_dtype):
    # float32 weights beside float64 vertices (compact_influences' default dtype with a
    # float64 mesh) once failed to compile; widening a float32 is exact, narrowing rounds.
    rng = np.random.default_rng(21)
    vertices, normals, indices, weights, matrices = random_rig(rng, 300, 4, 12, (2,))
    vertices, normals = vertices.astype(vertex_dtype), normals.astype(vertex_dtype)
    given = weights.astype(weight_dtype)
    positions, skinned = kernels.linear_blend(vertices, normals, indices, given, matrices)
    assert positions.dtype == skinned.dtype == vertex_dtype
    exact = kernels.linear_blend(vertices, normals, indices, given.astype(vertex_dtype), matrices)
    assert positions.tobytes() == exact[0].tobytes() and skinned.tobytes() == exact[1].tobytes()


@pytest.mark.parametrize("influences", [3, 4, 8])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_each_vertex_gets_the_same_bits_wherever_it_falls_in_the_kernels_groups(influences, dtype):
    # The kernel skins vertices side by side in groups and parallel blocks; a vertex's
    # result must not depend on its neighbours, so shifting the array by one to three
    # vertices (every position in a group of four, across a block edge) changes nothing.
    rng = np.random.default_rng(22)
    vertices, normals, indices, weights, matrices = random_rig(rng, 1031, influences, 20, (2,))
    vertices, normals = vertices.astype(dtype), normals.astype(dtype)
    whole = kernels.linear_blend(vertices, normals, indices, weights, matrices)
    for shift in (1, 2, 3, 517):
        part = kernels.linear_blend(vertices[shift:], normals[shift:], indices[shift:],
                                    weights[shift:], matrices)
        assert part[0].tobytes() == whole[0][:, shift:].tobytes()
        assert part[1].tobytes() == whole[1][:, shift:].tobytes()


def test_zero_weight_slots_contribute_nothing():
    rng = np.random.default_rng(7)
    vertices, normals, indices, weights, matrices = random_rig(rng, 200, 2, 10)
    # Two extra slots of weight 0 pointing at a bone with a wild matrix.
    matrices = np.concatenate([matrices, 1e6 * np.ones((1, 4, 4))])
    padded_indices = np.concatenate([indices, np.full((200, 2), 10)], axis=1).astype(np.int32)
    padded_weights = np.concatenate([weights, np.zeros((200, 2))], axis=1)
    padded = kernels.linear_blend(vertices, normals, padded_indices, padded_weights, matrices)
    unpadded = kernels.linear_blend(vertices, normals, indices, weights, matrices)
    np.testing.assert_array_equal(padded[0], unpadded[0])
    np.testing.assert_array_equal(padded[1], unpadded[1])


def test_all_zero_weights_give_the_origin_and_a_zero_normal_like_numpy(monkeypatch):
    rng = np.random.default_rng(8)
    vertices, normals, indices, weights, matrices = random_rig(rng, 10, 3, 4)
    weights[::2] = 0.0
    positions, skinned = kernels.linear_blend(vertices, normals, indices, weights, matrices)
    np.testing.assert_array_equal(positions[::2], 0.0)
    np.testing.assert_array_equal(skinned[::2], 0.0)
    plain = numpy_path(monkeypatch, vertices, normals, indices, weights, matrices)
    np.testing.assert_allclose(positions, plain[0], atol=1e-12)
    np.testing.assert_allclose(skinned, plain[1], atol=1e-12)


@pytest.mark.parametrize("bone_count, dtype", [(256, np.uint8), (257, np.uint16),
                                               (300, np.uint16), (70000, np.int32)])
def test_index_dtype_is_the_smallest_that_holds_every_bone(bone_count, dtype):
    assert kernels.index_dtype(bone_count) == dtype
    assert np.iinfo(dtype).max >= bone_count - 1


def test_more_than_256_bones_uses_uint16_indices_and_agrees():
    rng = np.random.default_rng(9)
    vertices, normals, indices, weights, matrices = random_rig(rng, 500, 4, 300)
    indices[:, 0] = rng.integers(256, 300, size=500)  # every vertex uses a bone past 255
    compact, _ = kernels.compact_influences(indices, weights, 300)
    assert compact.dtype == np.uint16
    positions, skinned = kernels.linear_blend(vertices, normals, compact, weights, matrices)
    expected = reference_lbs(vertices, normals, indices, weights, matrices)
    np.testing.assert_allclose(positions, expected[0], atol=1e-9)
    np.testing.assert_allclose(skinned, expected[1], atol=1e-9)


def test_out_of_range_index_raises_instead_of_reading_past_the_bones(monkeypatch):
    rng = np.random.default_rng(10)
    rig = list(random_rig(rng, 5000, 2, 4))
    rig[2][17, 1] = 4
    with pytest.raises(IndexError, match="outside 0..3"):
        kernels.linear_blend(*rig)
    rig[1] = None  # weight 0 does not excuse a bad index, as with numpy indexing
    rig[3][17, 1] = 0.0
    with pytest.raises(IndexError):
        kernels.linear_blend(*rig)
    with pytest.raises(IndexError):  # lbs.linear_blend leaves it to numpy, which refuses too
        lbs.linear_blend(*rig)
    rig[2] = rig[2].astype(np.int64) + 2**32  # would wrap to a valid int32 if cast blindly
    with pytest.raises(IndexError):
        kernels.linear_blend(*rig)


def test_negative_indices_keep_numpy_meaning_through_skin_linear_blend(monkeypatch):
    rng = np.random.default_rng(11)
    rig = list(random_rig(rng, 5000, 2, 4))
    rig[2][:, 1] -= 4  # -4..-1: numpy counts from the end, so the same bones
    positions, normals = lbs.linear_blend(*rig)
    expected = reference_lbs(rig[0], rig[1], rig[2] % 4, rig[3], rig[4])
    np.testing.assert_allclose(positions, expected[0], atol=1e-9)
    np.testing.assert_allclose(normals, expected[1], atol=1e-9)


def test_output_arrays_are_written_in_place_and_checked():
    rng = np.random.default_rng(12)
    vertices, normals, indices, weights, matrices = random_rig(rng, 100, 4, 8, (3,))
    vertices, normals = vertices.astype(np.float32), normals.astype(np.float32)
    out_positions = np.full((3, 100, 3), np.nan, np.float32)
    out_normals = np.full((3, 100, 3), np.nan, np.float32)
    positions, skinned = kernels.linear_blend(vertices, normals, indices, weights, matrices,
                                              out_positions, out_normals)
    assert positions is out_positions and skinned is out_normals
    expected = reference_lbs(vertices, normals, indices, weights, matrices)
    np.testing.assert_allclose(out_positions, expected[0], rtol=1e-4, atol=1e-4)
    with pytest.raises(ValueError, match="out_positions"):
        kernels.linear_blend(vertices, normals, indices, weights, matrices,
                             np.empty((3, 100, 3)), out_normals)  # float64 for float32 vertices


def test_without_normals_returns_none():
    rng = np.random.default_rng(13)
    vertices, _, indices, weights, matrices = random_rig(rng, 30, 3, 5)
    positions, skinned = kernels.linear_blend(vertices, None, indices, weights, matrices[:, :3])
    assert skinned is None
    np.testing.assert_allclose(positions, reference_lbs(vertices, vertices, indices, weights,
                                                        matrices)[0], atol=1e-9)


def test_skin_linear_blend_uses_the_kernel_unless_disabled(monkeypatch):
    rng = np.random.default_rng(14)
    rig = random_rig(rng, kernels.MIN_VERTEX_FRAMES, 4, 16)
    calls = []
    real = kernels.linear_blend
    monkeypatch.setattr(kernels, "linear_blend", lambda *a: calls.append(1) or real(*a))
    fast = lbs.linear_blend(*rig)
    assert calls == [1]
    monkeypatch.setenv("SKINCLI_NO_NUMBA", "1")
    assert not kernels.available()
    plain = lbs.linear_blend(*rig)
    assert calls == [1]
    assert fast[0].dtype == plain[0].dtype == np.float64
    np.testing.assert_allclose(fast[0], plain[0], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(fast[1], plain[1], rtol=1e-12, atol=1e-12)


def run_python(code):
    """Run ``code`` in a fresh interpreter with skincli's own numba defaults."""
    environment = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    return subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          env=environment, timeout=120)


def test_numba_is_imported_only_when_skinning_first_runs():
    code = ("import sys, numpy as np; import skincli, skincli.skinning, skincli.kernels, skincli.cli\n"
            "print('numba' in sys.modules)\n"
            "skincli.kernels.linear_blend(np.zeros((1, 3)), None, np.zeros((1, 1), np.int32),\n"
            "                             np.ones((1, 1)), np.eye(4)[None])\n"
            "print('numba' in sys.modules)")
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["False", "True"]


def test_without_numba_the_numpy_path_runs():
    code = ("import sys; sys.modules['numba'] = None\n"  # makes `import numba` fail
            "import numpy as np; from skincli import kernels\nfrom skincli.skinning import lbs\n"
            "print(kernels.available())\n"
            "p, n = lbs.linear_blend(np.ones((5000, 3)), None, np.zeros((5000, 1), np.int32),\n"
            "                         np.ones((5000, 1)), 2 * np.eye(4)[None])\n"
            "print(p[0, 0], p[0, 1])")
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["False", "2.0", "2.0"]


@given(seeds, st.integers(1, 40), st.sampled_from([(), (1,), (7,), (3, 2)]))
@settings(max_examples=40, deadline=None)
def test_compiled_fk_gives_the_numpy_bits_and_the_matrix_products(seed, joints, frames):
    rng = np.random.default_rng(seed)
    parents = random_parents(rng, joints)
    t = rng.normal(size=tuple(frames) + (joints, 3))
    q = random_unit_quaternions(rng, tuple(frames) + (joints,))
    fast_t, fast_q, fast_m = compiled_fk(parents, t, q)
    skeleton = Skeleton([f"j{i}" for i in range(joints)], parents, t.reshape(-1, joints, 3)[0],
                        q.reshape(-1, joints, 4)[0])
    numpy_t, numpy_q = pose.global_pose(skeleton, t, q)
    np.testing.assert_array_equal(fast_t, numpy_t)
    np.testing.assert_array_equal(fast_q, numpy_q)
    np.testing.assert_array_equal(fast_m, pose.local_matrices(numpy_t, numpy_q))
    flat_t, flat_q = t.reshape(-1, joints, 3), q.reshape(-1, joints, 4)
    flat_m = fast_m.reshape(-1, joints, 4, 4)
    for f in range(len(flat_t)):
        expected = []
        for j, p in enumerate(parents):
            local = trs_matrix(flat_t[f, j], flat_q[f, j])
            expected.append(local if p < 0 else expected[p] @ local)
        np.testing.assert_allclose(flat_m[f], np.array(expected), atol=1e-10)


def compiled_fk(parents, t, q):
    """kernels.forward_kinematics at any size (no MIN_JOINT_FRAMES threshold)."""
    with pytest.MonkeyPatch.context() as monkeypatch:
        monkeypatch.setattr(kernels, "MIN_JOINT_FRAMES", 0)
        result = kernels.forward_kinematics(parents, t, q)
    assert result is not None
    return result


def test_forward_kinematics_routes_large_batches_through_the_kernel(monkeypatch):
    rng = np.random.default_rng(15)
    joints = 24
    frames = kernels.MIN_JOINT_FRAMES // joints + 1
    skeleton = Skeleton([f"j{i}" for i in range(joints)], random_parents(rng, joints),
                        np.zeros((joints, 3)), quat.identity(joints))
    t = rng.normal(size=(frames, joints, 3))
    q = random_unit_quaternions(rng, (frames, joints))
    calls = []
    real = kernels.forward_kinematics
    monkeypatch.setattr(kernels, "forward_kinematics", lambda *a: calls.append(1) or real(*a))
    fast = pose.forward_kinematics(skeleton, t, q, times=np.arange(frames))
    assert calls == [1] and fast.times is not None
    monkeypatch.setenv("SKINCLI_NO_NUMBA", "1")
    plain = pose.forward_kinematics(skeleton, t, q)
    np.testing.assert_array_equal(fast.matrices, plain.matrices)
    np.testing.assert_array_equal(fast.translations, plain.translations)
    np.testing.assert_array_equal(fast.rotations, plain.rotations)


def test_slerp_of_sampling_equals_quat_slerp_with_flips_and_equal_keys():
    rng = np.random.default_rng(16)
    a = random_unit_quaternions(rng, (300, 5))
    b = random_unit_quaternions(rng, (300, 5))
    b[:50] = a[:50]  # equal keys: the small-angle branch
    b[50:100] = -a[50:100]  # the same rotation the other way round the sphere
    b[100:150] = a[100:150] + 1e-9 * rng.normal(size=(50, 5, 4))  # nearly equal
    b[100:150] /= np.linalg.norm(b[100:150], axis=-1, keepdims=True)
    u = rng.uniform(size=300)
    u[:20], u[20:40] = 0.0, 1.0
    expected = quat.slerp(a, b, np.broadcast_to(u[:, None], (300, 5)))
    np.testing.assert_allclose(sample._slerp_keys(a, b, u), expected, atol=1e-12)


def test_kernel_works_after_fork_and_from_concurrent_threads():
    # numba's default threading layer here (GNU OpenMP) aborts a forked child that runs
    # a kernel, and its "workqueue" layer aborts on concurrent entry; kernels picks
    # workqueue and serializes calls.
    code = ("import multiprocessing, threading, numpy as np\n"
            "from skincli import kernels\n"
            "args = (np.ones((20000, 3)), None, np.zeros((20000, 2), np.int32),\n"
            "        np.full((20000, 2), 0.5), 3 * np.eye(4)[None])\n"
            "def total(_=None): return float(kernels.linear_blend(*args)[0].sum())\n"
            "print(total())\n"
            "with multiprocessing.get_context('fork').Pool(2) as pool: print(*pool.map(total, [0, 1]))\n"
            "results = []\n"
            "threads = [threading.Thread(target=lambda: results.append(total())) for _ in range(6)]\n"
            "[t.start() for t in threads]; [t.join() for t in threads]\n"
            "print(*results)")
    result = run_python(code)
    assert result.returncode == 0, result.stderr
    assert [float(x) for x in result.stdout.split()] == [180000.0] * 9
