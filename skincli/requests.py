"""Requests: what a command was asked to do, as plain frozen data.

Each command parses its options into one of these (``RenderRequest``, ``WeightsRequest``,
``CompareRequest``, ``ExportRequest``); the pipeline (``skincli.run``) and ``skincli batch``
consume requests and never see click (ozz-animation's jobs: a plain struct, validated,
then run). A batch row is parsed into the same request by the same command's parser,
so a job means exactly what the command means.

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

MODES = ("skin", "bind", "skeleton", "weights", "distortion")
SKINNING = ("lbs", "dqs", "cor")
INTERPOLATIONS = ("linear", "step")
WEIGHT_VIEWS = ("bone", "dominant", "influences")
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


@dataclass(frozen=True)
class Skinning:
    """The skinning method and the influence limit (None: every influence)."""

    method: str = "lbs"
    max_influences: int | None = None

    def validate(self) -> None:
        _choice("--skinning", self.method, SKINNING)
        if self.max_influences is not None and self.max_influences < 1:
            raise RequestError("--max-influences", "must be at least 1")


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
    motion: MotionSource | None = None

    def validate(self) -> "RenderRequest":
        _choice("--mode", self.mode, MODES)
        _motion(self)
        _validate_parts(self)
        _jobs(self.jobs)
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
    motion: MotionSource | None = None

    def validate(self) -> "WeightsRequest":
        _motion(self)
        _choice("view", self.view, WEIGHT_VIEWS)
        if (self.view == "bone") != (self.bone is not None):
            raise RequestError("--bone", "give a bone exactly for the one-bone view")
        _validate_parts(self)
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
            "export": ExportRequest}


def _validate_parts(request) -> None:
    request.timing.validate()
    request.skinning.validate()
    validate_look(request.look)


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


__all__ = ["RigSource", "MotionSource", "Timing", "Look", "Skinning", "validate_look", "RenderRequest",
           "WeightsRequest", "CompareRequest", "ExportRequest", "RetargetRequest", "RequestError", "REQUESTS",
           "replace", "parse_size", "parse_color", "parse_antialias", "parse_fps", "parse_jobs"]
