"""Posing: local joint transforms -> global ones (forward kinematics), and the
skinning transforms ``T_j B_j^-1`` of a skin's bones.

    t_G[j] = t_G[p] + q_G[p] ⊗ t_L[j]        q_G[j] = q_G[p] ⊗ q_L[j]       (p = parent)

Vectorized over frames and over the joints of one depth level: the only Python loop
runs over the hierarchy's depth. With scale the (t, q) form no longer closes (a
non-uniform parent scale shears its children), so the global 4x4 matrices are always
composed as G_j = G_p @ L_j and the (t, q) pair is read from them only when there is
no scale.
"""

from __future__ import annotations

import numpy as np

from . import kernels, quat
from .model import Pose, Skeleton, Skin
from .products import matmul


def local_matrices(translations, rotations, scales=None) -> np.ndarray:
    """(..., J, 4, 4) = T R S from translations (..., J, 3), rotations (..., J, 4),
    scales (..., J, 3) or None."""
    translations = np.asarray(translations, dtype=np.float64)
    m = np.zeros(translations.shape[:-1] + (4, 4))
    rotation = quat.to_matrix(rotations)
    m[..., :3, :3] = rotation if scales is None else rotation * np.asarray(scales)[..., None, :]
    m[..., :3, 3] = translations
    m[..., 3, 3] = 1.0
    return m


def global_pose(skeleton: Skeleton, translations, rotations):
    """Forward kinematics on rigid transforms: (..., J, 3), (..., J, 4) local ->
    the same global. Each level's rotations are renormalized so |q_G| = 1 holds
    however deep the chain."""
    global_t = np.array(translations, dtype=np.float64)
    global_q = np.array(rotations, dtype=np.float64)
    for level in skeleton.depth_levels[1:]:
        parent = skeleton.parents[level]
        global_t[..., level, :] = global_t[..., parent, :] + quat.rotate(
            global_q[..., parent, :], global_t[..., level, :])
        global_q[..., level, :] = quat.normalize(
            quat.multiply(global_q[..., parent, :], global_q[..., level, :]))
    return global_t, global_q


def global_matrices(skeleton: Skeleton, local: np.ndarray) -> np.ndarray:
    """Forward kinematics on matrices: (..., J, 4, 4) local -> global, G_j = G_p @ L_j."""
    result = np.array(local, dtype=np.float64)
    for level in skeleton.depth_levels[1:]:
        result[..., level, :, :] = matmul(result[..., skeleton.parents[level], :, :],
                                          result[..., level, :, :])
    return result


def forward_kinematics(skeleton: Skeleton, translations, rotations, scales=None,
                       times=None) -> Pose:
    """Global pose of local transforms; see the module docstring."""
    if scales is None or np.allclose(scales, 1.0):
        # The compiled FK for large batches gives the same bits as global_pose below.
        fast = kernels.forward_kinematics(skeleton.parents, translations, rotations)
        if fast is not None:
            global_t, global_q, matrices = fast
            return Pose(matrices, global_t, global_q, times)
        global_t, global_q = global_pose(skeleton, translations, rotations)
        matrices = local_matrices(global_t, global_q)
    else:
        matrices = global_matrices(skeleton, local_matrices(translations, rotations, scales))
        global_t = matrices[..., :3, 3].copy()
        global_q = quat.from_matrix(_rotation_part(matrices[..., :3, :3]))
    return Pose(matrices, global_t, global_q, times)


def _rotation_part(linear: np.ndarray) -> np.ndarray:
    """The rotation of a rotation-times-scale matrix (polar decomposition by SVD)."""
    u, _, vt = np.linalg.svd(linear)
    # A mirroring scale leaves det(u @ vt) = -1; flip one axis to get a rotation.
    u[..., :, -1] *= np.sign(np.linalg.det(u @ vt))[..., None]
    return u @ vt


def skinning_matrices(pose: Pose, skin: Skin) -> np.ndarray:
    """(..., B, 4, 4) = G[joint of bone] @ inverse_bind[bone]: bind space -> posed space,
    summed in a fixed order (``products.matmul``) so every CPU gets the same bits."""
    return matmul(pose.matrices[..., skin.joints, :, :], skin.inverse_bind)
