"""Generate skincli's bundled mannequin: a neutral 1.75 m humanoid bound in a T-pose,
with the retargeter's canonical joint names, smooth skinning weights and an idle clip.

    python tools/make_mannequin.py [FOLDER]          (default: assets/mannequin)

It is made the way tools/make_cat.py makes the cat, and reuses its building blocks
(signed-distance primitives, smooth minimum, tangential relaxation, the cotangent
Laplacian, keeping the four strongest weights):

1. Skeleton: 22 named joints in the T-pose, Y up, facing +Z, the character's left at
   +X. Every rest rotation is the identity, so each bone's local axes are the world
   axes in the T-pose.
2. Mesh: body parts built from tapered capsules and ellipsoids placed along the bones,
   smooth-unioned; marching cubes meshes the zero set, then rounds of tangential
   relaxation and Newton projection back onto the implicit surface make it even and
   exact. Feet are cut flat on y = 0.
3. Weights: bone heat (Baran and Popovic 2007) solved once for the torso and once for
   the torso with each limb (arms, legs), blended by per-limb memberships that vanish
   before another limb's side begins, so no vertex follows two legs or an arm and a leg.
   Extra heat sources (ribs out to the torso's sides, the crotch, jaw and heel) and
   vertices shared between nearly equidistant bones keep the hand-overs smooth.
4. Clips: ``idle`` (4 s at 30 fps, looping: breathing, a weight shift with the feet
   held in place by two-bone IK, a head turn, arms relaxed at the sides) and ``tpose``
   (one key, the bind pose, as a reference for retargeting).

Nothing is random, so the output is the same bit for bit on every run. Needs the
``generate`` extra (scikit-image, scipy) besides skincli's own dependencies.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tools"))

from make_cat import (X, Y, Z, aim, axis_angle, capsule_sdf, cotangent_laplacian, dot,  # noqa: E402
                      edges_of, ellipsoid_sdf, keep_strongest, relax, segment_distances,
                      smooth_min, smoothstep, two_bone_ik, yaw_pitch_roll)
from skincli import quat  # noqa: E402
from skincli.formats.native import save_rig  # noqa: E402
from skincli.model import LINEAR, Clip, Mesh, Skeleton, Skin, vertex_normals  # noqa: E402
from skincli.pose import global_pose  # noqa: E402
from skincli.rig import Rig  # noqa: E402

FPS = 30
HEIGHT = 1.75  # metres, soles to the top of the head
GRID_STEP = 0.0145  # marching-cubes voxel size: sets the triangle count (about 25k)
DECIMALS = 6  # positions and normals are rounded so the files stay small and stable

# ---------------------------------------------------------------- skeleton

# name, parent, bind position (x the character's left, y up, z forward) of the left
# side; right-side joints mirror x. A 7.5-head figure: chin at 1.52, shoulder joints
# at 0.80 H, hip joints at 0.52 H, knees at 0.28 H.
SIDES = {"l": 1.0, "r": -1.0}
SPINE = [("hips", None, (0, 0.960, 0.000)),
         ("spine_01", "hips", (0, 1.065, -0.008)),
         ("spine_02", "spine_01", (0, 1.180, -0.012)),
         ("spine_03", "spine_02", (0, 1.300, -0.012)),
         ("neck", "spine_03", (0, 1.455, -0.022)),
         ("head", "neck", (0, 1.575, -0.008))]
ARM = [("shoulder", "spine_03", (0.035, 1.410, -0.010)),   # clavicle, from the sternum
       ("upper_arm", "shoulder", (0.175, 1.405, -0.022)),  # shoulder joint
       ("forearm", "upper_arm", (0.455, 1.405, -0.026)),   # elbow
       ("hand", "forearm", (0.700, 1.405, -0.022))]        # wrist
LEG = [("thigh", "hips", (0.090, 0.905, 0.000)),           # hip joint
       ("shin", "thigh", (0.100, 0.490, 0.002)),           # knee
       ("foot", "shin", (0.108, 0.085, -0.012)),           # ankle
       ("toes", "foot", (0.112, 0.030, 0.108))]            # ball of the foot
# Where the leaves' bones end (their child would be): crown, finger tips, toe tips.
LEAF_TIPS = {"head": (0, 1.715, 0.0), "hand": (0.865, 1.398, -0.022),
             "toes": (0.113, 0.025, 0.165)}


def mirrored(x, y, z, s):
    return (x * s, y, z)


def _joint_table():
    """Depth first, as skincli orders a skeleton on loading (the clip and weight files
    index joints in that order): spine and head, both arms, both legs."""
    rows = list(SPINE)
    for chain in (ARM, LEG):
        for suffix, s in SIDES.items():
            for name, parent, position in chain:
                parent = parent if parent in ("spine_03", "hips") else f"{parent}_{suffix}"
                rows.append((f"{name}_{suffix}", parent, mirrored(*position, s)))
    return rows


JOINTS = _joint_table()
NAMES = [name for name, _, _ in JOINTS]
PARENTS = np.array([-1 if p is None else NAMES.index(p) for _, p, _ in JOINTS], np.int32)
BIND = np.array([pos for _, _, pos in JOINTS], dtype=np.float64)
J = len(NAMES)


def _bone_ends() -> np.ndarray:
    """(J, 3) the far end of each joint's bone: its main child, or a tip for leaves."""
    main_child = {"hips": "spine_01", "spine_03": "neck"}
    tips = {"head": LEAF_TIPS["head"]}
    for suffix, s in SIDES.items():
        tips[f"hand_{suffix}"] = mirrored(*LEAF_TIPS["hand"], s)
        tips[f"toes_{suffix}"] = mirrored(*LEAF_TIPS["toes"], s)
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


def joint(name: str) -> int:
    return NAMES.index(name)


# ---------------------------------------------------------------- body parts


@dataclass(frozen=True)
class Part:
    """One body part: primitives smooth-unioned over ``blend`` among themselves, then
    joined to the body over ``join``. ``limb`` names the weighting region (None: the
    torso); ``sole`` cuts the part flat at y = 0 with a rounded edge."""

    name: str
    limb: str | None
    blend: float
    join: float
    primitives: tuple
    sole: bool = False


def torso_parts() -> list[Part]:
    torso = (("ellipsoid", (0, 0.935, -0.012), (0.145, 0.115, 0.105)),     # pelvis
             ("ellipsoid", (0.062, 0.905, -0.045), (0.075, 0.085, 0.070)),  # buttocks
             ("ellipsoid", (-0.062, 0.905, -0.045), (0.075, 0.085, 0.070)),
             ("ellipsoid", (0, 1.085, 0.002), (0.138, 0.140, 0.094)),       # abdomen
             ("ellipsoid", (0, 1.270, -0.008), (0.150, 0.165, 0.105)),      # ribcage
             ("ellipsoid", (0, 1.335, 0.012), (0.165, 0.095, 0.098)),       # chest
             ("capsule", (-0.150, 1.388, -0.030), (0.150, 1.388, -0.030), 0.053, 0.053),
             ("capsule", (0, 1.380, -0.022), (0, 1.600, -0.008), 0.050, 0.045))  # neck
    head = (("ellipsoid", (0, 1.662, 0.000), (0.080, 0.088, 0.100)),        # cranium
            ("ellipsoid", (0, 1.605, 0.018), (0.062, 0.075, 0.078)),        # face and jaw
            ("ellipsoid", (0, 1.548, 0.045), (0.034, 0.026, 0.034)))        # chin
    return [Part("torso", None, 0.070, 0.0, torso), Part("head", None, 0.040, 0.035, head)]


def limb_parts(suffix: str, s: float) -> list[Part]:
    def m(x, y, z):
        return (x * s, y, z)

    def p(name):
        return BIND[joint(f"{name}_{suffix}")]

    arm = (("ellipsoid", m(0.155, 1.405, -0.022), (0.070, 0.063, 0.065)),   # deltoid
           ("tube", (p("upper_arm"), p("forearm"), p("hand")), (0.050, 0.039, 0.027)),
           ("ellipsoid", m(0.310, 1.402, -0.020), (0.125, 0.050, 0.052)),   # biceps
           ("ellipsoid", m(0.525, 1.405, -0.024), (0.085, 0.045, 0.047)))   # forearm
    # A mitten, palm down: the thumb is on the forward (+z) side.
    hand = (("ellipsoid", m(0.765, 1.400, -0.022), (0.070, 0.023, 0.045)),  # palm
            ("ellipsoid", m(0.830, 1.396, -0.022), (0.050, 0.019, 0.042)),  # fingers
            ("capsule", m(0.720, 1.393, 0.010), m(0.765, 1.389, 0.040), 0.016, 0.013))
    leg = (("tube", (p("thigh"), p("shin"), p("foot")), (0.080, 0.053, 0.030)),
           ("ellipsoid", m(0.099, 0.700, 0.010), (0.069, 0.190, 0.078)),    # thigh muscles
           ("ellipsoid", m(0.100, 0.370, -0.022), (0.053, 0.115, 0.058)))   # calf
    # Ellipsoids reaching below the ground, cut flat there: a flat sole, a round heel
    # standing out behind the ankle and a toe box, creased a little at the ball.
    foot = (("ellipsoid", m(0.108, 0.032, -0.055), (0.035, 0.044, 0.040)),  # heel
            ("capsule", m(0.108, 0.030, -0.030), m(0.111, 0.024, 0.070), 0.043, 0.038),
            ("ellipsoid", m(0.112, 0.020, 0.080), (0.048, 0.040, 0.055)),   # ball
            ("ellipsoid", m(0.113, 0.014, 0.140), (0.043, 0.026, 0.040)))   # toes
    return [Part(f"arm_{suffix}", f"arm_{suffix}", 0.030, 0.045, arm),
            Part(f"hand_{suffix}", f"arm_{suffix}", 0.020, 0.020, hand),
            Part(f"leg_{suffix}", f"leg_{suffix}", 0.040, 0.040, leg),
            Part(f"foot_{suffix}", f"leg_{suffix}", 0.008, 0.022, foot, sole=True)]


def body_parts() -> list[Part]:
    return torso_parts() + [part for suffix, s in SIDES.items() for part in limb_parts(suffix, s)]


LIMBS = [f"{kind}_{suffix}" for kind in ("arm", "leg") for suffix in SIDES]
SOLE_ROUNDING = 0.012  # radius of the edge round the flat sole
FAR = 1.0  # stand-in distance of a part far from the points (beyond its bounding box)
MARGIN = 0.08  # a part is evaluated only within its bounding box grown by this


def primitive_sdf(points, primitive) -> np.ndarray:
    """("capsule", a, b, radius_a, radius_b): a tapered capsule; ("tube", points,
    radii): tapered capsules joined end to end without blending, so the joints along a
    limb do not swell; ("ellipsoid", centre, radii): an axis-aligned ellipsoid."""
    kind, *args = primitive
    if kind == "capsule":
        return capsule_sdf(points, *args)
    if kind == "tube":
        ends, radii = args
        return np.min([capsule_sdf(points, ends[i], ends[i + 1], radii[i], radii[i + 1])
                       for i in range(len(ends) - 1)], axis=0)
    return ellipsoid_sdf(points, *args)


def primitive_bounds(primitive) -> tuple[np.ndarray, np.ndarray]:
    kind, *args = primitive
    if kind in ("capsule", "tube"):
        ends, radii = (args[:2], args[2:]) if kind == "capsule" else args
        ends, radius = np.array(ends, float), max(radii)
        return ends.min(axis=0) - radius, ends.max(axis=0) + radius
    centre, radii = np.asarray(args[0], float), np.asarray(args[1], float)
    return centre - radii, centre + radii


def part_sdf(points, part: Part) -> np.ndarray:
    """(N,) the part's signed distance; FAR outside its bounding box grown by MARGIN,
    where the true distance exceeds MARGIN, so the zero set near it is unchanged."""
    bounds = [primitive_bounds(p) for p in part.primitives]
    lo = np.min([b[0] for b in bounds], axis=0) - MARGIN
    hi = np.max([b[1] for b in bounds], axis=0) + MARGIN
    near = np.all((points >= lo) & (points <= hi), axis=1)
    result = np.full(len(points), FAR)
    if near.any():
        subset = points[near]
        d = None
        for primitive in part.primitives:
            value = primitive_sdf(subset, primitive)
            d = value if d is None else smooth_min(d, value, part.blend)
        if part.sole:  # intersect with y >= 0: max(d, -y), rounded
            d = -smooth_min(-d, subset[:, 1], SOLE_ROUNDING)
        result[near] = d
    return result


def part_sdfs(points, parts) -> np.ndarray:
    """(P, N) signed distance of each part at points (N, 3)."""
    return np.stack([part_sdf(points, part) for part in parts])


def body_sdf(per_part: np.ndarray, parts) -> np.ndarray:
    """(N,) the whole body: every part joined to the torso in turn."""
    d = per_part[0]
    for i, part in enumerate(parts[1:], start=1):
        d = smooth_min(d, per_part[i], part.join)
    return d


def surface_sdf(points, parts) -> np.ndarray:
    return body_sdf(part_sdfs(points, parts), parts)


# ---------------------------------------------------------------- mesh


def sample_grid(parts, step: float):
    """The body's SDF on a regular grid -> (volume (X, Y, Z), origin (3,))."""
    # x = 0 is a grid plane, so the grid, and the mesh, are symmetric left to right.
    half_width = step * np.ceil(0.92 / step)
    lo = np.array([-half_width, -0.03, -0.17])
    hi = np.array([half_width, HEIGHT + 0.03, 0.24])
    axes = [lo[i] + step * np.arange(int(round((hi[i] - lo[i]) / step)) + 1) for i in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return surface_sdf(grid, parts).reshape([len(a) for a in axes]), lo


def project_to_surface(vertices, parts, iterations: int = 3, eps: float = 1e-5):
    """Newton steps v <- v - f(v) grad f / |grad f|^2 onto the SDF's zero set, the
    gradient by central differences."""
    v = vertices.copy()
    for _ in range(iterations):
        f = surface_sdf(v, parts)
        grad = np.empty_like(v)
        for axis in range(3):
            delta = np.zeros(3)
            delta[axis] = eps
            grad[:, axis] = (surface_sdf(v + delta, parts) - surface_sdf(v - delta, parts)) / (2 * eps)
        v -= (f / np.maximum(np.sum(grad * grad, 1), 1e-12))[:, None] * grad
    return v


def build_mesh(parts, step: float = GRID_STEP, rounds: int = 6):
    """Marching cubes -> one watertight component -> rounds of tangential relaxation
    (even triangles) and projection back onto the implicit surface. Returns vertices
    (V, 3) and faces (T, 3) wound outward."""
    import trimesh
    from skimage.measure import marching_cubes

    volume, origin = sample_grid(parts, step)
    # A slightly swollen level keeps the thumb and the thin hand whole at this
    # resolution; the projection below puts the vertices back on the true surface.
    verts, faces, _, _ = marching_cubes(volume, 0.3 * step, spacing=(step,) * 3)
    mesh = trimesh.Trimesh(verts + origin, faces, process=True)
    check_closed(mesh, "marching cubes")
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32)
    for _ in range(rounds):
        vertices = project_to_surface(relax(vertices, faces, 4), parts)
    mesh = trimesh.Trimesh(vertices, faces, process=False)
    if mesh.volume < 0:
        mesh.invert()
    check_closed(mesh, "relaxation")
    return np.asarray(mesh.vertices), np.asarray(mesh.faces, dtype=np.int32)


def check_closed(mesh, step: str) -> None:
    parts = mesh.body_count
    if not mesh.is_watertight or parts != 1:
        raise RuntimeError(f"after {step}: watertight={mesh.is_watertight}, {parts} components")


# ---------------------------------------------------------------- weights
#
# As for the cat: w = m_torso * w_torso + sum over limbs L of m_L * w_L, where w_torso
# is bone heat from the torso's bones alone, w_L from the torso's and limb L's, and m_L
# a membership that is 1 on limb L's side of the body and falls to 0 before another
# limb's side begins (across the chest between the arms, along the flank between arm
# and leg, through the crotch between the legs); m_torso = 1 - sum m_L. At most one
# membership is non-zero at a vertex, so no vertex mixes two limbs.

MEMBERSHIP_LOW, MEMBERSHIP_HIGH = 0.05, 0.4  # lead over the rival limb -> membership 0 .. 1

# Extra heat sources, so that skin follows the joint a person expects rather than the
# nearest bone. The torso is wide and the spine runs down its middle, so its sides
# are far from every bone and would take their weights from wherever bones come close
# under the skin (the crotch, the armpits): a rib of heat sources out to each side at
# every spine joint's height holds each band of the torso to its own joint. Also: the
# crotch with the hips (not a thigh), the jaw with the head (not the neck), the heel
# with the foot (not the shin). (joint, start, end).
TORSO_RIBS = {"hips": 1.000, "spine_01": 1.120, "spine_02": 1.240, "spine_03": 1.340}
EXTRA_BONES = [("hips", (0, 0.960, 0.0), (0, 0.800, -0.005)),
               ("head", (0, 1.600, 0.0), (0, 1.560, 0.060))]
for _name, _y in TORSO_RIBS.items():
    EXTRA_BONES += [(_name, (0, _y, -0.010), (0.10 * _s, _y, -0.010)) for _s in SIDES.values()]
for _suffix, _s in SIDES.items():
    EXTRA_BONES.append((f"foot_{_suffix}", mirrored(0.108, 0.085, -0.012, _s),
                        mirrored(0.108, 0.040, -0.055, _s)))


def region_of(name: str) -> str | None:
    """The limb a joint belongs to (arm_l, leg_r, ...), None for the torso. The clavicle
    (shoulder_*) is the torso's: it moves the top of the chest and the neck's base."""
    kind = {"upper_arm": "arm", "forearm": "arm", "hand": "arm",
            "thigh": "leg", "shin": "leg", "foot": "leg", "toes": "leg"}
    stem, _, suffix = name.rpartition("_")
    return f"{kind[stem]}_{suffix}" if stem in kind else None


def region_bones(region: str | None, lift: np.ndarray) -> list[tuple]:
    """(joint, start, end) heat sources of one region, moved up by ``lift``."""
    bones = [(j, BIND[j] + lift, BONE_END[j] + lift) for j in range(J)
             if region_of(NAMES[j]) == region]
    bones += [(joint(n), np.add(a, lift), np.add(b, lift)) for n, a, b in EXTRA_BONES
              if region_of(n) == region]
    return bones


def bone_heat(vertices, C, mass, bones) -> np.ndarray:
    """(V, J) bone heat: solves (C + M H) w = M H p for all joints at once, where
    H = 1 / d^2 to the nearest bone and p shares each vertex among its nearest bones
    (see nearest_shares)."""
    from scipy.sparse import diags
    from scipy.sparse.linalg import splu

    owner = np.array([j for j, _, _ in bones])
    distance = segment_distances(vertices, np.array([a for _, a, _ in bones]),
                                 np.array([b for _, _, b in bones]))
    nearest = np.maximum(distance.min(axis=1), 1e-3)
    heat = mass / nearest ** 2
    target = np.zeros((len(vertices), J))
    np.add.at(target.T, owner, (heat[:, None] * nearest_shares(distance, nearest)).T)
    return np.clip(splu((C + diags(heat)).tocsc()).solve(target), 0.0, None)


TIE_BAND = 0.01  # metres: bones this much farther than the nearest share no vertex


def nearest_shares(distance, nearest) -> np.ndarray:
    """(V, B) how a vertex is shared among bones: 1 for the nearest, falling linearly to
    0 for a bone TIE_BAND farther, normalized. Baran and Popovic attach a vertex to its
    one nearest bone; where two bones meet at a joint close under the skin (ankle,
    wrist, elbow) the nearest one flips from vertex to vertex and the weights would
    jump there; shared, they blend over a few centimetres."""
    share = np.clip(1.0 - (distance - nearest[:, None]) / TIE_BAND, 0.0, None)
    return share / share.sum(axis=1, keepdims=True)


CORE_START = 0.3  # a limb's core starts this far down its first bone (thigh, upper arm)


def limb_cores(vertices, parts) -> list[np.ndarray]:
    """Per limb (LIMBS order), the vertices of its core: nearest to one of the limb's
    parts and past CORE_START along its first bone. Starting the core a little way
    down the limb keeps the legs' cores apart at the crotch, so that the memberships
    below hand over gradually there instead of flipping at the midline."""
    per_part = part_sdfs(vertices, parts)
    nearest_part = np.argmin(per_part, axis=0)
    cores = []
    for limb in LIMBS:
        kind, _, suffix = limb.partition("_")
        root, child = (joint(f"{n}_{suffix}") for n in
                       (("upper_arm", "forearm") if kind == "arm" else ("thigh", "shin")))
        axis = BIND[child] - BIND[root]
        along = dot(vertices - BIND[root], axis) / dot(axis, axis)
        mine = [i for i, part in enumerate(parts) if part.limb == limb]
        cores.append(np.flatnonzero(np.isin(nearest_part, mine) & (along >= CORE_START)))
    return cores


def limb_membership(vertices, faces, parts) -> np.ndarray:
    """(V, L) membership of each vertex in each limb's side (LIMBS order), in [0, 1]:
    from the distances along the surface to each limb's core, the lead over the
    nearest other limb, (d_rival - d) / (d_rival + d), eased from 0 at MEMBERSHIP_LOW
    to 1 at MEMBERSHIP_HIGH. Where one limb leads every other trails, so at most one
    membership is non-zero at a vertex."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra

    edges = edges_of(faces)
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    graph = coo_matrix((length, (edges[:, 0], edges[:, 1])), shape=(len(vertices),) * 2).tocsr()
    distance = np.stack([dijkstra(graph, directed=False, indices=core, min_only=True)
                         for core in limb_cores(vertices, parts)], axis=1)
    nearest2 = np.sort(distance, axis=1)[:, :2]
    rival = np.where(distance == nearest2[:, :1], nearest2[:, 1:], nearest2[:, :1])
    lead = (rival - distance) / np.maximum(rival + distance, 1e-12)
    return smoothstep((lead - MEMBERSHIP_LOW) / (MEMBERSHIP_HIGH - MEMBERSHIP_LOW))


def skin_weights(vertices, faces, parts, lift, influences: int = 4):
    """Indices (V, K) int32 and weights (V, K), strongest first, rows summing to 1."""
    C, mass = cotangent_laplacian(vertices, faces)
    torso = region_bones(None, lift)
    membership = limb_membership(vertices - lift, faces, parts)
    w = (1.0 - membership.sum(axis=1, keepdims=True)) * bone_heat(vertices, C, mass, torso)
    for i, limb in enumerate(LIMBS):
        w += membership[:, i:i + 1] * bone_heat(vertices, C, mass, torso + region_bones(limb, lift))
    return keep_strongest(w, influences)


# ---------------------------------------------------------------- clips


def to_local(rotations_global: np.ndarray) -> np.ndarray:
    """(F, J, 4) global rotations -> local, q_L[j] = q_G[parent]^-1 q_G[j]."""
    parent_q = np.where((PARENTS >= 0)[None, :, None],
                        rotations_global[:, np.maximum(PARENTS, 0)], quat.identity(1))
    return quat.multiply(quat.conjugate(parent_q), rotations_global)


def make_clip(name: str, skel: Skeleton, root_translation, rotations_local) -> Clip:
    """A clip of per-frame keys at FPS; the last key repeats the first so it loops.
    root_translation (F, 3) for the hips; rotations_local (F, J, 4)."""
    translations = np.repeat(skel.rest_translations[None], len(rotations_local), 0)
    translations[:, 0] = root_translation
    rotations = quat.normalize(rotations_local)
    rotations = np.where(rotations[..., 3:] < 0, -rotations, rotations)  # one hemisphere
    translations = np.round(np.concatenate([translations, translations[:1]]), 8)
    rotations = np.round(np.concatenate([rotations, rotations[:1]]), 9)
    return Clip(name, np.arange(len(rotations)) / FPS, translations, rotations, None,
                float(FPS), np.full((J, 3), LINEAR, np.uint8))


def tpose_clip(skel: Skeleton) -> Clip:
    """One key: the bind pose, every joint at its rest transform."""
    return Clip("tpose", np.zeros(1), skel.rest_translations[None].copy(),
                skel.rest_rotations[None].copy(), None, float(FPS),
                np.full((J, 3), LINEAR, np.uint8))


ARM_DOWN = 1.30  # radians the arms drop from the T-pose at rest (74.5 degrees)
CLAVICLE_DOWN = 0.08  # of which the clavicle takes this much


def relaxed_arms(local: np.ndarray, breath: np.ndarray, sway: np.ndarray) -> None:
    """Arms down at the sides in ``local`` (F, J, 4): lowered about the forward axis,
    a little forward, elbows slightly bent, palms toward the thighs; the clavicles rise
    with each breath and the arms swing a little with the weight shift ``sway``."""
    for suffix, s in SIDES.items():
        lift = 0.025 * breath
        local[:, joint(f"shoulder_{suffix}")] = axis_angle(Z, s * (lift - CLAVICLE_DOWN))
        down = axis_angle(Z, -s * (ARM_DOWN - CLAVICLE_DOWN + lift + 0.02 * sway))
        forward = axis_angle(X, -0.08 + 0.015 * s * sway)
        local[:, joint(f"upper_arm_{suffix}")] = quat.multiply(forward, down)
        local[:, joint(f"forearm_{suffix}")] = axis_angle(Y, -s * (0.30 + 0.02 * breath))
        local[:, joint(f"hand_{suffix}")] = axis_angle(Z, -s * 0.12)


def planted_legs(skel: Skeleton, bind, root, local) -> np.ndarray:
    """Local rotations (F, J, 4) with both legs posed by two-bone IK so that the feet
    stay flat where they are in the bind pose, knees bending forward, for the body's
    pose (root (F, 3), local (F, J, 4))."""
    translations = np.repeat(skel.rest_translations[None], len(root), 0)
    translations[:, 0] = root
    global_t, global_q = global_pose(skel, translations, local)
    for suffix in SIDES:
        hip, knee, ankle, ball = (joint(f"{n}_{suffix}") for n in ("thigh", "shin", "foot", "toes"))
        top = global_t[:, hip]
        target = np.broadcast_to(bind[ankle], top.shape)
        l1 = np.linalg.norm(bind[knee] - bind[hip])
        l2 = np.linalg.norm(bind[ankle] - bind[knee])
        middle = two_bone_ik(top, target, l1, l2, np.array([0.0, 0.0, 1.0]))
        normal = np.broadcast_to(X, top.shape)
        global_q[:, hip] = aim(bind[knee] - bind[hip], middle - top, normal)
        global_q[:, knee] = aim(bind[ankle] - bind[knee], target - middle, normal)
        global_q[:, ankle] = quat.identity(len(root))  # flat on the ground
        global_q[:, ball] = quat.identity(len(root))
    return to_local(global_q)


def idle_clip(skel: Skeleton, bind: np.ndarray, duration: float = 4.0) -> Clip:
    frames = int(round(duration * FPS))
    t = np.arange(frames) / FPS
    w = 2 * np.pi * t / duration
    local = quat.identity((frames, J))
    # Weight shift: the hips drift over one foot and back, the loaded hip rising; the
    # knees stay soft (hips 8 mm down) so the legs always reach their planted feet.
    shift = np.sin(w)
    root = np.repeat(bind[:1], frames, 0) + np.outer(0.022 * shift, X) - 0.008 * Y
    local[:, joint("hips")] = yaw_pitch_roll(0.03 * shift, 0.0 * w, 0.035 * shift)
    # The spine brings the chest back over the feet (contrapposto: the shoulders tilt
    # against the hips); breathing rises and falls once per loop.
    breath = 0.5 - 0.5 * np.cos(w)
    local[:, joint("spine_01")] = yaw_pitch_roll(-0.01 * shift, 0.008 * breath, -0.03 * shift)
    local[:, joint("spine_02")] = yaw_pitch_roll(-0.01 * shift, -0.012 * breath, -0.015 * shift)
    local[:, joint("spine_03")] = yaw_pitch_roll(-0.01 * shift, -0.018 * breath, -0.005 * shift)
    # Head turn: look left, hold, look right, hold, shared by neck and head, with a
    # slight nod, and kept level against the spine's tilt.
    look = np.tanh(2.2 * np.sin(w + 0.6)) / np.tanh(2.2)
    local[:, joint("neck")] = yaw_pitch_roll(0.15 * look, 0.02 * breath, 0.005 * shift)
    local[:, joint("head")] = yaw_pitch_roll(0.30 * look, 0.04 - 0.03 * np.cos(2 * w), 0.01 * shift)
    relaxed_arms(local, breath, shift)
    return make_clip("idle", skel, root, planted_legs(skel, bind, root, local))


# ---------------------------------------------------------------- assembly


def build_mannequin() -> Rig:
    parts = body_parts()
    vertices, faces = build_mesh(parts)
    # Stand on y = 0 exactly; the skeleton moves with the mesh.
    lift = -vertices[:, 1].min() * Y
    vertices = np.round(vertices + lift, DECIMALS)
    bind = BIND + lift
    indices, weights = skin_weights(vertices, faces, parts, lift)
    normals = np.round(vertex_normals(vertices, faces), DECIMALS)
    skel = skeleton(bind)
    inverse_bind = np.repeat(np.eye(4)[None], J, 0)
    inverse_bind[:, :3, 3] = -bind
    skin = Skin(indices, weights, np.arange(J, dtype=np.int32), inverse_bind)
    clips = [idle_clip(skel, bind), tpose_clip(skel)]
    # Written as built (keys rounded); readers renormalize them on load.
    return Rig(skel, clips, Mesh(vertices, faces, normals), skin, name="mannequin", checked=True)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] in (["-h"], ["--help"]):
        print(__doc__)
        return 0
    folder = Path(argv[0]) if argv else ROOT / "assets" / "mannequin"
    start = time.perf_counter()
    rig = build_mannequin()
    save_rig(rig, folder, "mannequin")
    print(f"mannequin: {rig.mesh.vertex_count} vertices, {len(rig.mesh.faces)} triangles, "
          f"{rig.skeleton.joint_count} joints, clips "
          + ", ".join(f"{c.name} {c.duration:g} s" for c in rig.animations)
          + f"; written to {folder} in {time.perf_counter() - start:.1f} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
