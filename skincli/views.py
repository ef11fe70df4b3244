"""Views of a rig beyond its shaded mesh, each a ``render.Style``: the skin weights (one
joint's on a perceptual colour map, each vertex's strongest joint, the number of joints
per vertex), the change of surface area (``distortion``), and the styles of ``render``'s
modes. Pure functions of a rig and the picture's size; drawing is the renderer's.

Weight and area colours are drawn unlit, so a pixel shows exactly the map's colour where
the surface faces the camera; ``FACING_SHADE`` darkens what turns away, so the shape
still reads.
"""

from __future__ import annotations

import numpy as np

from .colormap import (DIVERGING, categorical, colorbar, distinct_labels, dominant_joints,
                       influence_counts, legend, sequential, touching_labels)
from .distortion import TITLE, AreaColors, scale_labels
from .errors import SkincliError
from .render.look import BONE_COLOR, Style
from .skinning import limit_influences

# How much surfaces turned away from the camera darken (render.facing_shaded).
FACING_SHADE = 0.55
# Bones over the many-coloured dominant-joint view: charcoal reads on every hue.
DARK_BONES = (0.16, 0.17, 0.2)


def render_style(rig, mode: str, skeleton: bool, max_influences, size, background) -> Style:
    """The Style of ``skincli render --mode MODE``: skin, bind and skeleton draw the
    materials (lit), weights each vertex's strongest joint (lit), distortion the change
    of area (unlit, with its colour bar)."""
    if mode == "weights":
        return Style(skeleton=skeleton, vertex_colors=dominant_colors(rig, max_influences))
    if mode == "distortion":
        return distortion_style(rig, size, background, skeleton)
    return Style(skeleton=skeleton)


def distortion_style(rig, size, background, skeleton: bool = False, with_bar: bool = True) -> Style:
    """Each vertex in the colour of its change of area against the rest mesh (blue
    shrinks, white unchanged, red grows), unlit, with the colour bar at the right."""
    if rig.mesh is None:
        raise SkincliError("has no mesh to show distortion on", rig.source, code="NO_MESH")
    colors = AreaColors(rig.mesh.vertices, rig.mesh.faces)
    if not with_bar:
        return Style(skeleton=skeleton, vertex_colors=colors, lit=False, facing_shade=FACING_SHADE)
    bar = colorbar(size, TITLE, DIVERGING, scale_labels(), background=background)
    return Style(skeleton=skeleton, vertex_colors=colors, lit=False, facing_shade=FACING_SHADE,
                 overlays=(bar,), reserve_right=size[0] - bar.box[1].start)


def weights_style(rig, view: str, bone, max_influences, size, background,
                  skeleton: bool | None = None, flat: bool = False) -> Style:
    """The Style of ``skincli weights``: view "bone" (``bone``'s weight on viridis, with
    a colour bar naming it), "dominant" (each vertex's strongest joint, skeleton drawn
    by default, in charcoal) or "influences" (joints per vertex, with a legend)."""
    if rig.mesh is None or rig.skin is None:
        raise SkincliError("has no skinned mesh to show weights on", rig.source, code="NO_MESH")
    shade = 0.0 if flat else FACING_SHADE
    draw_skeleton = view == "dominant" if skeleton is None else skeleton
    bones = DARK_BONES if view == "dominant" else BONE_COLOR
    if view == "dominant":
        return Style(skeleton=draw_skeleton, vertex_colors=dominant_colors(rig, max_influences),
                     lit=False, facing_shade=shade, bone_color=bones)
    if view == "bone":
        joint = rig.skeleton.index(bone, rig.source)
        colors = sequential(rig.skin.joint_weights(joint))
        key = colorbar(size, f"{rig.skeleton.names[joint]} weight", background=background)
    else:
        colors, key = influence_view(rig, max_influences, size, background)
    return Style(skeleton=draw_skeleton, vertex_colors=colors, lit=False, facing_shade=shade,
                 overlays=(key,), reserve_right=size[0] - key.box[1].start, bone_color=bones)


def influence_view(rig, max_influences, size, background):
    """(V, 3) colours by the number of joints moving each vertex, and their legend."""
    _, kept = limit_influences(rig.skin.indices, rig.skin.weights, max_influences)
    counts = influence_counts(kept)
    most = max(int(counts.max(initial=1)), 1)
    levels = np.arange(1, most + 1)
    shades = sequential((levels - 1) / max(most - 1, 1))
    colors = shades[np.clip(counts, 1, most) - 1]
    entries = [(f"{n}  ({np.count_nonzero(counts == n)} vertices)", shades[n - 1]) for n in levels]
    return colors, legend(size, "influences", entries, background=background)


def dominant_colors(rig, max_influences: int | None = None) -> np.ndarray:
    """(V, 3) each vertex in the palette colour of its strongest joint; joints whose
    regions touch get different colours."""
    if rig.mesh is None or rig.skin is None:
        raise SkincliError("has no skinned mesh", rig.source, code="NO_MESH")
    skin = rig.skin
    indices, weights = limit_influences(skin.indices, skin.weights, max_influences)
    joints = dominant_joints(indices, weights, skin.joints)
    labels = distinct_labels(rig.skeleton.joint_count, touching_labels(joints, rig.mesh.faces))
    return categorical(labels[joints])
