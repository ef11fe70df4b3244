"""The checks of a rig's content that hold whatever the file format, in one place.

Readers decode their format into arrays and hand them to these functions together with
where each element came from: ``place`` is a string ("accessor 3") or a function of an
element's index (``lambda v: f"line {first + v}"``), so messages name the file's own
places. :func:`check_rig` then checks every invariant of a finished :class:`Rig` (the
net under the readers; it is also the check of rigs built through the Python API).

Errors raise :class:`SkincliError`. Repairs (normalizing quaternions or weights) are
made here and recorded as warnings on the caller's :class:`Findings`. Codes follow the
Khronos glTF-Validator where it has one.
"""

from __future__ import annotations

from collections.abc import Callable
from contextlib import contextmanager

import numpy as np

from . import quat
from .errors import Findings, SkincliError
from .model import CUBICSPLINE, ROTATION

Place = str | Callable[[int], str] | None
QUATERNION_TOLERANCE = 1e-3  # |norm - 1| above this is worth a warning
WEIGHT_SUM_TOLERANCE = 2e-3  # |sum - 1| above this is worth a warning
# A transform component this large squared still fits a float64; beyond, products overflow.
MAX_MAGNITUDE = 1e100


def _at(place: Place, index: int) -> str | None:
    return place(index) if callable(place) else place


def _first(mask: np.ndarray) -> int:
    """The first row (index along axis 0) where ``mask`` holds anywhere."""
    rows = mask.reshape(len(mask), -1).any(axis=1) if mask.ndim > 1 else mask
    return int(np.flatnonzero(rows)[0])


@contextmanager
def keep_warnings(findings: Findings):
    """Attach the warnings found so far to an error escaping the block, so that
    ``inspect --check`` can list them with it."""
    try:
        yield findings
    except SkincliError as error:
        error.warnings = list(findings.items) + list(getattr(error, "warnings", []))
        raise


# ---------------------------------------------------------------- numbers


def finite(values, file, place: Place = None, what: str = "value") -> np.ndarray:
    """``values`` (N, ...) unchanged; an error names the first element holding NaN,
    infinity or a magnitude too large to transform (> 1e100)."""
    values = np.asarray(values)
    if values.size and values.dtype.kind == "f":
        with np.errstate(invalid="ignore"):
            bad = ~np.isfinite(values) | (np.abs(values) > MAX_MAGNITUDE)
        if bad.any():
            index = _first(bad) if values.ndim else 0
            kind = "too large to be real" if np.all(np.isfinite(values)) else "NaN or infinite"
            raise SkincliError(f"{what} is {kind}", file, _at(place, index), "ACCESSOR_NON_FINITE")
    return values


def unit_quaternions(q, file, findings: Findings | None, place: Place = None,
                     code: str = "QUATERNION_NON_UNIT", what: str = "rotation",
                     tolerance: float = QUATERNION_TOLERANCE,
                     name: Callable[[int], str] | None = None) -> np.ndarray:
    """Quaternions (..., 4) normalized. A zero (or non-finite) one is an error naming the
    first of them (``place`` gets its flat index over the leading axes); norms off 1 by
    more than ``tolerance`` are one warning. ``name(k)`` says which quaternion the flat
    index k is in the file's words ("clip 'walk' frame 3, joint 'knee'"); by default
    ``what`` and k."""
    q = np.asarray(q, dtype=np.float64)
    flat = finite(q.reshape(-1, 4), file, place, what)
    if name is None:
        name = (lambda k: f"{what} {k}") if len(flat) > 1 else (lambda k: what)  # noqa: E731
    norms = np.linalg.norm(flat, axis=1)
    zero = norms < 1e-12
    if zero.any():
        k = int(np.flatnonzero(zero)[0])
        raise SkincliError(f"{name(k)}: a zero quaternion, not a rotation", file,
                           _at(place, k), "QUATERNION_ZERO")
    off = np.abs(norms - 1.0) > tolerance
    if off.any() and findings is not None:
        k = int(np.flatnonzero(off)[0])
        findings.warn(code, f"{int(off.sum())} {what} quaternion(s) not of unit length (first: "
                      f"{name(k)}, length {norms[k]:.6g}); normalized", _at(place, k), file=file)
    return quat.renormalize(flat).reshape(q.shape)  # unit ones keep their exact bits


def increasing_times(times, file, place: Place = None) -> np.ndarray:
    """Key times (N,) checked finite and strictly increasing."""
    times = finite(np.asarray(times, dtype=np.float64), file, place, "key time")
    step = np.diff(times) <= 0
    if step.any():
        k = int(np.flatnonzero(step)[0]) + 1
        raise SkincliError(f"key time {k} ({times[k]:g} s) does not come after the one before "
                           f"({times[k - 1]:g} s)", file, _at(place, k),
                           "ACCESSOR_ANIMATION_INPUT_NON_INCREASING")
    return times


# ---------------------------------------------------------------- skin


def skin_weights(indices, weights, bone_count: int, file, findings: Findings | None,
                 place: Place = None, tolerance: float = WEIGHT_SUM_TOLERANCE,
                 unused_may_be_out_of_range: bool = False):
    """-> (indices (V, K) int32, weights (V, K) float64 rows summing to 1).

    Errors: a non-finite weight, an index that is not a whole number or lies outside
    0..bone_count-1 (with ``unused_may_be_out_of_range``, glTF's, a slot of weight 0
    that does so is only a warning: invalid, harmless; such slots become 0), a negative
    weight, a vertex whose weights are all zero. A row whose sum is off 1 by
    more than ``tolerance`` is renormalized with one warning (every row is renormalized,
    as Blender does). ``place(v)`` names vertex v."""
    weights = finite(np.asarray(weights, dtype=np.float64), file, place, "weight")
    # A place that names the vertex itself needs no "vertex v" in the sentence.
    vertex = (lambda v: "") if callable(place) else (lambda v: f"vertex {v} ")  # noqa: E731
    indices = np.asarray(indices)
    if np.issubdtype(indices.dtype, np.floating) and np.any(indices != np.round(indices)):
        v = _first(indices != np.round(indices))
        k = int(np.flatnonzero(indices[v] != np.round(indices[v]))[0])
        raise SkincliError(f"{vertex(v)}joint index {indices[v, k]:g} is not a whole number",
                           file, _at(place, v), "FILE_SYNTAX")
    outside = (indices < 0) | (indices >= bone_count)
    counted = outside & (weights != 0) if unused_may_be_out_of_range else outside
    if counted.any():
        v = _first(counted)
        k = int(np.flatnonzero(counted[v])[0])
        raise SkincliError(f"{vertex(v)}uses joint {indices[v, k]:g}, outside the skin's "
                           f"{bone_count} joints (0..{bone_count - 1})", file, _at(place, v),
                           "ACCESSOR_JOINTS_INDEX_OOB")
    if outside.any() and findings is not None:
        v = _first(outside)
        findings.warn("ACCESSOR_JOINTS_INDEX_OOB", f"{int(outside.any(axis=1).sum())} vertices "
                      f"name joints outside the skin's {bone_count} with weight 0 (first: "
                      f"{vertex(v)}joint {indices[v][outside[v]][0]:g}); invalid glTF, "
                      "harmless: ignored", _at(place, v), file=file)
    indices = np.where(outside, 0, indices).astype(np.int32)
    if np.any(weights < 0):
        v = _first(weights < 0)
        raise SkincliError(f"{vertex(v)}has a negative weight", file, _at(place, v),
                           "ACCESSOR_WEIGHTS_NEGATIVE")
    total = weights.sum(axis=1)
    if np.any(total <= 0):
        v = int(np.flatnonzero(total <= 0)[0])
        raise SkincliError(f"{vertex(v)}has all weights zero", file, _at(place, v),
                           "ACCESSOR_WEIGHTS_ZERO")
    off = np.abs(total - 1.0) > tolerance
    if off.any() and findings is not None:
        v = int(np.flatnonzero(off)[0])
        findings.warn("ACCESSOR_WEIGHTS_NON_NORMALIZED", f"{int(off.sum())} vertices' weights "
                      f"do not sum to 1 (first: vertex {v}, sum {total[v]:.6g}); renormalized",
                      _at(place, v), file=file)
    return indices, weights / total[:, None]


def inverse_bind_matrices(matrices, file, place: Place = None) -> np.ndarray:
    """(B, 4, 4) checked finite and invertible (the 3x3 part's determinant is not
    negligible next to its entries); ``place(b)`` names bone b."""
    matrices = finite(np.asarray(matrices, dtype=np.float64), file, place,
                      "inverse bind matrix")
    linear = matrices[:, :3, :3]
    size = np.abs(linear).max(axis=(1, 2), initial=0.0)
    unit = linear / np.where(size > 0, size, 1.0)[:, None, None]  # the test is scale-free
    singular = (size == 0) | (np.abs(np.linalg.det(unit)) < 1e-12)
    if singular.any():
        b = int(np.flatnonzero(singular)[0])
        raise SkincliError(f"inverse bind matrix of joint {b} is singular (not invertible)",
                           file, _at(place, b), "SKIN_IBM_SINGULAR")
    return matrices


# ---------------------------------------------------------------- skeleton


def parents_first(parents, names, file, place: Place = None, code: str = "SKELETON_CYCLE",
                  kind: str = "joint") -> list[int]:
    """An order of the joints with every parent before its children (depth first,
    children in listed order). parents (J,) holds -1 for roots; an index outside the
    joints or a cycle is an error naming a joint on it (``place(j)``)."""
    parents = np.asarray(parents, dtype=np.int64)
    count = len(parents)
    bad = (parents < -1) | (parents >= count)
    if bad.any():
        j = int(np.flatnonzero(bad)[0])
        raise SkincliError(f"{kind} {names[j]!r}: parent {parents[j]} does not exist", file,
                           _at(place, j), "UNRESOLVED_REFERENCE")
    children: list[list[int]] = [[] for _ in range(count + 1)]  # [-1] holds the roots
    for j, p in enumerate(parents.tolist()):
        children[p].append(j)
    order, stack = [], list(reversed(children[-1]))
    while stack:
        j = stack.pop()
        order.append(j)
        stack.extend(reversed(children[j]))
    if len(order) < count:
        j = min(set(range(count)) - set(order))
        raise SkincliError(f"{kind} {names[j]!r}: its parents form a cycle", file,
                           _at(place, j), code)
    return order


# ---------------------------------------------------------------- the whole rig


def check_rig(rig, findings: Findings | None = None):
    """Every invariant of the rig model, checked on a finished Rig (see skincli.rig):
    finite numbers, parents first, unit rest and key rotations (normalized with a
    warning otherwise), clips shaped for the skeleton with increasing times, skin
    indices within its bones and joints, weights summing to 1, invertible inverse bind
    matrices, one weight row per mesh vertex, faces within the mesh. Returns the rig."""
    file = rig.source
    findings = findings if findings is not None else Findings(file)
    skeleton = rig.skeleton
    _check_skeleton(skeleton, file, findings)
    for clip in rig.animations:
        _check_clip(clip, skeleton, file, findings)
    if rig.mesh is not None:
        _check_mesh(rig.mesh, file)
        if rig.mesh.morphs is not None:
            _check_morphs(rig.mesh.morphs, rig.mesh.vertex_count, rig.animations, file)
    if rig.skin is not None:
        _check_skin(rig, file, findings)
    known = set(rig.findings)
    rig.findings.extend(f for f in findings.items if f not in known)
    return rig


def _repaired(old: np.ndarray, new: np.ndarray) -> np.ndarray:
    """``new`` only where a repair changed something beyond rounding: arrays a reader
    already normalized keep their exact bits."""
    return new if np.abs(new - old).max(initial=0.0) > 1e-12 else old


def _check_skeleton(skeleton, file, findings: Findings) -> None:
    names, J = skeleton.names, skeleton.joint_count
    joint = lambda j: f"joint {names[j]!r}"  # noqa: E731
    if J == 0:
        raise SkincliError("has no joints (no nodes in its scene)", file, code="SKELETON_EMPTY")
    if len(set(names)) != J:
        repeated = next(n for n in names if names.count(n) > 1)
        raise SkincliError(f"joint name {repeated!r} is used twice", file,
                           code="SKELETON_DUPLICATE_JOINT")
    shapes = {"parents": (skeleton.parents, (J,)), "rest translations":
              (skeleton.rest_translations, (J, 3)), "rest rotations": (skeleton.rest_rotations, (J, 4))}
    if skeleton.rest_scales is not None:
        shapes["rest scales"] = (skeleton.rest_scales, (J, 3))
    for what, (array, shape) in shapes.items():
        if np.shape(array) != shape:
            raise SkincliError(f"{what} have shape {np.shape(array)}, expected {shape} for "
                               f"{J} joints", file, code="SKELETON_SHAPE")
    parents = skeleton.parents
    if np.any((parents < -1) | (parents >= np.arange(J))):
        j = int(np.flatnonzero((parents < -1) | (parents >= np.arange(J)))[0])
        raise SkincliError("parent does not come before the joint", file, joint(j),
                           "SKELETON_ORDER")
    finite(skeleton.rest_translations, file, joint, "rest translation")
    if skeleton.rest_scales is not None:
        finite(skeleton.rest_scales, file, joint, "rest scale")
    skeleton.rest_rotations = _repaired(skeleton.rest_rotations, unit_quaternions(
        skeleton.rest_rotations, file, findings, joint, what="rest rotation"))


def _check_clip(clip, skeleton, file, findings: Findings) -> None:
    J, F = skeleton.joint_count, clip.frame_count
    where = f"animation {clip.name!r}"
    if F < 1:
        raise SkincliError("clip has no keys", file, where, "ANIMATION_EMPTY")
    arrays = {"translations": (clip.translations, 3), "rotations": (clip.rotations, 4)}
    if clip.scales is not None:
        arrays["scales"] = (clip.scales, 3)
    for what, (array, width) in arrays.items():
        if np.shape(array) != (F, J, width):
            raise SkincliError(f"{what} have shape {np.shape(array)}, expected {(F, J, width)}: "
                               f"{F} keys x {J} skeleton joints", file, where,
                               "ANIMATION_JOINT_COUNT_MISMATCH")
        finite(array, file, lambda k: f"{where} key {k}", f"key {what[:-1]}")
    if np.shape(clip.interpolation) != (J, 3):
        raise SkincliError(f"interpolation has shape {np.shape(clip.interpolation)}, expected "
                           f"{(J, 3)}", file, where, "ANIMATION_JOINT_COUNT_MISMATCH")
    if np.any(clip.interpolation > CUBICSPLINE):
        raise SkincliError("unknown interpolation code", file, where,
                           "ANIMATION_SAMPLER_INVALID_INTERPOLATION")
    if not (np.isfinite(clip.fps) and clip.fps > 0):
        raise SkincliError(f"key rate {clip.fps} fps is not positive", file, where,
                           "ANIMATION_FPS")
    increasing_times(clip.times, file, lambda k: f"{where} key {k}")
    # Cubic rotation keys are raw spline values, normalized after sampling: they need
    # not be unit, but none may be zero.
    cubic = clip.interpolation[:, ROTATION] == CUBICSPLINE
    for joints, notes in ((np.flatnonzero(~cubic), findings), (np.flatnonzero(cubic), None)):
        if not joints.size:
            continue
        n = len(joints)
        keys = lambda k: f"{where} key {k // n} joint {skeleton.names[joints[k % n]]!r}"  # noqa: E731,B023
        unit = unit_quaternions(clip.rotations[:, joints], file, notes, keys, what="key rotation")
        if notes is not None:
            repaired = clip.rotations.copy()
            repaired[:, joints] = unit
            clip.rotations = _repaired(clip.rotations, repaired)
    for name, (incoming, outgoing) in (clip.tangents or {}).items():
        for tangent in (incoming, outgoing):
            finite(tangent, file, lambda k: f"{where} key {k}", f"{name} tangent")


def _check_mesh(mesh, file) -> None:
    V = mesh.vertex_count
    vertex = lambda v: f"vertex {v}"  # noqa: E731
    finite(mesh.vertices, file, vertex, "vertex position")
    if mesh.normals is not None:
        finite(mesh.normals, file, vertex, "vertex normal")
    for what, array in (("texture coordinate", mesh.uv), ("vertex colour", mesh.colors)):
        if array is not None:
            if len(array) != V:
                raise SkincliError(f"{len(array)} {what}s for {V} vertices", file,
                                   code="MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT")
            finite(array, file, vertex, what)
    faces = mesh.faces
    bad = (faces < 0) | (faces >= V)
    if bad.any():
        t = _first(bad)
        raise SkincliError(f"triangle {t} uses a vertex outside the mesh's {V}", file,
                           f"triangle {t}", "ACCESSOR_INDEX_OOB")


def _check_morphs(morphs, vertex_count: int, clips, file) -> None:
    """Morph targets over distinct mesh vertices, offsets and weights finite and shaped
    for the M targets, every clip's weights (F, M) with a mode per target."""
    M, N = morphs.count, len(morphs.vertices)
    vertices = morphs.vertices
    if vertices.ndim != 1 or np.any((vertices < 0) | (vertices >= vertex_count)) or (
            len(np.unique(vertices)) != N):
        raise SkincliError(f"morph targets name vertices outside the mesh's {vertex_count}, or "
                           "one twice", file, code="MESH_MORPH_VERTICES")
    shapes = {"morph position offsets": (morphs.positions, (M, N, 3)),
              "morph normal offsets": (morphs.normals, (M, N, 3)),
              "morph default weights": (morphs.defaults, (M,))}
    for clip in clips:
        if clip.morph_weights is not None:
            shapes[f"animation {clip.name!r} morph weights"] = (clip.morph_weights,
                                                                (clip.frame_count, M))
            shapes[f"animation {clip.name!r} morph modes"] = (clip.morph_interpolation, (M,))
    for what, (array, shape) in shapes.items():
        if array is None:
            continue
        if np.shape(array) != shape:
            raise SkincliError(f"{what} have shape {np.shape(array)}, expected {shape} for {M} "
                               f"targets", file, code="MESH_MORPH_SHAPE")
        finite(np.asarray(array, float), file, None, what)


def _check_skin(rig, file, findings: Findings) -> None:
    skin, J = rig.skin, rig.skeleton.joint_count
    if rig.mesh is None:
        raise SkincliError("a skin needs a mesh", file, code="RIG_INCOMPLETE")
    if len(skin.indices) != rig.mesh.vertex_count or skin.indices.shape != skin.weights.shape:
        raise SkincliError(f"weights for {len(skin.weights)} vertices, the mesh has "
                           f"{rig.mesh.vertex_count}", file, code="SKIN_VERTEX_COUNT_MISMATCH")
    bones = skin.bone_count
    if np.shape(skin.inverse_bind) != (bones, 4, 4):
        raise SkincliError(f"{len(skin.inverse_bind)} inverse bind matrices for {bones} bones",
                           file, code="INVALID_IBM_ACCESSOR_COUNT")
    outside = (skin.joints < 0) | (skin.joints >= J)
    if outside.any():
        b = int(np.flatnonzero(outside)[0])
        raise SkincliError(f"bone {b} names joint {skin.joints[b]}, outside the skeleton's {J}",
                           file, f"bone {b}", "UNRESOLVED_REFERENCE")
    inverse_bind_matrices(skin.inverse_bind, file, lambda b: f"bone {b}")
    indices, weights = skin_weights(skin.indices, skin.weights, bones, file, findings,
                                    lambda v: f"vertex {v}")
    skin.indices, skin.weights = indices, _repaired(skin.weights, weights)
