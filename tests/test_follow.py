"""``--camera-follow``: on the CMU walk the walker fills at least twice the screen height
the fitted camera gives it and its root stays within a tenth of the frame width
(the joints projected through the shot's own poses); the smoothing removes a gait's
sway and keeps a straight walk straight; the floor slides by whole cells."""

import numpy as np
import pytest

import skincli
from skincli.frames import Poser, Posing
from skincli.render import Look, Style, plan_render
from skincli.render.follow import root_path, smooth, tracked_joint
from skincli.run import requested_times
from skincli.requests import Timing

SIZE = (320, 240)


def project(points, pose, yfov, size):
    """(column, row) pixels of world points (N, 3) under a pinhole camera looking down
    -Z of ``pose`` (camera-to-world, pyrender's convention: +Y up), written out here."""
    inverse = np.linalg.inv(pose)
    local = points @ inverse[:3, :3].T + inverse[:3, 3]
    width, height = size
    tan_y = np.tan(yfov / 2)
    x = local[:, 0] / -local[:, 2] / (tan_y * width / height)
    y = local[:, 1] / -local[:, 2] / tan_y
    return (x + 1) / 2 * width, (1 - y) / 2 * height


def screen_figures(rig, follow: bool, camera: str = "three-quarter"):
    """Per frame of the whole walk: the walker's screen height (pixels, all joints) and
    its root's screen position (column, row)."""
    times = requested_times(rig, Timing()).times
    poser = Poser(rig, Posing(0, mesh=False), len(times))
    look = Look(size=SIZE, camera=camera, floor="grid", follow=follow)
    plan = plan_render(poser, times, look, Style(), keep=False)
    joints = poser.pose(times).translations
    heights, roots = [], []
    for f, pose in enumerate(plan.shot.poses):
        columns, rows = project(joints[f], pose, plan.shot.yfov, SIZE)
        heights.append(np.ptp(rows))
        roots.append((columns[0], rows[0]))  # joint 0: Hips
    return np.array(heights), np.array(roots)


def wander(roots) -> float:
    """How far the root's screen position strays from its mean, in frame widths."""
    return float(np.linalg.norm(roots - roots.mean(axis=0), axis=1).max() / SIZE[0])


@pytest.fixture
def walk(shared):
    return skincli.load(shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh")


@pytest.mark.parametrize("camera", ["side", "three-quarter", "front"])
def test_following_frames_the_walker_large_and_keeps_its_root_still(walk, camera):
    fixed_heights, fixed_roots = screen_figures(walk, False, camera)
    heights, roots = screen_figures(walk, True, camera)
    ratio = np.median(heights) / np.median(fixed_heights)
    if camera == "side":
        # Walking across the picture, the fitted camera must take in the whole path.
        assert ratio >= 2.0 and np.min(heights / fixed_heights) >= 2.0
    else:
        # Walking towards the fitted camera, the walker grows in its picture (84 to 159
        # pixels of 240 in the three-quarter view): following gains less.
        assert ratio >= 1.5
    assert wander(roots) < 0.1
    assert heights.max() < SIZE[1]  # every joint of every frame in the picture
    if camera != "front":  # the fitted camera sees the root cross the picture
        assert wander(fixed_roots) > 0.1


def test_the_hips_are_followed_and_the_path_is_horizontal(walk):
    times = requested_times(walk, Timing()).times
    poser = Poser(walk, Posing(0, mesh=False), len(times))
    joints = poser.pose(times).translations
    assert tracked_joint(joints, walk.skeleton.parents) == walk.skeleton.index("Hips")
    path = root_path(poser, times)
    assert np.all(path[:, 1] == 0)
    # Within a stride's sway of the hips, and a path that travels with them.
    hips = joints[:, 0][:, [0, 2]]
    assert np.abs(path[:, [0, 2]] - hips).max() < 0.25 * np.ptp(hips, axis=0).max()


def test_a_still_root_below_a_moving_one_is_passed_over():
    # Joint 0 stays at the origin; joint 1 (its child) walks; joint 2 (a hand) swings more.
    t = np.linspace(0, 2, 50)
    joints = np.zeros((50, 3, 3))
    joints[:, 1, 0] = t
    joints[:, 2, 0] = t + 3 * np.sin(5 * t)
    assert tracked_joint(joints, np.array([-1, 0, 1])) == 1
    assert tracked_joint(np.zeros((5, 2, 3)), np.array([-1, 0])) == 0


def test_smoothing_takes_out_the_sway_and_keeps_a_straight_walk():
    step, seconds = 1 / 60, 0.5
    t = np.arange(0, 12, step)
    walk = np.stack([1.3 * t, 0.2 + 0.0 * t], axis=1)  # 1.3 units/s along x
    sway = 0.05 * np.sin(2 * np.pi * 1.0 * t)  # 1 Hz from side to side
    smoothed = smooth(walk + np.stack([0 * t, sway], axis=1), step, seconds)
    # A straight line stays one, to the last sample (the ends are reflected, not held).
    np.testing.assert_allclose(smooth(walk, step, seconds), walk, atol=1e-9)
    np.testing.assert_allclose(smoothed[:, 0], walk[:, 0], atol=1e-9)
    # Both passes scale a 1 Hz sway by 1 / (1 + (2 pi f seconds)^2)^2 (0.85%).
    gain = 1 / (1 + (2 * np.pi * 1.0 * seconds) ** 2) ** 2
    middle = slice(len(t) // 3, 2 * len(t) // 3)
    left = np.abs(smoothed[middle, 1] - 0.2).max()
    assert left == pytest.approx(0.05 * gain, rel=0.15)


def test_the_floor_slides_by_whole_cells(walk):
    from skincli.render import renderer_for
    from skincli.render.shadow import grid_step

    times = requested_times(walk, Timing()).times[::20]
    poser = Poser(walk, Posing(0, mesh=False), len(times))
    plan = plan_render(poser, times, Look(size=(64, 48), floor="grid", follow=True,
                                          backend="osmesa"), Style())
    step = grid_step(plan.scale)
    with renderer_for(poser, plan) as renderer:
        grid_node, shadow_node = renderer._floor_nodes
        first = renderer._shadow["grid"]
        for offset in plan.follow:
            renderer.move_floor(offset)
            moved = renderer.scene.get_pose(grid_node)[[0, 2], 3]
            assert np.allclose(moved / step, np.round(moved / step), atol=1e-9)
            assert np.all(np.abs(moved - offset) <= step / 2 + 1e-9)
            shifted = np.subtract(renderer._shadow["grid"].origin, first.origin)
            np.testing.assert_allclose(renderer.scene.get_pose(shadow_node)[[0, 2], 3], shifted)
            assert np.all(np.abs(shifted - offset) <= first.cell / 2 + 1e-9)
    assert np.ptp(plan.follow[:, 1]) > 10 * step  # the walk crosses many cells
