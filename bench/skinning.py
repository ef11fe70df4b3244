"""Skinning throughput (vertices/s, positions and normals) of the compiled kernel, beside
plain numpy gather-then-einsum in the same run, and skincli's numpy fallback path; at
V=1M K=4 also beside the scalar numba loop the kernel was before issue 20
(bench/scalar_lbs.py), float32 against float64, and the API path ``rig.deform(pose)``
of a 1M-vertex rig (float64, as a Mesh stores its vertices)."""

from __future__ import annotations

import numpy as np

from bench.report import Row
from bench.timing import measure, measure_side_by_side

JOINTS = 24
SIZES = (10_000, 100_000, 1_000_000)
QUICK_SIZES = (10_000, 100_000)
INFLUENCES = (4, 8)
DTYPES = (np.float32, np.float64)
TARGET_VERTICES_PER_S = 150e6  # V = 1M, K = 4, float32, and rig.deform (issue 20)
SCALAR = "scalar numba loop (before #20)"


def gather_einsum_lbs(vertices, normals, indices, weights, bone_matrices):
    """The textbook formula in plain numpy: gather each influence's (3, 4) matrix into a
    (V, K, 3, 4) array, blend with einsum, apply. Positions and unit normals."""
    gathered = bone_matrices[:, :3, :][indices]  # (V, K, 3, 4)
    blended = np.einsum("vk,vkij->vij", weights, gathered)
    positions = np.einsum("vij,vj->vi", blended[..., :3], vertices) + blended[..., 3]
    skinned = np.einsum("vij,vj->vi", blended[..., :3], normals)
    skinned /= np.linalg.norm(skinned, axis=-1, keepdims=True)
    return positions, skinned


def synthetic_skin(count: int, influences: int, dtype, rng):
    """Random vertices, unit normals, uint8 indices into JOINTS bones, weights summing to
    1 (in ``dtype``) and rigid bone matrices (in ``dtype``)."""
    from skincli import quat

    vertices = rng.normal(size=(count, 3)).astype(dtype)
    normals = rng.normal(size=(count, 3))
    normals = (normals / np.linalg.norm(normals, axis=1, keepdims=True)).astype(dtype)
    indices = rng.integers(0, JOINTS, size=(count, influences)).astype(np.uint8)
    weights = rng.uniform(size=(count, influences))
    weights = (weights / weights.sum(axis=1, keepdims=True)).astype(dtype)
    q = rng.normal(size=(JOINTS, 4))
    matrices = np.tile(np.eye(4), (JOINTS, 1, 1))
    matrices[:, :3, :3] = quat.to_matrix(q / np.linalg.norm(q, axis=1, keepdims=True))
    matrices[:, :3, 3] = rng.normal(size=(JOINTS, 3))
    return vertices, normals, indices, weights, matrices.astype(dtype)


def configuration_rows(count, influences, dtype, runs, rng) -> list[Row]:
    from skincli import kernels
    from skincli.skinning import lbs as skin

    arrays = synthetic_skin(count, influences, dtype, rng)
    dtype_name = np.dtype(dtype).name
    label = f"V={count:,} K={influences} {dtype_name}"
    baseline = measure(lambda: gather_einsum_lbs(*arrays), runs, min_seconds=0.2)
    rows = []
    if kernels.available():
        out = (np.empty((count, 3), dtype), np.empty((count, 3), dtype))
        fast = measure(lambda: kernels.linear_blend(*arrays, *out), runs, min_seconds=0.2)
        vertices, normals, indices, weights, matrices = arrays
        expected = gather_einsum_lbs(vertices.astype(np.float64), normals.astype(np.float64),
                                     indices, weights.astype(np.float64),
                                     matrices.astype(np.float64))
        error = max(np.abs(out[0] - expected[0]).max() / np.abs(expected[0]).max(),
                    np.abs(out[1] - expected[1]).max())
        target = TARGET_VERTICES_PER_S if (count, influences, dtype) == (1_000_000, 4, np.float32) else None
        rows.append(Row("skinning", f"kernel {label}", fast.rate(count), "vertices/s",
                        baseline.rate(count), "gather-einsum", target,
                        note=f"max rel. diff {error:.0e}", median_s=fast.median,
                        best_s=fast.best, runs=fast.runs))
    plain = measure(lambda: skin.linear_blend_numpy(*arrays), max(1, runs // 2), min_seconds=0.2)
    rows.append(Row("skinning", f"numpy path {label}", plain.rate(count), "vertices/s",
                    baseline.rate(count), "gather-einsum", median_s=plain.median,
                    best_s=plain.best, runs=plain.runs, note="fallback without numba"))
    return rows


def before_after_rows(count, runs, rng) -> list[Row]:
    """The kernel at K=4 in float32 and float64 beside the scalar loop it replaced, all
    four called in turn, and float32's rate against float64's."""
    from skincli import kernels

    from bench.scalar_lbs import scalar_linear_blend

    calls, label = {}, f"V={count:,} K=4"
    for dtype in DTYPES:
        arrays = synthetic_skin(count, 4, dtype, rng)
        out = (np.empty((count, 3), dtype), np.empty((count, 3), dtype))
        name = np.dtype(dtype).name
        calls[name] = lambda arrays=arrays, out=out: kernels.linear_blend(*arrays, *out)
        calls["scalar " + name] = lambda arrays=arrays, out=out: scalar_linear_blend(*arrays, *out)
    timings = measure_side_by_side(calls, runs, min_seconds=0.2)
    rows = []
    for dtype in DTYPES:
        name = np.dtype(dtype).name
        fast, slow = timings[name], timings["scalar " + name]
        rows.append(Row("skinning", f"kernel {label} {name}, positions and normals", fast.rate(count),
                        "vertices/s", slow.rate(count), SCALAR,
                        TARGET_VERTICES_PER_S if dtype is np.float32 else None,
                        median_s=fast.median, best_s=fast.best, runs=fast.runs))
    ratio = timings["float64"].median / timings["float32"].median
    before = timings["scalar float64"].median / timings["scalar float32"].median
    rows.append(Row("skinning", f"kernel {label}: float32 rate / float64 rate", ratio, "x",
                    target=1.0, note=f"the scalar loop's: {before:.2f}"))
    return rows


def deform_rows(rows_count, runs) -> list[Row]:
    """``rig.deform(pose)`` of a skinned grid (1M vertices, 24 joints, K=4; float64, int32
    indices as a Skin holds them), positions and with normals, beside the scalar loop
    given the same arrays and a new output array each call, as rig.deform makes."""
    from skincli.pose import skinning_matrices

    from bench.scalar_lbs import scalar_linear_blend
    from tests import rigs

    rig = rigs.skinned_grid(rows_count, 1000)
    mesh, skin = rig.mesh, rig.skin
    count = mesh.vertex_count
    pose = rig.sample(0.5)

    def scalar(normals):
        def call():
            out = np.empty((count, 3)), (np.empty((count, 3)) if normals else None)
            scalar_linear_blend(mesh.vertices, mesh.normals if normals else None, skin.indices,
                                skin.weights, skinning_matrices(pose, skin), *out)
        return call

    timings = measure_side_by_side({
        "positions": lambda: rig.deform(pose), "normals": lambda: rig.deform(pose, normals=True),
        "scalar positions": scalar(False), "scalar normals": scalar(True)}, runs, min_seconds=0.2)
    rows = []
    for key, what in (("positions", "positions"), ("normals", "positions and normals")):
        fast, slow = timings[key], timings["scalar " + key]
        rows.append(Row("skinning", f"rig.deform(pose) V={count:,} K=4 float64, {what}",
                        fast.rate(count), "vertices/s", slow.rate(count), SCALAR,
                        TARGET_VERTICES_PER_S, median_s=fast.median, best_s=fast.best,
                        runs=fast.runs, note="API path: skinning matrices, output allocated"))
    return rows


def run(runs: int, quick: bool) -> list[Row]:
    from skincli import kernels

    rng = np.random.default_rng(6)
    rows = []
    for count in QUICK_SIZES if quick else SIZES:
        for influences in INFLUENCES:
            for dtype in DTYPES:
                rows.extend(configuration_rows(count, influences, dtype, runs, rng))
    if kernels.available():
        rows.extend(before_after_rows(QUICK_SIZES[-1] if quick else SIZES[-1], runs, rng))
        rows.extend(deform_rows(100 if quick else 1000, runs))
    return rows
