"""``skincli plot``: the curves of a clip's channels drawn with matplotlib (the optional
extra ``skincli[plot]``), one row of axes per joint: its rotation away from the rest
pose, the Euler or quaternion components on request, its translation when animated;
keys as dots, the curve between them under each interpolation asked for.

The numbers come from ``curves.clip_curves``; this module only draws them, through
matplotlib's Agg canvas (no window system, no pyplot state), and writes the PNG or SVG
whole or not at all (``files.atomic_write_bytes``). matplotlib is imported by the
command alone, so ``skincli --help`` and the other commands never load it.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from .errors import SkincliError
from .requests import PlotRequest, parse_frame_range

INSTALL_HINT = "pip install 'skincli[plot]'"
# Colours of the series (Tableau 10, as the legends use) and the styles of the curves.
SERIES_COLORS = {"angle": "#30343b", "x": "#e15759", "y": "#59a14f", "z": "#4e79a7", "w": "#9c755f"}
# A panel of one series colours its curves by interpolation instead.
CURVE_COLORS = {"step": "#f28e2b", "slerp": "#4e79a7", "linear": "#4e79a7", "cubic": "#b07aa1"}
CURVE_STYLES = {"step": dict(linewidth=1.3, alpha=0.9, linestyle="-"),
                "slerp": dict(linewidth=1.5, alpha=0.9, linestyle=(0, (5, 2))),
                "linear": dict(linewidth=1.5, alpha=0.9, linestyle=(0, (5, 2))),
                "cubic": dict(linewidth=1.5, alpha=0.9, linestyle=(0, (1, 1.5)))}
PANEL_PIXELS = (460, 250)
DPI = 100


def plot(request: PlotRequest, context=None) -> Path:
    """Draw ``request`` into its output; -> the file written."""
    from .files import atomic_write_bytes, check_writable, made_folders
    from .run import Context, load_rig

    context = context or Context()
    request.validate()
    matplotlib_modules()  # a missing extra is said before anything is read
    output = Path(request.output)
    check_writable([output])
    rig = load_rig(request.rig, context)
    clip = rig.clip(request.animation)
    span = None
    if request.frames is not None:
        first, last = parse_frame_range(request.frames)
        span = (clip.start + first / clip.fps, clip.start + last / clip.fps)
    from .curves import clip_curves

    rows = clip_curves(rig, clip, request.joints, request.interpolations, request.components, span)
    title = f"{Path(str(rig.source or 'rig')).stem}: {clip.name} ({clip.fps:.4g} keys/s)"
    figure = draw_curves(rows, request.size, title, clip)
    data = figure_bytes(figure, output.suffix.lower()[1:])
    with made_folders([output.parent]):
        atomic_write_bytes(output, data)
    width, height = (round(n) for n in figure.get_size_inches() * DPI)
    context.note(f"wrote {output}: {len(rows)} joint{'s' * (len(rows) != 1)}, {width}x{height}")
    return output


def matplotlib_modules():
    """(Figure, FigureCanvasAgg), or a one-line error naming the extra."""
    try:
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        raise SkincliError(f"plotting needs matplotlib: {INSTALL_HINT}",
                           code="PLOT_SUPPORT_MISSING") from None
    return Figure, FigureCanvasAgg


def draw_curves(rows, size=None, title: str = "", clip=None):
    """A matplotlib Figure of ``curves.clip_curves``'s rows (W, H ``size`` pixels, None:
    PANEL_PIXELS a panel). Each line's gid says what it is, "JOINT/KIND/SERIES/keys" or
    "JOINT/KIND/SERIES/LABEL" (KIND: ``curves.Panel.kind``; LABEL: the interpolation's),
    so its data can be read back, and an SVG's groups carry those ids."""
    Figure, FigureCanvasAgg = matplotlib_modules()
    columns = max(len(panels) for panels in rows)
    if size is None:
        size = (PANEL_PIXELS[0] * columns + 40, PANEL_PIXELS[1] * len(rows) + 60)
    figure = Figure(figsize=(size[0] / DPI, size[1] / DPI), dpi=DPI, layout="constrained")
    FigureCanvasAgg(figure)
    axes = figure.subplots(len(rows), columns, squeeze=False)
    for r, panels in enumerate(rows):
        for c in range(columns):
            if c < len(panels):
                _draw_panel(axes[r][c], panels[c], clip if r == 0 else None)
            else:
                axes[r][c].set_visible(False)
    if title:
        figure.suptitle(title, fontsize=11)
    return figure


def _draw_panel(ax, panel, clip=None) -> None:
    """One panel's keys and curves, with a legend of its series and interpolations."""
    labels = []
    single = len(panel.series) == 1
    for series in panel.series:
        color = SERIES_COLORS.get(series.name, "#30343b")
        where = f"{panel.joint}/{panel.kind}/{series.name}"
        for label, (times, values) in series.curves.items():
            shade = CURVE_COLORS.get(label, color) if single else color
            ax.plot(times, values, color=shade, gid=f"{where}/{label}",
                    drawstyle="steps-post" if label in series.steps else "default",
                    **CURVE_STYLES.get(label, {}))
            labels.append(label)
        ax.plot(series.key_times, series.key_values, linestyle="none", marker="o", markersize=3.2,
                color=color, gid=f"{where}/keys", zorder=3)
    ax.set_title(f"{panel.joint}: {panel.title}", fontsize=10)
    ax.set_xlabel("time (s)", fontsize=9)
    ax.set_ylabel(panel.series[0].unit, fontsize=9)
    ax.tick_params(labelsize=8)
    ax.grid(True, color="#dde0e4", linewidth=0.6)
    ax.legend(handles=_legend(ax, panel, list(dict.fromkeys(labels))), fontsize=7.5,
              loc="best", framealpha=0.85)
    if clip is not None:  # the key frames --frames counts in, along the top
        top = ax.secondary_xaxis("top", functions=(lambda t: (t - clip.start) * clip.fps,
                                                   lambda f: clip.start + f / clip.fps))
        top.set_xlabel("key frame", fontsize=8)
        top.tick_params(labelsize=7)


def _legend(ax, panel, labels):
    """Legend handles: each series' colour (when there are several), each curve's style,
    the keys' dots."""
    from matplotlib.lines import Line2D

    handles = []
    if len(panel.series) > 1:
        handles += [Line2D([], [], color=SERIES_COLORS.get(s.name, "#30343b"), linewidth=2,
                           label=s.name) for s in panel.series]
    single = len(panel.series) == 1
    grey = "#30343b" if not single else SERIES_COLORS.get(panel.series[0].name, "#30343b")
    handles += [Line2D([], [], color=CURVE_COLORS.get(label, grey) if single else grey, label=label,
                       **CURVE_STYLES.get(label, {})) for label in labels]
    handles.append(Line2D([], [], color=grey, linestyle="none", marker="o", markersize=3.2, label="keys"))
    return handles


def figure_bytes(figure, kind: str) -> bytes:
    """The figure as PNG or SVG bytes; an SVG without its date and with fixed element
    ids, so the same curves give the same file."""
    import matplotlib

    buffer = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "skincli"}):
        figure.savefig(buffer, format=kind, dpi=DPI,
                       metadata={"Date": None} if kind == "svg" else {"Software": "skincli"})
    return buffer.getvalue()


def line_data(figure) -> dict[str, np.ndarray]:
    """gid -> (N, 2) the (time, value) points of every line drawn with one."""
    return {line.get_gid(): np.asarray(line.get_xydata(), dtype=np.float64)
            for ax in figure.axes for line in ax.get_lines() if line.get_gid()}
