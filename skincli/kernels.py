"""Compiled kernels (numba): linear blend skinning, and forward kinematics of many frames.

Skinning, one parallel pass over the vertices for the positions and normals of every
frame:

    p'_v = Σ_k w_vk M_{i_vk} p_v        n'_v = normalize(Σ_k w_vk L_{i_vk} n_v)

with M (3, 4) a bone's skinning matrix ``T B^-1`` and L its linear (3, 3) part, the
formula of ``skin.linear_blend``. Each vertex accumulates its blended matrix in vector
registers (``kernels_simd``: explicit vector instructions, the same bits on every CPU),
so no (V, K, 3, 4) or (V, 3, 4) temporary exists; results go into output arrays the
caller may provide and reuse. Indices may be uint8/uint16 and weights float32
(``compact_influences``), vertices float32 or float64: nothing is converted per call
but the bone matrices (B x 16 numbers a frame).

Forward kinematics (``forward_kinematics``): global translations, rotations and
matrices in one pass, parallel over frames, bit for bit what ``pose`` computes in numpy.

numba is an optional extra (``pip install skincli[fast]``). It is imported on the first
kernel call, never at import time, so the command line starts fast; compiled code is
cached on disk in skincli's cache folder (``skincli.cache``, subfolder ``numba``), so a
new process loads it in ~0.3 s instead of compiling for seconds. ``SKINCLI_NO_NUMBA=1``
forces the numpy paths.
"""

from __future__ import annotations

import math
import os
import threading

import numpy as np

from .deferred import defer_package

_VERTEX_DTYPES = (np.float32, np.float64)
_INDEX_DTYPES = (np.uint8, np.uint16, np.int32)
_WEIGHT_DTYPES = (np.float32, np.float64)

_compiled = None  # {"lbs", "fk", "libm"} numba dispatchers once built; False without numba
# numba vectorizes math functions with Intel's SVML when that library is installed, and
# SVML rounds differently from CPU to CPU; skincli wants the C library's bits (libm.py).
os.environ.setdefault("NUMBA_DISABLE_INTEL_SVML", "1")


def _fk_kernel(parents, translations, rotations, out_translations, out_rotations,
               out_matrices):
    """The numba body of ``forward_kinematics``: parents (J,) with parents[j] < j,
    local translations (N, J, 3) and rotations (N, J, 4) -> global ones and the
    global matrices (N, J, 4, 4). Parallel over frames, joints in order within a frame.
    Each formula is written in the operation order of ``pose.global_pose`` and
    ``pose.local_matrices`` (quat.rotate, quat.multiply, quat.normalize,
    quat.to_matrix), so without fast-math the results are bit for bit the same."""
    frame_count, joint_count = translations.shape[0], translations.shape[1]
    for n in _prange(frame_count):
        for j in range(joint_count):
            tx, ty, tz = translations[n, j, 0], translations[n, j, 1], translations[n, j, 2]
            x, y, z, w = (rotations[n, j, 0], rotations[n, j, 1], rotations[n, j, 2],
                          rotations[n, j, 3])
            p = parents[j]
            if p >= 0:
                ux, uy, uz, uw = (out_rotations[n, p, 0], out_rotations[n, p, 1],
                                  out_rotations[n, p, 2], out_rotations[n, p, 3])
                cx, cy, cz = uy * tz - uz * ty, uz * tx - ux * tz, ux * ty - uy * tx
                dx, dy, dz = uy * cz - uz * cy, uz * cx - ux * cz, ux * cy - uy * cx
                tx = out_translations[n, p, 0] + (tx + 2.0 * (uw * cx + dx))
                ty = out_translations[n, p, 1] + (ty + 2.0 * (uw * cy + dy))
                tz = out_translations[n, p, 2] + (tz + 2.0 * (uw * cz + dz))
                gx = uw * x + ux * w + uy * z - uz * y
                gy = uw * y - ux * z + uy * w + uz * x
                gz = uw * z + ux * y - uy * x + uz * w
                gw = uw * w - ux * x - uy * y - uz * z
                norm = np.sqrt(gx * gx + gy * gy + gz * gz + gw * gw)
                x, y, z, w = gx / norm, gy / norm, gz / norm, gw / norm
            out_translations[n, j, 0], out_translations[n, j, 1] = tx, ty
            out_translations[n, j, 2] = tz
            out_rotations[n, j, 0], out_rotations[n, j, 1] = x, y
            out_rotations[n, j, 2], out_rotations[n, j, 3] = z, w
            _write_matrix(out_matrices[n, j], x, y, z, w, tx, ty, tz)


def _libm_kernel(code, values, out):
    """out[i] = the C library's function ``code`` (see ``libm.FUNCTIONS``) of values[i],
    with numpy's edge cases (NaN outside acos's domain, log2(0) = -inf)."""
    for i in _prange(values.shape[0]):
        x = values[i]
        if code == 0:
            out[i] = math.sin(x)
        elif code == 1:
            out[i] = math.cos(x)
        elif code == 2:
            out[i] = math.acos(x) if -1.0 <= x <= 1.0 else math.nan
        elif code == 3:
            out[i] = math.exp(x)
        else:
            out[i] = math.log2(x) if x > 0 else (-math.inf if x == 0 else math.nan)


def _write_matrix(m, x, y, z, w, tx, ty, tz):
    """m (4, 4) = [R(q) t; 0 0 0 1], R as quat.to_matrix computes it."""
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
    m[0, 0], m[0, 1], m[0, 2], m[0, 3] = 1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy), tx
    m[1, 0], m[1, 1], m[1, 2], m[1, 3] = 2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx), ty
    m[2, 0], m[2, 1], m[2, 2], m[2, 3] = 2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy), tz
    m[3, 0], m[3, 1], m[3, 2], m[3, 3] = 0.0, 0.0, 0.0, 1.0


def _prange(n):
    """range() when the body runs as plain Python; numba's prange replaces it when the
    kernels are compiled (``_kernels`` swaps the global before compiling)."""
    return range(n)


def numba_disabled() -> bool:
    """True when SKINCLI_NO_NUMBA is set to anything but "", "0" or "false"."""
    return os.environ.get("SKINCLI_NO_NUMBA", "").strip().lower() not in ("", "0", "false")


# numba's "workqueue" threading layer, unless NUMBA_THREADING_LAYER says otherwise. The
# one numba would pick here, GNU OpenMP, put its threads to sleep between calls so
# slowly that a 10k-vertex call between numpy work took ~8 ms instead of ~0.2 ms
# (measured on this 2-core machine), and it aborts a process that forks after using it
# (multiprocessing's default start on Linux). workqueue is fork-safe but must not be
# entered by two threads at once: _LOCK serializes the calls.
_THREADING_LAYER = "workqueue"
_LOCK = threading.Lock()


def _run(name, *arguments):
    """Call compiled kernel ``name`` ("lbs" or "fk"), one thread at a time."""
    with _LOCK:
        return _compiled[name](*arguments)


def _kernels():
    """The compiled kernels {"lbs", "fk", "libm"}, or None without numba (or with
    SKINCLI_NO_NUMBA set). Imports numba on the first call only; each kernel compiles
    (or loads from the disk cache) on its own first call."""
    global _compiled, _prange, _write_matrix
    if numba_disabled():
        return None
    if _compiled is None:
        # numba's first compile or cache load imports scipy.linalg only to find cython_blas.
        defer_package("scipy.linalg")
        try:
            import numba
        except ImportError:
            _compiled = False
        else:
            if "NUMBA_THREADING_LAYER" not in os.environ:
                numba.config.THREADING_LAYER = _THREADING_LAYER
            cached = _use_skincli_cache(numba)
            _prange = numba.prange
            _write_matrix = numba.njit(inline="always", cache=cached)(_write_matrix)
            from . import kernels_simd

            options = dict(parallel=True, cache=cached, nogil=True, error_model="numpy")
            _compiled = {"lbs": kernels_simd.compile_kernel(fastmath=False, **options),
                         # FK is cheap: plain IEEE arithmetic keeps it identical to numpy.
                         "fk": numba.njit(fastmath=False, **options)(_fk_kernel),
                         # The C library's functions, called element by element (libm.py).
                         "libm": numba.njit(fastmath=False, **options)(_libm_kernel)}
    return _compiled or None


def numba_jit(parallel: bool = True):
    """A decorator compiling a kernel of another module (parallel unless told, cached
    in skincli's cache folder, IEEE arithmetic), or None without numba. A parallel
    kernel loops with its module's ``_prange``, set to numba.prange before it is compiled."""
    if _kernels() is None:
        return None
    import numba

    return numba.njit(parallel=parallel, cache=_use_skincli_cache(numba), nogil=True,
                      error_model="numpy", fastmath=False)


def run_compiled(kernel, *arguments):
    """Call a kernel made with ``numba_jit``, one thread at a time (as ``_run``)."""
    with _LOCK:
        return kernel(*arguments)


def warm_up() -> None:
    """Load the skinning kernel a render's deformer calls (float64 vertices, uint8
    indices, float64 weights) from the disk cache now, without running it: numba's first
    load also imports its own support, ~0.5 s in all (AMD EPYC znver5). The fork server
    does this once, so each rendering worker it forks starts with it loaded."""
    compiled = _kernels()
    if compiled:
        load_compiled(compiled["lbs"], (np.float64, 2), (np.float64, 2), (np.uint8, 2),
                      (np.float64, 2), (np.float64, 4), (np.float64, 3), (np.float64, 3))


def load_compiled(kernel, *arguments) -> None:
    """Compile ``kernel`` (a numba dispatcher), or load it from the disk cache, for
    C-contiguous array arguments given as (dtype, ndim) pairs, without running it."""
    import numba

    kernel.compile(tuple(numba.typeof(np.empty((2,) * ndim, dtype)) for dtype, ndim in arguments))


def _use_skincli_cache(numba) -> bool:
    """Point numba's on-disk cache at skincli's cache folder (``skincli.cache``), not
    the package's own ``__pycache__``, unless NUMBA_CACHE_DIR chooses a folder; False
    (compile without caching) when no folder can be written."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return True
    from . import cache

    folder = cache.writable_folder("numba")
    if folder is None:
        return False
    numba.config.CACHE_DIR = str(folder)
    return True


def _kernel():
    """The compiled skinning kernel, or None."""
    compiled = _kernels()
    return compiled["lbs"] if compiled else None


# Below this many vertex-frames numpy skins in a few milliseconds, less than importing
# numba and loading the cached kernel (~0.5 s) costs a process that has not yet done so.
MIN_VERTEX_FRAMES = 4096


def worthwhile(vertices, bone_matrices) -> bool:
    """Whether skinning len(vertices) vertices in every frame of bone_matrices
    (..., B, 4, 4) is large enough for the kernel (MIN_VERTEX_FRAMES). By size only,
    so which path a call takes never depends on what ran before it."""
    frames = int(np.prod(np.shape(bone_matrices)[:-3], dtype=np.int64))
    return worth_compiling(len(vertices), frames)


def worth_compiling(vertex_count: int, frame_count: int) -> bool:
    """Whether skinning ``vertex_count`` vertices in ``frame_count`` frames in all is
    worth the kernel (MIN_VERTEX_FRAMES)."""
    return vertex_count * frame_count >= MIN_VERTEX_FRAMES


def available() -> bool:
    """Whether the compiled kernel can run (numba installed and not disabled)."""
    return _kernel() is not None


# Forward kinematics of fewer joint-frames takes numpy well under 10 ms.
MIN_JOINT_FRAMES = 8192


def forward_kinematics(parents, translations, rotations):
    """Global translations (..., J, 3), rotations (..., J, 4) and matrices
    (..., J, 4, 4) of local rigid transforms, as ``pose.global_pose`` followed by
    ``pose.local_matrices`` computes them; None when the compiled kernel is unavailable
    or the work is below MIN_JOINT_FRAMES, so the caller runs numpy.
    parents (J,) int, parents[j] < j, roots -1."""
    shape = np.shape(translations)
    if len(shape) < 2 or shape[-1] != 3 or np.shape(rotations) != shape[:-1] + (4,):
        return None
    if np.prod(shape[:-1], dtype=np.int64) < MIN_JOINT_FRAMES:
        return None
    if _kernels() is None:
        return None
    translations = np.ascontiguousarray(translations, dtype=np.float64)
    rotations = np.ascontiguousarray(rotations, dtype=np.float64)
    lead, joints = shape[:-2], shape[-2]
    frames = int(np.prod(lead, dtype=np.int64))
    out_t = np.empty(lead + (joints, 3))
    out_q = np.empty(lead + (joints, 4))
    out_m = np.empty(lead + (joints, 4, 4))
    _run("fk", np.ascontiguousarray(parents, dtype=np.int32),
         translations.reshape(frames, joints, 3), rotations.reshape(frames, joints, 4),
         out_t.reshape(frames, joints, 3), out_q.reshape(frames, joints, 4),
         out_m.reshape(frames, joints, 4, 4))
    return out_t, out_q, out_m


def libm(code: int, values: np.ndarray) -> np.ndarray | None:
    """The C library's function ``code`` (``libm.FUNCTIONS``) of every element of
    ``values``, compiled and parallel; None when numba is unavailable."""
    if _kernels() is None:
        return None
    flat = np.ascontiguousarray(values, dtype=np.float64).reshape(-1)
    out = np.empty_like(flat)
    _run("libm", np.int64(code), flat, out)
    return out.reshape(np.shape(values))


def index_dtype(bone_count: int) -> np.dtype:
    """The smallest index dtype the kernel takes for ``bone_count`` bones."""
    if bone_count <= 256:
        return np.dtype(np.uint8)
    if bone_count <= 65536:
        return np.dtype(np.uint16)
    return np.dtype(np.int32)


def compact_influences(indices: np.ndarray, weights: np.ndarray, bone_count: int,
                       weight_dtype=np.float32):
    """indices (V, K) and weights (V, K) in compact dtypes (uint8 up to 256 bones,
    uint16 up to 65536) for repeated skinning: convert once per skin, not per frame.
    Indices must already be within 0..bone_count-1."""
    return (np.ascontiguousarray(indices, dtype=index_dtype(bone_count)),
            np.ascontiguousarray(weights, dtype=weight_dtype))


def accepts(vertices, normals, indices, weights, bone_matrices) -> bool:
    """Whether ``linear_blend`` takes these arrays as they are: real dtypes, integer
    indices, (V, 3) vertices and normals, (V, K) indices and weights,
    (..., B, 3|4, 4) bone matrices with B >= 1. ``skin.linear_blend`` leaves anything
    else (broadcasting, odd dtypes) to numpy."""
    arrays = [np.asarray(a) for a in (vertices, indices, weights, bone_matrices)]
    vertices, indices, weights, bone_matrices = arrays
    if any(a.dtype.kind not in "fiu" for a in arrays) or indices.dtype.kind not in "iu":
        return False
    if normals is not None and (np.asarray(normals).dtype.kind not in "fiu"
                                or np.shape(normals) != vertices.shape):
        return False
    return (vertices.ndim == 2 and vertices.shape[1] == 3 and indices.ndim == 2
            and len(indices) == len(vertices) and weights.shape == indices.shape
            and bone_matrices.ndim >= 3 and bone_matrices.shape[-3] > 0
            and bone_matrices.shape[-2:] in ((3, 4), (4, 4)))


def _as_kernel_array(array, dtypes, fallback):
    """C-contiguous with one of ``dtypes`` (else ``fallback``), so the number of
    compiled specializations stays small."""
    array = np.asarray(array)
    dtype = array.dtype if array.dtype in dtypes else np.dtype(fallback)
    return np.ascontiguousarray(array, dtype=dtype)


def _as_kernel_indices(indices):
    """Indices as uint8/uint16/int32; wider integers are range-checked before the cast,
    which would otherwise wrap them into range silently."""
    indices = np.asarray(indices)
    if indices.dtype.kind not in "iu":
        raise ValueError(f"bone indices must be integers, got {indices.dtype.name}")
    if indices.dtype not in _INDEX_DTYPES and indices.size:
        if indices.min() < 0 or indices.max() > np.iinfo(np.int32).max:
            raise IndexError("bone indices out of range")
    return _as_kernel_array(indices, _INDEX_DTYPES, np.int32)


def _output(out, shape, dtype, name):
    if out is None:
        return np.empty(shape, dtype)
    if out.shape != shape or out.dtype != dtype or not out.flags.c_contiguous:
        raise ValueError(f"{name} must be a C-contiguous {np.dtype(dtype).name} array "
                         f"of shape {shape}, got {out.dtype.name} {out.shape}")
    return out


def _check_shapes(vertices, normals, indices, weights, bone_matrices):
    """The kernel reads without bounds checks, so shapes are checked here."""
    count = len(vertices)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise ValueError(f"vertices must be (V, 3), got {vertices.shape}")
    if normals is not None and np.shape(normals) != (count, 3):
        raise ValueError(f"normals must be ({count}, 3), got {np.shape(normals)}")
    if indices.ndim != 2 or len(indices) != count or weights.shape != indices.shape:
        raise ValueError(f"indices and weights must both be ({count}, K), "
                         f"got {indices.shape} and {weights.shape}")
    if bone_matrices.ndim < 3 or bone_matrices.shape[-2:] not in ((3, 4), (4, 4)):
        raise ValueError(f"bone_matrices must be (..., B, 3|4, 4), got {bone_matrices.shape}")
    if bone_matrices.shape[-3] == 0:
        raise IndexError("skinning needs at least one bone")


def linear_blend(vertices, normals, indices, weights, bone_matrices,
                 out_positions=None, out_normals=None):
    """Linear blend skinning with the compiled kernel.

    vertices (V, 3) float32|float64 (the output dtype; other dtypes become float64),
    normals (V, 3) or None, indices (V, K) uint8|uint16|int32 (other integer dtypes
    become int32), weights (V, K) float32|float64, bone_matrices (..., B, 3|4, 4).
    out_positions / out_normals: optional C-contiguous (..., V, 3) arrays of the output
    dtype to write into (reuse them across frames to avoid allocating).
    Returns positions (..., V, 3) and normals (..., V, 3) or None. Raises RuntimeError
    without numba, IndexError when any slot names a bone outside 0..B-1.
    """
    if _kernel() is None:
        raise RuntimeError("the compiled skinning kernel needs numba "
                           "(pip install 'skincli[fast]') and SKINCLI_NO_NUMBA unset")
    vertices = _as_kernel_array(vertices, _VERTEX_DTYPES, np.float64)
    indices = _as_kernel_indices(indices)
    weights = _as_kernel_array(weights, _WEIGHT_DTYPES, np.float64)
    bone_matrices = np.asarray(bone_matrices)
    _check_shapes(vertices, normals, indices, weights, bone_matrices)
    from .kernels_simd import column_bones

    dtype, count = vertices.dtype, len(vertices)
    leading, bone_count = bone_matrices.shape[:-3], bone_matrices.shape[-3]
    bones = column_bones(bone_matrices, dtype)
    frames, shape = len(bones), leading + (count, 3)
    positions = _output(out_positions, shape, dtype, "out_positions")
    if normals is None:
        normals_in, normals_out = np.empty((0, 3), dtype), np.empty((frames, 0, 3), dtype)
    else:
        normals_in = np.ascontiguousarray(normals, dtype=dtype)
        normals_out = _output(out_normals, shape, dtype, "out_normals")
    if _run("lbs", vertices, normals_in, indices, weights, bones,
            positions.reshape((frames, count, 3)),
            normals_out.reshape((frames, len(normals_in), 3))):
        bad = np.count_nonzero((indices < 0) | (indices >= bone_count))
        raise IndexError(f"{bad} influences name a bone outside 0..{bone_count - 1}")
    return positions, (None if normals is None else normals_out)
