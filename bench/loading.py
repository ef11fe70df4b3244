"""Loading a 1M-vertex skinned glTF: ``skincli.load`` of a GLB the benchmark writes
with skincli's own writer into a temporary folder (a 1000 x 1000 vertex sheet, 2M
triangles, 24 joints, 4 influences per vertex, one clip). Timed in this process after
one untimed load, so the file is in the page cache and the readers are imported:
the figure is parsing and building the rig, not the disk. A second figure is a whole
new process importing skincli and loading the file. With ../shared beside the
repository and ufbx installed, a third row loads Mixamo's Flair.fbx (1.8 MB binary FBX,
24,746 control points, a 1 s dance evaluated at 15 points per key interval)."""

from __future__ import annotations

import importlib.util
import sys
import tempfile
from pathlib import Path

from tests import rigs
from bench.report import Row
from bench.timing import measure, measure_command

TARGET_SECONDS = 2.0
FBX_TARGET_SECONDS = 0.5
FLAIR = Path(__file__).resolve().parents[2] / "shared" / "fixtures" / "fbx" / "Flair.fbx"


def run(runs: int, quick: bool) -> list[Row]:
    import skincli
    from skincli.formats.gltf import write_glb

    side = 300 if quick else 1000
    rig = rigs.skinned_grid(side, side)
    with tempfile.TemporaryDirectory(prefix="skincli-bench-") as folder:
        path = Path(folder) / "grid.glb"
        write_glb(rig, path)
        size_mb = path.stat().st_size / 1e6
        loaded = skincli.load(str(path))
        if loaded.mesh.vertex_count != rig.mesh.vertex_count:
            raise RuntimeError("the benchmark glTF did not load back whole")
        timing = measure(lambda: skincli.load(str(path)), min(runs, 5))
        fresh = measure_command([sys.executable, "-c", f"import skincli; skincli.load({str(path)!r})"],
                                min(runs, 3))
    vertices = rig.mesh.vertex_count
    label = f"{vertices / 1e6:.2g}M" if vertices >= 1e6 else f"{vertices // 1000}k"
    name = f"{label}-vertex glTF ({size_mb:.0f} MB, {len(rig.mesh.faces) / 1e6:.1f}M triangles) load"
    target = None if quick else TARGET_SECONDS
    return [Row("loading", name, timing.median, "s", target=target, higher_is_better=False,
                note="skincli.load, file in the page cache", median_s=timing.median,
                best_s=timing.best, runs=timing.runs),
            Row("loading", f"{name} in a new process", fresh.median, "s", target=target,
                higher_is_better=False, note="python -c 'import skincli; skincli.load(...)'",
                median_s=fresh.median, best_s=fresh.best, runs=fresh.runs)] + fbx_rows(runs)


def fbx_rows(runs: int) -> list[Row]:
    """Flair.fbx through the FBX reader, when the fixture and ufbx are there."""
    if not FLAIR.exists() or importlib.util.find_spec("ufbx") is None:
        return []
    import skincli

    timing = measure(lambda: skincli.load(str(FLAIR)), min(runs, 5))
    return [Row("loading", "Flair.fbx (1.8 MB FBX, 24,746 control points, 1 clip) load",
                timing.median, "s", target=FBX_TARGET_SECONDS, higher_is_better=False,
                note="skincli.load, file in the page cache", median_s=timing.median,
                best_s=timing.best, runs=timing.runs)]
