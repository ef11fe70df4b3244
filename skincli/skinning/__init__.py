"""Skinning: bind-pose vertices and bone matrices -> deformed vertices, by one of three
methods side by side, each a pure function of arrays:

- ``lbs``: linear blend skinning (``lbs.linear_blend``; compiled kernel in
  ``skincli.kernels``);
- ``dqs``: dual quaternion skinning (``dqs.dual_quaternion_blend``);
- ``cor``: optimized centres of rotation (``cor.center_of_rotation_skin``, centres from
  ``cor.optimized_centers``).

``Deformer`` prepares one of them for a mesh and skin (influence limit, centres, morph
targets) and is then called per chunk of frames with bone matrices
(``pose.skinning_matrices``). ``deform`` is the one-call form.
"""

from __future__ import annotations

import numpy as np

from ..model import Mesh, Pose, Skin
from ..pose import skinning_matrices
from .deformer import METHODS, Deformer
from .lbs import limit_influences, linear_blend, normalize_weights

__all__ = ["METHODS", "Deformer", "deform", "limit_influences", "linear_blend", "normalize_weights"]


def deform(mesh: Mesh, skin: Skin, pose: Pose, method: str = "lbs",
           max_influences: int | None = None, with_normals: bool = True, morph_weights=None):
    """Skin ``mesh`` with ``skin`` in ``pose`` by ``method``: positions (..., V, 3) and
    normals (..., V, 3) or None. For many calls on one mesh, keep a ``Deformer``."""
    frames = int(np.prod(np.shape(pose.matrices)[:-3], dtype=np.int64))
    deformer = Deformer(mesh, skin, method, max_influences, frames)
    return deformer(skinning_matrices(pose, skin), morph_weights, with_normals)
