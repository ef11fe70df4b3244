"""What the batch tests share: the jobs (3 rigs x 2 clips: the native arm, the Fox glTF and
a BVH walk, and the twist rig), job lists, rendering the same jobs by hand, comparing
outputs, and running `skincli batch` as a subprocess with faults injected from the test
side (tests/faults/sitecustomize.py). Tiny pictures (64x48) and few frames: the machine
has two cores."""

from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np

from skincli.cli import main
from skincli.files import is_temporary
from tests.conftest import ARM, ROOT, SHARED

TWIST = ROOT / "assets" / "twist"
FOX = SHARED / "fixtures" / "gltf" / "Fox.glb"
WALK = SHARED / "fixtures" / "bvh" / "cmu_12_01_walk.bvh"
SIZE = "64x48"
FAULTS = ROOT / "tests" / "faults"
PARTS = ".skincli-parts"

# name -> (rig, the job's own columns); outputs ending in / are PNG folders.
ARM_JOBS = {
    "arm-bend": (ARM, {"animation": "bend", "fps": "40", "output": "arm-bend/"}),  # 41 frames: 2 parts
    "arm-wave": (ARM, {"animation": "wave", "output": "arm-wave.mp4", "skeleton": "true"}),
}
TWIST_JOBS = {
    "twist-twist": (TWIST, {"animation": "twist", "frames": "0:12", "output": "twist.gif"}),
    "twist-bend": (TWIST, {"animation": "bend", "frames": "0:6", "fps": "48", "output": "twist-bend/",
                           "skinning": "dqs", "camera": "side"}),
}
SHARED_JOBS = {
    "fox-survey": (FOX, {"animation": "Survey", "frames": "0:6", "output": "fox-survey/"}),
    "fox-walk": (FOX, {"animation": "Walk", "frames": "0:8", "output": "fox-walk.mp4",
                       "floor": "grid"}),
    "bvh-start": (WALK, {"frames": "0:40", "output": "bvh-start/"}),  # 41 frames: 2 parts
    "bvh-later": (WALK, {"frames": "200:212", "output": "bvh-later.mp4", "camera": "front"}),
}


def write_csv(path: Path, jobs: dict) -> Path:
    columns = ["name", "rig"] + sorted({k for _, cols in jobs.values() for k in cols})
    with open(path, "w", newline="") as stream:
        writer = csv.DictWriter(stream, columns)
        writer.writeheader()
        for name, (rig, cols) in jobs.items():
            writer.writerow({"name": name, "rig": str(rig), **cols})
    return path


def write_jsonl(path: Path, jobs: dict) -> Path:
    lines = [json.dumps({"name": name, "rig": str(rig), **cols}) for name, (rig, cols) in jobs.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def render_by_hand(jobs: dict, folder: Path) -> None:
    """Each job with `skincli render`, its columns written out as options by hand."""
    for name, (rig, cols) in jobs.items():
        arguments = ["-q", "render", str(rig), "--size", SIZE]
        for key, value in cols.items():
            if key == "output":
                continue
            arguments += [f"--{key}"] if value == "true" else [f"--{key}", value]
        output = cols["output"]
        target = str(folder / output) + ("/" if output.endswith("/") else "")
        assert main(arguments + ["-o", target]) == 0, name


def run_batch(job_list: Path, outdir: Path, *options) -> int:
    return main(["batch", str(job_list), "-o", str(outdir), "-D", f"size={SIZE}", "--quiet",
                 *map(str, options)])


def report(outdir: Path) -> dict:
    return json.loads((outdir / "report.json").read_text())


def video_frames(path: Path) -> np.ndarray:
    import imageio.v3 as iio

    return np.stack(list(iio.imiter(path)))


def assert_same_outputs(jobs: dict, batch_dir: Path, reference: Path) -> None:
    for name, (_, cols) in jobs.items():
        output = cols["output"]
        ours, theirs = batch_dir / output, reference / output
        if output.endswith("/"):
            files = sorted(p.name for p in theirs.iterdir())
            assert sorted(p.name for p in ours.iterdir()) == files, name
            for file in files:
                assert (ours / file).read_bytes() == (theirs / file).read_bytes(), f"{name}/{file}"
        elif output.endswith(".mp4"):
            mine, expected = video_frames(ours), video_frames(theirs)
            assert len(mine) == len(expected), name
            np.testing.assert_array_equal(mine, expected, err_msg=name)
        else:
            assert ours.read_bytes() == theirs.read_bytes(), name


def stray_files(outdir: Path) -> list[Path]:
    """Temporaries (any name with "partial", files.is_temporary's or not), parts, the
    journal and the lock: what a finished batch must not leave."""
    return [p for p in outdir.rglob("*") if "partial" in p.name or is_temporary(p)
            or PARTS in p.parts or p.name in ("manifest.journal", ".skincli-batch.lock")]


def assert_nothing_stray(outdir: Path) -> None:
    assert stray_files(outdir) == []


def batch_command(job_list: Path, outdir: Path, *options) -> list[str]:
    return [str(Path(sys.executable).with_name("skincli")), "batch", str(job_list), "-o", str(outdir),
            "-D", f"size={SIZE}", *map(str, options)]


def fault_environment(faults: str = "", **extra) -> dict:
    """The environment of a batch subprocess whose workers meet ``faults``
    (SKINCLI_TEST_FAULTS) and that carries a tag (SKINCLI_TEST_TAG) to find its
    processes by."""
    path = os.pathsep.join(filter(None, [str(FAULTS), str(ROOT), os.environ.get("PYTHONPATH")]))
    return {**os.environ, "PYOPENGL_PLATFORM": "osmesa", "PYTHONPATH": path,
            "SKINCLI_TEST_FAULTS": faults, "SKINCLI_TEST_TAG": uuid.uuid4().hex, **extra}


def run_subprocess(command: list[str], env: dict, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run(command, env=env, capture_output=True, text=True, timeout=timeout)


def wait_for(condition, timeout: float = 120, what: str = "a state", process=None):
    """Poll ``condition`` until it is true (a file, a line, a process); fail after
    ``timeout`` seconds or when ``process`` ended first."""
    deadline = time.monotonic() + timeout
    while True:
        value = condition()
        if value:
            return value
        if process is not None and process.poll() is not None:
            raise AssertionError(f"the process ended (status {process.returncode}) before {what}")
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def markers(prefix: Path) -> list[Path]:
    """The marker files a fault made: PREFIX.0, PREFIX.1, ..."""
    return sorted(prefix.parent.glob(prefix.name + ".*"))
