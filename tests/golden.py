"""Golden outputs: what the command line wrote before the redesign of issue 15, kept so
that any later restructuring can be checked to change nothing.

    python -m tests.golden record      # writes tests/data/golden/ (once, deliberately)

Each case is one skincli command; ``golden.json`` holds the sha256 of every file it
wrote (and of each decoded frame of a video), the machine's fingerprint, and for the
cases that can be kept small, the files themselves (pictures of the bundled rigs, a
subset of exported vertices) so that a machine whose CPU rounds differently can still
compare them within a tolerance.
"""

from __future__ import annotations

import hashlib
import json
import platform
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
GOLDEN = ROOT / "tests" / "data" / "golden"
SHARED = ROOT.parent / "shared"
FOX = SHARED / "fixtures" / "gltf" / "Fox.glb"
ARM = ROOT / "tests" / "data" / "arm"
TWIST = ROOT / "assets" / "twist"
SIZE = ("--size", "160x120")

# name -> (arguments, output file name, keep the file itself in the repository)
CASES = {
    "cat-skin-key": (["render", "--frames", "12", *SIZE], "out.png", True),
    "cat-skin-between": (["render", "--frames", "12.5", "--skeleton", *SIZE], "out.png", True),
    "cat-skeleton": (["render", "--mode", "skeleton", "--frames", "20", "--camera", "side", *SIZE],
                     "out.png", True),
    "cat-weights-mode": (["render", "--mode", "weights", "--frames", "30", *SIZE], "out.png", True),
    "cat-distortion": (["render", "--mode", "distortion", "--frames", "30", *SIZE], "out.png", True),
    "cat-bind-msaa": (["render", "--mode", "bind", "--antialias", "msaa", "--floor", "grid", *SIZE],
                      "out.png", True),
    "cat-dqs-orbit": (["render", "--skinning", "dqs", "--frames", "0:6", "--fps", "6", "--orbit",
                       *SIZE], "out.gif", True),
    "cat-cor-mp4": (["render", "--skinning", "cor", "--frames", "0:4", *SIZE], "out.mp4", False),
    "cat-weights-bone": (["weights", "--bone", "back_left_upper", *SIZE], "out.png", True),
    "cat-weights-dominant": (["weights", "--dominant", *SIZE], "out.png", True),
    "cat-weights-influences": (["weights", "--influences", *SIZE], "out.png", True),
    "twist-compare": (["compare", str(TWIST), "-a", "twist", "--frames", "24", "--camera", "front",
                       *SIZE], "out.png", True),
    "twist-compare-distortion": (["compare", str(TWIST), "-a", "bend", "--frames", "24",
                                  "--mode", "distortion", *SIZE], "out.png", True),
    "cat-export-lbs": (["export", "--frames", "0:3", "--fps", "48", "-a", "walk"], "out.npz", True),
    "cat-export-dqs": (["export", "--frames", "0:3", "--fps", "48", "--skinning", "dqs"], "out.npz",
                       True),
    "cat-export-cor": (["export", "--frames", "0:3", "--fps", "48", "--skinning", "cor"], "out.npz",
                       True),
    "arm-export-ply": (["export", str(ARM), "-a", "bend", "--times", "0,0.3,1"], "%02d.ply", True),
    "fox-walk": (["render", str(FOX), "-a", "Walk", "--frames", "7", *SIZE], "out.png", False),
    "fox-survey-skeleton": (["render", str(FOX), "-a", "Survey", "--frames", "10", "--mode",
                             "skeleton", *SIZE], "out.png", False),
    "fox-export-dqs": (["export", str(FOX), "-a", "Run", "--frames", "0:2", "--skinning", "dqs"],
                       "out.npz", False),
}
BATCH_JOBS = ("name,command,rig,animation,frames,size,mode,bone,skinning,output\n"
              f"arm,render,{ARM},bend,0:6,96x72,,,,arm.mp4\n"
              "catbone,weights,,,,96x72,,spine_02,,bone.png\n"
              "catnpz,export,,walk,0:2,,,,dqs,walk.npz\n"
              "catframes,render,,idle,0:3,96x72,skeleton,,,frames/\n")


def needs_shared(name: str) -> bool:
    return any(str(SHARED) in part for part in CASES[name][0])


def fingerprint() -> dict:
    """What decides the last bits of skincli's arithmetic on this machine."""
    import numpy
    from numpy._core import _multiarray_umath as umath

    model = ""
    try:
        model = next(line.split(":", 1)[1].strip() for line in open("/proc/cpuinfo")
                     if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": model, "machine": platform.machine(), "numpy": numpy.__version__,
            "simd": sorted(f for f in umath.__cpu_dispatch__ if umath.__cpu_features__.get(f))}


def run_case(name: str, folder: Path) -> list[Path]:
    """Run one case into ``folder``; -> the files it wrote, in order."""
    from skincli.cli import main

    arguments, output, _ = CASES[name]
    folder.mkdir(parents=True, exist_ok=True)
    status = main(["-q", *arguments, "-o", str(folder / output)])
    assert status == 0, f"{name}: exit status {status}"
    return sorted(p for p in folder.rglob("*") if p.is_file())


def run_batch(folder: Path) -> list[Path]:
    from skincli.cli import main

    jobs = folder / "jobs.csv"
    folder.mkdir(parents=True, exist_ok=True)
    jobs.write_text(BATCH_JOBS)
    status = main(["-q", "batch", str(jobs), "-o", str(folder / "out"), "--workers", "2"])
    assert status == 0, f"batch: exit status {status}"
    # The batch's own files, not the jobs' outputs: its records, and (since issue 19) the
    # gallery with its posters.
    skip = {"manifest.json", "report.json", ".skincli-batch.lock", "index.html"}
    return sorted(p for p in (folder / "out").rglob("*")
                  if p.is_file() and p.name not in skip and ".skincli-posters" not in p.parts)


def digests(path: Path) -> dict:
    """sha256 of the file, and for videos of each decoded frame (MP4 containers carry the
    encoder's version; the frames are what must not change)."""
    entry = {"sha256": hashlib.sha256(path.read_bytes()).hexdigest()}
    if path.suffix in (".mp4", ".gif"):
        entry["frames"] = [hashlib.sha256(frame.tobytes()).hexdigest() for frame in decoded(path)]
    return entry


def decoded(path: Path) -> list[np.ndarray]:
    import imageio.v3 as iio

    return [np.asarray(frame)[..., :3] for frame in iio.imiter(path)]


def record() -> None:
    import shutil
    import tempfile

    GOLDEN.mkdir(parents=True, exist_ok=True)
    document = {"fingerprint": fingerprint(), "cases": {}, "batch": {}}
    with tempfile.TemporaryDirectory() as scratch:
        scratch = Path(scratch)
        for name, (_, _, keep) in CASES.items():
            if needs_shared(name) and not SHARED.is_dir():
                raise SystemExit(f"{name} needs ../shared")
            files = run_case(name, scratch / name)
            document["cases"][name] = {str(f.relative_to(scratch / name)): digests(f) for f in files}
            if keep:
                for f in files:
                    target = GOLDEN / name / f.relative_to(scratch / name)
                    target.parent.mkdir(parents=True, exist_ok=True)
                    if f.suffix == ".npz":  # a subset of the vertices keeps the repository small
                        with np.load(f) as arrays:
                            np.savez_compressed(target, **subset(arrays))
                    else:
                        shutil.copyfile(f, target)
        files = run_batch(scratch / "batch")
        out = scratch / "batch" / "out"
        document["batch"] = {str(f.relative_to(out)): digests(f) for f in files}
    (GOLDEN / "golden.json").write_text(json.dumps(document, indent=1, sort_keys=True) + "\n")
    print(f"recorded {len(CASES)} cases and the batch into {GOLDEN}")


def subset(arrays) -> dict:
    """Every array of an export, positions and joints cut to every 97th vertex/joint row."""
    result = {}
    for key in arrays.files:
        value = arrays[key]
        if key == "positions":
            value = value[:, ::97]
        result[key] = value
    return result


if __name__ == "__main__":
    if sys.argv[1:] != ["record"]:
        raise SystemExit("usage: python -m tests.golden record")
    record()
