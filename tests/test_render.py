"""Rendering with OSMesa at small sizes: pictures checked against the background, the
camera's own projection, the colour map and each other; the pure geometry helpers
(camera fit, bones, ground shadow, closed-mesh test, colours) against closed forms."""

import subprocess
import sys
import textwrap

import numpy as np
import pytest

import skincli
from skincli import colormap
from skincli import frames as frames_module
from skincli import render as render_module
from skincli.cli import main
from skincli.deferred import defer_package
from skincli.errors import SkincliError
from skincli.render import camera, plan_render, render_frames, renderer_for
from skincli.render import backend as render_backend
from skincli.render import geometry, shadow
from skincli.render.fxaa import edge_pixels, fxaa, luma
from tests.conftest import ARM, CAT, ROOT
from tests.helpers import plan_for

SIZE = (160, 120)
BACKGROUND = (0.9, 0.9, 0.9)


def rendered(rig, times, **options):
    """All frames of a small OSMesa render, as a list of (H, W, 3) uint8."""
    settings = dict(size=SIZE, backend="osmesa", background=BACKGROUND, floor="none")
    settings.update(options)
    poser, plan = plan_for(rig, times, **settings)
    return list(render_frames(poser, plan)), plan


def foreground(image, background=BACKGROUND, tolerance=12):
    """(H, W) bool: pixels that differ from the background colour."""
    ground = np.rint(np.asarray(background) * 255)
    return np.abs(image.astype(int) - ground).max(axis=-1) > tolerance


def interior(mask, depth=2):
    """The mask less its border ``depth`` pixels deep (8-connected): antialiasing blends
    those with the ground (FXAA looks at the diagonal neighbours of a pixel's neighbours)."""
    inner = mask.copy()
    for _ in range(depth):
        grown = inner.copy()
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                grown &= np.roll(np.roll(inner, dy, axis=0), dx, axis=1)
        inner = grown
    return inner


def project(points, pose, yfov, size):
    """Pixel (column, row) of world points under a pinhole camera looking down -Z of
    ``pose`` (camera-to-world), written out here independently of skincli.render.camera."""
    world_to_camera = np.linalg.inv(pose)
    local = (world_to_camera[:3, :3] @ np.asarray(points, float).T).T + world_to_camera[:3, 3]
    width, height = size
    tan_y = np.tan(yfov / 2)
    x = local[:, 0] / -local[:, 2] / (tan_y * width / height)
    y = local[:, 1] / -local[:, 2] / tan_y
    return (x + 1) / 2 * width, (1 - y) / 2 * height


# ----------------------------------------------------------------------------------------
# Pictures


def test_frames_are_not_blank_and_keep_inside_the_picture(arm_rig):
    times = arm_rig.clip("bend").times
    frames, _ = rendered(arm_rig, times, animation="bend")
    assert len(frames) == len(times)
    for image in frames:
        assert image.shape == (SIZE[1], SIZE[0], 3) and image.dtype == np.uint8
        mask = foreground(image)
        assert mask.mean() > 0.02  # the arm covers a good part of the picture
        # Framed on the whole clip: nothing touches the border in any frame.
        assert not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def test_silhouette_moves_in_skin_mode_and_not_in_bind_mode(arm_rig):
    times = arm_rig.clip("bend").times[[0, -1]]
    skinned, _ = rendered(arm_rig, times, animation="bend")
    first, last = foreground(skinned[0]), foreground(skinned[1])
    assert (first ^ last).sum() > 0.2 * first.sum()  # the forearm swung through 90 degrees
    bind, _ = rendered(arm_rig, times, animation="bend", mode="bind")
    np.testing.assert_array_equal(bind[0], bind[1])
    assert foreground(bind[0]).sum() > 0


def test_skeleton_overlay_adds_pixels_of_the_bone_colour(arm_rig):
    def bone_coloured(image):
        """Pixels whose hue is the bones' blue: blue well above red and green."""
        r, g, b = (image[..., i].astype(int) for i in range(3))
        return (b - r > 60) & (b - g > 30)

    plain, _ = rendered(arm_rig, [0.5], animation="bend")
    overlaid, _ = rendered(arm_rig, [0.5], animation="bend", skeleton=True)
    assert bone_coloured(plain[0]).sum() == 0
    assert bone_coloured(overlaid[0]).sum() > 40
    # The skeleton is inside the mesh: it shows only because it is drawn over it.
    assert foreground(overlaid[0]).sum() <= foreground(plain[0]).sum() * 1.05


def test_skeleton_mode_draws_the_bones_alone(arm_rig):
    frames, _ = rendered(arm_rig, [0.0, 1.0], animation="bend", mode="skeleton")
    assert 0 < foreground(frames[0]).mean() < 0.2  # thin bones, no mesh
    assert not np.array_equal(frames[0], frames[1])


def test_unlit_weight_one_shows_the_colormaps_top_colour_where_the_camera_sees_it(arm_rig):
    wrist = arm_rig.skeleton.index("wrist")
    colors = colormap.sequential(arm_rig.skin.joint_weights(wrist))
    frames, plan = rendered(arm_rig, [0.0], mode="bind", vertex_colors=colors, lit=False)
    # The end cap at x = 3 is weighted 1 to the wrist; the three-quarter view sees it.
    column, row = project([[3.0, 0.5, 0.0]], plan.shot.poses[0], plan.shot.yfov, SIZE)
    pixel = frames[0][int(row[0]), int(column[0])]
    top = np.rint(colormap.VIRIDIS[-1] * 255)
    np.testing.assert_allclose(pixel, top, atol=1)
    # And the shoulder end (weight 0) shows the bottom colour.
    column, row = project([[0.2, 0.5, 0.1]], plan.shot.poses[0], plan.shot.yfov, SIZE)
    np.testing.assert_allclose(frames[0][int(row[0]), int(column[0])],
                               np.rint(colormap.VIRIDIS[0] * 255), atol=1)


def test_camera_pose_matches_what_is_drawn(arm_rig):
    """The arm's two ends land where an independent pinhole projection puts them."""
    frames, plan = rendered(arm_rig, [0.0], mode="bind")
    mask = foreground(frames[0])
    for point in ([0.0, 0.5, 0.0], [3.0, 0.5, 0.0], [1.5, 0.6, 0.1]):
        column, row = project([point], plan.shot.poses[0], plan.shot.yfov, SIZE)
        c, r = int(round(column[0])), int(round(row[0]))
        assert mask[max(r - 2, 0):r + 3, max(c - 2, 0):c + 3].any(), point


def test_orbit_turns_the_camera_a_full_circle_at_one_distance(arm_rig):
    times = np.linspace(0, 1, 8)
    frames, plan = rendered(arm_rig, times, animation="bend", mode="bind",
                            orbit=True)
    eyes = plan.shot.poses[:, :3, 3] - plan.shot.target
    distances = np.linalg.norm(eyes, axis=1)
    np.testing.assert_allclose(distances, distances[0])
    azimuths = np.degrees(np.arctan2(eyes[:, 0], eyes[:, 2]))
    steps = np.diff(np.unwrap(np.radians(azimuths)))
    np.testing.assert_allclose(np.degrees(steps), 360 / 8, atol=1e-6)
    for image in frames:  # the fixed distance fits every angle
        mask = foreground(image)
        assert mask.any() and not (mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def test_floor_shadow_darkens_the_ground_beneath(arm_rig):
    with_floor, _ = rendered(arm_rig, [1.0], animation="bend", floor="shadow")
    without, _ = rendered(arm_rig, [1.0], animation="bend", floor="none")
    darker = with_floor[0].astype(int).sum(-1) < without[0].astype(int).sum(-1) - 15
    assert darker.sum() > 20
    # The shadow lies on the background, not on the arm (whose edge pixels antialiasing
    # blends with the ground beside them).
    assert (darker & interior(foreground(without[0]))).sum() <= 0.1 * darker.sum()


def test_grid_floor_draws_lines_that_fade_into_the_background(arm_rig):
    frames, _ = rendered(arm_rig, [0.0], mode="bind", floor="grid", size=(320, 240))
    image = frames[0]
    ground = np.rint(np.asarray(BACKGROUND) * 255)
    assert foreground(image[200:]).mean() > 0.01  # lines near the camera
    np.testing.assert_allclose(image[0, 0], ground, atol=2)  # far corner: plain background


def test_textured_mesh_shows_its_texture(shared):
    fox = skincli.load(shared / "fixtures" / "gltf" / "Fox.glb")
    frames, _ = rendered(fox, [0.0], mode="bind", size=(128, 96))
    r, g, b = (frames[0][..., i].astype(int) for i in range(3))
    orange = (r > 150) & (r - b > 80) & (g < r)
    assert orange.sum() > 200  # the fox's fur, from its texture


def test_renderer_is_reused_across_frames(arm_rig, monkeypatch):
    created = []
    original = render_module.Renderer.__init__

    def counting(self, *args, **kwargs):
        created.append(1)
        original(self, *args, **kwargs)

    monkeypatch.setattr(render_module.Renderer, "__init__", counting)
    monkeypatch.setattr(frames_module, "CHUNK", 4)  # two chunks
    frames, _ = rendered(arm_rig, np.linspace(0, 1, 6), animation="bend")
    assert len(frames) == 6 and len(created) == 1


def skeleton_over_shadow(arm_rig):
    """A plan that uses every adaptation of pyrender: a lit mesh, the unlit shadow, the
    skeleton drawn again in front."""
    return plan_for(arm_rig, np.linspace(0, 1, 2), size=(32, 24), backend="osmesa",
                    animation="bend", skeleton=True)


def test_pyrender_is_adapted_by_subclasses_and_no_method_is_replaced(arm_rig):
    import inspect

    poser, plan = skeleton_over_shadow(arm_rig)
    with renderer_for(poser, plan) as renderer:
        import pyrender  # bound to OSMesa by the renderer

        list(render_frames(poser, plan, renderer))
        offscreen = renderer._offscreen
        gl_renderer = offscreen._renderer
        assert isinstance(offscreen, pyrender.OffscreenRenderer)
        assert isinstance(gl_renderer, pyrender.renderer.Renderer)
        assert isinstance(renderer.scene, pyrender.Scene)
        for thing in (offscreen, gl_renderer, gl_renderer._program_cache, renderer.scene):
            # Every method is its class's: none set on the instance.
            assert [name for name, value in vars(thing).items() if inspect.isroutine(value)] == []


def test_shader_programs_are_compiled_on_the_first_frame_only(arm_rig):
    """pyrender's own cache never hits under OSMesa (its key holds a context object that
    never compares equal): without skincli's, every frame compiled its shaders again."""
    poser, plan = skeleton_over_shadow(arm_rig)
    with renderer_for(poser, plan) as renderer:
        cache = renderer._offscreen._renderer._program_cache
        frames = render_frames(poser, plan, renderer)
        next(frames)
        compiled, hits = cache.misses, cache.hits
        next(frames)
        assert compiled > 0 and cache.misses == compiled
        assert cache.hits - hits >= compiled  # the second frame found every program
        assert len(cache._program_cache) == compiled  # and pyrender compiled no more


def lit_by_every_kind(renderer, point: bool = True):
    """The renderer's scene with a point light and a spot light added beside skincli's
    three directional ones (skincli adds only directional lights itself)."""
    import pyrender

    centre = np.eye(4)
    centre[:3, 3] = (0.3, 1.5, 2.0)
    if point:
        renderer.scene.add(pyrender.PointLight(color=np.array([1.0, 0.6, 0.3]), intensity=6.0), pose=centre)
    renderer.scene.add(pyrender.SpotLight(color=np.array([0.3, 0.5, 1.0]), intensity=9.0,
                                          innerConeAngle=0.3, outerConeAngle=0.7), pose=centre)


def pictures_with_changing_lights(poser, plan, light_counts=None):
    """Frame 0 lit by all three kinds, then frame 1 without the point light, from one
    renderer; ``light_counts`` stands in for the renderer's (None: its own)."""
    with renderer_for(poser, plan) as renderer:
        from skincli.render import pyrender_ext

        gl_renderer = renderer._offscreen._renderer
        if light_counts is not None:
            gl_renderer._light_counts = light_counts.__get__(gl_renderer)
        lit_by_every_kind(renderer)
        frames = render_frames(poser, plan, renderer)
        first = next(frames)
        renderer.scene.remove_node(next(iter(renderer.scene.point_light_nodes)))
        second = next(frames)
        programs = [key for key in gl_renderer._program_cache._programs if key[1] == "mesh.frag"]
        assert isinstance(gl_renderer, pyrender_ext.Renderer)
    return [first, second], programs


def test_the_lit_shader_compiled_for_the_scene_lights_draws_what_pyrenders_shader_draws(arm_rig):
    """skincli compiles pyrender's lit shader with its light loops bounded by the scene's
    counts (pyrender_ext.ProgramCache): the pictures of pyrender's own shader, whose loops
    run to uniforms, with directional, point and spot lights, and when a light goes away
    a program compiled for the lights left."""
    poser, plan = plan_for(arm_rig, [0.3, 0.7], size=(64, 48), backend="osmesa",
                           floor="none", animation="bend", antialias="off")
    ours, programs = pictures_with_changing_lights(poser, plan)
    pyrenders, plain = pictures_with_changing_lights(poser, plan, lambda self, scene, flags: {})
    counts = [dict(define for define in key[3] if define[0].startswith("N_")) for key in programs]
    assert counts == [{"N_DIRECTIONAL_LIGHTS": 3, "N_POINT_LIGHTS": 1, "N_SPOT_LIGHTS": 1},
                      {"N_DIRECTIONAL_LIGHTS": 3, "N_POINT_LIGHTS": 0, "N_SPOT_LIGHTS": 1}]
    assert len(plain) == 1  # pyrender's shader: one program whatever the lights
    for a, b in zip(ours, pyrenders):
        assert foreground(a).mean() > 0.05
        # The same bytes on the machines measured; a last-bit difference in the shading
        # (another SIMD width in llvmpipe) may move a channel by one level, no more.
        assert np.abs(a.astype(int) - b.astype(int)).max() <= 1
    # The point light's warm colour is there on the first frame and gone on the second.
    assert np.abs(ours[0].astype(int) - ours[1].astype(int)).max() > 20


def test_plan_parts_render_the_same_frames_as_the_whole(arm_rig):
    """A worker's share of the plan (same camera) gives the whole render's frames."""
    poser, plan = plan_for(arm_rig, np.linspace(0, 1, 5), size=SIZE, backend="osmesa",
                           floor="none", animation="bend")
    whole = list(render_frames(poser, plan))
    second_half = list(render_frames(poser, plan.part(slice(2, 5))))
    for a, b in zip(whole[2:], second_half):
        np.testing.assert_array_equal(a, b)


def test_per_frame_colours_from_a_function(arm_rig):
    """vertex_colors may depend on the deformed positions (a distortion view)."""
    def by_height(positions, normals):
        height = positions[..., 1]
        return colormap.sequential((height - 0.4) / 2.5)

    frames, _ = rendered(arm_rig, [0.0, 1.0], animation="bend", vertex_colors=by_height, lit=False)
    green = [f[..., 1][interior(foreground(f))] for f in frames]
    # Flat at heights 0.4..0.6 the arm is all the map's dark end; raised, its top end.
    assert green[0].max() < 80 and (green[1] > 190).sum() > 10


def test_bundled_cat_renders():
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")
    cat = skincli.load(CAT)
    frames, _ = rendered(cat, cat.clip(0).times[[0, 6]], size=(96, 72))
    for frame in frames:
        mask = foreground(frame)
        assert 0.05 < mask.mean() < 0.6
        rows, cols = np.nonzero(mask)
        # The camera fit keeps the whole cat in the picture, clear of every edge.
        assert rows.min() >= 2 and cols.min() >= 2 and rows.max() <= 69 and cols.max() <= 93
    moved = foreground(frames[0]) != foreground(frames[1])
    assert moved.sum() > 20  # the walk moves the legs between these frames


# ----------------------------------------------------------------------------------------
# Antialiasing


@pytest.fixture(scope="module")
def cat_pictures():
    """One frame of the cat's walk at 200x150 with each kind of antialiasing, and the
    same frame drawn 8x larger without, averaged down: each pixel's true coverage."""
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")
    cat = skincli.load(CAT)
    width, height, k = 200, 150, 8

    def picture(size, mode):
        return rendered(cat, [0.5], size=size, antialias=mode, floor="shadow")[0][0]

    pictures = {mode: picture((width, height), mode) for mode in render_module.ANTIALIAS}
    large = picture((width * k, height * k), "off").astype(float)
    pictures["coverage"] = large.reshape(height, k, width, k, 3).mean(axis=(1, 3))
    return pictures


def test_default_antialiasing_is_fxaa_over_the_plain_frame(cat_pictures):
    np.testing.assert_array_equal(cat_pictures["fxaa"], fxaa(cat_pictures["off"]))


def test_antialiasing_brings_edges_nearer_their_true_coverage(cat_pictures):
    rows, cols, _ = edge_pixels(luma(cat_pictures["off"]))
    assert len(rows) > 200

    def error(mode):
        return np.abs(cat_pictures[mode][rows, cols] - cat_pictures["coverage"][rows, cols]).mean()

    # Measured: fxaa 0.70x and msaa 0.42x the error of no antialiasing.
    assert error("fxaa") < 0.8 * error("off")
    assert error("msaa") < 0.6 * error("off")


def test_unknown_antialiasing_is_refused():
    from skincli.render import Look
    from skincli.requests import RenderRequest, RequestError

    with pytest.raises(RequestError, match="--antialias: 'ssaa' is not one of fxaa, msaa, off"):
        RenderRequest(look=Look(antialias="ssaa")).validate()


def test_rig_without_mesh_needs_skeleton_mode(arm_rig):
    arm_rig.mesh = None
    with pytest.raises(SkincliError, match="--mode skeleton"):
        rendered(arm_rig, [0.0])


# ----------------------------------------------------------------------------------------
# The command line: time semantics reach the picture


def cli(capsys, *args):
    status = main([str(a) for a in args])
    return status, capsys.readouterr().err


def read_sequence(folder):
    from PIL import Image

    return [np.asarray(Image.open(p)) for p in sorted(folder.glob("*.png"))]


def test_step_interpolation_at_a_high_rate_repeats_frames_linear_does_not(tmp_path, capsys):
    # "bend" has keys at 4 fps; rendered at 16 fps each key spans four frames.
    for interp in ("step", "linear"):
        status, err = cli(capsys, "render", ARM, "-a", "bend", "--fps", 16, "--interp", interp,
                          "--size", "96x72", "--backend", "osmesa", "--floor", "none",
                          "-o", tmp_path / interp / "%04d.png")
        assert status == 0, err
    step, linear = read_sequence(tmp_path / "step"), read_sequence(tmp_path / "linear")
    assert len(step) == len(linear) == 17
    same_step = [np.array_equal(a, b) for a, b in zip(step, step[1:])]
    # Within a key interval the held pose repeats; across a key it changes.
    assert same_step == [(i + 1) % 4 != 0 for i in range(16)]
    assert not any(np.array_equal(a, b) for a, b in zip(linear, linear[1:]))


def test_render_writes_an_mp4_of_the_expected_frames_and_size(tmp_path, capsys):
    import imageio.v3 as iio

    out = tmp_path / "arm.mp4"
    status, err = cli(capsys, "render", ARM, "-a", "bend", "--fps", 8, "--size", "95x71",
                      "--backend", "osmesa", "-o", out)
    assert status == 0, err
    assert f"wrote {out}" in err and "9 frames" in err
    frames = iio.imread(out, plugin="FFMPEG")  # H.264 decoded by ffmpeg
    assert frames.shape == (9, 72, 96, 3)  # odd sizes padded to even for yuv420p
    meta = iio.immeta(out, plugin="FFMPEG")
    assert meta["codec"].startswith("h264") and meta["fps"] == 8
    assert not list(tmp_path.glob(".*"))  # no temporary left behind


def test_render_defaults_to_the_bundled_cat_as_cat_mp4(tmp_path, capsys, monkeypatch):
    if not CAT.is_dir():
        pytest.skip("assets/cat is not built")
    monkeypatch.chdir(tmp_path)
    status, err = cli(capsys, "render", "--frames", "0:2", "--size", "64x48", "--backend", "osmesa")
    assert status == 0, err
    assert (tmp_path / "cat.mp4").stat().st_size > 0 and "wrote cat.mp4" in err


def test_quiet_render_prints_nothing(tmp_path, capsys):
    status, err = cli(capsys, "-q", "render", ARM, "--size", "64x48", "--backend", "osmesa",
                      "-o", tmp_path / "a.gif")
    assert status == 0 and err == ""


def test_progress_goes_to_stderr(tmp_path, capsys):
    status, err = cli(capsys, "render", ARM, "--size", "64x48", "--backend", "osmesa",
                      "-o", tmp_path / "a.gif")
    assert status == 0 and "frames" in err and "/s" in err


def test_one_png_for_one_frame_and_a_clear_error_for_more(tmp_path, capsys):
    status, err = cli(capsys, "render", ARM, "--frames", "2", "--size", "64x48",
                      "--backend", "osmesa", "-o", tmp_path / "pose.png")
    assert status == 0, err
    status, err = cli(capsys, "render", ARM, "--frames", "2", "--size", "64x48",
                      "--backend", "osmesa", "-o", tmp_path / "seq" / "%02d.png")
    assert status == 0, err
    assert (tmp_path / "pose.png").read_bytes() == (tmp_path / "seq" / "00.png").read_bytes()
    status, err = cli(capsys, "render", ARM, "--size", "64x48", "--backend", "osmesa",
                      "-o", tmp_path / "all.png")
    assert status == 1 and "frames do not fit one .png" in err
    assert not (tmp_path / "all.png").exists()


def test_error_mid_render_leaves_no_output_and_keeps_the_old_file(tmp_path, capsys, monkeypatch):
    out = tmp_path / "arm.mp4"
    out.write_bytes(b"previous video")

    def failing(rig, plan, renderer=None):
        yield np.zeros((48, 64, 3), np.uint8)
        yield np.zeros((48, 64, 3), np.uint8)
        raise SkincliError("the GPU caught fire", "arm", code="TEST")

    monkeypatch.setattr(render_module, "render_frames", failing)
    status, err = cli(capsys, "render", ARM, "--size", "64x48", "--backend", "osmesa", "-o", out)
    assert status == 1 and "caught fire" in err
    assert out.read_bytes() == b"previous video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["arm.mp4"]


def test_ctrl_c_mid_render_leaves_no_output(tmp_path, capsys, monkeypatch):
    def interrupted(rig, plan, renderer=None):
        yield np.zeros((48, 64, 3), np.uint8)
        raise KeyboardInterrupt

    monkeypatch.setattr(render_module, "render_frames", interrupted)
    for name in ("a.mp4", "a.gif", "frames/%04d.png"):
        status, err = cli(capsys, "render", ARM, "--size", "64x48", "--backend", "osmesa",
                          "-o", tmp_path / name)
        assert status == 130 and "interrupted" in err
    assert list(tmp_path.iterdir()) == []


def test_bad_look_options_are_usage_errors(capsys):
    for args in (["--size", "64"], ["--size", "4x4"], ["--background", "nocolour"],
                 ["--distance", "-1"]):
        status, err = cli(capsys, "render", ARM, *args, "-o", "x.mp4")
        assert status == 2, args


def test_unknown_output_type_is_refused_before_loading(capsys, tmp_path):
    status, err = cli(capsys, "render", tmp_path / "missing-rig", "-o", tmp_path / "a.avi")
    assert status == 1 and "unknown output type '.avi'" in err


# ----------------------------------------------------------------------------------------
# Backend choice


def test_backend_auto_follows_the_environment_then_the_hardware(monkeypatch):
    monkeypatch.setenv("PYOPENGL_PLATFORM", "egl")
    assert render_module.choose_backend("auto") == "egl"
    monkeypatch.delenv("PYOPENGL_PLATFORM")
    monkeypatch.setattr(render_backend, "gpu_present", lambda: False)
    assert render_module.choose_backend("auto") == "osmesa"
    monkeypatch.setattr(render_backend, "gpu_present", lambda: True)
    assert render_module.choose_backend("auto") == "egl"
    assert render_module.choose_backend("osmesa") == "osmesa"
    with pytest.raises(SkincliError, match="unknown backend"):
        render_module.choose_backend("vulkan")


def test_switching_platform_after_opengl_is_loaded_is_refused(arm_rig, monkeypatch):
    rendered(arm_rig, [0.0])  # OpenGL is now bound to OSMesa in this process
    with pytest.raises(SkincliError, match="already set up for osmesa"):
        render_module.import_pyrender("egl")


def test_gpu_detection_without_egl_library_says_no(monkeypatch):
    import ctypes.util

    monkeypatch.setattr(ctypes.util, "find_library", lambda name: None)
    assert render_module.gpu_present() is False


# Every message the GL driver sends PyOpenGL's debug callback while skincli draws, in a
# fresh process (PyOpenGL installs the callback in its first context only); then a
# deliberate GL error, which shows the callback was listening.
DRIVER_MESSAGES = textwrap.dedent("""
    import ctypes, sys
    import numpy as np
    from OpenGL import dispatch
    if not hasattr(dispatch, "_ctypes_debug_callback"):
        sys.exit(3)  # a PyOpenGL without the debug callback (before 4.0) or its C layer
    messages, pyopengls = [], dispatch._ctypes_debug_callback

    def listen(source, kind, ident, severity, length, text, user):
        messages.append(ctypes.string_at(text, length).decode(errors="replace"))
        pyopengls(source, kind, ident, severity, length, text, user)  # so the GLError is raised

    dispatch._ctypes_debug_callback = listen
    import skincli
    from skincli.render import render_frames, renderer_for
    from tests.conftest import ARM
    from tests.helpers import plan_for
    rig = skincli.load(ARM)
    # The mesh and the skeleton overlay, every buffer skincli rewrites each frame; 8
    # frames, as Mesa speaks up from the 4th rewrite of a buffer on.
    poser, plan = plan_for(rig, np.linspace(0, 1, 8), backend="osmesa", animation="bend",
                           skeleton=True, keep=False)
    with renderer_for(poser, plan) as renderer:
        list(render_frames(poser, plan, renderer))
        print(len(messages), messages[:2])
        from OpenGL import GL
        try:
            GL.glEnable(0x7FFF)  # not a capability: GL_INVALID_ENUM
        except GL.GLError:
            pass
        print(len(messages), messages[-1:])
""")


def test_drawing_frames_sends_the_driver_no_debug_messages():
    """Mesa reports rewriting a GL_STATIC_DRAW buffer as a performance problem, each frame,
    through PyOpenGL's debug callback: Python run inside a GL call, where a worker's stop
    signal once landed and was swallowed (gl._DynamicGeometry writes new dynamic storage)."""
    result = subprocess.run([sys.executable, "-c", DRIVER_MESSAGES], cwd=ROOT, capture_output=True,
                            text=True, timeout=120)
    if result.returncode == 3:
        pytest.skip("this PyOpenGL reports GL errors without a Python debug callback")
    assert result.returncode == 0, result.stderr
    drawing, error = result.stdout.splitlines()
    if "GL_INVALID_ENUM" not in error:
        pytest.skip("PyOpenGL's debug callback is not its Python one here (C layer, no KHR_debug)")
    assert drawing == "0 []"


# What pyrender's import runs in a fresh process: trimesh deferred (deferred.defer_package)
DEFERRED_TRIMESH = textwrap.dedent("""
    import sys, threading
    import numpy as np
    from skincli.render.backend import import_pyrender

    pyrender = import_pyrender("osmesa")
    print(sorted(m for m in ("trimesh.base", "trimesh.creation", "scipy.spatial")
                 if m in sys.modules))
    pose = np.eye(4)
    pose[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    node = pyrender.Node(matrix=pose)  # its rotation comes from trimesh.transformations
    print(np.allclose(node.rotation, [0, 0, np.sqrt(0.5), np.sqrt(0.5)]))

    import trimesh
    classes = []
    readers = [threading.Thread(target=lambda: classes.append(trimesh.Trimesh)) for _ in range(4)]
    for reader in readers:
        reader.start()
    for reader in readers:
        reader.join()
    sphere = trimesh.creation.icosphere(subdivisions=2)
    print(len(set(classes)), isinstance(sphere, classes[0]), len(sphere.vertices),
          np.allclose(np.linalg.norm(sphere.vertices, axis=1), 1.0))
    mesh = pyrender.Mesh.from_trimesh(sphere)
    print(mesh.primitives[0].positions.shape, "trimesh.base" in sys.modules)
""")


def test_pyrender_loads_without_running_trimesh_which_loads_whole_when_used():
    result = subprocess.run([sys.executable, "-c", DEFERRED_TRIMESH], capture_output=True,
                            text=True, check=True)
    lines = result.stdout.splitlines()
    assert lines[0] == "[]"  # neither trimesh's body nor scipy.spatial ran
    assert lines[1] == "True"  # a quarter turn about z: (x, y, z, w) = (0, 0, √½, √½)
    # Four threads reading at once got one class; an icosphere of 2 subdivisions has
    # 10 * 4^2 + 2 vertices, all on the unit sphere.
    assert lines[2] == "1 True 162 True"
    assert lines[3] == "(162, 3) True"


def test_trimesh_imported_already_is_left_as_it_is():
    import trimesh

    defer_package("trimesh")
    assert sys.modules["trimesh"] is trimesh and hasattr(trimesh, "Trimesh")


# ----------------------------------------------------------------------------------------
# Pure helpers


def test_fit_distance_puts_every_point_inside_with_the_margin_touching():
    rng = np.random.default_rng(3)
    points = rng.normal(size=(200, 3)) * [1.0, 0.3, 2.0]
    for azimuth, elevation in ((0, 0), (35, 18), (90, 0), (200, 60), (0, 90)):
        view = camera.View(azimuth, elevation)
        shot = camera.frame_points(points, view, 1, 4 / 3)
        column, row = project(points, shot.poses[0], shot.yfov, (400, 300))
        x, y = column / 400 * 2 - 1, row / 300 * 2 - 1
        limit = 1 - 2 * camera.MARGIN
        assert np.abs(x).max() <= limit + 1e-6 and np.abs(y).max() <= limit + 1e-6
        assert max(np.abs(x).max(), np.abs(y).max()) > limit - 1e-3  # tight, not loose
        # Centred: the extents are balanced left/right and top/bottom.
        assert abs(x.max() + x.min()) < 0.02 or abs(y.max() + y.min()) < 0.02


def test_named_views_look_from_the_stated_side():
    def eye(name):
        azimuth, elevation = camera.VIEWS[name]
        axes = camera.camera_axes(np.array([azimuth]), elevation)
        return camera.pose_matrix(axes, np.zeros(3), 1.0)[0, :3, 3]

    np.testing.assert_allclose(eye("front"), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(eye("side"), [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(eye("top"), [0, 1, 0], atol=1e-12)
    three_quarter = eye("three-quarter")
    assert three_quarter[0] > 0 and three_quarter[1] > 0 and three_quarter[2] > three_quarter[0]


def test_camera_axes_are_right_handed_rotations():
    axes = camera.camera_axes(np.array([0.0, 35.0, 90.0, 270.0]), 90.0)
    for frame in axes:
        np.testing.assert_allclose(frame @ frame.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(frame) == pytest.approx(1.0)


def test_extreme_points_are_the_farthest_vertices_per_frame():
    rng = np.random.default_rng(0)
    positions = rng.normal(size=(3, 50, 3))
    directions = camera.fibonacci_directions(7)
    points = camera.extreme_points(positions, directions).reshape(3, 7, 3)
    for f in range(3):
        for d, direction in enumerate(directions):
            assert points[f, d] @ direction == pytest.approx((positions[f] @ direction).max())


def test_bones_run_from_head_to_tail_with_faces_pointing_out():
    heads = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]])
    tails = np.array([[0.0, 2.0, 0.0], [1.0, 1.0, 3.0]])
    widths = np.array([0.2, 0.1])
    positions, normals = geometry.bone_geometry(heads, tails, widths)
    corners = positions.reshape(2, 8, 3, 3)
    for b in range(2):
        axis = (tails[b] - heads[b]) / np.linalg.norm(tails[b] - heads[b])
        along = (corners[b].reshape(-1, 3) - heads[b]) @ axis
        assert along.min() == pytest.approx(0)
        assert along.max() == pytest.approx(np.linalg.norm(tails[b] - heads[b]))
        radial = corners[b].reshape(-1, 3) - heads[b] - np.outer(along, axis)
        assert np.linalg.norm(radial, axis=1).max() == pytest.approx(widths[b])
        centres = corners[b].mean(axis=1)
        middle = heads[b] + geometry.RING_AT * (tails[b] - heads[b])
        face_normals = normals.reshape(2, 8, 3, 3)[b, :, 0]
        assert np.all(np.sum(face_normals * (centres - middle), axis=1) > 0)
        np.testing.assert_allclose(np.linalg.norm(face_normals, axis=1), 1.0)


def test_only_bones_out_of_deforming_joints_are_drawn():
    parents = np.array([-1, 0, 1, 2, 2])
    rest = np.array([[0, 0, 0], [0, 0, 0], [0, 1, 0], [0, 2, 0], [1, 2, 0]], float)
    deforming = np.array([False, False, True, True, False])
    pairs, widths, spheres = geometry.skeleton_bones(parents, rest, 3.0, deforming)
    # 0 -> 1 has no length; 1 -> 2 starts at a helper joint; 2 -> 3 and 2 -> 4 stay.
    assert pairs.tolist() == [[2, 3], [2, 4]]
    assert spheres.tolist() == [2, 3, 4]
    assert np.all(widths > 0)


def test_ground_shadow_lies_under_low_points_along_the_slant():
    bounds = np.array([[-1.0, 0.0, -1.0], [1.0, 1.0, 1.0]])
    grid = shadow.ShadowGrid.around(bounds, 3.0, slant=(0.5, 0.0))
    near_floor = shadow.shadow_field(np.array([[0.0, 0.0, 0.0]]), grid)
    rows, cols = np.unravel_index(np.argmax(near_floor), grid.shape)
    x0, z0 = grid.origin
    assert x0 + (cols + 0.5) * grid.cell == pytest.approx(0.0, abs=grid.cell)
    assert z0 + (rows + 0.5) * grid.cell == pytest.approx(0.0, abs=grid.cell)
    raised = shadow.shadow_field(np.array([[0.0, 0.6, 0.0]]), grid)
    rows, cols = np.unravel_index(np.argmax(raised), grid.shape)
    assert x0 + (cols + 0.5) * grid.cell == pytest.approx(0.3, abs=grid.cell)  # 0.6 * slant
    assert raised.max() < near_floor.max()  # higher casts fainter
    above_reach = shadow.shadow_field(np.array([[0.0, grid.reach * 1.01, 0.0]]), grid)
    assert above_reach.max() == 0


def test_the_compiled_shadow_blur_gives_numpys_bytes_and_a_gaussian(monkeypatch):
    pytest.importorskip("numba")
    rng = np.random.default_rng(5)
    for shape in [(128, 48), (3, 200), (1, 1)]:
        field = rng.random(shape) ** 3
        for sigma in (1.0, 3.5):
            compiled = shadow._blur(field, sigma)
            with monkeypatch.context() as patch:
                patch.setattr(shadow, "_compiled", lambda: {})
                plain = shadow._blur(field, sigma)
            assert compiled.tobytes() == plain.tobytes()
    # Independently: one lit cell far from the edges spreads as the sampled Gaussian,
    # its total kept.
    spot = np.zeros((41, 41))
    spot[20, 20] = 1.0
    blurred = shadow._blur(spot, 3.5)
    taps = np.exp(-0.5 * (np.arange(-9, 10) / 3.5) ** 2)
    taps /= taps.sum()
    np.testing.assert_allclose(blurred[11:30, 11:30], np.outer(taps, taps), atol=1e-15)
    assert blurred.sum() == pytest.approx(1.0, abs=1e-12)


def test_the_compiled_surface_shadow_gives_numpys_bytes(monkeypatch, arm_rig):
    """The samples gathered and cast in one compiled pass against numpy's einsum and
    shadow_field: the arm bending over a clip, and meshes scattered so that points fall
    outside the grid, above the reach, on cell borders and at NaN."""
    pytest.importorskip("numba")
    mesh = arm_rig.mesh
    indices, weights = geometry.surface_samples(mesh.vertices, mesh.faces, count=5000)
    bounds = np.array([mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)])
    grid = shadow.ShadowGrid.around(bounds, float(np.ptp(bounds, axis=0).max()), slant=(0.3, -0.2))
    posed = arm_rig.deform(arm_rig.sample(np.linspace(0.0, arm_rig.clip(0).duration, 12)))
    rng = np.random.default_rng(8)
    scattered = [mesh.vertices + rng.normal(scale=s, size=mesh.vertices.shape) for s in (0.1, 1.0, 5.0)]
    on_borders = mesh.vertices.copy()
    on_borders[:, 0] = grid.origin[0] + np.round((on_borders[:, 0] - grid.origin[0]) / grid.cell) * grid.cell
    with_nan = mesh.vertices.copy()
    with_nan[::7, 1] = np.nan
    for positions in [*posed, *scattered, on_borders, with_nan]:
        compiled = shadow.surface_shadow(positions, indices, weights, grid)
        with monkeypatch.context() as patch:
            patch.setattr(shadow, "_compiled", lambda: {})
            plain = shadow.surface_shadow(positions, indices, weights, grid)
        points = np.einsum("sk,skd->sd", weights, positions[indices])
        assert compiled.tobytes() == plain.tobytes() == shadow.shadow_field(points, grid).tobytes()
    assert shadow.surface_shadow(posed[0], indices, weights, grid).max() > 0.1


def test_surface_samples_lie_on_the_mesh_spread_by_area():
    vertices = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [10, 0, 0], [11, 0, 0], [10, 3, 0]], float)
    faces = np.array([[0, 1, 2], [3, 4, 5]])
    indices, weights = geometry.surface_samples(vertices, faces, count=4000)
    assert np.all(weights >= 0) and np.allclose(weights.sum(axis=1), 1)
    on_big = (indices == faces[1]).all(axis=1).mean()
    assert on_big == pytest.approx(0.75, abs=0.03)  # areas 0.5 and 1.5


def test_closed_outward_meshes_are_told_apart():
    import trimesh

    sphere = trimesh.creation.icosphere(2)
    vertices, faces = np.asarray(sphere.vertices), np.asarray(sphere.faces)
    assert geometry.is_closed_outward(vertices, faces)
    assert not geometry.is_closed_outward(vertices, faces[:, ::-1])  # inside out
    assert not geometry.is_closed_outward(vertices, faces[1:])  # a hole
    # Split at a seam (duplicated vertices) is still closed.
    split = np.concatenate([vertices, vertices[:1]])
    seam_faces = faces.copy()
    seam_faces[0][seam_faces[0] == 0] = len(vertices)
    assert geometry.is_closed_outward(split, seam_faces)


def test_facing_shade_keeps_colours_facing_the_camera_exact():
    colors = np.full((3, 3), 0.8)
    positions = np.zeros((3, 3))
    normals = np.array([[0, 0, 1.0], [1.0, 0, 0], [0, np.sqrt(0.5), np.sqrt(0.5)]])
    shaded = render_module.facing_shaded(colors, positions, normals, np.array([0, 0, 5.0]), 0.5)
    np.testing.assert_allclose(shaded[0], 0.8)  # facing: exact
    np.testing.assert_allclose(shaded[1], 0.8 * 0.5)  # edge-on: darkened by the amount
    np.testing.assert_allclose(shaded[2], 0.8 * (1 - 0.5 * (1 - np.sqrt(0.5)) ** 2))


def test_a_rig_without_mesh_renders_its_skeleton(shared, tmp_path, capsys):
    bvh = shared / "fixtures" / "bvh" / "cmu_12_01_walk.bvh"
    out = tmp_path / "walk.gif"
    status, err = cli(capsys, "render", bvh, "--frames", "0:40:20", "--size", "96x72",
                      "--backend", "osmesa", "-o", out)
    assert status == 0, err
    assert "no mesh; drawing its skeleton" in err
    from PIL import Image

    with Image.open(out) as gif:
        assert gif.n_frames == 3


def test_renders_sharing_points_share_one_camera(arm_rig):
    """Side-by-side panels (say, two skinning methods) get one camera from the union of
    their clip points."""
    from skincli.render import framing_points

    times = np.linspace(0, 1, 3)
    posers = [plan_for(arm_rig, times, size=SIZE, backend="osmesa", animation="bend", skinning=m)[0]
              for m in ("lbs", "dqs")]
    lbs, _ = plan_for(arm_rig, times, size=SIZE, backend="osmesa", animation="bend")
    look = render_module.Look(size=SIZE, backend="osmesa")
    points = np.concatenate([framing_points(p, times, look, SIZE[0] / SIZE[1])[0] for p in posers])
    plans = [plan_render(p, times, look, render_module.Style(), points=points) for p in posers]
    np.testing.assert_array_equal(plans[0].shot.poses, plans[1].shot.poses)
    alone = plan_render(posers[0], times, look, render_module.Style())
    assert plans[0].shot.distance >= alone.shot.distance - 1e-9
