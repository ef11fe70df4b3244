"""skincli's native rig files: a folder holding a Wavefront OBJ mesh, a ``.skel``
skeleton, ``.anim`` clips and a ``.weights`` skin. All are line-based text with ``#``
comments and a version line; docs/formats.md describes each with an example.

A skeleton line gives a joint's inverse bind pose, as skinning uses it; the rest pose
relative to the parent, which the rig model keeps, is derived from those here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import quat, validate
from ..errors import Findings, SkincliError
from ..pose import local_matrices
from ..model import INTERPOLATION_NAMES, Clip, Skeleton, Skin
from ..rig import Rig
from .obj import read_obj, write_obj
from .text import Lines, atomic_write_text, format_numbers

SKELETON_VERSION = "skincli-skeleton 1"
ANIMATION_VERSION = "skincli-animation 1"
WEIGHTS_VERSION = "skincli-weights 1"
# Declared counts above these are refused before anything is allocated.
MAX_JOINTS = 65536
MAX_FRAMES = 10_000_000
MAX_VERTICES = 50_000_000
MAX_INFLUENCES = 64


# ---------------------------------------------------------------- skeleton


def read_skeleton(path, findings: Findings | None = None):
    """-> (Skeleton, inverse_bind (J, 4, 4)). A file that lists every parent before its
    children keeps its order; any other is reordered depth first, with a note naming
    the order that the weights' joint indices and the clips' frame lines then follow."""
    lines = Lines.open(path, SKELETON_VERSION)
    count = lines.header_int("joints", MAX_JOINTS)
    if count == 0:
        raise lines.error(lines.line_no, "the skeleton declares no joints", "SKELETON_EMPTY")
    names, parent_names, values, where = [], [], [], []
    for _ in range(count):
        line_no, fields = lines.next_fields(f"joint {len(names)}")
        _check_joint_line(lines, line_no, fields, names)
        names.append(fields[1])
        parent_names.append(fields[2])
        values.append(lines.floats(line_no, fields[3:]))
        where.append(line_no)
    lines.expect_end()
    parents = [_parent_index(lines, name, parent, names, line_no)
               for name, parent, line_no in zip(names, parent_names, where)]
    order = validate.parents_first(parents, names, lines.path, None, "SKELETON_CYCLE")
    if any(parent >= j for j, parent in enumerate(parents)):
        _note_reordered(findings, lines.path, [names[j] for j in order])
    else:
        order = list(range(count))  # parents first already: the written order is kept
    names = [names[j] for j in order]
    remap = np.empty(len(order), np.int32)
    remap[order] = np.arange(len(order))
    parents = np.array([-1 if parents[j] < 0 else remap[parents[j]] for j in order], np.int32)
    rows = [values[j] for j in order]
    inverse_bind = _inverse_bind_matrices(rows, names, [where[j] for j in order], lines, findings)
    return skeleton_from_inverse_bind(names, parents, inverse_bind), inverse_bind


def _check_joint_line(lines: "Lines", line_no: int, fields: list[str], names: list[str]) -> None:
    if fields[0] != "joint" or len(fields) not in (10, 13):
        raise lines.error(line_no, "expected 'joint NAME PARENT tx ty tz qx qy qz qw "
                          "[sx sy sz]'", "SKELETON_SYNTAX")
    if fields[1] == "-":
        raise lines.error(line_no, "a joint cannot be named '-': it marks a root's parent",
                          "SKELETON_RESERVED_NAME")
    if fields[1] in names:
        raise lines.error(line_no, f"joint {fields[1]!r} declared twice", "SKELETON_DUPLICATE_JOINT")


def _parent_index(lines: "Lines", name: str, parent: str, names: list[str], line_no: int) -> int:
    if parent == "-":
        return -1
    if parent not in names:
        raise lines.error(line_no, f"joint {name!r}: unknown parent {parent!r}",
                          "SKELETON_UNKNOWN_PARENT")
    return names.index(parent)


def _note_reordered(findings: Findings | None, path: str, order: list[str]) -> None:
    if findings is None:
        return
    shown = ", ".join(order[:12]) + (f", ... ({len(order)} joints)" if len(order) > 12 else "")
    findings.note("SKELETON_REORDERED", "joints are not listed parents first, so they are "
                  f"reordered depth first: {shown}; the .weights joint indices and the .anim "
                  "frame lines follow this order", file=path)


def _inverse_bind_matrices(rows, names, where, lines: "Lines", findings) -> np.ndarray:
    line = lambda j: f"line {where[j]}"  # noqa: E731
    translations = np.array([r[:3] for r in rows]).reshape(-1, 3)
    rotations = validate.unit_quaternions(np.array([r[3:7] for r in rows]).reshape(-1, 4),
                                          lines.path, findings, line,
                                          what="inverse bind pose rotation",
                                          name=lambda j: f"joint {names[j]!r}")
    scales = None
    if any(len(r) == 10 for r in rows):
        scales = np.array([r[7:10] if len(r) == 10 else [1.0, 1.0, 1.0] for r in rows])
    return validate.inverse_bind_matrices(local_matrices(translations, rotations, scales),
                                          lines.path, line)


def skeleton_from_inverse_bind(names, parents, inverse_bind) -> Skeleton:
    """The rest pose (local to each parent) whose global transforms invert ``inverse_bind``."""
    bind = np.linalg.inv(inverse_bind)
    parent_bind = np.where((parents >= 0)[:, None, None], bind[np.maximum(parents, 0)], np.eye(4))
    local = np.linalg.inv(parent_bind) @ bind
    translations = local[:, :3, 3].copy()
    linear = local[:, :3, :3]
    scales = np.linalg.norm(linear, axis=1)
    rotations = quat.from_matrix(linear / scales[:, None, :])
    has_scale = not np.allclose(scales, 1.0, atol=1e-9)
    return Skeleton(list(names), parents, translations, rotations, scales if has_scale else None)


def write_skeleton(path, skeleton: Skeleton, inverse_bind: np.ndarray) -> None:
    out = [SKELETON_VERSION,
           "# joint NAME PARENT  inverse bind pose: tx ty tz  qx qy qz qw",
           "# PARENT is '-' for a root; quaternions are (x, y, z, w); Y is up.",
           f"joints {skeleton.joint_count}"]
    translations = inverse_bind[:, :3, 3]
    linear = inverse_bind[:, :3, :3]
    scales = np.linalg.norm(linear, axis=1)  # B^-1 = T R S: column j of R S is R_j s_j
    scaled = not np.allclose(scales, 1.0, rtol=0, atol=1e-12)
    rotations = quat.from_matrix(linear / scales[:, None, :] if scaled else linear)
    for j, name in enumerate(skeleton.names):
        parent = "-" if skeleton.parents[j] < 0 else skeleton.names[skeleton.parents[j]]
        scale = f" {format_numbers(scales[j])}" if scaled else ""
        out.append(f"joint {name} {parent} {format_numbers(translations[j])} "
                   f"{format_numbers(rotations[j])}{scale}")
    atomic_write_text(path, "\n".join(out) + "\n")


# ---------------------------------------------------------------- animation


def read_animations(path, skeleton: Skeleton, findings: Findings | None = None,
                    taken: dict[str, str] | None = None) -> list[Clip]:
    """Every clip of a ``.anim`` file; each frame lists every joint by name. ``taken``:
    clip name -> where it was defined, for the clips of files read before (a name may
    be used once in a rig); this file's clips are added to it."""
    lines = Lines.open(path, ANIMATION_VERSION)
    taken = {} if taken is None else taken
    clips = []
    while not lines.at_end():
        clip_line = lines.rows[lines.position][0]
        clip = _read_clip(lines, skeleton, findings)
        if clip.name in taken:
            raise lines.error(clip_line, f"clip {clip.name!r} is defined twice (first at "
                              f"{taken[clip.name]})", "ANIMATION_DUPLICATE_NAME")
        taken[clip.name] = f"{Path(path).name} line {clip_line}"
        clips.append(clip)
    if not clips:
        raise lines.error(None, "no clip in file", "ANIMATION_EMPTY")
    return clips


def _read_clip(lines: "Lines", skeleton: Skeleton, findings: Findings | None) -> Clip:
    name = lines.header_word("clip")
    fps = lines.header_float("fps")
    if not fps > 0:
        raise lines.error(lines.line_no, f"clip {name!r}: fps must be positive", "ANIMATION_FPS")
    frames = lines.header_int("frames", MAX_FRAMES)
    frames_line = lines.line_no
    mode = lines.header_word("interpolation").lower()
    if mode not in ("linear", "step"):
        raise lines.error(lines.line_no, f"unknown interpolation {mode!r} (linear or step)",
                          "ANIMATION_SAMPLER_INVALID_INTERPOLATION")
    J = skeleton.joint_count
    if frames < 1:
        raise lines.error(frames_line, f"clip {name!r} has no frames", "ANIMATION_EMPTY")
    # A count the file's lines cannot hold fails within them: room for those is enough.
    capacity = min(frames, (len(lines.rows) - lines.position) // (J + 1) + 1)
    values = np.empty((capacity, J, 7))
    line_numbers = np.empty((capacity, J), np.int64)
    for f in range(frames):
        line_no, fields = lines.next_fields(f"clip {name!r} frame {f}")
        if fields != ["frame", str(f)]:
            raise lines.error(line_no, f"clip {name!r}: expected 'frame {f}'", "ANIMATION_SYNTAX")
        for j, joint in enumerate(skeleton.names):
            line_no, fields = lines.next_fields(f"clip {name!r} frame {f} joint {joint!r}")
            if fields[0] == "frame" or fields[0] == "clip":
                raise lines.error(line_no, f"clip {name!r} frame {f} lists {j} joints, the "
                                  f"skeleton has {J}", "ANIMATION_JOINT_COUNT_MISMATCH")
            if fields[0] != joint:
                raise lines.error(line_no, f"clip {name!r} frame {f}: expected joint {joint!r}, "
                                  f"found {fields[0]!r} (joints in skeleton order)",
                                  "ANIMATION_JOINT_MISMATCH")
            if len(fields) != 8:
                raise lines.error(line_no, f"joint {joint!r}: expected 7 numbers "
                                  "(tx ty tz qx qy qz qw)", "ANIMATION_SYNTAX")
            values[f, j] = lines.floats(line_no, fields[1:])
            line_numbers[f, j] = line_no
    if not lines.at_end() and lines.rows[lines.position][1][0] in skeleton.names:
        line_no, fields = lines.rows[lines.position]
        raise lines.error(line_no, f"clip {name!r} frame {frames - 1}: joint {fields[0]!r} "
                          f"after the skeleton's {J} joints", "ANIMATION_JOINT_COUNT_MISMATCH")
    line_of_key = lambda k: f"line {line_numbers.flat[k]}"  # noqa: E731
    validate.finite(values[..., :3].reshape(-1, 3), lines.path, line_of_key, "key translation")
    rotations = validate.unit_quaternions(
        values[..., 3:], lines.path, findings, line_of_key,
        what="key rotation", name=lambda k: f"clip {name!r} frame {k // J} joint "
        f"{skeleton.names[k % J]!r}")
    interpolation = np.full((J, 3), INTERPOLATION_NAMES[mode], np.uint8)
    # A .anim holds no scale: each joint keeps the scale of its rest pose (the .skel's).
    scales = None if skeleton.rest_scales is None else np.repeat(
        skeleton.rest_scales[None], frames, 0)
    return Clip(name, np.arange(frames) / fps, values[..., :3].copy(), rotations, scales, fps,
                interpolation)


def write_animations(path, skeleton: Skeleton, clips: list[Clip]) -> None:
    out = [ANIMATION_VERSION,
           "# Local joint transforms relative to the parent, one block per key frame:",
           "# JOINT tx ty tz qx qy qz qw   (every joint, in skeleton order)"]
    for clip in clips:
        mode = "step" if np.all(clip.interpolation == 1) else "linear"
        out += ["", f"clip {clip.name}", f"fps {clip.fps:g}", f"frames {clip.frame_count}",
                f"interpolation {mode}"]
        for f in range(clip.frame_count):
            out.append(f"frame {f}")
            for j, joint in enumerate(skeleton.names):
                out.append(f"{joint} {format_numbers(clip.translations[f, j])} "
                           f"{format_numbers(clip.rotations[f, j])}")
    atomic_write_text(path, "\n".join(out) + "\n")


# ---------------------------------------------------------------- weights


def read_weights(path, joint_count: int, findings: Findings | None = None):
    """-> (indices (V, K) int32, weights (V, K) float64), rows renormalized to sum 1."""
    lines = Lines.open(path, WEIGHTS_VERSION)
    vertices = lines.header_int("vertices", MAX_VERTICES)
    influences = lines.header_int("influences", MAX_INFLUENCES)
    if vertices < 1 or influences < 1:
        raise lines.error(lines.line_no, "vertices and influences must be at least 1",
                          "FILE_SYNTAX")
    start = lines.position
    table = lines.number_table(vertices, 2 * influences, "vertex")
    line_of = [number for number, _ in lines.rows[start:start + vertices]]
    return validate.skin_weights(table[:, 0::2], table[:, 1::2], joint_count, lines.path,
                                 findings, place=lambda v: f"line {line_of[v]}, vertex {v}")


def write_weights(path, skin: Skin) -> None:
    out = [WEIGHTS_VERSION,
           "# One line per vertex, in the mesh's vertex order: JOINT WEIGHT pairs,",
           "# joints by skeleton index; weights sum to 1.",
           f"vertices {len(skin.indices)}", f"influences {skin.influence_count}"]
    pairs = np.empty((len(skin.indices), 2 * skin.influence_count), dtype=object)
    pairs[:, 0::2] = skin.indices.astype(str)
    pairs[:, 1::2] = np.vectorize(lambda w: f"{w:.8g}", otypes=[object])(skin.weights)
    out += [" ".join(row) for row in pairs]
    atomic_write_text(path, "\n".join(out) + "\n")


# ---------------------------------------------------------------- rig folders


def find_rig_files(folder: Path) -> dict:
    folder = Path(folder)

    def one(pattern, required=True):
        found = sorted(folder.glob(pattern))
        if len(found) > 1:
            raise SkincliError(f"several {pattern} files in a rig folder: "
                               + ", ".join(p.name for p in found), folder, code="RIG_AMBIGUOUS")
        if not found and required:
            raise SkincliError(f"rig folder has no {pattern} file", folder, code="RIG_INCOMPLETE")
        return found[0] if found else None

    return {"mesh": one("*.obj", required=False), "skeleton": one("*.skel"),
            "weights": one("*.weights", required=False),
            "animations": sorted(folder.glob("*.anim"))}


def load_rig(folder=None, *, mesh=None, skeleton=None, animations=(), weights=None) -> Rig:
    """A rig from a folder, or from files named one by one (those override the folder's)."""
    files = find_rig_files(Path(folder)) if folder is not None else {"animations": []}
    skeleton_path = skeleton or files.get("skeleton")
    if skeleton_path is None:
        raise SkincliError("a skeleton file (.skel) is needed", folder, code="RIG_INCOMPLETE")
    findings = Findings()
    with validate.keep_warnings(findings):
        skel, inverse_bind = read_skeleton(skeleton_path, findings)
        clips, taken = [], {}
        for anim_path in (list(animations) or files["animations"]):
            clips += read_animations(anim_path, skel, findings, taken)
        mesh_path = mesh or files.get("mesh")
        weights_path = weights or files.get("weights")
        if folder is not None:
            _note_missing(findings, folder, bool(clips), mesh_path, weights_path)
        rig_mesh = rig_skin = None
        if mesh_path is not None:
            rig_mesh = read_obj(mesh_path)
        if weights_path is not None:
            if rig_mesh is None:
                raise SkincliError("weights given without a mesh (.obj)", weights_path,
                                   code="RIG_INCOMPLETE")
            indices, w = read_weights(weights_path, skel.joint_count, findings)
            if len(indices) != rig_mesh.vertex_count:
                raise SkincliError(f"{len(indices)} vertices' weights for a mesh of "
                                   f"{rig_mesh.vertex_count} vertices ({Path(mesh_path).name})",
                                   weights_path, code="SKIN_VERTEX_COUNT_MISMATCH")
            rig_skin = Skin(indices, w, np.arange(skel.joint_count, dtype=np.int32), inverse_bind)
        name = Path(folder).name if folder is not None else Path(skeleton_path).stem
        return Rig(skel, clips, rig_mesh, rig_skin, name, str(folder or skeleton_path),
                   findings.items, checked=True)


def _note_missing(findings: Findings, folder, has_clips: bool, mesh_path, weights_path) -> None:
    """Notes for the optional files a rig folder lacks: the rig is valid, drawn as said."""
    folder = str(folder)
    if not has_clips:
        findings.note("RIG_NO_ANIMATION", "no .anim file: the rig has no clips, so renders "
                      "show its default pose (the skeleton's rest pose)", file=folder)
    if mesh_path is None:
        findings.note("RIG_NO_MESH", "no .obj file: the rig is a skeleton alone", file=folder)
    elif weights_path is None:
        findings.note("RIG_NO_WEIGHTS", "no .weights file: the mesh has no skin, so it can "
                      "only be drawn as stored (--mode bind)", file=folder)


def save_rig(rig: Rig, folder, name: str | None = None) -> None:
    """Write ``rig`` as a native rig folder: NAME.obj, NAME.skel, NAME.anim, NAME.weights.
    Native skins bind every joint, in skeleton order."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    name = name or rig.name
    skin = rig.skin
    if skin is not None and not np.array_equal(skin.joints, np.arange(rig.skeleton.joint_count)):
        raise SkincliError("native rig files need one bone per joint, in skeleton order")
    inverse_bind = skin.inverse_bind if skin is not None else _rest_inverse_bind(rig)
    write_skeleton(folder / f"{name}.skel", rig.skeleton, inverse_bind)
    if rig.animations:
        write_animations(folder / f"{name}.anim", rig.skeleton, rig.animations)
    if rig.mesh is not None:
        write_obj(folder / f"{name}.obj", rig.mesh)
    if skin is not None:
        write_weights(folder / f"{name}.weights", skin)


def _rest_inverse_bind(rig: Rig) -> np.ndarray:
    return np.linalg.inv(rig.rest_pose().matrices)
