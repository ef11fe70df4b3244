"""Names a user types: bundled rigs named like files, clip and joint names matched
exactly or, when only one fits, ignoring case."""

import os

import numpy as np
import pytest

import skincli
from skincli.errors import SkincliError
from skincli.model import Clip, Skeleton
from skincli.rig import Rig
from tests.conftest import CAT, ROOT


def test_bundled_rigs_are_named_like_files(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert skincli.load("cat").source == str(CAT)
    assert skincli.load("twist").source == str(ROOT / "assets" / "twist")
    os.mkdir(tmp_path / "cat")  # a folder of that name here wins (and is no rig)
    with pytest.raises(SkincliError, match="no .*skel"):
        skincli.load("cat")


def rig_with_clips(*names):
    skeleton = Skeleton(["Hips", "hips_end"], [-1, 0], np.zeros((2, 3)), np.tile([0, 0, 0, 1.0], (2, 1)))
    clips = [Clip(n, np.array([0.0]), np.zeros((1, 2, 3)), np.tile([0, 0, 0, 1.0], (1, 2, 1)))
             for n in names]
    return Rig(skeleton, clips)


def test_a_clip_name_matches_ignoring_case_when_only_one_does():
    rig = rig_with_clips("Walk", "Run")
    assert rig.clip("walk").name == "Walk" and rig.clip("RUN").name == "Run"
    assert rig_with_clips("walk", "Walk").clip("Walk").name == "Walk"  # exact first
    with pytest.raises(SkincliError, match="ambiguous.*'walk'.*'Walk'"):
        rig_with_clips("walk", "Walk").clip("WALK")
    with pytest.raises(SkincliError, match="did you mean 'Walk'"):
        rig.clip("Wlak")


def test_a_joint_name_matches_ignoring_case_too():
    skeleton = rig_with_clips("a").skeleton
    assert skeleton.index("hips") == 0 and skeleton.index("HIPS_END") == 1
