"""The bundled cat (assets/cat): its mesh, skeleton, weights and clips meet what
skincli promises about its default rig (issue 3), checked on the files as shipped.

"Body length" L is measured from the mesh, nose to rump (tail excluded); tolerances
are stated relative to it.
"""

import subprocess
import sys

import numpy as np
import pytest

import skincli
from tests.conftest import CAT, ROOT

LIMBS = ("front_left", "front_right", "back_left", "back_right", "tail")


@pytest.fixture(scope="module")
def cat():
    return skincli.load(CAT)


@pytest.fixture(scope="module")
def dense_weights(cat):
    """(V, J) weight of every joint on every vertex, from the skin's (V, K) table."""
    skin = cat.skin
    dense = np.zeros((cat.mesh.vertex_count, cat.skeleton.joint_count))
    rows = np.repeat(np.arange(len(skin.indices))[:, None], skin.influence_count, axis=1)
    np.add.at(dense, (rows, skin.joints[skin.indices]), skin.weights)
    return dense


@pytest.fixture(scope="module")
def body_length(cat, dense_weights):
    tail = np.array([name.startswith("tail") for name in cat.skeleton.names])
    body = ~tail[dense_weights.argmax(axis=1)]
    z = cat.mesh.vertices[:, 2]
    return z.max() - z[body].min()


@pytest.fixture(scope="module")
def walk(cat):
    """(times, skinned vertices (F, V, 3)) of every key of the walk."""
    clip = cat.clip("walk")
    return clip.times, cat.deform(cat.sample(clip.times, "walk"))


def limb_of(name: str) -> str | None:
    return next((limb for limb in LIMBS if name.startswith(limb)), None)


def triangle_areas(vertices, faces):
    a, b, c = (vertices[..., faces[:, i], :] for i in range(3))
    return 0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=-1)


def winding_numbers(points, vertices, faces):
    """Generalized winding number of a closed mesh at points (P, 3): the summed solid
    angles of its triangles (Van Oosterom and Strackee) over 4 pi; 1 inside, 0 outside."""
    a, b, c = (vertices[faces[:, i]][None] - points[:, None] for i in range(3))
    la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
    triple = np.einsum("pfi,pfi->pf", a, np.cross(b, c))
    denominator = (la * lb * lc + np.einsum("pfi,pfi->pf", a, b) * lc
                   + np.einsum("pfi,pfi->pf", b, c) * la + np.einsum("pfi,pfi->pf", c, a) * lb)
    return 2 * np.arctan2(triple, denominator).sum(axis=1) / (4 * np.pi)


# ---------------------------------------------------------------- mesh


def test_mesh_is_one_closed_outward_component(cat):
    import trimesh

    mesh = trimesh.Trimesh(cat.mesh.vertices, cat.mesh.faces, process=False)
    assert mesh.is_watertight
    assert mesh.is_winding_consistent
    assert mesh.body_count == 1
    assert mesh.volume > 0  # faces wound counter-clockwise seen from outside
    assert 5_000 <= len(cat.mesh.faces) <= 30_000
    # The stored normals point the same way as the faces (outward), and are unit.
    assert np.all(np.sum(mesh.vertex_normals * cat.mesh.normals, axis=1) > 0.5)
    np.testing.assert_allclose(np.linalg.norm(cat.mesh.normals, axis=1), 1.0, atol=1e-5)


def test_cat_stands_on_the_ground_facing_z(cat, dense_weights, body_length):
    vertices = cat.mesh.vertices
    assert abs(body_length - 0.5) < 0.05
    assert vertices[:, 1].min() == 0.0
    strongest = dense_weights.argmax(axis=1)
    names = cat.skeleton.names
    bind = cat.rest_pose().translations
    for leg in LIMBS[:4]:
        paw = strongest == names.index(f"{leg}_paw")
        assert vertices[paw, 1].min() < 1e-3, f"{leg} paw does not reach the ground"
    # Nose forward (+z), ears up (+y), left legs on +x.
    assert bind[names.index("head"), 2] > bind[names.index("pelvis"), 2] + 0.25
    assert vertices[:, 2].argmax() in np.flatnonzero(strongest == names.index("head"))
    assert bind[names.index("ear_left"), 1] > bind[names.index("head"), 1]
    assert bind[names.index("front_left_paw"), 0] > 0 > bind[names.index("front_right_paw"), 0]


# ---------------------------------------------------------------- skeleton


def test_skeleton_has_the_named_chains(cat):
    names = cat.skeleton.names
    parents = cat.skeleton.parents
    assert len(names) >= 20
    assert parents[names.index("pelvis")] == -1
    spine = [n for n in names if n.startswith("spine")]
    tail = [n for n in names if n.startswith("tail")]
    assert len(spine) >= 3 and len(tail) >= 5
    assert {"neck", "head"} <= set(names)

    def chain_to_root(joint):
        path = []
        while joint >= 0:
            path.append(names[joint])
            joint = parents[joint]
        return path

    for leg in LIMBS[:4]:
        joints = [n for n in names if n.startswith(leg)]
        assert len(joints) >= 3
        # Each leg is one chain hanging from the spine or pelvis.
        path = chain_to_root(names.index(joints[-1]))
        assert path[:len(joints)] == joints[::-1]
        assert path[len(joints)] in spine + ["pelvis"]
    assert chain_to_root(names.index(tail[-1]))[:len(tail) + 1] == tail[::-1] + ["pelvis"]


def test_every_joint_lies_inside_the_mesh(cat):
    bind = cat.rest_pose().translations
    winding = winding_numbers(bind, cat.mesh.vertices, cat.mesh.faces)
    outside = [n for n, w in zip(cat.skeleton.names, winding) if abs(w - 1) > 1e-6]
    assert not outside


# ---------------------------------------------------------------- weights


def test_weights_sum_to_one_with_at_most_four_influences(cat):
    assert not cat.findings  # nothing was renormalized or repaired on loading
    lines = (CAT / "cat.weights").read_text().splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("influences")) + 1
    table = np.array([line.split() for line in lines[start:]], dtype=float)
    assert table.shape == (cat.mesh.vertex_count, 8)  # 4 (joint, weight) pairs
    weights = table[:, 1::2]
    assert weights.min() >= 0
    np.testing.assert_allclose(weights.sum(axis=1), 1.0, atol=1e-6)


def test_every_joint_drives_some_skin(cat, dense_weights):
    strongest_counts = np.bincount(dense_weights.argmax(axis=1),
                                   minlength=cat.skeleton.joint_count)
    idle = [n for n, count in zip(cat.skeleton.names, strongest_counts) if count < 10]
    assert not idle


def test_no_vertex_is_pulled_by_two_limbs(cat, dense_weights):
    limbs = np.array([limb_of(n) or "" for n in cat.skeleton.names])
    for limb in LIMBS:
        mine = limbs == limb
        others = (limbs != limb) & (limbs != "")
        touched = (dense_weights[:, mine] > 0).any(axis=1)
        assert not (dense_weights[touched][:, others] > 0).any(), f"{limb} shares vertices"


def test_each_vertex_follows_a_joint_near_it(cat, dense_weights, body_length):
    """A joint's bone is the segment from it to each of its children (a leaf joint is a
    point). Every vertex lies within 0.3 body lengths of its strongest joint's bone,
    less than the body's depth at the chest (about 0.29 L from back to breastbone), so
    belly skin may follow the spine above it but nothing follows a joint across the
    body. Skin that follows a leg or tail joint lies within 0.2 L of its bone, twice
    the thigh's radius. And no vertex on one side follows a joint of the other side."""
    skeleton = cat.skeleton
    bind = cat.rest_pose().translations
    strongest = dense_weights.argmax(axis=1)
    vertices = cat.mesh.vertices
    distance = np.linalg.norm(vertices - bind[strongest], axis=1)
    for joint in range(skeleton.joint_count):
        mine = strongest == joint
        for child in skeleton.children(joint):
            distance[mine] = np.minimum(distance[mine], segment_distance(
                vertices[mine], bind[joint], bind[child]))
    assert distance.max() < 0.3 * body_length
    on_limb = np.array([limb_of(n) is not None for n in skeleton.names])[strongest]
    assert distance[on_limb].max() < 0.2 * body_length
    side = np.array([1 if "_left" in n else -1 if "_right" in n else 0 for n in skeleton.names])
    assert not np.any(side[strongest] * vertices[:, 0] < -0.005)


def segment_distance(points, a, b):
    t = np.clip((points - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    return np.linalg.norm(points - (a + t[:, None] * (b - a)), axis=1)


# ---------------------------------------------------------------- clips


def test_clips_are_walk_then_idle_keyed_every_frame(cat):
    assert [clip.name for clip in cat.animations] == ["walk", "idle"]
    for clip in cat.animations:
        assert clip.fps == 24 and clip.duration >= 2.0
        np.testing.assert_allclose(clip.times, np.arange(clip.frame_count) / clip.fps)
        # The last key is the first again, exactly, so the loop has no jump.
        np.testing.assert_array_equal(clip.translations[-1], clip.translations[0])
        np.testing.assert_array_equal(clip.rotations[-1], clip.rotations[0])
        assert len(clip.animated_joints()) >= 10


def test_walk_loops_without_a_jump(cat, walk, body_length):
    _, vertices = walk
    assert np.abs(vertices[-1] - vertices[0]).max() < 1e-4 * body_length


@pytest.mark.parametrize("clip", ["walk", "idle"])
def test_motion_neither_tears_nor_collapses_the_skin(cat, clip):
    """No triangle grows more than 4x or shrinks below a tenth of its bind area (a
    fold or an inside-out region) at any key."""
    times = cat.clip(clip).times
    areas = triangle_areas(cat.deform(cat.sample(times, clip)), cat.mesh.faces)
    ratio = areas / triangle_areas(cat.mesh.vertices, cat.mesh.faces)
    assert ratio.max() < 4.0
    assert ratio.min() > 0.1


def test_walk_is_a_diagonal_gait_on_the_ground(cat, walk, body_length):
    times, vertices = walk
    names = cat.skeleton.names
    pose = cat.sample(times, "walk")
    heights = {leg: pose.translations[:, names.index(f"{leg}_paw"), 1] for leg in LIMBS[:4]}
    rest = cat.rest_pose().translations
    lifted = {leg: h > rest[names.index(f"{leg}_paw"), 1] + 0.01 * body_length
              for leg, h in heights.items()}
    for leg, up in lifted.items():
        assert 0.2 < up.mean() < 0.6, f"{leg} is in the air {up.mean():.0%} of the time"
        assert heights[leg].max() > rest[names.index(f"{leg}_paw"), 1] + 0.03 * body_length
    # Diagonal pairs swing together (mostly), lateral pairs take turns.
    for a, b in (("front_left", "back_right"), ("front_right", "back_left")):
        assert np.mean(lifted[a] & lifted[b]) > 0.5 * np.mean(lifted[a])
    assert not np.any(lifted["front_left"] & lifted["front_right"])
    assert not np.any(lifted["back_left"] & lifted["back_right"])
    # At least two paws hold the ground at every key; none sinks into it.
    assert np.all(sum((~up).astype(int) for up in lifted.values()) >= 2)
    assert vertices[..., 1].min() > -0.005 * body_length


def test_walk_moves_spine_head_and_tail(cat):
    names = cat.skeleton.names
    clip = cat.clip("walk")
    pose = cat.sample(clip.times, "walk")

    def heading(joint):  # yaw of the joint's +z axis, radians
        forward = pose.matrices[:, names.index(joint), :3, 2]
        return np.arctan2(forward[:, 0], forward[:, 2])

    hips, shoulders = heading("pelvis"), heading("spine_03")
    assert np.ptp(hips) > 0.05 and np.ptp(shoulders) > 0.05
    assert np.corrcoef(hips, shoulders)[0, 1] < -0.5  # counter-rotation
    tip = pose.translations[:, names.index("tail_07"), 0]
    assert np.ptp(tip) > 0.05


def test_idle_turns_the_head_and_swishes_the_tail(cat):
    names = cat.skeleton.names
    clip = cat.clip("idle")
    pose = cat.sample(clip.times, "idle")
    nose = pose.matrices[:, names.index("head"), :3, 2]
    heading = np.arctan2(nose[:, 0], nose[:, 2])
    assert heading.max() > 0.4 and heading.min() < -0.4
    assert np.ptp(pose.translations[:, names.index("tail_07"), 0]) > 0.1
    # Paws stay planted while the cat stands.
    for leg in LIMBS[:4]:
        paw = pose.translations[:, names.index(f"{leg}_paw")]
        assert np.ptp(paw, axis=0).max() < 1e-3


@pytest.mark.parametrize("clip", ["walk", "idle"])
def test_step_and_linear_differ_between_keys(cat, clip, body_length):
    """Keys are sparse enough that holding a key (step) and interpolating (linear)
    visibly differ half way between two keys: by more than 0.4 % of the body length,
    a few pixels when the cat fills a 640-pixel frame."""
    time = 0.5 / cat.clip(clip).fps
    step = cat.deform(cat.sample(time, clip, interpolation="step"))
    linear = cat.deform(cat.sample(time, clip, interpolation="linear"))
    assert np.linalg.norm(step - linear, axis=1).max() > 0.004 * body_length


# ---------------------------------------------------------------- generator


def test_generator_rebuilds_the_files_bit_for_bit(tmp_path):
    pytest.importorskip("skimage", reason="the cat generator needs the 'generate' extra")
    pytest.importorskip("scipy", reason="the cat generator needs the 'generate' extra")
    subprocess.run([sys.executable, str(ROOT / "tools" / "make_cat.py"), str(tmp_path)],
                   check=True, capture_output=True)
    for name in ("cat.obj", "cat.skel", "cat.anim", "cat.weights"):
        assert (tmp_path / name).read_bytes() == (CAT / name).read_bytes(), name
