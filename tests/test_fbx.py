"""FBX reader: Blender's and ufbx's results on the shared Mixamo dancer, ufbx's own
evaluation read directly in the test, a small ASCII FBX written by the test itself
(tests/fbx_ascii.py) with hand-computed expectations, one test per kind of bad input,
and a fuzz run in a process of its own (a crash of the C loader fails the test).
"""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import skincli
from skincli.errors import SkincliError
from tests.conftest import ARM, ROOT, SHARED
from tests.fbx_ascii import TEXTURE_FIELDS, TRIANGLE, TRIANGLE_NODE_TRANSLATION, write_fbx

FBX = SHARED / "fixtures" / "fbx"
FLAIR = FBX / "Flair.fbx"
MORPH = FBX / "morph_test.fbx"
REFERENCE = SHARED / "fixtures" / "reference" / "fbx__Flair.npz"

needs_ufbx = pytest.mark.skipif(importlib.util.find_spec("ufbx") is None,
                                reason="ufbx is not installed (pip install 'skincli[fbx]')")
needs_fixtures = pytest.mark.skipif(not FBX.is_dir(), reason="../shared/fixtures/fbx is absent")
pytestmark = needs_ufbx


def diagonal(points) -> float:
    flat = np.asarray(points).reshape(-1, 3)
    return float(np.linalg.norm(flat.max(0) - flat.min(0)))


def python(*args, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=ROOT,
                          timeout=kwargs.pop("timeout", 300), **kwargs)


@pytest.fixture(scope="module")
def flair():
    if not FLAIR.exists():
        pytest.skip("../shared/fixtures/fbx/Flair.fbx is absent")
    return skincli.load(FLAIR)


@pytest.fixture(scope="module")
def reference():
    if not REFERENCE.exists():
        pytest.skip("../shared/fixtures/reference/fbx__Flair.npz is absent")
    return np.load(REFERENCE)


def ufbx_read(path, extract):
    """Run ``extract(ufbx, scene, access)`` on a scene opened by ufbx itself (with the
    reader's safe open/close protocol, which tests below check on its own)."""
    from skincli.formats.fbx.scene import read_scene

    return read_scene(Path(path), extract)


# ---------------------------------------------------------------- Flair against Blender and ufbx


@needs_fixtures
def test_flair_vertex_order_is_the_files(flair, reference):
    names = [str(n) for n in reference["mesh_names"]]
    assert names == ["Beta_Surface", "Beta_Joints"]
    assert flair.mesh.vertex_count == int(reference["mesh_counts"].sum()) == 24746
    expected = ufbx_read(FLAIR, lambda ufbx, scene, a: [
        a.array(a.attr(node, "mesh"), "vertices", float)
        for node in a.items(a.attr(scene, "nodes")) if a.attr(node, "mesh") is not None])
    np.testing.assert_array_equal(flair.mesh.vertices, np.concatenate(expected))
    np.testing.assert_array_equal(reference["mesh_offsets"], [0, len(expected[0])])


@needs_fixtures
def test_flair_on_keys_matches_blender(flair, reference):
    kinds = [str(k) for k in reference["time_kinds"]]
    on_keys = [i for i, kind in enumerate(kinds) if kind in ("zero", "on_key", "end")]
    times = reference["times"][on_keys]
    positions = flair.deform(flair.sample(times, animation="mixamo.com"))
    error = np.abs(positions - reference["positions"][on_keys]).max(axis=(1, 2))
    relative = error / diagonal(reference["positions_ufbx"])
    print("on keys vs Blender, max error / diagonal:", relative)
    assert relative.max() <= 1e-4


@needs_fixtures
def test_flair_between_keys_matches_ufbx_curves(flair, reference):
    kinds = [str(k) for k in reference["time_kinds"]]
    between = [i for i, kind in enumerate(kinds) if kind == "between"]
    positions = flair.deform(flair.sample(reference["times"][between], animation="mixamo.com"))
    expected = reference["positions_ufbx"][between]
    relative = np.abs(positions - expected).max(axis=(1, 2)) / diagonal(reference["positions_ufbx"])
    print("between keys vs ufbx, max error / diagonal:", relative)
    assert relative.max() <= 1e-4
    # Blender's importer drops the tangents: between keys it is far from the curves.
    blender = np.abs(positions - reference["positions"][between]).max()
    assert blender > 10 * np.abs(positions - expected).max()


def ufbx_local_transforms(times):
    """Every node's local (t, q) as ufbx evaluates the mixamo.com stack at ``times``."""
    def extract(ufbx, scene, a):
        stack = next(s for s in a.items(a.attr(scene, "anim_stacks")) if s.name == "mixamo.com")
        anim = a.attr(stack, "anim")
        found = {}
        for node in a.items(a.attr(scene, "nodes"))[1:]:
            rows = [ufbx.evaluate_transform(anim, node, float(t)) for t in times]
            found[node.name] = (np.array([r.translation for r in rows]),
                                np.array([r.rotation for r in rows]))
        return found
    return ufbx_read(FLAIR, extract)


def quaternion_matrices(q):
    x, y, z, w = np.moveaxis(q / np.linalg.norm(q, axis=-1, keepdims=True), -1, 0)
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
                     np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
                     np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)],
                    -2)


def skinned_with_matrices(rig, translations, rotations):
    """Linear blend skinning of the rig's mesh with plain 4x4 matrices (no skincli pose
    or skin code): local (T, J, 3) / (T, J, 4) -> (T, V, 3)."""
    local = np.zeros(translations.shape[:2] + (4, 4))
    local[..., :3, :3] = quaternion_matrices(rotations)
    local[..., :3, 3] = translations
    local[..., 3, 3] = 1.0
    world = local.copy()
    for j, parent in enumerate(rig.skeleton.parents):
        if parent >= 0:
            world[:, j] = world[:, parent] @ local[:, j]
    bones = world[:, rig.skin.joints] @ rig.skin.inverse_bind
    vertices = np.append(rig.mesh.vertices, np.ones((rig.mesh.vertex_count, 1)), axis=1)
    out = np.zeros((len(translations), rig.mesh.vertex_count, 3))
    for k in range(rig.skin.influence_count):
        moved = np.einsum("tvij,vj->tvi", bones[:, rig.skin.indices[:, k]], vertices)[..., :3]
        out += rig.skin.weights[:, k, None] * moved
    return out


@needs_fixtures
def test_flair_follows_ufbx_curves_at_many_times_between_keys(flair):
    """The clip against ufbx's own evaluation of the curves at 40 times that are no key,
    skinned both ways with plain matrices: within 1e-4 of the diagonal everywhere."""
    frames = np.arange(40) * 0.75 + 0.37  # never a key: keys lie on 0.1-frame multiples
    times = frames / 30.0
    truth = ufbx_local_transforms(times)
    names = flair.skeleton.names
    t = np.stack([truth[n][0] for n in names], 1)
    q = np.stack([truth[n][1] for n in names], 1)
    expected = skinned_with_matrices(flair, t, q)
    from skincli.sample import sample_clip

    sampled_t, sampled_q, _ = sample_clip(flair.clip("mixamo.com"), times)
    positions = skinned_with_matrices(flair, sampled_t, sampled_q)
    relative = np.abs(positions - expected).max() / diagonal(expected)
    print(f"40 times between keys vs ufbx: max error / diagonal {relative:.2e}")
    assert relative <= 1e-4
    # The same pipeline through skincli's own posing and skinning agrees with the matrices.
    np.testing.assert_allclose(flair.deform(flair.sample(times, animation="mixamo.com")),
                               positions, atol=1e-7 * diagonal(expected))


@needs_fixtures
def test_flair_clips_metadata_and_empty_stack(flair):
    assert [c.name for c in flair.animations] == ["mixamo.com"]
    clip = flair.animations[0]
    assert clip.fps == 30.0 and clip.start == 0.0 and clip.duration == pytest.approx(1.0)
    m = flair.metadata
    assert (m["unit"], m["unit_scale_factor"], m["up"], m["front"]) == ("cm", 1.0, "+Y", "+Z")
    assert m["format"] == "FBX 7.7 binary" and m["empty_animation_stacks"] == ["Take 001"]
    assert flair.findings == []
    np.testing.assert_allclose([g.base_color[:3] for g in flair.mesh.groups],
                               [(0.837, 0.3023, 0.2637), (0.3333, 0.1245, 0.1010)], atol=1e-3)


@needs_fixtures
def test_inspect_shows_file_section_skeleton_and_clips():
    result = python("-m", "skincli", "inspect", str(FLAIR))
    assert result.returncode == 0, result.stderr
    text = result.stdout
    for expected in ("format: FBX 7.7 binary", "unit: cm", "UnitScaleFactor: 1", "up axis: +Y",
                     "front axis: +Z", "animation stacks without keys (not clips): Take 001",
                     "skeleton: 67 joints", "[0] mixamo.com:", "mixamorig:Hips"):
        assert expected in text, expected
    report = json.loads(python("-m", "skincli", "inspect", "file", str(FLAIR), "--json").stdout)
    assert report["unit_meters"] == 0.01 and report["up"] == "+Y"
    cat = python("-m", "skincli", "inspect", "--json").stdout
    assert "file" not in json.loads(cat)  # only rigs whose file declares something


@needs_fixtures
@pytest.mark.slow
def test_export_glb_skins_like_the_fbx(flair, tmp_path, reference):
    out = tmp_path / "flair.glb"
    result = python("-m", "skincli", "export", str(FLAIR), "-a", "mixamo.com", "-o", str(out))
    assert result.returncode == 0, result.stderr
    from skincli.formats.gltf import read_gltf

    back = read_gltf(out)
    times = np.concatenate([reference["times"], np.linspace(0, 1, 7)])
    expected = flair.deform(flair.sample(times, animation="mixamo.com"))
    positions = back.deform(back.sample(times, animation="mixamo.com"))
    assert np.abs(positions - expected).max() <= 1e-5 * diagonal(expected)


@needs_fixtures
@pytest.mark.slow
def test_render_png_shows_the_coloured_dancer(tmp_path):
    out = tmp_path / "flair.png"
    result = python("-m", "skincli", "render", str(FLAIR), "-a", "mixamo.com", "--frames", "10",
                    "-o", str(out), env={**os.environ, "PYOPENGL_PLATFORM": "osmesa"})
    assert result.returncode == 0, result.stderr
    import imageio.v3 as iio

    pixels = np.asarray(iio.imread(out))[..., :3].astype(float)
    salmon = (pixels[..., 0] > 1.6 * pixels[..., 2]) & (pixels[..., 0] > 120)
    assert salmon.mean() > 0.05  # the skin colour (DiffuseColor 0.84, 0.30, 0.26) is drawn


# ---------------------------------------------------------------- morph_test.fbx


@needs_fixtures
def test_morph_target_read_as_the_file_stores_it():
    rig = skincli.load(MORPH)

    def shapes(ufbx, scene, a):
        found = []
        for blend in a.items(a.attr(scene, "blend_deformers")):
            for channel in a.items(a.attr(blend, "channels")):
                shape = a.attr(channel, "target_shape")
                found.append((channel.name, float(channel.weight),
                              a.array(shape, "offset_vertices", np.int64),
                              a.array(shape, "position_offsets", float).reshape(-1, 3)))
        node = next(n for n in a.items(a.attr(scene, "nodes")) if a.attr(n, "mesh") is not None)
        mesh = a.attr(node, "mesh")
        return found, a.array(mesh, "vertices", float).reshape(-1, 3), node.name

    found, corners, node_name = ufbx_read(MORPH, shapes)
    morphs = rig.mesh.morphs
    assert morphs.names == [name for name, _, _, _ in found] == ["Key 1"]
    np.testing.assert_array_equal(morphs.defaults, [w for _, w, _, _ in found])
    dense = np.zeros((1, rig.mesh.vertex_count, 3))
    dense[0, morphs.vertices] = morphs.positions[0]
    expected = np.zeros_like(dense)
    expected[0, found[0][2]] = found[0][3]
    np.testing.assert_allclose(dense, expected, atol=1e-12)
    assert len(found[0][2]) == 2 and not np.allclose(found[0][3], 0)
    # An unskinned cube: its 8 corners in file order, one rigid bone on its node.
    np.testing.assert_array_equal(rig.mesh.vertices, corners)
    assert rig.skin.bone_count == 1 and rig.skeleton.names[rig.skin.joints[0]] == node_name
    np.testing.assert_array_equal(rig.skin.inverse_bind[0], np.eye(4))
    assert rig.animations == [] and rig.metadata["fps"] == 24.0


# ---------------------------------------------------------------- a small file of our own


@pytest.fixture
def small(tmp_path):
    return write_fbx(tmp_path / "small.fbx")


def turn_z(points, angle, pivot):
    c, s = np.cos(angle), np.sin(angle)
    relative = np.asarray(points, float) - pivot
    return np.stack([c * relative[:, 0] - s * relative[:, 1], s * relative[:, 0] + c * relative[:, 1],
                     relative[:, 2]], 1) + pivot


def test_small_file_skins_and_animates_as_computed_by_hand(small):
    rig = skincli.load(small)
    assert rig.skeleton.names == ["quad", "triangle", "root", "tip"]
    assert rig.mesh.vertex_count == 4 + 3 and len(rig.mesh.faces) == 3  # quad fanned into 2
    quad = np.array([(0, 0, 0), (1, 0, 0), (1, 2, 0), (0, 2, 0)], float)
    triangle = np.array(TRIANGLE) + TRIANGLE_NODE_TRANSLATION
    for t in (0.0, 0.25, 0.5, 1.0):  # linear keys 0 -> 90 degrees about Z over 1 s
        angle = np.radians(90.0 * t)
        expected = np.concatenate([quad[:2], turn_z(quad[2:], angle, (0, 1, 0)), triangle])
        np.testing.assert_allclose(rig.deform(rig.sample(t, 0)), expected, atol=1e-9)
    assert rig.mesh.groups[0].base_color == (1.0, 0.0, 0.0, 1.0)
    np.testing.assert_allclose(rig.mesh.uv[:4], [(0, 0), (1, 0), (1, 1), (0, 1)])
    assert rig.metadata["format"] == "FBX 7.4 ASCII" and rig.findings == []


def test_diffuse_texture_found_beside_the_file(tmp_path):
    import imageio.v3 as iio

    image = np.array([[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]], np.uint8)
    iio.imwrite(tmp_path / "checker.png", image)
    rig = skincli.load(write_fbx(tmp_path / "textured.fbx", **TEXTURE_FIELDS))
    group = rig.mesh.groups[0]
    np.testing.assert_array_equal(group.texture, image)  # top row first, as decoded
    assert group.base_color == (1.0, 0.0, 0.0, 1.0) and rig.findings == []
    (tmp_path / "checker.png").unlink()
    missing = skincli.load(tmp_path / "textured.fbx")
    assert missing.mesh.groups[0].texture is None
    assert [f.code for f in missing.findings] == ["IMAGE_UNREADABLE"]


def test_weights_off_one_are_normalized_with_a_warning(tmp_path):
    rig = skincli.load(write_fbx(tmp_path / "w.fbx", tip_weights="*2 {\n a: 0.5,0.5\n}"))
    assert [f.code for f in rig.findings] == ["ACCESSOR_WEIGHTS_NON_NORMALIZED"]
    np.testing.assert_allclose(rig.skin.weights.sum(axis=1), 1.0)


def test_control_points_no_cluster_weighs_move_with_the_mesh_node(tmp_path):
    rig = skincli.load(write_fbx(tmp_path / "u.fbx", tip_indexes="*1 {\n a: 2\n}",
                                 tip_weights="*1 {\n a: 1\n}"))
    assert [f.code for f in rig.findings] == ["FBX_UNWEIGHTED_VERTICES"]
    moved = rig.deform(rig.sample(1.0, 0))
    np.testing.assert_allclose(moved[3], (0, 2, 0), atol=1e-9)  # the quad node never moves


# ---------------------------------------------------------------- bad files


def error_of(path) -> SkincliError:
    with pytest.raises(SkincliError) as caught:
        skincli.load(path)
    error = caught.value
    assert "\n" not in str(error) and str(path) in str(error)
    return error


BROKEN = {
    "cluster_without_bone": ({"tip_bone_connection": ""}, "FBX_CLUSTER_NO_BONE",
                             "mesh 'quad' cluster 'tip_cluster'"),
    "nan_in_curve": ({"key_values": "*2 {\n a: 0,nan\n}"}, "FBX_CURVE_NON_FINITE",
                     "animation stack 'turn' node 'tip'"),
    "cluster_index_past_the_mesh": ({"tip_indexes": "*2 {\n a: 2,99\n}"},
                                    "FBX_CLUSTER_VERTEX_OOB", "mesh 'quad' cluster 'tip_cluster'"),
    "negative_weight": ({"tip_weights": "*2 {\n a: 1,-1\n}"}, "ACCESSOR_WEIGHTS_NEGATIVE",
                        "mesh 'quad' control point 3"),
}


@pytest.mark.parametrize("case", sorted(BROKEN))
def test_broken_small_file_is_one_line_naming_the_place(tmp_path, case):
    fields, code, place = BROKEN[case]
    path = write_fbx(tmp_path / f"{case}.fbx", **fields)
    error = error_of(path)
    assert error.code == code and error.finding.place == place, str(error)


def test_wrong_magic_empty_and_truncated_files(tmp_path, small):
    text = small.read_bytes()
    cases = {"garbage.fbx": (b"NOT AN FBX FILE\x00" * 64, "FBX_INVALID"),
             "empty.fbx": (b"", "FILE_EMPTY")}
    if FLAIR.exists():
        flair = FLAIR.read_bytes()
        cases["head.fbx"] = (flair[:27], "FBX_TRUNCATED")
        cases["half.fbx"] = (flair[:len(flair) // 2], "FBX_TRUNCATED")
    cases["cut.fbx"] = (text[:len(text) // 3], "FBX_INVALID")
    for name, (data, code) in cases.items():
        path = tmp_path / name
        path.write_bytes(data)
        assert error_of(path).code == code, name


@needs_fixtures
def test_huge_declared_array_count_is_refused_without_allocating_it(tmp_path):
    """A binary array header claiming 2^31 doubles: refused, memory stays small."""
    data = bytearray(FLAIR.read_bytes())
    at = data.find(b"\x08Vertices") + 9
    assert data[at:at + 1] == b"d"
    data[at + 1:at + 5] = (2**31 - 1).to_bytes(4, "little")
    path = tmp_path / "huge.fbx"
    path.write_bytes(bytes(data))
    script = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (6 << 30, 6 << 30))\n"
              "import skincli\nfrom skincli.errors import SkincliError\n"
              f"try:\n    skincli.load({str(path)!r})\nexcept SkincliError as e:\n    print(e.code)\n")
    result = python("-c", script)
    assert result.returncode == 0 and result.stdout.strip() in ("FILE_SIZE_LIMIT", "FBX_INVALID"), \
        result.stdout + result.stderr


def test_without_ufbx_the_error_names_the_extra(small, monkeypatch):
    monkeypatch.setitem(sys.modules, "ufbx", None)  # import ufbx now raises ImportError
    error = error_of(small)
    assert error.code == "FBX_SUPPORT_MISSING" and "pip install 'skincli[fbx]'" in str(error)


# ---------------------------------------------------------------- the binding, in processes of their own


@needs_fixtures
def test_load_then_interpreter_exit_is_clean():
    """ufbx 0.0.5 crashes at exit when wrappers outlive their scene: the reader leaves
    none, even through garbage collection, repeated loads and an error."""
    script = (
        "import gc, skincli\nfrom skincli.errors import SkincliError\n"
        f"rigs = [skincli.load({str(FLAIR)!r}) for _ in range(2)]\n"
        "gc.collect()\n"
        f"morph = skincli.load({str(MORPH)!r})\n"
        "try:\n    skincli.load('/dev/null/x.fbx')\nexcept SkincliError:\n    pass\n"
        "import ufbx\nassert not [o for o in gc.get_objects() if isinstance(o, ufbx.Context)]\n"
        "print(rigs[0].mesh.vertex_count)\n")
    result = python("-X", "dev", "-c", script)
    assert result.returncode == 0, result.stderr[-2000:]
    assert result.stderr == "" and result.stdout.strip() == "24746"


def test_error_inside_the_scene_closes_it_cleanly(tmp_path):
    path = write_fbx(tmp_path / "bad.fbx", tip_indexes="*2 {\n a: 2,99\n}")
    script = ("import gc, skincli\nfrom skincli.errors import SkincliError\n"
              "for _ in range(3):\n    try:\n"
              f"        skincli.load({str(path)!r})\n    except SkincliError:\n        gc.collect()\n"
              "print('ok')\n")
    result = python("-X", "dev", "-c", script)
    assert result.returncode == 0 and result.stdout.strip() == "ok" and result.stderr == "", \
        result.stderr[-2000:]


def test_help_and_other_formats_do_not_import_ufbx():
    script = ("import sys, skincli\nfrom skincli.cli import cli\n"
              "try:\n    cli.main(['--help'], standalone_mode=False)\nexcept SystemExit:\n    pass\n"
              f"skincli.load({str(ARM)!r})\n"
              "print('ufbx' in sys.modules)\n")
    result = python("-c", script)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip().splitlines()[-1] == "False"


def test_fuzzed_files_give_a_rig_or_one_line_error_never_a_crash(tmp_path, small):
    bases = [str(small)]
    if MORPH.exists():
        bases.append(str(MORPH))
    scale = float(os.environ.get("SKINCLI_FUZZ_SCALE", "1"))
    outcomes = {}
    for seed in (1, 2):
        result = python(str(ROOT / "tests" / "fbx_fuzz_worker.py"), str(tmp_path), str(seed),
                        str(max(1, round(800 * scale))), *bases, timeout=900)
        assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
        for code, n in json.loads(result.stdout.strip().splitlines()[-1])["outcomes"].items():
            outcomes[code] = outcomes.get(code, 0) + n
    print(outcomes)
    assert outcomes.get("read", 0) > 0 and len(outcomes) >= 4, outcomes


@needs_fixtures
@pytest.mark.slow
def test_fuzzed_flair_never_crashes(tmp_path):
    result = python(str(ROOT / "tests" / "fbx_fuzz_worker.py"), str(tmp_path), "11", "60",
                    str(FLAIR), timeout=900)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
