"""Which faces are drawn, and how they are lit: glTF's doubleSided (back faces lit with
the flipped normal) and single-sided materials (back faces culled, the background
shows), OBJ meshes drawn double-sided, the closed-surface culling kept only where it
cannot change the picture; and the Asset Generator's unanimated skin (Animation_Skin_03)
drawn in its default pose, compared with the silhouette of the glTF answer computed
here by hand."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import skincli
from skincli.formats.gltf import read_gltf
from tests.test_gltf import Builder, plane_by_hand
from tests.test_render import BACKGROUND, foreground, interior, project, rendered

SQUARE = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)  # faces +Z
SQUARE_FACES = [[0, 1, 2], [0, 2, 3]]
ASSET_GENERATOR = (Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "gltf"
                   / "AssetGenerator")


def gltf_square(tmp_path, double_sided):
    """A square facing +Z whose material says ``double_sided`` (None: no material)."""
    b = Builder()
    b.mesh(SQUARE, SQUARE_FACES, NORMAL=b.accessor(np.tile([0, 0, 1.0], (4, 1))))
    if double_sided is not None:
        b.doc["materials"] = [{"doubleSided": double_sided}]
        b.doc["meshes"][0]["primitives"][0]["material"] = 0
    b.node(mesh=0)
    return read_gltf(b.glb(tmp_path / f"square_{double_sided}.glb"))


def native_square(tmp_path):
    """The same square as a native rig: one joint, an OBJ without any flag."""
    (tmp_path / "sq.skel").write_text("skincli-skeleton 1\njoints 1\njoint root - 0 0 0 0 0 0 1\n")
    (tmp_path / "sq.obj").write_text("".join(f"v {x:g} {y:g} {z:g}\n" for x, y, z in SQUARE)
                                     + "f 1 2 3\nf 1 3 4\n")
    (tmp_path / "sq.weights").write_text("skincli-weights 1\nvertices 4\ninfluences 1\n"
                                         + "0 1\n" * 4)
    return skincli.load(tmp_path)


def front_and_back(rig):
    """Pictures of the rig's default pose from its front (+Z) and from behind."""
    pictures = []
    for azimuth in (0.0, 180.0):
        (image,), _ = rendered(rig, [0.0], animation=None, camera="front", azimuth=azimuth)
        pictures.append(image)
    return pictures


def lit_level(image):
    """Mean grey level of the pixels well inside the shape."""
    return float(image[interior(foreground(image))].mean())


def test_a_double_sided_plane_seen_from_behind_is_lit_like_its_front(tmp_path):
    front, back = front_and_back(gltf_square(tmp_path, True))
    assert 0.3 < foreground(front).mean() and abs(foreground(back).mean() - foreground(front).mean()) < 0.01
    # The lights follow the camera: lit with the flipped normal, the back shows what the
    # front shows (pyrender alone lit it with the front's normal: 29 levels darker).
    assert abs(lit_level(back) - lit_level(front)) < 2 and lit_level(front) > 150


def test_a_single_sided_plane_seen_from_behind_is_culled(tmp_path):
    for double_sided in (False, None):  # no material: glTF's default one, single-sided
        front, back = front_and_back(gltf_square(tmp_path, double_sided))
        assert foreground(front).mean() > 0.3
        assert not foreground(back).any()  # only the background shows
        np.testing.assert_array_equal(back, np.broadcast_to(np.rint(np.array(BACKGROUND) * 255),
                                                            back.shape))


def test_an_obj_plane_is_drawn_double_sided(tmp_path):
    front, back = front_and_back(native_square(tmp_path))
    assert foreground(back).mean() > 0.3
    assert abs(lit_level(back) - lit_level(front)) < 2


def test_culling_a_closed_opaque_surface_changes_no_pixel(arm_rig, monkeypatch):
    """The arm is closed and wound outward: its back faces are culled, a speed-up only;
    drawn double-sided instead, the picture is the same."""
    from skincli.render import gl
    from skincli.render.geometry import is_closed_outward

    assert is_closed_outward(arm_rig.mesh.vertices, arm_rig.mesh.faces)
    assert not gl.draws_back_faces(arm_rig.mesh.groups[0], True, 1.0)
    culled, _ = rendered(arm_rig, [0.5], animation="bend")
    monkeypatch.setattr(gl, "draws_back_faces", lambda group, closed, opacity: True)
    both, _ = rendered(arm_rig, [0.5], animation="bend")
    np.testing.assert_array_equal(culled[0], both[0])


def test_back_faces_are_drawn_unless_single_sided_or_hidden():
    from skincli.model import MeshGroup
    from skincli.render.gl import draws_back_faces

    for flag in (True, None):
        group = MeshGroup(0, 1, double_sided=flag)
        assert draws_back_faces(group, closed=False, opacity=1.0)
        assert draws_back_faces(group, closed=True, opacity=0.5)  # seen through the front
        assert not draws_back_faces(group, closed=True, opacity=1.0)
    assert not draws_back_faces(MeshGroup(0, 1, double_sided=False), closed=False, opacity=0.5)


# ---------------------------------------------------------------- Animation_Skin_03


def triangle_coverage(corners, size):
    """(H, W) bool: pixel centres inside any of the triangles ``corners`` (T, 3, 2) of
    (column, row) points."""
    width, height = size
    columns, rows = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    inside = np.zeros((height, width), bool)
    for a, b, c in corners:
        def side(p, q):
            return (q[0] - p[0]) * (rows - p[1]) - (q[1] - p[1]) * (columns - p[0])
        s1, s2, s3 = side(a, b), side(b, c), side(c, a)
        inside |= ((s1 >= 0) & (s2 >= 0) & (s3 >= 0)) | ((s1 <= 0) & (s2 <= 0) & (s3 <= 0))
    return inside


def overlap(a, b):
    return (a & b).sum() / (a | b).sum()


@pytest.mark.skipif(not ASSET_GENERATOR.is_dir(), reason="../shared/fixtures is absent")
def test_animation_skin_03_renders_its_default_pose_bent_as_the_reference_shows():
    """No animation: the default pose is joint1 turned -30° about x against joint0, so
    the plane stands with its top part bent back (the Khronos reference image). The
    silhouette drawn must be that of the glTF answer (plane_by_hand: 4x4 matrices from
    the file's numbers), projected through the render's camera, and not that of the
    plane unbent."""
    size = (200, 200)
    rig = read_gltf(ASSET_GENERATOR / "Animation_Skin_03.gltf")
    (image,), plan = rendered(rig, [0.0], animation=None, size=size)
    drawn = foreground(image)
    faces = rig.mesh.faces

    def silhouette(vertices):
        column, row = project(vertices, plan.shot.poses[0], plan.shot.yfov, size)
        return triangle_coverage(np.stack([column, row], axis=1)[faces], size)

    bent, unbent = silhouette(plane_by_hand(-np.pi / 6, 0.0)), silhouette(plane_by_hand(0.0, 0.0))
    assert overlap(drawn, bent) > 0.96
    assert overlap(drawn, unbent) < overlap(drawn, bent) - 0.05
    # Lit on the side the camera sees (the material is double-sided), not black.
    assert image[interior(drawn)].mean() > 120
