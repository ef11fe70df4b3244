"""Writes tests/data/bad/: one small broken input per case, and manifest.json, the
table of what skincli must say about each (code, severity, where).

    .venv/bin/python tests/data/bad/make_bad.py

The expected codes are written here by hand, from the case, not from skincli's output.
The glTF files are built by a writer of their own (no skincli code); the native files
are small edits of tests/data/arm; the BVH files edit a three-joint file written here.
A place, where given, is what skincli must report, or its start ("line 23" for
"line 23 column 4"). Severity "error": skincli must refuse the input (exit status 1, nothing written).
"warning": it repairs it, says so once, and goes on (--strict refuses). "note": it reads
it as it is (valid) and ``inspect --check`` says how (reordered joints), nothing else
does. "ok": it reads it without a word.
"""

from __future__ import annotations

import base64
import json
import struct
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[2]))  # the repository, for tests.helpers when run alone
from tests.helpers import pack_glb  # noqa: E402

ARM = HERE.parent / "arm"
FLOAT, UBYTE, USHORT, UINT = 5126, 5121, 5123, 5125
DATA_URI = "data:application/octet-stream;base64,"


# ---------------------------------------------------------------- a tiny glTF


class Model:
    """A two-joint skinned quad with one rotation clip, as glTF JSON + one buffer.
    Accessors: 0 POSITION, 1 indices, 2 JOINTS_0, 3 WEIGHTS_0, 4 inverse binds,
    5 key times, 6 key rotations. Nodes: 0 root joint, 1 tip joint, 2 mesh."""

    def __init__(self):
        self.doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": [0, 2]}],
                    "nodes": [{"name": "root", "children": [1]},
                              {"name": "tip", "translation": [0.0, 1.0, 0.0]},
                              {"name": "quad", "mesh": 0, "skin": 0}],
                    "meshes": [{"primitives": [{"attributes": {"POSITION": 0, "JOINTS_0": 2,
                                                               "WEIGHTS_0": 3}, "indices": 1}]}],
                    "skins": [{"joints": [0, 1], "inverseBindMatrices": 4}],
                    "animations": [{"samplers": [{"input": 5, "output": 6,
                                                  "interpolation": "LINEAR"}],
                                    "channels": [{"sampler": 0, "target": {"node": 1,
                                                                           "path": "rotation"}}]}],
                    "accessors": [], "bufferViews": [], "buffers": []}
        self.blob = bytearray()
        half = np.sqrt(0.5)
        ibm = [np.eye(4), np.eye(4)]
        ibm[1][1, 3] = -1.0
        self.add([[-0.5, 0, 0], [0.5, 0, 0], [0.5, 2, 0], [-0.5, 2, 0]], FLOAT, "VEC3")
        self.add([0, 1, 2, 0, 2, 3], UINT, "SCALAR")
        self.add([[0, 0, 0, 0], [0, 0, 0, 0], [1, 0, 0, 0], [1, 0, 0, 0]], USHORT, "VEC4")
        self.add([[1, 0, 0, 0]] * 4, FLOAT, "VEC4")
        self.add([m.T.ravel() for m in ibm], FLOAT, "MAT4")  # column major
        self.add([0.0, 1.0], FLOAT, "SCALAR")
        self.add([[0, 0, 0, 1], [0, 0, half, half]], FLOAT, "VEC4")

    def add(self, values, component, kind) -> int:
        dtype = {FLOAT: "<f4", UBYTE: "<u1", USHORT: "<u2", UINT: "<u4"}[component]
        data = np.asarray(values, dtype).tobytes()
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob),
                                        "byteLength": len(data)})
        self.blob += data
        self.doc["accessors"].append({"bufferView": len(self.doc["bufferViews"]) - 1,
                                      "componentType": component, "count": len(values),
                                      "type": kind})
        return len(self.doc["accessors"]) - 1

    def view(self, data: bytes) -> int:
        """A bufferView of ``data`` (for accessors written by hand)."""
        self.blob += b"\0" * (-len(self.blob) % 4)
        self.doc["bufferViews"].append({"buffer": 0, "byteOffset": len(self.blob),
                                        "byteLength": len(data)})
        self.blob += data
        return len(self.doc["bufferViews"]) - 1

    def poke(self, accessor: int, element: int, values, dtype="<f4") -> None:
        """Overwrite element ``element`` of an accessor's bytes with ``values``."""
        data = np.asarray(values, dtype).tobytes()
        view = self.doc["bufferViews"][self.doc["accessors"][accessor]["bufferView"]]
        start = view["byteOffset"] + element * len(data)
        self.blob[start:start + len(data)] = data

    def gltf_text(self) -> str:
        if not self.doc["buffers"]:
            self.doc["buffers"] = [{"uri": DATA_URI + base64.b64encode(self.blob).decode(),
                                    "byteLength": len(self.blob)}]
        return json.dumps(self.doc, indent=1)

    def glb_bytes(self) -> bytes:
        if not self.doc["buffers"]:
            self.doc["buffers"] = [{"byteLength": len(self.blob)}]
        return pack_glb(json.dumps(self.doc).encode(), self.blob)


def gltf(edit=None) -> str:
    model = Model()
    if edit:
        edit(model)
    return model.gltf_text()


def glb(edit=None) -> bytes:
    model = Model()
    if edit:
        edit(model)
    return model.glb_bytes()


def accessor(index, **changes):
    return lambda m: m.doc["accessors"][index].update(changes)


def node(index, **changes):
    return lambda m: m.doc["nodes"][index].update(changes)


def buffer(**changes):
    def edit(m):
        m.doc["buffers"] = [{"uri": DATA_URI + base64.b64encode(m.blob).decode(),
                             "byteLength": len(m.blob)}]
        m.doc["buffers"][0].update(changes)
        for key, value in changes.items():
            if value is None:
                del m.doc["buffers"][0][key]
    return edit


def poke(accessor_index, element, values, dtype="<f4"):
    return lambda m: m.poke(accessor_index, element, values, dtype)


def sampler(**changes):
    return lambda m: m.doc["animations"][0]["samplers"][0].update(changes)


def cycle(m):
    m.doc["nodes"][1]["children"] = [0]
    m.doc["scenes"][0]["nodes"] = [2]


def child_first(m):
    """The tip joint listed before its parent: node 0 tip, node 1 root."""
    m.doc["nodes"][0], m.doc["nodes"][1] = (dict(m.doc["nodes"][1]),
                                            dict(m.doc["nodes"][0], children=[0]))
    m.doc["scenes"][0]["nodes"] = [1, 2]
    m.doc["skins"][0]["joints"] = [1, 0]
    m.doc["animations"][0]["channels"][0]["target"]["node"] = 0
    m.poke(2, 2, [0, 0, 0, 0], "<u2")  # vertices 2 and 3 follow the tip, now bone 1
    m.poke(2, 0, [1, 0, 0, 0], "<u2")
    m.poke(2, 1, [1, 0, 0, 0], "<u2")


def shorter_weights(m):
    m.doc["accessors"][3]["count"] = 3


def draco(m):
    m.doc["extensionsUsed"] = m.doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]


def morph(weights=None, channel=True, node=2):
    """One morph target on the quad (accessor 7: the top vertices up by 1 in z), with
    mesh.weights if given, and a weights channel keyed at the clip's times (0 -> 1) on
    ``node`` (2: the quad)."""
    def edit(m):
        target = m.add([[0, 0, 0], [0, 0, 0], [0, 0, 1], [0, 0, 1]], FLOAT, "VEC3")
        m.doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": target}]
        if weights is not None:
            m.doc["meshes"][0]["weights"] = weights
        if channel:
            output = m.add([0.0, 1.0], FLOAT, "SCALAR")
            m.doc["animations"][0]["samplers"].append({"input": 5, "output": output})
            m.doc["animations"][0]["channels"].append(
                {"sampler": 1, "target": {"node": node, "path": "weights"}})
    return edit


def unequal_targets(m):
    """A second primitive on the quad's vertices without the first one's target."""
    morph(channel=False)(m)
    m.doc["meshes"][0]["primitives"].append({"attributes": {"POSITION": 0}, "indices": 1})


HUGE_MORPH_VERTICES, HUGE_MORPH_TARGETS = 8200, 4096  # 4096 x 8200 > 2^25 offsets


def huge_morphs(m):
    """A second, unskinned mesh: 8200 vertices (an all-zero POSITION accessor) and 4096
    targets that all move every vertex (one sparse accessor, listed 4096 times): a few
    hundred kB of file asking for 4096 x 8200 offsets."""
    count = HUGE_MORPH_VERTICES
    indices = m.view(np.arange(count, dtype="<u2").tobytes())
    values = m.view(np.tile([0.0, 0.0, 1.0], (count, 1)).astype("<f4").tobytes())
    m.doc["accessors"].append({"componentType": FLOAT, "count": count, "type": "VEC3"})
    m.doc["accessors"].append({"componentType": FLOAT, "count": count, "type": "VEC3", "sparse": {
        "count": count, "indices": {"bufferView": indices, "componentType": USHORT},
        "values": {"bufferView": values}}})
    position, offsets = len(m.doc["accessors"]) - 2, len(m.doc["accessors"]) - 1
    m.doc["meshes"].append({"primitives": [{"attributes": {"POSITION": position},
                                            "targets": [{"POSITION": offsets}] * HUGE_MORPH_TARGETS}]})
    m.doc["nodes"].append({"name": "blob", "mesh": 1})
    m.doc["scenes"][0]["nodes"].append(3)


def glb_edit(data: bytes, at: int, value: bytes) -> bytes:
    return data[:at] + value + data[at + len(value):]


def glb_without_bin() -> bytes:
    data = glb()
    json_length = struct.unpack_from("<I", data, 12)[0]
    kept = data[:20 + json_length]
    return glb_edit(kept, 8, struct.pack("<I", len(kept)))


def glb_bin_first() -> bytes:
    data = glb()
    json_length = struct.unpack_from("<I", data, 12)[0]
    json_chunk, bin_chunk = data[12:20 + json_length], data[20 + json_length:]
    return data[:12] + bin_chunk + json_chunk


JSON_SYNTAX = '{\n  "asset": {"version": "2.0"},\n  "nodes": [{"name": "a"},]\n}\n'


# ---------------------------------------------------------------- native rig files


def arm(name: str) -> str:
    return (ARM / name).read_text()


def replace(text: str, old: str, new: str) -> str:
    assert old in text, old
    return text.replace(old, new, 1)


SKEL = arm("arm.skel")
SHOULDER = "joint shoulder - 0 -0.5 0 0 0 0 1.0"
ELBOW = "joint elbow shoulder -1.0 -0.5 0 0 0 0 1.0"
WRIST = "joint wrist elbow -2.0 -0.5 0 0 0 0 1.0"
ANIM = """skincli-animation 1
clip raise
fps 2
frames 2
interpolation linear
frame 0
shoulder 0 0.5 0 0 0 0 1.0
elbow 1.0 0 0 0 0 0 1.0
wrist 1.0 0 0 0 0 0 1.0
frame 1
shoulder 0 0.5 0 0 0 0.3826834323650898 0.9238795325112867
elbow 1.0 0 0 0 0 0 1.0
wrist 1.0 0 0 0 0 0 1.0
"""
WEIGHTS = arm("arm.weights")
FIRST_WEIGHTS = "influences 3\n0 1 1 0 2 0\n"
OBJ = arm("arm.obj")


def anim(old: str, new: str) -> str:
    return replace(ANIM, old, new)


def weights_rows(rows: int) -> str:
    lines = WEIGHTS.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("influences")) + 1
    return "\n".join(lines[:start] + lines[start:start + rows]) + "\n"


# ---------------------------------------------------------------- BVH

BVH = """HIERARCHY
ROOT hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT spine
  {
    OFFSET 0 1 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 1 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.5
0 0 0 0 0 0 0 0 0
0 0 0 10 20 30 40 50 60
"""


def bvh(old: str, new: str) -> str:
    return replace(BVH, old, new)


# ---------------------------------------------------------------- the cases

# (file, content, code, severity, place or None, what the case is)
CASES = [
    # any file
    ("empty.glb", b"", "FILE_EMPTY", "error", None, "empty file"),
    ("empty.gltf", b"  \n", "FILE_EMPTY", "error", None, "blank file"),
    ("empty.skel", b"", "FILE_EMPTY", "error", None, "empty file"),
    ("empty.bvh", b"", "FILE_EMPTY", "error", None, "empty file"),
    ("garbage.glb", bytes(range(256)) * 2, "GLB_INVALID_MAGIC", "error", None, "binary garbage"),
    ("garbage.gltf", bytes(range(255, -1, -1)), "INVALID_JSON", "error", None, "binary garbage"),
    ("garbage.skel", b"\x00\x01\x02\xff" * 64, "FILE_NOT_TEXT", "error", None, "binary garbage"),
    ("garbage.anim", b"\x89PNG\r\n\x1a\n" + b"\x00" * 32, "FILE_NOT_TEXT", "error", None,
     "binary garbage"),
    ("garbage.bvh", b"HIERARCHY\n\x00\x00\x7f", "FILE_NOT_TEXT", "error", None, "binary garbage"),
    ("latin1.skel", "skincli-skeleton 1\n# caf\xe9\n".encode("latin-1"), "FILE_NOT_TEXT", "error",
     "line 2", "not UTF-8"),
    ("unknown_type.xyz", b"hello\n", "FILE_WRONG_FORMAT", "error", None, "unknown extension"),
    # GLB container
    ("glb_magic.glb", glb_edit(glb(), 0, b"glTX"), "GLB_INVALID_MAGIC", "error", None,
     "wrong GLB magic"),
    ("glb_version.glb", glb_edit(glb(), 4, struct.pack("<I", 1)), "GLB_INVALID_VERSION", "error",
     None, "GLB version 1"),
    ("glb_truncated.glb", glb()[:-40], "GLB_LENGTH_MISMATCH", "error", None,
     "file cut inside the BIN chunk"),
    ("glb_header_only.glb", glb()[:9], "GLB_UNEXPECTED_END_OF_HEADER", "error", None,
     "file cut inside the 12-byte header"),
    ("glb_length_large.glb", glb_edit(glb(), 8, struct.pack("<I", 2**31)), "GLB_LENGTH_MISMATCH",
     "error", None, "header length 2^31"),
    ("glb_chunk_large.glb", glb_edit(glb(), 12, struct.pack("<I", 2**31)), "GLB_CHUNK_TOO_BIG",
     "error", None, "JSON chunk length 2^31"),
    ("glb_bin_first.glb", glb_bin_first(), "GLB_UNEXPECTED_FIRST_CHUNK", "error", None,
     "BIN chunk before JSON"),
    ("glb_no_bin.glb", glb_without_bin(), "BUFFER_MISSING_GLB_DATA", "error", "buffer 0",
     "buffer without uri and no BIN chunk"),
    ("glb_json_syntax.glb", pack_glb(JSON_SYNTAX.encode()), "INVALID_JSON", "error",
     "line 3 column 27", "JSON syntax error inside a GLB"),
    # JSON
    ("json_syntax.gltf", JSON_SYNTAX, "INVALID_JSON", "error", "line 3 column 27",
     "trailing comma"),
    ("json_truncated.gltf", gltf()[:200], "INVALID_JSON", "error",
     f"line {gltf()[:200].count(chr(10)) + 1}", "JSON cut short"),
    ("json_nan.gltf", '{"asset": {"version": "2.0"}, "nodes": [{"translation": [NaN, 0, 0]}]}',
     "INVALID_JSON", "error", None, "NaN is not JSON"),
    ("json_root_array.gltf", "[1, 2, 3]", "INVALID_JSON_ROOT_OBJECT", "error", None,
     "JSON root is an array"),
    ("gltf_version_1.gltf", gltf(lambda m: m.doc.update(asset={"version": "1.0"})),
     "UNKNOWN_ASSET_MAJOR_VERSION", "error", "asset", "glTF 1.0"),
    ("missing_asset.gltf", gltf(lambda m: m.doc.pop("asset")), "UNDEFINED_PROPERTY", "error",
     "the JSON root", "no asset object"),
    ("type_mismatch.gltf", gltf(accessor(0, count="four")), "TYPE_MISMATCH", "error",
     "accessor 0", "count is a string"),
    ("unresolved_reference.gltf", gltf(lambda m: m.doc["meshes"][0]["primitives"][0]
                                       ["attributes"].update(POSITION=99)),
     "UNRESOLVED_REFERENCE", "error", "mesh 0 primitive 0", "POSITION names accessor 99"),
    ("draco_required.gltf", gltf(draco), "UNSUPPORTED_EXTENSION", "error", "extensionsRequired",
     "Draco compression required"),
    # buffers and URIs
    ("buffer_missing_file.gltf", gltf(buffer(uri="missing.bin")), "FILE_NOT_FOUND", "error",
     "buffer 0", "buffer file does not exist"),
    ("buffer_no_uri.gltf", gltf(buffer(uri=None)), "BUFFER_MISSING_GLB_DATA", "error", "buffer 0",
     ".gltf buffer without uri"),
    ("data_uri_not_base64.gltf", gltf(buffer(uri="data:application/octet-stream,AAAA")),
     "INVALID_URI", "error", "buffer 0", "data: URI without ;base64"),
    ("data_uri_bad_base64.gltf", gltf(buffer(uri=DATA_URI + "@@@@")), "INVALID_URI", "error",
     "buffer 0", "data: URI with invalid base64"),
    ("data_uri_short.gltf", gltf(buffer(uri=DATA_URI + "AAAA")), "BUFFER_BYTE_LENGTH_MISMATCH",
     "error", "buffer 0", "data: URI shorter than byteLength"),
    ("uri_parent_folder.gltf", gltf(buffer(uri="../arm/arm.obj")), "URI_OUTSIDE_FOLDER", "error",
     "buffer 0", "URI escaping the model's folder"),
    ("uri_absolute.gltf", gltf(buffer(uri="/etc/passwd")), "URI_OUTSIDE_FOLDER", "error",
     "buffer 0", "absolute URI"),
    ("uri_remote.gltf", gltf(buffer(uri="https://example.com/model.bin")), "INVALID_URI", "error",
     "buffer 0", "remote URI"),
    ("buffer_length_huge.gltf", gltf(buffer(byteLength=2**40)), "FILE_SIZE_LIMIT", "error",
     "buffer 0", "byteLength 2^40"),
    # accessors and buffer views
    ("view_outside_buffer.gltf",
     gltf(lambda m: m.doc["bufferViews"][0].update(byteOffset=4096)), "BUFFER_VIEW_TOO_LONG",
     "error", "bufferView 0", "bufferView past the buffer's end"),
    ("accessor_outside_view.gltf", gltf(accessor(0, byteOffset=36)), "ACCESSOR_TOO_LONG",
     "error", "accessor 0", "accessor past its bufferView's end"),
    ("accessor_misaligned.gltf", gltf(accessor(0, byteOffset=2)),
     "ACCESSOR_TOTAL_OFFSET_ALIGNMENT", "error", "accessor 0", "float accessor at byte 2"),
    ("component_unknown.gltf", gltf(accessor(0, componentType=5127)), "VALUE_NOT_IN_LIST",
     "error", "accessor 0", "componentType 5127"),
    ("joints_as_float.gltf", gltf(accessor(2, componentType=FLOAT)), "ACCESSOR_INVALID_FORMAT",
     "error", "accessor 2", "JOINTS_0 stored as FLOAT"),
    ("accessor_count_huge.gltf", gltf(accessor(0, count=2**31)), "FILE_SIZE_LIMIT", "error",
     "accessor 0", "count 2^31"),
    ("accessor_zeros_huge.gltf", gltf(lambda m: m.doc["accessors"][0].pop("bufferView")
                                      or m.doc["accessors"][0].update(count=2**27)),
     "FILE_SIZE_LIMIT", "error", "accessor 0", "zero-filled accessor of 2^27 elements"),
    ("positions_nan.gltf", gltf(poke(0, 1, [np.nan, 0, 0])), "ACCESSOR_NON_FINITE", "error",
     "accessor 0", "NaN position"),
    ("positions_inf.gltf", gltf(poke(0, 2, [0, np.inf, 0])), "ACCESSOR_NON_FINITE", "error",
     "accessor 0", "infinite position"),
    ("translation_inf.gltf", gltf(node(1, translation=[0, 1e999, 0])).replace("Infinity", "1e999"),
     "ACCESSOR_NON_FINITE", "error", "node 1", "node translation 1e999 (infinite)"),
    ("index_oob.gltf", gltf(poke(1, 5, [9], "<u4")), "ACCESSOR_INDEX_OOB", "error", "accessor 1",
     "triangle index past the vertices"),
    ("weights_count_mismatch.gltf", gltf(shorter_weights), "MESH_PRIMITIVE_UNEQUAL_ACCESSOR_COUNT",
     "error", "mesh 0 primitive 0", "3 weights for 4 vertices"),
    # quaternions
    ("node_rotation_zero.gltf", gltf(node(1, rotation=[0, 0, 0, 0])), "QUATERNION_ZERO", "error",
     "node 1", "zero node rotation"),
    ("node_rotation_non_unit.gltf", gltf(node(1, rotation=[0, 0, 0, 2])),
     "NODE_ROTATION_NON_UNIT", "warning", "node 1", "node rotation of length 2"),
    ("key_rotation_zero.gltf", gltf(poke(6, 1, [0, 0, 0, 0])), "QUATERNION_ZERO", "error",
     "accessor 6", "zero key rotation"),
    ("key_rotation_non_unit.gltf", gltf(poke(6, 1, [0, 0, 0, 3])), "ACCESSOR_NON_UNIT", "warning",
     "accessor 6", "key rotation of length 3"),
    # skin
    ("ibm_singular.gltf", gltf(poke(4, 1, np.diag([1.0, 0.0, 1.0, 1.0]).ravel())),
     "SKIN_IBM_SINGULAR", "error", "skin 0", "singular inverse bind matrix"),
    ("ibm_too_few.gltf", gltf(accessor(4, count=1)), "INVALID_IBM_ACCESSOR_COUNT", "error",
     "skin 0", "one inverse bind matrix for two joints"),
    ("joint_index_oob.gltf", gltf(poke(2, 3, [5, 0, 0, 0], "<u2")), "ACCESSOR_JOINTS_INDEX_OOB",
     "error", "mesh 0 primitive 0", "vertex uses joint 5 of 2"),
    ("weights_negative.gltf", gltf(poke(3, 1, [1.5, -0.5, 0, 0])), "ACCESSOR_WEIGHTS_NEGATIVE",
     "error", "mesh 0 primitive 0", "negative weight"),
    ("weights_zero.gltf", gltf(poke(3, 2, [0, 0, 0, 0])), "ACCESSOR_WEIGHTS_ZERO", "error",
     "mesh 0 primitive 0", "all-zero weights"),
    ("weights_off_one.gltf", gltf(poke(3, 0, [0.5, 0, 0, 0])), "ACCESSOR_WEIGHTS_NON_NORMALIZED",
     "warning", "mesh 0 primitive 0", "weights summing to 0.5"),
    # hierarchy
    ("node_cycle.gltf", gltf(cycle), "NODE_LOOP", "error", "node 0", "nodes 0 and 1 parent "
     "each other"),
    ("child_before_parent.gltf", gltf(child_first), None, "ok", None,
     "child node listed first: reordered"),
    # animation
    ("times_non_increasing.gltf", gltf(poke(5, 1, [0.0])), "ACCESSOR_ANIMATION_INPUT_NON_INCREASING",
     "error", "accessor 5", "key times 0, 0"),
    ("sampler_count_mismatch.gltf", gltf(sampler(interpolation="CUBICSPLINE")),
     "ANIMATION_SAMPLER_OUTPUT_ACCESSOR_INVALID_COUNT", "error", "animation 0 sampler 0",
     "CUBICSPLINE needs 3 outputs per key"),
    ("interpolation_unknown.gltf", gltf(sampler(interpolation="SMOOTH")),
     "ANIMATION_SAMPLER_INVALID_INTERPOLATION", "error", "animation 0 sampler 0",
     "interpolation SMOOTH"),
    ("times_negative.gltf", gltf(poke(5, 0, [-0.5])), "ACCESSOR_ANIMATION_INPUT_NEGATIVE",
     "warning", "accessor 5", "key times start at -0.5 s"),
    # skin joints
    ("skin_joint_twice.gltf", gltf(lambda m: m.doc["skins"][0].update(joints=[0, 0])),
     "DUPLICATE_ELEMENTS", "error", "skin 0", "a skin lists node 0 twice"),
    ("joint_index_oob_unweighted.gltf", gltf(poke(2, 0, [0, 9, 0, 0], "<u2")),
     "ACCESSOR_JOINTS_INDEX_OOB", "warning", "mesh 0 primitive 0",
     "a slot of weight 0 names joint 9 of 2"),
    # morph targets
    ("morph_animated.gltf", gltf(morph(weights=[0.25])), None, "ok", None,
     "a morph target with default weights and a weights channel"),
    ("morph_weights_count.gltf", gltf(morph(weights=[0.5, 0.5])), "MESH_INVALID_WEIGHTS_COUNT",
     "error", "mesh 0", "2 default weights for 1 target"),
    ("morph_targets_unequal.gltf", gltf(unequal_targets), "MESH_PRIMITIVES_UNEQUAL_TARGETS_COUNT",
     "error", "mesh 0", "primitives with 1 and 0 targets"),
    ("morph_channel_no_targets.gltf", gltf(morph(node=0)),
     "ANIMATION_CHANNEL_TARGET_NODE_WEIGHTS_NO_MORPHS", "warning", "animation 0 channel 1",
     "a weights channel on a joint without targets"),
    ("morph_targets_huge.glb", glb(huge_morphs), "FILE_SIZE_LIMIT", "error", "mesh 1",
     "4096 targets moving 8200 vertices"),
    # native skeleton
    ("skel_truncated.skel", replace(SKEL, WRIST + "\n", ""), "FILE_TRUNCATED", "error", "line 6",
     "3 joints declared, 2 given"),
    ("skel_version.skel", replace(SKEL, "skincli-skeleton 1", "skincli-skeleton 7"),
     "FILE_VERSION", "error", "line 1", "unknown version"),
    ("skel_not_skeleton.skel", replace(SKEL, "skincli-skeleton 1", "skincli-weights 1"),
     "FILE_WRONG_FORMAT", "error", "line 1", "a weights header in a .skel"),
    ("skel_non_numeric.skel", replace(SKEL, ELBOW, ELBOW.replace("-0.5", "-0.5x")), "FILE_SYNTAX",
     "error", "line 6", "text where a number belongs"),
    ("skel_nan.skel", replace(SKEL, ELBOW, ELBOW.replace("-1.0", "nan")), "ACCESSOR_NON_FINITE",
     "error", "line 6", "NaN translation"),
    ("skel_huge_value.skel", replace(SKEL, ELBOW, ELBOW.replace("-1.0", "1e300")),
     "ACCESSOR_NON_FINITE", "error", "line 6", "translation 1e300"),
    ("skel_quaternion_zero.skel", replace(SKEL, ELBOW, ELBOW.replace("0 0 0 1.0", "0 0 0 0")),
     "QUATERNION_ZERO", "error", "line 6", "zero quaternion"),
    ("skel_quaternion_non_unit.skel", replace(SKEL, ELBOW, ELBOW.replace("0 0 0 1.0", "0 0 0 2")),
     "QUATERNION_NON_UNIT", "warning", "line 6", "quaternion of length 2"),
    ("skel_scale_zero.skel", replace(SKEL, ELBOW, ELBOW + " 1 0 1"), "SKIN_IBM_SINGULAR", "error",
     "line 6", "zero scale: singular inverse bind"),
    ("skel_cycle.skel", replace(SKEL, SHOULDER, SHOULDER.replace(" - ", " wrist ")),
     "SKELETON_CYCLE", "error", None, "shoulder's parent is the wrist"),
    ("skel_child_first.skel", replace(SKEL, f"{SHOULDER}\n{ELBOW}\n{WRIST}",
                                      f"{WRIST}\n{ELBOW}\n{SHOULDER}"), "SKELETON_REORDERED",
     "note", None, "children listed before parents: reordered, with a note"),
    ("skel_bom.skel", "\ufeff" + SKEL, None, "ok", None, "a UTF-8 byte-order mark before the header"),
    ("skel_joint_dash.skel", replace(SKEL, WRIST, WRIST.replace("joint wrist", "joint -")),
     "SKELETON_RESERVED_NAME", "error", "line 7", "a joint named '-', the root marker"),
    ("skel_joints_digits.skel", replace(SKEL, "joints 3", "joints " + "9" * 300),
     "FILE_SIZE_LIMIT", "error", "line 4", "a joints count of 300 digits"),
    ("skel_joints_zero.skel", replace(SKEL, f"joints 3\n{SHOULDER}\n{ELBOW}\n{WRIST}", "joints 0"),
     "SKELETON_EMPTY", "error", "line 4", "joints 0"),
    ("skel_unknown_parent.skel", replace(SKEL, ELBOW, ELBOW.replace("shoulder", "shoulderr")),
     "SKELETON_UNKNOWN_PARENT", "error", "line 6", "parent name misspelt"),
    ("skel_duplicate.skel", replace(SKEL, WRIST, WRIST.replace("wrist", "elbow", 1)),
     "SKELETON_DUPLICATE_JOINT", "error", "line 7", "joint declared twice"),
    ("skel_joints_huge.skel", replace(SKEL, "joints 3", "joints 1000000000"), "FILE_SIZE_LIMIT",
     "error", "line 4", "10^9 joints declared"),
    ("skel_extra.skel", SKEL + "joint hand wrist 0 0 0 0 0 0 1\n", "FILE_EXTRA_DATA", "error",
     "line 8", "more joints than declared"),
    # native animation
    ("anim_truncated.anim", ANIM.rsplit("frame 1", 1)[0], "FILE_TRUNCATED", "error", "line 9",
     "2 frames declared, 1 given"),
    ("anim_frames_huge.anim", anim("frames 2", "frames 1000000000"), "FILE_SIZE_LIMIT", "error",
     "line 4", "10^9 frames declared"),
    ("anim_frames_unreal.anim", anim("frames 2", "frames 5000000"), "FILE_TRUNCATED", "error",
     "line 13", "5 million frames declared in a 14-line file"),
    ("anim_frames_zero.anim", anim("frames 2", "frames 0"), "ANIMATION_EMPTY", "error", "line 4",
     "a clip of 0 frames"),
    ("anim_no_clip.anim", "skincli-animation 1\n# nothing\n", "ANIMATION_EMPTY", "error", None,
     "no clip"),
    ("anim_fps_zero.anim", anim("fps 2", "fps 0"), "ANIMATION_FPS", "error", "line 3", "fps 0"),
    ("anim_interpolation.anim", anim("interpolation linear", "interpolation smooth"),
     "ANIMATION_SAMPLER_INVALID_INTERPOLATION", "error", "line 5", "unknown interpolation"),
    ("anim_joint_missing.anim", anim("wrist 1.0 0 0 0 0 0 1.0\nframe 1", "frame 1"),
     "ANIMATION_JOINT_COUNT_MISMATCH", "error", "line 9", "a frame lists 2 of the 3 joints"),
    ("anim_joint_extra.anim", ANIM + "wrist 1.0 0 0 0 0 0 1.0\n", "ANIMATION_JOINT_COUNT_MISMATCH",
     "error", "line 14", "a frame lists a joint twice, after the skeleton's 3"),
    ("anim_joint_name.anim", anim("elbow 1.0", "ellbow 1.0"), "ANIMATION_JOINT_MISMATCH", "error",
     "line 8", "joint name misspelt"),
    ("anim_quaternion_zero.anim", anim("0 0 0.3826834323650898 0.9238795325112867", "0 0 0 0"),
     "QUATERNION_ZERO", "error", "line 11", "zero key rotation"),
    ("anim_quaternion_non_unit.anim", anim("0 0 0.3826834323650898 0.9238795325112867",
                                           "0 0 0.5 0.5"), "QUATERNION_NON_UNIT", "warning",
     "line 11", "key rotation of length 0.71"),
    ("anim_nan.anim", anim("elbow 1.0 0 0 0 0 0 1.0", "elbow 1.0 nan 0 0 0 0 1.0"),
     "ACCESSOR_NON_FINITE", "error", "line 8", "NaN translation"),
    ("anim_too_few_values.anim", anim("elbow 1.0 0 0 0 0 0 1.0", "elbow 1.0 0 0 0 0 1.0"),
     "ANIMATION_SYNTAX", "error", "line 8", "6 numbers instead of 7"),
    ("anim_clip_twice.anim", ANIM + ANIM.split("\n", 1)[1], "ANIMATION_DUPLICATE_NAME", "error",
     "line 14", "two clips named 'raise'"),
    ("anim_number_grouped.anim", anim("elbow 1.0 0", "elbow 1_0 0"), "FILE_SYNTAX", "error",
     "line 8", "1_0 (Python's digit grouping) is not a number"),
    # native weights
    ("weights_joint_oob.weights", replace(WEIGHTS, FIRST_WEIGHTS, "influences 3\n0 1 7 0 2 0\n"),
     "ACCESSOR_JOINTS_INDEX_OOB", "error", "line 6, vertex 0", "joint index 7 of 3"),
    ("weights_negative.weights", replace(WEIGHTS, FIRST_WEIGHTS, "influences 3\n0 1.5 1 -0.5 2 0\n"),
     "ACCESSOR_WEIGHTS_NEGATIVE", "error", "line 6, vertex 0", "negative weight"),
    ("weights_zero.weights", replace(WEIGHTS, FIRST_WEIGHTS, "influences 3\n0 0 1 0 2 0\n"),
     "ACCESSOR_WEIGHTS_ZERO", "error", "line 6, vertex 0", "all-zero weights"),
    ("weights_off_one.weights", replace(WEIGHTS, FIRST_WEIGHTS, "influences 3\n0 0.5 1 0.2 2 0\n"),
     "ACCESSOR_WEIGHTS_NON_NORMALIZED", "warning", "line 6, vertex 0", "weights summing to 0.7"),
    ("weights_nan.weights", replace(WEIGHTS, FIRST_WEIGHTS, "influences 3\n0 nan 1 0 2 0\n"),
     "ACCESSOR_NON_FINITE", "error", "line 6", "NaN weight"),
    ("weights_joint_fraction.weights", replace(WEIGHTS, FIRST_WEIGHTS,
                                               "influences 3\n0 1 1.5 0 2 0\n"),
     "FILE_SYNTAX", "error", "line 6, vertex 0", "joint index 1.5"),
    ("weights_too_few_values.weights", replace(WEIGHTS, FIRST_WEIGHTS, "influences 3\n0 1 1 0 2\n"),
     "FILE_SYNTAX", "error", "line 6", "5 numbers instead of 6"),
    ("weights_vertex_count.weights", weights_rows(51).replace("vertices 52", "vertices 51"),
     "SKIN_VERTEX_COUNT_MISMATCH", "error", None, "51 rows for a 52-vertex mesh"),
    ("weights_truncated.weights", weights_rows(30), "FILE_TRUNCATED", "error", "line 35",
     "52 rows declared, 30 given"),
    ("weights_vertices_huge.weights", replace(WEIGHTS, "vertices 52", "vertices 2147483648"),
     "FILE_SIZE_LIMIT", "error", "line 4", "2^31 vertices declared"),
    # native mesh
    ("mesh_nan.obj", replace(OBJ, "v 0.0 0.6 -0.1", "v 0.0 nan -0.1"), "ACCESSOR_NON_FINITE",
     "error", "line 3", "NaN vertex"),
    ("mesh_face_oob.obj", replace(OBJ, "\nf ", "\nf 999//1 "), "MESH_INDEX_OOB", "error",
     f"line {OBJ.splitlines().index(next(x for x in OBJ.splitlines() if x[:2] == 'f ')) + 1}",
     "face uses vertex 999"),
    ("mesh_malformed.obj", replace(OBJ, "v 0.0 0.6 -0.1", "v 0.0 0.6"), "MESH_SYNTAX", "error",
     "line 3", "vertex with 2 numbers"),
    ("mesh_no_faces.obj", "# nothing but a comment\nv 0 0 0\n", "MESH_EMPTY", "error", None,
     "no faces"),
    ("mesh_vt_oob.obj", replace(OBJ, "\nf 1//1 ", "\nf 1/9/1 "), "MESH_INDEX_OOB", "error",
     f"line {OBJ.splitlines().index(next(x for x in OBJ.splitlines() if x[:2] == 'f ')) + 1}",
     "a corner names vt 9 of none"),
    ("mesh_vn_oob.obj", replace(OBJ, "\nf 1//1 ", "\nf 1//99 "), "MESH_INDEX_OOB", "error",
     f"line {OBJ.splitlines().index(next(x for x in OBJ.splitlines() if x[:2] == 'f ')) + 1}",
     "a corner names vn 99 of 52"),
    # BVH
    ("bvh_no_hierarchy.bvh", bvh("HIERARCHY", "HIERARCH"), "BVH_MISSING_HIERARCHY", "error",
     "line 1", "no HIERARCHY"),
    ("bvh_missing_motion.bvh", BVH.split("MOTION")[0], "BVH_MISSING_MOTION", "error", "line 15",
     "no MOTION section"),
    ("bvh_truncated.bvh", BVH.rsplit("0 0 0 10", 1)[0], "BVH_FRAME_COUNT", "error", "line 19",
     "cut after the first frame"),
    ("bvh_too_few_values.bvh", bvh("40 50 60", "40 50"), "BVH_FRAME_VALUES", "error", "line 20",
     "a frame line one value short"),
    ("bvh_non_numeric.bvh", bvh("40 50 60", "40 fifty 60"), "FILE_SYNTAX", "error", "line 20",
     "a word among the values"),
    ("bvh_nan.bvh", bvh("40 50 60", "40 nan 60"), "ACCESSOR_NON_FINITE", "error", "line 20",
     "NaN value"),
    ("bvh_huge_value.bvh", bvh("40 50 60", "40 1e300 60"), "ACCESSOR_NON_FINITE", "error",
     "line 20", "value 1e300"),
    ("bvh_channel_count.bvh", bvh("CHANNELS 3", "CHANNELS 4"), "BVH_CHANNEL_COUNT", "error",
     "line 9", "CHANNELS 4 naming 3"),
    ("bvh_unknown_channel.bvh", bvh("CHANNELS 3 Zrotation Xrotation Yrotation",
                                    "CHANNELS 3 Zrotation Xrotation Wrotation"),
     "BVH_UNKNOWN_CHANNEL", "error", "line 9", "channel Wrotation"),
    ("bvh_brace_missing.bvh", bvh("    }\n  }\n}", "    }\n  }"), "BVH_UNBALANCED_BRACES",
     "error", "line 15", "a '}' missing before MOTION"),
    ("bvh_brace_extra.bvh", bvh("    }\n  }\n}", "    }\n  }\n}\n}"), "BVH_UNBALANCED_BRACES",
     "error", "line 16", "one '}' too many"),
    ("bvh_frame_time_zero.bvh", bvh("Frame Time: 0.5", "Frame Time: 0"), "BVH_FRAME_TIME", "error",
     "line 18", "Frame Time 0"),
    ("bvh_frame_time_negative.bvh", bvh("Frame Time: 0.5", "Frame Time: -0.04"), "BVH_FRAME_TIME",
     "error", "line 18", "negative Frame Time"),
    ("bvh_frames_huge.bvh", bvh("Frames: 2", "Frames: 1000000000"), "FILE_SIZE_LIMIT", "error",
     "line 17", "10^9 frames declared"),
    ("bvh_frames_more.bvh", bvh("Frames: 2", "Frames: 3"), "BVH_FRAME_COUNT", "error", "line 20",
     "3 frames declared, 2 given"),
]


def write_all(folder: Path = HERE) -> None:
    """Every case's file and manifest.json into ``folder`` (old cases removed first)."""
    folder.mkdir(parents=True, exist_ok=True)
    for old in folder.iterdir():
        if old.is_file() and old.name != "make_bad.py":
            old.unlink()
    manifest = []
    for name, content, code, severity, place, what in CASES:
        data = content.encode() if isinstance(content, str) else content
        (folder / name).write_bytes(data)
        manifest.append({"file": name, "code": code, "severity": severity, "place": place,
                         "case": what})
    names = [entry["file"] for entry in manifest]
    assert len(set(names)) == len(names), "two cases share a file name"
    (folder / "manifest.json").write_text(json.dumps(manifest, indent=1) + "\n")


if __name__ == "__main__":
    write_all()
    print(f"wrote {len(CASES)} cases to {HERE}")
