"""The benchmark suite runs, and the rigs it builds for itself are what it says they
are (speed is never asserted: the figures live in bench/results.json)."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # bench/ is not an installed package

from bench import end_to_end  # noqa: E402
from tests import rigs  # noqa: E402
from bench.report import Row  # noqa: E402


@pytest.mark.slow
def test_quick_startup_section_prints_measured_rows():
    result = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--quick", "--only",
                             "startup", "--runs", "1"], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    help_row = next(line for line in result.stdout.splitlines() if "| skincli --help |" in line)
    value = help_row.split("|")[3].strip()
    assert value.endswith(" s") and float(value.split()[0]) > 0


def test_unknown_section_is_refused():
    result = subprocess.run([sys.executable, str(ROOT / "bench" / "run.py"), "--only", "nosuch"],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and "unknown section nosuch" in result.stderr


def test_bending_ellipsoid_is_closed_and_bends_only_its_top():
    from skincli.render.geometry import is_closed_outward

    rig = rigs.bending_ellipsoid(3)
    mesh = rig.mesh
    assert is_closed_outward(mesh.vertices, mesh.faces)
    np.testing.assert_allclose(rig.skin.weights.sum(axis=1), 1.0)
    rest, bent = rig.deform(rig.sample(np.array([0.0, 1.0])))
    np.testing.assert_allclose(rest, mesh.vertices, atol=1e-12)
    low = mesh.vertices[:, 1] < 0.8  # below the blend zone: weight 1 on the root
    np.testing.assert_allclose(bent[low], mesh.vertices[low], atol=1e-12)
    # Above the blend zone the top turns rigidly about the joint at y = 1: distances
    # to the joint are kept.
    high = mesh.vertices[:, 1] > 1.2
    joint = np.array([0.0, 1.0, 0.0])
    np.testing.assert_allclose(np.linalg.norm(bent[high] - joint, axis=1),
                               np.linalg.norm(mesh.vertices[high] - joint, axis=1), atol=1e-9)
    assert np.abs(bent[high] - mesh.vertices[high]).max() > 0.1


def test_grid_faces_cover_every_cell_once_with_upward_normals():
    rows, cols = 4, 5
    faces = rigs.grid_faces(rows, cols)
    assert faces.shape == (2 * (rows - 1) * (cols - 1), 3)
    x, z = np.meshgrid(np.arange(cols, dtype=float), np.arange(rows, dtype=float))
    points = np.stack([x.ravel(), np.zeros(x.size), z.ravel()], axis=1)
    a, b, c = (points[faces[:, i]] for i in range(3))
    normals = np.cross(b - a, c - a)
    np.testing.assert_allclose(normals[:, 1], 1.0)  # each triangle half a unit cell, facing +y
    assert len({tuple(sorted(f)) for f in faces.tolist()}) == len(faces)


def test_skinned_grid_round_trips_through_glb(tmp_path):
    import skincli
    from skincli.formats.gltf import write_glb

    rig = rigs.skinned_grid(20, 30, joints=6)
    np.testing.assert_allclose(rig.skin.weights.sum(axis=1), 1.0)
    path = tmp_path / "grid.glb"
    write_glb(rig, path)
    loaded = skincli.load(str(path))
    np.testing.assert_allclose(loaded.mesh.vertices, rig.mesh.vertices, atol=1e-6)
    times = np.array([0.5, 1.0])
    np.testing.assert_allclose(loaded.deform(loaded.sample(times)), rig.deform(rig.sample(times)),
                               atol=1e-5)


def test_parallel_results_become_rows():
    given = Row("end-to-end", "jobs 2", 3.0, "s", baseline=4.5, baseline_name="jobs 1")
    rows = end_to_end.as_rows({"row": given, "jobs1": {"value": 4.5, "note": "240 frames"},
                               "batch_s": 12.0, "frames": "not a number"})
    assert rows[0] is given
    assert (rows[1].name, rows[1].value, rows[1].unit, rows[1].note) == ("jobs1", 4.5, "s", "240 frames")
    assert (rows[2].name, rows[2].value) == ("batch_s", 12.0)
    assert len(rows) == 3


def test_the_jobs_ceiling_is_amdahls_law_over_the_traced_runs():
    from bench.bench_parallel import ceiling

    # 1 s to the first picture, then 6 CPU-seconds in 4 s (1.5 cores): on 2 cores the
    # frames take 3 s at best, 4 s in all, 5 / 4 = 1.25x; on 4 cores 1 + 1.5 s.
    traces = [{"wall_s": 5.0, "first_frame_s": 1.0, "busy_after_s": 6.0},
              {"wall_s": 7.0, "first_frame_s": 1.0, "busy_after_s": 6.0}]
    two = ceiling(traces, cores=2)
    assert two["runs"][0]["best_s"] == pytest.approx(4.0)
    assert two["runs"][0]["ratio"] == pytest.approx(1.25)
    assert two["runs"][0]["cores_after"] == pytest.approx(1.5)
    assert two["runs"][1]["cores_after"] == pytest.approx(1.0)
    assert two["wall_s"] == pytest.approx(6.0)  # medians over the runs
    assert two["ratio"] == pytest.approx((1.25 + 1.75) / 2)
    assert ceiling(traces[:1], cores=4)["best_s"] == pytest.approx(2.5)


def test_split_frames_halves_cover_the_whole_range():
    from bench.bench_parallel import split_frames

    assert split_frames("0:48") == ("0:24", "24:48")
    assert split_frames("3:12") == ("3:7", "7:12")


@pytest.mark.slow
def test_traced_render_records_the_first_picture_and_the_cpu_time(tmp_path):
    if not Path("/proc/stat").exists():
        pytest.skip("reads Linux's /proc/stat")
    import json
    import os

    traces, video = tmp_path / "traces.jsonl", tmp_path / "cat.gif"
    env = {**os.environ, "PYOPENGL_PLATFORM": "osmesa"}
    for _ in range(2):  # each run appends a line
        subprocess.run([sys.executable, str(ROOT / "bench" / "traced_render.py"), str(traces), "--",
                        "-q", "render", "--frames", "0:4", "--size", "64x48", "-o", str(video)],
                       check=True, env=env)
    lines = [json.loads(line) for line in traces.read_text().splitlines()]
    assert len(lines) == 2 and video.exists()
    for trace in lines:
        assert trace["frames"] == 5
        assert 0 < trace["first_frame_s"] < trace["wall_s"]
        assert trace["busy_before_s"] > 0 and trace["busy_after_s"] >= 0
