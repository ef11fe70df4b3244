"""Faults injected into skincli's batch workers from the test side: a test puts this
folder on the PYTHONPATH of a batch (or `dask worker`) subprocess, and Python imports it
at start-up in that process and in every worker process it starts. Production code has
no hook for it: an import hook wraps functions of ``skincli.batch.tasks`` as that module
is imported.

    SKINCLI_TEST_FAULTS="write_part:exit:/tmp/x/killed:1;encode:stop:/tmp/x/stopped:1"

Each fault is FUNCTION:ACTION:MARKER:TIMES. The first TIMES calls (across all processes)
each create a marker file MARKER.0, MARKER.1, ... (O_EXCL: one process wins each) and
then act: ``exit`` ends the process at once (os._exit, as a crash or the OOM killer
would), ``stop`` stops it (SIGSTOP, as a hung GL driver would look). ``write_part``
faults before a part's frames are written; ``encode`` after the first frame went into
the output's writer (mid-encode: its temporary file exists).

    SKINCLI_TEST_WORKER_VERSION=9.9.9    # this process claims another skincli version
"""

import importlib.abc
import os
import signal
import sys

FAULTS = [f.split(":") for f in os.environ.get("SKINCLI_TEST_FAULTS", "").split(";") if f]
VERSION = os.environ.get("SKINCLI_TEST_WORKER_VERSION")


def _claim(marker: str, times: int) -> bool:
    for index in range(times):
        try:
            os.close(os.open(f"{marker}.{index}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            return True
        except FileExistsError:
            continue
    return False


def _act(action: str) -> None:
    if action == "exit":
        os._exit(70)
    if action == "stop":
        os.kill(os.getpid(), signal.SIGSTOP)


def _write_part(real, action, marker, times):
    def write_part(target, frames):
        if _claim(marker, times):
            _act(action)
        return real(target, frames)
    return write_part


def _encode(real, action, marker, times):
    def encode(frames, *args):
        def faulty():
            for index, frame in enumerate(frames):
                yield frame
                if index == 0 and _claim(marker, times):
                    _act(action)
        return real(faulty(), *args)
    return encode


WRAPPERS = {"write_part": _write_part, "encode": _encode}


def _patch_tasks(module) -> None:
    for function, action, marker, times in FAULTS:
        setattr(module, function, WRAPPERS[function](getattr(module, function), action, marker,
                                                     int(times)))
    if VERSION:
        import skincli

        skincli.__version__ = VERSION


class _Finder(importlib.abc.MetaPathFinder):
    """Finds skincli.batch.tasks as usual, and patches it once it has run."""

    def find_spec(self, name, path, target=None):
        if name != "skincli.batch.tasks":
            return None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        run = spec.loader.exec_module

        def exec_module(module):
            run(module)
            _patch_tasks(module)

        spec.loader.exec_module = exec_module
        return spec


if FAULTS or VERSION:
    sys.meta_path.insert(0, _Finder())
