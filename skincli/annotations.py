"""Annotations for rendered data sets: with every picture, what is in it.

    annotator = Annotator(rig, plan, ...)                  # once per render
    record = annotator.frame(index, time, pose, positions, normals, joints, face_ids)
    writer = AnnotationWriter("out/annotations", annotator)
    writer.write(record); writer.commit()                  # DIR/0000.npz ..., camera.json, keypoints.json

Per frame ``DIR/%04d.npz`` holds the camera (``world_to_camera``), the joints in the
world, in the camera and in the picture, whether each is visible, and four images
aligned with the picture: depth, the silhouette, body parts (the joint with the most
weight at each pixel's surface point) and optionally normals. ``camera.json`` holds the
intrinsics and the conventions (OpenCV's camera, pixel centres at + 0.5: see
``render.labels``); ``keypoints.json`` the joints in COCO's keypoint layout.

Everything here is computed in float64 from the posed mesh and the GL pass that says
which triangle covers each pixel (``render.labels``), so it is the same whatever the
number of processes drawing the frames. The files are written as the pictures are:
into a hidden folder renamed into place at the end (``files``), each archive's bytes
fixed by its arrays alone (no time stamps), so two runs give identical files.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .colormap import dominant_joints
from .errors import SkincliError, match_name
from .files import make_folders, publish_folder, remove_folders, temporary_beside
from .render import labels
from .skinning import limit_influences

CAMERA_FILE = "camera.json"
KEYPOINTS_FILE = "keypoints.json"
FRAME_FILE = "%04d.npz"
# A joint counts as visible while the surface at its pixel is at most this many of its
# radii (how deep it lies under its skin, ``labels.joint_radii``) in front of it.
VISIBLE_RADII = 1.5
# The radius of joints that move no vertex, as a share of the rig's size.
BARE_JOINT_RADIUS = 0.02
# Archive members' fixed time stamp (zip's earliest), so equal arrays give equal bytes.
ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)
CONVENTION = ("OpenCV camera: x right, y down, z forward (into the picture). Pixel (column i, "
              "row j) covers [i, i+1) x [j, j+1), row 0 at the top; its centre is (i + 0.5, "
              "j + 0.5). joints_2d = (K @ joints_camera / z)[:2]; joints_camera = "
              "world_to_camera @ [joints_3d, 1]. depth is the camera z (along the optical "
              "axis, not the distance from the eye), inf where nothing is.")


@dataclass(frozen=True)
class Parts:
    """Named body parts: names (N,) and the part of each joint (J,) (-1: none, its
    pixels then label -1 too)."""

    names: tuple[str, ...]
    of_joint: np.ndarray

    @classmethod
    def read(cls, path, joint_names) -> "Parts":
        """A two-column text file: a joint name and its part's name on each line (``#``
        starts a comment). Joints not listed belong to no part; names follow
        ``Skeleton.index`` (exact, else ignoring case when unambiguous)."""
        path = Path(path)
        try:
            text = path.read_text(encoding="utf-8")
        except (OSError, UnicodeDecodeError) as error:
            raise SkincliError(f"cannot read the parts file: {getattr(error, 'strerror', None) or error}",
                               path, code="PARTS_FILE") from None
        names: list[str] = []
        of_joint = np.full(len(joint_names), -1, dtype=np.int32)
        for number, line in enumerate(text.splitlines(), start=1):
            words = line.split("#", 1)[0].split()
            if not words:
                continue
            if len(words) != 2:
                raise SkincliError(f"expected two columns (joint, part), got {len(words)}",
                                   path, f"line {number}", code="PARTS_FILE")
            try:
                joint = match_name("joint", words[0], list(joint_names))
            except SkincliError as error:
                raise SkincliError(error.finding.message, path, f"line {number}", error.code) from None
            if words[1] not in names:
                names.append(words[1])
            of_joint[joint] = names.index(words[1])
        if not names:
            raise SkincliError("names no parts", path, code="PARTS_FILE")
        return cls(tuple(names), of_joint)


@dataclass
class Record:
    """One frame's annotations: arrays by name (``Annotator.frame``)."""

    index: int
    arrays: dict = field(default_factory=dict)


class Annotator:
    """What a render's annotations need, fixed once: the intrinsics, each face's weights
    (for part labels), each joint's depth under the skin (for visibility).

    size (W, H): the whole picture; rendered (W', H): its drawn part at the left (a
    legend may take the rest). max_influences: the render's influence limit, so the
    parts follow the weights the mesh was skinned with. normals: add camera-space
    normals. parts: named parts (``Parts``) or None for joint indices. mesh: whether the
    mesh is drawn (else depth, mask and parts are empty and joints are never hidden)."""

    def __init__(self, rig, shot, scale: float, size, rendered, max_influences=None,
                 normals: bool = False, parts: Parts | None = None, mesh: bool = True):
        self.rig, self.shot = rig, shot
        self.size, self.rendered = tuple(size), tuple(rendered)
        self.K = labels.intrinsics(shot.yfov, shot.aspect, self.rendered)
        self.normals, self.parts = normals, parts
        self.mesh = mesh and rig.mesh is not None
        self.face_weights = None
        radii = np.full(rig.skeleton.joint_count, BARE_JOINT_RADIUS * scale)
        if self.mesh and rig.skin is not None:
            indices, weights = limit_influences(rig.skin.indices, rig.skin.weights, max_influences)
            vertex_joints = rig.skin.joints[indices]
            # Named parts add up their joints' weights: the labels are then the parts.
            vertex_labels = vertex_joints if parts is None else parts.of_joint[vertex_joints]
            self.face_weights = labels.face_weights(rig.mesh.faces, vertex_labels, weights)
            radii = labels.joint_radii(bind_joint_positions(rig), rig.mesh.vertices,
                                       dominant_joints(indices, weights, rig.skin.joints),
                                       BARE_JOINT_RADIUS * scale)
        self.tolerance = VISIBLE_RADII * radii
        # Arrays every frame carries as they are (the variation drawn for the render).
        self.constants: dict = {}

    @classmethod
    def for_plan(cls, poser, plan, spec) -> "Annotator":
        """The annotator of a render: ``plan``'s camera and picture, ``poser``'s rig and
        influence limit, ``spec`` a ``requests.Annotations``."""
        rig = poser.rig
        parts = None if spec.parts is None else Parts.read(spec.parts, rig.skeleton.names)
        return cls(rig, plan.shot, plan.scale, plan.look.size, plan.render_size,
                   poser.posing.max_influences, "normals" in spec.include, parts,
                   mesh=poser.draws_mesh)

    def frame(self, index: int, time: float, camera_pose, positions, normals, joints,
              face_ids, extra: dict | None = None) -> Record:
        """The annotations of frame ``index`` (at ``time`` s on the clip's axis) seen from
        ``camera_pose`` (pyrender camera-to-world), with the mesh at positions/normals
        (V, 3) (None without a mesh), joints (J, 3) and the GL face pass ``face_ids``
        (H, W') of the drawn part (None without a mesh). extra: arrays added as given
        (the frame's variation)."""
        width, height = self.size
        world_to_camera = labels.world_to_camera(np.asarray(camera_pose, dtype=np.float64))
        joints_camera = labels.transform_points(world_to_camera, joints)
        joints_2d = labels.project(self.K, joints_camera)
        depth = np.full((height, width), np.inf, dtype=np.float32)
        part = np.full((height, width), -1, dtype=np.int16)
        arrays = {"world_to_camera": world_to_camera, "time": np.float64(time),
                  "frame": np.int64(index)}
        surface_normals = np.zeros((height, width, 3), dtype=np.float32) if self.normals else None
        if self.mesh and face_ids is not None:
            self._surface(face_ids, labels.transform_points(world_to_camera, positions),
                          None if normals is None else _rotated(world_to_camera, normals),
                          depth, part, surface_normals)
        inside, visible = labels.joint_visibility(joints_camera, joints_2d, depth, self.tolerance,
                                                  self.shot.znear)
        arrays.update(joints_3d=np.asarray(joints, dtype=np.float64), joints_camera=joints_camera,
                      joints_2d=np.where(inside[:, None], joints_2d, np.nan),
                      joints_visible=visible, joints_in_image=inside,
                      depth=depth, mask=np.isfinite(depth), parts=part)
        if surface_normals is not None:
            arrays["normals"] = surface_normals
        arrays.update(self.constants)
        arrays.update(extra or {})
        return Record(index, arrays)

    def _surface(self, face_ids, camera_positions, camera_normals, depth, part, normals) -> None:
        """Fill depth, part (and normals) in place over the drawn part of the picture."""
        shape = face_ids.shape
        drawn = (slice(None), slice(0, shape[1]))
        hits = labels.surface_hits(face_ids, camera_positions, self.rig.mesh.faces, self.K)
        depth[drawn] = labels.depth_image(hits, shape)
        if self.face_weights is not None:
            part[drawn] = labels.part_image(hits, self.face_weights, shape)
        if normals is not None and camera_normals is not None:
            normals[drawn] = labels.normal_image(hits, self.rig.mesh.faces, camera_normals, shape)

    # -- the files' contents ----------------------------------------------------------

    def camera(self, frame_count: int, rate: float, extra: dict | None = None) -> dict:
        """camera.json's contents."""
        width, height = self.size
        shot, skeleton = self.shot, self.rig.skeleton
        document = {
            "convention": CONVENTION,
            "width": width, "height": height,
            "K": self.K.tolist(),
            "near": shot.znear, "far": shot.zfar,
            "units": self.rig.metadata.get("unit") or "the rig file's length units",
            "opengl": {
                "projection": opengl_projection(shot).tolist(),
                "camera_from_opencv": labels.OPENCV_FROM_OPENGL.tolist(),
                "note": "pyrender's camera: x right, y up, looking down -z; its world-to-camera "
                        "matrix is camera_from_opencv @ world_to_camera",
            },
            "frames": frame_count, "fps": rate, "files": FRAME_FILE,
            "joints": list(skeleton.names), "parents": skeleton.parents.tolist(),
            "parts": self._parts_description(),
            "visibility": f"a joint is visible when it is in the picture and the surface at its "
                          f"pixel is at most {VISIBLE_RADII} of its radii in front of it",
            "rig": self.rig.source or self.rig.name,
        }
        if self.rendered != self.size:
            document["drawn_width"] = self.rendered[0]
        document.update(extra or {})
        return document

    def _parts_description(self) -> dict:
        if self.parts is None:
            return {"labels": "joint index (see joints); -1 background",
                    "names": list(self.rig.skeleton.names)}
        return {"labels": "part index (see names): the part with the most weight, its joints' "
                          "weights added up; -1 background, or where joints of no part weigh most",
                "names": list(self.parts.names), "joint_part": self.parts.of_joint.tolist()}

    def keypoint_category(self) -> dict:
        skeleton = self.rig.skeleton
        bones = [[int(p) + 1, j + 1] for j, p in enumerate(skeleton.parents) if p >= 0]
        return {"id": 1, "name": self.rig.name, "supercategory": "rig",
                "keypoints": list(skeleton.names), "skeleton": bones}


def bind_joint_positions(rig) -> np.ndarray:
    """(J, 3) each joint where the mesh was bound (the inverse of its inverse bind
    matrix), or its rest position for joints no bone binds."""
    positions = rig.rest_pose().translations.copy()
    skin = rig.skin
    if skin is not None:
        bind = np.linalg.inv(skin.inverse_bind)
        positions[skin.joints] = bind[:, :3, 3]
    return positions


def opengl_projection(shot) -> np.ndarray:
    """(4, 4) the OpenGL projection matrix of the shot's lens (pyrender's)."""
    near, far = shot.znear, shot.zfar
    top = np.tan(shot.yfov / 2)
    return np.array([[1 / (shot.aspect * top), 0, 0, 0], [0, 1 / top, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
                     [0, 0, -1, 0]])


def _rotated(matrix: np.ndarray, vectors: np.ndarray) -> np.ndarray:
    return labels.apply_linear(matrix[:3, :3], vectors)


def coco_keypoints(record: Record, file_name: str, size) -> tuple[dict, dict]:
    """(image, annotation) entries of COCO's keypoints layout for one frame: keypoints
    as x, y, v triples (v 2 visible, 1 hidden, 0 outside the picture, then x = y = 0),
    the silhouette's box and area."""
    arrays = record.arrays
    points = np.nan_to_num(arrays["joints_2d"], nan=0.0)
    flags = np.where(arrays["joints_visible"], 2, np.where(arrays["joints_in_image"], 1, 0))
    points = np.where(flags[:, None] > 0, points, 0.0)
    triples = [value for (x, y), v in zip(points.tolist(), flags.tolist())
               for value in (round(x, 4), round(y, 4), int(v))]
    mask = arrays["mask"]
    rows, cols = np.nonzero(mask)
    box = [0.0, 0.0, 0.0, 0.0]
    if len(rows):
        box = [float(cols.min()), float(rows.min()), float(cols.max() - cols.min() + 1),
               float(rows.max() - rows.min() + 1)]
    image_id = record.index + 1
    width, height = size
    image = {"id": image_id, "file_name": file_name, "width": width, "height": height,
             "frame": record.index, "time": float(arrays["time"])}
    annotation = {"id": image_id, "image_id": image_id, "category_id": 1,
                  "keypoints": triples,
                  "num_keypoints": int(np.count_nonzero(flags)), "bbox": box,
                  "area": float(np.count_nonzero(mask)), "iscrowd": 0}
    return image, annotation


def npz_bytes(arrays: dict) -> bytes:
    """An .npz of ``arrays`` (``np.load`` reads it) whose bytes depend on the arrays
    alone: members in the order given, fixed time stamps, deflate level 1 (depth maps
    are mostly inf and compress ~7x at a fraction of level 6's cost)."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        for name, array in arrays.items():
            member = zipfile.ZipInfo(f"{name}.npy", date_time=ZIP_EPOCH)
            member.compress_type = zipfile.ZIP_DEFLATED
            member.external_attr = 0o644 << 16
            content = io.BytesIO()
            np.lib.format.write_array(content, np.asarray(array), allow_pickle=False)
            archive.writestr(member, content.getvalue(), compresslevel=1)
    return buffer.getvalue()


def picture_path(output, count: int, folder) -> str:
    """Where the pictures are, relative to the annotations ``folder``: the one output
    file, or a sequence's pattern (``frames/%04d.png``)."""
    from .write import SequenceWriter, output_kind

    output = Path(os.path.abspath(str(output)))
    if output_kind(output, count) == "sequence":
        pattern = output.name if "%" in output.name else "%04d.png"
        output = SequenceWriter.folder_of(str(output)) / pattern
    return os.path.relpath(output, os.path.abspath(folder))


def picture_names(output, count: int):
    """frame index -> the picture file keypoints.json names: each PNG of a sequence, else
    the one output file (a video's frames are told apart by their ``frame`` field)."""
    from .write import output_kind

    if output_kind(output, count) != "sequence":
        name = Path(str(output)).name
        return lambda index: name
    pattern = Path(str(output)).name
    pattern = pattern if "%" in pattern else "%04d.png"
    return lambda index: pattern % index


class AnnotationWriter:
    """Frames' annotations into ``folder``, whole or not at all: the archives go into a
    hidden folder beside it (compressed in a thread beside the renderer); leaving the
    block adds camera.json and keypoints.json and renames the folder into place (or,
    when it exists, replaces its files one by one; others are left alone), while an
    exception removes it all. ``frame_name(i)``: the picture file of frame i;
    ``camera_extra``: more of camera.json (the variation drawn)."""

    def __init__(self, folder, annotator: Annotator, rate: float,
                 frame_name=lambda index: f"frame {index}", camera_extra: dict | None = None):
        self.folder = Path(os.path.abspath(folder))
        self.annotator = annotator
        self.rate = rate
        self.frame_name = frame_name
        self.camera_extra = camera_extra
        self.temporary = temporary_beside(self.folder)
        self._images: list = []
        self._created: list[Path] = []
        self._encoder = None

    def __enter__(self):
        from .write import EncodingThread

        self._created = make_folders([self.folder.parent])
        self.temporary.mkdir()
        self._encoder = EncodingThread()
        return self

    def __exit__(self, kind, error, trace):
        if kind is None:
            try:
                self.commit()
                return False
            except BaseException:
                self.abort()
                raise
        self.abort()
        return False

    def write(self, record: Record) -> None:
        self._images.append(coco_keypoints(record, self.frame_name(record.index),
                                           self.annotator.size))
        self._encoder.submit(_write_archive, self.temporary / (FRAME_FILE % record.index),
                             record.arrays)

    def commit(self) -> None:
        encoder, self._encoder = self._encoder, None
        encoder.finish()
        annotator = self.annotator
        camera = annotator.camera(len(self._images), self.rate, self.camera_extra)
        (self.temporary / CAMERA_FILE).write_text(json.dumps(camera, indent=2) + "\n")
        images = sorted(self._images, key=lambda entry: entry[0]["id"])
        keypoints = {"info": {"description": f"skincli render of {camera['rig']}"},
                     "images": [image for image, _ in images],
                     "annotations": [annotation for _, annotation in images],
                     "categories": [annotator.keypoint_category()]}
        (self.temporary / KEYPOINTS_FILE).write_text(json.dumps(keypoints) + "\n")
        publish_folder(self.temporary, self.folder)

    def abort(self) -> None:
        if self._encoder is not None:
            self._encoder.cancel()
            self._encoder = None
        shutil.rmtree(self.temporary, ignore_errors=True)
        remove_folders(self._created)


def _write_archive(path: Path, arrays: dict) -> None:
    with open(path, "xb") as stream:
        stream.write(npz_bytes(arrays))
