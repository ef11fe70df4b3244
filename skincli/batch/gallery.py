"""OUTDIR/index.html: the batch as a page of tiles, to look at hundreds of clips at once.

Contract: ``write_gallery(outdir, report)`` writes one self-contained page (inline CSS,
no script, nothing from the network) with one tile per job of the report: its poster
(the small PNG ``tasks.encode`` wrote of its middle frame, beside the page in
``.skincli-posters/``; a drawn placeholder for exports and jobs without one), its name,
command, state and time, the row as a command line (``report.command_line``), and a link
to its output (its first file: a video, a picture, the first frame of a folder of
frames, an export). Failed jobs show their one-line reason and link nowhere. Written
atomically, after every run, an interrupted one too.
"""

from __future__ import annotations

import html
from pathlib import Path
from urllib.parse import quote

from ..files import atomic_write_text

GALLERY = "index.html"
PLACEHOLDER_SIZE = (240, 180)

STYLE = """
body { font: 14px/1.4 system-ui, sans-serif; margin: 1.5em; background: #f4f4f2; color: #222; }
h1 { font-size: 1.3em; margin: 0 0 .2em; }
.summary { color: #555; margin-bottom: 1.2em; }
.tiles { display: grid; grid-template-columns: repeat(auto-fill, minmax(250px, 1fr)); gap: 14px; }
.tile { display: block; background: #fff; border-radius: 6px; padding: 8px; color: inherit;
        text-decoration: none; box-shadow: 0 1px 3px rgba(0,0,0,.15); border-top: 4px solid #999; }
a.tile:hover { box-shadow: 0 2px 8px rgba(0,0,0,.3); }
.tile img { display: block; width: 100%; aspect-ratio: 4 / 3; object-fit: contain;
            background: #ddd; border-radius: 3px; }
.name { font-weight: 600; margin-top: 6px; overflow-wrap: anywhere; }
.meta { color: #666; font-size: 12px; }
.command { display: block; color: #456; font-size: 11px; margin-top: 4px;
           overflow-wrap: anywhere; }
.reason { color: #a11; font-size: 12px; margin-top: 4px; overflow-wrap: anywhere; }
.done, .skipped { border-top-color: #3a7; }
.failed { border-top-color: #c33; }
.interrupted, .not-started { border-top-color: #d90; }
"""


def write_gallery(outdir: Path, report: dict) -> Path:
    tiles = "\n".join(_tile(outdir, job) for job in report["jobs"])
    summary = report["summary"]
    counts = ", ".join(f"{summary[s]} {s}" for s in ("done", "skipped", "failed", "interrupted",
                                                      "not started") if summary.get(s))
    page = (f"<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n"
            f"<title>skincli batch: {html.escape(outdir.name)}</title>\n<style>{STYLE}</style>\n"
            f"</head>\n<body>\n<h1>skincli batch: {html.escape(str(outdir))}</h1>\n"
            f"<div class=\"summary\">{counts} of {summary['jobs']} jobs, "
            f"{report['seconds']:.1f} s, {html.escape(report['finished'])}</div>\n"
            f"<div class=\"tiles\">\n{tiles}\n</div>\n</body>\n</html>\n")
    path = outdir / GALLERY
    atomic_write_text(path, page)
    return path


def _tile(outdir: Path, job: dict) -> str:
    state = job["state"]
    poster = job.get("poster")
    if poster and (outdir / poster).is_file():
        image = quote(poster)
    else:
        kind = Path(job["output"]).suffix.lstrip(".") or "frames"
        image = placeholder(kind if state in ("done", "skipped") else state, state)
    seconds = "" if job["seconds"] is None else f" · {job['seconds']:.1f} s"
    frames = "" if not job["frames"] else f" · {job['frames']} frame{'s' * (job['frames'] != 1)}"
    body = (f"<img src=\"{html.escape(image)}\" alt=\"{html.escape(job['name'])}\" loading=\"lazy\">"
            f"<div class=\"name\">{html.escape(job['name'])}</div>"
            f"<div class=\"meta\">{html.escape(job['command'])} · {html.escape(state)}"
            f"{frames}{seconds}</div>"
            f"<code class=\"command\">{html.escape(job.get('command_line') or '')}</code>")
    if job["error"]:
        body += f"<div class=\"reason\">{html.escape(job['error'].splitlines()[0])}</div>"
    kind = state.replace(" ", "-")
    link = _link(outdir, job) if state in ("done", "skipped") else None
    if link is None:
        return f"<div class=\"tile {kind}\">{body}</div>"
    return f"<a class=\"tile {kind}\" href=\"{html.escape(link)}\">{body}</a>"


def _link(outdir: Path, job: dict) -> str | None:
    outputs = sorted(job["outputs"])
    first = next((o for o in outputs if (outdir / o).is_file()), None)
    return None if first is None else quote(first)


def placeholder(label: str, state: str) -> str:
    """A data: URI of a plain SVG picture with a word on it, for tiles without a poster."""
    width, height = PLACEHOLDER_SIZE
    colour = {"failed": "#e8c4c4"}.get(state, "#d8d8d4")
    svg = (f"<svg xmlns='http://www.w3.org/2000/svg' width='{width}' height='{height}'>"
           f"<rect width='100%' height='100%' fill='{colour}'/>"
           f"<text x='50%' y='54%' font-family='sans-serif' font-size='28' fill='#666' "
           f"text-anchor='middle'>{html.escape(label)}</text></svg>")
    return "data:image/svg+xml," + quote(svg)
