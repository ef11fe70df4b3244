"""The geometry of what skincli draws besides the mesh, in pure numpy: octahedral bones
and joint spheres for the skeleton (``skeleton_bones`` picks which), and two facts about
a mesh the renderer needs once: whether it is closed and wound outward
(``is_closed_outward``: back faces may then be culled) and points spread over its surface
(``surface_samples``: what casts the floor shadow).

Every function takes and returns arrays with their shapes in its docstring: positions
(N, 3) in the rig's units, faces (T, 3) vertex indices. Nothing here knows about OpenGL
or pyrender; the GL side (gl.py) uploads what these return.
"""

from __future__ import annotations

import numpy as np

# A unit octahedral bone: head, tail, and a square ring where the bone is widest.
_RING = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
_BONE_FACES = np.array([[0, 2 + k, 2 + (k + 1) % 4] for k in range(4)]
                       + [[1, 2 + (k + 1) % 4, 2 + k] for k in range(4)])
RING_AT = 0.18  # where along the bone the ring sits


def perpendicular_frames(axes: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (N, 3) perpendicular to each axis (N, 3) and to each other."""
    length = np.linalg.norm(axes, axis=-1, keepdims=True)
    unit = axes / np.where(length > 0, length, 1.0)
    helper = np.where(np.abs(unit[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    first = np.cross(unit, helper)
    first /= np.maximum(np.linalg.norm(first, axis=-1, keepdims=True), 1e-12)
    return first, np.cross(unit, first)


def bone_geometry(heads: np.ndarray, tails: np.ndarray, widths: np.ndarray):
    """Tapered octahedra from heads (B, 3) to tails (B, 3), widest (half-width
    widths (B,)) near the head. Returns positions (B*24, 3) and face normals (B*24, 3)
    for flat shading, three vertices per face; faces are ``bone_faces(B)``."""
    axis = tails - heads
    first, second = perpendicular_frames(axis)
    ring_centre = heads + RING_AT * axis
    ring = ring_centre[:, None] + widths[:, None, None] * (
        _RING[None, :, :1] * first[:, None] + _RING[None, :, 1:] * second[:, None])
    corners = np.concatenate([heads[:, None], tails[:, None], ring], axis=1)  # (B, 6, 3)
    triangles = corners[:, _BONE_FACES]  # (B, 8, 3, 3)
    normals = np.cross(triangles[:, :, 1] - triangles[:, :, 0], triangles[:, :, 2] - triangles[:, :, 0])
    # Point every face away from the bone's axis, whatever the winding came out as.
    outward = triangles.mean(axis=2) - ring_centre[:, None]
    normals *= np.where(np.sum(normals * outward, axis=-1, keepdims=True) < 0, -1.0, 1.0)
    normals /= np.maximum(np.linalg.norm(normals, axis=-1, keepdims=True), 1e-12)
    positions = triangles.reshape(-1, 3)
    return positions, np.repeat(normals.reshape(-1, 3), 3, axis=0)


def bone_faces(count: int) -> np.ndarray:
    """(count*8, 3) triangles of ``bone_geometry``'s vertices."""
    return np.arange(count * 24, dtype=np.int32).reshape(-1, 3)


def unit_sphere(subdivisions: int = 1):
    """An icosphere: vertices (N, 3) on the unit sphere, faces (T, 3)."""
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    return np.asarray(sphere.vertices), np.asarray(sphere.faces, dtype=np.int32)


def joint_geometry(centres: np.ndarray, radius: float, sphere):
    """Spheres of ``radius`` at centres (J, 3): positions and normals (J*N, 3)."""
    unit, _ = sphere
    positions = centres[:, None, :] + radius * unit[None]
    return positions.reshape(-1, 3), np.broadcast_to(unit, (len(centres),) + unit.shape).reshape(-1, 3)


def skeleton_bones(parents: np.ndarray, rest_positions: np.ndarray, scale: float,
                   deforming: np.ndarray | None = None):
    """The (parent, child) joint pairs drawn as bones, (B, 2), their half-widths (B,)
    and the joints drawn as spheres (N,). With ``deforming`` (J,) bool, only bones out of
    joints that move vertices are drawn (not the armature's root helpers), and spheres
    at their ends. Bones of (nearly) zero length in the rest pose are left out. Widths
    follow the length as Blender's octahedral bones do, within limits set by the rig's
    size, so short bones stay visible and long ones do not swallow the mesh."""
    children = np.flatnonzero(parents >= 0)
    pairs = np.stack([parents[children], children], axis=1).reshape(-1, 2)
    length = np.linalg.norm(rest_positions[pairs[:, 1]] - rest_positions[pairs[:, 0]], axis=1)
    keep = length > 1e-4 * scale
    if deforming is not None:
        keep &= deforming[pairs[:, 0]]
        shown = deforming.copy()
        shown[pairs[keep, 1]] = True
    else:
        shown = np.ones(len(parents), dtype=bool)
    widths = np.clip(0.1 * length[keep], 0.004 * scale, 0.016 * scale)
    return pairs[keep], widths, np.flatnonzero(shown)


def is_closed_outward(vertices: np.ndarray, faces: np.ndarray) -> bool:
    """Whether the surface is closed and consistently wound with normals outward, so
    back faces can be culled (half the shading work) without opening holes. Vertices
    split at texture seams are merged by position first."""
    if len(faces) == 0:
        return False
    low, span = vertices.min(axis=0), np.ptp(vertices) or 1.0
    cells = np.rint((vertices - low) / span * 1e6).astype(np.int64)  # < 2**20 per axis
    f = _ranks((cells[:, 0] << 40) | (cells[:, 1] << 20) | cells[:, 2])[faces]
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    count = int(f.max()) + 1
    forward = np.sort(edges[:, 0] * count + edges[:, 1])
    backward = edges[:, 1] * count + edges[:, 0]
    # Closed and consistent: every directed edge once, and its reverse present.
    if (forward[1:] == forward[:-1]).any():
        return False
    found = np.minimum(np.searchsorted(forward, backward), len(forward) - 1)
    if not (forward[found] == backward).all():
        return False
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    return float(np.einsum("ij,ij->", a, np.cross(b, c))) > 0  # 6 x signed volume


def _ranks(keys: np.ndarray) -> np.ndarray:
    """Equal keys -> equal small integers (a sort; numpy's hashed unique is slower)."""
    order = np.argsort(keys, kind="stable")
    ordered = keys[order]
    ids = np.cumsum(np.concatenate([[0], ordered[1:] != ordered[:-1]]))
    ranks = np.empty(len(keys), dtype=np.int64)
    ranks[order] = ids
    return ranks


def surface_samples(vertices: np.ndarray, faces: np.ndarray, count: int = 20000, seed: int = 0):
    """Points spread over a mesh by area: (S, 3) vertex indices and (S, 3) barycentric
    weights, so the points of any pose are ``(weights[..., None] * P[indices]).sum(1)``.
    Deterministic (seeded), so every render of a rig gets the same shadow."""
    a, b, c = (vertices[faces[:, i]] for i in range(3))
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    if area.sum() <= 0:
        return faces[:1].repeat(1, axis=0), np.full((1, 3), 1 / 3)
    rng = np.random.default_rng(seed)
    chosen = rng.choice(len(faces), size=count, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    weights = np.stack([1 - r1, r1 * (1 - r2), r1 * r2], axis=1)
    return faces[chosen], weights
