"""The plan of a render: everything fixed for the whole clip before the first frame is
drawn. The camera is fitted to every requested frame (so nothing leaves the picture and
nothing jumps), and the floor lies under everything drawn.

Fitting needs each frame's posed geometry, and drawing needs it again. When the whole
clip's geometry fits in ``KEEP_BYTES`` it is kept from the fit and drawn from memory, so
the clip is posed and skinned once (``plan.frames``); a longer clip (or a plan for
worker processes, which pose their own parts) is posed again while drawing, one chunk at
a time, so memory never grows past one chunk plus that budget. Either way every frame
is the same bytes: the kept chunks are exactly those ``Poser.chunks`` yields again.

With ``look.follow`` the camera follows the character instead (``follow``): the bounds
and size are then the character's own, laid where it stands in the first frame, and
``plan.follow`` says how far the floor slides under each frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from ..frames import Frames, Poser, Posing
from .camera import Shot, extreme_points, frame_points, view_directions
from .follow import follow_shot, relative_points, root_path
from .look import Look, Style

# Posed geometry kept between the fit and the drawing: the cat's 241-frame walk with
# normals is 131 MB.
KEEP_BYTES = 192 * 2**20


@dataclass
class RenderPlan:
    """times (F,) seconds; the cameras; the bounds (2, 3) of everything drawn over the
    clip (the floor lies at their lowest y) and the rig's size (their diagonal); the
    look, posing and style; ``frames``: the posed chunks kept from the fit, or None;
    ``first``: the number of the plan's first frame in the whole render (a worker's
    part starts mid-clip); ``follow``: (F, 2) for a following camera, how far (x, z)
    each frame's target is from where the floor was laid, else None."""

    times: np.ndarray
    shot: Shot
    bounds: np.ndarray
    scale: float
    look: Look
    posing: Posing
    style: Style
    frames: list[Frames] | None = field(default=None, repr=False)
    first: int = 0
    follow: np.ndarray | None = field(default=None, repr=False)

    @property
    def render_size(self) -> tuple[int, int]:
        """(W, H) of the rendered part of each frame: the size less the legend's strip."""
        width, height = self.look.size
        return max(width - self.style.reserve_right, 16), height

    def part(self, frames: slice) -> "RenderPlan":
        """The same plan for a slice of the frames (a worker's share), without kept
        geometry (a worker poses its own), numbered from where the slice starts."""
        start = range(len(self.times))[frames].start
        follow = None if self.follow is None else self.follow[frames]
        return replace(self, times=self.times[frames], shot=self.shot.part(frames), frames=None,
                       first=self.first + start, follow=follow)

    def __getstate__(self):  # kept geometry never travels to worker processes
        return {**self.__dict__, "frames": None}

    def __len__(self) -> int:
        return len(self.times)


def plan_render(poser: Poser, times, look: Look, style: Style, keep: bool = True,
                points: np.ndarray | None = None) -> RenderPlan:
    """Fit the camera to every requested frame of ``poser``'s clip. keep: keep the posed
    geometry for drawing (see the module docstring). ``points`` (N, 3): what the camera
    must keep in view instead (several renders under one camera, e.g. one per skinning
    method: ``framing_points`` of each)."""
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    width, height = look.size[0] - style.reserve_right, look.size[1]
    kept = None
    if points is None:
        points, kept = framing_points(poser, times, look, max(width, 16) / height, keep)
    if look.follow:
        return _following(poser, times, look, style, points, kept, max(width, 16) / height)
    # The points include each frame's extremes along the six axes: these are the bounds.
    low, high = points.min(axis=0), points.max(axis=0)
    scale = float(np.linalg.norm(high - low)) or 1.0
    if not poser.draws_mesh:
        # Joints are points; their spheres and bones reach a little farther.
        points = np.concatenate([points + d * 0.03 * scale for d in np.concatenate([np.eye(3), -np.eye(3)])])
    shot = frame_points(points, look.view(), len(times), max(width, 16) / height)
    return RenderPlan(times, shot, np.array([low, high]), scale, look, poser.posing, style, kept)


def _following(poser: Poser, times, look: Look, style: Style, points, kept, aspect: float):
    """The plan of a camera that follows the root (``follow``): fitted to each frame's
    points relative to its place on the root's smoothed path."""
    path = root_path(poser, times)
    per_frame = len(view_directions(look.view(), aspect))
    relative = relative_points(points, path, per_frame)
    low, high = relative.min(axis=0), relative.max(axis=0)
    scale = float(np.linalg.norm(high - low)) or 1.0
    if not poser.draws_mesh:
        relative = np.concatenate([relative + d * 0.03 * scale
                                   for d in np.concatenate([np.eye(3), -np.eye(3)])])
    shot = follow_shot(relative, path, look.view(), aspect)
    bounds = np.array([low, high]) + path[0]
    offsets = (path - path[0])[:, [0, 2]]
    return RenderPlan(times, shot, bounds, scale, look, poser.posing, style, kept, follow=offsets)


def framing_points(poser: Poser, times, look: Look, aspect: float, keep: bool = False,
                   budget: int = KEEP_BYTES):
    """(N, 3) the extreme vertices (joints, without a mesh) of every frame along the
    directions the camera fit needs, and the posed chunks when ``keep`` and they fit in
    ``budget`` bytes (else None)."""
    directions = view_directions(look.view(), aspect)
    points, kept, size, scratch = [], [] if keep else None, 0, None
    for frames in poser.chunks(times, normals=keep):
        drawn = frames.positions if frames.positions is not None else frames.joints
        if scratch is None:  # the first chunk is the largest
            scratch = np.empty(len(directions) * drawn.shape[0] * drawn.shape[1], np.float32)
        points.append(extreme_points(drawn, directions, scratch))
        if kept is not None:
            size += sum(_stored_bytes(a) for a in (frames.positions, frames.normals, frames.joints))
            kept = None if size > budget else kept + [frames]
    return np.concatenate(points), kept


def _stored_bytes(array) -> int:
    """Bytes an array holds of its own (0 for None and for broadcast views)."""
    return 0 if array is None or 0 in array.strides else array.nbytes
