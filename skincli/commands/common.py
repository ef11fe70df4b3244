"""Options shared by the commands, and their parsed values turned into the parts of a
request (``skincli.requests``): which rig, which clip and times, how to skin, how the
pictures look. The textual forms are parsed by ``requests.parse_*``, the one spelling
the command line and job lists share."""

from __future__ import annotations

import functools
from pathlib import Path

import click

from .. import requests

VIEW_NAMES = requests.VIEWS


def _decorate(command, decorators):
    return functools.reduce(lambda f, d: d(f), reversed(decorators), command)


def _parsing(parse):
    """A click callback from a ``requests.parse_*`` function (None passes through)."""
    def callback(ctx, param, value):
        if value is None:
            return None
        try:
            return parse(value)
        except ValueError as error:
            raise click.BadParameter(str(error)) from None
    return callback


def rig_options(command):
    """RIG argument plus --mesh/--skeleton-file/--animation-file/--weights for native
    parts. The skeleton part is --skeleton-file in every command, because --skeleton
    means "draw the skeleton" where pictures are made."""
    return _decorate(command, [
        click.argument("rig", required=False, type=click.Path(dir_okay=True)),
        click.option("--mesh", type=click.Path(exists=True, dir_okay=False),
                     help="Native rig part: the OBJ mesh."),
        click.option("--skeleton-file", "skeleton", type=click.Path(exists=True, dir_okay=False),
                     help="Native rig part: the .skel skeleton."),
        click.option("--animation-file", "animation_files", multiple=True,
                     type=click.Path(exists=True, dir_okay=False),
                     help="Native rig part: a .anim file (repeatable)."),
        click.option("--weights", type=click.Path(exists=True, dir_okay=False),
                     help="Native rig part: the .weights skin."),
    ])


def clip_options(command):
    """--animation, --frames, --fps, --speed, --interp, --loop."""
    return _decorate(command, [
        click.option("-a", "--animation", default="0", show_default=True,
                     help="Clip name or index (a name matches ignoring case when one clip does)."),
        click.option("--frames", help="Key frames: START:STOP (resampled at --fps), "
                     "START:STOP:STEP, N or N,M,... Default: the whole clip."),
        click.option("--fps", metavar="FPS|key", callback=_parsing(requests.parse_fps),
                     help="Output frames per second. key: the clip's key rate (every frame a "
                     "key). Default: the key rate when it is 24-60; 30 for clips keyed more "
                     "sparsely (interpolated between keys); for denser ones (mocap) the key "
                     "rate divided down to 60 or less (30 for a .gif), every frame a key."),
        click.option("--speed", type=float, default=1.0, show_default=True, help="Playback speed factor."),
        click.option("--interp", type=click.Choice(requests.INTERPOLATIONS),
                     help="Force an interpolation (default: each channel's own)."),
        click.option("--loop", is_flag=True, help="Wrap times past the end; a whole clip "
                     "drops its closing key so the output loops."),
    ])


def motion_options(command):
    """--motion SOURCE, --motion-clip NAME|INDEX, --map auto|FILE, --plant-feet: another
    file's motion retargeted onto RIG."""
    return _decorate(command, [
        click.option("--motion", metavar="SOURCE", type=click.Path(dir_okay=True),
                     help="Play this file's motion on RIG, retargeted (a BVH, glTF, FBX or rig "
                     "folder). Times, --frames, --fps, --loop and --interp refer to its clip."),
        click.option("--motion-clip", metavar="NAME|INDEX",
                     help="The clip of --motion to play (default: its first)."),
        click.option("--map", "joint_map", metavar="auto|FILE", type=click.Path(dir_okay=False),
                     help="How --motion's joints map onto RIG's: auto (by the naming schemes "
                     "and the hierarchy, the default) or a file of 'SOURCE_JOINT TARGET_JOINT' "
                     "lines."),
        click.option("--plant-feet", is_flag=True,
                     help="With --motion: where the source's foot rests, hold RIG's foot still on "
                     "the floor (two-bone IK on the legs; the hips come down where a leg cannot "
                     "reach)."),
    ])


def skinning_options(command):
    return _decorate(command, [
        click.option("--skinning", type=click.Choice(requests.SKINNING), default="lbs",
                     show_default=True, help="Skinning method."),
        max_influences_option,
    ])


def max_influences_option(command):
    return click.option("--max-influences", type=click.IntRange(min=1),
                        help="Keep each vertex's K strongest influences (renormalized).")(command)


def look_options(command):
    """--size, --camera, --azimuth, --elevation, --distance, --orbit, --background,
    --floor, --backend, --antialias, --camera-follow, --hud, --hud-text."""
    return _decorate(command, [
        click.option("--size", default="640x480", show_default=True, metavar="WxH",
                     callback=_parsing(requests.parse_size), help="Picture size in pixels."),
        click.option("--camera", "view_name", type=click.Choice(VIEW_NAMES), default="three-quarter",
                     show_default=True, help="Named view (the character faces +Z, Y is up)."),
        click.option("--azimuth", type=float, metavar="DEG",
                     help="Degrees around the vertical from the front (90: the left side)."),
        click.option("--elevation", type=float, metavar="DEG", help="Degrees above the horizon."),
        click.option("--distance", type=float, metavar="D",
                     help="Camera distance in the rig's units (default: fit the whole clip)."),
        click.option("--orbit", is_flag=True, help="Turn the camera once around the rig over the clip."),
        click.option("--background", default="#eceef0", show_default=True, metavar="COLOR",
                     callback=_parsing(requests.parse_color), help="Colour name or #rrggbb."),
        click.option("--floor", type=click.Choice(requests.FLOORS), default="shadow",
                     show_default=True,
                     help="A soft ground shadow, a grid floor with the shadow, or nothing."),
        click.option("--backend", type=click.Choice(requests.BACKENDS), default="auto",
                     show_default=True, help="OpenGL: EGL on a GPU, OSMesa (software) otherwise."),
        click.option("--antialias", metavar="[fxaa|msaa|off]", default="fxaa", show_default=True,
                     callback=_parsing(requests.parse_antialias),
                     help="Smooth edges. fxaa: a filter over each picture (about 4 ms at "
                     "640x480); msaa: 4x multisampling, the most exact (in software about 2x "
                     "the render time for the cat, 3x for dense meshes); off."),
        *review_options,
    ])


# --camera-follow, --hud, --hud-text: part of the look (render.look.Look), so every
# command with the look options takes them, and so does a batch column.
review_options = [
    click.option("--camera-follow", "camera_follow", is_flag=True,
                 help="Follow the character: the view direction stays, the distance is fitted "
                 "to the character alone and the camera moves along the root's smoothed "
                 "horizontal path, the floor grid and shadow sliding under it."),
    click.option("--hud", is_flag=True,
                 help="Burn a text band into each frame: rig, clip, method (and "
                 "--max-influences), rate, frame number and clip time."),
    click.option("--hud-text", metavar="TEXT", callback=_parsing(requests.parse_hud_text),
                 help="A free label in the band, with fields {rig} {clip} {frame} {time:.2f} "
                 "{method} filled in per frame (with or without --hud)."),
]


def video_options(command):
    """--crf and --quality: how hard .mp4 and .webm outputs are compressed."""
    return _decorate(command, [
        click.option("--crf", type=int, metavar="N",
                     help="Constant rate factor of .mp4 (H.264: 0-51, default 18) and .webm "
                     "(VP9: 0-63, default 31) outputs: lower is better and larger."),
        click.option("--quality", type=click.Choice(requests.QUALITIES),
                     help="A named --crf for either codec: high (the default: 18 for .mp4, 31 "
                     "for .webm), medium (23, 36) or low (28, 42)."),
    ])


def dataset_options(command):
    """--annotations, --annotations-include, --parts, --seed, --jitter."""
    return _decorate(command, [
        click.option("--annotations", "annotations_folder", metavar="DIR",
                     help="Beside the pictures, what each shows: DIR/camera.json (intrinsics, "
                     "conventions), DIR/%04d.npz per frame (camera, 2D/3D joints and their "
                     "visibility, depth, mask, body-part labels) and DIR/keypoints.json (COCO "
                     "keypoints)."),
        click.option("--annotations-include", "annotations_include", metavar="LIST",
                     callback=_parsing(requests.parse_include),
                     help="Extra images per frame: normals (camera-space unit normals)."),
        click.option("--parts", "parts_file", type=click.Path(exists=True, dir_okay=False),
                     help="A two-column text file (joint, part name): label pixels with "
                     "these parts instead of joints."),
        click.option("--seed", type=click.IntRange(min=0),
                     help="Vary the camera, background and key light at random within "
                     "--jitter's ranges, the same for the same seed on every machine."),
        click.option("--jitter", metavar="SPEC", callback=_parsing(requests.parse_jitter),
                     help="Ranges for --seed, e.g. azimuth=180,elevation=20,distance=0.3,"
                     "background=0.15:0.95,light=30 (these are the defaults; degrees ±, "
                     "distance up to that share farther, background sRGB LOW:HIGH; 0 "
                     "switches one off)."),
    ])


def jobs_option(command):
    """--jobs N|auto (default auto: see the help text and ``parallel.choose_jobs``)."""
    return click.option(
        "-j", "--jobs", default="auto", show_default=True, metavar="N|auto",
        callback=_parsing(requests.parse_jobs),
        help="Worker processes, each with its own OpenGL context; frames are written in "
        "order. auto: one per core, or 1 when the work is too short to gain from more "
        "(starting workers costs about a second).")(command)


# ---------------------------------------------------------------- parsed values -> parts


def rig_source(params: dict) -> requests.RigSource:
    return requests.RigSource(params.get("rig"), params.get("mesh"), params.get("skeleton"),
                              tuple(params.get("animation_files") or ()), params.get("weights"))


def motion_source(params: dict, path=None) -> requests.MotionSource | None:
    """The MotionSource of --motion (or ``path``), --motion-clip, --map and --plant-feet;
    None without.
    A --map of "auto" means auto even as a path (job lists resolve it like one)."""
    path = path or params.get("motion")
    if path is None:
        if params.get("motion_clip") or params.get("joint_map") or params.get("plant_feet"):
            raise click.UsageError("--motion-clip, --map and --plant-feet go with --motion")
        return None
    chosen = params.get("joint_map")
    if chosen is None or (Path(chosen).name == "auto" and not Path(chosen).exists()):
        chosen = "auto"
    return requests.MotionSource(str(path), params.get("motion_clip"), str(chosen),
                                 bool(params.get("plant_feet")))


def timing(params: dict) -> requests.Timing:
    return requests.Timing(str(params.get("animation", "0")), params.get("frames"),
                           params.get("fps"), params.get("speed", 1.0), params.get("interp"),
                           bool(params.get("loop")))


def skinning(params: dict) -> requests.Skinning:
    return requests.Skinning(params.get("skinning", "lbs"), params.get("max_influences"))


def look(params: dict) -> requests.Look:
    return requests.Look(params["size"], params["view_name"], params.get("azimuth"),
                         params.get("elevation"), params.get("distance"), bool(params.get("orbit")),
                         params["background"], params["floor"], params["backend"],
                         params["antialias"], follow=bool(params.get("camera_follow")),
                         hud=bool(params.get("hud")), hud_text=params.get("hud_text"))


def encoding(params: dict) -> requests.Encoding:
    return requests.Encoding(params.get("crf"), params.get("quality"))


def annotations(params: dict) -> requests.Annotations:
    return requests.Annotations(params.get("annotations_folder"),
                                tuple(params.get("annotations_include") or ()),
                                params.get("parts_file"))


def variation(params: dict) -> requests.Variation:
    jitter = params.get("jitter")
    return requests.Variation(params.get("seed"), jitter if jitter is not None else requests.Jitter())


def default_output(rig, suffix: str) -> str:
    """``<rig name><suffix>`` in the current folder; the bundled rig is the cat."""
    name = "cat" if rig is None else Path(str(rig).rstrip("/")).stem or "render"
    return name + suffix


def context_of(ctx: click.Context):
    """The pipeline's Context from the global options (--quiet, --strict)."""
    from ..run import Context

    options = ctx.find_root().obj or {}
    return Context(bool(options.get("quiet")), bool(options.get("strict")))


def run_request(ctx: click.Context, function, request) -> None:
    """Run a request; a value no request may hold is a usage error naming its option."""
    from ..requests import RequestError

    try:
        function(request, context_of(ctx))
    except RequestError as error:
        raise click.BadParameter(error.detail, param_hint=error.option) from None


def is_quiet(ctx: click.Context) -> bool:
    return bool((ctx.find_root().obj or {}).get("quiet"))
