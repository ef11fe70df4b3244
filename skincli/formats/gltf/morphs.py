"""glTF morph targets -> skincli's MorphTargets, and the slots that animations fill.

Every mesh node of the default scene whose mesh has targets gets its own run of target
slots in the one Mesh's MorphTargets, in node-index order (the order its vertices come
in): a mesh used by two nodes has two runs, each with that node's default weights and
animated by that node's ``weights`` channel. A run's default weights are ``node.weights``,
else ``mesh.weights``, else zeros (glTF 2.0, 3.7.2.2); its names ``mesh.extras.targetNames``,
else ``target<m>``. POSITION and NORMAL offsets are read (TANGENT offsets are not: skincli
draws no normal maps); sparse accessors and accessors without a bufferView (all zeros) are
the document's. Offsets are kept only for the vertices some target moves.

:func:`morph_slots` works from the JSON alone, before any vertex is read: it checks that
every primitive of a mesh has the same targets count and that the weights fit it. The
targets' offsets are then read one target at a time and only their moving rows kept:
targets x moved vertices beyond MAX_MORPH_VALUES is refused as soon as the rows read so
far reach it, before the (targets, vertices, 3) arrays are allocated.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field

import numpy as np

from ...model import MorphTargets
from .constants import MAX_MORPH_VALUES
from .document import _Document, _is_finite, _is_number, _short


@dataclass
class MorphSlots:
    """runs: mesh node -> (first slot, count) in the rig's targets; names and defaults
    (M,) of every slot."""

    runs: dict[int, tuple[int, int]] = field(default_factory=dict)
    names: list[str] = field(default_factory=list)
    defaults: list[float] = field(default_factory=list)

    @property
    def count(self) -> int:
        return len(self.names)


def morph_slots(doc: _Document, scene) -> MorphSlots:
    """The target slots of the default scene's mesh nodes (node-index order)."""
    nodes = doc.array("nodes")
    slots = MorphSlots()
    for n in sorted(n for n in scene.order if "mesh" in nodes[n]):
        mesh_index = doc.reference(nodes[n], "mesh", "meshes", f"node {n}")
        mesh = doc.entry("meshes", mesh_index)
        place = f"mesh {mesh_index}"
        count = _targets_count(doc, mesh, place)
        defaults = _default_weights(doc, nodes[n], mesh, count, n, place)
        if not count:
            continue
        slots.runs[n] = (slots.count, count)
        slots.names += _target_names(doc, mesh, count, place)
        slots.defaults += defaults
    return slots


def _primitives(doc: _Document, mesh: dict, place: str) -> list[dict]:
    primitives = doc.field(mesh, "primitives", "array", place)
    for p, primitive in enumerate(primitives):
        if not isinstance(primitive, dict):
            raise doc.error("TYPE_MISMATCH", "primitive must be an object", f"{place} primitive {p}")
    return primitives


def _targets(doc: _Document, primitive: dict, where: str) -> list[dict]:
    targets = doc.field(primitive, "targets", "array", where, [])
    for t, target in enumerate(targets):
        if not isinstance(target, dict):
            raise doc.error("TYPE_MISMATCH", f"morph target {t} must be an object, found "
                            f"{_short(target)}", where)
    return targets


def _targets_count(doc: _Document, mesh: dict, place: str) -> int:
    """The targets count every primitive of the mesh shares (the spec requires one)."""
    counts = [len(_targets(doc, primitive, f"{place} primitive {p}"))
              for p, primitive in enumerate(_primitives(doc, mesh, place))]
    if len(set(counts)) > 1:
        raise doc.error("MESH_PRIMITIVES_UNEQUAL_TARGETS_COUNT", "primitives have different "
                        f"numbers of morph targets ({', '.join(map(str, counts))})", place)
    return counts[0] if counts else 0


def _weights_list(doc: _Document, obj: dict, place: str):
    """obj["weights"] as a list of finite numbers, or None when absent."""
    weights = doc.field(obj, "weights", "array", place, None)
    if weights is not None and not all(_is_number(w) and _is_finite(w) for w in weights):
        raise doc.error("TYPE_MISMATCH", f"'weights' must hold finite numbers, found "
                        f"{_short(weights)}", place)
    return weights


def _default_weights(doc: _Document, node: dict, mesh: dict, count: int, n: int,
                     place: str) -> list[float]:
    """node.weights, else mesh.weights, else zeros; each must have one weight per target
    (weights of a mesh without targets weigh nothing: a warning)."""
    found = []
    for obj, where, code in ((node, f"node {n}", "NODE_WEIGHTS_INVALID"),
                             (mesh, place, "MESH_INVALID_WEIGHTS_COUNT")):
        weights = _weights_list(doc, obj, where)
        if weights is None:
            continue
        if not count:
            doc.findings.warn(code, f"has {len(weights)} morph weights but its mesh has no "
                              "morph targets; ignored", where)
        elif len(weights) != count:
            raise doc.error(code, f"{len(weights)} morph weights for {count} morph targets",
                            where)
        found.append([float(w) for w in weights])
    return found[0] if found else [0.0] * count


def _target_names(doc: _Document, mesh: dict, count: int, place: str) -> list[str]:
    """mesh.extras.targetNames (the convention of Blender's and three.js's exporters),
    else target<m>; a list that does not name every target is warned about and unused."""
    extras = mesh.get("extras")
    names = extras.get("targetNames") if isinstance(extras, dict) else None
    if names is None:
        return [f"target{m}" for m in range(count)]
    if not (isinstance(names, list) and len(names) == count
            and all(isinstance(name, str) for name in names)):
        doc.findings.warn("MESH_TARGET_NAMES_INVALID", f"extras.targetNames is not a list of "
                          f"{count} strings ({_short(names)}); targets are numbered instead",
                          place)
        return [f"target{m}" for m in range(count)]
    return list(names)


def block_key(attributes: dict, primitive: dict) -> str:
    """What makes primitives share their vertices: the same attribute accessors and the
    same morph targets."""
    return json.dumps([attributes, primitive.get("targets", [])], sort_keys=True)


def target_offsets(doc: _Document, primitive: dict, vertex_count: int, where: str):
    """(position offsets (V, 3) or None, normal offsets (V, 3) or None) of each target of
    a primitive of ``vertex_count`` vertices, one target at a time. The arrays are not
    kept in the document's accessor cache: the caller keeps only the rows that move."""
    for t, target in enumerate(_targets(doc, primitive, where)):
        pair = []
        for name, use in (("POSITION", "TARGET_POSITION"), ("NORMAL", "TARGET_NORMAL")):
            index = doc.reference(target, name, "accessors", f"{where} target {t}", None)
            values = None if index is None else doc.accessor(
                index, use, ("VEC3",), f"{where} target {t} {name}", cache=False)
            if values is not None and len(values) != vertex_count:
                raise doc.error("MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT", f"target {t} {name} "
                                f"has {len(values)} elements, POSITION has {vertex_count}", where)
            pair.append(values)
        yield tuple(pair)


class MorphRecords:
    """The moved rows of every target of every vertex block, gathered while the mesh is
    built: (slot, mesh vertex indices, position offsets, normal offsets or None)."""

    def __init__(self, slots: MorphSlots):
        self.slots = slots
        self.records: list[tuple[int, np.ndarray, np.ndarray, np.ndarray | None]] = []
        self.moved_count = 0  # distinct vertices moved so far (blocks are disjoint)

    def add(self, doc: _Document, place: str, first_slot: int, vertex_offset: int,
            vertex_count: int, offsets) -> None:
        """A block's targets (``offsets`` from :func:`target_offsets`), kept sparse;
        refused once targets x moved vertices passes MAX_MORPH_VALUES."""
        moved_in_block = np.zeros(vertex_count, bool)
        for m, (positions, normals) in enumerate(offsets):
            moved = np.zeros(vertex_count, bool)
            for values in (positions, normals):
                if values is not None:
                    moved |= np.any(values != 0, axis=1)
            moved_in_block |= moved
            union = self.moved_count + int(moved_in_block.sum())
            if self.slots.count * union > MAX_MORPH_VALUES:
                raise doc.error("FILE_SIZE_LIMIT", f"{self.slots.count} morph targets x "
                                f"{union} or more vertices they move is too large to be real "
                                f"(at most {MAX_MORPH_VALUES} offsets)", place)
            rows = np.flatnonzero(moved)
            deltas = np.zeros((len(rows), 3)) if positions is None else positions[rows]
            self.records.append((first_slot + m, rows + vertex_offset, deltas,
                                 None if normals is None else normals[rows]))
        self.moved_count += int(moved_in_block.sum())

    def targets(self) -> MorphTargets | None:
        """One MorphTargets over every vertex some target moves, or None without targets."""
        slots = self.slots
        if not slots.count:
            return None
        parts = [vertices for _, vertices, _, _ in self.records]
        moved = np.unique(np.concatenate(parts)) if parts else np.zeros(0, np.int64)
        positions = np.zeros((slots.count, len(moved), 3))
        with_normals = any(normals is not None for *_, normals in self.records)
        normals = np.zeros_like(positions) if with_normals else None
        for slot, vertices, deltas, normal_deltas in self.records:
            at = np.searchsorted(moved, vertices)
            positions[slot, at] = deltas
            if normal_deltas is not None:
                normals[slot, at] = normal_deltas
        return MorphTargets(moved, positions, normals, list(slots.names),
                            np.array(slots.defaults, float))
