"""The default scene's node graph -> skincli's Skeleton.

Every node of the default scene (joint or not) becomes a joint, parents first: in
node-index order when the file's order already puts parents first (then joint j is
node j), else depth first from the scene's roots. The joints of a skinned mesh node's
skin are included even when they hang outside the scene (their roots are added). A file
without scenes uses every root node. A node with two parents, a cycle, or a scene root
that has a parent is an error. Names come from ``node.name`` or ``node<i>``; a repeated
name gets ``.<i>`` appended. The rest pose is the node's TRS, or its ``matrix``
decomposed into T R S (shear and projective rows warned about and dropped).
"""

from __future__ import annotations

import numpy as np

from ... import quat, validate
from ...model import Skeleton
from .document import _Document, _is_int, _short


class _SceneGraph:
    """The default scene's nodes in skeleton order. order: node indices, parents
    first; joint_of: node index -> joint index; parents (J,) int32."""

    def __init__(self, order: list[int], parent_of: dict[int, int]):
        self.order = order
        self.joint_of = {node: j for j, node in enumerate(order)}
        self.parents = np.array([self.joint_of.get(parent_of.get(n, -1), -1) for n in order],
                                np.int32)


def _scene_graph(doc: _Document) -> _SceneGraph:
    nodes = doc.array("nodes")
    children, parent_of = _node_children(doc, nodes)
    roots = _scene_roots(doc, parent_of, len(nodes))
    _add_roots_of_skin_joints(doc, nodes, roots, _reachable(roots, children), parent_of)
    order = _reachable(roots, children)
    if all(parent_of[n] < n for n in order if n in parent_of):
        order = sorted(order)  # already parents first: keep joint j = node j
    return _SceneGraph(order, parent_of)


def _add_roots_of_skin_joints(doc: _Document, nodes: list[dict], roots: list[int],
                              in_scene: list[int], parent_of: dict[int, int]) -> None:
    """Append to ``roots`` the root of every joint of the skins that the scene's mesh
    nodes use: a skin's joints must be drawn even when they hang outside the scene."""
    for skin_node in in_scene:
        if "skin" in nodes[skin_node] and "mesh" in nodes[skin_node]:
            index = doc.reference(nodes[skin_node], "skin", "skins", f"node {skin_node}")
            skin = doc.entry("skins", index)
            for joint in _skin_joint_nodes(doc, skin, len(nodes), f"skin {index}"):
                top = joint
                while top in parent_of:
                    top = parent_of[top]
                if top not in roots:
                    roots.append(top)


def _skin_joint_nodes(doc: _Document, skin: dict, node_count: int, place: str) -> list[int]:
    """A skin's ``joints``: a non-empty list of distinct node indices (the spec asks
    them unique: a vertex's joint index would name two bind matrices)."""
    joints = doc.field(skin, "joints", "array", place)
    if not joints:
        raise doc.error("INVALID_VALUE", "skin has no joints", place)
    for joint in joints:
        if not _is_int(joint) or not 0 <= joint < node_count:
            raise doc.error("UNRESOLVED_REFERENCE", f"joint {_short(joint)} is not a node index",
                            place)
    joints = [int(j) for j in joints]
    if len(set(joints)) < len(joints):
        second = next(k for k, j in enumerate(joints) if j in joints[:k])
        first = joints.index(joints[second])
        raise doc.error("DUPLICATE_ELEMENTS", f"joints list node {joints[second]} twice "
                        f"(entries {first} and {second})", place)
    return joints


def _node_children(doc: _Document, nodes: list[dict]):
    """-> (children lists, parent of each child); a node with two parents or a cycle is
    an error."""
    children, parent_of = [], {}
    for i, node in enumerate(nodes):
        place = f"node {i}"
        kids = doc.field(node, "children", "array", place, [])
        for child in kids:
            if not _is_int(child) or not 0 <= child < len(nodes):
                raise doc.error("UNRESOLVED_REFERENCE", f"child {_short(child)} is not a node "
                                f"index (0..{len(nodes) - 1})", place)
            child = int(child)
            if child in parent_of or child == i:
                raise doc.error("NODE_PARENT_OVERRIDE" if child != i else "NODE_LOOP",
                                f"node {child} has more than one parent", place)
            parent_of[child] = i
        children.append([int(c) for c in kids])
    parents = [parent_of.get(i, -1) for i in range(len(nodes))]
    validate.parents_first(parents, [f"node{i}" for i in range(len(nodes))], doc.path,
                           lambda i: f"node {i}", "NODE_LOOP", "node")
    return children, parent_of


def _scene_roots(doc: _Document, parent_of: dict, node_count: int) -> list[int]:
    scenes = doc.array("scenes")
    if not scenes:  # no scene: every root node
        return [i for i in range(node_count) if i not in parent_of]
    scene = doc.reference(doc.root, "scene", "scenes", "the JSON root", 0)
    place = f"scene {scene}"
    roots = []
    for node in doc.field(scenes[scene], "nodes", "array", place, []):
        if not _is_int(node) or not 0 <= node < node_count:
            raise doc.error("UNRESOLVED_REFERENCE", f"{_short(node)} is not a node index", place)
        if int(node) in parent_of:
            raise doc.error("SCENE_NON_ROOT_NODE", f"node {node} is listed as a root but has a "
                            "parent", place)
        if int(node) not in roots:
            roots.append(int(node))
    return roots


def _reachable(roots: list[int], children: list[list[int]]) -> list[int]:
    """Depth-first order (pre-order, children in listed order) of the trees at roots."""
    order, stack = [], list(reversed(roots))
    while stack:
        node = stack.pop()
        order.append(node)
        stack.extend(reversed(children[node]))
    return order


def _skeleton(doc: _Document, scene: _SceneGraph) -> Skeleton:
    nodes = doc.array("nodes")
    transforms = [_node_trs(doc, nodes[n], f"node {n}") for n in scene.order]
    translations = np.array([t for t, _, _ in transforms]).reshape(-1, 3)
    rotations = np.array([q for _, q, _ in transforms]).reshape(-1, 4)
    scales = np.array([s for _, _, s in transforms]).reshape(-1, 3)
    names = _unique_names([nodes[n].get("name") for n in scene.order], scene.order)
    has_scale = not np.all(scales == 1.0)
    return Skeleton(names, scene.parents, translations, rotations, scales if has_scale else None)


def _unique_names(given: list, node_indices: list[int]) -> list[str]:
    """node.name (or node<i>); a name met again gets ".<i>" so lookups stay unambiguous."""
    names, seen = [], set()
    for name, node in zip(given, node_indices):
        name = name if isinstance(name, str) and name else f"node{node}"
        if name in seen:
            name = f"{name}.{node}"
        seen.add(name)
        names.append(name)
    return names


def _node_trs(doc: _Document, node: dict, place: str):
    """-> (t (3,), unit q (4,), s (3,)) of a node's TRS or its decomposed matrix."""
    if "matrix" in node:
        if any(key in node for key in ("translation", "rotation", "scale")):
            doc.findings.warn("NODE_MATRIX_TRS", "has both matrix and TRS; the matrix is used",
                              place)
        matrix = np.array(doc.field(node, "matrix", 16, place), float).reshape(4, 4).T
        return _decompose(doc, matrix, place)
    t = doc.field(node, "translation", 3, place, [0.0, 0.0, 0.0])
    q = doc.field(node, "rotation", 4, place, [0.0, 0.0, 0.0, 1.0])
    s = doc.field(node, "scale", 3, place, [1.0, 1.0, 1.0])
    q = _unit_quaternions(doc, np.array([q], float), place, "NODE_ROTATION_NON_UNIT")[0]
    return np.array(t, float), q, np.array(s, float)


def _decompose(doc: _Document, matrix: np.ndarray, place: str):
    """T R S of a 4x4 matrix; a mirroring matrix gets a negative x scale. Shear or a
    projective row cannot be kept: warned."""
    linear = matrix[:3, :3]
    scale = np.linalg.norm(linear, axis=0)
    if np.linalg.det(linear) < 0:
        scale[0] = -scale[0]
    if np.any(scale == 0):
        rotation = np.array([0.0, 0.0, 0.0, 1.0])
    else:
        rotation = quat.from_matrix(linear / scale)
    rebuilt = quat.to_matrix(rotation) * scale
    tolerance = 1e-5 * max(1.0, float(np.abs(linear).max()))
    if (np.abs(rebuilt - linear).max() > tolerance
            or not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0])):
        doc.findings.warn("NODE_MATRIX_NON_TRS", "matrix has shear or a projective row, which "
                          "a T R S transform cannot hold; kept its nearest T R S", place)
    return matrix[:3, 3].copy(), rotation, scale


def _unit_quaternions(doc: _Document, q: np.ndarray, place: str, code: str,
                      tolerance: float = validate.QUATERNION_TOLERANCE) -> np.ndarray:
    """q (N, 4) normalized; a zero quaternion is an error, a non-unit one a warning."""
    return validate.unit_quaternions(q, str(doc.path), doc.findings, place, code,
                                     "key" if len(q) > 1 else "rotation", tolerance)
