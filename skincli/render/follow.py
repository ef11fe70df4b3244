"""A camera that follows the character (``--camera-follow``).

The fitted camera of ``camera.frame_points`` frames everything the clip does, so a
character that walks across the floor is small in a wide picture. Following keeps the
view direction and moves the camera's target along the root's horizontal path instead,
at one distance fitted to the character's own extent: every frame's points taken
relative to that frame's place on the path.

    path = root_path(poser, times)             # (F, 3): x, 0, z of the smoothed root
    relative = relative_points(points, path)   # each frame's extreme points, less its place
    shot = follow_shot(relative, path, view, aspect)

The path is the root's (``tracked_joint``) horizontal position sampled densely over the
clip, smoothed by a critically damped filter run forwards and then backwards (zero
lag, no overshoot), so the gait's sway and the push of each step (1-2 Hz) leave the
camera still while the walk itself (well under 0.5 Hz) is followed. The vertical stays
where the fit puts it, so jumps and crouches still read. Smoothing the dense samples
rather than the requested frames makes a frame's camera the same whichever frames are
asked for with it (a contact sheet's cells and a render of those frames agree).
"""

from __future__ import annotations

import math

import numpy as np

from .camera import Shot, frame_points

# Time constant (seconds) of each pass of the critically damped filter. Both passes
# together scale a motion of frequency f by 1 / (1 + (2 pi f seconds)^2)^2: 0.2 Hz keeps
# half its amplitude, the 1 Hz sway of a walk 0.9%, and a steady walk (a straight line)
# is kept exactly.
SMOOTHING_SECONDS = 0.5
# The root is sampled this often for smoothing.
PATH_RATE = 60.0


def root_path(poser, times: np.ndarray, seconds: float = SMOOTHING_SECONDS) -> np.ndarray:
    """(F, 3) the smoothed horizontal place (x, 0, z) of the tracked joint at ``times``."""
    times = np.atleast_1d(np.asarray(times, dtype=np.float64))
    if poser.clip is None:  # the default pose does not move
        return np.zeros((len(times), 3))
    dense = dense_times(poser.clip, times)
    joints = poser.pose(dense).translations  # (T, J, 3) world positions
    joint = tracked_joint(joints, poser.rig.skeleton.parents)
    horizontal = smooth(joints[:, joint][:, [0, 2]], 1.0 / PATH_RATE, seconds)
    path = np.zeros((len(times), 3))
    path[:, 0] = np.interp(times, dense, horizontal[:, 0])
    path[:, 2] = np.interp(times, dense, horizontal[:, 1])
    return path


def dense_times(clip, times: np.ndarray) -> np.ndarray:
    """Times PATH_RATE a second over the clip and the requested times together."""
    start = min(clip.start, float(times.min()))
    stop = max(clip.start + clip.duration, float(times.max()))
    count = max(2, int(math.ceil((stop - start) * PATH_RATE)) + 1)
    return np.linspace(start, stop, count)


def tracked_joint(joints: np.ndarray, parents: np.ndarray) -> int:
    """The joint to follow among joints (T, J, 3): the highest in the hierarchy whose
    horizontal position moves (the hips of a BVH; below a glTF scene's still root
    nodes), the first such; joint 0 when none moves."""
    depth = np.zeros(len(parents), dtype=np.int64)
    for j, parent in enumerate(parents):
        depth[j] = 0 if parent < 0 else depth[parent] + 1
    size = float(np.ptp(joints.reshape(-1, 3), axis=0).max()) or 1.0
    travel = np.ptp(joints[..., [0, 2]], axis=0).max(axis=-1)  # (J,)
    moving = np.flatnonzero(travel > 1e-6 * size)
    if len(moving) == 0:
        return 0
    return int(moving[np.argmin(depth[moving])])


def smooth(values: np.ndarray, step: float, seconds: float) -> np.ndarray:
    """values (N, k) sampled every ``step`` seconds through a critically damped filter
    of time constant ``seconds``, forwards and then backwards (the lags cancel). The
    ends are extended by point reflection first, so a steady walk stays a straight line
    to the last sample instead of easing in and out."""
    values = np.asarray(values, dtype=np.float64)
    count = len(values)
    pad = min(count - 1, int(math.ceil(4 * seconds / step)))
    if pad < 1:
        return values.copy()
    head = 2 * values[0] - values[pad:0:-1]
    tail = 2 * values[-1] - values[-2:-pad - 2:-1]
    extended = np.concatenate([head, values, tail])
    forwards = _damped(extended, step, seconds)
    backwards = _damped(forwards[::-1], step, seconds)[::-1]
    return backwards[pad:pad + count]


def _damped(values: np.ndarray, step: float, seconds: float) -> np.ndarray:
    """One pass of a critically damped spring towards each sample in turn (the exact
    solution over a step with the sample held; what is kept is where the spring is at
    the end of that step). It starts as if it had followed the slope of the first
    ``seconds`` for ever (``_steady_state``): a straight line comes out shifted by a
    constant that the backward pass, with the opposite slope, takes away again."""
    omega = 1.0 / seconds
    decay = math.exp(-omega * step)
    lead = min(len(values) - 1, max(1, int(round(seconds / step))))
    slope = (values[lead] - values[0]) / (lead * step)
    error, velocity = _steady_state(slope, step, omega, decay)
    position = values[0] + error
    result = np.empty_like(values)
    for i, target in enumerate(values):
        error = position - target
        push = (velocity + omega * error) * step
        velocity = (velocity - omega * push) * decay
        position = target + (error + push) * decay
        result[i] = position
    return result


def _steady_state(slope, step: float, omega: float, decay: float):
    """(error, velocity) of the spring that has long followed samples rising by
    ``slope`` a second: the fixed point of one step, where the position is again as far
    behind the next sample (error e) and the velocity comes back to itself (v):

        e (1 - d - w h d) - v h d = -slope h        e w^2 h d + v (1 - d + w h d) = 0
    """
    h, d, w = step, decay, omega
    system = np.array([[1 - d - w * h * d, -h * d], [w * w * h * d, 1 - d + w * h * d]])
    right = np.stack([-np.asarray(slope) * h, np.zeros_like(np.asarray(slope, dtype=float))])
    error, velocity = np.linalg.solve(system, right.reshape(2, -1))
    return error.reshape(np.shape(slope)), velocity.reshape(np.shape(slope))


def relative_points(points: np.ndarray, path: np.ndarray, per_frame: int) -> np.ndarray:
    """(N, 3) framing points, ``per_frame`` consecutive ones for each of the F frames of
    ``path`` (F, 3) in turn (several renders' points one after the other), each less its
    frame's place on the path."""
    frames = len(path)
    grouped = np.asarray(points, dtype=np.float64).reshape(-1, frames, per_frame, 3)
    return (grouped - path[None, :, None, :]).reshape(-1, 3)


def follow_shot(relative: np.ndarray, path: np.ndarray, view, aspect: float) -> Shot:
    """The cameras of a following render: the camera ``frame_points`` fits to the
    character's own extent (``relative`` points), carried along ``path`` (F, 3)."""
    fitted = frame_points(relative, view, len(path), aspect)
    poses = np.array(fitted.poses)
    poses[:, :3, 3] += path
    return Shot(poses, fitted.yfov, fitted.aspect, fitted.znear, fitted.zfar,
                fitted.target + path[0], fitted.distance)
