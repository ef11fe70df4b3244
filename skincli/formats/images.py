"""Embedded texture images (glTF, FBX) -> (H, W, 3|4) uint8 pixels, top row first: the
one form the renderer takes, whatever depth and channels the file stored."""

from __future__ import annotations

import numpy as np


def decode_image(encoded: bytes) -> np.ndarray:
    """PNG, JPEG, ... bytes -> (H, W, 3|4) uint8; raises what imageio raises for a bad
    image (callers turn that into a warning: a texture is never worth refusing a rig)."""
    import imageio.v3 as iio

    pixels = np.asarray(iio.imread(encoded))
    if pixels.dtype == np.uint16:
        pixels = (pixels >> 8).astype(np.uint8)
    elif pixels.dtype != np.uint8:
        pixels = np.clip(np.asarray(pixels, float) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    if pixels.shape[-1] in (1, 2):  # grey (+ alpha) -> RGB(A)
        grey = np.repeat(pixels[..., :1], 3, axis=-1)
        pixels = np.concatenate([grey, pixels[..., 1:]], axis=-1)
    return np.ascontiguousarray(pixels[..., :4])
