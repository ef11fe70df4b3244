"""Fuzzing the readers: valid files of every format (tests/data/arm's native files, the
glTF model of tests/data/bad/make_bad.py with and without a morph target, the arm written
as GLB by skincli, BVH, and the ../shared fixtures when present) mutated by byte flips,
truncation at section starts, numbers replaced by NaN / huge / negative values, lines
deleted or repeated, JSON fields deleted or given other values, binary buffer elements
overwritten.

The property: reading either raises SkincliError (one line, naming a file) or gives a
rig that keeps every invariant of the model, checked here independently of
skincli.validate, on which sampling, skinning and `skincli inspect`'s reports run.
Derandomized, so CI runs the same examples every time; the counts below are several
thousand per format (SKINCLI_FUZZ_SCALE multiplies them).
"""

from __future__ import annotations

import base64
import copy
import json
import os
import re
import shutil
import struct
import sys
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import skincli
from skincli import diagnose
from skincli.errors import SkincliError
from tests.conftest import ARM, ROOT, SHARED
from tests.helpers import pack_glb

BAD = ROOT / "tests" / "data" / "bad"
GLTF_FIXTURES = SHARED / "fixtures" / "gltf"
BVH_FIXTURES = SHARED / "fixtures" / "bvh"


def fuzz_settings(examples: int):
    """``SKINCLI_FUZZ_SCALE`` scales the counts (0.1 for a quick local run, 10 for a long one)."""
    examples = max(1, round(examples * float(os.environ.get("SKINCLI_FUZZ_SCALE", "1"))))
    return settings(max_examples=examples, deadline=None, derandomize=True, database=None,
                    print_blob=True, suppress_health_check=list(HealthCheck))


# ---------------------------------------------------------------- the property


def check_invariants(rig) -> None:
    """The rig model's promises (skincli/rig.py), checked from first principles."""
    s = rig.skeleton
    J = s.joint_count
    assert J >= 1 and len(set(s.names)) == J
    assert s.parents.shape == (J,) and np.all(s.parents >= -1)
    assert np.all(s.parents < np.arange(J)), "a parent after its child"
    assert np.all(np.isfinite(s.rest_translations)) and s.rest_translations.shape == (J, 3)
    np.testing.assert_allclose(np.linalg.norm(s.rest_rotations, axis=-1), 1.0, atol=1e-9)
    if s.rest_scales is not None:
        assert np.all(np.isfinite(s.rest_scales))
    for clip in rig.animations:
        F = clip.frame_count
        assert F >= 1 and np.all(np.isfinite(clip.times)) and np.all(np.diff(clip.times) > 0)
        assert clip.translations.shape == (F, J, 3) and clip.rotations.shape == (F, J, 4)
        assert np.all(np.isfinite(clip.translations)) and np.all(np.isfinite(clip.rotations))
        assert np.isfinite(clip.fps) and clip.fps > 0
        assert clip.interpolation.shape == (J, 3) and np.all(clip.interpolation <= 2)
        norms = np.linalg.norm(clip.rotations, axis=-1)
        linear = clip.interpolation[:, 1] != 2
        np.testing.assert_allclose(norms[:, linear], 1.0, atol=1e-9)
        assert np.all(norms > 0)
    if rig.mesh is not None:
        mesh = rig.mesh
        V = mesh.vertex_count
        assert np.all(np.isfinite(mesh.vertices)) and np.all(np.isfinite(mesh.normals))
        assert mesh.faces.size == 0 or (mesh.faces.min() >= 0 and mesh.faces.max() < V)
    if rig.mesh is not None and rig.mesh.morphs is not None:
        check_morph_invariants(rig)
    if rig.skin is not None:
        skin = rig.skin
        assert rig.mesh is not None and skin.indices.shape == skin.weights.shape
        assert len(skin.indices) == rig.mesh.vertex_count
        assert np.all(skin.indices >= 0) and np.all(skin.indices < skin.bone_count)
        assert np.all(skin.joints >= 0) and np.all(skin.joints < J)
        assert np.all(skin.weights >= 0)
        np.testing.assert_allclose(skin.weights.sum(axis=1), 1.0, atol=1e-9)
        assert np.all(np.isfinite(skin.inverse_bind))
        assert np.all(np.abs(np.linalg.det(skin.inverse_bind[:, :3, :3])) > 0)


def check_morph_invariants(rig) -> None:
    """Morph targets over distinct mesh vertices, finite, one default weight per target,
    and every clip's weights (F, M) finite with a mode per target."""
    morphs, V = rig.mesh.morphs, rig.mesh.vertex_count
    M, N = morphs.count, len(morphs.vertices)
    assert morphs.positions.shape == (M, N, 3) and np.all(np.isfinite(morphs.positions))
    assert morphs.normals is None or (morphs.normals.shape == (M, N, 3)
                                      and np.all(np.isfinite(morphs.normals)))
    assert N == 0 or (morphs.vertices.min() >= 0 and morphs.vertices.max() < V)
    assert np.all(np.diff(morphs.vertices) > 0) and len(morphs.names) == M
    assert morphs.defaults.shape == (M,) and np.all(np.isfinite(morphs.defaults))
    for clip in rig.animations:
        if clip.morph_weights is not None:
            assert clip.morph_weights.shape == (clip.frame_count, M)
            assert np.all(np.isfinite(clip.morph_weights))
            assert clip.morph_interpolation.shape == (M,) and np.all(clip.morph_interpolation <= 2)


def must_fail_cleanly_or_hold(load, outcomes: Counter) -> None:
    """Read; count the outcome ("read" or the error's code) in ``outcomes``."""
    try:
        rig = load()
    except SkincliError as error:
        assert "\n" not in str(error) and error.finding.file, str(error)
        assert error.code and error.code == error.code.upper(), error.code
        # The glTF reader's last net: every problem the fuzzer finds has a check of its own.
        assert error.code != "GLTF_MALFORMED", f"{error} ({error.__cause__!r})"
        outcomes[error.code] += 1
        return
    outcomes["read"] += 1
    check_invariants(rig)
    for report in diagnose.REPORTS.values():  # what `skincli inspect` shows of it
        json.dumps(report(rig))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # huge but finite input may overflow
        for clip in rig.animations[:1]:
            pose = rig.sample(np.array([clip.start, clip.start + clip.duration / 2]), 0)
            if rig.mesh is not None:
                rig.deform(pose)


def assert_mixed(outcomes: Counter) -> None:
    """The mutations must reach past the first check: some files still read, and the
    refusals come from several different checks."""
    refused = {code: n for code, n in outcomes.items() if code != "read"}
    print(f"{sum(outcomes.values())} examples: read {outcomes['read']}, refused "
          f"{sum(refused.values())} with {len(refused)} codes")
    if os.environ.get("SKINCLI_FUZZ_VERBOSE"):
        print(outcomes.most_common())
    assert outcomes["read"] > 0 and len(refused) >= 3, outcomes


# ---------------------------------------------------------------- mutations

NUMBER = re.compile(rb"(?<![\w.])-?\d+(?:\.\d*)?(?:[eE][-+]?\d+)?(?![\w.])")
SPECIAL_WORDS = [b"nan", b"inf", b"-inf", b"1e999", b"-1", b"0", b"-0", b"1e300", b"-1e300",
                 b"3.5e38", b"1e-320", b"99999999999999999999", b"2147483648", b"4294967296",
                 b"1000000000", b"0.5", b"2", b"x", b""]
SPECIAL_VALUES = [None, True, "x", "", [], {}, -1, 0, 1, 2, 3, 5, 2**31, 2**32 + 4, 2**53, -2**31,
                  1.5, 1e999, -1e999, 1e300, 3.5e38, [0, 0, 0, 0], [1e999, 0, 0], [0, 0, 0]]
# Stored numbers a binary buffer element may be overwritten with (as float32 and as uint).
SPECIAL_FLOATS = [np.nan, np.inf, -np.inf, 3.4e38, -3.4e38, 1e-45, 0.0, -1.0, 1e10, 0.5]
SPECIAL_UINTS = [0, 1, 2, 3, 255, 256, 65535, 65536, 2**31, 2**32 - 1]


def line_starts(data: bytes) -> list[int]:
    return [0] + [m.end() for m in re.finditer(rb"\n", data)]


@st.composite
def text_mutations(draw, base: bytes, keywords: tuple[bytes, ...] = ()):
    """1-3 edits of a text file: byte flips (mostly printable), truncation at a section
    keyword's line or anywhere, a number replaced, a line deleted or repeated."""
    data = bytes(base)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["flip", "truncate", "number", "number", "delete", "repeat"]))
        if kind == "flip" and data:
            at = draw(st.integers(0, len(data) - 1))
            value = draw(st.one_of(st.integers(32, 126), st.integers(0, 255)))
            data = data[:at] + bytes([value]) + data[at + 1:]
        elif kind == "truncate":
            sections = [m.start() for k in keywords for m in re.finditer(re.escape(k), data)]
            cut = draw(st.one_of(st.sampled_from(sections or [0]), st.integers(0, len(data))))
            data = data[:max(0, cut + draw(st.integers(-2, 2)))]
        elif kind == "number":
            numbers = list(NUMBER.finditer(data))
            if numbers:
                match = draw(st.sampled_from(numbers))
                word = draw(st.sampled_from(SPECIAL_WORDS))
                data = data[:match.start()] + word + data[match.end():]
        else:
            lines = data.split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            lines[i:i + 1] = [] if kind == "delete" else [lines[i], lines[i]]
            data = b"\n".join(lines)
    return data


def json_places(node, out=None) -> list[tuple[object, object]]:
    """Every (container, key) of a JSON tree, in a fixed order."""
    out = [] if out is None else out
    items = node.items() if isinstance(node, dict) else enumerate(node)
    for key, value in items:
        out.append((node, key))
        if isinstance(value, (dict, list)):
            json_places(value, out)
    return out


@st.composite
def json_mutations(draw, doc: dict):
    """1-3 fields deleted or given another value (of another type, out of range, NaN...)."""
    doc = copy.deepcopy(doc)
    for _ in range(draw(st.integers(1, 3))):
        places = json_places(doc)
        if not places:
            break
        container, key = draw(st.sampled_from(places))
        if draw(st.booleans()):
            del container[key]
        else:
            container[key] = copy.deepcopy(draw(st.one_of(st.sampled_from(SPECIAL_VALUES),
                                                          st.integers(-3, 40))))
    return doc


@st.composite
def blob_mutations(draw, blob: bytes):
    """0-3 aligned 4-byte elements of a binary buffer overwritten with special numbers."""
    data = bytearray(blob)
    for _ in range(draw(st.integers(0, 3))):
        if len(data) < 4:
            break
        at = draw(st.integers(0, len(data) // 4 - 1)) * 4
        if draw(st.booleans()):
            data[at:at + 4] = struct.pack("<f", draw(st.sampled_from(SPECIAL_FLOATS)))
        else:
            value = draw(st.sampled_from(SPECIAL_UINTS))
            data[at:at + 4] = struct.pack("<I", value)
    return bytes(data)


def dumps(doc: dict) -> bytes:
    """JSON text; infinities are written 1e999 (valid JSON that parses to infinity)."""
    return json.dumps(doc).replace("-Infinity", "-1e999").replace("Infinity", "1e999").encode()


def glb_bytes(doc: dict, blob: bytes | None) -> bytes:
    return pack_glb(dumps(doc), blob)


def glb_sections(data: bytes) -> list[int]:
    """Byte offsets where a GLB's header, chunk headers and chunk payloads start."""
    sections, at = [0, 12], 12
    while at + 8 <= len(data):
        size = struct.unpack_from("<I", data, at)[0]
        sections += [at + 8, at + 8 + size]
        at += 8 + size
    return sections + [len(data)]


@st.composite
def byte_mutations(draw, base: bytes, sections: list[int]):
    """1-3 raw edits of a binary file: byte flips, a 4-byte word overwritten, truncation
    at a section start (± 2) or anywhere."""
    data = bytes(base)
    for _ in range(draw(st.integers(1, 3))):
        kind = draw(st.sampled_from(["flip", "word", "truncate"]))
        if kind == "flip" and data:
            at = draw(st.integers(0, len(data) - 1))
            data = data[:at] + bytes([draw(st.integers(0, 255))]) + data[at + 1:]
        elif kind == "word" and len(data) >= 4:
            at = draw(st.integers(0, len(data) - 4))
            word = struct.pack("<I", draw(st.sampled_from(SPECIAL_UINTS)))
            data = data[:at] + word + data[at + 4:]
        else:
            cut = draw(st.one_of(st.sampled_from(sections), st.integers(0, len(data))))
            data = data[:max(0, cut + draw(st.integers(-2, 2)))]
    return data


# ---------------------------------------------------------------- fixtures as documents


def parse_glb(data: bytes) -> tuple[dict, list[bytes]]:
    """-> (JSON, [BIN chunk]) of a well-formed GLB."""
    json_length = struct.unpack_from("<I", data, 12)[0]
    doc = json.loads(data[20:20 + json_length])
    at = 20 + json_length + (-json_length % 4)
    return doc, [data[at + 8: at + 8 + struct.unpack_from("<I", data, at)[0]]]


def embedded(path: Path) -> tuple[dict, list[bytes]]:
    """A .gltf -> (JSON without buffer URIs, the bytes of each buffer)."""
    doc = json.loads(path.read_text())
    blobs = []
    for buffer in doc["buffers"]:
        uri = buffer.pop("uri")
        blobs.append(base64.b64decode(uri.split(",", 1)[1]) if uri.startswith("data:")
                     else (path.parent / uri).read_bytes())
    return doc, blobs


def make_bad():
    """tests/data/bad/make_bad.py, whose valid glTF model and BVH the bad cases edit."""
    sys.path.insert(0, str(BAD))
    try:
        import make_bad
    finally:
        sys.path.remove(str(BAD))
    return make_bad


def generated_model(morphs: bool = False) -> tuple[dict, list[bytes]]:
    """make_bad's skinned quad; ``morphs``: with its morph target and weights channel."""
    bad = make_bad()
    model = bad.Model()
    if morphs:
        bad.morph(weights=[0.25])(model)
    model.doc["buffers"] = [{"byteLength": len(model.blob)}]
    return model.doc, [bytes(model.blob)]


def arm_as_glb(folder: Path) -> bytes:
    from skincli.formats.gltf import write_glb

    path = folder / "arm.glb"
    write_glb(skincli.load(ARM), path)
    return path.read_bytes()


def shared_models() -> dict[str, tuple[dict, list[bytes]]]:
    if not GLTF_FIXTURES.is_dir():
        return {}
    models = {"RiggedSimple": parse_glb((GLTF_FIXTURES / "RiggedSimple.glb").read_bytes()),
              "SimpleSkin": embedded(GLTF_FIXTURES / "SimpleSkin" / "glTF-Embedded" /
                                     "SimpleSkin.gltf")}
    for path in sorted((GLTF_FIXTURES / "AssetGenerator").glob("*.gltf")):
        models[path.stem] = embedded(path)
    return models


def as_gltf(doc: dict, blobs: list[bytes]) -> bytes:
    """A .gltf with each buffer that is still an object given its bytes as a data: URI."""
    doc = copy.deepcopy(doc)
    buffers = doc.get("buffers")
    for buffer, blob in zip(buffers if isinstance(buffers, list) else [], blobs):
        if isinstance(buffer, dict):
            buffer["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    return dumps(doc)


def as_glb(doc: dict, blobs: list[bytes]) -> bytes:
    return glb_bytes(doc, blobs[0] if blobs else None)


@st.composite
def some_blob_mutated(draw, blobs: list[bytes]) -> list[bytes]:
    blobs = list(blobs)
    if blobs:
        i = draw(st.integers(0, len(blobs) - 1))
        blobs[i] = draw(blob_mutations(blobs[i]))
    return blobs


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("fuzz")


def write(folder: Path, name: str, data: bytes) -> Path:
    path = folder / name
    path.write_bytes(data)
    return path


# ---------------------------------------------------------------- native rig files

NATIVE_PARTS = {"arm.skel": ("skeleton", (b"joints", b"joint ")),
                "arm.anim": ("animations", (b"clip", b"fps", b"frames", b"frame ", b"interp")),
                "arm.weights": ("weights", (b"vertices", b"influences", b"\n0 ")),
                "arm.obj": ("mesh", (b"\nv ", b"\nvn ", b"\nf "))}


@pytest.mark.parametrize("name, examples", [("arm.skel", 1200), ("arm.anim", 1200),
                                            ("arm.weights", 1000), ("arm.obj", 600)])
def test_native_files(work, name, examples):
    part, keywords = NATIVE_PARTS[name]

    @fuzz_settings(examples)
    @given(data=text_mutations((ARM / name).read_bytes(), keywords))
    def fuzz(data):
        path = write(work, name, data)
        files = {part: [path] if part == "animations" else path}
        must_fail_cleanly_or_hold(lambda: skincli.load(ARM, **files), outcomes)

    outcomes = Counter()
    fuzz()
    assert_mixed(outcomes)


# ---------------------------------------------------------------- glTF and GLB


@pytest.fixture(scope="module")
def models(work):
    found = {"generated": generated_model(), "morphs": generated_model(morphs=True),
             "arm": parse_glb(arm_as_glb(work))}
    return {**found, **shared_models()}


def test_gltf_fields_and_buffers(work, models):
    """Structured edits of the JSON and the buffer, written back as valid .gltf/.glb
    containers, so that they reach the accessor, skin and animation checks."""
    names = sorted(models)

    @fuzz_settings(3000)
    @given(data=st.data())
    def fuzz(data):
        doc, blobs = models[data.draw(st.sampled_from(names))]
        glb = len(blobs) == 1 and data.draw(st.booleans())
        if data.draw(st.booleans()):
            doc = data.draw(json_mutations(doc))
        blobs = data.draw(some_blob_mutated(blobs))
        if glb:
            path = write(work, "fuzz.glb", as_glb(doc, blobs))
        else:
            path = write(work, "fuzz.gltf", as_gltf(doc, blobs))
        must_fail_cleanly_or_hold(lambda: skincli.load(path), outcomes)

    outcomes = Counter()
    fuzz()
    assert_mixed(outcomes)


def test_glb_bytes(work, models):
    """Raw edits of whole GLB files: flips, words, truncation at every section."""
    bases = {name: as_glb(*models[name]) for name in ("generated", "arm", "RiggedSimple")
             if name in models}
    names = sorted(bases)

    @fuzz_settings(2500)
    @given(data=st.data())
    def fuzz(data):
        base = bases[data.draw(st.sampled_from(names))]
        path = write(work, "raw.glb", data.draw(byte_mutations(base, glb_sections(base))))
        must_fail_cleanly_or_hold(lambda: skincli.load(path), outcomes)

    outcomes = Counter()
    fuzz()
    assert_mixed(outcomes)


def test_gltf_text(work, models):
    """Raw edits of .gltf text: JSON syntax broken anywhere, numbers replaced."""
    base = as_gltf(*models["generated"])
    keywords = (b'"accessors"', b'"bufferViews"', b'"buffers"', b'"nodes"', b'"animations"')

    @fuzz_settings(1500)
    @given(data=text_mutations(base, keywords))
    def fuzz(data):
        path = write(work, "text.gltf", data)
        must_fail_cleanly_or_hold(lambda: skincli.load(path), outcomes)

    outcomes = Counter()
    fuzz()
    assert_mixed(outcomes)


def test_fox_with_texture(shared, work):
    """The largest fixture (24 joints, 3 clips, a PNG texture): fewer examples."""
    doc, blobs = parse_glb((GLTF_FIXTURES / "Fox.glb").read_bytes())

    @fuzz_settings(150)
    @given(data=st.data())
    def fuzz(data):
        mutated = data.draw(json_mutations(doc)) if data.draw(st.booleans()) else doc
        path = write(work, "fox.glb", as_glb(mutated, data.draw(some_blob_mutated(blobs))))
        must_fail_cleanly_or_hold(lambda: skincli.load(path), outcomes)

    outcomes = Counter()
    fuzz()
    assert_mixed(outcomes)


def test_external_buffers(shared, work):
    """SimpleSkin's four .bin files beside the .gltf: URIs and byte lengths edited."""
    folder = work / "SimpleSkin"
    if not folder.exists():
        shutil.copytree(GLTF_FIXTURES / "SimpleSkin" / "glTF", folder)
    doc = json.loads((folder / "SimpleSkin.gltf").read_text())

    @fuzz_settings(400)
    @given(mutated=json_mutations(doc))
    def fuzz(mutated):
        path = write(folder, "fuzz.gltf", dumps(mutated))
        must_fail_cleanly_or_hold(lambda: skincli.load(path), outcomes)

    outcomes = Counter()
    fuzz()
    assert_mixed(outcomes)


# ---------------------------------------------------------------- BVH

BVH_KEYWORDS = (b"HIERARCHY", b"ROOT", b"JOINT", b"End Site", b"OFFSET", b"CHANNELS", b"{",
                b"}", b"MOTION", b"Frames:", b"Frame Time:")


def trimmed_bvh(path: Path, frames: int = 6) -> bytes:
    """A fixture's hierarchy and its first frames: small, so each example is quick."""
    head, motion = path.read_bytes().split(b"MOTION", 1)
    lines = motion.strip().splitlines()
    return head + b"MOTION\nFrames: %d\n" % frames + lines[1] + b"\n" + b"\n".join(
        lines[2:2 + frames]) + b"\n"


def test_bvh(work):
    @fuzz_settings(2500)
    @given(data=text_mutations(make_bad().BVH.encode(), BVH_KEYWORDS))
    def fuzz(data):
        path = write(work, "fuzz.bvh", data)
        must_fail_cleanly_or_hold(lambda: skincli.load(path), outcomes)

    outcomes = Counter()
    fuzz()
    assert_mixed(outcomes)


@pytest.mark.parametrize("name", ["pybvh_bvh_example.bvh", "cmu_12_01_walk.bvh"])
def test_bvh_fixtures(shared, work, name):
    base = trimmed_bvh(BVH_FIXTURES / name)

    @fuzz_settings(400)
    @given(data=text_mutations(base, BVH_KEYWORDS))
    def fuzz(data):
        path = write(work, name, data)
        must_fail_cleanly_or_hold(lambda: skincli.load(path), outcomes)

    outcomes = Counter()
    fuzz()
    assert_mixed(outcomes)
