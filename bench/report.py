"""Rows of measurements, the printed table and bench/results.json."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

from skincli.formats.text import atomic_write_text

NOT_MEASURED = "not yet measured"


@dataclass
class Row:
    """One figure. value and baseline share ``unit``; higher_is_better says which way
    ``target`` points. status: "met", "missed", "info" (no target) or NOT_MEASURED."""

    section: str
    name: str
    value: float | None
    unit: str
    baseline: float | None = None
    baseline_name: str | None = None
    target: float | None = None
    higher_is_better: bool = True
    note: str = ""
    median_s: float | None = None
    best_s: float | None = None
    runs: int | None = None

    @property
    def ratio(self) -> float | None:
        """value / baseline for rates, baseline / value for times (>1: faster)."""
        if self.value is None or not self.baseline:
            return None
        return self.value / self.baseline if self.higher_is_better else self.baseline / self.value

    @property
    def status(self) -> str:
        if self.value is None:
            return NOT_MEASURED
        if self.target is None:
            return "info"
        met = self.value >= self.target if self.higher_is_better else self.value <= self.target
        return "met" if met else "missed"

    def as_json(self) -> dict:
        return {**asdict(self), "ratio": self.ratio, "status": self.status}


def placeholder(section: str, name: str, unit: str, target: float | None = None,
                higher_is_better: bool = True, note: str = "") -> Row:
    """A figure the suite will measure once the feature exists: no number is invented."""
    return Row(section, name, None, unit, target=target, higher_is_better=higher_is_better,
               note=note)


_SCALES = {"vertices/s": (1e6, "M"), "joint-frames/s": (1e6, "M")}


def format_value(value: float | None, unit: str) -> str:
    if value is None:
        return "-"
    scale, prefix = _SCALES.get(unit, (1.0, ""))
    number = value / scale
    digits = 0 if abs(number) >= 100 else 1 if abs(number) >= 10 else 2 if abs(number) >= 1 else 3
    return f"{number:.{digits}f} {prefix + ' ' if prefix else ''}{unit}"


def table(rows: list[Row]) -> str:
    """A Markdown table (it goes into the README as it is)."""
    header = ["section", "measurement", "value", "baseline", "ratio", "target", "status"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        baseline = (f"{format_value(row.baseline, row.unit)} ({row.baseline_name})"
                    if row.baseline is not None else "-")
        ratio = f"{row.ratio:.1f}x" if row.ratio is not None else "-"
        if row.target is None:
            target = "-"
        else:
            target = ("≥ " if row.higher_is_better else "≤ ") + format_value(row.target, row.unit)
        status = row.status + (f" ({row.note})" if row.note else "")
        cells = [row.section, row.name, format_value(row.value, row.unit), baseline, ratio,
                 target, status]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_json(path: Path, machine: dict, settings: dict, rows: list[Row]) -> None:
    document = {"machine": machine, "settings": settings,
                "results": [row.as_json() for row in rows]}
    atomic_write_text(path, json.dumps(document, indent=2) + "\n")
