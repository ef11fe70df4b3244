"""One frame's annotations drawn side by side with its picture, to check a data set by
eye (``skincli annotations DIR``): the picture, its depth (near bright, far dark), its
part labels (distinct colours, touching parts apart) and its 2D keypoints over the
picture (filled where visible, rings where hidden, the skeleton's bones between them).

Reads only what ``--annotations`` wrote (camera.json and DIR/%04d.npz) and the picture
camera.json names, so it checks the files a training script will read.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .annotations import CAMERA_FILE, FRAME_FILE
from .colormap import VIRIDIS, caption, categorical, distinct_labels, sequential
from .errors import SkincliError
from .render.compose import label_height

VISIBLE_COLOR = (40, 190, 90)
HIDDEN_COLOR = (240, 130, 30)
BONE_LINE = (40, 40, 48)


def read_annotations(folder, index: int) -> tuple[dict, dict]:
    """(camera.json, frame ``index``'s arrays) of an annotations folder."""
    folder = Path(folder)
    try:
        camera = json.loads((folder / CAMERA_FILE).read_text())
    except FileNotFoundError:
        raise SkincliError(f"has no {CAMERA_FILE}: not an annotations folder (skincli render "
                           "--annotations DIR writes one)", folder, code="NOT_ANNOTATIONS") from None
    except (OSError, ValueError) as error:
        raise SkincliError(f"cannot read {CAMERA_FILE}: {error}", folder, code="NOT_ANNOTATIONS") from None
    if not 0 <= index < camera.get("frames", 0):
        raise SkincliError(f"frame {index} out of range 0..{camera.get('frames', 0) - 1}", folder,
                           code="USAGE")
    with np.load(folder / (FRAME_FILE % index)) as archive:
        return camera, {name: archive[name] for name in archive.files}


def read_picture(folder, camera: dict, index: int) -> np.ndarray:
    """(H, W, 3) uint8: frame ``index`` of the pictures camera.json names (a frame of
    a video, one file of a sequence), cut to the annotated panel of a compare grid."""
    import imageio.v3 as iio

    path = Path(folder) / camera["pictures"]
    if "%" in path.name:
        path = path.with_name(path.name % index)
        image = iio.imread(path)
    elif path.suffix.lower() in (".mp4", ".gif", ".webm"):
        image = iio.imread(path, index=index)
    else:
        image = iio.imread(path)
    image = np.asarray(image)[..., :3]
    panel = camera.get("panel", {"left": 0, "top": 0})
    top, left = panel["top"], panel["left"]
    return np.ascontiguousarray(image[top:top + camera["height"], left:left + camera["width"]])


def depth_picture(depth: np.ndarray, background) -> np.ndarray:
    """Depth on viridis, the nearest surface yellow, the farthest dark blue."""
    image = np.empty(depth.shape + (3,), np.uint8)
    image[...] = background
    covered = np.isfinite(depth)
    if covered.any():
        near, far = depth[covered].min(), depth[covered].max()
        closeness = (far - depth[covered]) / max(far - near, 1e-12)
        image[covered] = np.rint(sequential(closeness, VIRIDIS) * 255)
    return image


def parts_picture(parts: np.ndarray, background) -> np.ndarray:
    """Each label in a palette colour, labels that touch in the picture told apart."""
    image = np.empty(parts.shape + (3,), np.uint8)
    image[...] = background
    covered = parts >= 0
    if covered.any():
        count = int(parts.max()) + 1
        pairs = np.concatenate([np.stack([parts[:, 1:].ravel(), parts[:, :-1].ravel()], 1),
                                np.stack([parts[1:].ravel(), parts[:-1].ravel()], 1)])
        pairs = pairs[(pairs[:, 0] != pairs[:, 1]) & (pairs >= 0).all(axis=1)]
        colours = categorical(distinct_labels(count, np.unique(np.sort(pairs, axis=1), axis=0)))
        image[covered] = np.rint(colours[parts[covered]] * 255)
    return image


def keypoints_picture(picture: np.ndarray, arrays: dict, parents) -> np.ndarray:
    """The picture with the joints drawn: bones between joints in the picture, visible
    joints filled, hidden ones as rings."""
    from PIL import Image, ImageDraw

    image = Image.fromarray(picture)
    draw = ImageDraw.Draw(image)
    points, inside, visible = arrays["joints_2d"], arrays["joints_in_image"], arrays["joints_visible"]
    radius = max(2.0, picture.shape[0] / 160)
    for joint, parent in enumerate(parents):
        if parent >= 0 and inside[joint] and inside[parent]:
            draw.line([tuple(points[parent]), tuple(points[joint])], fill=BONE_LINE,
                      width=max(1, round(radius / 2)))
    for (x, y), shown, hidden in zip(points, visible, inside & ~visible):
        box = (x - radius, y - radius, x + radius, y + radius)
        if shown:
            draw.ellipse(box, fill=VISIBLE_COLOR, outline=BONE_LINE)
        elif hidden:
            draw.ellipse(box, outline=HIDDEN_COLOR, width=max(1, round(radius / 2)))
    return np.asarray(image)


def sheet(folder, index: int = 0) -> np.ndarray:
    """(H + band, 4 W, 3) uint8: picture, depth, parts and keypoints of frame ``index``
    of an annotations folder, each under its caption."""
    camera, arrays = read_annotations(folder, index)
    picture = read_picture(folder, camera, index)
    background = tuple(int(c) for c in picture[0, 0])
    panels = [("picture", picture), ("depth", depth_picture(arrays["depth"], background)),
              ("parts", parts_picture(arrays["parts"], background)),
              ("2D keypoints", keypoints_picture(picture, arrays, camera["parents"]))]
    height, width = picture.shape[:2]
    band = label_height(height)
    white = (1.0, 1.0, 1.0)
    columns = [np.concatenate([caption((width, band), [title], white), image[:, :width]], axis=0)
               for title, image in panels]
    return np.concatenate(columns, axis=1)
