"""Bare pyrender drawing and encoding a video, the baseline of ``skincli render``'s
whole run (bench/bench_parallel.py): what a user would write with pyrender and
imageio-ffmpeg alone, given the frames already posed and skinned.

    python bench/bare_video.py frames.npz out.mp4

frames.npz (written by ``bench_parallel.bare_frames``, untimed): positions and normals
(F, V, 3), faces (T, 3), the camera poses (F, 4, 4) and lens, the lights' poses relative
to the camera and intensities, the skin colour, size, fps, crf and preset. The process
imports pyrender (no skincli), opens an OffscreenRenderer, and per frame adds a new mesh
node, moves camera and lights, renders and sends the picture to ffmpeg (the same
encoder settings as skincli's MP4 writer). Timed from outside, start to exit.
"""

from __future__ import annotations

import sys


def main(source: str, output: str) -> None:
    import numpy as np
    import pyrender
    from imageio_ffmpeg import write_frames

    data = np.load(source)
    width, height = (int(n) for n in data["size"])
    renderer = pyrender.OffscreenRenderer(width, height)
    scene = pyrender.Scene(bg_color=(0.925, 0.93, 0.94, 1.0), ambient_light=(0.16, 0.16, 0.17))
    yfov, aspect, znear, zfar = (float(x) for x in data["lens"])
    camera = scene.add(pyrender.PerspectiveCamera(yfov=yfov, aspectRatio=aspect, znear=znear,
                                                  zfar=zfar))
    lights = [(scene.add(pyrender.DirectionalLight(color=np.ones(3), intensity=float(i))), pose)
              for pose, i in zip(data["light_poses"], data["light_intensities"])]
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=tuple(data["color"]) + (1.0,), metallicFactor=0.0, roughnessFactor=0.7)
    positions, normals, faces, poses = (data[k] for k in ("positions", "normals", "faces", "poses"))
    encoder = write_frames(output, (width, height), fps=float(data["fps"]), codec="libx264",
                           pix_fmt_in="rgb24", pix_fmt_out="yuv420p", quality=None,
                           macro_block_size=1, ffmpeg_log_level="error",
                           output_params=["-crf", str(int(data["crf"])), "-preset",
                                          str(data["preset"]), "-movflags", "+faststart"])
    encoder.send(None)
    node = None
    for i in range(len(positions)):
        if node is not None:
            scene.remove_node(node)
        node = scene.add(pyrender.Mesh([pyrender.Primitive(
            positions=positions[i], normals=normals[i], indices=faces, material=material)]))
        scene.set_pose(camera, poses[i])
        for light, offset in lights:
            scene.set_pose(light, poses[i] @ offset)
        color, _ = renderer.render(scene)
        encoder.send(np.ascontiguousarray(color))
    encoder.close()
    renderer.delete()


if __name__ == "__main__":
    main(*sys.argv[1:3])
