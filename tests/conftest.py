"""Shared fixtures. Rendering tests use OSMesa; set the platform before any import of
pyrender or OpenGL."""

import os
from pathlib import Path

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")

ROOT = Path(__file__).resolve().parent.parent
SHARED = ROOT.parent / "shared"
ARM = ROOT / "tests" / "data" / "arm"
CAT = ROOT / "assets" / "cat"


def pytest_configure(config):
    config.addinivalue_line("markers", "slow: takes more than a few seconds")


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
