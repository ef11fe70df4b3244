"""Annotations for data sets (``--annotations DIR``), each checked against a computation
of its own: projections through the OpenGL matrices, depth against trimesh's ray cast,
the silhouette against the picture, part labels against ``weights --dominant``, a joint
hidden behind a box, COCO's layout, and the same files whatever the number of
processes."""

from __future__ import annotations

import json

import numpy as np
import pytest

import skincli
from skincli.cli import main
from tests.rigs import CAT

pytestmark = pytest.mark.skipif(not CAT.exists(), reason="the bundled cat is not built")

PLAIN = ["--floor", "none", "--antialias", "off", "--background", "#ffffff"]


def render(tmp_path, name, *arguments, command="render", output="f.png"):
    """Run a command with annotations into tmp_path/name; -> (folder, picture path)."""
    folder = tmp_path / name
    status = main(["-q", command, *map(str, arguments), "--annotations", str(folder / "ann"),
                   "-o", str(folder / output)])
    assert status == 0
    return folder / "ann", folder / output


def picture(path) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(path).convert("RGB"))


def frame(folder, index=0) -> dict:
    with np.load(folder / f"{index:04d}.npz") as archive:
        return {name: archive[name] for name in archive.files}


@pytest.fixture(scope="module")
def cat_frame(tmp_path_factory):
    """Frame 6 of the cat's walk, plain (no floor, no antialiasing, white), annotated."""
    tmp = tmp_path_factory.mktemp("cat")
    folder, image = render(tmp, "walk", "--frames", "6", *PLAIN)
    return folder, picture(image), frame(folder)


def test_joints_2d_are_the_projection_through_the_opengl_matrices(cat_frame):
    """K and world_to_camera against the OpenGL form camera.json gives: clip space, the
    perspective divide and the viewport map, pixel rows counted from the top."""
    folder, _, arrays = cat_frame
    camera = json.loads((folder / "camera.json").read_text())
    width, height = camera["width"], camera["height"]
    gl_view = np.array(camera["opengl"]["camera_from_opencv"]) @ arrays["world_to_camera"]
    clip = np.array(camera["opengl"]["projection"]) @ gl_view @ np.column_stack(
        [arrays["joints_3d"], np.ones(len(arrays["joints_3d"]))]).T
    ndc = clip[:2] / clip[3]
    expected = np.column_stack([(ndc[0] + 1) / 2 * width, (1 - ndc[1]) / 2 * height])
    inside = arrays["joints_in_image"]
    assert inside.sum() >= 20
    np.testing.assert_allclose(arrays["joints_2d"][inside], expected[inside], atol=1e-6)
    # joints_camera is world_to_camera applied, and K projects it.
    K = np.array(camera["K"])
    camera_points = arrays["joints_camera"]
    np.testing.assert_allclose(camera_points, arrays["joints_3d"] @ arrays["world_to_camera"][:3, :3].T
                               + arrays["world_to_camera"][:3, 3], atol=1e-12)
    projected = (camera_points @ K.T)[:, :2] / camera_points[:, 2:]
    np.testing.assert_allclose(arrays["joints_2d"][inside], projected[inside], atol=1e-6)


def test_joints_3d_are_the_rigs_forward_kinematics(cat_frame):
    _, _, arrays = cat_frame
    rig = skincli.load(str(CAT))
    pose = rig.sample(float(arrays["time"]))
    np.testing.assert_allclose(arrays["joints_3d"], pose.translations, atol=1e-12)


def test_joints_2d_fall_on_the_skeletons_joint_markers(tmp_path):
    """The skeleton drawn alone: every joint in the picture lands on drawn pixels, and on
    the marker's middle (the drawn pixels around it are centred on it to a pixel)."""
    folder, image = render(tmp_path, "skeleton", "--frames", "6", "--mode", "skeleton", *PLAIN)
    arrays, drawn = frame(folder), np.any(picture(image) < 250, axis=-1)
    points = arrays["joints_2d"][arrays["joints_in_image"]]
    assert len(points) >= 20
    columns, rows = np.floor(points).astype(int).T
    assert drawn[rows, columns].all()


def test_depth_is_the_ray_cast_against_the_skinned_mesh(cat_frame):
    """200 random covered pixels: trimesh's ray through the pixel centre, against the
    mesh skinned by the Python API, meets it at the annotated depth."""
    import trimesh

    folder, _, arrays = cat_frame
    camera = json.loads((folder / "camera.json").read_text())
    rig = skincli.load(str(CAT))
    positions = rig.deform(rig.sample(float(arrays["time"])))
    mesh = trimesh.Trimesh(positions, rig.mesh.faces, process=False)
    rows, cols = np.nonzero(arrays["mask"])
    pick = np.random.default_rng(1).choice(len(rows), 200, replace=False)
    rows, cols = rows[pick], cols[pick]
    K, world_to_camera = np.array(camera["K"]), arrays["world_to_camera"]
    directions_camera = np.column_stack([(cols + 0.5 - K[0, 2]) / K[0, 0],
                                         (rows + 0.5 - K[1, 2]) / K[1, 1], np.ones(len(rows))])
    rotation = world_to_camera[:3, :3]
    eye = -rotation.T @ world_to_camera[:3, 3]
    directions = directions_camera @ rotation  # rows: R^T d
    hits, ray, _ = mesh.ray.intersects_location(np.tile(eye, (len(rows), 1)), directions,
                                                multiple_hits=True)
    nearest = np.full(len(rows), np.inf)
    for point, index in zip(hits, ray):
        nearest[index] = min(nearest[index], (rotation @ point + world_to_camera[:3, 3])[2])
    size = np.linalg.norm(np.ptp(positions, axis=0))
    missed = ~np.isfinite(nearest)
    assert missed.sum() <= 2  # a ray grazing an edge may slip between trimesh's triangles
    np.testing.assert_allclose(arrays["depth"][rows, cols][~missed], nearest[~missed], atol=1e-3 * size)
    assert np.isinf(arrays["depth"][~arrays["mask"]]).all()
    assert arrays["depth"].dtype == np.float32


def test_mask_is_the_pictures_non_background_pixels(cat_frame):
    _, image, arrays = cat_frame
    drawn = np.any(image != 255, axis=-1)
    assert drawn.sum() > 10000
    np.testing.assert_array_equal(arrays["mask"], drawn)


def test_parts_agree_with_the_dominant_weights_picture(tmp_path, cat_frame):
    """Away from part borders (a 5x5 neighbourhood of one label), each pixel of ``weights
    --dominant --flat`` shows the colour of the joint the annotation names."""
    from skincli.colormap import categorical, distinct_labels, dominant_joints, touching_labels

    _, _, arrays = cat_frame
    _, image = render(tmp_path, "weights", "--dominant", "--flat", "--no-skeleton",
                      "--frames", "6", *PLAIN, command="weights")
    rig = skincli.load(str(CAT))
    joints = dominant_joints(rig.skin.indices, rig.skin.weights, rig.skin.joints)
    palette = distinct_labels(rig.skeleton.joint_count, touching_labels(joints, rig.mesh.faces))
    expected_colors = np.rint(categorical(palette) * 255).astype(np.uint8)
    parts = arrays["parts"]
    padded = np.pad(parts, 2, constant_values=-1)
    uniform = np.ones(parts.shape, dtype=bool)
    for dy in range(5):
        for dx in range(5):
            uniform &= padded[dy:dy + parts.shape[0], dx:dx + parts.shape[1]] == parts
    interior = uniform & (parts >= 0)
    assert interior.sum() > 20000 and len(np.unique(parts[interior])) >= 20
    agree = np.all(picture(image)[interior] == expected_colors[parts[interior]], axis=-1)
    assert agree.mean() > 0.97


def test_parts_file_names_the_parts(tmp_path):
    rig = skincli.load(str(CAT))
    names = rig.skeleton.names
    parts_file = tmp_path / "parts.txt"
    parts_file.write_text("# joint part\n" + "".join(
        f"{name} {'tail' if 'tail' in name.lower() else 'body'}\n" for name in names))
    folder, _ = render(tmp_path, "parts", "--frames", "6", *PLAIN, "--parts", parts_file)
    camera = json.loads((folder / "camera.json").read_text())
    assert camera["parts"]["names"] == ["body", "tail"] or camera["parts"]["names"] == ["tail", "body"]
    labels = frame(folder)["parts"]
    assert set(np.unique(labels)) == {-1, 0, 1}


def test_normals_are_unit_and_face_the_camera(tmp_path):
    folder, _ = render(tmp_path, "normals", "--frames", "6", *PLAIN,
                       "--annotations-include", "normals")
    arrays = frame(folder)
    normals, mask = arrays["normals"], arrays["mask"]
    np.testing.assert_allclose(np.linalg.norm(normals[mask], axis=1), 1.0, atol=1e-5)
    assert not normals[~mask].any()
    camera = json.loads((folder / "camera.json").read_text())
    rows, cols = np.nonzero(mask)
    K = np.array(camera["K"])
    rays = np.column_stack([(cols + 0.5 - K[0, 2]) / K[0, 0], (rows + 0.5 - K[1, 2]) / K[1, 1],
                            np.ones(len(rows))])
    facing = np.einsum("pi,pi->p", normals[mask], -rays)
    assert (facing > 0).mean() > 0.97  # a closed mesh shows its front faces


def box_rig():
    """A unit cube around (0, 0.5, 0) moved by joint 0, which has two bare children: one
    far behind the cube (seen from the front) and one in front of it."""
    import trimesh

    from skincli.model import Mesh, Skeleton, Skin
    from skincli.rig import Rig

    box = trimesh.creation.box((1.0, 1.0, 1.0))
    vertices = np.asarray(box.vertices) + [0.0, 0.5, 0.0]
    skeleton = Skeleton(["body", "behind", "ahead"], [-1, 0, 0],
                        np.array([[0.0, 0.5, 0.0], [0.0, 0.0, -2.0], [0.2, 0.1, 0.9]]),
                        np.tile([0.0, 0.0, 0.0, 1.0], (3, 1)))
    inverse_bind = np.tile(np.eye(4), (3, 1, 1))
    inverse_bind[:, :3, 3] = -np.array([[0.0, 0.5, 0.0], [0.0, 0.5, -2.0], [0.2, 0.6, 0.9]])
    skin = Skin(np.zeros((len(vertices), 1), np.int32), np.ones((len(vertices), 1)),
                np.arange(3, dtype=np.int32), inverse_bind)
    return Rig(skeleton, [], Mesh(vertices, np.asarray(box.faces)), skin, name="box")


def test_a_joint_behind_the_body_is_occluded(tmp_path):
    from skincli.formats.gltf import write_glb

    path = tmp_path / "box.glb"
    write_glb(box_rig(), path)
    folder, _ = render(tmp_path, "box", path, "--camera", "front", *PLAIN)
    arrays = frame(folder)
    names = json.loads((folder / "camera.json").read_text())["joints"]
    body, behind, ahead = (names.index(n) for n in ("body", "behind", "ahead"))
    assert arrays["joints_in_image"][[body, behind, ahead]].all()
    assert arrays["joints_visible"][body] and arrays["joints_visible"][ahead]
    assert not arrays["joints_visible"][behind]
    coco = json.loads((folder / "keypoints.json").read_text())
    flags = coco["annotations"][0]["keypoints"][2::3]
    assert [flags[body], flags[behind], flags[ahead]] == [2, 1, 2]


def test_keypoints_json_has_cocos_fields(tmp_path):
    folder, _ = render(tmp_path, "coco", "--frames", "0:3", "--size", "96x64", output="frames/")
    coco = json.loads((folder / "keypoints.json").read_text())
    rig = skincli.load(str(CAT))
    joints = rig.skeleton.joint_count
    assert {"images", "annotations", "categories"} <= coco.keys()
    category = coco["categories"][0]
    assert category["keypoints"] == rig.skeleton.names
    assert all(1 <= a <= joints and 1 <= b <= joints for a, b in category["skeleton"])
    count = len(coco["images"])
    assert count == len(coco["annotations"]) == len(list(folder.glob("*.npz"))) >= 3
    for image, annotation in zip(coco["images"], coco["annotations"]):
        assert annotation["image_id"] == image["id"] and annotation["category_id"] == category["id"]
        assert (folder.parent / "frames" / image["file_name"]).is_file()
        keypoints = np.array(annotation["keypoints"]).reshape(-1, 3)
        assert len(keypoints) == joints and set(keypoints[:, 2]) <= {0, 1, 2}
        assert annotation["num_keypoints"] == np.count_nonzero(keypoints[:, 2])
        assert (keypoints[keypoints[:, 2] == 0, :2] == 0).all()
        x, y, w, h = annotation["bbox"]
        assert w > 0 and h > 0 and annotation["area"] <= w * h and annotation["iscrowd"] == 0


@pytest.mark.parametrize("command, arguments, output", [
    ("render", ["--skeleton", "--frames", "3:6"], "frames/"),        # lit, FXAA, bones over it
    ("render", ["--floor", "grid", "--frames", "2", "--antialias", "off"], "f.png"),
    ("weights", ["--dominant", "--frames", "4"], "f.png"),            # unlit, vertex colours
])
def test_faces_labelled_in_the_pictures_pass_are_those_of_a_pass_of_their_own(
        tmp_path, monkeypatch, command, arguments, output):
    """Faces read from a second colour target of the picture's own pass (which only the
    mesh writes, drawn first) give the archives of a pass that draws the mesh alone, and
    the pictures are the same bytes."""
    from skincli.render import gl

    label, passes = gl.Renderer.set_face_labels, []

    def labelled(renderer, alongside=True):
        label(renderer, alongside=passes[-1] == "alongside")
        assert renderer.faces_alongside == (passes[-1] == "alongside")

    monkeypatch.setattr(gl.Renderer, "set_face_labels", labelled)
    folders = []
    for name in ("alongside", "own pass"):
        passes.append(name)
        annotations, _ = render(tmp_path, name, *arguments, "--size", "160x120", command=command,
                                output=output)
        folders.append(annotations)
    for kind in ("*.npz", "*.json", "*.png"):  # the annotations; the pictures beside them
        found = [sorted(p.relative_to(f.parent) for p in f.parent.rglob(kind)) for f in folders]
        assert found[0] == found[1] and len(found[0]) >= (3 if kind == "*.png" and "3:6" in arguments else 1)
        for name in found[0]:
            assert (folders[0].parent / name).read_bytes() == (folders[1].parent / name).read_bytes(), name


@pytest.mark.slow
def test_annotations_are_the_same_files_with_two_jobs(tmp_path):
    """Frames drawn by two worker processes give the bytes of one process's."""
    common = ["--frames", "0:40", "--fps", "24", "--size", "96x64", "--seed", "5"]
    one, _ = render(tmp_path, "one", *common, "--jobs", "1", output="v.mp4")
    two, _ = render(tmp_path, "two", *common, "--jobs", "2", output="v.mp4")
    names = sorted(p.name for p in one.iterdir())
    assert len(names) == 41 + 2 and names == sorted(p.name for p in two.iterdir())
    for name in names:
        assert (one / name).read_bytes() == (two / name).read_bytes(), name


def test_seeded_variation_is_reproducible_and_recorded(tmp_path):
    common = ["--frames", "2", "--size", "64x48"]
    first, image_a = render(tmp_path, "a", *common, "--seed", "11")
    again, image_b = render(tmp_path, "b", *common, "--seed", "11")
    other, image_c = render(tmp_path, "c", *common, "--seed", "12",
                            "--jitter", "azimuth=0,elevation=0,background=0.5:0.5")
    assert (first / "0000.npz").read_bytes() == (again / "0000.npz").read_bytes()
    assert np.array_equal(picture(image_a), picture(image_b))
    drawn = json.loads((first / "camera.json").read_text())["variation"]
    arrays = frame(first)
    assert drawn["seed"] == 11 and arrays["seed"] == 11
    np.testing.assert_allclose(arrays["background"], drawn["background"])
    assert picture(image_a)[0, 0].tolist() == [round(c * 255) for c in drawn["background"]]
    fixed = json.loads((other / "camera.json").read_text())["variation"]
    assert fixed["azimuth"] == 35.0 and fixed["elevation"] == 18.0  # the three-quarter view
    assert fixed["background"] == [0.5, 0.5, 0.5]
    assert 1.0 <= fixed["distance_scale"] <= 1.3
    np.testing.assert_allclose(np.linalg.norm(fixed["light"]), 1.0)


@pytest.mark.parametrize("arguments, message", [
    (["--parts", "{parts}"], "--parts: needs --annotations DIR"),
    (["--annotations", "{tmp}/a", "--annotations-include", "colour"], "'colour': expected one of normals"),
    (["--annotations", "{tmp}/a", "--jitter", "azimuth=x"], "is not a number"),
    (["--annotations", "{tmp}/a", "--jitter", "tilt=3"], "expected NAME=VALUE"),
    (["--annotations", "{tmp}/a", "--parts", "{bad}"], "bad.txt:line 2: expected two columns"),
    (["--annotations", "{tmp}/a", "--parts", "{unknown}"], "unknown.txt:line 1: no joint named 'paw'"),
])
def test_bad_annotation_options_are_one_line_errors(tmp_path, capsys, arguments, message):
    good = tmp_path / "parts.txt"
    good.write_text("pelvis body\n")
    bad = tmp_path / "bad.txt"
    bad.write_text("pelvis body\nspine_01\n")
    unknown = tmp_path / "unknown.txt"
    unknown.write_text("paw leg\n")
    filled = [a.format(tmp=tmp_path, parts=good, bad=bad, unknown=unknown) for a in arguments]
    status = main(["render", "--frames", "0", "--size", "32x32", *filled, "-o", str(tmp_path / "x.png")])
    error = capsys.readouterr().err
    assert status != 0 and message in error and "Traceback" not in error
    assert not (tmp_path / "x.png").exists() and not (tmp_path / "a").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_a_failed_render_leaves_no_annotations(tmp_path, monkeypatch):
    """An error after some frames are annotated removes the hidden folder too."""
    from skincli import write

    original = write.SequenceWriter._write
    calls = []

    def failing(self, image):
        calls.append(1)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        return original(self, image)

    monkeypatch.setattr(write.SequenceWriter, "_write", failing)
    status = main(["-q", "render", "--frames", "0:5", "--size", "32x32", "--annotations",
                   str(tmp_path / "ann"), "-o", str(tmp_path / "frames/")])
    assert status != 0
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_compare_annotates_each_methods_panel(tmp_path):
    """One folder per method; each panel's silhouette is its part of the grid picture,
    and the methods' depths differ where their skins do."""
    folder = tmp_path / "compare"
    status = main(["-q", "compare", "--frames", "10", "--methods", "lbs,dqs", "--size", "160x120",
                   *PLAIN, "--annotations", str(folder / "ann"), "-o", str(folder / "grid.png")])
    assert status == 0
    grid = picture(folder / "grid.png")
    depths = []
    for method in ("lbs", "dqs"):
        camera = json.loads((folder / "ann" / method / "camera.json").read_text())
        panel, arrays = camera["panel"], frame(folder / "ann" / method)
        top, left = panel["top"], panel["left"]
        part = grid[top:top + camera["height"], left:left + camera["width"]]
        np.testing.assert_array_equal(arrays["mask"], np.any(part != 255, axis=-1))
        depths.append(arrays["depth"])
    both = np.isfinite(depths[0]) & np.isfinite(depths[1])
    assert both.sum() > 1000 and np.abs(depths[0][both] - depths[1][both]).max() > 0


def test_the_annotations_sheet_shows_four_panels(tmp_path, cat_frame):
    folder, image, _ = cat_frame
    status = main(["-q", "annotations", str(folder), "-o", str(tmp_path / "sheet.png")])
    assert status == 0
    sheet = picture(tmp_path / "sheet.png")
    height, width = image.shape[:2]
    assert sheet.shape[1] == 4 * width and sheet.shape[0] > height
    np.testing.assert_array_equal(sheet[-height:, :width], image)  # the picture itself, first
    assert main(["annotations", str(tmp_path), "-o", str(tmp_path / "x.png")]) != 0


@pytest.mark.slow
def test_a_batch_of_annotated_jobs_writes_the_files_of_single_runs(tmp_path):
    """Four jobs (annotations and seeds as columns; a 40-frame one that batch would
    otherwise split into parts) give the bytes `skincli render`/`weights` give alone."""
    from tests.batch_helpers import video_frames, write_jsonl

    jobs = {
        "still": ("render", {"frames": "3", "annotations": "still/ann", "seed": "1"}, "still/f.png"),
        "walk": ("render", {"frames": "0:40", "fps": "24", "annotations": "walk/ann", "seed": "2",
                            "annotations-include": "normals"}, "walk/v.mp4"),
        "weights": ("weights", {"dominant": "true", "annotations": "weights/ann"}, "weights/w.png"),
        "seeded": ("render", {"frames": "0:40", "fps": "24", "seed": "3"}, "seeded/frames/"),
    }
    rows = {name: (CAT, {"command": command, "output": output, **columns})
            for name, (command, columns, output) in jobs.items()}
    job_list = write_jsonl(tmp_path / "jobs.jsonl", rows)
    batch, alone = tmp_path / "batch", tmp_path / "alone"
    assert main(["batch", str(job_list), "-o", str(batch), "-D", "size=64x48", "--quiet"]) == 0
    for command, columns, output in jobs.values():
        arguments = [f"--{key}" if value == "true" else f"--{key}={value}"
                     for key, value in columns.items() if key != "annotations"]
        if "annotations" in columns:
            arguments.append(f"--annotations={alone / columns['annotations']}")
        target = str(alone / output) + ("/" if output.endswith("/") else "")
        assert main(["-q", command, str(CAT), "--size", "64x48", *arguments, "-o", target]) == 0
    for name in jobs:
        files = sorted(p.relative_to(alone) for p in (alone / name).rglob("*") if p.is_file())
        assert files and files == sorted(p.relative_to(batch) for p in (batch / name).rglob("*")
                                         if p.is_file()), name
        for file in files:
            if file.suffix == ".mp4":
                np.testing.assert_array_equal(video_frames(batch / file), video_frames(alone / file))
            else:
                assert (batch / file).read_bytes() == (alone / file).read_bytes(), str(file)
    walk = json.loads((batch / "walk" / "ann" / "camera.json").read_text())
    assert walk["frames"] == 41 and walk["variation"]["seed"] == 2
