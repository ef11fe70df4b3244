"""The ``skincli`` command (``python -m skincli`` runs the same).

A Ctrl-C while Python is still importing numpy, click and the rest must not print a
traceback: until ``cli.main`` installs its own handler, SIGINT and SIGTERM only set the
flag that ``main`` checks first. (The library itself never touches signal handlers.)
"""

import gc
import signal
import sys

from .progress import INTERRUPTED


def _remember(signum, frame):
    INTERRUPTED.set()


def main() -> int:
    from .cli import main as cli_main

    status = cli_main()
    # Python's last garbage collection at exit walks every object that pyrender, numba and
    # scipy made: ~0.1 s after a render, for nothing (the process's memory goes with it).
    # Frozen objects are skipped; atexit handlers still run.
    gc.freeze()
    return status


# SIGINT first: a process seen to catch SIGTERM (which Python leaves alone) is past this.
signal.signal(signal.SIGINT, _remember)
signal.signal(signal.SIGTERM, _remember)

if __name__ == "__main__":
    sys.exit(main())
