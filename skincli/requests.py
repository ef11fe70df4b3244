"""Requests: what a command was asked to do, as plain frozen data.

Each command parses its options into one of these (``RenderRequest``, ``WeightsRequest``,
``CompareRequest``, ``ExportRequest``); the pipeline (``skincli.run``) and ``skincli batch``
consume requests and never see click (ozz-animation's jobs: a plain struct, validated,
then run). A batch row is parsed into the same request by the same command's parser,
so a job means exactly what the command means. ``SheetRequest`` and ``PlotRequest``
are those of ``skincli sheet`` and ``skincli plot``.

``Look`` (the pictures' size, camera, background, floor, backend, antialiasing) is
``render.look.Look``. The values are already parsed (a size is a (W, H) pair, a colour
an RGB triple of floats); ``validate()`` checks what parsing cannot (ranges, combinations) and raises
``RequestError`` naming the field as the command line spells it. The parsers of the
textual forms (``parse_size``, ``parse_color``, ``parse_antialias``, ``parse_jobs``) live
here too, so the command line and job lists share one spelling of every option.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path

from .errors import SkincliError
from .render.look import ANTIALIAS, BACKENDS, FLOORS, VIEWS, Look
from .variation import Jitter, check_jitter, parse_jitter

MODES = ("skin", "bind", "skeleton", "weights", "distortion")
SKINNING = ("lbs", "dqs", "cor")
INTERPOLATIONS = ("linear", "step")
WEIGHT_VIEWS = ("bone", "dominant", "influences")
# Images ``--annotations-include`` adds to each frame's annotations.
ANNOTATION_EXTRAS = ("normals",)
QUALITIES = ("high", "medium", "low")
SHEET_MODES = ("skin", "skeleton", "weights", "distortion")
PLOT_COMPONENTS = ("euler", "quaternion")
PLOT_SUFFIXES = (".png", ".svg")
# Cells of a contact sheet, and pixels along each of its sides, at most.
SHEET_LIMITS = (400, 16384)
# Job lists give flags as yes/no: for --antialias those mean fxaa/off.
ANTIALIAS_WORDS = {"true": "fxaa", "yes": "fxaa", "on": "fxaa", "1": "fxaa",
                   "false": "off", "no": "off", "none": "off", "0": "off"}
SIZE_LIMITS = (16, 8192)


class RequestError(SkincliError):
    """A value no request may hold: a usage error (exit status 2 on the command line),
    naming the option (``option``, e.g. "--speed")."""

    def __init__(self, option: str, message: str):
        super().__init__(f"{option}: {message}", code="USAGE")
        self.option = option
        self.detail = message


# ---------------------------------------------------------------- the parts


@dataclass(frozen=True)
class RigSource:
    """Where the rig comes from: ``path`` (a rig folder, a .glb/.gltf/.bvh/.fbx file, a
    bundled rig's name, or None for the bundled cat) and native parts named one by one."""

    path: str | None = None
    mesh: str | None = None
    skeleton: str | None = None
    animations: tuple[str, ...] = ()
    weights: str | None = None

    def load(self):
        from .load import load

        return load(self.path, mesh=self.mesh, skeleton=self.skeleton,
                    animations=list(self.animations), weights=self.weights)

    def paths(self) -> list[Path]:
        """The files and folders named, for hashing a job's inputs (the bundled cat's
        folder when nothing is)."""
        from .load import rig_path

        named = [p for p in (self.path, self.mesh, self.skeleton, self.weights) if p]
        named += list(self.animations)
        return [rig_path(p) for p in named] or [rig_path(None)]


@dataclass(frozen=True)
class MotionSource:
    """Motion from another file, retargeted onto the request's rig (``skincli.retarget``):
    ``path`` (a BVH, glTF, FBX or native rig, or a bundled rig's name), ``clip`` (its
    clip's name or index; None: the first), ``map`` ("auto" or a map file) and
    ``plant_feet`` (hold the feet where the source's rest). The request's timing then
    refers to that clip."""

    path: str
    clip: str | None = None
    map: str = "auto"
    plant_feet: bool = False

    def paths(self) -> list[Path]:
        """The motion's file and a map file, for hashing a job's inputs."""
        from .load import rig_path

        return [rig_path(self.path)] + ([Path(self.map)] if self.map != "auto" else [])

    def validate(self, timing: "Timing") -> None:
        if timing.animation not in ("0", "", None):
            raise RequestError("--animation", "with --motion the clip is the motion's: name it "
                               "with --motion-clip")


@dataclass(frozen=True)
class Timing:
    """Which clip and which of its times: ``animation`` (name or index), ``frames`` (a
    spec in the clip's key frames, ``timeline.parse_frames``; None: the whole clip),
    ``fps`` (output rate: a number, "key" for the clip's key rate, None for
    ``timeline.output_rate``'s choice), ``speed``, ``interpolation`` (None: each
    channel's own), ``loop``."""

    animation: str = "0"
    frames: str | None = None
    fps: float | str | None = None
    speed: float = 1.0
    interpolation: str | None = None
    loop: bool = False

    def validate(self) -> None:
        if self.fps is not None and self.fps != "key" and not (
                isinstance(self.fps, (int, float)) and self.fps > 0):
            raise RequestError("--fps", "must be a positive number or key")
        if not self.speed > 0:
            raise RequestError("--speed", "must be positive")
        if self.interpolation not in (None, *INTERPOLATIONS):
            raise RequestError("--interp", f"choose from {', '.join(INTERPOLATIONS)}")
        if self.frames is not None:
            from .timeline import parse_frames

            try:
                parse_frames(self.frames)
            except ValueError as error:
                raise RequestError("--frames", str(error)) from None


def validate_look(look: Look) -> None:
    """A Look's values checked (``render.look.Look`` holds them)."""
    low, high = SIZE_LIMITS
    if not all(low <= n <= high for n in look.size):
        raise RequestError("--size", f"each side must be {low}..{high} pixels")
    _choice("--camera", look.camera, VIEWS)
    _choice("--floor", look.floor, FLOORS)
    _choice("--backend", look.backend, BACKENDS)
    _choice("--antialias", look.antialias, ANTIALIAS)
    if look.distance is not None and not look.distance > 0:
        raise RequestError("--distance", "must be positive")
    if look.hud_text is not None:
        try:
            parse_hud_text(look.hud_text)
        except ValueError as error:
            raise RequestError("--hud-text", str(error)) from None


@dataclass(frozen=True)
class Skinning:
    """The skinning method and the influence limit (None: every influence)."""

    method: str = "lbs"
    max_influences: int | None = None

    def validate(self) -> None:
        _choice("--skinning", self.method, SKINNING)
        if self.max_influences is not None and self.max_influences < 1:
            raise RequestError("--max-influences", "must be at least 1")


@dataclass(frozen=True)
class Annotations:
    """``--annotations DIR``: with every picture, what it shows (``skincli.annotations``);
    folder None: none. include: extra images (``ANNOTATION_EXTRAS``); parts: a
    two-column file naming each joint's body part."""

    folder: str | None = None
    include: tuple[str, ...] = ()
    parts: str | None = None

    def validate(self) -> None:
        for extra in self.include:
            _choice("--annotations-include", extra, ANNOTATION_EXTRAS)
        if self.folder is None and (self.include or self.parts):
            option = "--parts" if self.parts else "--annotations-include"
            raise RequestError(option, "needs --annotations DIR")


@dataclass(frozen=True)
class Variation:
    """``--seed N``: camera, background and light drawn within ``jitter``'s ranges
    (``skincli.variation``); seed None: none."""

    seed: int | None = None
    jitter: Jitter = field(default_factory=Jitter)

    def validate(self) -> None:
        if self.seed is not None and not (isinstance(self.seed, int) and self.seed >= 0):
            raise RequestError("--seed", "must be a whole number, 0 or more")
        try:
            check_jitter(self.jitter)
        except ValueError as error:
            raise RequestError("--jitter", str(error)) from None

    def applied(self, look: Look):
        """(the look to render, the values drawn or None)."""
        if self.seed is None:
            return look, None
        return self.jitter.applied(look, self.seed)


@dataclass(frozen=True)
class Encoding:
    """How hard a video is compressed: ``crf`` (the codec's constant rate factor) or a
    named ``quality`` (``write.QUALITY_CRF`` per codec); neither: the writer's default."""

    crf: int | None = None
    quality: str | None = None

    def validate(self, output: str) -> None:
        from .write import CRF_RANGES, video_codec

        if self.crf is not None and self.quality is not None:
            raise RequestError("--crf", "give --crf or --quality, not both")
        if self.crf is None and self.quality is None:
            return
        option = "--crf" if self.crf is not None else "--quality"
        codec = video_codec(output)
        if codec is None:
            raise RequestError(option, "only .mp4 and .webm outputs are compressed so")
        if self.quality is not None:
            _choice("--quality", self.quality, QUALITIES)
            return
        low, high = CRF_RANGES[codec]
        if not (isinstance(self.crf, int) and low <= self.crf <= high):
            raise RequestError("--crf", f"must be {low}..{high} for {codec}")

    def crf_of(self, output: str) -> int | None:
        """The CRF to encode ``output`` at, or None for the writer's default."""
        from .write import QUALITY_CRF, video_codec

        if self.crf is not None or self.quality is None:
            return self.crf
        return QUALITY_CRF[video_codec(output)][self.quality]


# ---------------------------------------------------------------- the requests


@dataclass(frozen=True)
class RenderRequest:
    """``skincli render``: a clip drawn into ``output`` (.mp4, .gif, a PNG pattern or
    folder, one .png). mode: skin, bind, skeleton, weights (dominant joint colours) or
    distortion; skeleton: bones drawn over the mesh; jobs: worker processes or "auto"."""

    rig: RigSource = field(default_factory=RigSource)
    timing: Timing = field(default_factory=Timing)
    mode: str = "skin"
    skeleton: bool = False
    skinning: Skinning = field(default_factory=Skinning)
    look: Look = field(default_factory=Look)
    output: str = "cat.mp4"
    jobs: int | str = "auto"
    annotations: Annotations = field(default_factory=Annotations)
    variation: Variation = field(default_factory=Variation)
    encoding: Encoding = field(default_factory=Encoding)
    motion: MotionSource | None = None

    def validate(self) -> "RenderRequest":
        _choice("--mode", self.mode, MODES)
        _motion(self)
        _validate_parts(self)
        _jobs(self.jobs)
        self.annotations.validate()
        self.variation.validate()
        self.encoding.validate(self.output)
        return self


@dataclass(frozen=True)
class WeightsRequest:
    """``skincli weights``: skin weights as colours; view "bone" (one joint's weight,
    ``bone``), "dominant" (each vertex's strongest joint) or "influences" (how many);
    skeleton None: drawn with the dominant view only; flat: no facing shade."""

    rig: RigSource = field(default_factory=RigSource)
    view: str = "bone"
    bone: str | None = None
    skeleton: bool | None = None
    flat: bool = False
    timing: Timing = field(default_factory=Timing)
    skinning: Skinning = field(default_factory=Skinning)
    look: Look = field(default_factory=Look)
    output: str = "cat-weights.png"
    annotations: Annotations = field(default_factory=Annotations)
    variation: Variation = field(default_factory=Variation)
    encoding: Encoding = field(default_factory=Encoding)
    motion: MotionSource | None = None

    def validate(self) -> "WeightsRequest":
        _motion(self)
        _choice("view", self.view, WEIGHT_VIEWS)
        if (self.view == "bone") != (self.bone is not None):
            raise RequestError("--bone", "give a bone exactly for the one-bone view")
        _validate_parts(self)
        self.annotations.validate()
        self.variation.validate()
        self.encoding.validate(self.output)
        return self

    @property
    def animated(self) -> bool:
        return self.timing.frames is not None or self.look.orbit


@dataclass(frozen=True)
class CompareRequest:
    """``skincli compare``: one clip skinned by each of ``methods``, side by side, one
    panel of ``look.size`` each; mode skin or distortion."""

    rig: RigSource = field(default_factory=RigSource)
    methods: tuple[str, ...] = SKINNING
    timing: Timing = field(default_factory=Timing)
    mode: str = "skin"
    skeleton: bool = False
    max_influences: int | None = None
    look: Look = field(default_factory=Look)
    output: str = "cat-compare.mp4"
    annotations: Annotations = field(default_factory=Annotations)
    variation: Variation = field(default_factory=Variation)
    encoding: Encoding = field(default_factory=Encoding)
    motion: MotionSource | None = None

    def validate(self) -> "CompareRequest":
        _motion(self)
        if not self.methods or len(set(self.methods)) != len(self.methods):
            raise RequestError("--methods", "give each method once")
        for method in self.methods:
            _choice("--methods", method, SKINNING)
        _choice("--mode", self.mode, ("skin", "distortion"))
        Skinning(self.methods[0], self.max_influences).validate()
        self.timing.validate()
        validate_look(self.look)
        self.annotations.validate()
        self.variation.validate()
        self.encoding.validate(self.output)
        return self


@dataclass(frozen=True)
class SheetRequest:
    """``skincli sheet``: frames of one clip on one picture, in a grid of cells of
    ``look.size`` (a caption band naming the key frame, then the picture), all under one
    camera. grid: (columns, rows), either None to choose (``sheet.grid_of``); methods:
    one row per skinning method, the same frames in the columns; () for one row after
    another of ``skinning.method``."""

    rig: RigSource = field(default_factory=RigSource)
    timing: Timing = field(default_factory=Timing)
    grid: tuple[int | None, int | None] = (None, None)
    methods: tuple[str, ...] = ()
    mode: str = "skin"
    skeleton: bool = False
    skinning: Skinning = field(default_factory=Skinning)
    look: Look = field(default_factory=Look)
    output: str = "cat-sheet.png"
    motion: MotionSource | None = None

    def validate(self) -> "SheetRequest":
        _motion(self)
        _choice("--mode", self.mode, SHEET_MODES)
        if self.methods:
            _methods(self.methods)
        columns, rows = self.grid
        if any(n is not None and n < 1 for n in self.grid):
            raise RequestError("--grid", "needs at least one column and one row")
        if self.methods and rows not in (None, len(self.methods)):
            raise RequestError("--grid", f"with --methods the rows are the {len(self.methods)} "
                               "methods: give COLUMNS alone")
        cells, side = SHEET_LIMITS
        if columns and rows and columns * rows > cells:
            raise RequestError("--grid", f"at most {cells} cells")
        if columns and columns * self.look.size[0] > side:
            raise RequestError("--grid", f"the sheet would be wider than {side} pixels")
        if not str(self.output).lower().endswith(".png"):
            raise RequestError("--output", "a contact sheet is one .png")
        _validate_parts(self)
        return self


@dataclass(frozen=True)
class PlotRequest:
    """``skincli plot``: per joint of ``joints``, its rotation away from the rest pose
    over the clip (and ``components``: "euler" angles, "quaternion" components), its
    translation's components when animated; keys marked, the curve between them
    sampled under each of ``interpolations`` (None: each channel's own). frames: a key
    frame range START:STOP to show (None: the whole clip); size (W, H) pixels (None: by
    the number of joints); output .png or .svg."""

    rig: RigSource = field(default_factory=RigSource)
    joints: tuple[str, ...] = ()
    animation: str = "0"
    interpolations: tuple[str | None, ...] = (None,)
    components: tuple[str, ...] = ()
    frames: str | None = None
    size: tuple[int, int] | None = None
    output: str = "curves.png"

    def validate(self) -> "PlotRequest":
        if not self.joints:
            raise RequestError("--joints", "name at least one joint")
        if not self.interpolations or len(set(self.interpolations)) != len(self.interpolations):
            raise RequestError("--interp", "give each interpolation once")
        for interpolation in self.interpolations:
            if interpolation is not None:
                _choice("--interp", interpolation, INTERPOLATIONS)
        for component in self.components:
            _choice("--components", component, PLOT_COMPONENTS)
        if self.frames is not None:
            try:
                parse_frame_range(self.frames)
            except ValueError as error:
                raise RequestError("--frames", str(error)) from None
        if self.size is not None:
            validate_look(Look(size=self.size))
        if not str(self.output).lower().endswith(PLOT_SUFFIXES):
            raise RequestError("--output", f"a plot is a {' or '.join(PLOT_SUFFIXES)} file")
        return self


@dataclass(frozen=True)
class ExportRequest:
    """``skincli export``: deformed vertices (or joints) at chosen times into ``output``
    (.npz, per-frame .obj/.ply patterns, or .glb for the whole rig); ``times`` (seconds)
    replaces ``timing.frames`` when given."""

    rig: RigSource = field(default_factory=RigSource)
    timing: Timing = field(default_factory=Timing)
    times: tuple[float, ...] | None = None
    skinning: Skinning = field(default_factory=Skinning)
    output: str = "cat.npz"
    jobs: int | str = "auto"
    motion: MotionSource | None = None

    def validate(self) -> "ExportRequest":
        _motion(self)
        if self.times is not None and self.timing.frames is not None:
            raise RequestError("--times", "give --times or --frames, not both")
        if self.times is not None and not self.times:
            raise RequestError("--times", "give at least one time")
        self.timing.validate()
        self.skinning.validate()
        _jobs(self.jobs)
        return self


RETARGET_FORMATS = (".glb", ".anim", ".bvh")


@dataclass(frozen=True)
class RetargetRequest:
    """``skincli retarget``: the rig playing ``motion``'s clips (its one clip where
    ``motion.clip`` names it), written to ``output``: .glb (the whole rig with the new
    clips), .anim (the clips as native text) or .bvh (the skeleton and one clip)."""

    rig: RigSource
    motion: MotionSource
    output: str

    def validate(self) -> "RetargetRequest":
        if Path(self.output).suffix.lower() not in RETARGET_FORMATS:
            raise RequestError("--output", f"{self.output!r}: give a {', '.join(RETARGET_FORMATS)} file")
        return self


REQUESTS = {"render": RenderRequest, "weights": WeightsRequest, "compare": CompareRequest,
            "export": ExportRequest, "sheet": SheetRequest, "plot": PlotRequest}


def _validate_parts(request) -> None:
    request.timing.validate()
    request.skinning.validate()
    validate_look(request.look)


def _methods(methods) -> None:
    if not methods or len(set(methods)) != len(methods):
        raise RequestError("--methods", "give each method once")
    for method in methods:
        _choice("--methods", method, SKINNING)


def _motion(request) -> None:
    if request.motion is not None:
        request.motion.validate(request.timing)


def _choice(option: str, value, choices) -> None:
    if value not in choices:
        raise RequestError(option, f"{value!r} is not one of {', '.join(choices)}")


def _jobs(jobs) -> None:
    if jobs != "auto" and not (isinstance(jobs, int) and jobs >= 1):
        raise RequestError("--jobs", "expected a number of processes (at least 1) or auto")


# ---------------------------------------------------------------- textual forms


def parse_size(text: str) -> tuple[int, int]:
    """'640x480' -> (640, 480)."""
    try:
        width, height = (int(part) for part in str(text).lower().split("x"))
    except ValueError:
        raise ValueError(f"{text!r}: expected WIDTHxHEIGHT such as 640x480") from None
    low, high = SIZE_LIMITS
    if not (low <= width <= high and low <= height <= high):
        raise ValueError(f"{text!r}: each side must be {low}..{high} pixels")
    return width, height


def parse_color(text: str) -> tuple[float, float, float]:
    """A colour name or #rrggbb -> sRGB floats in [0, 1]."""
    from PIL import ImageColor

    try:
        return tuple(c / 255.0 for c in ImageColor.getrgb(str(text))[:3])
    except ValueError:
        raise ValueError(f"{text!r}: expected a colour name or #rrggbb") from None


def parse_antialias(text: str) -> str:
    value = ANTIALIAS_WORDS.get(str(text).strip().lower(), str(text).strip().lower())
    if value not in ANTIALIAS:
        raise ValueError(f"expected one of {', '.join(ANTIALIAS)}")
    return value


def parse_fps(text) -> float | str:
    """A positive number of frames per second, or 'key' (the clip's key rate)."""
    if str(text).strip().lower() == "key":
        return "key"
    try:
        rate = float(text)
    except ValueError:
        raise ValueError(f"{text!r}: expected frames per second or key") from None
    if not rate > 0:
        raise ValueError(f"{text!r}: must be positive")
    return rate


def parse_include(text) -> tuple[str, ...]:
    """'normals' or a comma-separated list of ``ANNOTATION_EXTRAS``."""
    names = tuple(dict.fromkeys(n.strip().lower() for n in str(text).split(",") if n.strip()))
    for name in names:
        if name not in ANNOTATION_EXTRAS:
            raise ValueError(f"{name!r}: expected one of {', '.join(ANNOTATION_EXTRAS)}")
    return names


def parse_jobs(text) -> int | str:
    """'auto' or a positive whole number of processes."""
    if text is None or str(text).strip().lower() == "auto":
        return "auto"
    try:
        count = int(text)
    except ValueError:
        raise ValueError(f"{text!r}: expected a number of processes or auto") from None
    if count < 1:
        raise ValueError(f"{text!r}: needs at least 1 process")
    return count


def parse_hud_text(text: str) -> str:
    """A --hud-text label, checked: only the fields ``render.burnin.FIELDS``."""
    from .render.burnin import check_label

    check_label(str(text))
    return str(text)


def parse_grid(text) -> tuple[int | None, int | None]:
    """'4x2' -> (4, 2) columns and rows; '4' -> (4, None)."""
    parts = str(text).lower().split("x")
    try:
        numbers = [int(part) for part in parts]
    except ValueError:
        numbers = []
    if len(numbers) not in (1, 2) or min(numbers) < 1:
        raise ValueError(f"{text!r}: expected COLUMNSxROWS such as 4x2, or COLUMNS")
    return numbers[0], numbers[1] if len(numbers) == 2 else None


def parse_frame_range(text) -> tuple[float, float]:
    """'12:36' -> (12.0, 36.0): key frames from START to STOP."""
    from .timeline import parse_frames

    explicit, span = parse_frames(str(text))
    if span is None:
        raise ValueError(f"{text!r}: expected a range START:STOP of key frames")
    return span


def parse_list(text, choices, name: str) -> tuple[str, ...]:
    """'a,b' -> ('a', 'b'), each one of ``choices``, none twice."""
    items = tuple(part.strip().lower() for part in str(text).split(",") if part.strip())
    unknown = [item for item in items if item not in choices]
    if not items or unknown:
        raise ValueError(f"{text!r}: expected a comma-separated list of {', '.join(choices)}")
    if len(set(items)) != len(items):
        raise ValueError(f"{text!r}: a {name} is listed twice")
    return items


__all__ = ["RigSource", "MotionSource", "Timing", "Look", "Skinning", "Annotations", "Variation", "Jitter",
           "validate_look", "RenderRequest", "WeightsRequest",
           "CompareRequest", "ExportRequest", "RetargetRequest", "SheetRequest", "PlotRequest", "Encoding",
           "RequestError", "REQUESTS", "replace", "parse_size", "parse_color", "parse_antialias",
           "parse_fps", "parse_jobs", "parse_hud_text", "parse_grid", "parse_frame_range",
           "parse_list", "parse_include", "parse_jitter"]
