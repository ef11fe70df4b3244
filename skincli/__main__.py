"""The ``skincli`` command (``python -m skincli`` runs the same).

A Ctrl-C while Python is still importing numpy, click and the rest must not print a
traceback: until ``cli.main`` installs its own handler, SIGINT and SIGTERM only set the
flag that ``main`` checks first. (The library itself never touches signal handlers.)
"""

import signal
import sys

from .progress import INTERRUPTED


def _remember(signum, frame):
    INTERRUPTED.set()


def main() -> int:
    from .cli import main as cli_main

    return cli_main()


# SIGINT first: a process seen to catch SIGTERM (which Python leaves alone) is past this.
signal.signal(signal.SIGINT, _remember)
signal.signal(signal.SIGTERM, _remember)

if __name__ == "__main__":
    sys.exit(main())
