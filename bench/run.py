"""skincli's benchmarks: ``make bench`` (or ``.venv/bin/python bench/run.py``).

Prints a Markdown table and writes bench/results.json: each figure is the median of
several runs after a warm-up, beside its baseline measured in the same run, with the
machine described. ``--quick`` is a smoke run (smaller sizes, fewer runs) that writes
nothing unless ``--output`` is given. Sections: skinning, animation, start-up, render,
memory, loading, end-to-end (``--jobs`` and batch, from bench/bench_parallel.py).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench import (  # noqa: E402
    animation, end_to_end, loading, machine, memory, rendering, report, skinning, startup)

SECTIONS = {"skinning": skinning.run, "animation": animation.run, "start-up": startup.run,
            "render": rendering.run, "memory": memory.run, "loading": loading.run,
            "end-to-end": end_to_end.run}
RATIO_LEGEND = ("ratio: against the baseline in the same row, above 1 meaning skincli is "
                "faster (value / baseline for rates, baseline / value for times)")


def section_name(name: str) -> str | None:
    """A section by its name, with or without its hyphen (start-up or startup)."""
    for section in SECTIONS:
        if name.strip().replace("-", "") == section.replace("-", ""):
            return section
    return None


def arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="Smoke run: small sizes, 3 runs.")
    parser.add_argument("--runs", type=int, help="Timed runs per figure (default 7, quick 3).")
    parser.add_argument("--only", help="Comma-separated sections: " + ", ".join(SECTIONS))
    parser.add_argument("--output", type=Path,
                        help="JSON path (default bench/results.json; none for --quick).")
    return parser.parse_args(argv)


def loads(description: dict) -> list[list[float]]:
    return [load for load in (description.get("load_average_at_start"),
                              description.get("load_average_at_end")) if load]


def load_text(description: dict) -> str:
    """The 1-minute load average at the start and at the end of the run."""
    start, end = description.get("load_average_at_start"), description.get("load_average_at_end")
    if not start:
        return "unknown"
    return f"{start[0]:.1f} at start" + (f", {end[0]:.1f} at end" if end else "")


def main(argv=None) -> int:
    options = arguments(argv)
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    runs = options.runs or (3 if options.quick else 7)
    requested = options.only.split(",") if options.only else list(SECTIONS)
    unknown = [name for name in requested if section_name(name) is None]
    if unknown:
        print(f"bench: unknown section {', '.join(unknown)}; choose from {', '.join(SECTIONS)}",
              file=sys.stderr)
        return 2
    chosen = [section_name(name) for name in requested]
    description = machine.describe(ROOT)
    rows: list[report.Row] = []
    seconds = {}
    for name in chosen:
        start = time.perf_counter()
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        rows.extend(SECTIONS[name](runs, options.quick))
        seconds[name] = round(time.perf_counter() - start, 1)
        print(f"bench: {name} done in {seconds[name]:.0f} s", file=sys.stderr)
    description.update(machine.numba_description(threads=True))
    description["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    print(f"\n{description['date']} · {description['cpu']} ({description['cpu_target']}) · "
          f"{description['cores']} cores · "
          f"numpy {description['numpy']} · numba {description['numba']} · "
          f"load average {load_text(description)}")
    print(machine.simd_text(description) + "\n")
    if max((load[0] for load in loads(description)), default=0.0) > 0.5:
        print("(the machine was busy during the run: figures are pessimistic)\n")
    print(report.table(rows))
    print(f"\n{RATIO_LEGEND}")
    output = options.output or (None if options.quick else ROOT / "bench" / "results.json")
    if output is not None:
        settings = {"runs": runs, "quick": options.quick, "sections": chosen,
                    "section_seconds": seconds}
        report.write_json(output, description, settings, rows)
        print(f"\nbench: wrote {output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
