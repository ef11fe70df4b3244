"""Shared fixtures. Rendering tests use OSMesa; set the platform before any import of
pyrender or OpenGL."""

import os
from pathlib import Path

import pytest
from hypothesis import settings

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
# numba's compiled kernels stay in the user's cache between test runs (compiling them
# takes seconds); everything else skincli caches goes to a folder of this session.
os.environ.setdefault("NUMBA_CACHE_DIR", str(Path(os.environ.get("XDG_CACHE_HOME")
                                                  or Path.home() / ".cache") / "skincli" / "numba"))

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"
ARM = ROOT / "tests" / "data" / "arm"
CAT = ROOT / "assets" / "cat"


# Property tests are about values, never speed: no deadline (a loaded CI machine misses
# hypothesis's 200 ms), the same examples on every run and machine, no example database
# written into the checkout.
settings.register_profile("skincli", deadline=None, derandomize=True, database=None)
settings.load_profile("skincli")


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: takes more than a few seconds")


@pytest.fixture(autouse=True, scope="session")
def session_cache(tmp_path_factory):
    """skincli's cache folder for this test session (tests never write the user's)."""
    folder = tmp_path_factory.mktemp("skincli-cache")
    previous = os.environ.get("SKINCLI_CACHE_DIR")
    os.environ["SKINCLI_CACHE_DIR"] = str(folder)
    yield folder
    if previous is None:
        os.environ.pop("SKINCLI_CACHE_DIR", None)
    else:
        os.environ["SKINCLI_CACHE_DIR"] = previous


@pytest.fixture
def shared():
    """../shared, beside the repository; tests that need it skip without it."""
    if not SHARED.is_dir():
        pytest.skip("../shared (test fixtures beside the repository) is absent")
    return SHARED


@pytest.fixture
def arm_rig():
    import skincli

    return skincli.load(ARM)


@pytest.fixture(autouse=True)
def _loud_by_default(monkeypatch):
    """`skincli -q ...` run in-process sets progress's quiet flag for the whole process;
    every test starts with it off, so none depends on which tests ran before it."""
    from skincli import progress

    monkeypatch.setattr(progress, "_quiet", False)
