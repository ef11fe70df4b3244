"""FBX reader (binary 7.x, and ASCII where ufbx reads it) -> Rig, through the ufbx
loader (the optional extra ``skincli[fbx]``).

The model it builds:

- Skeleton: every node of the file (bones, meshes, empties; not ufbx's synthetic scene
  root), parents first, in the file's order where that already puts parents first;
  rest pose = each node's local transform as ufbx resolves FBX's translation, rotation
  and scaling offsets and pivots, pre/post rotation and rotation order into one T R S
  (``inherit_mode_handling=COMPENSATE`` folds "ignore parent scale" inheritance into
  ordinary inheritance). A repeated name gets ".<node index>" appended.
- Clips: one per animation stack that keys anything (a stack whose curves hold no key,
  such as Mixamo's "Take 001", is left out and listed in ``Rig.metadata``). Between
  keys the clip reproduces ufbx's evaluation of the curves: see animation.py.
- Mesh and Skin: one Mesh of every mesh node in the file's node order, each mesh's
  control points in file order, never split or duplicated (an FBX vertex is a control
  point): polygons are fanned into triangles; a control point's normal is the mean of
  its corners' normals, its UV that of its first corner. Skinned meshes bind to one
  bone per skin cluster, inverse bind = the cluster's geometry-to-bone matrix (FBX's
  Transform / TransformLink bind pose); any number of influences; control points no
  cluster weighs move with the mesh node. Unskinned meshes move rigidly with their node
  (a weight-1 bone with an identity inverse bind, vertices in node space). Blend shapes
  become ``Mesh.morphs`` (full-weight shapes; DeformPercent / 100 the default weight;
  animated DeformPercent fills ``Clip.morph_weights``).
- Materials: DiffuseColor (what Blender's importer reads as base colour) and the
  diffuse texture, embedded or beside the file; ``Mesh.uv`` has v = 0 at the image's
  bottom row, as FBX itself.
- Units and axes are the file's own (Mixamo: centimetres, Y up); ``Rig.metadata`` holds
  what the file declares (format, creator, unit and UnitScaleFactor, axes, fps).

Problems raise :class:`SkincliError` naming the file and the node, mesh or cluster;
ufbx's own warnings (clamped indices, ...) become findings.
"""

from __future__ import annotations

from pathlib import Path

from ... import validate
from ...errors import Findings, SkincliError
from ...rig import Rig
from . import animation, build
from .extract import extract
from .scene import INSTALL_HINT, read_scene

__all__ = ["read_fbx", "INSTALL_HINT"]


def read_fbx(path) -> Rig:
    """Read an ``.fbx`` file; see the module docstring for the model."""
    path = Path(path)
    findings = Findings(str(path))

    def copy_out(ufbx, scene, access):
        return extract(ufbx, scene, access, path.parent, animation.samples_per_interval)

    try:
        record = read_scene(path, copy_out)
        with validate.keep_warnings(findings):
            # Values come from the C library, not decoded here: the Rig is checked once
            # as it is built (validate.check_rig), which is the reader's validation.
            return _rig(record, path, findings)
    except (KeyError, TypeError, ValueError, IndexError, OverflowError) as error:
        # A last net for structure no explicit check foresaw: still one line, never a trace.
        raise SkincliError(f"malformed FBX ({type(error).__name__}: {error})", path,
                           code="FBX_MALFORMED") from error


def _rig(record, path: Path, findings: Findings) -> Rig:
    file = str(path)
    for warning in record.warnings:
        findings.warn("FBX_LOADER_WARNING", f"ufbx: {warning}")
    skeleton, joint_of = build.skeleton(record.nodes, file)
    mesh, skin = build.mesh_and_skin(record.meshes, joint_of, file, findings)
    morphs = animation.morph_channels(record.meshes)
    clips = [animation.build_clip(stack, skeleton, joint_of, record.fps, morphs, file, findings)
             for stack in record.stacks if stack.keyed]
    _unique_clip_names(clips)
    metadata = dict(record.metadata)
    metadata["animation_stacks"] = [s.name for s in record.stacks]
    metadata["empty_animation_stacks"] = [s.name for s in record.stacks if not s.keyed]
    if clips:
        metadata["curve_samples_per_key_interval"] = min(
            s.samples_per_interval for s in record.stacks if s.keyed)
    return Rig(skeleton, clips, mesh, skin, path.stem, file, findings.items, metadata)


def _unique_clip_names(clips) -> None:
    seen = set()
    for i, clip in enumerate(clips):
        if clip.name in seen:
            clip.name = f"{clip.name}.{i}"
        seen.add(clip.name)
