"""The pipeline: a request in, files out. Each command builds a request
(``skincli.requests``) and calls one function here; ``skincli batch`` calls the same
steps on its workers. Nothing here knows click.

    load (formats) -> times (timeline) -> plan (render.plan: posing, camera)
      -> frames (frames.Poser: sample, pose, skin) -> draw (render.draw) -> write (write)

``Context`` carries what the user asked of messages (``--quiet``, ``--strict``): the
rig's warnings are printed once, or stop the run under ``--strict``.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .errors import SkincliError
from .frames import Poser, Posing
from .progress import Progress, note
from .requests import (CompareRequest, ExportRequest, RenderRequest, RequestError, RetargetRequest, Timing,
                       WeightsRequest)

# The turntable of a rig without clips: this long at the output rate.
ORBIT_SECONDS = 4.0
DEFAULT_RATE = 30.0
# Each method's panel title in ``compare``, and a short one for narrow panels.
METHOD_LABELS = {"lbs": ("LBS (linear blend)", "LBS"), "dqs": ("DQS (dual quaternion)", "DQS"),
                 "cor": ("CoR (centers of rotation)", "CoR")}


@dataclass(frozen=True)
class Context:
    quiet: bool = False
    strict: bool = False

    def note(self, message: str) -> None:
        note(message, self.quiet)

    def report(self, findings) -> None:
        """The input's warnings, one line each, or the first as the error under strict."""
        warnings = [f for f in findings if f.severity == "warning"]
        if self.strict and warnings:
            first = warnings[0]
            raise SkincliError(f"{first.message} [{first.code}] (--strict)", first.file,
                               first.place, first.code)
        for finding in warnings:
            self.note(f"skincli: warning: {finding.line()} [{finding.code}]")


def load_rig(source, context: Context):
    """The rig of a RigSource, its warnings reported."""
    rig = source.load()
    context.report(rig.findings)
    return rig


def request_rig(request, context: Context):
    """The rig a request names; with ``request.motion``, the motion's clip retargeted onto
    it becomes its only clip (so the request's timing refers to that clip)."""
    rig = load_rig(request.rig, context)
    motion = getattr(request, "motion", None)
    return rig if motion is None else with_motion(rig, motion, context)


def with_motion(rig, motion, context: Context, every_clip: bool = False):
    """``rig`` playing ``motion`` (a MotionSource): its clip, or with ``every_clip`` all
    of them, retargeted (``skincli.retarget``); the map and scale noted."""
    from dataclasses import replace

    from .requests import RigSource
    from .retarget import prepare

    source = load_rig(RigSource(motion.path), context)
    if not source.animations:
        raise SkincliError("has no animations to retarget", source.source, code="NO_ANIMATION")
    clips = source.animations if every_clip else [source.clip(motion.clip or 0)]
    retargeting = prepare(source, rig, motion.map)
    found = retargeting.report()
    context.note(f"skincli: retargeting {', '.join(c.name for c in clips)} from {source.name} "
                 f"onto {rig.name}: {len(found['map'])} joints mapped ({found['how']}), "
                 f"scale {found['scale']:.4g}, source unit {found['source']['unit']}")
    moved = [retargeting.clip(c, plant_feet=motion.plant_feet) for c in clips]
    for remark in retargeting.notes:
        context.note(f"skincli: note: {remark}")
    return replace(rig, animations=moved, checked=True)


# ---------------------------------------------------------------- which times


@dataclass(frozen=True)
class Times:
    """The clip (None: the default pose), the times in seconds and the output rate."""

    clip: object
    times: np.ndarray
    rate: float

    @property
    def animation(self):
        return None if self.clip is None else self.clip.name


def requested_times(rig, timing: Timing, orbit: bool = False, still: bool = False,
                    gif: bool = False) -> Times:
    """The times a request asks of ``rig``. A rig without clips shows its default pose:
    one frame, or a turntable of ORBIT_SECONDS; ``--frames`` then has nothing to count.
    still: one frame of the default pose even with clips (``--mode bind``, ``weights``
    without ``--frames``), unless frames are named or the camera orbits. The output rate
    follows ``timeline.output_rate`` (gif: the output is a GIF)."""
    from .timeline import output_rate, output_times

    fixed = None if timing.fps in (None, "key") else float(timing.fps)
    if still and timing.frames is None and not orbit:
        return Times(None, np.zeros(1), fixed or DEFAULT_RATE)
    if not rig.animations:
        if timing.frames is not None:
            raise RequestError("--frames", "the rig has no animations; it shows its default "
                               "pose (leave --frames out)")
        rate = fixed or DEFAULT_RATE
        count = round(ORBIT_SECONDS * rate) if orbit else 1
        return Times(None, np.zeros(count), rate)
    clip = rig.clip(timing.animation)
    rate = output_rate(clip.fps, timing.fps, gif)
    try:
        times = output_times(clip, timing.frames, rate, timing.speed, timing.loop)
    except ValueError as error:
        raise RequestError("--frames", str(error)) from None
    return Times(clip, times, rate)


def is_gif(output) -> bool:
    return str(output).lower().endswith(".gif")


def posing_of(times: Times, timing: Timing, skinning, bind: bool = False,
              mesh: bool = True) -> Posing:
    return Posing(times.animation, timing.interpolation, timing.loop, skinning.method,
                  skinning.max_influences, bind, mesh)


# ---------------------------------------------------------------- writing frames


def check_output(output: str) -> None:
    """Refuse an unusable output (name, folder, ffmpeg) before anything is loaded or
    rendered. One .png's frame count is checked once the frames are known."""
    from .write import check_writable

    check_writable(output, 1 if str(output).lower().endswith(".png") else 2)


def write_frames(images, output: str, rate: float, count: int, context: Context, what: str = "",
                 annotations=(), encoding=None):
    """Stream ``count`` pictures into ``output`` with a progress bar; say where they went.
    annotations: ``annotations.AnnotationWriter``s; ``images`` then gives (picture,
    record) pairs (a list of records, one per writer, for several), and the annotations
    are written beside the pictures, whole or not at all like them. encoding: a video's
    ``requests.Encoding`` (None: the codec's default)."""
    from .write import open_writer

    crf = None if encoding is None else encoding.crf_of(output)
    writer = open_writer(output, rate, count, crf)  # bad output names fail before rendering
    progress = Progress(count, "frames", context.quiet or count < 2)
    size = None
    with contextlib.ExitStack() as stack:
        stack.enter_context(writer)
        for folder in annotations:
            stack.enter_context(folder)
        frames = stack.enter_context(contextlib.closing(iter(images)))
        for image in frames:
            if annotations:
                image, records = image
                for folder, record in zip(annotations, records if len(annotations) > 1 else [records]):
                    folder.write(record)
            writer.write(image)
            size = image.shape[1], image.shape[0]
            progress.advance()
    progress.close()
    target = getattr(writer, "first_file", None)
    where = output if target is None else f"{writer.folder}/ ({count} files, {target.name} ...)"
    width, height = size
    context.note(f"wrote {where}: {count} frame{'s' * (count != 1)}, {what or f'{width}x{height}'}"
                 + (f", {rate:.4g} fps" if count > 1 else ""))
    for folder in annotations:
        context.note(f"wrote {folder.folder}/: camera.json, keypoints.json and {count} "
                     f"frame annotation{'s' * (count != 1)}")


def check_annotations(spec) -> None:
    """Refuse an annotations folder that cannot be written, before any work."""
    from .files import check_writable

    if spec.folder is not None:
        check_writable([Path(spec.folder) / "camera.json"])


def annotation_writer(spec, poser, plan, output: str, rate: float, drawn, folder=None,
                      extra: dict | None = None):
    """The AnnotationWriter of a render (None when none is asked for); ``drawn``: the
    variation's values (``variation.Drawn``) or None; folder: instead of the spec's;
    extra: more of camera.json."""
    from .annotations import AnnotationWriter, Annotator, picture_names, picture_path

    if spec.folder is None:
        return None
    annotator = Annotator.for_plan(poser, plan, spec)
    folder = folder or spec.folder
    extra = {"pictures": picture_path(output, len(plan), folder), **(extra or {})}
    if drawn is not None:
        annotator.constants = drawn.arrays()
        extra["variation"] = drawn.describe()
    return AnnotationWriter(folder, annotator, rate, picture_names(output, len(plan)), extra)


# ---------------------------------------------------------------- render and weights


@dataclass
class Setup:
    """A render or weights request made ready to plan: the poser (rig, clip, deformer),
    the times and output rate, the style of its view."""

    poser: Poser
    times: Times
    style: object

    def plan(self, look, keep: bool = True):
        from .render import plan_render

        return plan_render(self.poser, self.times.times, look, self.style, keep=keep)


def render_setup(request: RenderRequest, rig, context: Context, look=None) -> Setup:
    """look: the request's look as the variation drew it (default: the request's)."""
    from .views import render_style

    look = look or request.look
    mode = request.mode
    if rig.mesh is None and mode == "skin":
        context.note("skincli: note: the rig has no mesh; drawing its skeleton (--mode skeleton)")
        mode = "skeleton"
    times = requested_times(rig, request.timing, look.orbit, still=mode == "bind",
                            gif=is_gif(request.output))
    posing = posing_of(times, request.timing, request.skinning, bind=mode == "bind",
                       mesh=mode != "skeleton")
    style = render_style(rig, mode, request.skeleton, request.skinning.max_influences,
                         look.size, look.background)
    poser = Poser(rig, posing, len(times.times))
    return Setup(poser, times, with_burnin(style, look, poser, times))


def weights_setup(request: WeightsRequest, rig, context: Context, look=None) -> Setup:
    """The bind pose as one picture unless ``--frames`` (or ``--orbit``) asks for more."""
    from .views import weights_style

    look = look or request.look
    still = request.timing.frames is None
    times = requested_times(rig, request.timing, look.orbit, still=still,
                            gif=is_gif(request.output))
    posing = posing_of(times, request.timing, request.skinning, bind=still)
    style = weights_style(rig, request.view, request.bone, request.skinning.max_influences,
                          look.size, look.background, request.skeleton, request.flat)
    poser = Poser(rig, posing, len(times.times))
    return Setup(poser, times, with_burnin(style, look, poser, times))


def with_burnin(style, look, poser: Poser, times: Times):
    """``style`` with the burn-in band ``look.hud``/``look.hud_text`` ask for (else as
    it is): the rig's name, the clip, the method where a mesh is skinned, the rate."""
    from dataclasses import replace

    from .render.burnin import Burnin

    if not look.hud and look.hud_text is None:
        return style
    posing = poser.posing
    clip = times.animation or ("bind pose" if posing.bind else "default pose")
    skinned = poser.deformer is not None
    burnin = Burnin(Path(str(poser.rig.source or "rig")).stem, clip, posing.method, times.rate,
                    METHOD_LABELS[posing.method][1] if skinned else None,
                    posing.max_influences if skinned else None, look.hud, look.hud_text)
    return replace(style, burnin=burnin)


SETUPS = {RenderRequest: render_setup, WeightsRequest: weights_setup}


def render(request: RenderRequest, context: Context = Context()) -> None:
    """``skincli render``: see RenderRequest."""
    from .parallel import frames_in_order, prepare_render_workers, render_jobs, workers_likely

    request.validate()
    check_output(request.output)
    check_annotations(request.annotations)
    if workers_likely(request.jobs, request.output):
        prepare_render_workers(request.look.backend)  # loads while the rig is read
    look, drawn = request.variation.applied(request.look)
    setup = render_setup(request, request_rig(request, context), context, look)
    count = len(setup.times.times)
    workers = render_jobs(request.jobs, setup.poser, count, look.size, setup.style)
    if workers > 1:
        prepare_render_workers(look.backend)
    plan = setup.plan(look, keep=workers == 1)
    annotations = annotation_writer(request.annotations, setup.poser, plan, request.output,
                                    setup.times.rate, drawn)
    annotator = None if annotations is None else annotations.annotator
    write_frames(frames_in_order(setup.poser, plan, workers, annotator), request.output,
                 setup.times.rate, count, context, annotations=[annotations] if annotations else [],
                 encoding=request.encoding)


def weights(request: WeightsRequest, context: Context = Context()) -> None:
    """``skincli weights``: see WeightsRequest."""
    from .render import render_annotated, render_frames

    request.validate()
    check_output(request.output)
    check_annotations(request.annotations)
    look, drawn = request.variation.applied(request.look)
    setup = weights_setup(request, request_rig(request, context), context, look)
    plan = setup.plan(look)
    annotations = annotation_writer(request.annotations, setup.poser, plan, request.output,
                                    setup.times.rate, drawn)
    frames = (render_frames(setup.poser, plan) if annotations is None
              else render_annotated(setup.poser, plan, annotations.annotator))
    write_frames(frames, request.output, setup.times.rate, len(plan), context,
                 annotations=[annotations] if annotations else [], encoding=request.encoding)


# ---------------------------------------------------------------- compare


def compare(request: CompareRequest, context: Context = Context()) -> None:
    """``skincli compare``: one camera for every method's frames, the panels drawn by
    one GL context into grids. Annotations go to one folder per method."""
    from .render import Look, framing_points, plan_render
    from .render.compose import grid_template, label_height, scale_strip
    from .render.plan import KEEP_BYTES
    from .views import distortion_style

    request.validate()
    check_output(request.output)
    check_annotations(request.annotations)
    rig = request_rig(request, context)
    if rig.mesh is None or rig.skin is None:
        raise SkincliError("has no skinned mesh to compare skinning methods on", rig.source,
                           code="NO_MESH")
    varied, drawn = request.variation.applied(request.look)
    times = requested_times(rig, request.timing, varied.orbit, gif=is_gif(request.output))
    size = varied.size
    band = label_height(size[1])
    look = Look(**{**varied.__dict__, "size": (size[0], size[1] - band)})
    style = (distortion_style(rig, look.size, look.background, request.skeleton, with_bar=False)
             if request.mode == "distortion" else _plain_style(request.skeleton))
    posers = [Poser(rig, posing_of(times, request.timing, _skinning(m, request.max_influences)),
                    len(times.times)) for m in request.methods]
    # Framing skins the whole clip once per method: say so on long clips.
    if len(times.times) >= 50:
        context.note(f"skincli: framing {len(times.times)} frames x {len(posers)} methods")
    fits = [framing_points(p, times.times, look, look.size[0] / look.size[1], keep=True,
                           budget=KEEP_BYTES // len(posers)) for p in posers]
    points = np.concatenate([points for points, _ in fits])
    plans = [plan_render(p, times.times, look, with_burnin(style, look, p, times), points=points)
             for p in posers]
    if all(kept is not None for _, kept in fits):
        for plan, (_, kept) in zip(plans, fits):
            plan.frames = kept
    strip = None
    if request.mode == "distortion":
        from .distortion import TITLE, scale_labels

        strip = scale_strip(size[1], look.background, TITLE, scale_labels())
    template = grid_template([METHOD_LABELS[m] for m in request.methods], size, look.background, strip)
    height, width = template.shape[:2]
    panels = f"{len(posers)} panels of {size[0]}x{size[1]} ({width}x{height})"
    annotations = [annotation_writer(
        request.annotations, poser, plan, request.output, times.rate, drawn,
        folder=Path(request.annotations.folder) / method,
        extra={"method": method, "panel": {"left": i * size[0], "top": band, "grid_width": width,
                                           "grid_height": height}})
        for i, (method, poser, plan) in enumerate(zip(request.methods, posers, plans))
    ] if request.annotations.folder is not None else []
    write_frames(_panel_grids(posers, plans, template, size, [a.annotator for a in annotations]),
                 request.output, times.rate, len(times.times), context, panels, annotations,
                 encoding=request.encoding)


def _panel_grids(posers, plans, template, size, annotators=()):
    """Grids of the methods' panels; with annotators (one per method), (grid, records)."""
    from .render import render_annotated, render_frames, renderer_for
    from .render.compose import grids

    with contextlib.ExitStack() as stack:
        renderer = stack.enter_context(renderer_for(posers[0], plans[0], faces=bool(annotators)))
        if not annotators:
            streams = [stack.enter_context(contextlib.closing(render_frames(p, plan, renderer)))
                       for p, plan in zip(posers, plans)]
            yield from grids(template, size, zip(*streams))
            return
        streams = [stack.enter_context(contextlib.closing(render_annotated(p, plan, a, renderer)))
                   for p, plan, a in zip(posers, plans, annotators)]
        for panels in zip(*streams):
            images, records = zip(*panels)
            yield next(grids(template, size, [images])), list(records)


def _plain_style(skeleton: bool):
    from .render import Style

    return Style(skeleton=skeleton)


def _skinning(method: str, max_influences):
    from .requests import Skinning

    return Skinning(method, max_influences)


# ---------------------------------------------------------------- export


def export(request: ExportRequest, context: Context = Context()) -> list[Path]:
    """``skincli export``: see ExportRequest. -> the files written."""
    from . import export as files
    from .files import check_writable, made_folders

    request.validate()
    kind = files.output_format(request.output)
    check_writable(files.output_paths(request.output, 1))  # before loading anything
    rig = request_rig(request, context)
    if kind == ".glb":
        if request.times is not None or request.timing.frames is not None:
            context.note("skincli: note: a .glb holds every clip whole; --times/--frames are ignored")
        paths = files.output_paths(request.output, 1)
        with made_folders([paths[0].parent]):
            files.write_glb_file(rig, paths[0])
        context.note(f"wrote {paths[0]}")
        return paths
    times = export_times(rig, request)
    posing = posing_of(times, request.timing, request.skinning, mesh=rig.mesh is not None)
    paths = files.output_paths(request.output, len(times.times))
    check_writable(paths)
    _write_export(rig, posing, times, kind, paths, request, context)
    shown = str(paths[0]) if len(paths) == 1 else f"{len(paths)} files, {paths[0]} .. {paths[-1]}"
    context.note(f"wrote {shown}")
    return paths


def export_times(rig, request: ExportRequest) -> Times:
    """Explicit ``--times`` (seconds on the clip's axis), or the timing's frames."""
    if request.times is None:
        return requested_times(rig, request.timing)
    if not rig.animations:
        raise RequestError("--times", "the rig has no animations; it shows its default pose "
                           "(leave --times out)")
    clip = rig.clip(request.timing.animation)  # an unknown clip is reported before writing
    return Times(clip, np.array(request.times, dtype=np.float64), clip.fps)


# Fewer frames than this finish too fast for a progress line to be worth printing.
PROGRESS_FROM_FRAMES = 20


def _write_export(rig, posing, times: Times, kind: str, paths, request, context) -> None:
    from . import export as files
    from .files import made_folders
    from .parallel import export_in_order, export_jobs

    count = len(times.times)
    progress = Progress(count, "frames", context.quiet or count < PROGRESS_FROM_FRAMES)
    workers = export_jobs(request.jobs, files.vertex_count(rig), kind, count)
    poser = Poser(rig, posing, count)
    try:
        with made_folders({p.parent for p in paths}):
            if kind == ".npz":
                chunks = (poser.chunks(times.times, normals=False) if workers == 1
                          else export_in_order(rig, posing, times.times, workers))
                files.write_npz(paths[0], rig, times.times, chunks,
                                times.animation or "default pose", request.skinning.method,
                                progress.advance)
            else:
                contents = (files.frame_file_bytes(poser, times.times, paths) if workers == 1
                            else export_in_order(rig, posing, times.times, workers, paths))
                files.write_frame_files(paths, contents, progress.advance)
    finally:
        progress.close()  # ends a redrawn line, so an error message starts a line of its own


# ---------------------------------------------------------------- retarget


def retarget(request: RetargetRequest, context: Context = Context()) -> Path:
    """``skincli retarget``: see RetargetRequest. -> the file written."""
    from .export import write_glb_file
    from .files import check_writable, made_folders
    from .formats.bvh_writer import write_bvh
    from .formats.native import write_animations

    request.validate()
    path = Path(request.output)
    check_writable([path])
    rig = with_motion(load_rig(request.rig, context), request.motion, context,
                      every_clip=request.motion.clip is None)
    kind = path.suffix.lower()
    clips = rig.animations if kind == ".glb" else [evenly_keyed(c, context) for c in rig.animations]
    with made_folders([path.parent]):
        if kind == ".glb":
            write_glb_file(rig, path)
        elif kind == ".anim":
            write_animations(path, rig.skeleton, clips)
        else:
            if len(clips) > 1:
                context.note(f"skincli: note: a BVH file holds one clip: writing {clips[0].name!r} "
                             "(name another with --motion-clip)")
            write_bvh(path, rig.skeleton, clips[0])
    context.note(f"wrote {path}: {rig.name} with {', '.join(c.name for c in clips)}")
    return path


def evenly_keyed(clip, context: Context):
    """The clip keyed every 1/fps seconds from its start, as .anim and BVH files are:
    itself, or resampled at its fps where its keys are not evenly spaced (FBX curves)."""
    from .formats.bvh_writer import uniform_clip
    from .model import Clip
    from .sample import sample_clip

    if uniform_clip(clip):
        return clip
    count = int(round(clip.duration * clip.fps)) + 1
    times = clip.start + np.arange(count) / clip.fps
    translations, rotations, scales = sample_clip(clip, times)
    context.note(f"skincli: note: clip {clip.name!r} is not keyed evenly; resampled at "
                 f"{clip.fps:g} fps ({count} keys)")
    return Clip(clip.name, times, translations, rotations, scales, clip.fps)
