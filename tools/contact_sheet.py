"""Put PNG frames side by side into one picture: ``contact_sheet.py OUT.png IN.png ...``
(a row; ``--columns N`` wraps it into rows of N). Used for the pictures in docs/."""

import argparse

import numpy as np
from PIL import Image


def sheet(images: list[np.ndarray], columns: int, gap: int = 4, background=(236, 238, 240)) -> np.ndarray:
    """(H, W, 3) uint8 of equally sized pictures in rows of ``columns``, ``gap`` pixels apart."""
    height, width = images[0].shape[:2]
    rows = -(-len(images) // columns)
    out = np.empty((rows * height + (rows - 1) * gap, columns * width + (columns - 1) * gap, 3), np.uint8)
    out[:] = background
    for k, image in enumerate(images):
        r, c = divmod(k, columns)
        out[
            r * (height + gap) : r * (height + gap) + height, c * (width + gap) : c * (width + gap) + width
        ] = image[..., :3]
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("output")
    parser.add_argument("inputs", nargs="+")
    parser.add_argument("--columns", type=int)
    args = parser.parse_args(argv)
    images = [np.asarray(Image.open(path).convert("RGB")) for path in args.inputs]
    Image.fromarray(sheet(images, args.columns or len(images))).save(args.output, optimize=True)


if __name__ == "__main__":
    main()
