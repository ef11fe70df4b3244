"""skincli's benchmarks: ``make bench`` (or ``.venv/bin/python bench/run.py``).

Prints a Markdown table and writes bench/results.json: each figure is the median of
several runs after a warm-up, beside its baseline measured in the same run, with the
machine described. ``--quick`` is a smoke run (smaller sizes, fewer runs) that writes
nothing unless ``--output`` is given. Sections: skinning, animation, start-up, later
(placeholders for figures whose features are not built yet).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from bench import animation, later, machine, report, skinning, startup  # noqa: E402

SECTIONS = {"skinning": skinning.run, "animation": animation.run, "start-up": startup.run,
            "later": later.run}


def arguments(argv):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="Smoke run: small sizes, 3 runs.")
    parser.add_argument("--runs", type=int, help="Timed runs per figure (default 7, quick 3).")
    parser.add_argument("--only", help="Comma-separated sections: " + ", ".join(SECTIONS))
    parser.add_argument("--output", type=Path,
                        help="JSON path (default bench/results.json; none for --quick).")
    return parser.parse_args(argv)


def main(argv=None) -> int:
    options = arguments(argv)
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    runs = options.runs or (3 if options.quick else 7)
    chosen = options.only.split(",") if options.only else list(SECTIONS)
    unknown = [name for name in chosen if name not in SECTIONS]
    if unknown:
        print(f"bench: unknown section {', '.join(unknown)}; choose from {', '.join(SECTIONS)}",
              file=sys.stderr)
        return 2
    description = machine.describe(ROOT)
    rows: list[report.Row] = []
    for name in chosen:
        start = time.perf_counter()
        print(f"bench: {name} ...", file=sys.stderr, flush=True)
        rows.extend(SECTIONS[name](runs, options.quick))
        print(f"bench: {name} done in {time.perf_counter() - start:.0f} s", file=sys.stderr)
    description.update(machine.numba_description(threads=True))
    description["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    print(f"\n{description['date']} · {description['cpu']} ({description['cpu_target']}) · "
          f"{description['cores']} cores · "
          f"numpy {description['numpy']} · numba {description['numba']} · "
          f"load {description['load_average_at_start'][0]:.1f}\n")
    if (description["load_average_at_start"] or [0])[0] > 0.5:
        print("(the machine was busy when the run started: figures are pessimistic)\n")
    print(report.table(rows))
    output = options.output or (None if options.quick else ROOT / "bench" / "results.json")
    if output is not None:
        settings = {"runs": runs, "quick": options.quick, "sections": chosen}
        report.write_json(output, description, settings, rows)
        print(f"\nbench: wrote {output}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
