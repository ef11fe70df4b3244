"""Run a command (the test suite) several times in a row while every core is kept busy.

    python tools/stress.py [--runs 3] [--burners N] -- COMMAND ...

A shared CI machine runs the suite while its neighbours load the same cores: timing
changes, processes are scheduled in other orders. Tests must pass anyway. This starts
one busy-looping process per core (``--burners``, default all cores), runs COMMAND
``--runs`` times, prints each run's last line (pytest's summary) and stops at the first
failure; the exit status is that run's.
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import subprocess
import sys
import time


def burn() -> None:
    """Keep one core busy until killed."""
    value = 0
    while True:
        value = (value * 1103515245 + 12345) % 2147483648


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--burners", type=int, default=os.cpu_count() or 2)
    parser.add_argument("command", nargs=argparse.REMAINDER)
    options = parser.parse_args(argv)
    command = options.command[1:] if options.command[:1] == ["--"] else options.command
    if not command:
        parser.error("give the command to run after --")
    burners = [multiprocessing.Process(target=burn, daemon=True) for _ in range(options.burners)]
    for process in burners:
        process.start()
    print(f"stress: {options.burners} busy processes; {options.runs} runs of {' '.join(command)}",
          flush=True)
    status = 0
    try:
        for run in range(1, options.runs + 1):
            started = time.monotonic()
            result = subprocess.run(command, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                    text=True)
            lines = result.stdout.strip().splitlines() or ["(no output)"]
            print(f"stress: run {run}: {lines[-1]}  [{time.monotonic() - started:.0f} s, "
                  f"exit {result.returncode}]", flush=True)
            if result.returncode != 0:
                print(result.stdout[-20000:], flush=True)
                status = result.returncode
                break
    finally:
        for process in burners:
            process.terminate()
        for process in burners:
            process.join()
    return status


if __name__ == "__main__":
    sys.exit(main())
