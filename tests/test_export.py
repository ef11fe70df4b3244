"""skincli export: .npz fields against the Python API and hand-composed BVH joints,
clamping and --loop, per-frame OBJ/PLY read back by trimesh, and outputs that cannot be
written refused before any work with nothing left behind."""


import numpy as np
import pytest

import skincli
from skincli import export as export_module
from skincli.cli import main
from tests.conftest import ARM
from tests.test_bvh import TINY, global_positions_by_hand


def export(capsys, *args):
    """Run `skincli export ARGS` through main(); -> (exit status, stderr lines)."""
    status = main(["export", *map(str, args)])
    return status, capsys.readouterr().err.strip().splitlines()


def test_npz_fields_match_the_python_api(tmp_path, capsys, arm_rig):
    out = tmp_path / "arm.npz"
    status, err = export(capsys, ARM, "-a", "bend", "--times", "0,0.3,0.55,1", "-o", out)
    assert status == 0 and err == [f"wrote {out}"]
    data = np.load(out)
    times = np.array([0, 0.3, 0.55, 1])
    np.testing.assert_array_equal(data["times"], times)
    pose = arm_rig.sample(times, "bend")
    assert data["positions"].dtype == np.float64
    assert data["positions"].shape == (4, arm_rig.mesh.vertex_count, 3)
    np.testing.assert_allclose(data["positions"], arm_rig.deform(pose), rtol=0, atol=1e-12)
    np.testing.assert_allclose(data["joints"], pose.translations, rtol=0, atol=1e-12)
    assert data["faces"].shape == (len(arm_rig.mesh.faces), 3)
    assert np.issubdtype(data["faces"].dtype, np.integer)
    np.testing.assert_array_equal(data["faces"], arm_rig.mesh.faces)
    skel_lines = [line.split() for line in (ARM / "arm.skel").read_text().splitlines()
                  if line.startswith("joint ")]
    assert data["joint_names"].tolist() == [words[1] for words in skel_lines]
    assert data["joint_parents"].tolist() == [-1, 0, 1]
    assert str(data["animation_name"]) == "bend"


def poser_of(rig, clip, times, loop=False):
    from skincli.frames import Poser, Posing

    return Poser(rig, Posing(clip, loop=loop), len(times))


def test_streamed_npz_equals_the_arrays_in_memory(tmp_path, monkeypatch, arm_rig):
    from skincli import frames

    monkeypatch.setattr(frames, "CHUNK_BYTES", 96 * arm_rig.mesh.vertex_count * 3)
    assert frames.chunk_size(arm_rig.mesh.vertex_count) == 3  # 11 frames: 4 chunks
    times = np.linspace(-0.2, 1.3, 11)
    chunks = []
    poser = poser_of(arm_rig, "wave", times, loop=True)
    export_module.write_npz(tmp_path / "s.npz", arm_rig, times, poser.chunks(times, normals=False),
                            "wave", "lbs", advance=chunks.append)
    assert chunks == [3, 3, 3, 2]
    pose = arm_rig.sample(times, "wave", loop=True)
    expected = {**export_module.npz_header(arm_rig, times, "wave", "lbs"),
                "positions": arm_rig.deform(pose), "joints": pose.translations}
    with np.load(tmp_path / "s.npz") as data:
        assert sorted(data.files) == sorted(expected)
        for name, array in expected.items():
            assert data[name].dtype == array.dtype and data[name].shape == array.shape, name
            np.testing.assert_array_equal(data[name], array)


def test_interrupted_npz_leaves_nothing_partial(tmp_path, monkeypatch, arm_rig):
    from skincli import frames

    monkeypatch.setattr(frames, "CHUNK_BYTES", 96 * arm_rig.mesh.vertex_count)
    out = tmp_path / "out.npz"
    out.write_bytes(b"previous")

    def interrupt(count):
        raise KeyboardInterrupt

    times = np.linspace(0, 1, 5)
    with pytest.raises(KeyboardInterrupt):
        export_module.write_npz(out, arm_rig, times, poser_of(arm_rig, 0, times).chunks(times),
                                "bend", "lbs", advance=interrupt)
    assert out.read_bytes() == b"previous" and [p.name for p in tmp_path.iterdir()] == ["out.npz"]


def test_max_influences_passes_through(tmp_path, capsys, arm_rig):
    out = tmp_path / "one.npz"
    assert export(capsys, ARM, "--times", "0.5", "--max-influences", "1", "-o", out)[0] == 0
    pose = arm_rig.sample(np.array([0.5]))
    expected = arm_rig.deform(pose, "lbs", 1)
    np.testing.assert_allclose(np.load(out)["positions"], expected, rtol=0, atol=1e-12)
    assert not np.allclose(expected, arm_rig.deform(pose))  # K = 1 really changes the arm


def test_frames_spec_gives_key_times(tmp_path, capsys, arm_rig):
    out = tmp_path / "frames.npz"
    assert export(capsys, ARM, "--frames", "1,3", "-o", out)[0] == 0
    clip = arm_rig.clip(0)
    np.testing.assert_allclose(np.load(out)["times"], clip.start + np.array([1, 3]) / clip.fps)


def test_times_outside_the_clip_clamp_unless_loop(tmp_path, capsys, arm_rig):
    clip = arm_rig.clip(0)
    start, end = clip.start, clip.start + clip.duration
    asked = [start - 0.5, start + 0.25, end + 0.3]
    text = ",".join(repr(t) for t in asked)
    assert export(capsys, ARM, "--times", text, "-o", tmp_path / "clamp.npz")[0] == 0
    assert export(capsys, ARM, "--times", text, "--loop", "-o", tmp_path / "loop.npz")[0] == 0
    clamped = np.load(tmp_path / "clamp.npz")["positions"]
    looped = np.load(tmp_path / "loop.npz")["positions"]
    ends = arm_rig.deform(arm_rig.sample(np.array([start, start + 0.25, end])))
    wrapped = start + np.mod(np.array(asked) - start, clip.duration)  # [end - 0.5, .., start + 0.3]
    around = arm_rig.deform(arm_rig.sample(wrapped))
    np.testing.assert_allclose(clamped, ends, atol=1e-12)
    np.testing.assert_allclose(looped, around, atol=1e-12)
    assert np.abs(clamped[2] - looped[2]).max() > 1e-3  # the two readings differ here


def test_bvh_npz_holds_joint_positions(shared, tmp_path, capsys):
    path = shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh"
    rig = skincli.load(path)
    frame = 301
    out = tmp_path / "walk.npz"
    status, _ = export(capsys, path, "--times", f"0,{float(rig.clip().times[frame])!r}", "-o", out)
    assert status == 0
    data = np.load(out)
    names, expected = global_positions_by_hand(path, frame)
    assert data["positions"].shape == (2, 38, 3) and data["joints"].shape == (2, 38, 3)
    np.testing.assert_array_equal(data["positions"], data["joints"])
    np.testing.assert_allclose(data["positions"][1], expected, atol=1e-9 * np.ptp(expected))
    assert data["faces"].shape == (0, 3) and np.issubdtype(data["faces"].dtype, np.integer)
    assert data["joint_names"].tolist() == names


def test_bvh_obj_has_joints_and_bones(tmp_path, capsys):
    bvh = tmp_path / "tiny.bvh"
    bvh.write_text(TINY)
    rig = skincli.load(bvh)
    out = tmp_path / "tiny.obj"
    assert export(capsys, bvh, "--times", "0", "-o", out)[0] == 0
    rows = [line.split() for line in out.read_text().splitlines()]
    vertices = np.array([[float(w) for w in r[1:]] for r in rows if r[0] == "v"])
    bones = [(int(r[1]) - 1, int(r[2]) - 1) for r in rows if r[0] == "l"]
    np.testing.assert_array_equal(vertices, rig.sample(0.0).translations)
    assert bones == [(int(p), c) for c, p in enumerate(rig.skeleton.parents) if p >= 0]


@pytest.mark.parametrize("suffix", ["obj", "ply"])
def test_per_frame_files_read_back_with_trimesh(tmp_path, capsys, arm_rig, suffix):
    trimesh = pytest.importorskip("trimesh")
    times = np.array([0.0, 0.4, 0.8])
    pattern = tmp_path / "frames" / f"%04d.{suffix}"
    status, err = export(capsys, ARM, "--times", "0,0.4,0.8", "-o", pattern)
    assert status == 0 and str(tmp_path / "frames" / f"0000.{suffix}") in err[-1]
    files = sorted((tmp_path / "frames").iterdir())
    assert [f.name for f in files] == [f"{i:04d}.{suffix}" for i in range(3)]
    positions, normals = arm_rig.deform(arm_rig.sample(times), normals=True)
    for i, file in enumerate(files):
        mesh = trimesh.load(file, process=False, maintain_order=True)
        np.testing.assert_allclose(mesh.vertices, positions[i], rtol=0, atol=1e-12)
        np.testing.assert_array_equal(mesh.faces, arm_rig.mesh.faces)
        np.testing.assert_allclose(mesh.vertex_normals, normals[i], atol=1e-6)


def test_many_frames_need_a_numbered_name(tmp_path, capsys):
    status, err = export(capsys, ARM, "--times", "0,0.5", "-o", tmp_path / "arm.obj")
    assert status == 1 and len(err) == 1 and "%04d" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_unwritable_output_is_reported_before_loading(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("not a folder")
    out = blocker / "sub" / "out.npz"
    # The rig does not exist either: the output is checked first, before any work.
    status, err = export(capsys, tmp_path / "missing_rig", "--times", "0", "-o", out)
    assert status == 1
    assert len(err) == 1 and err[0].startswith(f"skincli: error: {blocker / 'sub'}")
    assert "Traceback" not in "".join(err)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


@pytest.mark.parametrize("name", ["out.xyz", "out"])
def test_unknown_extension_is_refused(tmp_path, capsys, name):
    status, err = export(capsys, ARM, "--times", "0", "-o", tmp_path / name)
    assert status == 1 and len(err) == 1 and "unknown output type" in err[0]
    assert list(tmp_path.iterdir()) == []


def test_output_that_is_a_folder_is_refused(tmp_path, capsys):
    (tmp_path / "out.npz").mkdir()
    status, err = export(capsys, ARM, "--times", "0", "-o", tmp_path / "out.npz")
    assert status == 1 and "is a folder" in err[0]


@pytest.mark.skipif(not hasattr(__import__("os"), "geteuid") or __import__("os").geteuid() == 0,
                    reason="root writes into read-only folders anyway")
def test_read_only_folder_is_refused(tmp_path, capsys):
    folder = tmp_path / "locked"
    folder.mkdir()
    folder.chmod(0o555)
    try:
        status, err = export(capsys, ARM, "--times", "0", "-o", folder / "out.npz")
        assert status == 1 and "not writable" in err[0]
        assert list(folder.iterdir()) == []
    finally:
        folder.chmod(0o755)


def test_bad_rig_leaves_an_existing_output_untouched(tmp_path, capsys):
    bad = tmp_path / "bad.bvh"
    bad.write_text(TINY.replace("Frames: 2", "Frames: 5"))
    out = tmp_path / "out.npz"
    out.write_bytes(b"previous")
    status, err = export(capsys, bad, "--times", "0", "-o", out)
    assert status == 1 and len(err) == 1
    assert out.read_bytes() == b"previous"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.bvh", "out.npz"]


def test_times_and_frames_together_is_a_usage_error(tmp_path, capsys):
    status, _ = export(capsys, ARM, "--times", "0", "--frames", "0:2", "-o", tmp_path / "a.npz")
    assert status == 2 and list(tmp_path.iterdir()) == []


def test_quiet_silences_and_progress_shows_for_many_frames(tmp_path, capsys):
    assert main(["--quiet", "export", str(ARM), "--frames", "0:4", "--fps", "40",
                 "-o", str(tmp_path / "q.npz")]) == 0
    assert capsys.readouterr().err == ""
    status, err = export(capsys, ARM, "--frames", "0:4", "--fps", "40", "-o", tmp_path / "p.npz")
    assert status == 0 and any("41/41 frames" in line for line in err)
    assert len(np.load(tmp_path / "p.npz")["times"]) == 41


def test_glb_round_trip(tmp_path, capsys, arm_rig):
    out = tmp_path / "arm.glb"
    status, err = export(capsys, ARM, "-o", out)
    assert status == 0 and err == [f"wrote {out}"]
    again = skincli.load(out)
    times = np.linspace(0, 1, 9)
    for clip in arm_rig.animations:
        expected = arm_rig.deform(arm_rig.sample(times, clip.name))
        diagonal = np.linalg.norm(np.ptp(arm_rig.mesh.vertices, axis=0))
        np.testing.assert_allclose(again.deform(again.sample(times, clip.name)), expected,
                                   rtol=0, atol=1e-6 * diagonal)
    assert [p.name for p in tmp_path.iterdir()] == ["arm.glb"]  # no temporary left


REFERENCES = [("Fox_Walk_lbs", "Fox.glb"), ("Fox_Survey_dqs", "Fox.glb"),
              ("RiggedSimple_Anim_0_lbs", "RiggedSimple.glb"),
              ("SimpleSkin_Anim_0_lbs", "SimpleSkin/glTF-Embedded/SimpleSkin.gltf")]


@pytest.mark.parametrize("reference, model", REFERENCES)
def test_export_of_gltf_matches_blender(shared, tmp_path, capsys, reference, model):
    """End to end through the command: Blender's skinned positions, in the reference's
    vertex order, within 1e-5 of the bounding-box diagonal."""
    expected = np.load(shared / "fixtures" / "reference" / f"{reference}.npz")
    method = str(expected["method"])
    out = tmp_path / "out.npz"
    times = ",".join(repr(float(t)) for t in expected["times"])
    status, err = export(capsys, shared / "fixtures" / "gltf" / model, "--times", times,
                         "-a", int(expected["animation_index"]), "--skinning", method, "-o", out)
    assert status == 0, err
    positions = np.load(out)["positions"]
    diagonal = np.linalg.norm(np.ptp(expected["positions"].reshape(-1, 3), axis=0))
    assert positions.shape == expected["positions"].shape
    np.testing.assert_allclose(positions, expected["positions"], rtol=0, atol=1e-5 * diagonal)
