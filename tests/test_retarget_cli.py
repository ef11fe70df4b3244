"""--motion, --body and `skincli retarget` on the command line and in job lists; the
files written read back; bad input refused in one line."""

import json
import shutil

import numpy as np
import pytest

import skincli
from skincli.cli import main
from skincli.retarget import retarget
from tests.conftest import ROOT

SIZE = "64x48"


@pytest.fixture
def walk(shared):
    return shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh"


def run(capsys, *arguments):
    status = main(["-q", *arguments])
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def test_body_renders_a_bvh_on_the_mannequin(tmp_path, walk, capsys):
    common = ["--frames", "90", "--size", SIZE, "--backend", "osmesa"]
    assert run(capsys, "render", str(walk), "--body", *common, "-o", str(tmp_path / "a.png"))[0] == 0
    assert (
        run(capsys, "render", "mannequin", "--motion", str(walk), *common, "-o", str(tmp_path / "b.png"))[0]
        == 0
    )
    assert run(capsys, "render", "mannequin", *common, "-o", str(tmp_path / "c.png"))[0] == 0
    a, b, c = (np.asarray(__import__("PIL.Image").Image.open(tmp_path / f"{n}.png")) for n in "abc")
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_export_with_motion_plays_the_retargeted_clip(tmp_path, walk, capsys):
    out = tmp_path / "walk.npz"
    status, _, _ = run(
        capsys,
        "export",
        "mannequin",
        "--motion",
        str(walk),
        "--motion-clip",
        "0",
        "--frames",
        "10:12",
        "--fps",
        "key",
        "-o",
        str(out),
    )
    assert status == 0
    mannequin, source = skincli.load("mannequin"), skincli.load(walk)
    clip = retarget(source, 0, mannequin)
    times = np.load(out)["times"]
    np.testing.assert_allclose(times, clip.times[10:13])
    np.testing.assert_allclose(np.load(out)["joints"], mannequin.sample(times, clip).translations, atol=1e-12)


def test_plant_feet_reaches_the_solver(tmp_path, walk, capsys):
    out = tmp_path / "planted.npz"
    arguments = ["--motion", str(walk), "--frames", "150:152", "--fps", "key"]
    assert run(capsys, "export", "mannequin", *arguments, "--plant-feet", "-o", str(out))[0] == 0
    from skincli.retarget import prepare

    mannequin = skincli.load("mannequin")
    clip = prepare(skincli.load(walk), mannequin).clip(0, plant_feet=True)
    times = np.load(out)["times"]
    np.testing.assert_allclose(np.load(out)["joints"], mannequin.sample(times, clip).translations, atol=1e-12)
    status, _, err = run(capsys, "render", "mannequin", "--plant-feet", "-o", str(tmp_path / "x.png"))
    assert status == 2 and "go with --motion" in err


def test_weights_and_compare_take_motion_too(tmp_path, walk, capsys):
    assert (
        run(
            capsys,
            "weights",
            "mannequin",
            "--dominant",
            "--motion",
            str(walk),
            "--frames",
            "50",
            "--size",
            SIZE,
            "-o",
            str(tmp_path / "w.png"),
        )[0]
        == 0
    )
    assert (
        run(
            capsys,
            "compare",
            "mannequin",
            "--motion",
            str(walk),
            "--frames",
            "50",
            "--methods",
            "lbs,dqs",
            "--size",
            "96x64",
            "-o",
            str(tmp_path / "c.png"),
        )[0]
        == 0
    )
    assert (tmp_path / "w.png").stat().st_size and (tmp_path / "c.png").stat().st_size


# ---------------------------------------------------------------- skincli retarget


def world(rig, clip, names):
    """(F, N, 3) world positions of the named joints over the clip's keys."""
    positions = rig.sample(clip.times, clip).translations
    return positions[:, [rig.skeleton.names.index(n) for n in names]]


def test_retarget_writes_a_glb_that_reads_back(tmp_path, walk, capsys):
    out = tmp_path / "walk.glb"
    assert run(capsys, "retarget", "mannequin", "--motion", str(walk), "-o", str(out))[0] == 0
    mannequin = skincli.load("mannequin")
    expected = retarget(skincli.load(walk), 0, mannequin)
    written = skincli.load(out)
    assert [c.name for c in written.animations] == [expected.name]
    assert written.mesh.vertex_count == mannequin.mesh.vertex_count
    names = mannequin.skeleton.names
    np.testing.assert_allclose(
        world(written, written.animations[0], names), world(mannequin, expected, names), atol=2e-6
    )  # float32 in the file


def test_retarget_writes_a_bvh_of_the_target_skeleton(tmp_path, walk, capsys, shared):
    """Flair (rest rotations that are not the identity, three roots) walking, as BVH:
    read back by skincli's reader, every joint of Flair lands where the retargeted clip
    puts it."""
    out = tmp_path / "walk.bvh"
    flair_path = shared / "fixtures" / "fbx" / "Flair.fbx"
    assert run(capsys, "retarget", str(flair_path), "--motion", str(walk), "-o", str(out))[0] == 0
    flair = skincli.load(flair_path)
    expected = retarget(skincli.load(walk), 0, flair)
    written = skincli.load(out)
    assert written.clip(0).frame_count == expected.frame_count
    np.testing.assert_allclose(written.clip(0).times, expected.times, atol=1e-9)
    names = flair.skeleton.names
    assert set(names) <= set(written.skeleton.names)
    np.testing.assert_allclose(
        world(written, written.clip(0), names), world(flair, expected, names), atol=1e-3
    )


def test_retarget_writes_native_clips_and_resamples_uneven_keys(tmp_path, shared, capsys):
    out = tmp_path / "flair.anim"
    flair = shared / "fixtures" / "fbx" / "Flair.fbx"
    status, _, err = run(capsys, "retarget", "mannequin", "--motion", str(flair), "-o", str(out))
    assert status == 0
    mannequin = skincli.load("mannequin")
    written = skincli.load(ROOT / "assets" / "mannequin", animations=[str(out)])
    clip = retarget(skincli.load(flair), 0, mannequin)
    assert written.clip(0).fps == 30 and written.clip(0).frame_count == 31
    times = written.clip(0).times
    np.testing.assert_allclose(
        world(written, written.clip(0), mannequin.skeleton.names),
        mannequin.sample(times, clip).translations,
        atol=1e-6,
    )


# ---------------------------------------------------------------- inspect --map


def test_inspect_map_prints_the_map_the_unmapped_joints_and_the_scale(walk, capsys):
    status, out, _ = run(capsys, "inspect", "--map", str(walk), "mannequin")
    assert status == 0
    assert "LeftUpLeg" in out and "-> thigh_l  [thigh_l]" in out
    assert "unmapped source joints (15): LHipJoint" in out and "unmapped target joints (0): none" in out
    assert "scale: 0.0609" in out and "unit about 7 cm (guessed)" in out
    status, out, _ = run(capsys, "inspect", "--map", str(walk), "mannequin", "--json")
    found = json.loads(out)
    assert found["target"]["unit"] == "m (guessed)" and len(found["map"]) == 22
    assert found["source"]["up"] == "+Y" and found["source"]["forward"] == "+Z"


# ---------------------------------------------------------------- job lists


def test_batch_reads_motion_and_map_columns(tmp_path, walk, capsys):
    shutil.copy(walk, tmp_path / "walk.bvh")
    mannequin = ROOT / "assets" / "mannequin"
    (tmp_path / "jobs.csv").write_text(
        f"name,rig,motion,map,frames,size,backend\nwalk,{mannequin},walk.bvh,auto,90,{SIZE},osmesa\n"
    )
    assert (
        main(["batch", str(tmp_path / "jobs.csv"), "-o", str(tmp_path / "out"), "--workers", "1", "--quiet"])
        == 0
    )
    assert (
        run(
            capsys,
            "render",
            "mannequin",
            "--motion",
            str(walk),
            "--frames",
            "90",
            "--size",
            SIZE,
            "--backend",
            "osmesa",
            "-o",
            str(tmp_path / "direct.mp4"),
        )[0]
        == 0
    )
    import imageio.v3 as iio

    assert np.array_equal(iio.imread(tmp_path / "out" / "walk.mp4"), iio.imread(tmp_path / "direct.mp4"))


# ---------------------------------------------------------------- refusals


def test_bad_motion_input_is_refused_in_one_line(tmp_path, walk, capsys):
    still = tmp_path / "still"
    still.mkdir()
    for part in ("mannequin.skel", "mannequin.obj", "mannequin.weights"):
        shutil.copy(ROOT / "assets" / "mannequin" / part, still / part)
    out = str(tmp_path / "x.png")
    status, _, err = run(capsys, "render", "mannequin", "--motion", str(still), "-o", out)
    assert status == 1 and err.strip().endswith("still: has no animations to retarget")
    assert len(err.strip().splitlines()) == 1
    (tmp_path / "bad.map").write_text("Hips hips\nLeftUpLeg nowhere\n")
    status, _, err = run(
        capsys, "render", "mannequin", "--motion", str(walk), "--map", str(tmp_path / "bad.map"), "-o", out
    )
    assert status == 1 and "bad.map:line 2: the target has no joint named 'nowhere'" in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    status, _, err = run(
        capsys, "render", "mannequin", "--motion", str(ROOT / "tests" / "data" / "arm"), "-o", out
    )
    assert status == 1 and "cannot map" in err and len(err.strip().splitlines()) == 1
    status, _, err = run(capsys, "render", "mannequin", "--motion", str(walk), "-a", "idle", "-o", out)
    assert status == 2 and "--motion-clip" in err
    status, _, err = run(capsys, "render", "mannequin", "--motion-clip", "0", "-o", out)
    assert status == 2 and "go with --motion" in err
    status, _, err = run(
        capsys, "retarget", "mannequin", "--motion", str(walk), "-o", str(tmp_path / "x.obj")
    )
    assert status == 2 and ".glb, .anim, .bvh" in err
