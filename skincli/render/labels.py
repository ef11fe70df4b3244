"""What each pixel of a picture shows, from the GL pass that labels pixels with faces.

    faces = renderer.draw_faces()                    # (H, W) int32 face index, -1 background
    hits = surface_hits(faces, camera_positions, mesh_faces, K)
    hits.depth, hits.face, hits.barycentric()       # per covered pixel

The GL pass says which triangle covers each pixel centre; everything else is computed
here exactly, in float64, from that triangle: the ray through the pixel centre meets its
plane at the depth, the barycentric coordinates of that point interpolate the vertex
weights into part labels and the vertex normals into a normal map. So depth does not
carry the 24-bit depth buffer's steps, and part borders follow the weights across a
triangle rather than jumping at its vertices.

Conventions (the OpenCV camera, as data-set tools take it): camera x right, y down, z
forward; a pixel (column i, row j) covers [i, i+1) x [j, j+1), its centre at
(i + 0.5, j + 0.5), row 0 at the top; ``K`` = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with
the principal point at the picture's centre. pyrender's camera (x right, y up, looking
down -z) is the same camera with y and z flipped: ``OPENCV_FROM_OPENGL``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..products import apply_linear, dot

# Camera space conversions: OpenCV (y down, z forward) from OpenGL (y up, z backward).
OPENCV_FROM_OPENGL = np.diag([1.0, -1.0, -1.0, 1.0])
# Pixels labelled at once (the part labels gather (3K, 3) floats a pixel).
PIXEL_BLOCK = 1 << 16


def intrinsics(yfov: float, aspect: float, size: tuple[int, int]) -> np.ndarray:
    """K (3, 3) of pyrender's perspective camera (vertical field of view ``yfov``
    radians, ``aspect`` width / height) drawing ``size`` (W, H) pixels."""
    width, height = size
    fy = (height / 2) / np.tan(yfov / 2)
    fx = (width / 2) / (np.tan(yfov / 2) * aspect)
    return np.array([[fx, 0.0, width / 2], [0.0, fy, height / 2], [0.0, 0.0, 1.0]])


def world_to_camera(camera_pose: np.ndarray) -> np.ndarray:
    """(4, 4) world-to-camera (OpenCV) matrix of a pyrender camera-to-world pose (a
    rotation and a translation: inverted exactly, the same bits on every CPU)."""
    rotation = camera_pose[:3, :3].T * OPENCV_FROM_OPENGL.diagonal()[:3, None]
    matrix = np.eye(4)
    matrix[:3, :3] = rotation
    matrix[:3, 3] = -apply_linear(rotation, camera_pose[:3, 3])
    return matrix


def transform_points(matrix: np.ndarray, points: np.ndarray) -> np.ndarray:
    """points (N, 3) through a (4, 4) affine matrix."""
    return apply_linear(matrix[:3, :3], points) + matrix[:3, 3]


def project(K: np.ndarray, camera_points: np.ndarray) -> np.ndarray:
    """(N, 2) pixel coordinates of camera-space points (N, 3) (z > 0 in front)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return (camera_points[:, :2] / camera_points[:, 2:3]) * K[[0, 1], [0, 1]] + K[:2, 2]


@dataclass
class SurfaceHits:
    """The surface under each covered pixel: rows, cols (P,) the pixels, face (P,) the
    triangle's index, depth (P,) the camera z of the ray's hit (rig units).
    ``barycentric(pixels)``: the hit's coordinates on its triangle, for those pixels
    (most labels need none)."""

    rows: np.ndarray
    cols: np.ndarray
    face: np.ndarray
    depth: np.ndarray
    rays: np.ndarray      # (P, 2) the ray directions' x and y (z = 1)
    slot: np.ndarray      # (P,) the hit face's row in ``coordinates``
    coordinates: np.ndarray  # (S, 8) per face hit: e2 x n / |n|^2, its .a, n x e1 / |n|^2, its .a

    def barycentric(self, pixels=slice(None)) -> np.ndarray:
        """(P', 3) barycentric coordinates of the hits at ``pixels`` (indices into P),
        each in [0, 1], summing to 1."""
        table, x, y = self.coordinates[self.slot[pixels]], self.rays[pixels, 0], self.rays[pixels, 1]
        depth = self.depth[pixels]
        u = depth * (table[:, 0] * x + table[:, 1] * y + table[:, 2]) - table[:, 3]
        v = depth * (table[:, 4] * x + table[:, 5] * y + table[:, 6]) - table[:, 7]
        # GL decides coverage at the pixel centre with its own rounding: a hit a hair
        # outside the triangle is moved onto its edge.
        coordinates = np.clip(np.stack([1.0 - u - v, u, v], axis=-1), 0.0, None)
        total = coordinates[:, 0] + coordinates[:, 1] + coordinates[:, 2]
        return coordinates / np.maximum(total, 1e-300)[:, None]


def surface_hits(face_ids: np.ndarray, camera_positions: np.ndarray, faces: np.ndarray,
                 K: np.ndarray) -> SurfaceHits:
    """Intersect the ray through each covered pixel's centre with the triangle the GL
    pass found there, in camera space (the eye at the origin). face_ids (H, W), -1 where
    nothing is; camera_positions (V, 3) the posed vertices in camera space; faces (F, 3).

    Per triangle (corner a, edges e1, e2, normal n = e1 x e2) the ray t d, d = (x, y, 1),
    meets the plane at t = n.a / n.d: the depth, since d's z is 1. The hit a + u e1 + v e2
    has u = (x - a).(e2 x n) / |n|^2 and v = (x - a).(n x e1) / |n|^2: those vectors are
    made once per triangle hit (typically under half the mesh's), leaving a few
    products a pixel."""
    rows, cols = np.nonzero(face_ids >= 0)
    face = face_ids[rows, cols]
    seen = np.zeros(len(faces), dtype=bool)
    seen[face] = True
    hit_faces = np.flatnonzero(seen)
    row_of_face = np.empty(len(faces), dtype=np.intp)
    row_of_face[hit_faces] = np.arange(len(hit_faces))
    slot = row_of_face[face]
    corners = faces[hit_faces]
    a, b, c = (camera_positions[corners[:, k]] for k in range(3))
    edge1, edge2 = b - a, c - a
    normal = np.cross(edge1, edge2)
    area2 = np.maximum(dot(normal, normal), 1e-300)[:, None]
    to_u, to_v = np.cross(edge2, normal) / area2, np.cross(normal, edge1) / area2
    # Separate tables, each gathered whole: a row gather is several times faster than
    # one that also slices columns.
    plane = np.empty((len(hit_faces), 4))
    plane[:, :3], plane[:, 3] = normal, dot(normal, a)
    coordinates = np.empty((len(hit_faces), 8))
    coordinates[:, :3], coordinates[:, 3] = to_u, dot(to_u, a)
    coordinates[:, 4:7], coordinates[:, 7] = to_v, dot(to_v, a)
    rays = np.empty((len(face), 2))
    rays[:, 0], rays[:, 1] = (cols + 0.5 - K[0, 2]) / K[0, 0], (rows + 0.5 - K[1, 2]) / K[1, 1]
    plane = plane[slot]
    facing = plane[:, 0] * rays[:, 0] + plane[:, 1] * rays[:, 1] + plane[:, 2]
    # A triangle seen edge-on covers a pixel only by rounding; its plane is then the ray's.
    facing = np.where(np.abs(facing) < 1e-300, 1e-300, facing)
    return SurfaceHits(rows, cols, face, plane[:, 3] / facing, rays, slot, coordinates)


def depth_image(hits: SurfaceHits, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) float32 camera z, inf where nothing is."""
    depth = np.full(shape, np.inf, dtype=np.float32)
    depth[hits.rows, hits.cols] = hits.depth
    return depth


@dataclass
class FaceWeights:
    """Each face's joints and their weights at its corners, for ``part_image``. joints
    (F, S) int32 sorted, each once (padded with repeats of zero weight); weights (F, S, 3)
    each joint's weight at each corner; uniform (F,) the joint that wins everywhere on
    the face (its least weight at a corner beats every other joint's greatest), else -1:
    most faces, whose pixels then need no sums."""

    joints: np.ndarray
    weights: np.ndarray
    uniform: np.ndarray


def face_weights(faces: np.ndarray, vertex_joints: np.ndarray, vertex_weights: np.ndarray) -> FaceWeights:
    """``FaceWeights`` of a mesh's faces (F, 3) from vertex_joints (V, K) skeleton joints
    (not skin bones: two bones of one joint add up; or any labels of joints, such as
    body parts, whose weights then add up alike) and vertex_weights (V, K). Made once
    per render: weights do not change with the pose."""
    corner_joints = vertex_joints[faces]                                    # (F, 3, K)
    corner_weights = vertex_weights[faces]
    slots = np.sort(corner_joints.reshape(len(faces), -1), axis=1)          # (F, 3K)
    repeated = np.zeros(slots.shape, dtype=bool)
    repeated[:, 1:] = slots[:, 1:] == slots[:, :-1]
    # Each joint once, in order, then the repeats: S is the most joints one face has.
    order = np.argsort(repeated, axis=1, kind="stable")
    slots = np.take_along_axis(slots, order, axis=1)[:, :max(int((~repeated).sum(axis=1).max(initial=1)), 1)]
    weights = np.zeros(slots.shape + (3,))                                  # (F, S, 3)
    for k in range(corner_joints.shape[2]):  # in order, so the sums are the same everywhere
        same = slots[:, :, None] == corner_joints[:, None, :, k]
        weights += np.where(same, corner_weights[:, None, :, k], 0.0)
    distinct = np.zeros(slots.shape, dtype=bool)
    distinct[:, 0] = True
    distinct[:, 1:] = slots[:, 1:] > slots[:, :-1]
    weights[~distinct] = 0.0
    least, most = weights.min(axis=2), weights.max(axis=2)                  # (F, S)
    leader = np.argmax(least, axis=1)
    rivals = most.copy()
    rivals[np.arange(len(faces)), leader] = -np.inf
    wins = least[np.arange(len(faces)), leader] > rivals.max(axis=1)
    uniform = np.where(wins, slots[np.arange(len(faces)), leader], -1).astype(np.int32)
    return FaceWeights(slots.astype(np.int32), weights, uniform)


def part_image(hits: SurfaceHits, face_weights: FaceWeights, shape: tuple[int, int]) -> np.ndarray:
    """(H, W) int16: at each covered pixel the joint with the largest weight at the hit
    point, the corners' weights (``face_weights``) interpolated with its barycentric
    coordinates; -1 where nothing is. Ties go to the lower joint index (the slots are
    sorted and argmax takes the first)."""
    parts = np.full(shape, -1, dtype=np.int16)
    labels = face_weights.uniform[hits.face]
    mixed = np.flatnonzero(labels < 0)
    for block in range(0, len(mixed), PIXEL_BLOCK):
        pixels = mixed[block:block + PIXEL_BLOCK]
        face = hits.face[pixels]
        weights, barycentric = face_weights.weights[face], hits.barycentric(pixels)[:, None]
        totals = (weights[..., 0] * barycentric[..., 0] + weights[..., 1] * barycentric[..., 1]
                  + weights[..., 2] * barycentric[..., 2])
        labels[pixels] = face_weights.joints[face, np.argmax(totals, axis=1)]
    parts[hits.rows, hits.cols] = labels
    return parts


def normal_image(hits: SurfaceHits, faces: np.ndarray, camera_normals: np.ndarray,
                 shape: tuple[int, int]) -> np.ndarray:
    """(H, W, 3) float32 unit camera-space (OpenCV) normals interpolated across each
    hit triangle, zero where nothing is."""
    normals = np.zeros(shape + (3,), dtype=np.float32)
    corners = camera_normals[faces[hits.face]]                               # (P, 3, 3)
    weights = hits.barycentric()[:, :, None]
    blended = corners[:, 0] * weights[:, 0] + corners[:, 1] * weights[:, 1] + corners[:, 2] * weights[:, 2]
    blended /= np.maximum(np.sqrt(dot(blended, blended)), 1e-12)[:, None]
    normals[hits.rows, hits.cols] = blended
    return normals


def joint_visibility(camera_joints: np.ndarray, joints_2d: np.ndarray, depth: np.ndarray,
                     tolerance: np.ndarray, znear: float) -> tuple[np.ndarray, np.ndarray]:
    """(inside (J,), visible (J,)) bools. inside: in front of the camera and within the
    picture; visible: inside and no surface nearer than the joint by more than its
    ``tolerance`` (J,) at its pixel (a joint lies inside its limb, about a limb's radius
    behind the surface that shows it)."""
    height, width = depth.shape
    with np.errstate(invalid="ignore"):
        inside = ((camera_joints[:, 2] >= znear) & (joints_2d[:, 0] >= 0) & (joints_2d[:, 0] < width)
                  & (joints_2d[:, 1] >= 0) & (joints_2d[:, 1] < height))
    columns = np.where(inside, np.floor(np.nan_to_num(joints_2d[:, 0])), 0).astype(np.intp)
    rows = np.where(inside, np.floor(np.nan_to_num(joints_2d[:, 1])), 0).astype(np.intp)
    surface = depth[rows, columns].astype(np.float64)
    visible = inside & (camera_joints[:, 2] <= surface + tolerance)
    return inside, visible


def joint_radii(rest_joints: np.ndarray, vertices: np.ndarray, dominant: np.ndarray,
                fallback: float) -> np.ndarray:
    """(J,) how deep each joint lies under its skin: the median distance from the
    joint's rest position (J, 3) to the rest vertices (V, 3) it dominates (``dominant``
    (V,) joint per vertex); ``fallback`` for joints that dominate none."""
    radii = np.full(len(rest_joints), float(fallback))
    order = np.argsort(dominant, kind="stable")
    joints, starts = np.unique(dominant[order], return_index=True)
    for joint, owned in zip(joints, np.split(order, starts[1:])):
        offsets = vertices[owned] - rest_joints[joint]
        radii[joint] = np.median(np.sqrt(dot(offsets, offsets)))
    return radii
