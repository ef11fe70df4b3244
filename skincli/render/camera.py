"""Cameras that frame a whole clip: named views, azimuth/elevation/distance, turntables.

The camera is fixed by what the clip does as a whole, never by one frame, so nothing
leaves the picture and nothing jumps. The fit is exact for a set of points: with the
camera looking at ``target`` from ``distance`` along the unit vector ``back`` (right
``r``, up ``u``), a point at offset c from the target is in the picture when

    distance >= c·back + |c·r| / tan(half horizontal fov)   (and the same for u, vertical)

so the distance is the largest right-hand side over the points. The points are the
extreme vertices of every frame (``extreme_points``), which bound the clip's convex
hull, and on it that maximum is attained.

Conventions: Y up; azimuth 0 looks at the character's front (the camera on +Z, glTF's
forward), azimuth 90 from its left side (+X); elevation is above the horizon; angles in
degrees at this interface, as the command line takes them. Poses are camera-to-world
4x4 matrices in pyrender's convention (the camera looks down its -Z, +Y up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# name -> (azimuth, elevation) in degrees.
VIEWS = {
    "front": (0.0, 0.0),
    "side": (90.0, 0.0),
    "top": (0.0, 90.0),
    "three-quarter": (35.0, 18.0),
}
DEFAULT_VIEW = "three-quarter"
DEFAULT_YFOV = np.radians(35.0)
# Share of the picture left free on each side.
MARGIN = 0.06


@dataclass(frozen=True)
class View:
    """Where the camera looks from; None fields are fitted to the clip, and a fitted
    distance is multiplied by ``distance_scale``."""

    azimuth: float = VIEWS[DEFAULT_VIEW][0]
    elevation: float = VIEWS[DEFAULT_VIEW][1]
    distance: float | None = None
    orbit: bool = False
    yfov: float = DEFAULT_YFOV
    distance_scale: float = 1.0

    @classmethod
    def named(cls, name: str = DEFAULT_VIEW, azimuth=None, elevation=None, distance=None,
              orbit: bool = False, distance_scale: float = 1.0) -> "View":
        base_azimuth, base_elevation = VIEWS[name]
        return cls(base_azimuth if azimuth is None else float(azimuth),
                   base_elevation if elevation is None else float(elevation),
                   distance, orbit, distance_scale=distance_scale)


def camera_axes(azimuth: np.ndarray, elevation: float) -> np.ndarray:
    """(..., 3, 3) rows right, up, back (towards the camera) for azimuths (...,) in
    degrees. The right vector stays horizontal whatever the elevation, so straight
    above (90) is not degenerate: "up" on the screen is then -Z (the character, facing
    +Z, faces down the picture)."""
    az = np.radians(np.asarray(azimuth, dtype=np.float64))
    el = np.radians(np.clip(elevation, -90.0, 90.0))
    back = np.stack([np.sin(az) * np.cos(el), np.broadcast_to(np.sin(el), az.shape),
                     np.cos(az) * np.cos(el)], axis=-1)
    right = np.stack([np.cos(az), np.zeros_like(az), -np.sin(az)], axis=-1)
    up = np.cross(back, right)
    return np.stack([right, up, back], axis=-2)


def pose_matrix(axes: np.ndarray, target: np.ndarray, distance: float) -> np.ndarray:
    """(..., 4, 4) camera-to-world poses from axes (..., 3, 3) (rows right, up, back)."""
    axes = np.asarray(axes, dtype=np.float64)
    pose = np.zeros(axes.shape[:-2] + (4, 4))
    pose[..., :3, :3] = np.swapaxes(axes, -1, -2)  # columns: the camera's x, y, z in world
    pose[..., :3, 3] = np.asarray(target) + distance * axes[..., 2, :]
    pose[..., 3, 3] = 1.0
    return pose


def fit_distance(points: np.ndarray, target: np.ndarray, axes: np.ndarray, yfov: float,
                 aspect: float, margin: float = MARGIN) -> float:
    """The smallest distance from ``target`` along axes' back at which every point
    (N, 3) is inside the picture (the module docstring's inequality). axes (A, 3, 3) for
    several directions (a turntable) gives the distance that fits all of them."""
    axes = np.asarray(axes).reshape(-1, 3, 3)
    tan_y = np.tan(yfov / 2) * (1 - 2 * margin)
    tan_x = np.tan(yfov / 2) * aspect * (1 - 2 * margin)
    offsets = np.asarray(points) - target
    local = np.einsum("aij,nj->ani", axes, offsets)  # (A, N, 3): along right, up, back
    needed = local[..., 2] + np.maximum(np.abs(local[..., 0]) / tan_x, np.abs(local[..., 1]) / tan_y)
    return float(max(needed.max(), 1e-6))


def centre_target(points: np.ndarray, target: np.ndarray, axes: np.ndarray, distance: float,
                  yfov: float, aspect: float) -> np.ndarray:
    """Shift ``target`` across the view so the points' picture is centred: the middle of
    their projected extent, moved back to the target's depth."""
    offsets = np.asarray(points) - target
    local = offsets @ axes.T
    depth = np.maximum(distance - local[:, 2], 1e-9)
    screen = local[:, :2] / depth[:, None]  # tangent of the angle off the view axis
    middle = (screen.min(axis=0) + screen.max(axis=0)) / 2
    return target + distance * (middle[0] * axes[0] + middle[1] * axes[1])


@dataclass(frozen=True)
class Shot:
    """The cameras of a whole render: poses (F, 4, 4), one per frame, and the shared
    lens and clip planes. ``part`` slices frames for parallel workers."""

    poses: np.ndarray
    yfov: float
    aspect: float
    znear: float
    zfar: float
    target: np.ndarray
    distance: float

    def part(self, frames: slice) -> "Shot":
        return Shot(self.poses[frames], self.yfov, self.aspect, self.znear, self.zfar,
                    self.target, self.distance)


def frame_points(points: np.ndarray, view: View, frame_count: int, aspect: float) -> Shot:
    """Cameras for ``frame_count`` frames of a clip whose extreme points are ``points``
    (N, 3). A turntable turns a full circle over the frames (a looping video) at one
    distance fitted for every angle, around the middle of the points."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    low, high = points.min(axis=0), points.max(axis=0)
    target = (low + high) / 2
    if view.orbit:
        azimuths = view.azimuth + 360.0 * np.arange(frame_count) / max(frame_count, 1)
        sampled = view.azimuth + np.linspace(0.0, 360.0, 73)
        axes = camera_axes(azimuths, view.elevation)
        distance = view.distance or fit_distance(points, target, camera_axes(sampled, view.elevation),
                                                 view.yfov, aspect)
    else:
        axes = camera_axes(view.azimuth, view.elevation)
        distance = view.distance or fit_distance(points, target, axes, view.yfov, aspect)
        if view.distance is None:
            for _ in range(3):  # centring changes the fit a little; a few rounds settle it
                target = centre_target(points, target, axes, distance, view.yfov, aspect)
                distance = fit_distance(points, target, axes, view.yfov, aspect)
        axes = np.broadcast_to(axes, (frame_count, 3, 3))
    if view.distance is None:
        distance *= view.distance_scale
    radius = float(np.linalg.norm(high - low)) / 2 + 1e-6
    znear = max(distance - 3 * radius, distance * 1e-3)
    # Far enough for a floor that runs out of the picture behind the rig.
    zfar = distance + 12 * radius
    return Shot(pose_matrix(axes, target, distance), float(view.yfov), float(aspect), znear,
                zfar, target, distance)


def fibonacci_directions(count: int) -> np.ndarray:
    """(count, 3) unit vectors spread evenly over the sphere."""
    i = np.arange(count) + 0.5
    polar = np.arccos(1 - 2 * i / count)
    azimuth = np.pi * (1 + 5 ** 0.5) * i
    return np.stack([np.cos(azimuth) * np.sin(polar), np.cos(polar),
                     np.sin(azimuth) * np.sin(polar)], axis=-1)


def extreme_points(positions: np.ndarray, directions: np.ndarray,
                   scratch: np.ndarray | None = None) -> np.ndarray:
    """The vertices of positions (F, V, 3) farthest along each direction (D, 3) in each
    frame: (F * D, 3). On them the framing inequality peaks when the directions include
    the view's (see ``view_directions``); other directions cover the rest of the hull.
    scratch: a float32 array of at least D * F * V elements to compute in, reused from
    chunk to chunk (a new 60 MB product per chunk of the cat cost its page faults)."""
    positions = np.asarray(positions)
    frames, vertices, _ = positions.shape
    # One (D, 3) @ (3, F*V) product in float32 (a choice among vertices needs no more),
    # laid out so the argmax runs along contiguous memory: the costly step of planning.
    # The same product into ``scratch`` gives the same bits (the same BLAS call).
    flat = positions.reshape(-1, 3).astype(np.float32)
    size = len(directions) * frames * vertices
    if scratch is None or scratch.size < size:
        scratch = np.empty(size, np.float32)
    reach = scratch.reshape(-1)[:size].reshape(len(directions), frames * vertices)
    np.matmul(directions.astype(np.float32), flat.T, out=reach)
    reach = reach.reshape(len(directions), frames, vertices)
    best = np.argmax(reach, axis=2).T  # (F, D)
    return np.take_along_axis(positions, best[..., None], axis=1).reshape(-1, 3)


def view_directions(view: View, aspect: float, margin: float = MARGIN) -> np.ndarray:
    """Directions along which the framing inequality is linear: back ± right / tan_x and
    back ± up / tan_y, for the view (every few degrees of a turntable), plus an even
    spread over the sphere for the centring and the floor."""
    if view.orbit:
        axes = camera_axes(view.azimuth + np.arange(0.0, 360.0, 10.0), view.elevation)
    else:
        axes = camera_axes(np.array([view.azimuth]), view.elevation)
    tan_y = np.tan(view.yfov / 2) * (1 - 2 * margin)
    tan_x = tan_y * aspect
    right, up, back = axes[:, 0], axes[:, 1], axes[:, 2]
    fitted = np.concatenate([back + right / tan_x, back - right / tan_x,
                             back + up / tan_y, back - up / tan_y])
    axis_aligned = np.concatenate([np.eye(3), -np.eye(3)])
    directions = np.concatenate([fitted, axis_aligned, fibonacci_directions(32)])
    return directions / np.linalg.norm(directions, axis=1, keepdims=True)
