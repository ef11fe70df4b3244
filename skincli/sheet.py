"""``skincli sheet``: a contact sheet, frames of one clip laid out in a grid on one
picture, each cell captioned with its key frame, all under one camera.

    frames (--frames, or spread evenly over the clip) -> one plan, as ``render`` makes
    for exactly those frames (``run.render_setup``) -> its pictures -> cells
    (``render.compose.contact_sheet``) -> one PNG

A cell is ``--size`` (its caption band, then the picture: ``compose.label_height``), so
each picture is the frame ``skincli render --frames SPEC --size W x (H - band)`` makes,
the same bytes but for the edges, faded into the background as ``compare``'s panels
are. With ``--methods`` each row is one skinning method and the columns are the same
frames, under one camera fitted to every method's frames (as ``compare``'s).
"""

from __future__ import annotations

import contextlib
from dataclasses import replace

import numpy as np

from .frames import Poser
from .requests import RenderRequest, RequestError, SheetRequest, Skinning
from .run import (METHOD_LABELS, Context, check_output, posing_of, render_setup, request_rig,
                  requested_times, with_burnin)
from .write import open_writer

# Cells a row holds when neither --grid nor --frames says, and rows of one method.
COLUMNS, ROWS = 4, 2


def sheet(request: SheetRequest, context: Context | None = None) -> None:
    """``skincli sheet``: see SheetRequest."""
    from .render.compose import contact_sheet, label_height

    context = context or Context()
    request.validate()
    check_output(request.output)
    rig = request_rig(request, context)
    timing, times, columns = sheet_times(rig, request)
    size = request.look.size
    look = replace(request.look, size=(size[0], size[1] - label_height(size[1])))
    names = [frame_caption(times.clip, t) for t in times.times]
    if request.methods:
        pictures = method_rows(rig, request, timing, times, look, context)
        captions = [names] * len(pictures)
        row_labels = [METHOD_LABELS[m][1] for m in request.methods]
    else:
        setup = render_setup(RenderRequest(request.rig, timing, request.mode, request.skeleton,
                                           request.skinning, look, request.output), rig, context)
        if request.mode == "distortion":  # one colour bar for the sheet, not one a cell
            setup.style = with_burnin(cell_style(rig, request, look), look, setup.poser, times)
        shown = _rendered(setup.poser, setup.plan(look))
        pictures = [shown[i:i + columns] for i in range(0, len(shown), columns)]
        captions = [names[i:i + columns] for i in range(0, len(names), columns)]
        row_labels = None
    picture = contact_sheet(pictures, captions, size, look.background, columns, row_labels)
    if request.mode == "distortion":
        picture = np.concatenate([picture, distortion_strip(picture.shape[0], look.background)], axis=1)
    with open_writer(request.output, times.rate, 1) as writer:  # whole or not at all
        writer.write(picture)
    context.note(f"wrote {request.output}: {picture.shape[1]}x{picture.shape[0]}, "
                 f"{len(times.times)} frames in {columns}x{len(pictures)} cells of {size[0]}x{size[1]}")


def sheet_times(rig, request: SheetRequest):
    """(timing, times, columns): the frames of a sheet, its --frames or ones chosen
    (``even_frames``) to fill the grid, and the grid's columns."""
    timing = request.timing
    if timing.frames is None:
        columns, rows = grid_of(request)
        count = columns * (1 if request.methods else rows)
        timing = replace(timing, frames=even_frames(rig.clip(timing.animation), count, timing.loop))
    times = requested_times(rig, timing)
    columns, rows = grid_of(request, len(times.times))
    cells = columns * (1 if request.methods else rows)
    if len(times.times) > cells:
        raise RequestError("--grid", f"{len(times.times)} frames do not fit {cells} cells "
                           f"({columns}x{rows})")
    return timing, times, columns


def grid_of(request: SheetRequest, count: int | None = None) -> tuple[int, int]:
    """(columns, rows) for ``count`` frames (None: not chosen yet): as --grid gives
    them; else COLUMNS columns (no more than the frames) and the rows the frames need
    (ROWS when the frames are still to choose); with --methods one row per method."""
    columns, rows = request.grid
    if columns is None:
        columns = COLUMNS if count is None else min(COLUMNS, count)
    if request.methods:
        return columns, len(request.methods)
    if rows is None:
        rows = ROWS if count is None else -(-count // columns)
    return columns, rows


def even_frames(clip, count: int, loop: bool) -> str:
    """A --frames spec of ``count`` whole key frames spread evenly over ``clip``: from
    the first key to the last, or, for a loop, up to a step before the end (whose pose
    is the first's)."""
    span = clip.duration * clip.fps
    if loop:
        frames = span * np.arange(count) / count
    else:
        frames = np.linspace(0.0, span, count) if count > 1 else np.zeros(1)
    return ",".join(f"{f:g}" for f in np.rint(frames))


def frame_caption(clip, time: float) -> tuple[str, str]:
    """A cell's caption and its short form: the key frame at ``time`` (whole when it is
    one)."""
    frame = 0.0 if clip is None else (time - clip.start) * clip.fps
    number = f"{round(frame)}" if abs(frame - round(frame)) < 1e-6 else f"{frame:.1f}"
    return f"frame {number}", number


def method_rows(rig, request: SheetRequest, timing, times, look, context) -> list[list[np.ndarray]]:
    """The pictures of each method (a row each) under one camera fitted to every
    method's frames, as ``compare`` fits it."""
    from .render import framing_points, plan_render
    from .render.plan import KEEP_BYTES

    if request.mode == "skeleton":
        raise RequestError("--methods", "compares skinned meshes: not with --mode skeleton")
    style = cell_style(rig, request, look)
    posers = [Poser(rig, posing_of(times, timing, Skinning(m, request.skinning.max_influences)),
                    len(times.times)) for m in request.methods]
    aspect = look.size[0] / look.size[1]
    fits = [framing_points(p, times.times, look, aspect, keep=True, budget=KEEP_BYTES // len(posers))
            for p in posers]
    points = np.concatenate([points for points, _ in fits])
    plans = [plan_render(p, times.times, look, with_burnin(style, look, p, times), points=points)
             for p in posers]
    for plan, (_, kept) in zip(plans, fits):
        plan.frames = kept
    return _rendered_rows(posers, plans)


def cell_style(rig, request: SheetRequest, look):
    """The Style of a cell: the render mode's, the distortion colours without their bar
    (the sheet has one at its right, ``distortion_strip``)."""
    from .views import distortion_style, render_style

    if request.mode == "distortion":
        return distortion_style(rig, look.size, look.background, request.skeleton, with_bar=False)
    return render_style(rig, request.mode, request.skeleton, request.skinning.max_influences,
                        look.size, look.background)


def distortion_strip(height: int, background) -> np.ndarray:
    """(height, w, 3) uint8: the colour bar of the distortion colours, at most 480 rows
    of it (its type grows with its height), centred on the background."""
    from .distortion import TITLE, scale_labels
    from .render.compose import filled, scale_strip

    bar = scale_strip(min(height, 480), background, TITLE, scale_labels())
    strip = filled(height, bar.shape[1], background)
    top = (height - len(bar)) // 2
    strip[top:top + len(bar)] = bar
    return strip


def _rendered(poser, plan) -> list[np.ndarray]:
    from .render import render_frames

    return list(render_frames(poser, plan))


def _rendered_rows(posers, plans) -> list[list[np.ndarray]]:
    """Each plan's pictures, drawn by one GL context."""
    from .render import render_frames, renderer_for

    with contextlib.ExitStack() as stack:
        renderer = stack.enter_context(renderer_for(posers[0], plans[0]))
        return [list(render_frames(p, plan, renderer)) for p, plan in zip(posers, plans)]
