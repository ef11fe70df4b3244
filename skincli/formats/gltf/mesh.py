"""The default scene's meshes and skins -> skincli's one Mesh and one Skin.

Primitives are gathered from the mesh nodes in node-index order (a mesh used by several
nodes once per node), then primitive order, then vertex order; primitives that share all
their attribute accessors share their vertices. A skinned node's primitives bind to its
skin's (joint, inverse bind matrix) bones, the node's own transform ignored as the spec
requires; an unskinned node's vertices bind with weight 1 to a bone on that node with an
identity inverse bind, so they move rigidly with it. All JOINTS_n / WEIGHTS_n sets are
kept (K = 4 per set, padded with zero weights across primitives). Triangle strips and
fans are unrolled; points and lines have no triangles (warned). Missing normals are
computed from the faces, every normal is made unit, RGB colours get alpha 1, and glTF's
v (down the image) becomes skincli's v = 0 at the bottom row (OBJ / OpenGL). Morph
targets become ``Mesh.morphs``, one run of targets per mesh node (:mod:`.morphs`).
"""

from __future__ import annotations

import numpy as np

from ... import validate
from ...model import Mesh, MeshGroup, Skin, vertex_normals
from .constants import (NORMALIZED_QUANTUM, PRIMITIVE_MODES, TRIANGLE_FAN, TRIANGLE_STRIP,
                        TRIANGLES)
from .document import _Document
from .materials import _material_group
from .morphs import MorphRecords, MorphSlots, block_key, target_offsets
from .scene import _SceneGraph, _skin_joint_nodes


class _Bones:
    """The bones of the one Skin: each skin's (joint, inverse bind) pairs, concatenated
    once per skin, and a weight-1 bone per rigidly moved node (identity inverse bind)."""

    def __init__(self):
        self.joints: list[int] = []
        self.inverse_bind: list[np.ndarray] = []
        self._skins: dict[int, tuple[int, int]] = {}
        self._rigid: dict[int, int] = {}

    def rigid(self, joint: int) -> tuple[int, int]:
        """-> (the bone, 1) that moves vertices rigidly with ``joint``."""
        if joint not in self._rigid:
            self._rigid[joint] = len(self.joints)
            self.joints.append(joint)
            self.inverse_bind.append(np.eye(4)[None])
        return self._rigid[joint], 1

    def skin(self, doc: _Document, index: int, scene: _SceneGraph) -> tuple[int, int]:
        """-> (first bone, bone count) of skin ``index``."""
        if index not in self._skins:
            place = f"skin {index}"
            skin = doc.entry("skins", index)
            joints = _skin_joint_nodes(doc, skin, len(doc.array("nodes")), place)
            ibm = doc.reference(skin, "inverseBindMatrices", "accessors", place, None)
            matrices = (np.repeat(np.eye(4)[None], len(joints), 0) if ibm is None else
                        _inverse_binds(doc, ibm, len(joints), place))
            self._skins[index] = (len(self.joints), len(joints))
            self.joints.extend(scene.joint_of[j] for j in joints)
            self.inverse_bind.append(matrices)
        return self._skins[index]


def _inverse_binds(doc: _Document, accessor: int, count: int, place: str) -> np.ndarray:
    """(count, 4, 4) inverse bind matrices; a last row other than (0, 0, 0, 1) is set so."""
    matrices = np.array(doc.accessor(accessor, "inverseBindMatrices", ("MAT4",),
                                     f"{place} inverseBindMatrices"))
    if len(matrices) < count:
        raise doc.error("INVALID_IBM_ACCESSOR_COUNT", f"{len(matrices)} inverse bind matrices "
                        f"for {count} joints", place)
    matrices = matrices[:count]
    if not np.allclose(matrices[:, 3], [0.0, 0.0, 0.0, 1.0], atol=1e-6):
        doc.findings.warn("ACCESSOR_INVALID_IBM", "an inverse bind matrix's last row is not "
                          "(0, 0, 0, 1); it is set so", place)
        matrices[:, 3] = [0.0, 0.0, 0.0, 1.0]
    return validate.inverse_bind_matrices(matrices, str(doc.path), place)


class _MeshBuilder:
    """Vertex blocks and face groups gathered primitive by primitive."""

    def __init__(self, slots: MorphSlots):
        self.blocks: list[dict] = []  # vertices, normals, uv, colors, indices, weights
        self.faces: list[np.ndarray] = []
        self.groups: list[MeshGroup] = []
        self.morphs = MorphRecords(slots)
        self.vertex_count = 0
        self.face_count = 0

    def add_block(self, block: dict) -> int:
        """-> the index of the block's first vertex in the Mesh."""
        offset = self.vertex_count
        self.blocks.append(block)
        self.vertex_count += len(block["vertices"])
        return offset

    def add_faces(self, faces: np.ndarray, group: MeshGroup) -> None:
        group.start, group.stop = self.face_count, self.face_count + len(faces)
        self.faces.append(faces)
        self.groups.append(group)
        self.face_count += len(faces)


def _mesh_and_skin(doc: _Document, scene: _SceneGraph, slots: MorphSlots):
    """The one Mesh and Skin of every mesh node of the default scene (node-index order),
    or (None, None) when it has none; ``slots``: the nodes' morph target runs."""
    nodes = doc.array("nodes")
    bones, builder, textures = _Bones(), _MeshBuilder(slots), {}
    for n in sorted(n for n in scene.order if "mesh" in nodes[n]):
        _add_node_primitives(doc, scene, n, bones, builder, textures)
    if not builder.blocks:
        return None, None
    return _assemble(builder, bones)


def _add_node_primitives(doc: _Document, scene: _SceneGraph, n: int, bones: _Bones,
                         builder: _MeshBuilder, textures: dict) -> None:
    """Node ``n``'s mesh primitives: their vertices (once per set of attribute accessors
    and morph targets), morph offsets, faces and material groups, bound to the node's
    skin or rigidly to the node."""
    nodes = doc.array("nodes")
    place = f"node {n}"
    mesh_index = doc.reference(nodes[n], "mesh", "meshes", place)
    skin_index = doc.reference(nodes[n], "skin", "skins", place, None)
    shared: dict[str, tuple[int, int]] = {}  # attributes -> (vertex offset, count)
    primitives = doc.field(doc.entry("meshes", mesh_index), "primitives", "array",
                           f"mesh {mesh_index}")
    for p, primitive in enumerate(primitives):
        where = f"mesh {mesh_index} primitive {p}"
        if not isinstance(primitive, dict):
            raise doc.error("TYPE_MISMATCH", "primitive must be an object", where)
        attributes = doc.field(primitive, "attributes", "object", where)
        skinned = _is_skinned(doc, skin_index, attributes, n, where)
        key = block_key(attributes, primitive)
        if key not in shared:
            first, count = (bones.skin(doc, skin_index, scene) if skinned
                            else bones.rigid(scene.joint_of[n]))
            block = _vertex_block(doc, attributes, skinned, count, where)
            block["indices"] = block["indices"] + first
            shared[key] = (builder.add_block(block), len(block["vertices"]))
            if n in builder.morphs.slots.runs:
                size = len(block["vertices"])
                builder.morphs.add(doc, f"mesh {mesh_index}", builder.morphs.slots.runs[n][0],
                                   shared[key][0], size, target_offsets(doc, primitive, size, where))
        offset, size = shared[key]
        faces = _faces(doc, primitive, size, where) + offset
        builder.add_faces(faces, _material_group(doc, primitive, where, textures))


def _is_skinned(doc: _Document, skin_index, attributes: dict, node: int, where: str) -> bool:
    """Whether a primitive binds to its node's skin; otherwise it moves rigidly with it."""
    if skin_index is not None and "JOINTS_0" not in attributes:
        doc.findings.warn("MESH_PRIMITIVE_NO_JOINTS", "skinned node's primitive has no "
                          "JOINTS_0; drawn rigidly with the node", where)
    elif skin_index is None and "JOINTS_0" in attributes:
        doc.findings.warn("NODE_SKINNED_MESH_WITHOUT_SKIN", f"node {node} has no skin; its "
                          "JOINTS/WEIGHTS are ignored and it moves rigidly", where)
    return skin_index is not None and "JOINTS_0" in attributes


def _vertex_block(doc: _Document, attributes: dict, skinned: bool, bone_count: int,
                  where: str) -> dict:
    """One primitive's vertex attributes, checked to agree in count."""
    def attribute(name, use, types, decode=True):
        index = doc.reference(attributes, name, "accessors", where, None)
        return None if index is None else doc.accessor(index, use, types, f"{where} {name}",
                                                       decode)

    vertices = attribute("POSITION", "POSITION", ("VEC3",))
    if vertices is None:
        raise doc.error("MESH_PRIMITIVE_NO_POSITION", "primitive has no POSITION attribute", where)
    block = {"vertices": vertices, "normals": attribute("NORMAL", "NORMAL", ("VEC3",)),
             "uv": attribute("TEXCOORD_0", "TEXCOORD", ("VEC2",)),
             "colors": attribute("COLOR_0", "COLOR", ("VEC3", "VEC4"))}
    if skinned:
        block["indices"], block["weights"] = _influences(doc, attributes, bone_count, where)
    else:
        block["indices"] = np.zeros((len(vertices), 1), np.int32)
        block["weights"] = np.ones((len(vertices), 1))
    for name, values in block.items():
        if values is not None and len(values) != len(vertices):
            raise doc.error("MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT", f"{name} has {len(values)} "
                            f"elements, POSITION has {len(vertices)}", where)
    return block


def _influences(doc: _Document, attributes: dict, bone_count: int, where: str):
    """All JOINTS_n / WEIGHTS_n sets -> indices (V, 4 * sets) int32, weights (V, 4 * sets)
    summing to 1 per vertex."""
    joint_sets, weight_sets, tolerance = [], [], 2e-3
    while f"JOINTS_{len(joint_sets)}" in attributes:
        n = len(joint_sets)
        if f"WEIGHTS_{n}" not in attributes:
            raise doc.error("MESH_PRIMITIVE_JOINTS_WITHOUT_WEIGHTS", f"JOINTS_{n} has no "
                            f"WEIGHTS_{n}", where)
        joint_index = doc.reference(attributes, f"JOINTS_{n}", "accessors", where)
        weight_index = doc.reference(attributes, f"WEIGHTS_{n}", "accessors", where)
        joint_sets.append(doc.accessor(joint_index, "JOINTS", ("VEC4",), f"{where} JOINTS_{n}",
                                       decode=False))
        weight_sets.append(doc.accessor(weight_index, "WEIGHTS", ("VEC4",),
                                        f"{where} WEIGHTS_{n}"))
        # Quantized weights sum to 1 only to within their rounding.
        component = doc.entry("accessors", weight_index).get("componentType")
        tolerance = max(tolerance, 2 * NORMALIZED_QUANTUM.get(component, 0.0))
    if any(len(s) != len(joint_sets[0]) for s in joint_sets + weight_sets):
        raise doc.error("MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT", "JOINTS_n / WEIGHTS_n counts "
                        "differ", where)
    indices = np.concatenate(joint_sets, axis=1).astype(np.int64)
    weights = np.concatenate(weight_sets, axis=1)
    return validate.skin_weights(indices, weights, bone_count, str(doc.path), doc.findings, where,
                                 tolerance * indices.shape[1] / 4, unused_may_be_out_of_range=True)


def _faces(doc: _Document, primitive: dict, vertex_count: int, where: str) -> np.ndarray:
    """(T, 3) triangles of a primitive (strips and fans unrolled; points and lines have none)."""
    mode = doc.field(primitive, "mode", "int", where, TRIANGLES)
    index = doc.reference(primitive, "indices", "accessors", where, None)
    if index is None:
        corners = np.arange(vertex_count, dtype=np.int64)
    else:
        corners = doc.accessor(index, "indices", ("SCALAR",), f"{where} indices",
                               decode=False)[:, 0].astype(np.int64)
        if corners.size and corners.max() >= vertex_count:
            bad = int(np.flatnonzero(corners >= vertex_count)[0])
            raise doc.error("ACCESSOR_INDEX_OOB", f"index {bad} is {corners[bad]}, but the "
                            f"primitive has {vertex_count} vertices", f"accessor {index}")
    if mode == TRIANGLES:
        if len(corners) % 3:
            doc.findings.warn("MESH_PRIMITIVE_INCOMPATIBLE_MODE", f"{len(corners)} indices are not "
                              "a multiple of 3; the rest is dropped", where)
        return corners[: len(corners) // 3 * 3].reshape(-1, 3)
    if mode in (TRIANGLE_STRIP, TRIANGLE_FAN) and len(corners) >= 3:
        i = np.arange(len(corners) - 2)
        if mode == TRIANGLE_STRIP:  # every other triangle flips to keep the winding
            return np.stack([corners[i], corners[i + 1 + i % 2], corners[i + 2 - i % 2]], 1)
        return np.stack([corners[i + 1], corners[i + 2], np.full_like(i, corners[0])], 1)
    if mode not in PRIMITIVE_MODES:
        raise doc.error("VALUE_NOT_IN_LIST", f"unknown primitive mode {mode}", where)
    doc.findings.warn("MESH_PRIMITIVE_NOT_TRIANGLES", f"mode {mode} (points or lines) has no "
                      "triangles to draw", where)
    return np.zeros((0, 3), np.int64)


def _assemble(builder: _MeshBuilder, bones: _Bones):
    """The gathered blocks as one Mesh and one Skin."""
    blocks = builder.blocks
    vertices = np.concatenate([b["vertices"] for b in blocks])
    faces = np.concatenate(builder.faces).astype(np.int32)
    width = max(b["indices"].shape[1] for b in blocks)
    indices = np.concatenate([_pad(b["indices"], width, 0) for b in blocks])
    weights = np.concatenate([_pad(b["weights"], width, 0.0) for b in blocks])
    normals = _unit_normals(blocks, vertices, faces)
    uv = _optional(blocks, "uv", 2, 0.0)
    if uv is not None:
        uv[:, 1] = 1.0 - uv[:, 1]  # glTF's v runs down the image; skincli's runs up (OBJ)
    colors = _optional(blocks, "colors", 4, 1.0)
    mesh = Mesh(vertices, faces, normals, uv, colors, builder.groups, builder.morphs.targets())
    skin = Skin(indices, weights, np.array(bones.joints, np.int32),
                np.concatenate(bones.inverse_bind))
    return mesh, skin


def _unit_normals(blocks: list[dict], vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(V, 3) unit normals: each block's own, or computed from the faces where it has
    none (a zero normal stays zero)."""
    computed = None
    if any(b["normals"] is None for b in blocks):
        computed = vertex_normals(vertices, faces)
    normal_parts, start = [], 0
    for b in blocks:
        stop = start + len(b["vertices"])
        normal_parts.append(computed[start:stop] if b["normals"] is None else b["normals"])
        start = stop
    normals = np.concatenate(normal_parts)
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return normals / np.where(length > 0, length, 1.0)


def _pad(values: np.ndarray, width: int, fill) -> np.ndarray:
    extra = width - values.shape[1]
    return values if not extra else np.pad(values, ((0, 0), (0, extra)), constant_values=fill)


def _optional(blocks: list[dict], key: str, width: int, fill: float):
    """One attribute over all blocks, or None when no block has it; blocks without it
    (and RGB colours' alpha) are filled with ``fill``."""
    if all(b[key] is None for b in blocks):
        return None
    parts = []
    for b in blocks:
        part = np.full((len(b["vertices"]), width), fill)
        if b[key] is not None:
            part[:, : b[key].shape[1]] = b[key]
        parts.append(part)
    return np.concatenate(parts)
