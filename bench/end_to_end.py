"""End to end and batch: ``skincli render`` of 240 frames of the cat to MP4 with
``--jobs 1`` and ``--jobs 2`` (target: --jobs 2 at least 1.3x faster) and a 20-job
``skincli batch`` with 1 and 2 workers. Measured by bench/bench_parallel.py (written
with the parallel renderer); until it exists these rows say "not yet measured".

bench_parallel.run(quick) returns a dict of figures, which bench_parallel.rows turns
into rows; without that function, entries that are Rows, dicts of Row fields or plain
numbers (seconds) are listed as they are."""

from __future__ import annotations

import dataclasses

from bench.report import Row, placeholder

PARALLEL_RUNS = 4
ROW_FIELDS = {f.name for f in dataclasses.fields(Row)}


def parallel_module():
    try:
        from bench import bench_parallel
    except ImportError:
        return None
    return bench_parallel if hasattr(bench_parallel, "run") else None


def as_rows(results) -> list[Row]:
    """Rows from what bench_parallel.run returned (see the module docstring)."""
    if isinstance(results, dict) and isinstance(results.get("rows"), list):
        results = {str(i): row for i, row in enumerate(results["rows"])}
    rows = []
    for key, value in results.items():
        if isinstance(value, Row):
            rows.append(value)
        elif isinstance(value, dict) and "value" in value:
            fields = {k: v for k, v in value.items() if k in ROW_FIELDS}
            fields.setdefault("section", "end-to-end")
            fields.setdefault("name", str(key))
            fields.setdefault("unit", "s")
            rows.append(Row(**fields))
        elif isinstance(value, (int, float)) and not isinstance(value, bool):
            rows.append(Row("end-to-end", str(key), float(value), "s"))
    return rows


def run(runs: int, quick: bool) -> list[Row]:
    module = parallel_module()
    if module is not None:
        # Four timed runs of each variant (after a warm-up): on a shared 2-core host the
        # whole video moves by 20% between runs of the same command, and the --jobs
        # ratio with it; more runs would make the section longer than the rest together.
        figures = module.run(quick, runs=None if quick else PARALLEL_RUNS)
        return module.rows(figures) if hasattr(module, "rows") else as_rows(figures)
    return [
        placeholder("end-to-end", "skincli render cat 240 frames MP4 --jobs 1", "s"),
        placeholder("end-to-end", "skincli render cat 240 frames MP4 --jobs 2", "s"),
        placeholder("batch", "skincli batch of 20 jobs, 1 vs 2 workers", "s"),
    ]
