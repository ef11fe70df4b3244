"""The numbers and names of glTF 2.0 that the reader and the writer share, stated once.

Component types and their little-endian dtypes, accessor types and their shapes, the GLB
container's magic and chunk ids, bufferView targets, primitive modes, animation target
paths and interpolation names, the (componentType, normalized) pairs allowed per use,
and the size limits past which a declared size is refused before anything is allocated.
Nothing here reads or writes a file.
"""

from __future__ import annotations

from ...model import CUBICSPLINE, LINEAR, ROTATION, SCALE, STEP, TRANSLATION

# ---------------------------------------------------------------- GLB container
GLB_MAGIC = b"glTF"
GLB_VERSION = 2
GLB_HEADER_BYTES = 12  # magic, version, total length
CHUNK_HEADER_BYTES = 8  # length, chunk type
CHUNK_JSON, CHUNK_BIN = 0x4E4F534A, 0x004E4942

# ---------------------------------------------------------------- accessors
BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT, UNSIGNED_INT, FLOAT = 5120, 5121, 5122, 5123, 5125, 5126
COMPONENT_DTYPES = {BYTE: "<i1", UNSIGNED_BYTE: "<u1", SHORT: "<i2", UNSIGNED_SHORT: "<u2",
                    UNSIGNED_INT: "<u4", FLOAT: "<f4"}
COMPONENT_NAMES = {BYTE: "BYTE", UNSIGNED_BYTE: "UNSIGNED_BYTE", SHORT: "SHORT",
                   UNSIGNED_SHORT: "UNSIGNED_SHORT", UNSIGNED_INT: "UNSIGNED_INT", FLOAT: "FLOAT"}
# The step between two normalized integer values, 1 / (2^n - 1) unsigned, 1 / (2^(n-1) - 1)
# signed: how far a quantized value may be from the one it stands for.
NORMALIZED_QUANTUM = {BYTE: 1 / 127, UNSIGNED_BYTE: 1 / 255, SHORT: 1 / 32767,
                      UNSIGNED_SHORT: 1 / 65535}
# type -> (columns, rows): matrices are stored column by column.
ACCESSOR_SHAPES = {"SCALAR": (1, 1), "VEC2": (1, 2), "VEC3": (1, 3), "VEC4": (1, 4),
                   "MAT2": (2, 2), "MAT3": (3, 3), "MAT4": (4, 4)}
# Components per element -> the type the writer gives it (a 4-vector is VEC4, never MAT2).
WRITTEN_TYPES = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}

# Allowed (componentType, normalized) pairs per use. KHR_mesh_quantization's integer
# forms are accepted everywhere the extension allows them.
_FLOAT = {(FLOAT, False)}
_NORM8_16 = {(UNSIGNED_BYTE, True), (UNSIGNED_SHORT, True)}
_SNORM8_16 = {(BYTE, True), (SHORT, True)}
_INTS8_16 = {(c, n) for c in (BYTE, UNSIGNED_BYTE, SHORT, UNSIGNED_SHORT) for n in (False, True)}
FORMATS = {
    "POSITION": _FLOAT | _INTS8_16, "NORMAL": _FLOAT | _SNORM8_16, "TEXCOORD": _FLOAT | _INTS8_16,
    "COLOR": _FLOAT | _NORM8_16, "JOINTS": {(UNSIGNED_BYTE, False), (UNSIGNED_SHORT, False)},
    "WEIGHTS": _FLOAT | _NORM8_16,
    "indices": {(UNSIGNED_BYTE, False), (UNSIGNED_SHORT, False), (UNSIGNED_INT, False)},
    "inverseBindMatrices": _FLOAT, "input": _FLOAT,
    "translation": _FLOAT | _INTS8_16, "scale": _FLOAT | _INTS8_16,
    "rotation": _FLOAT | _NORM8_16 | _SNORM8_16,
    # Morph targets' offsets (KHR_mesh_quantization adds the signed integer forms) and
    # the animated weights of the targets.
    "TARGET_POSITION": _FLOAT | {(c, n) for c in (BYTE, SHORT) for n in (False, True)},
    "TARGET_NORMAL": _FLOAT | _SNORM8_16,
    "weights": _FLOAT | _NORM8_16 | _SNORM8_16,
}
SPARSE_INDEX_TYPES = (UNSIGNED_BYTE, UNSIGNED_SHORT, UNSIGNED_INT)

# ---------------------------------------------------------------- buffer views, meshes, images
ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
POINTS, TRIANGLES, TRIANGLE_STRIP, TRIANGLE_FAN = 0, 4, 5, 6
PRIMITIVE_MODES = range(7)  # POINTS, LINES, LINE_LOOP, LINE_STRIP, TRIANGLES, _STRIP, _FAN
SAMPLER_LINEAR, SAMPLER_LINEAR_MIPMAP_LINEAR = 9729, 9987

# ---------------------------------------------------------------- animations
INTERPOLATIONS = {"LINEAR": LINEAR, "STEP": STEP, "CUBICSPLINE": CUBICSPLINE}
INTERPOLATION_NAMES = {mode: name for name, mode in INTERPOLATIONS.items()}
# target path -> (the Clip's interpolation column, components per key)
PATHS = {"translation": (TRANSLATION, 3), "rotation": (ROTATION, 4), "scale": (SCALE, 3)}

# ---------------------------------------------------------------- limits
# Declared sizes above these are refused before anything is allocated.
MAX_ACCESSOR_COUNT = 2**27
MAX_ZERO_FILLED = 2**26  # components of an accessor with no bufferView (zeros + sparse)
MAX_CLIP_VALUES = 2**25  # key times x (joints + morph targets) of one clip
# Morph targets x the vertices they move (their offsets are kept as float64
# (targets, vertices, 3) arrays, for positions and for normals): 2^25 is 800 MB each.
MAX_MORPH_VALUES = 2**25
MAX_BUFFER_BYTES = 2**33
# Required extensions that change geometry and that this reader cannot decode.
UNSUPPORTED_EXTENSIONS = {"KHR_draco_mesh_compression", "EXT_meshopt_compression",
                          "KHR_meshopt_compression"}
