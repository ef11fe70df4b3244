"""glTF materials -> skincli's MeshGroup colour, texture and name.

Only what skincli draws is read: ``pbrMetallicRoughness.baseColorFactor`` (RGBA, default
white), ``doubleSided`` (default false: back faces culled; a primitive without a material
is single-sided too, glTF's default material) and the image of ``baseColorTexture``,
decoded to (H, W, 3|4) uint8 with its top row first (grey becomes RGB, 16-bit and float
images are scaled to 8 bits). Each texture is decoded once per file. An image that cannot
be read or decoded is not an error: the texture is left out with an IMAGE_UNREADABLE
warning and the base colour is still drawn.
"""

from __future__ import annotations

import numpy as np

from ...errors import SkincliError
from ...model import MeshGroup
from .document import _Document
from ..images import decode_image


def _material_group(doc: _Document, primitive: dict, where: str, textures: dict) -> MeshGroup:
    """The MeshGroup (faces not yet set) of a primitive's material; ``textures`` caches
    decoded textures by index."""
    material_index = doc.reference(primitive, "material", "materials", where, None)
    if material_index is None:
        return MeshGroup(0, 0, double_sided=False)  # glTF's default material is single-sided
    place = f"material {material_index}"
    material = doc.entry("materials", material_index)
    double_sided = doc.field(material, "doubleSided", "bool", place, False)
    pbr = doc.field(material, "pbrMetallicRoughness", "object", place, {})
    color = doc.field(pbr, "baseColorFactor", 4, place, [1.0, 1.0, 1.0, 1.0])
    info = doc.field(pbr, "baseColorTexture", "object", place, None)
    texture = None
    if info is not None:
        texture_index = doc.reference(info, "index", "textures", place)
        if texture_index not in textures:
            textures[texture_index] = _texture(doc, texture_index)
        texture = textures[texture_index]
    name = material.get("name")
    return MeshGroup(0, 0, tuple(float(c) for c in color), texture,
                     name if isinstance(name, str) else "", double_sided)


def _texture(doc: _Document, index: int) -> np.ndarray | None:
    """A texture's image as (H, W, 3|4) uint8, or None with a warning when it cannot be
    read (the base colour is still drawn)."""
    place = f"texture {index}"
    source = doc.reference(doc.entry("textures", index), "source", "images", place, None)
    if source is None:
        return None
    place = f"image {source}"
    image = doc.entry("images", source)
    try:
        view = doc.reference(image, "bufferView", "bufferViews", place, None)
        if view is not None:
            data, offset, length, _ = doc.buffer_view(view)
            encoded = data[offset: offset + length]
        else:
            encoded = doc.read_uri(doc.field(image, "uri", "string", place), place)
        return decode_image(encoded)
    except SkincliError as error:
        doc.findings.warn("IMAGE_UNREADABLE", f"texture not drawn: {error.finding.message}", place)
    except Exception as error:  # imageio raises many kinds for a bad image
        doc.findings.warn("IMAGE_UNREADABLE", f"texture not drawn: cannot decode the image "
                          f"({type(error).__name__})", place)
    return None
