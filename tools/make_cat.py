"""Generate skincli's bundled cat: mesh, skeleton, skinning weights and two clips.

    python tools/make_cat.py [FOLDER]          (default: assets/cat)

Everything is derived from one table of joint positions, so the parts agree by
construction:

1. Skeleton: named joints in bind pose (identity rotations), Y up, facing +Z.
2. Mesh: each body part is a signed-distance primitive (tapered capsules along the
   bones, ellipsoids for chest, belly, head, muzzle, paws), blended with a smooth
   minimum; marching cubes meshes the zero set, then rounds of tangential relaxation
   (even triangles) and Newton projection back onto the implicit surface make it
   smooth and exact. Limbs are capsules around their bones, so every joint lies on
   its limb's centre line, inside the volume.
3. Weights: bone heat (Baran and Popovic 2007), solved on skeletons that hold the
   torso and at most one limb, blended by smooth per-limb memberships that vanish
   wherever another limb is as near: no paw is pulled by the tail and no left leg by a
   right one, by construction (see the weights section).
4. Clips: a walk in place (two strides in 2 s at 24 fps; diagonal couplets, paws
   placed by two-bone IK, spine and head counter-motion, tail sway) and a 4 s idle
   (tail swish, head turn, ear flicks, breathing, weight shift with planted paws).
   Every channel is periodic in the clip and the last key is a copy of the first, so
   both loop without a jump. Keys are per frame at 24 fps.

Nothing is random, so the output is the same bit for bit on every run. Needs the
``generate`` extra (scikit-image, scipy) besides skincli's own dependencies.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from skincli import quat  # noqa: E402
from skincli.formats.native import save_rig  # noqa: E402
from skincli.pose import global_pose  # noqa: E402
from skincli.model import LINEAR, Clip, Mesh, Skeleton, Skin, vertex_normals  # noqa: E402
from skincli.rig import Rig  # noqa: E402

FPS = 24
GRID_STEP = 0.0065  # marching-cubes voxel size: sets the triangle count (about 20k)
DECIMALS = 6  # positions and normals are rounded so the files stay small and stable

# ---------------------------------------------------------------- skeleton

# name, parent, bind position (x left, y up, z forward). The cat is about 0.5 long from
# nose (z = 0.25) to rump (z = -0.23) and stands 0.25 high at the shoulders.
SIDES = {"left": 1.0, "right": -1.0}


def _joint_table():
    rows = [("pelvis", None, (0, 0.205, -0.150)),
            ("spine_01", "pelvis", (0, 0.212, -0.075)),
            ("spine_02", "spine_01", (0, 0.215, 0.005)),
            ("spine_03", "spine_02", (0, 0.214, 0.080)),
            ("neck", "spine_03", (0, 0.238, 0.132)),
            ("head", "neck", (0, 0.282, 0.183))]
    for side, s in SIDES.items():
        rows.append((f"ear_{side}", "head", (0.026 * s, 0.322, 0.196)))
    for side, s in SIDES.items():
        rows += [(f"front_{side}_upper", "spine_03", (0.040 * s, 0.195, 0.098)),
                 (f"front_{side}_lower", f"front_{side}_upper", (0.041 * s, 0.116, 0.066)),
                 (f"front_{side}_wrist", f"front_{side}_lower", (0.040 * s, 0.032, 0.096)),
                 (f"front_{side}_paw", f"front_{side}_wrist", (0.040 * s, 0.014, 0.108))]
    for side, s in SIDES.items():
        rows += [(f"back_{side}_upper", "pelvis", (0.044 * s, 0.192, -0.160)),
                 (f"back_{side}_lower", f"back_{side}_upper", (0.047 * s, 0.122, -0.112)),
                 (f"back_{side}_ankle", f"back_{side}_lower", (0.045 * s, 0.058, -0.188)),
                 (f"back_{side}_paw", f"back_{side}_ankle", (0.045 * s, 0.014, -0.162))]
    tail = [(0.214, -0.222), (0.204, -0.265), (0.190, -0.308), (0.180, -0.352),
            (0.177, -0.397), (0.184, -0.441), (0.198, -0.482)]
    for i, (y, z) in enumerate(tail):
        rows.append((f"tail_{i + 1:02d}", "pelvis" if i == 0 else f"tail_{i:02d}", (0, y, z)))
    return rows


JOINTS = _joint_table()
NAMES = [name for name, _, _ in JOINTS]
PARENTS = np.array([-1 if p is None else NAMES.index(p) for _, p, _ in JOINTS], np.int32)
BIND = np.array([pos for _, _, pos in JOINTS], dtype=np.float64)
J = len(NAMES)


def _bone_ends() -> np.ndarray:
    """(J, 3) the far end of each joint's bone: its main child, or a tip for leaves. The
    bone is the segment a joint moves; heat weights flow from it."""
    main_child = {"pelvis": "spine_01", "spine_03": "neck"}
    tips = {"head": (0, 0.292, 0.232),
            "tail_07": (0, 0.214, -0.516)}
    for side, s in SIDES.items():
        tips[f"ear_{side}"] = (0.045 * s, 0.376, 0.188)
        tips[f"front_{side}_paw"] = (0.040 * s, 0.012, 0.130)
        tips[f"back_{side}_paw"] = (0.045 * s, 0.012, -0.136)
    ends = np.empty((J, 3))
    for j, name in enumerate(NAMES):
        if name in tips:
            ends[j] = tips[name]
        else:
            child = main_child.get(name) or NAMES[int(np.flatnonzero(PARENTS == j)[0])]
            ends[j] = BIND[NAMES.index(child)]
    return ends


BONE_END = _bone_ends()


def skeleton(bind: np.ndarray) -> Skeleton:
    """The skeleton with identity rest rotations at bind positions (J, 3)."""
    local = bind - np.where((PARENTS >= 0)[:, None], bind[np.maximum(PARENTS, 0)], 0.0)
    return Skeleton(list(NAMES), PARENTS.copy(), local, quat.identity(J))


# ---------------------------------------------------------------- body parts

# Body parts for weighting: the torso (spine, neck, head and ears) and the limbs (legs
# and tail), which must never share a vertex. The mesh is built from the same parts,
# with the head and ears as parts of their own so that they blend more tightly.
TORSO = ["pelvis", "spine_01", "spine_02", "spine_03", "neck", "head", "ear_left", "ear_right"]
LIMBS = [f"front_{s}" for s in SIDES] + [f"back_{s}" for s in SIDES] + ["tail"]
PARTS = ["torso", "head", "ear_left", "ear_right"] + LIMBS
LIMB_ROWS = slice(4, None)  # the limbs' rows in part_sdfs


def part_joints(part: str) -> list[int]:
    if part == "torso":
        return [NAMES.index(n) for n in TORSO]
    return [j for j, n in enumerate(NAMES) if n.startswith(part)]


def _p(name):
    return BIND[NAMES.index(name)]


def part_primitives() -> dict[str, list[tuple]]:
    """Per part, SDF primitives: ("capsule", a, b, radius_a, radius_b),
    ("ellipsoid", centre, radii), ("ear", base, tip, radius_base, radius_tip),
    ("paw", centre, radii) (an ellipsoid with a flat sole on y = 0)."""
    parts = {"torso": [
        ("ellipsoid", (0, 0.203, -0.150), (0.054, 0.058, 0.090)),   # hips and rump
        ("ellipsoid", (0, 0.188, -0.040), (0.058, 0.064, 0.112)),   # belly
        ("ellipsoid", (0, 0.177, 0.062), (0.057, 0.073, 0.074)),    # chest
        ("capsule", _p("pelvis"), _p("spine_03"), 0.040, 0.042),     # back line
        ("capsule", _p("spine_03"), _p("head"), 0.046, 0.036),       # neck
    ], "head": [
        ("ellipsoid", (0, 0.296, 0.193), (0.050, 0.045, 0.044)),    # skull
        ("ellipsoid", (0, 0.276, 0.232), (0.022, 0.016, 0.016)),    # muzzle
        ("ellipsoid", (0, 0.284, 0.246), (0.008, 0.006, 0.007)),    # nose
        ("ellipsoid", (0, 0.259, 0.228), (0.012, 0.008, 0.011)),    # chin
    ]}
    for side, s in SIDES.items():
        parts["head"] += [
            ("ellipsoid", (0.027 * s, 0.276, 0.206), (0.028, 0.024, 0.026)),   # cheeks
            ("ellipsoid", (0.011 * s, 0.272, 0.240), (0.013, 0.011, 0.011))]   # whisker pads
        parts["torso"].append(
            ("ellipsoid", (0.026 * s, 0.224, 0.083), (0.022, 0.030, 0.034)))   # shoulders
        ear = NAMES.index(f"ear_{side}")
        parts[f"ear_{side}"] = [("ear", BIND[ear] + (0.002 * s, -0.010, 0.001), BONE_END[ear],
                                 0.027, 0.0025, s)]
        f = f"front_{side}"
        parts[f] = [("capsule", _p(f + "_upper"), _p(f + "_lower"), 0.027, 0.019),
                    ("capsule", _p(f + "_lower"), _p(f + "_wrist"), 0.017, 0.0125),
                    ("capsule", _p(f + "_wrist"), _p(f + "_paw"), 0.0125, 0.013),
                    ("paw", _p(f + "_paw") + (0, -0.001, 0.006), (0.0185, 0.0145, 0.024))]
        b = f"back_{side}"
        haunch = 0.6 * _p(b + "_upper") + 0.4 * _p(b + "_lower") + (0.004 * s, 0, -0.006)
        parts[b] = [("capsule", _p(b + "_upper"), _p(b + "_lower"), 0.036, 0.022),
                    ("ellipsoid", haunch, (0.032, 0.046, 0.040)),
                    ("capsule", _p(b + "_lower"), _p(b + "_ankle"), 0.0175, 0.0115),
                    ("capsule", _p(b + "_ankle"), _p(b + "_paw"), 0.0115, 0.0125),
                    ("paw", _p(b + "_paw") + (0, -0.001, 0.005), (0.019, 0.0145, 0.025))]
    tail = [NAMES.index(f"tail_{i:02d}") for i in range(1, 8)]
    radii = np.linspace(0.020, 0.0125, len(tail) + 1)
    parts["tail"] = [("capsule", BIND[j], BONE_END[j], radii[i], radii[i + 1])
                     for i, j in enumerate(tail)]
    return parts


# Smooth-minimum blend radius inside each part and where a part joins the torso.
BLEND_INSIDE = {"torso": 0.030, "head": 0.012, "ear": 0.008, "front": 0.010, "back": 0.012,
                "tail": 0.002}
BLEND_JOIN = {"head": 0.024, "ear": 0.010, "front": 0.022, "back": 0.022, "tail": 0.016}


def dot(a, b):
    """Dot products over the last axis, by elementwise products rather than BLAS, whose
    kernels (and so the last bits of the result) differ between CPUs: the mesh must
    come out the same everywhere."""
    return np.sum(np.asarray(a) * np.asarray(b), axis=-1)


def smooth_min(a, b, k):
    """Polynomial smooth minimum (Quilez): min(a, b) rounded over a band of width k."""
    h = np.maximum(k - np.abs(a - b), 0.0) / k
    return np.minimum(a, b) - h * h * k * 0.25


def capsule_sdf(points, a, b, ra, rb):
    """(N,) distance to a capsule from a to b whose radius goes linearly ra -> rb."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    axis = b - a
    t = np.clip(dot(points - a, axis) / dot(axis, axis), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * axis), axis=1) - (ra + t * (rb - ra))


def ellipsoid_sdf(points, centre, radii):
    """(N,) approximate distance to an axis-aligned ellipsoid (Quilez's k0(k0-1)/k1
    form: exact on the surface, smooth, and good enough for meshing)."""
    q = (points - np.asarray(centre, float)) / np.asarray(radii, float)
    k0 = np.linalg.norm(q, axis=1)
    k1 = np.linalg.norm(q / np.asarray(radii, float), axis=1)
    return k0 * (k0 - 1.0) / np.maximum(k1, 1e-12)


def ear_sdf(points, base, tip, rb, rt, side):
    """A pointed ear: a tapered capsule squashed thin along the way it faces (forward
    and a little outward)."""
    base, tip = np.asarray(base, float), np.asarray(tip, float)
    axis = (tip - base) / np.linalg.norm(tip - base)
    facing = np.array([0.35 * side, 0.0, 1.0])
    facing -= dot(facing, axis) * axis
    facing /= np.linalg.norm(facing)
    relative = points - base
    squashed = relative + (EAR_SQUASH - 1) * dot(relative, facing)[:, None] * facing
    return capsule_sdf(base + squashed, base, tip, rb, rt) / EAR_SQUASH


EAR_SQUASH = 2.0  # ears are this many times thinner front to back than side to side


def paw_sdf(points, centre, radii):
    """An ellipsoid with a flat sole: cut by y >= 0 with a slightly rounded edge."""
    d = ellipsoid_sdf(points, centre, radii)
    return -smooth_min(-d, points[:, 1], 0.004)


PRIMITIVE_SDF = {"capsule": capsule_sdf, "ellipsoid": ellipsoid_sdf, "ear": ear_sdf,
                 "paw": paw_sdf}


def part_sdfs(points: np.ndarray, primitives: dict) -> np.ndarray:
    """(P, N) signed distance of each part (PARTS order) at points (N, 3)."""
    result = np.empty((len(PARTS), len(points)))
    for i, part in enumerate(PARTS):
        k = BLEND_INSIDE[part.split("_")[0]]
        d = None
        for kind, *args in primitives[part]:
            value = PRIMITIVE_SDF[kind](points, *args)
            d = value if d is None else smooth_min(d, value, k)
        result[i] = d
    return result


def cat_sdf(per_part: np.ndarray) -> np.ndarray:
    """(N,) the whole cat: each limb blended into the torso."""
    d = per_part[0]
    for i, part in enumerate(PARTS[1:], start=1):
        d = smooth_min(d, per_part[i], BLEND_JOIN[part.split("_")[0]])
    return d


# ---------------------------------------------------------------- mesh


def sample_grid(primitives, step: float):
    """The cat's SDF on a regular grid -> (volume (X, Y, Z), origin (3,))."""
    # x = 0 is a grid plane, so the grid, and the mesh, are symmetric left to right.
    half_width = step * np.ceil(0.09 / step)
    lo = np.array([-half_width, -0.02, -0.56])
    hi = np.array([half_width, 0.41, 0.29])
    axes = [lo[i] + step * np.arange(int(round((hi[i] - lo[i]) / step)) + 1) for i in range(3)]
    volume = np.empty([len(a) for a in axes])
    yz = np.stack(np.meshgrid(axes[1], axes[2], indexing="ij"), -1).reshape(-1, 2)
    for ix, x in enumerate(axes[0]):  # one slab at a time keeps memory small
        points = np.column_stack([np.full(len(yz), x), yz])
        volume[ix] = cat_sdf(part_sdfs(points, primitives)).reshape(volume.shape[1:])
    return volume, lo


def edges_of(faces: np.ndarray) -> np.ndarray:
    """(E, 2) unique undirected edges."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def relax(vertices, faces, iterations: int, amount: float = 0.5):
    """Tangential relaxation: move each vertex toward its neighbours' mean within its
    tangent plane. Evens out marching-cubes slivers without changing the shape."""
    edges = edges_of(faces)
    degree = np.bincount(edges.ravel(), minlength=len(vertices))[:, None]
    v = vertices.copy()
    for _ in range(iterations):
        total = np.zeros_like(v)
        np.add.at(total, edges[:, 0], v[edges[:, 1]])
        np.add.at(total, edges[:, 1], v[edges[:, 0]])
        delta = total / degree - v
        n = vertex_normals(v, faces)
        v += amount * (delta - np.sum(delta * n, axis=1, keepdims=True) * n)
    return v


def project_to_surface(vertices, primitives, iterations: int = 3, eps: float = 1e-5):
    """Newton steps v <- v - f(v) grad f / |grad f|^2 onto the SDF's zero set, the
    gradient by central differences."""
    v = vertices.copy()
    for _ in range(iterations):
        f = cat_sdf(part_sdfs(v, primitives))
        grad = np.empty_like(v)
        for axis in range(3):
            delta = np.zeros(3)
            delta[axis] = eps
            grad[:, axis] = (cat_sdf(part_sdfs(v + delta, primitives))
                             - cat_sdf(part_sdfs(v - delta, primitives))) / (2 * eps)
        v -= (f / np.maximum(np.sum(grad * grad, 1), 1e-12))[:, None] * grad
    return v


def build_mesh(primitives, step: float = GRID_STEP, rounds: int = 6):
    """Marching cubes on a coarse grid -> one watertight component -> rounds of
    tangential relaxation (even triangles) and projection back onto the implicit
    surface (exact, smooth shape; sharp ear tips). Returns vertices (V, 3) and
    faces (T, 3) wound outward."""
    import trimesh
    from skimage.measure import marching_cubes

    volume, origin = sample_grid(primitives, step)
    # Meshing a slightly swollen surface keeps the thin ear tips attached at this
    # resolution; the projection below shrinks it back onto the true surface.
    verts, faces, _, _ = marching_cubes(volume, 0.45 * step, spacing=(step,) * 3)
    mesh = trimesh.Trimesh(verts + origin, faces, process=True)
    _check(mesh, "marching cubes")
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32)
    for _ in range(rounds):
        vertices = project_to_surface(relax(vertices, faces, 4), primitives)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if mesh.volume < 0:
        mesh.invert()
    _check(mesh, "relaxation")
    return np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32)


def _check(mesh, step: str) -> None:
    parts = mesh.body_count
    if not mesh.is_watertight or parts != 1:
        raise RuntimeError(f"after {step}: watertight={mesh.is_watertight}, {parts} components")


# ---------------------------------------------------------------- weights
#
# Bone heat (Baran and Popovic 2007) on a skeleton that only ever holds one limb:
# w = m_torso * w_torso + sum over limbs L of m_L * w_L, where
#   w_torso: bone heat from the torso's bones alone;
#   w_L: bone heat from the torso's bones and limb L's;
#   m_L: how much a vertex belongs to limb L's side of the body, a smooth field that
#        is 1 near the limb and falls to 0 before another limb's side begins (between
#        the front legs, along the flank, between hind legs and tail), so at most one
#        limb is ever non-zero at a vertex; m_torso = 1 - sum m_L.
# The hand-overs lie far from every limb's bones, where w_L and w_torso agree, so the
# blend is smooth; no vertex mixes two limbs, by construction.

MEMBERSHIP_LOW, MEMBERSHIP_HIGH = 0.05, 0.4  # lead over the rival limb -> membership 0 .. 1
MIN_WEIGHT = 0.01  # smaller influences are dropped

# Extra heat sources for the torso, so that skin far from the spine but near a limb
# follows the body rather than the limb: along the chest and belly (next to the legs),
# into the rump (round the root of the tail), between the thighs, and up to the crown
# and temples (round the ears).
# (joint, start, end).
TORSO_EXTRA_BONES = [("spine_03", (0, 0.140, 0.035), (0, 0.138, 0.100)),
                     ("spine_02", (0, 0.152, -0.050), (0, 0.146, 0.035)),
                     ("spine_01", (0, 0.165, -0.125), (0, 0.156, -0.050)),
                     ("pelvis", (0, 0.205, -0.150), (0, 0.200, -0.205)),
                     ("pelvis", (0, 0.172, -0.200), (0, 0.165, -0.125)),
                     ("head", (0, 0.282, 0.183), (0, 0.330, 0.183)),
                     ("head", (0, 0.282, 0.183), (0.034, 0.305, 0.205)),
                     ("head", (0, 0.282, 0.183), (-0.034, 0.305, 0.205))]


def smoothstep(x):
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def segment_distances(points, starts, ends) -> np.ndarray:
    """(N, B) distance from each point to each segment starts[b] -> ends[b]."""
    axis = ends - starts
    rel = points[:, None, :] - starts[None]
    t = np.clip(np.sum(rel * axis, -1) / np.sum(axis * axis, -1), 0.0, 1.0)
    return np.linalg.norm(rel - t[..., None] * axis, axis=-1)


def cotangent_laplacian(vertices, faces):
    """(stiffness C (V, V) positive semi-definite, lumped mass (V,)) of the surface.
    Negative cotangents (obtuse angles) are clipped to keep heat solutions positive."""
    from scipy.sparse import coo_matrix

    V = len(vertices)
    rows, cols, vals = [], [], []
    p = vertices[faces]
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        u, w = p[:, i] - p[:, k], p[:, j] - p[:, k]
        cot = np.sum(u * w, 1) / np.linalg.norm(np.cross(u, w), axis=1)
        half = 0.5 * np.clip(cot, 0.0, 1e3)
        rows += [faces[:, i], faces[:, j], faces[:, i], faces[:, j]]
        cols += [faces[:, j], faces[:, i], faces[:, i], faces[:, j]]
        vals += [-half, -half, half, half]
    C = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                   shape=(V, V)).tocsc()
    area = 0.5 * np.linalg.norm(np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]), axis=1)
    mass = np.bincount(faces.ravel(), np.repeat(area / 3.0, 3), minlength=V)
    return C, mass


def bone_heat(vertices, C, mass, bones) -> np.ndarray:
    """(V, J) bone heat (Baran and Popovic 2007) from ``bones``, a list of (joint,
    start, end): solves (C + M H) w = M H p for all joints at once, where p_j = 1 at
    vertices whose nearest bone is joint j's and H = 1 / d^2 to that bone. Rows sum
    to 1 over the joints of ``bones``."""
    from scipy.sparse import diags
    from scipy.sparse.linalg import splu

    joint = np.array([j for j, _, _ in bones])
    distance = segment_distances(vertices, np.array([a for _, a, _ in bones]),
                                 np.array([b for _, _, b in bones]))
    nearest = np.argmin(distance, axis=1)
    rows = np.arange(len(vertices))
    heat = mass / np.maximum(distance[rows, nearest], 1e-3) ** 2
    target = np.zeros((len(vertices), J))
    target[rows, joint[nearest]] = heat
    return np.clip(splu((C + diags(heat)).tocsc()).solve(target), 0.0, None)


def limb_membership(vertices, faces, primitives) -> np.ndarray:
    """(V, L) membership of each vertex in each limb's side (LIMBS order), in [0, 1].
    From the distances along the surface to each limb (where its SDF is the smallest of
    all parts'), a limb's lead over the nearest other limb, (d_rival - d) / (d_rival + d),
    is 1 on the limb and 0 half way to the rival; the membership rises from 0 to 1 as
    the lead goes from MEMBERSHIP_LOW to MEMBERSHIP_HIGH. Where one limb's lead is
    positive every other's is negative, so at most one membership is non-zero."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    per_part = part_sdfs(vertices, primitives)
    inside = per_part[LIMB_ROWS] == per_part.min(axis=0)  # the vertex is on the limb
    edges = edges_of(faces)
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    graph = coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(len(vertices),) * 2).tocsr()
    distance = np.stack([dijkstra(graph, directed=False, indices=np.flatnonzero(limb),
                                  min_only=True) for limb in inside], axis=1)
    nearest2 = np.sort(distance, axis=1)[:, :2]
    rival = np.where(distance == nearest2[:, :1], nearest2[:, 1:], nearest2[:, :1])
    lead = (rival - distance) / np.maximum(rival + distance, 1e-12)
    return smoothstep((lead - MEMBERSHIP_LOW) / (MEMBERSHIP_HIGH - MEMBERSHIP_LOW))


def skin_weights(vertices, faces, primitives, bind, bone_end, influences: int = 4):
    """Indices (V, K) int32 and weights (V, K), strongest first, rows summing to 1,
    unused slots on joint 0 with weight 0 (as glTF asks). See the section comment."""
    C, mass = cotangent_laplacian(vertices, faces)
    lift = bind[0] - BIND[0]
    torso = [(j, bind[j], bone_end[j]) for j in part_joints("torso")]
    torso += [(NAMES.index(n), np.add(a, lift), np.add(b, lift)) for n, a, b in TORSO_EXTRA_BONES]
    membership = limb_membership(vertices - lift, faces, primitives)
    w = (1.0 - membership.sum(axis=1, keepdims=True)) * bone_heat(vertices, C, mass, torso)
    for i, limb in enumerate(LIMBS):
        bones = torso + [(j, bind[j], bone_end[j]) for j in part_joints(limb)]
        w += membership[:, i:i + 1] * bone_heat(vertices, C, mass, bones)
    return keep_strongest(w, influences)


def keep_strongest(w: np.ndarray, influences: int):
    """(V, J) weights -> the ``influences`` strongest per vertex, renormalized.
    Keeping the K largest as they are would jump where the (K+1)-th overtakes the K-th;
    subtracting the (K+1)-th (and MIN_WEIGHT) from the kept ones is continuous, since
    both are equal at the swap. Rounded to 6 decimals, the first absorbing the rest."""
    w = w / w.sum(axis=1, keepdims=True)
    order = np.argsort(-w, axis=1, kind="stable")
    ranked = np.take_along_axis(w, order, axis=1)
    order = order[:, :influences]
    kept = np.clip(ranked[:, :influences] - ranked[:, influences:influences + 1] - MIN_WEIGHT,
                   0.0, None)
    kept = np.round(kept / kept.sum(axis=1, keepdims=True), 6)
    kept[:, 0] += 1.0 - kept.sum(axis=1)
    order = np.where(kept > 0, order, 0)
    return order.astype(np.int32), kept


# ---------------------------------------------------------------- animation helpers


def axis_angle(axis, angle) -> np.ndarray:
    """(..., 4) rotations about a fixed axis by angles (...)."""
    angle = np.asarray(angle, float)
    return quat.from_axis_angle(np.broadcast_to(np.asarray(axis, float), angle.shape + (3,)),
                                angle)


X, Y, Z = np.eye(3)


def yaw_pitch_roll(yaw, pitch, roll=0.0) -> np.ndarray:
    """Heading about Y, then pitch about X (positive: nose down / tail up), then roll
    about Z."""
    yaw, pitch, roll = np.broadcast_arrays(*(np.asarray(a, float) for a in (yaw, pitch, roll)))
    return quat.multiply(axis_angle(Y, yaw), quat.multiply(axis_angle(X, pitch),
                                                          axis_angle(Z, roll)))


def frame_from(direction, normal) -> np.ndarray:
    """(..., 3, 3) orthonormal frame with columns (direction, normal, direction x normal),
    the normal made perpendicular to the direction."""
    d = direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    n = normal - np.sum(normal * d, -1, keepdims=True) * d
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return np.stack([d, n, np.cross(d, n)], axis=-1)


def aim(rest_direction, direction, normal) -> np.ndarray:
    """(..., 4) the rotation that turns a bone from rest_direction (3,) to direction
    (..., 3), keeping the leg's plane: the rest plane normal X goes to ``normal``."""
    rest = frame_from(np.asarray(rest_direction, float), X)
    posed = frame_from(direction, normal)
    return quat.from_matrix(posed @ rest.T)


def two_bone_ik(root, target, l1, l2, pole):
    """Middle-joint positions (..., 3) of a chain root -> middle -> end of lengths
    l1, l2 reaching for target (..., 3), bending toward pole (3,). An out-of-reach
    target is approached along the same line."""
    offset = target - root
    dist = np.linalg.norm(offset, axis=-1, keepdims=True)
    dist_c = np.clip(dist, abs(l1 - l2) + 1e-6, (l1 + l2) * 0.9995)
    along = offset / dist
    side = pole - np.sum(pole * along, -1, keepdims=True) * along
    side /= np.linalg.norm(side, axis=-1, keepdims=True)
    cos_a = (l1**2 + dist_c**2 - l2**2) / (2 * l1 * dist_c)
    return root + l1 * (cos_a * along + np.sqrt(1 - cos_a**2) * side)


def to_local(rotations_global: np.ndarray) -> np.ndarray:
    """(F, J, 4) global rotations -> local, q_L[j] = q_G[parent]^-1 q_G[j]."""
    parent_q = np.where((PARENTS >= 0)[None, :, None],
                        rotations_global[:, np.maximum(PARENTS, 0)], quat.identity(1))
    return quat.multiply(quat.conjugate(parent_q), rotations_global)


def make_clip(name: str, skel: Skeleton, root_translation, rotations_local) -> Clip:
    """A clip of per-frame keys at FPS; the last key repeats the first so it loops.
    root_translation (F, 3) for the pelvis; rotations_local (F, J, 4)."""
    translations = np.repeat(skel.rest_translations[None], len(rotations_local), 0)
    translations[:, 0] = root_translation
    rotations = quat.normalize(rotations_local)
    rotations = np.where(rotations[..., 3:] < 0, -rotations, rotations)  # one hemisphere
    translations = np.round(np.concatenate([translations, translations[:1]]), 8)
    rotations = np.round(np.concatenate([rotations, rotations[:1]]), 9)
    frames = len(rotations)
    return Clip(name, np.arange(frames) / FPS, translations, rotations, None, float(FPS),
                np.full((J, 3), LINEAR, np.uint8))


def tail_wave(t, period, amplitude, lag, lift):
    """(F, 7, 4) local rotations of the tail chain: a sideways wave travelling to the
    tip (one sway per ``period``) over a fixed upward curl ``lift`` (7,)."""
    k = np.arange(7)
    yaw = amplitude[None] * np.sin(2 * np.pi * t[:, None] / period - lag * k[None])
    return yaw_pitch_roll(yaw, np.broadcast_to(lift, yaw.shape))


# ---------------------------------------------------------------- walk


LEG_PHASE = {"back_left": 0.0, "front_right": 0.1, "back_right": 0.5, "front_left": 0.6}
DUTY = 0.62  # fraction of a stride a paw is on the ground
STRIDE = 0.17  # body travel per stride; the walk is in place, the ground slides back
STEP_HEIGHT = {"front": 0.030, "back": 0.026}


def paw_path(phase, duty, excursion, height):
    """Paw offset (..., 3) from its neutral spot over a stride, phase in [0, 1): on the
    ground it slides back at constant speed, in the air it swings forward on an arch.
    Also returns the swing progress (0 on the ground)."""
    stance = phase < duty
    u = np.where(stance, 0.0, (phase - duty) / (1 - duty))
    z = np.where(stance, excursion * (0.5 - phase / duty), excursion * (np.cos(np.pi * u) * -0.5))
    y = height * np.sin(np.pi * u) ** 1.5
    return np.stack([np.zeros_like(z), y, z], -1), np.where(stance, 0.0, np.sin(np.pi * u))


def leg_rotations(leg, upper_pos, phase, bind):
    """Global rotations (F, 4, 4) of one leg's four joints placing its paw on paw_path.
    upper_pos (F, 3) the leg's top joint; the foot segment tilts with the stride and
    the paw curls in the air."""
    names = [f"{leg}_{n}" for n in (("upper", "lower", "wrist", "paw") if leg.startswith("front")
                                    else ("upper", "lower", "ankle", "paw"))]
    idx = [NAMES.index(n) for n in names]
    p = bind[idx]
    ends = np.vstack([p[1:], BONE_END[idx[3]]])
    rest_dirs = ends - p
    lengths = np.linalg.norm(rest_dirs, axis=1)
    front = leg.startswith("front")
    offset, swing = paw_path(phase, DUTY, STRIDE * DUTY, STEP_HEIGHT[leg.split("_")[0]])
    paw = p[3] + offset
    # The foot tilts back as the paw trails behind and flexes while it swings.
    slide = offset[:, 2] / (STRIDE * DUTY)
    tilt = (0.55 if front else 0.35) * slide - (0.5 if front else 0.25) * swing
    foot_dir = quat.rotate(axis_angle(X, tilt), np.broadcast_to(p[2] - p[3], paw.shape))
    wrist = paw + foot_dir
    pole = np.array([0.0, 0.0, -1.0 if front else 1.0])
    middle = two_bone_ik(upper_pos, wrist, lengths[0], lengths[1], pole)
    # The leg swings in its sagittal plane: its bones keep X as their plane normal.
    normal = np.broadcast_to(X, paw.shape)
    curl = axis_angle(X, (0.8 if front else 0.7) * swing)
    toe_dir = quat.rotate(curl, np.broadcast_to(rest_dirs[3], paw.shape))
    dirs = [middle - upper_pos, wrist - middle, paw - wrist, toe_dir]
    return idx, np.stack([aim(rest_dirs[i], dirs[i], normal) for i in range(4)], axis=1)


def walk_clip(skel: Skeleton, bind: np.ndarray, duration: float = 2.0, strides: int = 2) -> Clip:
    frames = int(round(duration * FPS))
    t = np.arange(frames) / FPS
    stride_phase = (t * strides / duration) % 1.0
    w = 2 * np.pi * stride_phase
    local = quat.identity((frames, J))
    # Body: a bob twice a stride, the hips roll and swing with the hind legs, the
    # shoulders swing against them; neck and head hold the gaze steady.
    bob = 0.004 * np.cos(2 * w) - 0.004
    root = np.repeat(bind[:1], frames, 0) + np.outer(bob, Y)
    g = {}
    g["pelvis"] = yaw_pitch_roll(0.07 * np.sin(w), 0.02 * np.cos(2 * w), 0.035 * np.sin(w))
    g["spine_01"] = yaw_pitch_roll(0.03 * np.sin(w), 0.015 * np.cos(2 * w), 0.02 * np.sin(w))
    g["spine_02"] = yaw_pitch_roll(-0.02 * np.sin(w), 0.0 * w, 0.0 * w)
    g["spine_03"] = yaw_pitch_roll(-0.07 * np.sin(w), -0.015 * np.cos(2 * w), -0.03 * np.sin(w))
    g["neck"] = yaw_pitch_roll(-0.03 * np.sin(w), 0.12 + 0.02 * np.cos(2 * w), 0.0 * w)
    g["head"] = yaw_pitch_roll(0.04 * np.sin(w - 0.5), -0.08 - 0.03 * np.cos(2 * w + 0.6), 0.0 * w)
    global_q = quat.identity((frames, J))
    for name, q in g.items():
        global_q[:, NAMES.index(name)] = q
    local[:] = to_local(global_q)
    # Tail: carried up in a gentle curve, swaying once per clip.
    tail = [NAMES.index(f"tail_{i:02d}") for i in range(1, 8)]
    lift = np.array([0.45, 0.25, 0.12, 0.0, -0.1, -0.18, -0.2])
    local[:, tail] = tail_wave(t, duration, np.linspace(0.06, 0.16, 7), 0.55, lift)
    for side in SIDES:
        local[:, NAMES.index(f"ear_{side}")] = yaw_pitch_roll(0.0 * w, -0.05 + 0.03 * np.cos(2 * w))
    phases = {leg: (stride_phase + offset) % 1.0 for leg, offset in LEG_PHASE.items()}
    return make_clip("walk", skel, root, with_legs(skel, bind, root, local, phases))


def with_legs(skel: Skeleton, bind, root, local, phases) -> np.ndarray:
    """Local rotations (F, J, 4) with every leg posed by IK for the body's pose
    (root (F, 3), local (F, J, 4)), each leg at its stride phase phases[leg] (F,)."""
    translations = np.repeat(skel.rest_translations[None], len(root), 0)
    translations[:, 0] = root
    global_t, global_q = global_pose(skel, translations, local)
    for leg, phase in phases.items():
        top = global_t[:, NAMES.index(f"{leg}_upper")]
        joints, rotations = leg_rotations(leg, top, phase, bind)
        global_q[:, joints] = rotations
    return to_local(global_q)


# ---------------------------------------------------------------- idle


def idle_clip(skel: Skeleton, bind: np.ndarray, duration: float = 4.0) -> Clip:
    frames = int(round(duration * FPS))
    t = np.arange(frames) / FPS
    w = 2 * np.pi * t / duration
    local = quat.identity((frames, J))
    # A slow shift of weight from side to side; leg IK keeps the paws planted.
    root = np.repeat(bind[:1], frames, 0) + np.outer(0.004 * np.sin(w), X)
    # Breathing: the back rises and falls; the shoulders turn back so the legs stay put.
    breath = 0.012 * np.sin(2 * w)
    local[:, NAMES.index("spine_02")] = yaw_pitch_roll(0.0 * w, breath)
    local[:, NAMES.index("spine_03")] = yaw_pitch_roll(0.0 * w, -breath)
    # Head turn: look left, hold, look right, hold; the turn is shared by neck and head
    # and the head tilts a little into it, as cats do.
    look = np.tanh(2.2 * np.sin(w)) / np.tanh(2.2)
    local[:, NAMES.index("neck")] = yaw_pitch_roll(0.22 * look, 0.05 + 0.02 * np.sin(2 * w))
    local[:, NAMES.index("head")] = yaw_pitch_roll(0.38 * look, -0.06 + 0.04 * np.cos(w),
                                                   -0.12 * look)
    # Ear twitches: a quick flick back of one ear, then of the other.
    for side, at in (("left", 1.2), ("right", 3.1)):
        flick = np.exp(-(((t - at) / 0.09) ** 2))
        local[:, NAMES.index(f"ear_{side}")] = yaw_pitch_roll(SIDES[side] * 0.5 * flick,
                                                              -0.35 * flick)
    # Tail: resting low and swishing twice per clip, wider toward the tip.
    tail = [NAMES.index(f"tail_{i:02d}") for i in range(1, 8)]
    lift = np.array([-0.15, -0.1, 0.0, 0.08, 0.12, 0.15, 0.15])
    local[:, tail] = tail_wave(t, duration / 2, np.linspace(0.08, 0.3, 7), 0.7, lift)
    planted = {leg: np.full(frames, DUTY / 2) for leg in LEG_PHASE}  # mid-stance: at rest
    return make_clip("idle", skel, root, with_legs(skel, bind, root, local, planted))


# ---------------------------------------------------------------- assembly


def build_cat() -> Rig:
    primitives = part_primitives()
    vertices, faces = build_mesh(primitives)
    # Stand on y = 0 exactly; the skeleton moves with the mesh.
    lift = -vertices[:, 1].min()
    vertices[:, 1] += lift
    bind = BIND + lift * Y
    vertices = np.round(vertices, DECIMALS)
    indices, weights = skin_weights(vertices, faces, primitives, bind, BONE_END + lift * Y)
    normals = np.round(vertex_normals(vertices, faces), DECIMALS)
    mesh = Mesh(vertices, faces, normals)
    skel = skeleton(bind)
    inverse_bind = np.repeat(np.eye(4)[None], J, 0)
    inverse_bind[:, :3, 3] = -bind
    skin = Skin(indices, weights, np.arange(J, dtype=np.int32), inverse_bind)
    clips = [walk_clip(skel, bind), idle_clip(skel, bind)]
    # Written as built (keys rounded to 9 digits); readers renormalize them on load.
    return Rig(skel, clips, mesh, skin, name="cat", checked=True)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    folder = Path(argv[0]) if argv else ROOT / "assets" / "cat"
    start = time.perf_counter()
    rig = build_cat()
    save_rig(rig, folder, "cat")
    print(f"cat: {rig.mesh.vertex_count} vertices, {len(rig.mesh.faces)} triangles, "
          f"{rig.skeleton.joint_count} joints, clips "
          + ", ".join(f"{c.name} {c.duration:g} s" for c in rig.animations)
          + f"; written to {folder} in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
