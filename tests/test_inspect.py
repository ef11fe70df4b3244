"""`skincli inspect` through the real entry point."""

import json
import subprocess
import sys

import numpy as np

import skincli
from tests.conftest import ARM, ROOT


def run(*args):
    return subprocess.run([sys.executable, "-m", "skincli", *args], capture_output=True, text=True,
                          cwd=ROOT)


def test_skeleton_tree_lists_every_joint_indented_under_its_parent():
    result = run("inspect", "skeleton", str(ARM))
    assert result.returncode == 0, result.stderr
    rows = [line for line in result.stdout.splitlines() if line.strip()[:1].isdigit()]
    rig = skincli.load(ARM)
    assert len(rows) == rig.skeleton.joint_count
    for row, name, parent in zip(rows, rig.skeleton.names, rig.skeleton.parents):
        depth = 0 if parent < 0 else 1 + (0 if rig.skeleton.parents[parent] < 0 else 1)
        assert f"  {'  ' * depth}{name} " in row


def test_skeleton_json_matches_the_rig():
    result = run("inspect", "skeleton", str(ARM), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    rig = skincli.load(ARM)
    assert [j["name"] for j in report["joints"]] == rig.skeleton.names
    assert [j["parent"] for j in report["joints"]] == rig.skeleton.parents.tolist()
    assert [j["index"] for j in report["joints"]] == list(range(rig.skeleton.joint_count))
    bind = np.linalg.inv(rig.skin.inverse_bind)[:, :3, 3]
    np.testing.assert_allclose([j["position"] for j in report["joints"]], bind, atol=1e-6)


def test_full_report_as_json():
    report = json.loads(run("inspect", str(ARM), "--json").stdout)
    assert report["animation"]["clip_count"] == 2
    assert report["animation"]["clips"][0]["frames"] == 5
    assert report["mesh"]["watertight"] and report["mesh"]["components"] == 1
    weights = report["weights"]
    assert weights["worst_sum_deviation"] < 1e-12
    assert sum(weights["influences_histogram"].values()) == weights["vertices"] == 52
    assert weights["joints_without_weight"] == []


def test_missing_rig_is_one_line_error_without_traceback(tmp_path):
    result = run("inspect", str(tmp_path / "missing.glb"))
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        f"skincli: error: {tmp_path / 'missing.glb'}: no such file or folder"]


def test_unknown_subject_is_a_usage_error():
    result = run("inspect", "bones", str(ARM))
    assert result.returncode == 2


def test_a_closed_surface_without_volume_is_reported_without_a_numpy_warning():
    import warnings

    from skincli import diagnose
    from skincli.model import Mesh, vertex_normals

    # A tetrahedron squashed flat: closed (every edge shared by two faces), volume 0.
    vertices = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0.25, 0.25, 0]])
    faces = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]], dtype=np.int32)
    rig = skincli.load(ARM)
    rig.mesh = Mesh(vertices, faces, vertex_normals(vertices, faces))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        report = diagnose.mesh_report(rig)
    assert report["watertight"] and report["volume"] == 0
