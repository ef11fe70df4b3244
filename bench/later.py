"""Sections whose features are still being built. Each row says "not yet measured"
instead of a number; replace a row by a measurement when its feature lands:

- rendering: ms/frame at 640x480 over OSMesa for the cat and for a 300k-triangle mesh,
  beside bare pyrender drawing the same vertex arrays (ratio; target <= 1.2x), and the
  share of skinning plus sampling in a frame (target < 5%);
- end to end: ``skincli render`` of 240 frames of the cat to MP4 with --jobs 1 and
  --jobs 2 (target: --jobs 2 at least 1.3x faster);
- memory: peak resident memory rendering 960 frames vs 96 (target <= 1.2x);
- batch: a 20-job ``skincli batch``;
- loading: a 1M-vertex (60 MB) glTF in under 2 s.
"""

from __future__ import annotations

from bench.report import Row, placeholder


def run(runs: int, quick: bool) -> list[Row]:
    return [
        placeholder("render", "cat 640x480 ms/frame vs bare pyrender", "ms/frame"),
        placeholder("render", "300k triangles 640x480 ms/frame vs bare pyrender", "ms/frame"),
        placeholder("render", "skinning + sampling share of frame time", "%", 5.0, False),
        placeholder("end-to-end", "skincli render cat 240 frames MP4 --jobs 1", "s"),
        placeholder("end-to-end", "skincli render cat 240 frames MP4 --jobs 2", "s"),
        placeholder("memory", "peak memory 960 frames / 96 frames", "x", 1.2, False),
        placeholder("batch", "skincli batch of 20 jobs", "s"),
        placeholder("loading", "1M-vertex glTF (60 MB) load", "s", 2.0, False),
    ]
