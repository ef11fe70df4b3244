"""deferred.defer_package: a package registered without running it runs whole, once,
when something first reads from it; its submodules import without it."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from concurrent.futures import ThreadPoolExecutor

import pytest

from skincli.deferred import defer_package
from tests.conftest import ROOT

PACKAGE = {
    # Its body reads a name of its own before setting it, as partially run modules may.
    "__init__.py": "import sys\nsys.modules[__name__ + '.runs'].count += 1\nfrom .parts import double\n"
                   "early = hasattr(sys.modules[__name__], 'value')\nvalue = double(21)\n",
    "runs.py": "count = 0\n",
    "parts.py": "def double(x):\n    return 2 * x\n",
}


@pytest.fixture
def package_on_path(tmp_path, monkeypatch):
    """Write a package named for the test into tmp_path; -> its name."""
    def write(name, files=PACKAGE):
        folder = tmp_path / name
        folder.mkdir()
        for file, text in files.items():
            (folder / file).write_text(text)
        monkeypatch.syspath_prepend(str(tmp_path))
        return name
    yield write
    for name in [m for m in sys.modules if m.startswith("deferred_probe")]:
        del sys.modules[name]


def test_submodules_import_before_the_package_runs_and_it_runs_once_when_read(package_on_path):
    name = package_on_path("deferred_probe_a")
    defer_package(name)
    runs = __import__(f"{name}.runs", fromlist=["count"])
    assert runs.count == 0  # the submodule imported; the package's body has not run
    package = sys.modules[name]
    with ThreadPoolExecutor(4) as readers:  # the first read runs it; the others wait for it
        values = list(readers.map(lambda _: package.value, range(4)))
    assert values == [42] * 4 and runs.count == 1
    assert package.double(5) == 10 and package.early is False and runs.count == 1


def test_a_package_that_fails_to_run_is_removed_as_a_failed_import_leaves_it(package_on_path):
    name = package_on_path("deferred_probe_b", {"__init__.py": "raise ValueError('broken')\n"})
    defer_package(name)
    with pytest.raises(ValueError, match="broken"):
        _ = sys.modules[name].anything  # the first attribute read runs the package
    assert name not in sys.modules


def test_imported_missing_or_plain_modules_are_left_alone(package_on_path):
    import json

    defer_package("json")
    assert sys.modules["json"] is json and hasattr(json, "dumps")
    defer_package("deferred_probe_missing")
    defer_package("deferred_probe_missing.child")
    assert "deferred_probe_missing" not in sys.modules
    sys.modules.pop("colorsys", None)
    defer_package("colorsys")  # a module, not a package: nothing to defer
    assert "colorsys" not in sys.modules


# numba's first kernel load in a fresh process, with scipy.linalg deferred (kernels._kernels)
SCIPY_LINALG_UNDER_NUMBA = textwrap.dedent("""
    import sys
    import numpy as np
    from skincli import kernels

    kernels.warm_up()
    print("scipy.linalg._basic" in sys.modules)

    import numba
    dot = numba.njit(lambda a, b: np.dot(a, b))  # numba's BLAS path still finds cython_blas
    a = np.arange(6.0).reshape(2, 3)
    print(np.array_equal(dot(a, a.T), a @ a.T))

    from scipy.linalg import inv
    print(np.allclose(inv([[2.0, 1.0], [1.0, 1.0]]), [[1.0, -1.0], [-1.0, 2.0]]))
""")


def test_numba_loads_kernels_without_running_scipy_linalg_which_works_when_used():
    pytest.importorskip("numba")
    pytest.importorskip("scipy")
    result = subprocess.run([sys.executable, "-c", SCIPY_LINALG_UNDER_NUMBA], cwd=ROOT,
                            capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["False", "True", "True"]
