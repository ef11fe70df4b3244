"""glTF 2.0 binary (.glb) writer: a Rig's skeleton, mesh, skin and every clip.

Layout: node j is joint j (name, rest TRS, children), so skincli's reader, which keeps
node-index order when it is already parents-first, gives the joints back in the same
order. One more root node holds the mesh and the skin (its own transform is identity;
the spec ignores it anyway). Bones that share a joint get a helper child node each,
with an identity transform, because a glTF skin lists each joint once. Each MeshGroup
becomes a primitive (all share the vertex accessors) with its base colour and texture.
Morph targets are written on every primitive as sparse accessors over the vertices
they move, with ``mesh.weights`` (the defaults) and ``extras.targetNames``. Clips become
animations with one sampler per animated (joint, channel), keeping each channel's
LINEAR / STEP / CUBICSPLINE mode; channels that stay at the rest pose are left out, as
glTF then holds the node's own TRS. A clip's morph weights become one ``weights``
channel on the mesh node (one mode for all targets: mixed linear and cubic targets are
written as CUBICSPLINE, a straight segment being a cubic; mixed with step they cannot).
Everything is float32 (glTF's only float type), every bufferView starts on a 4-byte
boundary. The component types, GLB magic and chunk ids and the names it writes are the
reader's (:mod:`.constants`).
"""

from __future__ import annotations

import json
import struct

import numpy as np

from ...errors import SkincliError
from ...model import CUBICSPLINE, LINEAR, STEP, Clip, Mesh
from ...rig import Rig
from ..text import atomic_write_bytes
from .constants import (ARRAY_BUFFER, CHUNK_BIN, CHUNK_JSON, COMPONENT_DTYPES,
                        ELEMENT_ARRAY_BUFFER, FLOAT, GLB_HEADER_BYTES, GLB_MAGIC, GLB_VERSION,
                        INTERPOLATION_NAMES, PATHS, POINTS, SAMPLER_LINEAR,
                        SAMPLER_LINEAR_MIPMAP_LINEAR, TRIANGLES, UNSIGNED_INT, UNSIGNED_SHORT,
                        WRITTEN_TYPES)

# A channel whose every key is this close to the rest value is left out.
REST_TOLERANCE = 1e-9


def write_glb(rig: Rig, path) -> None:
    """Write ``rig`` as a GLB file at ``path`` (atomically: a temporary file renamed)."""
    document, blob = gltf_document(rig)
    try:
        text = json.dumps(document, separators=(",", ":"), allow_nan=False).encode("utf-8")
    except ValueError:
        raise SkincliError("the rig holds NaN or infinite numbers; nothing written", path,
                           code="ACCESSOR_NON_FINITE") from None
    try:
        atomic_write_bytes(path, glb_bytes(text, bytes(blob)))
    except OSError as error:
        raise SkincliError(f"cannot write: {error.strerror}", path, code="IO_ERROR") from None


def glb_bytes(json_text: bytes, blob: bytes) -> bytes:
    """12-byte header, JSON chunk padded with spaces, BIN chunk padded with zeros."""
    json_text += b" " * (-len(json_text) % 4)
    blob += b"\0" * (-len(blob) % 4)
    chunks = struct.pack("<II", len(json_text), CHUNK_JSON) + json_text
    if blob:
        chunks += struct.pack("<II", len(blob), CHUNK_BIN) + blob
    return struct.pack("<4sII", GLB_MAGIC, GLB_VERSION, GLB_HEADER_BYTES + len(chunks)) + chunks


def gltf_document(rig: Rig) -> tuple[dict, bytearray]:
    """-> (the glTF JSON as a dict, the binary buffer)."""
    buffers = _Buffers()
    nodes = _joint_nodes(rig)
    document = {"asset": {"version": "2.0", "generator": "skincli"}, "scene": 0,
                "nodes": nodes, "scenes": [{"nodes": _roots(rig)}]}
    mesh_node = _add_mesh(document, rig, buffers) if rig.mesh is not None else None
    animations = [_animation(rig, clip, buffers, mesh_node) for clip in rig.animations]
    if animations:
        document["animations"] = animations
    document.update(buffers.json())
    return document, buffers.blob


class _Buffers:
    """One binary buffer of 4-byte aligned bufferViews, and the accessors on them."""

    def __init__(self):
        self.blob = bytearray()
        self.views: list[dict] = []
        self.accessors: list[dict] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        self.blob += b"\0" * (-len(self.blob) % 4)
        view = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if target:
            view["target"] = target
        self.blob += data
        self.views.append(view)
        return len(self.views) - 1

    def accessor(self, values: np.ndarray, component: int = FLOAT, kind: str | None = None,
                 target: int | None = None, bounds: bool = False) -> int:
        """values (N, n): stored as float32, uint16 or uint32 by ``component``."""
        stored = np.ascontiguousarray(np.asarray(values).reshape(len(values), -1),
                                      COMPONENT_DTYPES[component])
        accessor = {"bufferView": self.view(stored.tobytes(), target), "componentType": component,
                    "count": len(stored), "type": kind or WRITTEN_TYPES[stored.shape[1]]}
        if bounds:
            accessor["min"] = [float(v) for v in stored.min(axis=0)]
            accessor["max"] = [float(v) for v in stored.max(axis=0)]
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def sparse_vec3(self, count: int, indices: np.ndarray, values: np.ndarray) -> int:
        """A float32 VEC3 accessor of ``count`` elements, zero but for ``values`` (N, 3)
        at the increasing ``indices`` (N,), stored sparse, with its min and max."""
        stored = np.ascontiguousarray(values, "<f4").reshape(-1, 3)
        accessor = {"componentType": FLOAT, "count": int(count), "type": "VEC3"}
        low = stored.min(axis=0, initial=0.0) if len(stored) else np.zeros(3)
        high = stored.max(axis=0, initial=0.0) if len(stored) else np.zeros(3)
        if len(stored) == count:  # every element given: min and max are theirs alone
            low, high = stored.min(axis=0), stored.max(axis=0)
        accessor["min"], accessor["max"] = [float(v) for v in low], [float(v) for v in high]
        if len(stored):
            index_type = UNSIGNED_SHORT if count <= 65536 else UNSIGNED_INT
            index_bytes = np.asarray(indices, COMPONENT_DTYPES[index_type]).tobytes()
            accessor["sparse"] = {"count": len(stored),
                                  "indices": {"bufferView": self.view(index_bytes),
                                              "componentType": index_type},
                                  "values": {"bufferView": self.view(stored.tobytes())}}
        self.accessors.append(accessor)
        return len(self.accessors) - 1

    def json(self) -> dict:
        if not self.blob:
            return {}
        return {"buffers": [{"byteLength": len(self.blob)}], "bufferViews": self.views,
                "accessors": self.accessors}


# ---------------------------------------------------------------- nodes


def _joint_nodes(rig: Rig) -> list[dict]:
    skeleton = rig.skeleton
    nodes = []
    for j, name in enumerate(skeleton.names):
        node = {"name": name}
        t, q = skeleton.rest_translations[j], skeleton.rest_rotations[j]
        if np.any(t != 0):
            node["translation"] = [float(v) for v in t]
        if np.any(q != [0.0, 0.0, 0.0, 1.0]):
            node["rotation"] = [float(v) for v in q / np.linalg.norm(q)]
        if skeleton.rest_scales is not None and np.any(skeleton.rest_scales[j] != 1):
            node["scale"] = [float(v) for v in skeleton.rest_scales[j]]
        children = skeleton.children(j)
        if len(children):
            node["children"] = [int(c) for c in children]
        nodes.append(node)
    return nodes


def _roots(rig: Rig) -> list[int]:
    return [int(j) for j in np.flatnonzero(rig.skeleton.parents < 0)]


def _bone_nodes(document: dict, rig: Rig) -> list[int]:
    """The node of each bone: its joint, or a helper child of it for a bone whose joint an
    earlier bone already uses (a glTF skin lists a node once)."""
    nodes, used = [], set()
    for b, joint in enumerate(int(j) for j in rig.skin.joints):
        if joint not in used:
            used.add(joint)
            nodes.append(joint)
            continue
        document["nodes"].append({"name": f"{rig.skeleton.names[joint]}.bone{b}"})
        helper = len(document["nodes"]) - 1
        document["nodes"][joint].setdefault("children", []).append(helper)
        nodes.append(helper)
    return nodes


# ---------------------------------------------------------------- mesh and skin


def _add_mesh(document: dict, rig: Rig, buffers: _Buffers) -> int:
    """The mesh, its skin and materials, on a node of its own; -> that node's index."""
    mesh = rig.mesh
    attributes = {"POSITION": buffers.accessor(mesh.vertices, target=ARRAY_BUFFER, bounds=True),
                  "NORMAL": buffers.accessor(_unit_normals(mesh.normals), target=ARRAY_BUFFER)}
    if mesh.uv is not None:
        uv = np.column_stack([mesh.uv[:, 0], 1.0 - mesh.uv[:, 1]])  # back to glTF's v down
        attributes["TEXCOORD_0"] = buffers.accessor(uv, target=ARRAY_BUFFER)
    if mesh.colors is not None:
        attributes["COLOR_0"] = buffers.accessor(mesh.colors, target=ARRAY_BUFFER)
    node = {"name": rig.name, "mesh": 0}
    if rig.skin is not None:
        attributes.update(_influence_attributes(rig, buffers))
        document["skins"] = [{"joints": _bone_nodes(document, rig), "inverseBindMatrices":
                              buffers.accessor(_column_major(rig.skin.inverse_bind), kind="MAT4")}]
        node["skin"] = 0
    materials, images = _materials(rig, buffers)
    document["meshes"] = [{"name": rig.name, "primitives": _primitives(mesh, attributes, buffers)}]
    if mesh.morphs is not None and mesh.morphs.count:
        _add_morph_targets(document["meshes"][0], mesh, buffers)
    document["materials"] = materials
    document.update(images)
    document["nodes"].append(node)
    document["scenes"][0]["nodes"].append(len(document["nodes"]) - 1)
    return len(document["nodes"]) - 1


def _add_morph_targets(gltf_mesh: dict, mesh: Mesh, buffers: _Buffers) -> None:
    """Every primitive's targets (the same accessors: primitives share their vertices),
    the default weights and the targets' names."""
    morphs = mesh.morphs
    order = np.argsort(morphs.vertices, kind="stable")  # sparse indices must increase
    vertices = morphs.vertices[order]
    targets = []
    for m in range(morphs.count):
        target = {"POSITION": buffers.sparse_vec3(mesh.vertex_count, vertices,
                                                  morphs.positions[m][order])}
        if morphs.normals is not None:
            target["NORMAL"] = buffers.sparse_vec3(mesh.vertex_count, vertices,
                                                   morphs.normals[m][order])
        targets.append(target)
    for primitive in gltf_mesh["primitives"]:
        primitive["targets"] = targets
    gltf_mesh["weights"] = [float(w) for w in morphs.defaults]
    gltf_mesh["extras"] = {"targetNames": list(morphs.names)}


def _primitives(mesh: Mesh, attributes: dict, buffers: _Buffers) -> list[dict]:
    """One triangle primitive per MeshGroup with faces (material g is group g), all on
    the same vertex attributes."""
    primitives = []
    index_type = UNSIGNED_SHORT if mesh.vertex_count <= 65535 else UNSIGNED_INT
    for g, group in enumerate(mesh.groups):
        faces = mesh.faces[group.start:group.stop]
        if len(faces):
            primitives.append({"attributes": attributes, "material": g, "mode": TRIANGLES,
                               "indices": buffers.accessor(faces.reshape(-1, 1), index_type,
                                                           target=ELEMENT_ARRAY_BUFFER)})
    if not primitives:  # no triangles: keep the vertices as points
        primitives.append({"attributes": attributes, "mode": POINTS})
    return primitives


def _unit_normals(normals: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    unit = normals / np.where(length > 0, length, 1.0)
    unit[length[:, 0] == 0] = [0.0, 0.0, 1.0]  # glTF normals must be unit; a stray vertex's
    return unit


def _column_major(matrices: np.ndarray) -> np.ndarray:
    return np.transpose(np.asarray(matrices, float), (0, 2, 1)).reshape(-1, 16)


def _influence_attributes(rig: Rig, buffers: _Buffers) -> dict:
    """JOINTS_n as UNSIGNED_SHORT, WEIGHTS_n as float32; K padded to a multiple of 4.
    Zero-weight slots point at bone 0, as glTF asks of unused influences."""
    skin = rig.skin
    if skin.bone_count > 65535:
        raise SkincliError(f"{skin.bone_count} bones do not fit glTF's UNSIGNED_SHORT joints",
                           code="SKIN_TOO_MANY_BONES")
    k = skin.influence_count
    width = -(-k // 4) * 4
    indices = np.zeros((len(skin.indices), width), np.int64)
    weights = np.zeros((len(skin.indices), width))
    indices[:, :k] = np.where(skin.weights > 0, skin.indices, 0)
    weights[:, :k] = skin.weights
    weights /= weights.sum(axis=1, keepdims=True)
    attributes = {}
    for n in range(width // 4):
        columns = slice(4 * n, 4 * n + 4)
        attributes[f"JOINTS_{n}"] = buffers.accessor(indices[:, columns], UNSIGNED_SHORT,
                                                     target=ARRAY_BUFFER)
        attributes[f"WEIGHTS_{n}"] = buffers.accessor(weights[:, columns], target=ARRAY_BUFFER)
    return attributes


def _materials(rig: Rig, buffers: _Buffers) -> tuple[list[dict], dict]:
    """One material per MeshGroup; textures as embedded PNG, each array stored once."""
    materials, images, textures = [], [], {}
    for group in rig.mesh.groups:
        pbr = {"baseColorFactor": [float(c) for c in group.base_color], "metallicFactor": 0.0}
        if group.texture is not None:
            key = id(group.texture)
            if key not in textures:
                images.append({"bufferView": buffers.view(_png(group.texture)),
                               "mimeType": "image/png"})
                textures[key] = len(images) - 1
            pbr["baseColorTexture"] = {"index": textures[key]}
        # A format without the flag (OBJ) is drawn double-sided: written so.
        material = {"pbrMetallicRoughness": pbr, "doubleSided": group.double_sided is not False}
        if group.name:
            material["name"] = group.name
        materials.append(material)
    extra = {}
    if images:
        extra = {"images": images, "samplers": [{"magFilter": SAMPLER_LINEAR,
                                             "minFilter": SAMPLER_LINEAR_MIPMAP_LINEAR}],
                 "textures": [{"source": i, "sampler": 0} for i in range(len(images))]}
    return materials, extra


def _png(pixels: np.ndarray) -> bytes:
    import imageio.v3 as iio

    return iio.imwrite("<bytes>", np.ascontiguousarray(pixels, np.uint8), extension=".png")


# ---------------------------------------------------------------- animations


def _animation(rig: Rig, clip: Clip, buffers: _Buffers, mesh_node: int | None) -> dict:
    times = clip.times.astype(np.float32)
    if np.any(np.diff(times) <= 0):
        raise SkincliError(f"clip {clip.name!r}: key times closer than float32 can hold",
                           code="ACCESSOR_ANIMATION_INPUT_NON_INCREASING")
    tracks = list(_animated_tracks(rig, clip))
    morphs = rig.mesh.morphs if rig.mesh is not None else None
    if clip.morph_weights is not None and morphs is not None and morphs.count:
        tracks.append(("weights", mesh_node, *_weights_output(clip)))
    if not tracks:
        # A clip that holds the rest pose still needs a channel to exist in glTF.
        tracks.append(("rotation", 0, STEP, clip.rotations[:, 0]))
    input_accessor = buffers.accessor(times[:, None], bounds=True)
    samplers, channels = [], []
    for path, node, mode, output in tracks:
        samplers.append({"input": input_accessor, "interpolation": INTERPOLATION_NAMES[mode],
                         "output": buffers.accessor(output)})
        channels.append({"sampler": len(samplers) - 1, "target": {"node": node, "path": path}})
    return {"name": clip.name, "samplers": samplers, "channels": channels}


def _weights_output(clip: Clip) -> tuple[int, np.ndarray]:
    """(mode, sampler output (K, 1)) of a clip's morph weights: M values per key, or for
    CUBICSPLINE M in-tangents, M values and M out-tangents per key."""
    weights, modes = clip.morph_weights, clip.morph_interpolation
    if np.all(modes == modes[0]) and (modes[0] != CUBICSPLINE or clip.morph_tangents):
        mode = int(modes[0])
        if mode != CUBICSPLINE:
            return mode, weights.reshape(-1, 1)
        tangent_in, tangent_out = clip.morph_tangents
    elif np.any(modes == STEP):
        raise SkincliError(f"clip {clip.name!r}: glTF animates a mesh's morph weights with one "
                           "interpolation, and these mix step with linear or cubic",
                           code="ANIMATION_MIXED_MORPH_INTERPOLATION")
    else:
        mode = CUBICSPLINE
        tangent_in, tangent_out = _linear_tangents(clip.times, weights)
        if clip.morph_tangents is not None:
            cubic = modes == CUBICSPLINE
            tangent_in[:, cubic] = clip.morph_tangents[0][:, cubic]
            tangent_out[:, cubic] = clip.morph_tangents[1][:, cubic]
    return mode, np.stack([tangent_in, weights, tangent_out], axis=1).reshape(-1, 1)


def _linear_tangents(times: np.ndarray, values: np.ndarray):
    """(in, out) tangents (F, M) per second that make each cubic segment the straight
    line between its keys (a Hermite with both tangents the chord's slope)."""
    slopes = np.diff(values, axis=0) / np.diff(times)[:, None]
    tangent_in, tangent_out = np.zeros_like(values), np.zeros_like(values)
    tangent_in[1:], tangent_out[:-1] = slopes, slopes
    return tangent_in, tangent_out


def _animated_tracks(rig: Rig, clip: Clip):
    """-> (path, joint, mode, sampler output) of every channel that leaves the rest pose,
    path by path (translation, rotation, scale), then joint by joint."""
    for path, (column, _) in PATHS.items():
        values = _channel_values(clip, path)
        if values is None:
            continue
        for j in range(rig.skeleton.joint_count):
            if _at_rest(rig, path, values[:, j], j) and not _curved(clip, path, j):
                continue
            mode = int(clip.interpolation[j, column])
            output = _sampler_output(clip, path, values, j, mode)
            if output is None:
                mode, output = LINEAR, values[:, j]
            yield path, j, mode, output


def _channel_values(clip: Clip, path: str) -> np.ndarray | None:
    return {"translation": clip.translations, "rotation": clip.rotations,
            "scale": clip.scales}[path]


def _sampler_output(clip: Clip, path: str, values: np.ndarray, joint: int, mode: int):
    """The sampler's output: values, or (in, value, out) per key for CUBICSPLINE; None
    for a cubic channel without tangents (written as LINEAR, which is how it samples)."""
    if mode != CUBICSPLINE:
        return values[:, joint]
    tangents = (clip.tangents or {}).get(path)
    if tangents is None:
        return None
    return np.stack([tangents[0][:, joint], values[:, joint], tangents[1][:, joint]],
                    axis=1).reshape(-1, values.shape[-1])


def _curved(clip: Clip, path: str, joint: int) -> bool:
    """Whether a cubic channel's tangents bend it between keys that all sit at rest."""
    column, _ = PATHS[path]
    tangents = (clip.tangents or {}).get(path)
    return (int(clip.interpolation[joint, column]) == CUBICSPLINE and tangents is not None
            and bool(np.any(tangents[0][:, joint] != 0) or np.any(tangents[1][:, joint] != 0)))


def _at_rest(rig: Rig, path: str, track: np.ndarray, joint: int) -> bool:
    """Whether a joint's channel holds its rest value at every key (q and -q alike)."""
    skeleton = rig.skeleton
    if path == "translation":
        rest = skeleton.rest_translations[joint]
    elif path == "rotation":
        rest = skeleton.rest_rotations[joint]
        distance = np.minimum(np.abs(track - rest).max(axis=1), np.abs(track + rest).max(axis=1))
        return bool(np.all(distance <= REST_TOLERANCE))
    else:
        rest = skeleton.rest_scales[joint] if skeleton.rest_scales is not None else np.ones(3)
    return bool(np.all(np.abs(track - rest) <= REST_TOLERANCE))
