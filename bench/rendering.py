"""Rendering cost at 640x480 over OSMesa: skincli's whole frame loop (sampling, skinning,
floor shadow, draw, read-back: ``render_frames``) beside bare pyrender drawing the
same skinned vertex arrays (sampling and skinning done beforehand, not timed), for the
cat's walk and for a 300k-triangle mesh; and the cat's frame with ``--annotations``
(the face pass and the labels: depth, mask, parts, joints), with and without compressing
each frame's archive (done in a thread beside the renderer in a real run).

Bare pyrender is what a user would write: ``OffscreenRenderer.render`` of a scene with
the same camera, ambient light and three directional lights, and a new
``pyrender.Mesh`` node per frame. Over OSMesa that draws into the window buffer, so it
has no antialiasing. skincli's default (FXAA over the plain frame) and ``--antialias
off`` are set beside that; ``--antialias msaa`` beside pyrender's own 4x multisampled
framebuffer (``RenderFlags.OFFSCREEN``, the path pyrender takes on EGL). Each figure:
the mean ms/frame of one pass over the clip after a warm-up frame, median over several
passes; configurations interleaved, so a busy machine slows them alike.
"""

from __future__ import annotations

import time

import numpy as np

from tests import rigs
from bench.report import Row, placeholder

SIZE = (640, 480)
TARGET_RATIO = 1.2  # skincli within 1.2x of bare pyrender
TARGET_SHARE = 5.0  # sampling + skinning under 5% of frame time
TARGET_ANNOTATED = 1.5  # annotations add less than 50% to the default frame
TARGET_CAT_DEFAULT = 1.1  # the cat's default frame within 1.1x bare pyrender (issue 20)
TARGET_FXAA_MS = 1.5  # FXAA of a 640x480 frame (issue 20)


def plan_for(rig, frames: int, **settings):
    """(poser, plan) of the first clip's first ``frames`` frames. The plan keeps no posed
    geometry, so drawing it poses and skins every frame, as a long render does."""
    from skincli.frames import Poser, Posing
    from skincli.render import Look, Style, plan_render
    from skincli.timeline import output_times

    times = output_times(rig.clip(0), None, None, 1.0, True)[:frames]
    poser = Poser(rig, Posing(), len(times))
    plan = plan_render(poser, times, Look(size=SIZE, backend="osmesa", **settings), Style(), keep=False)
    return poser, plan


def skincli_pass(rig, planned) -> float:
    """Seconds per frame of ``render_frames`` over the plan, after one warm-up draw."""
    from skincli.render import render_frames, renderer_for

    poser, plan = planned
    renderer = renderer_for(poser, plan)
    try:
        renderer.set_camera(plan.shot.poses[0])
        renderer.draw(rig.mesh.vertices, rig.mesh.normals)  # compiles shaders, uploads
        start = time.perf_counter()
        for _ in render_frames(poser, plan, renderer):
            pass
        return (time.perf_counter() - start) / len(plan)
    finally:
        renderer.close()


def annotated_pass(rig, planned, archived: bool) -> float:
    """Seconds per frame of ``render_annotated`` over the plan (archives compressed too
    when ``archived``), after one warm-up draw."""
    from skincli.annotations import Annotator, npz_bytes
    from skincli.render import render_annotated, renderer_for
    from skincli.requests import Annotations

    poser, plan = planned
    annotator = Annotator.for_plan(poser, plan, Annotations("unused"))
    renderer = renderer_for(poser, plan, faces=True)
    try:
        renderer.set_camera(plan.shot.poses[0])
        renderer.draw(rig.mesh.vertices, rig.mesh.normals)
        renderer.draw_faces()
        start = time.perf_counter()
        for _, record in render_annotated(poser, plan, annotator, renderer):
            if archived:
                npz_bytes(record.arrays)
        return (time.perf_counter() - start) / len(plan)
    finally:
        renderer.close()


def bare_pass(rig, planned, positions, normals, multisampled: bool) -> float:
    """Seconds per frame of bare pyrender drawing ``positions``/``normals`` (F, V, 3),
    a new mesh node per frame, after one warm-up frame."""
    import pyrender

    from skincli.render import SKIN_COLOR, srgb_to_linear
    from skincli.render.gl import _add_lights

    plan = planned[1]
    renderer = pyrender.OffscreenRenderer(*SIZE)
    scene = pyrender.Scene(bg_color=(0.925, 0.93, 0.94, 1.0), ambient_light=(0.16, 0.16, 0.17))
    shot = plan.shot
    camera = scene.add(pyrender.PerspectiveCamera(yfov=shot.yfov, aspectRatio=shot.aspect,
                                                  znear=shot.znear, zfar=shot.zfar))
    lights = _add_lights(pyrender, scene)
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=tuple(srgb_to_linear(SKIN_COLOR)) + (1.0,), metallicFactor=0.0,
        roughnessFactor=0.7)
    faces = rig.mesh.faces

    def frame(node, i):
        if node is not None:
            scene.remove_node(node)
        node = scene.add(pyrender.Mesh([pyrender.Primitive(
            positions=positions[i], normals=normals[i], indices=faces, material=material)]))
        pose = shot.poses[i]
        scene.set_pose(camera, pose)
        for light, offset in lights:
            scene.set_pose(light, pose @ offset)
        if multisampled:  # pyrender's own framebuffer path (4x MSAA), as on EGL
            renderer._platform.make_current()
            renderer._renderer.render(scene, pyrender.RenderFlags.OFFSCREEN)
        else:
            renderer.render(scene)
        return node

    try:
        node = frame(None, 0)
        start = time.perf_counter()
        for i in range(len(positions)):
            node = frame(node, i)
        return (time.perf_counter() - start) / len(positions)
    finally:
        renderer.delete()


def geometry_pass(rig, planned) -> float:
    """Seconds per frame of sampling and skinning (positions and normals) alone, in
    the chunks ``render_frames`` uses."""
    poser, plan = planned
    start = time.perf_counter()
    for _ in poser.chunks(plan.times):
        pass
    return (time.perf_counter() - start) / len(plan)


def measure_rig(rig, frames: int, runs: int, annotated: bool = False) -> dict[str, list[float]]:
    """ms/frame samples of every configuration, passes interleaved; annotated: with the
    annotations' two as well."""
    default = plan_for(rig, frames)
    plain = plan_for(rig, frames, antialias="off")
    multisampled = plan_for(rig, frames, antialias="msaa")
    positions, normals = rig.deform(rig.sample(default[1].times), normals=True)
    configurations = {
        "default": lambda: skincli_pass(rig, default),
        "off": lambda: skincli_pass(rig, plain),
        "msaa": lambda: skincli_pass(rig, multisampled),
        "bare": lambda: bare_pass(rig, default, positions, normals, False),
        "bare-msaa": lambda: bare_pass(rig, default, positions, normals, True),
        "geometry": lambda: geometry_pass(rig, default),
    }
    if annotated:
        configurations["annotated"] = lambda: annotated_pass(rig, default, False)
        configurations["annotated+archived"] = lambda: annotated_pass(rig, default, True)
    samples: dict[str, list[float]] = {name: [] for name in configurations}
    for _ in range(runs):
        for name, measure in configurations.items():
            samples[name].append(measure() * 1000.0)
    return samples


def rows_for(label: str, samples: dict[str, list[float]], runs: int,
             default_ratio: float = TARGET_RATIO) -> list[Row]:
    median = {name: float(np.median(values)) for name, values in samples.items()}
    best = {name: float(np.min(values)) for name, values in samples.items()}
    bare, msaa = median["bare"], median["bare-msaa"]

    def row(config, title, baseline, baseline_name, note, ratio=TARGET_RATIO):
        slowdown = median[config] / baseline
        return Row("render", f"{label}: skincli {title}", median[config], "ms/frame",
                   baseline, baseline_name, ratio * baseline, False,
                   f"{slowdown:.2f}x bare's time{note}; target {ratio}x",
                   median[config] / 1000, best[config] / 1000, runs)

    return [
        row("default", "default (shadow, FXAA)", bare, "bare pyrender, no AA",
            "; pyrender over OSMesa draws without antialiasing", default_ratio),
        row("off", "--antialias off (shadow)", bare, "bare pyrender, no AA", ""),
        row("msaa", "--antialias msaa (shadow)", msaa, "bare pyrender, 4x MSAA",
            "; both 4x multisampled"),
    ]


def share_row(samples: dict[str, list[float]], runs: int) -> Row:
    """Sampling + skinning as a share of the default frame, per pass."""
    shares = [100.0 * g / d for g, d in zip(samples["geometry"], samples["default"])]
    geometry = float(np.median(samples["geometry"]))
    return Row("render", "cat: sampling + skinning share of a default frame",
               float(np.median(shares)), "%", target=TARGET_SHARE, higher_is_better=False,
               note=f"{geometry:.2f} ms/frame of {float(np.median(samples['default'])):.1f}",
               median_s=geometry / 1000, best_s=float(np.min(samples["geometry"])) / 1000,
               runs=runs)


def annotation_rows(samples: dict[str, list[float]], runs: int) -> list[Row]:
    """The annotated frame against the default one, per pass."""
    default = float(np.median(samples["default"]))
    rows = []
    for config, title in (("annotated", "annotations (face pass, labels)"),
                          ("annotated+archived", "annotations, archive compressed inline")):
        median = float(np.median(samples[config]))
        rows.append(Row("render", f"cat: skincli default + {title}", median, "ms/frame", default,
                        "skincli default", TARGET_ANNOTATED * default, False,
                        f"{median / default:.2f}x the default frame; target < 1.5x",
                        median / 1000, float(np.min(samples[config])) / 1000, runs))
    return rows


def fxaa_rows(rig, frames: int, runs: int) -> list[Row]:
    """FXAA alone over the cat's frames as drawn without antialiasing (what the filter is
    given in a render): the compiled filter beside the numpy one, and whether every
    frame came out the same bytes from both."""
    from skincli.render import render_frames
    from skincli.render.fxaa import fxaa, fxaa_compiled

    poser, plan = plan_for(rig, frames, antialias="off")
    pictures = list(render_frames(poser, plan))
    identical = all(np.array_equal(fxaa(p), fxaa_compiled(p)) for p in pictures)
    samples: dict[str, list[float]] = {"compiled": [], "numpy": []}
    for _ in range(runs):
        for name, filter_ in (("compiled", fxaa_compiled), ("numpy", fxaa)):
            start = time.perf_counter()
            for picture in pictures:
                filter_(picture)
            samples[name].append((time.perf_counter() - start) / len(pictures) * 1000.0)
    compiled, plain = float(np.median(samples["compiled"])), float(np.median(samples["numpy"]))
    width, height = SIZE
    return [Row("render", f"cat {width}x{height}: FXAA of a frame, compiled", compiled, "ms/frame",
                plain, "numpy FXAA", TARGET_FXAA_MS, False,
                f"{'the same bytes as numpy' if identical else 'DIFFERS from numpy'} on "
                f"{len(pictures)} frames", compiled / 1000,
                float(np.min(samples["compiled"])) / 1000, runs)]


def run(runs: int, quick: bool) -> list[Row]:
    passes = min(runs, 3) if quick else min(runs, 5)
    rows: list[Row] = []
    cat = rigs.cat()
    if cat is None:
        rows += [placeholder("render", "cat 640x480 ms/frame", "ms/frame",
                             note="assets/cat not built (make cat)")]
    else:
        samples = measure_rig(cat, 12 if quick else 48, passes, annotated=True)
        rows += rows_for(f"cat ({len(cat.mesh.faces) // 1000}k triangles, walk)", samples, passes,
                         TARGET_CAT_DEFAULT)
        rows.append(share_row(samples, passes))
        rows += fxaa_rows(cat, 12 if quick else 48, passes)
        rows += annotation_rows(samples, passes)
    dense = rigs.bending_ellipsoid(5 if quick else 7)
    samples = measure_rig(dense, 4 if quick else 12, passes)
    rows += rows_for(f"{len(dense.mesh.faces) // 1000}k-triangle ellipsoid (2 joints)",
                     samples, passes)
    return rows
