"""Frame writers, chosen by the output path:

    cat.mp4            H.264 video, yuv420p (plays in browsers), even dimensions
    cat.webm           VP9 video, yuv420p, for the web (the same ffmpeg, libvpx-vp9)
    cat.gif            animated GIF, looping
    frames/%04d.png    one PNG per frame; a folder (``frames/``) means frames/%04d.png
    pose.png           a single PNG, when exactly one frame is asked for

Frames stream in one at a time (``write``) and everything goes to a temporary file or
folder beside the target, renamed into place only when the last frame is in: an error
or Ctrl-C part way leaves no partial output, and an existing file stays untouched until
then. Frame files count from 0.

    with open_writer("cat.mp4", fps=30, frame_count=len(times)) as writer:
        for image in frames:             # (H, W, 3) uint8
            writer.write(image)
"""

from __future__ import annotations

import io
import os
import re
import shutil
from pathlib import Path

import numpy as np

from .errors import SkincliError
from .files import atomic_write_bytes, make_folders, publish_folder, remove_folders, temporary_beside
from .files import check_writable as check_paths

VIDEO_SUFFIXES = (".mp4", ".webm")
# Constant rate factors by codec (its kind): the range each takes, the default, and the
# --quality names. The scales differ: on the cat's walk VP9 at 31 keeps about what x264
# keeps at 18 (43.1 against 43.6 dB) in 62% of the bytes (README, Video for the web).
CRF_RANGES = {"mp4": (0, 51), "webm": (0, 63)}
DEFAULT_CRF = {"mp4": 18, "webm": 31}
QUALITY_CRF = {"mp4": {"high": 18, "medium": 23, "low": 28},
               "webm": {"high": 31, "medium": 36, "low": 42}}
PATTERN = re.compile(r"%0?\d*d")


def output_kind(path, frame_count: int) -> str:
    """mp4, gif, sequence or png for ``path``; bad combinations are errors, raised
    before any rendering starts."""
    text = str(path)
    suffix = Path(text).suffix.lower()
    if PATTERN.search(Path(text).name):
        if len(PATTERN.findall(Path(text).name)) != 1 or suffix != ".png":
            raise SkincliError("a frame pattern needs one %d placeholder and .png, "
                               "like frames/%04d.png", text, code="OUTPUT_FORMAT")
        return "sequence"
    if text.endswith(("/", os.sep)) or Path(text).is_dir() or suffix == "":
        return "sequence"
    if suffix in VIDEO_SUFFIXES:
        return suffix[1:]
    if suffix == ".gif":
        return "gif"
    if suffix == ".png":
        if frame_count != 1:
            raise SkincliError(f"{frame_count} frames do not fit one .png: name a pattern "
                               "(frames/%04d.png), a folder, a .gif or an .mp4, or pick one "
                               "frame with --frames N", text, code="OUTPUT_FORMAT")
        return "png"
    raise SkincliError(f"unknown output type {suffix!r}: use .mp4, .webm, .gif, .png, "
                       "a frames/%04d.png pattern or a folder", text, code="OUTPUT_FORMAT")


def video_codec(path) -> str | None:
    """"mp4" or "webm" for a video output's path, else None."""
    suffix = Path(str(path)).suffix.lower()
    return suffix[1:] if suffix in VIDEO_SUFFIXES else None


def check_writable(path, frame_count: int) -> str:
    """The output kind of ``path``, after refusing (before any work) outputs that cannot
    be written (``files.check_writable``) and, for a video, an ffmpeg that does not run."""
    kind = output_kind(path, frame_count)
    target = SequenceWriter.folder_of(path) / "frame" if kind == "sequence" else Path(path)
    check_paths([target])
    if kind in CRF_RANGES:
        check_ffmpeg()
    return kind


def check_ffmpeg() -> str:
    """The ffmpeg executable imageio-ffmpeg will use, once it has been seen to run."""
    import subprocess

    import imageio_ffmpeg

    try:
        exe = imageio_ffmpeg.get_ffmpeg_exe()
        run = subprocess.run([exe, "-version"], capture_output=True, timeout=30)
        if run.returncode == 0:
            return exe
        problem = (run.stderr or run.stdout).decode(errors="replace").strip().splitlines()
        problem = problem[-1] if problem else f"exit status {run.returncode}"
    except (OSError, RuntimeError, subprocess.TimeoutExpired) as error:
        exe, problem = os.environ.get("IMAGEIO_FFMPEG_EXE", "ffmpeg"), str(error)
    raise SkincliError(f"cannot run ffmpeg ({exe}: {problem}); MP4 and WebM need the ffmpeg that "
                       "imageio-ffmpeg installs (pip install imageio-ffmpeg) or one named by "
                       "IMAGEIO_FFMPEG_EXE; .gif and .png outputs work without it",
                       code="FFMPEG_MISSING")


def open_writer(path, fps: float, frame_count: int, crf: int | None = None) -> "FrameWriter":
    """The writer for ``path``; ``crf``: a video's constant rate factor (None: the
    codec's DEFAULT_CRF), ignored by picture outputs."""
    kind = output_kind(path, frame_count)
    if kind in CRF_RANGES:
        return {"mp4": Mp4Writer, "webm": WebmWriter}[kind](path, fps, frame_count, crf)
    writer = {"gif": GifWriter, "sequence": SequenceWriter, "png": PngWriter}[kind]
    return writer(path, fps, frame_count)


class FrameWriter:
    """Frames in, one output out. Use as a context manager: leaving the block normally
    renames the output into place (``commit``), leaving it by an exception removes the
    temporary output (``abort``)."""

    def __init__(self, path, fps: float, frame_count: int):
        self.target = Path(path)
        self.fps = float(fps)
        self.frame_count = frame_count
        self.written = 0
        self.size: tuple[int, int] | None = None  # (W, H) of the first frame
        self._created: list[Path] = []  # folders made for the output, removed on abort

    def write(self, frame: np.ndarray) -> None:
        frame = np.asarray(frame)
        if frame.dtype != np.uint8 or frame.ndim != 3 or frame.shape[2] != 3:
            raise ValueError(f"frames must be (H, W, 3) uint8, got {frame.shape} {frame.dtype}")
        size = (frame.shape[1], frame.shape[0])
        if self.size is None:
            self.size = size
            self._start()
        elif size != self.size:
            raise ValueError(f"frame {self.written} is {size}, the first was {self.size}")
        self._write(frame)
        self.written += 1

    def __enter__(self):
        return self

    def __exit__(self, kind, error, trace):
        if kind is not None:
            self._abort()
            return False
        try:
            self.commit()
        except BaseException:
            self._abort()  # finishing can fail too (a full disk at the rename)
            raise
        return False

    def _abort(self) -> None:
        self.abort()
        remove_folders(self._created)

    # Subclasses: _start (first frame's size known), _write, commit, abort.
    def _start(self) -> None:
        pass


# x264's speed preset at CRF 18: "veryfast" took half the CPU of "fast" for the cat's
# 241-frame walk (0.76 s against 1.45 s), for a smaller file at 43.9 dB PSNR (44.9).
ENCODER_PRESET = "veryfast"


class Mp4Writer(FrameWriter):
    """H.264 through imageio-ffmpeg's ffmpeg, which encodes in its own process while
    frames render. Each frame goes down ffmpeg's pipe from an EncodingThread: the write
    releases the GIL but waits for ffmpeg to read 0.9 MB (a 640x480 frame), ~1.3 ms the
    renderer spent blocked per frame. yuv420p halves the chroma resolution, so odd sizes
    are padded by one pixel (the edge repeated). crf: the constant rate factor (None:
    DEFAULT_CRF)."""

    kind = "mp4"

    def __init__(self, path, fps, frame_count, crf: int | None = None):
        super().__init__(path, fps, frame_count)
        self.temporary = temporary_beside(self.target, self.target.suffix)
        self.crf = DEFAULT_CRF[self.kind] if crf is None else int(crf)
        self._encoder = None
        self._sending = None  # the EncodingThread that feeds _encoder

    def codec(self) -> tuple[str, list[str]]:
        """ffmpeg's encoder and its output options."""
        return "libx264", ["-crf", str(self.crf), "-preset", ENCODER_PRESET, "-movflags", "+faststart"]

    def _start(self) -> None:
        import imageio_ffmpeg

        self._created = make_folders([self.target.parent])
        width, height = (n + n % 2 for n in self.size)
        codec, options = self.codec()
        self._encoder = imageio_ffmpeg.write_frames(
            str(self.temporary), (width, height), fps=self.fps, codec=codec,
            pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=None, macro_block_size=1,
            ffmpeg_log_level="error", output_params=options)
        self._encoder.send(None)
        self._sending = EncodingThread()

    def _write(self, frame) -> None:
        pad = ((0, frame.shape[0] % 2), (0, frame.shape[1] % 2), (0, 0))
        # A new array either way: the caller may reuse its own while the thread still
        # sends this one.
        if any(p[1] for p in pad):
            frame = np.pad(frame, pad, mode="edge")
        else:
            frame = np.array(frame, order="C")
        self._sending.submit(self._encoder.send, frame)

    def commit(self) -> None:
        if self._encoder is None:
            raise SkincliError("no frames to write", self.target, code="OUTPUT_EMPTY")
        sending, self._sending = self._sending, None
        sending.finish()  # every frame sent, or the first error raised
        self._encoder.close()  # waits for ffmpeg to finish the file
        self._encoder = None
        os.replace(self.temporary, self.target)

    def abort(self) -> None:
        if self._sending is not None:
            self._sending.cancel()  # the frame being sent finishes or fails first
            self._sending = None
        if self._encoder is not None:
            try:
                self._encoder.close()
            except BaseException:  # ffmpeg may already be gone (Ctrl-C reaches it too)
                pass
            self._encoder = None
        self.temporary.unlink(missing_ok=True)


class WebmWriter(Mp4Writer):
    """VP9 in WebM through the same ffmpeg (libvpx-vp9), yuv420p: constant quality
    (``-b:v 0`` makes the CRF the only target), libvpx's "good" deadline at speed 4 with
    row threading: about 35 ms a 640x480 frame, beside the renderer's 26."""

    kind = "webm"

    def codec(self) -> tuple[str, list[str]]:
        return "libvpx-vp9", ["-crf", str(self.crf), "-b:v", "0", "-deadline", "good",
                              "-cpu-used", str(VP9_SPEED), "-row-mt", "1"]


# libvpx-vp9's speed (0 slowest, best; 8 fastest).
VP9_SPEED = 4


class EncodingThread:
    """Per-frame encoding (PNG compression, GIF palettes: 10-16 ms a 640x480 frame, a
    third of a rendered one; a video frame sent down ffmpeg's pipe) in one thread beside
    the renderer: Pillow and the pipe's write run without holding the GIL. Calls run in
    order, at most ``PENDING`` behind the caller; an error in one is raised at the next
    ``submit`` or at ``finish``."""

    PENDING = 2

    def __init__(self):
        from concurrent.futures import ThreadPoolExecutor

        self._executor = ThreadPoolExecutor(1, thread_name_prefix="skincli-encode")
        self._pending = []
        self.results = []  # of the calls done, in order

    def submit(self, function, *args) -> None:
        self._pending.append(self._executor.submit(function, *args))
        while len(self._pending) > self.PENDING:
            self.results.append(self._pending.pop(0).result())

    def finish(self) -> list:
        """Every call's result, in order, once all are done."""
        try:
            while self._pending:
                self.results.append(self._pending.pop(0).result())
        finally:
            self._executor.shutdown(wait=True)
        return self.results

    def cancel(self) -> None:
        for future in self._pending:
            future.cancel()
        self._pending = []
        self._executor.shutdown(wait=True)


class GifWriter(FrameWriter):
    """Animated GIF with Pillow. Each frame is reduced to its own 256-colour palette as
    it arrives, in an EncodingThread (1 byte a pixel kept until the end: Pillow writes a
    GIF in one go)."""

    def __init__(self, path, fps, frame_count):
        super().__init__(path, fps, frame_count)
        self._encoder = None

    def _start(self) -> None:
        self._encoder = EncodingThread()

    def _write(self, frame) -> None:
        self._encoder.submit(_palette_image, frame.copy())

    def commit(self) -> None:
        if not self.written:
            raise SkincliError("no frames to write", self.target, code="OUTPUT_EMPTY")
        encoder, self._encoder = self._encoder, None
        first, *rest = encoder.finish()
        buffer = io.BytesIO()
        # GIF delays are in hundredths of a second.
        first.save(buffer, format="GIF", save_all=True, append_images=rest, loop=0,
                   duration=max(2, round(100 / self.fps)) * 10, optimize=False, disposal=1)
        self._created = make_folders([self.target.parent])
        atomic_write_bytes(self.target, buffer.getvalue())

    def abort(self) -> None:
        if self._encoder is not None:
            self._encoder.cancel()
            self._encoder = None


def _palette_image(frame: np.ndarray):
    from PIL import Image

    return Image.fromarray(frame).quantize(colors=256, method=Image.Quantize.MEDIANCUT,
                                           dither=Image.Dither.NONE)


class PngWriter(FrameWriter):
    """One frame, one PNG."""

    def _write(self, frame) -> None:
        if self.written:
            raise SkincliError("a single .png takes one frame", self.target, code="OUTPUT_FORMAT")
        self._png = encode_png(frame)

    def commit(self) -> None:
        if not self.written:
            raise SkincliError("no frames to write", self.target, code="OUTPUT_EMPTY")
        self._created = make_folders([self.target.parent])
        atomic_write_bytes(self.target, self._png)

    def abort(self) -> None:
        self._png = None


def _write_png(path: Path, frame: np.ndarray) -> None:
    path.write_bytes(encode_png(frame))


def encode_png(frame: np.ndarray) -> bytes:
    from PIL import Image

    buffer = io.BytesIO()
    Image.fromarray(frame).save(buffer, format="PNG", compress_level=3)
    return buffer.getvalue()


class SequenceWriter(FrameWriter):
    """Numbered PNGs into a temporary folder beside the target folder; at the end the
    folder is renamed into place, or, when the target folder exists, its files are
    moved in one by one (other files there are left alone). Frames are compressed in an
    EncodingThread."""

    def __init__(self, path, fps, frame_count):
        super().__init__(path, fps, frame_count)
        self.folder = self.folder_of(path)
        name = Path(str(path)).name
        self.pattern = name if PATTERN.search(name) else "%04d.png"
        self.temporary = temporary_beside(self.folder)
        self._encoder = None

    @staticmethod
    def folder_of(path) -> Path:
        """The folder the frames go to: a pattern's parent, or the folder named."""
        text = str(path)
        if PATTERN.search(Path(text).name):
            return Path(os.path.abspath(Path(text).parent))
        return Path(os.path.abspath(text.rstrip("/" + os.sep) or "."))

    def _start(self) -> None:
        self._created = make_folders([self.folder.parent])
        self.temporary.mkdir()
        self._encoder = EncodingThread()

    def _write(self, frame) -> None:
        path = self.temporary / (self.pattern % self.written)
        self._encoder.submit(_write_png, path, frame.copy())

    def commit(self) -> None:
        if not self.written:
            raise SkincliError("no frames to write", self.folder, code="OUTPUT_EMPTY")
        encoder, self._encoder = self._encoder, None
        encoder.finish()
        publish_folder(self.temporary, self.folder)

    def abort(self) -> None:
        if self._encoder is not None:
            self._encoder.cancel()
            self._encoder = None
        shutil.rmtree(self.temporary, ignore_errors=True)

    @property
    def first_file(self) -> Path:
        return self.folder / (self.pattern % 0)
