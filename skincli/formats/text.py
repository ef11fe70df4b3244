"""Shared pieces of the line-based text readers: reading with line numbers for error
messages, and the shortest round-trip text of numbers for the writers."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import SkincliError
from ..files import atomic_write_bytes, atomic_write_text  # noqa: F401 (re-exported)


def read_bytes(path) -> bytes:
    """The file's bytes, or a one-line error for missing, unreadable or empty files."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise SkincliError("no such file", path, code="FILE_NOT_FOUND") from None
    except IsADirectoryError:
        raise SkincliError("is a folder, expected a file", path, code="FILE_NOT_FOUND") from None
    except OSError as error:
        raise SkincliError(f"cannot read: {error.strerror}", path, code="FILE_UNREADABLE") from None
    if not data.strip():
        raise SkincliError("file is empty", path, code="FILE_EMPTY")
    return data


def read_text(path) -> str:
    """The file as text, or a one-line error for missing, empty or binary files. A UTF-8
    byte-order mark (which some Windows editors write) is not part of the text."""
    data = read_bytes(path)
    if b"\0" in data[:4096]:
        raise SkincliError("binary data where text was expected", path, code="FILE_NOT_TEXT")
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as error:
        line = data[: error.start].count(b"\n") + 1
        raise SkincliError("not UTF-8 text", path, f"line {line}", "FILE_NOT_TEXT") from None


class Lines:
    """The meaningful lines of a text file (comments and blank lines dropped), each with
    its 1-based line number, read front to back."""

    def __init__(self, path, rows: list[tuple[int, list[str]]]):
        self.path = str(path)
        self.rows = rows
        self.position = 0
        self.line_no = 0

    @classmethod
    def open(cls, path, version: str) -> "Lines":
        rows = []
        for number, raw in enumerate(read_text(path).splitlines(), start=1):
            content = raw.split("#", 1)[0].split()
            if content:
                rows.append((number, content))
        lines = cls(path, rows)
        line_no, fields = lines.next_fields("the version line")
        kind, expected = version.rsplit(" ", 1)
        if fields[0] != kind:
            raise lines.error(line_no, f"not a {kind} file: expected {version!r} first",
                              "FILE_WRONG_FORMAT")
        if fields[1:] != [expected]:
            raise lines.error(line_no, f"unsupported version {' '.join(fields[1:])!r} "
                              f"(this skincli reads {version!r})", "FILE_VERSION")
        return lines

    def error(self, line_no, message: str, code: str) -> SkincliError:
        return SkincliError(message, self.path, None if line_no is None else f"line {line_no}", code)

    def at_end(self) -> bool:
        return self.position >= len(self.rows)

    def next_fields(self, expected: str) -> tuple[int, list[str]]:
        if self.at_end():
            last = self.rows[-1][0] if self.rows else 0
            raise self.error(last, f"file ends early: expected {expected}", "FILE_TRUNCATED")
        self.line_no, fields = self.rows[self.position]
        self.position += 1
        return self.line_no, fields

    def expect_end(self) -> None:
        if not self.at_end():
            line_no, fields = self.rows[self.position]
            raise self.error(line_no, f"unexpected {' '.join(fields[:3])!r} after the last entry "
                             "(is a count too small?)", "FILE_EXTRA_DATA")

    def header_word(self, key: str) -> str:
        line_no, fields = self.next_fields(f"'{key} ...'")
        if fields[0] != key or len(fields) != 2:
            raise self.error(line_no, f"expected '{key} VALUE'", "FILE_SYNTAX")
        return fields[1]

    def header_int(self, key: str, maximum: int) -> int:
        word = self.header_word(key)
        if not (word.isascii() and word.isdigit()):
            raise self.error(self.line_no, f"{key} must be a whole number, got {shown(word)}",
                             "FILE_SYNTAX")
        if len(word) > len(str(maximum)) or int(word) > maximum:
            raise self.error(self.line_no, f"{key} {shown(word, quote=False)} is too large to be real "
                             f"(at most {maximum})", "FILE_SIZE_LIMIT")
        return int(word)

    def header_float(self, key: str) -> float:
        word = self.header_word(key)
        return self.floats(self.line_no, [word])[0]

    def floats(self, line_no: int, words: list[str]) -> list[float]:
        return finite_floats(words, line_no, self.error)

    def number_table(self, rows: int, columns: int, what: str) -> np.ndarray:
        """The next ``rows`` lines as a (rows, columns) float array, fast when they are
        well formed; otherwise the first bad line is named."""
        chunk = self.rows[self.position:self.position + rows]
        if len(chunk) < rows:
            last = chunk[-1][0] if chunk else self.line_no
            raise self.error(last, f"file ends after {len(chunk)} of {rows} {what} lines",
                             "FILE_TRUNCATED")
        self.position += rows
        self.line_no = chunk[-1][0] if chunk else self.line_no
        if all(len(fields) == columns for _, fields in chunk):
            words = [w for _, fields in chunk for w in fields]
            try:
                table = np.array(words, dtype=np.float64)
                if np.all(np.isfinite(table)) and not any("_" in w for w in words):
                    self.expect_end()
                    return table.reshape(rows, columns)
            except ValueError:
                pass
        for index, (line_no, fields) in enumerate(chunk):
            if len(fields) != columns:
                raise self.error(line_no, f"{what} {index}: expected {columns} numbers, "
                                 f"found {len(fields)}", "FILE_SYNTAX")
            self.floats(line_no, fields)
        raise AssertionError("unreachable: a bad line was not found")


def finite_floats(words: list[str], line_no: int, error) -> list[float]:
    """The words of line ``line_no`` as numbers; ``error(line_no, message, code)`` makes
    the exception raised for a word that is not a number, or for NaN or infinity.

    A number is decimal: an optional sign, digits with an optional point, an optional
    exponent (``1``, ``-0.5``, ``.5``, ``2.``, ``1e-3``, ``+2.5E4``). Python's own
    extras are not numbers here: ``1_0`` (digit grouping) is refused, and ``nan`` /
    ``inf`` / ``infinity`` are refused as not finite."""
    try:
        values = [_float(w) for w in words]
    except ValueError:
        bad = next(w for w in words if not _is_float(w))
        raise error(line_no, f"{shown(bad)} is not a number", "FILE_SYNTAX") from None
    if not all(np.isfinite(values)):
        raise error(line_no, "NaN or infinite value", "ACCESSOR_NON_FINITE")
    return values


def _float(word: str) -> float:
    if "_" in word:  # float() reads "1_0" as 10; no other reader of these files would
        raise ValueError(word)
    return float(word)


def _is_float(word: str) -> bool:
    try:
        _float(word)
        return True
    except ValueError:
        return False


def shown(word: str, limit: int = 24, quote: bool = True) -> str:
    """A word of the file as a message quotes it: cut when long (a 300-digit count)."""
    if len(word) <= limit:
        return repr(word) if quote else word
    start = repr(word[:limit - 8]) if quote else word[:limit - 8]
    return f"{start}... ({len(word)} characters)"


def format_numbers(values) -> str:
    """Shortest round-trip text of float64 values; identical inputs give identical text,
    which keeps generated assets reproducible bit for bit."""
    return " ".join(repr(float(v)) if v != 0 else "0" for v in np.asarray(values).ravel())
