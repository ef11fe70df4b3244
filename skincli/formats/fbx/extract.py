"""Everything the reader needs from a ufbx scene, copied into numpy arrays and plain
values (records) while the scene is open; nothing here outlives :func:`extract`'s
call, and nothing after it touches ufbx. ufbx's own conventions are kept in the
records: quaternions are (x, y, z, w) as skincli's, matrices come as 4 columns.

Wrapper access goes through ``scene.Access`` (``a.item`` / ``a.attr``) wherever the
result may be an element: see ``skincli/formats/fbx/scene.py`` for why.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

NO_INDEX = 0xFFFFFFFF  # ufbx's "no vertex" in index lists


@dataclass
class NodeRecord:
    name: str
    parent: int  # index into the scene's nodes, -1 for the scene root itself
    translation: np.ndarray
    rotation: np.ndarray  # (x, y, z, w)
    scale: np.ndarray


@dataclass
class ClusterRecord:
    name: str
    bone: int  # node index, -1 when the cluster names no node
    vertices: np.ndarray
    weights: np.ndarray
    geometry_to_bone: np.ndarray  # 4x4: the inverse bind matrix


@dataclass
class MorphRecord:
    name: str
    default: float  # DeformPercent / 100
    vertices: np.ndarray
    positions: np.ndarray
    normals: np.ndarray | None
    in_betweens: int  # shapes beyond the full one, which skincli cannot blend
    element_id: int


@dataclass
class MaterialRecord:
    name: str
    color: tuple[float, float, float, float]
    texture: bytes | None = None  # the encoded image, embedded or found beside the file
    texture_name: str = ""
    texture_problem: str = ""


@dataclass
class MeshRecord:
    node: int
    node_name: str
    name: str
    positions: np.ndarray  # (V, 3) control points in file order
    triangles: np.ndarray  # (T, 3) control point indices, polygons fanned
    triangle_material: np.ndarray  # (T,) index into materials
    normals: np.ndarray | None  # (V, 3): mean of each control point's corner normals
    uv: np.ndarray | None  # (V, 2): each control point's first corner's UV
    geometry_to_node: np.ndarray
    materials: list[MaterialRecord] = field(default_factory=list)
    clusters: list[ClusterRecord] = field(default_factory=list)
    skin_count: int = 0
    morphs: list[MorphRecord] = field(default_factory=list)
    dropped_faces: int = 0  # points and lines: no triangles


@dataclass
class Track:
    times: np.ndarray
    values: np.ndarray


@dataclass
class StackRecord:
    name: str
    begin: float
    end: float
    keyed: bool  # any curve of it has a key
    samples_per_interval: int = 1
    translation: dict[int, Track] = field(default_factory=dict)  # by node index
    rotation: dict[int, Track] = field(default_factory=dict)
    scale: dict[int, Track] = field(default_factory=dict)
    morph_weights: dict[int, Track] = field(default_factory=dict)  # (T, 1), by channel element id


@dataclass
class SceneRecord:
    metadata: dict
    warnings: list[str]
    fps: float
    nodes: list[NodeRecord]
    meshes: list[MeshRecord]
    stacks: list[StackRecord]


def extract(ufbx, scene, a, folder, samples_per_interval) -> SceneRecord:
    """The whole scene as records. ``folder``: where external textures may be found;
    ``samples_per_interval(intervals)``: evaluations of the curves per key interval of
    a stack with that many intervals in all (see animation.py)."""
    settings = a.attr(scene, "settings")
    fps = float(settings.frames_per_second) or 30.0
    nodes = a.items(a.attr(scene, "nodes"))
    records = [_node(a, node) for node in nodes]
    meshes = [_mesh(ufbx, a, node, i, folder) for i, node in enumerate(nodes)
              if a.attr(node, "mesh") is not None]
    stacks = [_stack(ufbx, a, stack, nodes, samples_per_interval)
              for stack in a.items(a.attr(scene, "anim_stacks"))]
    return SceneRecord(_metadata(ufbx, scene, a, fps), _warnings(a, scene), fps, records,
                       meshes, stacks)


# ---------------------------------------------------------------- file and nodes


_AXES = {0: "+X", 1: "-X", 2: "+Y", 3: "-Y", 4: "+Z", 5: "-Z"}
_UNITS = {0.01: "cm", 1.0: "m", 0.001: "mm", 0.1: "dm", 1000.0: "km", 0.0254: "in",
          0.3048: "ft", 0.9144: "yd"}


def _metadata(ufbx, scene, a, fps: float) -> dict:
    info, settings = a.attr(scene, "metadata"), a.attr(scene, "settings")
    version = int(info.version)
    axes = settings.axes
    unit = float(settings.unit_meters)
    application = a.attr(info, "original_application")
    factor = ufbx.find_prop(a.attr(settings, "props"), "UnitScaleFactor")
    found = {
        "format": f"FBX {version // 1000}.{version % 1000 // 100} "
                  f"{'ASCII' if info.ascii else 'binary'}",
        "version": version, "creator": info.creator,
        "application": " ".join(p for p in (application.vendor, application.name,
                                             application.version) if p),
        "unit": _UNITS.get(round(unit, 6), f"{unit:g} m"), "unit_meters": unit,
        "unit_scale_factor": float(factor.value_vec4.x) if factor is not None else unit * 100,
        "up": _AXES.get(int(axes.up), "?"), "front": _AXES.get(int(axes.front), "?"),
        "right": _AXES.get(int(axes.right), "?"), "fps": fps,
    }
    return {key: value for key, value in found.items() if value not in ("", None)}


def _warnings(a, scene) -> list[str]:
    found = a.items(a.attr(a.attr(scene, "metadata"), "warnings"))
    return [f"{w.description}" + (f" ({w.count} times)" if w.count > 1 else "") for w in found]


def _node(a, node) -> NodeRecord:
    parent = a.attr(node, "parent")
    local = node.local_transform
    return NodeRecord(node.name, -1 if parent is None else int(parent.typed_id),
                      np.array(local.translation, float), np.array(local.rotation, float),
                      np.array(local.scale, float))


def matrix(m) -> np.ndarray:
    """ufbx's 4 columns -> a 4x4 numpy matrix (column vectors, last row 0 0 0 1)."""
    out = np.eye(4)
    out[:3, :4] = np.array(m, float).T
    return out


# ---------------------------------------------------------------- meshes


def _mesh(ufbx, a, node, index: int, folder) -> MeshRecord:
    mesh = a.attr(node, "mesh")
    positions = a.array(mesh, "vertices", float).reshape(-1, 3)
    corners = a.array(mesh, "vertex_indices", np.int64)
    faces = a.array(mesh, "faces", np.int64).reshape(-1, 2)
    triangles, face_of, dropped = _fan(faces)
    face_material = a.array(mesh, "face_material", np.int64)
    materials = [_material(a, m, folder) for m in a.items(a.attr(mesh, "materials"))]
    if len(face_material) != len(faces) or not materials:
        face_material = np.zeros(len(faces), np.int64)
    triangle_material = np.minimum(face_material[face_of], max(len(materials) - 1, 0))
    first_corner = a.array(mesh, "vertex_first_index", np.int64)
    record = MeshRecord(index, node.name, mesh.name, positions, corners[triangles],
                        triangle_material, _normals(a, mesh, corners, len(positions)),
                        _uv(a, mesh, first_corner), matrix(node.geometry_to_node), materials,
                        dropped_faces=dropped)
    skins = a.items(a.attr(mesh, "skin_deformers"))
    record.skin_count = len(skins)
    if skins:
        record.clusters = [_cluster(a, c) for c in a.items(a.attr(skins[0], "clusters"))]
    for blend in a.items(a.attr(mesh, "blend_deformers")):
        record.morphs.extend(_morph(a, channel) for channel in a.items(a.attr(blend, "channels")))
    return record


def _fan(faces: np.ndarray):
    """FBX polygons (first corner, corner count) -> (triangles (T, 3) of corner indices,
    the face of each triangle, the number of faces with under 3 corners). A polygon of n
    corners becomes the fan (c0, c_i, c_i+1), i = 1..n-2."""
    begin, count = faces[:, 0], faces[:, 1]
    fans = np.maximum(count - 2, 0)
    face_of = np.repeat(np.arange(len(faces)), fans)
    step = np.arange(len(face_of)) - np.repeat(np.cumsum(fans) - fans, fans) + 1
    first = begin[face_of]
    triangles = np.stack([first, first + step, first + step + 1], axis=1)
    return triangles, face_of, int(np.sum(count < 3))


def _normals(a, mesh, corners: np.ndarray, vertex_count: int) -> np.ndarray | None:
    """One normal per control point: the normalized mean of its corners' normals (a
    control point on a hard edge gets the smooth normal; its position is never split)."""
    attribute = a.attr(mesh, "vertex_normal")
    if not attribute.exists:
        return None
    values = a.array(attribute, "values", float).reshape(-1, 3)
    indices = a.array(attribute, "indices", np.int64)
    corner_normals = values[np.minimum(indices, len(values) - 1)]
    total = np.stack([np.bincount(corners, corner_normals[:, k], vertex_count)
                      for k in range(3)], axis=1)
    length = np.linalg.norm(total, axis=1, keepdims=True)
    return total / np.where(length > 0, length, 1.0)


def _uv(a, mesh, first_corner: np.ndarray) -> np.ndarray | None:
    """One UV per control point: that of its first corner in polygon order (averaging
    across a UV seam would be wrong); unused control points get (0, 0)."""
    attribute = a.attr(mesh, "vertex_uv")
    if not attribute.exists:
        return None
    values = a.array(attribute, "values", float).reshape(-1, 2)
    indices = a.array(attribute, "indices", np.int64)
    used = first_corner != NO_INDEX
    uv = np.zeros((len(first_corner), 2))
    uv[used] = values[np.minimum(indices[first_corner[used]], len(values) - 1)]
    return uv


def _cluster(a, cluster) -> ClusterRecord:
    bone = a.attr(cluster, "bone_node")
    return ClusterRecord(cluster.name, -1 if bone is None else int(bone.typed_id),
                         a.array(cluster, "vertices", np.int64),
                         a.array(cluster, "weights", float),
                         matrix(cluster.geometry_to_bone))


def _morph(a, channel) -> MorphRecord:
    shape = a.attr(channel, "target_shape")
    in_betweens = max(len(a.attr(channel, "keyframes")) - 1, 0)
    if shape is None:
        empty = np.zeros((0, 3))
        return MorphRecord(channel.name, float(channel.weight), np.zeros(0, np.int64), empty,
                           None, in_betweens, int(channel.element_id))
    vertices = a.array(shape, "offset_vertices", np.int64)
    positions = a.array(shape, "position_offsets", float).reshape(-1, 3)
    normals = a.array(shape, "normal_offsets", float).reshape(-1, 3)
    weights = a.array(shape, "offset_weights", float)
    count = min(len(vertices), len(positions))
    vertices, positions = vertices[:count], positions[:count]
    if len(weights) >= count:  # per-vertex weights scale the offsets, as ufbx does
        positions = positions * weights[:count, None]
    has_normals = len(normals) >= count and np.any(normals[:count] != 0)
    if has_normals:
        normals = normals[:count] * (weights[:count, None] if len(weights) >= count else 1.0)
    return MorphRecord(channel.name, float(channel.weight), vertices, positions,
                       normals if has_normals else None, in_betweens, int(channel.element_id))


def _material(a, material, folder) -> MaterialRecord:
    """Base colour (DiffuseColor, as Blender's importer reads it) and diffuse texture."""
    base = a.attr(a.attr(material, "pbr"), "base_color")
    value = base.value_vec4
    opacity = a.attr(a.attr(material, "pbr"), "opacity")
    alpha = float(opacity.value_vec4.x) if opacity.has_value else 1.0
    record = MaterialRecord(material.name, (float(value.x), float(value.y), float(value.z),
                                            alpha if 0.0 < alpha <= 1.0 else 1.0))
    texture = a.attr(base, "texture") or a.attr(a.attr(a.attr(material, "fbx"),
                                                       "diffuse_color"), "texture")
    if texture is not None:
        _texture_bytes(texture, record, folder)
    return record


def _texture_bytes(texture, record: MaterialRecord, folder) -> None:
    """The texture's image: embedded content, else a file of its name inside the FBX's
    folder (the path written in the file is the author's machine's, never followed)."""
    record.texture_name = texture.relative_filename or texture.filename or texture.name
    content = texture.content
    if content:
        record.texture = bytes(content)
        return
    names = [n.replace("\\", "/") for n in (texture.relative_filename, texture.filename) if n]
    for name in names:
        for candidate in (folder / name, folder / name.rsplit("/", 1)[-1]):
            try:
                if candidate.resolve().is_relative_to(folder.resolve()) and candidate.is_file():
                    record.texture = candidate.read_bytes()
                    return
            except OSError:
                continue
    record.texture_problem = f"texture {record.texture_name!r} is neither embedded nor in {folder}"


# ---------------------------------------------------------------- animation


def _stack(ufbx, a, stack, nodes: list, samples_per_interval) -> StackRecord:
    """A stack's node transforms and blend weights as ufbx evaluates them: at every key
    of their curves and at ``n - 1`` evenly spaced times inside each key interval."""
    record = StackRecord(stack.name, float(stack.time_begin), float(stack.time_end), False)
    keys = _animated_keys(ufbx, a, stack)
    record.keyed = any(len(k.times) for k in keys.values())
    if not record.keyed:
        return record
    intervals = sum(max(len(k.times) - 1, 1) for k in keys.values())
    record.samples_per_interval = samples_per_interval(intervals)
    anim = a.attr(stack, "anim")
    for (kind, element), found in keys.items():
        times = found.sample_times(record.begin, record.end, record.samples_per_interval)
        if kind == "node":
            node = nodes[element]
            rows = np.array([[*r.translation, *r.rotation, *r.scale] for r in
                             (ufbx.evaluate_transform(anim, node, t) for t in times.tolist())])
            record.translation[element] = _track(times, rows[:, 0:3])
            record.rotation[element] = _track(times, rows[:, 3:7])
            record.scale[element] = _track(times, rows[:, 7:10])
        else:
            weights = [ufbx.evaluate_blend_weight(anim, found.element, t) for t in times.tolist()]
            record.morph_weights[element] = Track(times, np.array(weights, float)[:, None])
    return record


def _track(times: np.ndarray, values: np.ndarray) -> Track:
    """A channel's samples; one sample when they are all the same (a bone whose
    rotation is keyed keeps its translation), so the clip copies it instead of
    interpolating."""
    if len(values) and np.all(values == values[:1]):
        return Track(times[:1], values[:1])
    return Track(times, values)


class _Keys:
    """The key times of every curve animating one node (or blend channel), and those
    after which a curve holds its value (constant interpolation: a step, not a curve)."""

    def __init__(self, element):
        self.element = element
        self.parts: list[np.ndarray] = []
        self.steps: list[np.ndarray] = []

    @property
    def times(self) -> np.ndarray:
        return np.unique(np.concatenate(self.parts)) if self.parts else np.zeros(0)

    def sample_times(self, begin: float, end: float, n: int) -> np.ndarray:
        """Keys, n - 1 evenly spaced times inside each key interval, the stack's ends,
        and a time just before each step, so that the step stays (almost) sharp."""
        keys = self.times
        a, b = keys[:-1], keys[1:]
        inside = (a[:, None] + (b - a)[:, None] * (np.arange(1, n) / n)).ravel()
        steps = np.concatenate(self.steps) if self.steps else np.zeros(0)
        near = np.searchsorted(keys, steps, side="right")
        step_ends = keys[np.minimum(near, len(keys) - 1)]
        before_step = step_ends - np.minimum(1e-4, (step_ends - steps) * 1e-3)
        times = np.unique(np.concatenate([keys, inside, before_step[before_step > steps],
                                          [begin, end]]))
        return times[np.isfinite(times)]


_TRANSFORM_PROPS = {"Lcl Translation", "Lcl Rotation", "Lcl Scaling", "PreRotation",
                    "PostRotation", "RotationOffset", "ScalingOffset", "RotationPivot",
                    "ScalingPivot", "RotationOrder"}


def _animated_keys(ufbx, a, stack) -> dict[tuple[str, int], _Keys]:
    """{("node", node index) | ("morph", channel element id): its curves' keys}."""
    found: dict[tuple[str, int], _Keys] = {}
    for layer in a.items(a.attr(stack, "layers")):
        for prop in a.items(a.attr(layer, "anim_props")):
            element = a.attr(prop, "element")
            if isinstance(element, ufbx.Node) and prop.prop_name in _TRANSFORM_PROPS:
                key = ("node", int(element.typed_id))
            elif isinstance(element, ufbx.BlendChannel) and prop.prop_name == "DeformPercent":
                key = ("morph", int(element.element_id))
            else:
                continue
            keys = found.setdefault(key, _Keys(element))
            value = a.attr(prop, "anim_value")
            for curve in a.items(a.attr(value, "curves")):
                if curve is not None:
                    _add_curve(keys, a.attr(curve, "keyframes"))
    return found


def _add_curve(keys: _Keys, keyframes) -> None:
    frames = list(keyframes)
    times = np.array([k.time for k in frames], float)
    held = np.array([int(k.interpolation) <= 1 for k in frames], bool)  # CONSTANT_*
    keys.parts.append(times)
    keys.steps.append(times[held[:len(times)]])
