"""Task functions for the worker-pool tests: module-level, so spawned workers import them."""

import os
import time


def setup(base):
    return base


def add(state, value):
    return state + value, os.getpid()


def fail(state, message):
    raise ValueError(message)


def fail_at(state, item):
    if item == 2:
        raise ValueError(f"item {item}")
    time.sleep(0.05)
    return item


def exit_once(state, marker, value):
    """End the worker abruptly the first time (creating ``marker``), else return value."""
    try:
        os.close(os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY))
    except FileExistsError:
        return value
    os._exit(3)


def slow_echo(state, item):
    marker, value = item
    time.sleep(0.02 * (value % 3))  # finish out of order
    if marker:
        return exit_once(state, marker, value)
    return value


def setup_exits():
    """A worker that dies while setting up, every time."""
    os._exit(4)


def environment(state, name):
    """A variable of the worker's environment, and the worker's pid."""
    return os.environ.get(name), os.getpid()


def compile_kernel(state, value):
    """Compile a numba function in the worker (as a cold cache makes it do) and run it:
    -> (value + 1, the worker's numba thread count)."""
    import numba

    plus_one = numba.njit(lambda x: x + 1)
    return plus_one(value), numba.get_num_threads()
