"""skincli writes only its outputs and its cache folder: never beside the input, into
the bundled assets, into ../shared (read-only in CI, but root ignores the missing write
bits) or into its own package (compiled bytecode aside, which is Python's)."""

from __future__ import annotations

from pathlib import Path

import pytest

from skincli.cli import main
from tests.conftest import ARM, ROOT, SHARED

TWIST = ROOT / "assets" / "twist"


def listing(folder: Path) -> dict[str, int]:
    """Every file and folder under ``folder`` (hidden ones too) with its size."""
    if not folder.exists():
        return {}
    return {str(p.relative_to(folder)): (p.stat().st_size if p.is_file() else -1)
            for p in folder.rglob("*") if "__pycache__" not in p.parts}


def watched() -> list[Path]:
    return [ROOT / "assets", ARM, ROOT / "skincli"] + ([SHARED] if SHARED.is_dir() else [])


@pytest.mark.slow
def test_commands_write_nothing_beside_their_inputs(tmp_path):
    before = {folder: listing(folder) for folder in watched()}
    fox = SHARED / "fixtures" / "gltf" / "Fox.glb"
    out = tmp_path / "out"
    commands = [
        ["render", "--skinning", "cor", "--frames", "3", "--size", "64x48", "-o", out / "cor.png"],
        ["compare", str(TWIST), "-a", "twist", "--frames", "4", "--size", "96x64",
         "-o", out / "compare.png"],
        ["export", str(ARM), "-a", "bend", "--frames", "0:2", "--skinning", "cor", "-o", out / "arm.npz"],
        ["weights", str(ARM), "--dominant", "--size", "64x48", "-o", out / "weights.png"],
    ]
    if fox.is_file():
        commands.append(["export", str(fox), "-a", "Walk", "--frames", "0:1", "--skinning", "cor",
                         "-o", out / "fox.npz"])
    for command in commands:
        assert main([str(part) for part in command]) == 0, command
    jobs = tmp_path / "jobs.csv"
    jobs.write_text("name,rig,frames,size,skinning,output\n"
                    f"arm,{ARM},0:3,64x48,cor,arm.mp4\n"
                    f"cat,,2,64x48,dqs,cat.png\n")
    assert main(["batch", str(jobs), "-o", str(out / "batch"), "--workers", "1", "--quiet"]) == 0
    for folder in watched():
        assert listing(folder) == before[folder], f"something was written under {folder}"
