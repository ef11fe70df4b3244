"""What ``skincli inspect`` reports, as plain data: the skeleton tree, the clips, mesh
and weight statistics. Pure functions of a Rig; printing is the command's job."""

from __future__ import annotations

import numpy as np

from .timeline import output_rate

from .model import INTERPOLATION_NAMES
from .rig import Rig

_MODE_NAMES = {code: name for name, code in INTERPOLATION_NAMES.items()}


def joint_positions(rig: Rig) -> np.ndarray:
    """(J, 3) where each joint sits in the bind pose: from the skin's inverse bind
    matrices where a bone uses the joint, otherwise from the rest pose."""
    positions = rig.rest_pose().translations.copy()
    if rig.skin is not None:
        bind = np.linalg.inv(rig.skin.inverse_bind)
        positions[rig.skin.joints] = bind[:, :3, 3]
    return positions


def skeleton_report(rig: Rig) -> dict:
    s = rig.skeleton
    positions = joint_positions(rig)
    depth = np.zeros(s.joint_count, int)
    for level_index, level in enumerate(s.depth_levels):
        depth[level] = level_index
    joints = [{"index": j, "name": s.names[j], "parent": int(s.parents[j]),
               "depth": int(depth[j]), "position": positions[j].round(6).tolist()}
              for j in range(s.joint_count)]
    return {"joint_count": s.joint_count, "roots": int(np.sum(s.parents < 0)),
            "depth": len(s.depth_levels), "joints": joints}


def animation_report(rig: Rig) -> dict:
    clips = []
    for index, clip in enumerate(rig.animations):
        modes = sorted({_MODE_NAMES[int(m)] for m in np.unique(clip.interpolation)})
        moving = clip.animated_joints()
        clips.append({"index": index, "name": clip.name, "frames": clip.frame_count,
                      "fps": round(float(clip.fps), 6),
                      "output_fps": round(float(output_rate(clip.fps)), 6), "start": clip.start,
                      "duration": round(clip.duration, 6), "interpolation": modes,
                      "animated_joints": [rig.skeleton.names[j] for j in moving],
                      "animated_morph_targets": _animated_targets(rig, clip)})
    return {"clip_count": len(clips), "clips": clips}


def _animated_targets(rig: Rig, clip) -> list[str]:
    """Names of the morph targets whose weight changes during the clip."""
    if clip.morph_weights is None or rig.mesh is None or rig.mesh.morphs is None:
        return []
    changing = np.ptp(clip.morph_weights, axis=0) > 0
    if clip.morph_tangents is not None:  # cubic curves may bend between equal keys
        changing |= np.any(clip.morph_tangents[0] != 0, axis=0) | np.any(clip.morph_tangents[1] != 0, axis=0)
    return [rig.mesh.morphs.names[m] for m in np.flatnonzero(changing)]


def mesh_report(rig: Rig) -> dict:
    if rig.mesh is None:
        return {"present": False}
    import trimesh

    mesh = rig.mesh
    shape = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False, validate=False)
    low, high = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    watertight = bool(shape.is_watertight)
    # A closed but flat surface has volume 0, and trimesh divides by it for the centre of
    # mass it computes alongside: numpy's warning would be all the user sees of that.
    with np.errstate(divide="ignore", invalid="ignore"):
        volume = round(float(shape.volume), 9) if watertight else None
    return {"present": True, "vertices": mesh.vertex_count, "triangles": len(mesh.faces),
            "bounding_box": {"min": low.round(6).tolist(), "max": high.round(6).tolist(),
                             "size": (high - low).round(6).tolist()},
            "watertight": watertight, "winding_consistent": bool(shape.is_winding_consistent),
            "components": int(shape.body_count),
            "volume": volume,
            "materials": len(mesh.groups), "textured": any(g.texture is not None for g in mesh.groups),
            "morph_targets": _morph_report(mesh.morphs)}


def _morph_report(morphs) -> list[dict]:
    """Each morph target's name, default weight and how many vertices it moves."""
    if morphs is None:
        return []
    moved = np.any(morphs.positions != 0, axis=2)
    if morphs.normals is not None:
        moved |= np.any(morphs.normals != 0, axis=2)
    return [{"name": name, "default_weight": float(morphs.defaults[m]),
             "vertices_moved": int(moved[m].sum())} for m, name in enumerate(morphs.names)]


def weights_report(rig: Rig) -> dict:
    if rig.skin is None:
        return {"present": False}
    skin, names = rig.skin, rig.skeleton.names
    nonzero = skin.weights > 0
    influences = nonzero.sum(axis=1)
    histogram = np.bincount(influences, minlength=skin.influence_count + 1)
    vertex_joint = skin.joints[skin.indices]
    per_joint = np.zeros(rig.skeleton.joint_count, int)
    # A vertex counts once per joint even if two of its slots name that joint.
    for joint in range(rig.skeleton.joint_count):
        per_joint[joint] = int(np.any((vertex_joint == joint) & nonzero, axis=1).sum())
    dominant = vertex_joint[np.arange(len(skin.weights)), np.argmax(skin.weights, axis=1)]
    bound = set(skin.joints.tolist())
    sums = skin.weights.sum(axis=1)
    renormalized = [f.as_dict() for f in rig.findings if f.code == "ACCESSOR_WEIGHTS_NON_NORMALIZED"]
    return {"present": True, "vertices": len(skin.weights), "slots": skin.influence_count,
            "bones": skin.bone_count,
            "influences_histogram": {str(k): int(n) for k, n in enumerate(histogram) if n},
            "max_influences": int(influences.max(initial=0)),
            "worst_sum_deviation": float(np.abs(sums - 1.0).max(initial=0.0)),
            "renormalized_on_load": renormalized,
            "joints_without_weight": [names[j] for j in range(len(names))
                                      if j in bound and per_joint[j] == 0],
            "vertices_per_joint": {names[j]: int(per_joint[j]) for j in range(len(names)) if j in bound},
            "dominant_vertices_per_joint": {names[j]: int(n) for j, n in
                                            enumerate(np.bincount(dominant, minlength=len(names))) if n}}


def file_report(rig: Rig) -> dict:
    """What the file declares about itself (Rig.metadata: format, creator, unit, axes,
    frame rate, ...); empty for formats that declare nothing. Coordinates are never
    converted, so this says what the numbers mean."""
    return dict(rig.metadata)


REPORTS = {"file": file_report, "skeleton": skeleton_report, "animation": animation_report,
           "mesh": mesh_report, "weights": weights_report}
