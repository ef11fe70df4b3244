"""Elementary functions from the C library, element by element, for float64 arrays.

numpy evaluates ``np.sin``, ``np.arccos``, ``np.exp`` and ``np.log2`` with its own SIMD
code on AVX-512 machines (Intel's SVML), which rounds differently in the last bit from
the C library that numpy uses on AVX2 machines and on the x86-64 baseline. Where such a
bit can reach a picture (slerp between keys, Euler angles read from a file, camera
angles) skincli calls these instead: the C library's functions, so every x86-64 machine
with FMA (every AVX2 or AVX-512 CPU) and the same C library gives the same bits. Large
arrays go through a compiled loop (numba, which calls the same C functions); small ones
through ``math``. Edge cases follow numpy: acos outside [-1, 1] and log2 of a negative
number give NaN, log2(0) gives -inf.
"""

from __future__ import annotations

import math

import numpy as np

# From this many elements the compiled loop beats calling math per element (~80 ns).
COMPILED_FROM = 4096


def _acos(x: float) -> float:
    return math.acos(x) if -1.0 <= x <= 1.0 else math.nan


def _log2(x: float) -> float:
    if x > 0:
        return math.log2(x)
    return -math.inf if x == 0 else math.nan


# name -> (the per-element function, its code in the compiled loop)
FUNCTIONS = {"sin": (math.sin, 0), "cos": (math.cos, 1), "acos": (_acos, 2), "exp": (math.exp, 3),
             "log2": (_log2, 4)}
_UFUNCS = {name: np.frompyfunc(function, 1, 1) for name, (function, _) in FUNCTIONS.items()}


def _apply(name: str, values) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    if values.size >= COMPILED_FROM:
        from . import kernels

        result = kernels.libm(FUNCTIONS[name][1], values)
        if result is not None:
            return result
    return np.asarray(_UFUNCS[name](values), dtype=np.float64)


def sin(values) -> np.ndarray:
    return _apply("sin", values)


def cos(values) -> np.ndarray:
    return _apply("cos", values)


def acos(values) -> np.ndarray:
    return _apply("acos", values)


def exp(values) -> np.ndarray:
    return _apply("exp", values)


def log2(values) -> np.ndarray:
    return _apply("log2", values)
