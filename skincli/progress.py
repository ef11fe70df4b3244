"""Progress on stderr for long work: frames done, rate and time left. Silent with
--quiet; on a terminal it redraws one line, elsewhere it prints a line now and then."""

from __future__ import annotations

import sys
import threading
import time

# Set by the command line's SIGINT/SIGTERM handler. The handler raises KeyboardInterrupt
# too, but a library that clears errors in C code (or catches every exception) can
# swallow it; every long loop advances a Progress, which raises it again.
INTERRUPTED = threading.Event()
# Set by the command line's --quiet: notes from deep inside the library stay silent too.
_quiet = False


def set_quiet(quiet: bool) -> None:
    global _quiet
    _quiet = bool(quiet)


def is_quiet() -> bool:
    return _quiet


class Progress:
    def __init__(self, total: int, label: str = "frames", quiet: bool = False, stream=None):
        self.total, self.label, self.quiet = total, label, quiet
        self.stream = stream or sys.stderr
        self.done = 0
        self.started = time.perf_counter()
        self.last_shown = 0.0
        self.interactive = getattr(self.stream, "isatty", lambda: False)()

    def advance(self, count: int = 1) -> None:
        if INTERRUPTED.is_set():
            raise KeyboardInterrupt
        self.done += count
        now = time.perf_counter()
        interval = 0.1 if self.interactive else 5.0
        if not self.quiet and (now - self.last_shown >= interval or self.done >= self.total):
            self.last_shown = now
            self._show(now)

    def _show(self, now: float) -> None:
        elapsed = max(now - self.started, 1e-9)
        rate = self.done / elapsed
        left = (self.total - self.done) / rate if rate > 0 else float("inf")
        width = 24
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "-" * (width - filled)
        text = (f"[{bar}] {self.done}/{self.total} {self.label}  {rate:.1f}/s  "
                f"{clock(elapsed)} elapsed, {clock(left)} left")
        end = "\r" if self.interactive and self.done < self.total else "\n"
        self.stream.write(("\r" if self.interactive else "") + text + end)
        self.stream.flush()

    def close(self) -> None:
        if not self.quiet and self.interactive and self.done < self.total:
            self.stream.write("\n")


def clock(seconds: float) -> str:
    """m:ss, or h:mm:ss from an hour on; "--:--" for a time not known."""
    if seconds == float("inf") or seconds != seconds:
        return "--:--"
    minutes, secs = divmod(int(round(seconds)), 60)
    hours, minutes = divmod(minutes, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


def note(message: str, quiet: bool = False) -> None:
    """A message for the user on stderr (results go to files or stdout)."""
    if not quiet:
        print(message, file=sys.stderr)
