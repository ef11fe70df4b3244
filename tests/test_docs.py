"""The examples in docs/formats.md load as a rig and bend as they claim."""

import re

import numpy as np

import skincli
from tests.conftest import ROOT


def test_format_examples_form_a_working_rig(tmp_path):
    text = (ROOT / "docs" / "formats.md").read_text()
    blocks = dict(re.findall(r"```(skel|anim|weights|obj)\n(.*?)```", text, re.S))
    assert set(blocks) == {"skel", "anim", "weights", "obj"}
    for extension, body in blocks.items():
        (tmp_path / f"bar.{extension}").write_text(body)
    rig = skincli.load(tmp_path)
    assert rig.skeleton.names == ["root", "tip"]
    np.testing.assert_allclose(rig.deform(rig.sample(0.0)), rig.mesh.vertices, atol=1e-12)
    # At t = 1 s the tip joint (at x = 1) has turned 90 degrees about z: the vertex bound
    # only to it at (1, -0.1) swings to (1.1, 0); the half-and-half vertex moves half way.
    bent = rig.deform(rig.sample(1.0))
    np.testing.assert_allclose(bent[3], [1.1, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(bent[2], 0.5 * (np.array([1, 0.1, 0]) + np.array([0.9, 0, 0])), atol=1e-12)


def test_the_cats_parts_example_names_every_joint(tmp_path):
    from skincli.annotations import Parts

    text = (ROOT / "docs" / "annotations.md").read_text()
    (block,) = re.findall(r"```parts\n(.*?)```", text, re.S)
    (tmp_path / "parts.txt").write_text(block)
    rig = skincli.load(ROOT / "assets" / "cat")
    parts = Parts.read(tmp_path / "parts.txt", rig.skeleton.names)
    assert (parts.of_joint >= 0).all() and len(parts.names) == 7
