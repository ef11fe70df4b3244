"""What runs on a worker: plan, part, assemble and export tasks, and the caches a worker
keeps between them.

Contract:

- Every task is ``run_task(function, spec, *args)``: one at a time in a process (a Dask
  worker may run several threads; GL and the caches are not for sharing), after
  ``check_worker`` has compared this worker's skincli version and render backend with
  the client's (``TaskSpec.version``, ``TaskSpec.backend``): a mismatch is a SkincliError
  with code BATCH_WORKER naming this host.
- ``plan_task``: a render or weights job's rig loaded and camera fitted to the whole clip,
  once (with ``--seed``, the look drawn as one run draws it); a job of at most one part's
  frames, or with ``--annotations``, is rendered and written right there.
- ``part_task``: frames start:stop into the job's parts folder (``part_path``), written
  whole by ``write_part``; a part that exists is not rendered again, and a part whose
  folder is gone (its job was assembled or failed meanwhile) writes nothing.
- ``assemble_task``: the parts streamed in order through ``encode``, the same writers
  ``skincli render`` uses; then the parts go. ``encode`` also writes the job's poster
  (its middle frame, small) for the gallery.
- ``export_task``: an export job whole. Every task that writes outputs returns
  ``{output relative to OUTDIR: [sha256, size, mtime_ns]}``.
"""

from __future__ import annotations

import atexit
import os
import shutil
import socket
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

from ..errors import SkincliError

POSTER_SIZE = (240, 180)


@dataclass(frozen=True)
class TaskSpec:
    """What a worker needs of a job: its keys, its request (``skincli.requests``), where
    its parts and poster go, and what the client runs (version, render backend)."""

    key: str
    rig_key: str
    command: str
    request: object
    strict: bool
    parts: str  # folder of the job's raw frame parts
    outdir: str
    poster: str | None  # where its poster goes (render and weights jobs)
    version: str
    backend: str | None  # the backend the client resolved for it (None: no pictures)


@dataclass
class PlanResult:
    """A planned render: frame count, frame rate, the plan, the output path, the rig's
    warnings and the frames posed at once (parts are whole multiples of it); a job
    rendered whole by its plan task has ``outputs``."""

    count: int
    fps: float
    plan: object
    output: str
    warnings: list
    chunk: int
    outputs: dict | None = None


class _Cache:
    """A few recently used things by key; the oldest goes (``close``d) when full."""

    def __init__(self, size: int, close=None):
        self.size, self.close, self.items = size, close, OrderedDict()

    def get(self, key):
        if key in self.items:
            self.items.move_to_end(key)
            return self.items[key]
        return None

    def put(self, key, value):
        self.items[key] = value
        self.items.move_to_end(key)
        while len(self.items) > self.size:
            _, old = self.items.popitem(last=False)
            if self.close is not None:
                self.close(old)
        return value


_RIGS = _Cache(4)
_RENDERERS = _Cache(2, close=lambda renderer: renderer.close())
_TASK_LOCK = threading.Lock()


@atexit.register
def _close_renderers() -> None:
    """GL contexts go before the interpreter tears its modules down (PyOpenGL cannot
    free them then, and says so)."""
    while _RENDERERS.items:
        _RENDERERS.items.popitem()[1].close()


def host() -> str:
    return socket.gethostname()


def run_task(function, spec: TaskSpec, *args):
    """A task on a worker: one at a time in this process, on a worker like the client."""
    with _TASK_LOCK:
        check_worker(spec)
        return function(spec, *args)


def check_worker(spec: TaskSpec) -> None:
    from .. import __version__

    if spec.version != __version__:
        raise SkincliError(f"the worker on {host()} runs skincli {__version__}, this batch "
                           f"{spec.version}: install one version everywhere", code="BATCH_WORKER")
    if spec.backend is not None:
        from ..render.backend import choose_backend

        mine = choose_backend(spec.request.look.backend)
        if mine != spec.backend:
            raise SkincliError(f"the worker on {host()} renders with {mine}, this batch with "
                               f"{spec.backend}: set PYOPENGL_PLATFORM alike, or give every job "
                               "a backend (-D backend=...)", code="BATCH_WORKER")


def _context(spec: TaskSpec):
    from ..run import Context

    return Context(quiet=True, strict=spec.strict)


def _rig(spec: TaskSpec):
    """The job's rig (with its --motion retargeted onto it), loaded once per worker (and
    kept for its other parts)."""
    from ..run import request_rig

    rig = _RIGS.get(spec.rig_key)
    if rig is None:
        rig = _RIGS.put(spec.rig_key, request_rig(spec.request, _context(spec)))
    return rig


def plan_task(spec: TaskSpec, part_frames: int) -> PlanResult:
    """Plan a render or weights job; render it right away when it fits one part
    (``part_frames``, rounded up to the skinning chunk as the scheduler's parts are)."""
    from ..parallel import frame_parts
    from ..render import render_frames
    from ..run import SETUPS, check_output

    request = spec.request.validate()
    check_output(request.output)
    rig = _rig(spec)
    look, drawn = request.variation.applied(request.look)  # --seed: the same draw as one run
    setup = SETUPS[type(request)](request, rig, _context(spec), look)
    count = len(setup.times.times)
    annotated = request.annotations.folder is not None
    whole = annotated or len(frame_parts(count, setup.poser.chunk, frames=part_frames)) <= 1
    plan = setup.plan(look, keep=whole)
    warnings = [f"{f.line()} [{f.code}]" for f in rig.findings if f.severity == "warning"]
    result = PlanResult(count, float(setup.times.rate), plan, request.output, warnings,
                        setup.poser.chunk)
    if annotated:
        result.outputs = encode_annotated(setup, plan, drawn, spec, result.fps, count)
    elif whole:
        result.outputs = encode(render_frames(setup.poser, plan), spec, result.fps, count)
    result.plan = None if whole else plan
    return result


def encode_annotated(setup, plan, drawn, spec: TaskSpec, fps: float, count: int) -> dict:
    """A job with ``--annotations`` rendered whole here (its records stay in one process)
    and written as ``skincli render`` writes it: the pictures and, beside them, the
    annotations folder; -> the outputs' checksums, the annotations' included."""
    from ..render import render_annotated
    from ..run import annotation_writer, check_annotations

    request = spec.request
    check_annotations(request.annotations)
    writer = annotation_writer(request.annotations, setup.poser, plan, request.output, fps, drawn)

    def pictures():
        for image, record in render_annotated(setup.poser, plan, writer.annotator):
            writer.write(record)
            yield image

    with writer:
        outputs = encode(pictures(), spec, fps, count)
    files = sorted(p for p in writer.folder.rglob("*") if p.is_file())
    return {**outputs, **checksums(files, Path(spec.outdir))}


def part_path(parts: str, part: tuple[int, int]) -> Path:
    return Path(parts) / f"{part[0]:06d}-{part[1]:06d}.npy"


def part_task(spec: TaskSpec, plan, part: tuple[int, int]) -> int:
    """Render frames part[0]:part[1] of the plan into the job's parts folder; -> frames
    rendered."""
    import numpy as np

    from ..frames import Poser
    from ..render import render_frames, renderer_for

    target = part_path(spec.parts, part)
    if not target.parent.is_dir() or target.is_file():
        return 0  # a late duplicate, or rendered by another attempt: the same bytes
    poser = Poser(_rig(spec), plan.posing, len(plan))
    renderer = _RENDERERS.get(spec.key)
    if renderer is None:
        renderer = _RENDERERS.put(spec.key, renderer_for(poser, plan))
    frames = np.stack(list(render_frames(poser, plan.part(slice(*part)), renderer)))
    write_part(target, frames)
    return len(frames)


def write_part(target: Path, frames) -> None:
    """Raw frames (n, H, W, 3) into a part file, whole or not at all."""
    import numpy as np

    from ..files import atomic_stream

    with atomic_stream(target) as stream:
        np.lib.format.write_array(stream, frames, allow_pickle=False)


def assemble_task(spec: TaskSpec, count: int, fps: float, output: str) -> dict:
    """Stream the job's parts, in order, into its output; then remove them."""
    import numpy as np

    parts = sorted(Path(spec.parts).glob("[0-9]*-[0-9]*.npy"))
    expected = 0
    for path in parts:
        start, stop = (int(n) for n in path.stem.split("-"))
        if start != expected:
            raise RuntimeError(f"frames {expected}..{start} are missing from the parts")
        expected = stop
    if expected != count:
        raise RuntimeError(f"the parts hold {expected} of {count} frames")
    frames = (np.ascontiguousarray(frame) for path in parts for frame in np.load(path, mmap_mode="r"))
    outputs = encode(frames, spec, fps, count)
    shutil.rmtree(spec.parts, ignore_errors=True)
    return outputs


def encode(frames, spec: TaskSpec, fps: float, count: int) -> dict:
    """``count`` frames into the job's output (written under a temporary name, renamed
    when complete), and its poster; -> the outputs' checksums."""
    from ..write import open_writer

    middle = None
    encoding = getattr(spec.request, "encoding", None)  # --crf / --quality of a video job
    crf = encoding and encoding.crf_of(spec.request.output)
    with open_writer(spec.request.output, fps, count, crf) as writer:
        for index, frame in enumerate(frames):
            writer.write(frame)
            if index == count // 2:
                middle = frame
    if hasattr(writer, "first_file"):
        files = [writer.folder / (writer.pattern % i) for i in range(count)]
    else:
        files = [writer.target]
    if spec.poster is not None and middle is not None:
        write_poster(spec.poster, middle)
    return checksums(files, Path(spec.outdir))


def write_poster(path, frame) -> None:
    """A small PNG of one frame, for the gallery."""
    import io

    from PIL import Image

    from ..files import atomic_write_bytes

    picture = Image.fromarray(frame)
    picture.thumbnail(POSTER_SIZE)
    buffer = io.BytesIO()
    picture.save(buffer, format="PNG")
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buffer.getvalue())


def export_task(spec: TaskSpec) -> dict:
    """Run an export job whole."""
    from ..run import export

    return checksums(export(spec.request, _context(spec)), Path(spec.outdir))


def checksums(files, outdir: Path) -> dict:
    from ..files import file_sha256

    found = {}
    for file in files:
        stat = os.stat(file)
        found[os.path.relpath(file, outdir)] = [file_sha256(file), stat.st_size, stat.st_mtime_ns]
    return found
