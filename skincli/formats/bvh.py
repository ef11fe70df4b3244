"""Biovision BVH motion capture -> a skeleton-only :class:`~skincli.rig.Rig` with one clip.

A BVH file is a HIERARCHY of joints, each with an OFFSET from its parent and a list of
CHANNELS, then MOTION: ``Frames:``, ``Frame Time:`` and one line per frame holding every
channel's value in declaration order. The conversions into skincli's conventions are
made here and nowhere else:

- Rotation channels are intrinsic Euler rotations in the order the joint lists them
  ("Zrotation Xrotation Yrotation" is R = Rz Rx Ry), in degrees; each joint has its own
  order, and any subset of the three axes.
- OFFSET is the joint's rest translation. Position channels, where a joint has them
  (any subset of X/Y/Z), replace the matching OFFSET component, as Blender's and
  three.js's importers do (root OFFSETs are almost always zero, where both readings
  agree).
- An End Site becomes a leaf joint named "<parent>_end" with no channels, placed where
  it is declared, so joints stay in declaration order (parents first).
- Axes and units are kept as the file has them: BVH declares neither.
- The clip is named after the file stem; fps = 1 / Frame Time; key k is at k / fps.

Problems raise :class:`SkincliError` naming the file and line; declared sizes too large
to be real are refused before anything is allocated.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from itertools import chain
from pathlib import Path

import numpy as np

from .. import quat, validate
from ..errors import Findings, SkincliError
from ..model import Clip, Skeleton
from ..rig import Rig
from .text import finite_floats, read_text

MAX_JOINTS = 65536
MAX_FRAMES = 10_000_000
MAX_VALUES = 2**28  # frames x channels
MIN_FRAME_TIME = 1e-9  # seconds; below it 1 / Frame Time stops being a usable key rate

# channel name (lower case) -> (kind, axis)
CHANNEL_NAMES = {f"{axis.lower()}{kind}": (kind, axis) for kind in ("position", "rotation")
                 for axis in "XYZ"}
_AXIS = {"X": 0, "Y": 1, "Z": 2}
_FRAMES = re.compile(r"^\s*Frames\s*:\s*(\S*)\s*$", re.IGNORECASE)
_FRAME_TIME = re.compile(r"^\s*Frame\s+Time\s*:\s*(\S*)\s*$", re.IGNORECASE)


@dataclass
class _Joint:
    name: str
    index: int
    parent: int
    line: int
    end_site: bool = False
    offset: tuple[float, float, float] | None = None
    channels: list[tuple[str, str]] = field(default_factory=list)  # (kind, axis)
    has_channels_line: bool = False


class _Reader:
    """The file's lines (CR, LF or CRLF endings) and errors that name one of them."""

    def __init__(self, path: Path):
        self.path = str(path)
        text = read_text(path)
        self.lines = text.replace("\r\n", "\n").replace("\r", "\n").split("\n")

    def error(self, line_no: int, message: str, code: str) -> SkincliError:
        return SkincliError(message, self.path, f"line {line_no}", code)

    def next_content(self, index: int) -> int | None:
        """Index of the first non-blank line at or after ``index``."""
        while index < len(self.lines) and not self.lines[index].strip():
            index += 1
        return index if index < len(self.lines) else None

    def numbers(self, line_no: int, words: list[str]) -> list[float]:
        return finite_floats(words, line_no, self.error)


def read_bvh(path) -> Rig:
    """A BVH file -> Rig with a skeleton (End Sites included), one clip (none when the
    file has 0 frames), no mesh and no skin."""
    path = Path(path)
    reader = _Reader(path)
    findings = Findings(str(path))
    with validate.keep_warnings(findings):
        return _read(path, reader, findings)


def _read(path: Path, reader: "_Reader", findings: Findings) -> Rig:
    joints, motion = _read_hierarchy(reader, findings)
    channel_count = sum(len(j.channels) for j in joints)
    frame_count, frame_time, first = _read_motion_header(reader, motion, channel_count)
    values = _read_frames(reader, first, frame_count, channel_count)
    offsets = np.array([j.offset for j in joints], dtype=np.float64)
    skeleton = Skeleton([j.name for j in joints], np.array([j.parent for j in joints]),
                        offsets, quat.identity(len(joints)))
    animations = []
    if frame_count:
        translations, rotations = local_transforms(joints, offsets, values)
        fps = 1.0 / frame_time
        animations.append(Clip(path.stem, np.arange(frame_count) / fps, translations,
                               rotations, fps=fps))
    return Rig(skeleton, animations, name=path.stem, source=str(path),
               findings=findings.items)


# ---------------------------------------------------------------- hierarchy


def _read_hierarchy(reader: _Reader, findings: Findings) -> tuple[list[_Joint], int]:
    """-> (joints in declaration order, index of the line after MOTION)."""
    start = reader.next_content(0)
    if start is None or reader.lines[start].split()[0].upper() != "HIERARCHY":
        raise reader.error(1 if start is None else start + 1,
                           "not a BVH file: expected 'HIERARCHY' first", "BVH_MISSING_HIERARCHY")
    hierarchy = _Hierarchy(reader, findings)
    for index in range(start + 1, len(reader.lines)):
        fields = reader.lines[index].split()
        if fields and hierarchy.take(fields, index + 1):
            return hierarchy.joints, index + 1
    raise hierarchy.unterminated()


class _Hierarchy:
    """Reading HIERARCHY one line at a time: the joints so far, the joints whose braces
    are open (innermost last) and a joint declared whose '{' has not come yet."""

    def __init__(self, reader: _Reader, findings: Findings):
        self.reader, self.findings = reader, findings
        self.joints: list[_Joint] = []
        self.open: list[_Joint] = []
        self.pending: _Joint | None = None
        self.names: set[str] = set()

    def take(self, fields: list[str], line_no: int) -> bool:
        """Read one line; True when it is MOTION, which ends the hierarchy."""
        key = fields[0].upper()
        if self.pending is not None and key != "{":
            raise self.error(line_no, f"expected '{{' after {_what(self.pending)} of line "
                             f"{self.pending.line}", "BVH_UNBALANCED_BRACES")
        if key == "END" and [f.upper() for f in fields[1:2]] == ["SITE"]:
            key = "END SITE"
        action = {"MOTION": self.motion, "ROOT": self.declare, "JOINT": self.declare,
                  "END SITE": self.declare, "{": self.open_brace, "}": self.close_brace,
                  "OFFSET": self.offset, "CHANNELS": self.channels}.get(key)
        if action is None:
            raise self.error(line_no, f"unexpected {fields[0]!r}: expected ROOT, JOINT, "
                             "End Site, OFFSET, CHANNELS, a brace or MOTION", "BVH_SYNTAX")
        return action(key, fields, line_no) is True

    def error(self, line_no: int, message: str, code: str) -> SkincliError:
        return self.reader.error(line_no, message, code)

    def motion(self, key, fields, line_no) -> bool:
        if self.open:
            raise self.error(line_no, f"MOTION before {_what(self.open[-1])} of line "
                             f"{self.open[-1].line} is closed (missing '}}')",
                             "BVH_UNBALANCED_BRACES")
        if not self.joints:
            raise self.error(line_no, "no ROOT before MOTION", "BVH_NO_JOINTS")
        return True

    def declare(self, key, fields, line_no) -> None:
        if key == "ROOT" and self.open:
            raise self.error(line_no, f"ROOT inside {_what(self.open[-1])}: is a '}}' missing?",
                             "BVH_UNBALANCED_BRACES")
        if key != "ROOT" and not self.open:
            raise self.error(line_no, f"{' '.join(fields[:2])} outside any ROOT",
                             "BVH_UNBALANCED_BRACES")
        if len(self.joints) >= MAX_JOINTS:
            raise self.error(line_no, f"more than {MAX_JOINTS} joints: too many to be real",
                             "FILE_SIZE_LIMIT")
        parent = self.open[-1] if self.open else None
        words = fields[2:] if key == "END SITE" else fields[1:]
        opens = bool(words) and words[-1] == "{"  # the brace may end the declaration line
        if key == "END SITE":
            name = f"{parent.name}_end"
        else:
            name = " ".join(words[:-1] if opens else words)
            if not name:
                raise self.error(line_no, f"{fields[0]} without a name", "BVH_SYNTAX")
        unique = _unique_name(name, self.names)
        if unique != name and key != "END SITE":
            self.findings.warn("BVH_DUPLICATE_JOINT", f"joint name {name!r} used twice; this "
                               f"one is called {unique!r}", f"line {line_no}")
        self.names.add(unique)
        joint = _Joint(unique, len(self.joints), -1 if parent is None else parent.index,
                       line_no, end_site=key == "END SITE")
        self.joints.append(joint)
        if opens:
            self.open.append(joint)
        else:
            self.pending = joint

    def open_brace(self, key, fields, line_no) -> None:
        if self.pending is None:
            raise self.error(line_no, "'{' without a ROOT, JOINT or End Site before it",
                             "BVH_UNBALANCED_BRACES")
        self.open.append(self.pending)
        self.pending = None

    def close_brace(self, key, fields, line_no) -> None:
        if not self.open:
            raise self.error(line_no, "'}' without a matching '{'", "BVH_UNBALANCED_BRACES")
        closed = self.open.pop()
        if closed.offset is None:
            raise self.error(line_no, f"{_what(closed)} has no OFFSET", "BVH_SYNTAX")

    def owner(self, line_no: int, keyword: str) -> _Joint:
        if not self.open:
            raise self.error(line_no, f"{keyword} outside any joint's braces",
                             "BVH_UNBALANCED_BRACES")
        return self.open[-1]

    def offset(self, key, fields, line_no) -> None:
        joint = self.owner(line_no, "OFFSET")
        if len(fields) != 4:
            raise self.error(line_no, f"OFFSET needs 3 numbers, found {len(fields) - 1}",
                             "BVH_SYNTAX")
        joint.offset = tuple(self.reader.numbers(line_no, fields[1:]))

    def channels(self, key, fields, line_no) -> None:
        joint = self.owner(line_no, "CHANNELS")
        if joint.end_site:
            raise self.error(line_no, f"{_what(joint)} cannot have CHANNELS", "BVH_SYNTAX")
        if joint.has_channels_line:
            raise self.error(line_no, f"second CHANNELS line for {_what(joint)}", "BVH_SYNTAX")
        if len(fields) < 2 or not _is_whole(fields[1]):
            raise self.error(line_no, "expected 'CHANNELS COUNT NAME...'", "BVH_SYNTAX")
        names = fields[2:]
        if len(fields[1].lstrip("0")) > 6 or int(fields[1]) != len(names):
            raise self.error(line_no, f"CHANNELS declares {fields[1]} channels but names "
                             f"{len(names)}", "BVH_CHANNEL_COUNT")
        for name in names:
            if name.lower() not in CHANNEL_NAMES:
                raise self.error(line_no, f"unknown channel {name!r}: expected X/Y/Z followed "
                                 "by 'position' or 'rotation'", "BVH_UNKNOWN_CHANNEL")
            channel = CHANNEL_NAMES[name.lower()]
            if channel in joint.channels:
                raise self.error(line_no, f"channel {name!r} listed twice",
                                 "BVH_DUPLICATE_CHANNEL")
            joint.channels.append(channel)
        joint.has_channels_line = True

    def unterminated(self) -> SkincliError:
        """The error for a file that ends before MOTION."""
        unclosed = self.open[-1] if self.open else self.pending
        if unclosed is not None:
            return self.error(unclosed.line, f"{_what(unclosed)} is never closed (missing "
                              "'}') and the file has no MOTION", "BVH_UNBALANCED_BRACES")
        last = max((i for i, line in enumerate(self.reader.lines) if line.strip()), default=0)
        return self.error(last + 1, "file ends without a MOTION section", "BVH_MISSING_MOTION")


def _unique_name(name: str, taken: set[str]) -> str:
    candidate, number = name, 1
    while candidate in taken:
        number += 1
        candidate = f"{name}{number}"
    return candidate


def _what(joint: _Joint) -> str:
    return "End Site" if joint.end_site else f"joint {joint.name!r}"


# ---------------------------------------------------------------- motion


def _read_motion_header(reader: _Reader, index: int, channel_count: int):
    """-> (frame count, frame time, index of the first line after 'Frame Time')."""
    frames_at = reader.next_content(index)
    frame_count = _header_value(reader, frames_at, _FRAMES, "Frames: COUNT", index)
    if not _is_whole(frame_count):
        raise reader.error(frames_at + 1, f"Frames must be a whole number, got {frame_count!r}",
                           "BVH_SYNTAX")
    # int() refuses over 4300 digits: anything over 12 is too large anyway.
    frame_count = int(frame_count) if len(frame_count.lstrip("0")) <= 12 else 10**12
    if frame_count > MAX_FRAMES or frame_count * channel_count > MAX_VALUES:
        raise reader.error(frames_at + 1, f"Frames: {frame_count} is too large to be real "
                           f"(at most {min(MAX_FRAMES, MAX_VALUES // max(channel_count, 1))} "
                           f"with {channel_count} channels)", "FILE_SIZE_LIMIT")
    time_at = reader.next_content(frames_at + 1)
    word = _header_value(reader, time_at, _FRAME_TIME, "Frame Time: SECONDS", frames_at + 1)
    frame_time = reader.numbers(time_at + 1, [word])[0]
    if frame_time <= 0:
        raise reader.error(time_at + 1, f"Frame Time must be positive, got {word}",
                           "BVH_FRAME_TIME")
    if frame_time < MIN_FRAME_TIME:
        raise reader.error(time_at + 1, f"Frame Time {word} is too small to be real (at least "
                           f"{MIN_FRAME_TIME} s)", "BVH_FRAME_TIME")
    return frame_count, frame_time, time_at + 1


def _header_value(reader: _Reader, at: int | None, pattern, expected: str, after: int) -> str:
    if at is None:
        raise reader.error(after, f"file ends early: expected '{expected}'", "FILE_TRUNCATED")
    match = pattern.match(reader.lines[at])
    if not match or not match.group(1):
        raise reader.error(at + 1, f"expected '{expected}'", "BVH_SYNTAX")
    return match.group(1)


def _read_frames(reader: _Reader, first: int, frame_count: int, channel_count: int) -> np.ndarray:
    """The frame lines as a (frames, channels) float array: one numpy conversion of all
    words when the lines are well formed; otherwise the first bad line is named."""
    numbered = [(i + 1, line) for i, line in enumerate(reader.lines[first:], start=first)
                if line.strip()]
    if len(numbered) != frame_count:
        place = numbered[frame_count][0] if len(numbered) > frame_count else (
            numbered[-1][0] if numbered else first)
        hint = " (is the file truncated?)" if len(numbered) < frame_count else ""
        raise reader.error(place, f"Frames: {frame_count} declared but {len(numbered)} frame "
                           f"lines follow{hint}", "BVH_FRAME_COUNT")
    rows = [line.split() for _, line in numbered]
    widths = np.fromiter(map(len, rows), np.int64, len(rows))
    wrong = np.flatnonzero(widths != channel_count)
    if wrong.size:
        k = int(wrong[0])
        few = "too few" if widths[k] < channel_count else "too many"
        raise reader.error(numbered[k][0], f"{few} values in frame {k}: {widths[k]}, expected "
                           f"{channel_count} (one per declared channel)", "BVH_FRAME_VALUES")
    words = list(chain.from_iterable(rows))
    try:
        values = np.array(words, dtype=np.float64)
    except ValueError:
        values = None
    if values is None or not np.all(np.isfinite(values)):
        for (line_no, _), line_words in zip(numbered, rows):
            reader.numbers(line_no, line_words)
        # numpy refused a spelling Python's float() accepts (such as 1_000): use that.
        values = np.array([float(w) for w in words], dtype=np.float64)
    values = values.reshape(frame_count, channel_count)
    return validate.finite(values, reader.path, lambda k: f"line {numbered[k][0]}",
                           "channel value")


def local_transforms(joints: list[_Joint], offsets: np.ndarray, values: np.ndarray):
    """Channel values (F, C) -> local translations (F, J, 3) and rotations (F, J, 4).

    Joints sharing a rotation order are converted in one call, so the only Python loop
    runs over the distinct orders (a handful), not over joints or frames.
    """
    frames = len(values)
    translations = np.repeat(offsets[None], frames, axis=0)
    rotations = quat.identity((frames, len(joints)))
    position = {"joint": [], "axis": [], "column": []}
    by_order: dict[str, tuple[list[int], list[list[int]]]] = {}
    column = 0
    for j, joint in enumerate(joints):
        order, columns = "", []
        for kind, axis in joint.channels:
            if kind == "position":
                position["joint"].append(j)
                position["axis"].append(_AXIS[axis])
                position["column"].append(column)
            else:
                order += axis
                columns.append(column)
            column += 1
        if order:
            members, member_columns = by_order.setdefault(order, ([], []))
            members.append(j)
            member_columns.append(columns)
    translations[:, position["joint"], position["axis"]] = values[:, position["column"]]
    for order, (members, member_columns) in by_order.items():
        angles = np.radians(values[:, np.array(member_columns)])  # (F, members, axes)
        rotations[:, members] = quat.from_euler(angles, order)
    return translations, rotations


def _is_whole(word: str) -> bool:
    """ASCII digits only: str.isdigit() also accepts '²', which int() refuses."""
    return re.fullmatch(r"[0-9]+", word) is not None
