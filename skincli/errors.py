"""Errors and findings about input files.

A reader that meets a problem either raises :class:`SkincliError` (the file cannot be
used) or records a warning :class:`Finding` on a :class:`Findings` list (the file is
usable after a repair such as renormalizing weights). Both name the file and the place
(line, joint, vertex, accessor) so the CLI can print one line a user can act on.
Codes follow the Khronos glTF-Validator's names where one exists.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass, field


@dataclass(frozen=True)
class Finding:
    code: str
    severity: str  # "error", "warning" or "note"
    message: str
    file: str | None = None
    place: str | None = None

    def line(self) -> str:
        location = ":".join(str(part) for part in (self.file, self.place) if part)
        return f"{location}: {self.message}" if location else self.message

    def as_dict(self) -> dict:
        return {"code": self.code, "severity": self.severity, "message": self.message,
                "file": self.file, "place": self.place}


class SkincliError(Exception):
    """A problem with the user's input or output paths; the CLI prints it as one line."""

    def __init__(self, message: str, file: str | None = None, place: str | None = None,
                 code: str = "INVALID_INPUT"):
        self.finding = Finding(code, "error", message, None if file is None else str(file),
                               None if place is None else str(place))
        super().__init__(self.finding.line())

    @property
    def code(self) -> str:
        return self.finding.code


@dataclass
class Findings:
    """Warnings and notes gathered while reading one file; errors raise at once. A
    warning is a repair (``--strict`` refuses it); a note says how a valid input was read
    where a reader could wonder (``inspect --check`` lists it; nothing refuses it)."""

    file: str | None = None
    items: list[Finding] = field(default_factory=list)

    def warn(self, code: str, message: str, place: str | None = None,
             file: str | None = None) -> None:
        self._add("warning", code, message, place, file)

    def note(self, code: str, message: str, place: str | None = None,
             file: str | None = None) -> None:
        self._add("note", code, message, place, file)

    def _add(self, severity, code, message, place, file) -> None:
        self.items.append(Finding(code, severity, message, str(file or self.file or "") or None,
                                  None if place is None else str(place)))



def unknown_name(kind: str, name: str, known: list[str], file: str | None = None) -> SkincliError:
    """An error for a misspelt joint or clip name that lists the close matches."""
    close = difflib.get_close_matches(name, known, n=3, cutoff=0.5)
    if close:
        hint = "did you mean " + ", ".join(repr(c) for c in close) + "?"
    else:
        shown = ", ".join(repr(k) for k in known[:8]) + (", ..." if len(known) > 8 else "")
        hint = f"known: {shown}" if known else f"there are no {kind}s"
    return SkincliError(f"no {kind} named {name!r}; {hint}", file, code=f"UNKNOWN_{kind.upper()}")


def match_name(kind: str, name: str, known: list[str], file: str | None = None) -> int:
    """The index of ``name`` among ``known``: an exact match, else the one name equal to
    it ignoring case. Several such names, or none, are errors that list the candidates
    or the close matches."""
    if name in known:
        return known.index(name)
    folded = [i for i, candidate in enumerate(known) if candidate.casefold() == name.casefold()]
    if len(folded) == 1:
        return folded[0]
    if folded:
        shown = ", ".join(repr(known[i]) for i in folded)
        raise SkincliError(f"{kind} name {name!r} is ambiguous ignoring case: {shown}", file,
                           code=f"AMBIGUOUS_{kind.upper()}")
    raise unknown_name(kind, name, known, file)
