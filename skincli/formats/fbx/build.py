"""Records of an FBX scene (extract.py) -> skincli's Skeleton, Mesh, Skin and Clips.

Pure numpy: ufbx is closed by the time this runs. Conventions are skincli's already
(ufbx's quaternions are (x, y, z, w), its matrices column-vector).
"""

from __future__ import annotations

import numpy as np

from ... import validate
from ...errors import Findings, SkincliError
from ...model import Mesh, MeshGroup, MorphTargets, Skeleton, Skin, vertex_normals
from .extract import MaterialRecord, MeshRecord, NodeRecord


def skeleton(nodes: list[NodeRecord], file: str) -> tuple[Skeleton, dict[int, int]]:
    """Every node but ufbx's scene root (node 0, an identity the file does not hold),
    parents first; -> (skeleton, node index -> joint index). A repeated name gets
    ".<node index>" appended so that names stay unique."""
    parents = [n.parent - 1 if n.parent > 0 else -1 for n in nodes[1:]]
    names = _unique_names([n.name for n in nodes[1:]])
    order = validate.parents_first(parents, names, file, lambda j: f"node {names[j]!r}",
                                   "FBX_NODE_CYCLE", "node")
    if all(p < j for j, p in enumerate(parents)):
        order = list(range(len(parents)))  # the file's order is already parents first
    joint_of = {node + 1: j for j, node in enumerate(order)}
    kept = [nodes[node + 1] for node in order]
    parent_joints = [joint_of.get(n.parent, -1) for n in kept]
    scales = np.array([n.scale for n in kept]).reshape(-1, 3)
    return Skeleton([names[node] for node in order], np.array(parent_joints, np.int32),
                    np.array([n.translation for n in kept]).reshape(-1, 3),
                    np.array([n.rotation for n in kept]).reshape(-1, 4),
                    None if np.all(scales == 1.0) else scales), joint_of


def _unique_names(given: list[str]) -> list[str]:
    names, seen = [], set()
    for i, name in enumerate(given):
        name = name or f"node{i + 1}"
        if name in seen:
            name = f"{name}.{i + 1}"
        seen.add(name)
        names.append(name)
    return names


# ---------------------------------------------------------------- mesh and skin


class _Bones:
    """The one Skin's bones: (joint, inverse bind) per cluster of each skinned mesh, and
    one weight-1 bone per rigidly moved node (identity inverse bind, as glTF's reader)."""

    def __init__(self):
        self.joints: list[int] = []
        self.inverse_bind: list[np.ndarray] = []

    def add(self, joint: int, inverse_bind: np.ndarray) -> int:
        self.joints.append(joint)
        self.inverse_bind.append(inverse_bind)
        return len(self.joints) - 1


def mesh_and_skin(meshes: list[MeshRecord], joint_of: dict[int, int], file: str,
                  findings: Findings):
    """The one Mesh and Skin of every mesh node, in the file's node order, each mesh's
    control points in file order; None, None without meshes."""
    if not meshes:
        return None, None
    bones, blocks, offset = _Bones(), [], 0
    for record in meshes:
        blocks.append(_block(record, joint_of, bones, offset, file, findings))
        offset += len(record.positions)
    return _assemble(blocks, meshes, bones, file, findings)


def _block(record: MeshRecord, joint_of, bones: _Bones, offset: int, file: str,
           findings: Findings) -> dict:
    """One mesh's vertices (bind space), normals, UVs, influences and triangles."""
    place = f"mesh {record.name!r}"
    if record.dropped_faces:
        findings.warn("FBX_NON_TRIANGLE_FACES", f"{record.dropped_faces} point or line "
                      "faces have no triangles to draw", place)
    if record.skin_count > 1:
        findings.warn("FBX_SEVERAL_SKINS", f"{record.skin_count} skin deformers; the first "
                      "is used", place)
    positions, normals = record.positions, record.normals
    if record.clusters:
        indices, weights = _influences(record, joint_of, bones, file, findings)
    else:  # moves rigidly with its node: vertices in node space, identity inverse bind
        positions, normals = _to_node_space(record)
        bone = bones.add(joint_of[record.node], np.eye(4))
        indices = np.full((len(positions), 1), bone, np.int32)
        weights = np.ones((len(positions), 1))
    return {"vertices": positions, "normals": normals, "uv": record.uv, "indices": indices,
            "weights": weights, "faces": record.triangles + offset,
            "triangle_material": record.triangle_material}


def _to_node_space(record: MeshRecord):
    linear = record.geometry_to_node[:3, :3]
    positions = record.positions @ linear.T + record.geometry_to_node[:3, 3]
    normals = record.normals
    if normals is not None and not np.allclose(linear, np.eye(3)):
        normals = normals @ np.linalg.inv(linear)  # the inverse transpose, row vectors
        normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-300)
    return positions, normals


def _influences(record: MeshRecord, joint_of, bones: _Bones, file: str, findings: Findings):
    """Clusters -> (indices (V, K), weights (V, K)) with K the most influences any
    control point has; control points no cluster weighs move with the mesh node."""
    count = len(record.positions)
    rows, slots, weights = [], [], []
    for cluster in record.clusters:
        place = f"mesh {record.name!r} cluster {cluster.name!r}"
        if cluster.bone not in joint_of:
            raise SkincliError("skin cluster names no bone node", file, place,
                               "FBX_CLUSTER_NO_BONE")
        if len(cluster.vertices) != len(cluster.weights):
            raise SkincliError(f"{len(cluster.vertices)} control point indices but "
                               f"{len(cluster.weights)} weights", file, place, "FBX_INVALID")
        bad = (cluster.vertices < 0) | (cluster.vertices >= count)
        if bad.any():
            raise SkincliError(f"weighs control point {cluster.vertices[bad][0]}, but the "
                               f"mesh has {count}", file, place, "FBX_CLUSTER_VERTEX_OOB")
        bone = bones.add(joint_of[cluster.bone], cluster.geometry_to_bone)
        used = cluster.weights != 0
        rows.append(cluster.vertices[used])
        slots.append(np.full(int(used.sum()), bone))
        weights.append(cluster.weights[used])
    rows, slots, weights = map(np.concatenate, (rows, slots, weights))
    unweighted = np.setdiff1d(np.arange(count), rows)
    if len(unweighted):
        findings.warn("FBX_UNWEIGHTED_VERTICES", f"{len(unweighted)} control points have no "
                      f"skin weight (first: {unweighted[0]}); they move with the mesh node",
                      f"mesh {record.name!r}")
        bone = bones.add(joint_of[record.node], record.geometry_to_node)
        rows = np.concatenate([rows, unweighted])
        slots = np.concatenate([slots, np.full(len(unweighted), bone)])
        weights = np.concatenate([weights, np.ones(len(unweighted))])
    return _pack(rows, slots, weights, count, bones, file, findings, record.name)


def _pack(rows, slots, weights, count, bones, file, findings, mesh_name):
    """(vertex, bone, weight) triples -> (V, K) index and weight arrays, normalized."""
    order = np.argsort(rows, kind="stable")
    rows, slots, weights = rows[order], slots[order], weights[order]
    per_vertex = np.bincount(rows, minlength=count)
    width = max(int(per_vertex.max(initial=1)), 1)
    column = np.arange(len(rows)) - np.repeat(np.cumsum(per_vertex) - per_vertex, per_vertex)
    indices = np.zeros((count, width), np.int64)
    packed = np.zeros((count, width))
    indices[rows, column], packed[rows, column] = slots, weights
    return validate.skin_weights(indices, packed, len(bones.joints), file, findings,
                                 lambda v: f"mesh {mesh_name!r} control point {v}")


def _assemble(blocks: list[dict], meshes: list[MeshRecord], bones: _Bones, file: str,
              findings: Findings):
    vertices = np.concatenate([b["vertices"] for b in blocks])
    faces = np.concatenate([b["faces"] for b in blocks]).astype(np.int32)
    width = max(b["indices"].shape[1] for b in blocks)
    indices = np.concatenate([_pad(b["indices"], width) for b in blocks])
    weights = np.concatenate([_pad(b["weights"], width) for b in blocks])
    normals = _normals(blocks, vertices, faces)
    uv = None
    if any(b["uv"] is not None for b in blocks):
        uv = np.concatenate([b["uv"] if b["uv"] is not None else np.zeros((len(b["vertices"]), 2))
                             for b in blocks])
    faces, groups = _groups(blocks, faces, meshes, file, findings)
    mesh = Mesh(vertices, faces, normals, uv, None, groups, _morphs(meshes, blocks, findings))
    skin = Skin(indices.astype(np.int32), weights, np.array(bones.joints, np.int32),
                validate.inverse_bind_matrices(np.array(bones.inverse_bind), file,
                                               lambda b: f"bone {b}"))
    return mesh, skin


def _pad(values: np.ndarray, width: int) -> np.ndarray:
    extra = width - values.shape[1]
    return values if not extra else np.pad(values, ((0, 0), (0, extra)))


def _normals(blocks: list[dict], vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The file's normals; area-weighted ones for meshes that have none."""
    if all(b["normals"] is not None for b in blocks):
        return np.concatenate([b["normals"] for b in blocks])
    computed, parts, start = vertex_normals(vertices, faces), [], 0
    for b in blocks:
        stop = start + len(b["vertices"])
        parts.append(computed[start:stop] if b["normals"] is None else b["normals"])
        start = stop
    return np.concatenate(parts)


def _groups(blocks, faces, meshes: list[MeshRecord], file: str, findings: Findings):
    """Triangles ordered by (mesh, material), one MeshGroup per run; vertex order is
    untouched."""
    groups, ordered, start, textures = [], [], 0, {}
    for block, record in zip(blocks, meshes):
        count = len(block["faces"])
        material = block["triangle_material"]
        for m in np.unique(material) if count else []:
            chosen = np.flatnonzero(material == m) + start
            ordered.append(chosen)
            group = _group(record.materials[m] if record.materials else None, textures,
                           file, findings)
            group.start = sum(len(o) for o in ordered[:-1])
            group.stop = group.start + len(chosen)
            groups.append(group)
        start += count
    order = np.concatenate(ordered) if ordered else np.zeros(0, np.int64)
    return faces[order], groups


def _group(material: MaterialRecord | None, textures: dict, file: str,
           findings: Findings) -> MeshGroup:
    if material is None:
        return MeshGroup(0, 0)
    place = f"material {material.name!r}"
    if material.texture_problem:
        findings.warn("IMAGE_UNREADABLE", f"texture not drawn: {material.texture_problem}", place)
    texture = None
    if material.texture is not None:
        key = material.texture_name
        if key not in textures:
            textures[key] = _decode_image(material.texture, findings, place)
        texture = textures[key]
    return MeshGroup(0, 0, material.color, texture, material.name)


def _decode_image(encoded: bytes, findings: Findings, place: str) -> np.ndarray | None:
    """(H, W, 3|4) uint8, top row first; None with a warning when it cannot be decoded."""
    from ..images import decode_image

    try:
        return decode_image(encoded)
    except Exception as error:  # imageio raises many kinds for a bad image
        findings.warn("IMAGE_UNREADABLE", f"texture not drawn: cannot decode the image "
                      f"({type(error).__name__})", place)
        return None


# ---------------------------------------------------------------- morph targets


def _morphs(meshes: list[MeshRecord], blocks: list[dict], findings: Findings):
    """Every blend channel of every mesh as one MorphTargets over the whole Mesh (its
    full-weight shape; offsets in the mesh's bind space)."""
    targets, offset = [], 0
    for record, block in zip(meshes, blocks):
        linear = np.eye(3) if record.clusters else record.geometry_to_node[:3, :3]
        count = len(block["vertices"])
        for morph in record.morphs:
            place = f"mesh {record.name!r} blend shape {morph.name!r}"
            if morph.in_betweens:
                findings.warn("FBX_MORPH_IN_BETWEENS", f"{morph.in_betweens} in-between "
                              "shapes are not blended; the full shape is used", place)
            inside = (morph.vertices >= 0) & (morph.vertices < count)
            if not inside.all():
                findings.warn("FBX_MORPH_VERTEX_OOB", f"{int((~inside).sum())} offsets name "
                              f"control points past the mesh's {count}; dropped", place)
            normals = None if morph.normals is None else morph.normals[inside] @ linear.T
            targets.append((morph, morph.vertices[inside] + offset,
                            morph.positions[inside] @ linear.T, normals))
        offset += count
    if not targets:
        return None
    return _sparse_targets(targets)


def _sparse_targets(targets: list) -> MorphTargets:
    moved = np.unique(np.concatenate([vertices for _, vertices, _, _ in targets]))
    positions = np.zeros((len(targets), len(moved), 3))
    normals = np.zeros_like(positions) if any(t[3] is not None for t in targets) else None
    for m, (_, vertices, deltas, normal_deltas) in enumerate(targets):
        at = np.searchsorted(moved, vertices)
        np.add.at(positions[m], at, deltas)
        if normal_deltas is not None:
            np.add.at(normals[m], at, normal_deltas)
    return MorphTargets(moved, positions, normals, [t[0].name for t in targets],
                        np.array([t[0].default for t in targets]))
