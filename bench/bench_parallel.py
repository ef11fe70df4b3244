"""Parallel rendering benchmarks: ``skincli render`` of 240 cat frames to MP4 with
``--jobs 1``, ``--jobs 2`` and as the default run (``--jobs auto``), beside bare pyrender
drawing and encoding the same frames (bench/bare_video.py, its frames posed beforehand),
and two independent ``--jobs 1`` processes side by side, each drawing half the frames into
a video of its own: what two processes gain when they share no work and need no
coordination. And ``--jobs 1`` traced (bench/traced_render.py): when its first picture
reaches the writer and how many cores its frames keep busy after that, which bounds what
any number of processes can gain (``ceiling``). Also a 20-job ``skincli batch`` with 1
and 2 local workers. Wall time of whole processes, the median of a few runs, the variants
run in turn so a change in the machine's load hits them alike; also the CPU time one
process used (user + system, children included), which shows how much of the cores it
already keeps busy.

    .venv/bin/python bench/bench_parallel.py [--quick] [--runs N]

``run(quick)`` returns the figures as a dict for bench/run.py; ``rows(figures)`` turns
them into bench.report rows.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

# 48 key frames of the cat's walk (2 s) at 120 fps: 241 frames, the 240.
RENDER_FRAMES = ("0:48", 120)
QUICK_RENDER_FRAMES = ("0:12", 120)  # 61 frames


def skincli() -> str:
    candidate = Path(sys.executable).with_name("skincli")
    return str(candidate) if candidate.exists() else "skincli"


def timed(argv: list) -> tuple[float, float]:
    """(wall seconds, CPU seconds of the processes and their children) of one command,
    or of several (a list of argvs) started together, until the last has finished."""
    commands = argv if argv and isinstance(argv[0], list) else [argv]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    env = {**os.environ, "PYOPENGL_PLATFORM": os.environ.get("PYOPENGL_PLATFORM", "osmesa")}
    processes = [subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                  text=True, env=env) for command in commands]
    errors = [process.communicate()[1] for process in processes]
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    for command, process, error in zip(commands, processes, errors):
        if process.returncode != 0:
            raise RuntimeError(f"{' '.join(command)} failed: {error.strip()}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu


def alternate(variants: dict, runs: int) -> dict:
    """Run each variant (name -> (argv, cleanup)) ``runs`` times, in turn; one untimed
    warm-up each first (disk caches, numba's cache). -> name -> {median, best, cpu, runs}."""
    samples = {name: [] for name in variants}
    for round_number in range(runs + 1):
        for name, (argv, cleanup) in variants.items():
            cleanup()
            wall, cpu = timed(argv)
            if round_number:
                samples[name].append((wall, cpu))
    return {name: {"median_s": statistics.median(w for w, _ in values),
                   "best_s": min(w for w, _ in values),
                   "cpu_s": statistics.median(c for _, c in values),
                   "runs": len(values)}
            for name, values in samples.items()}


def bare_frames(path: Path, arguments: list[str]) -> None:
    """What bench/bare_video.py draws, into ``path`` (.npz): the frames, camera, lens and
    lights of ``skincli render`` with ``arguments``, posed by skincli's own plan."""
    import numpy as np

    from skincli.commands.render import render_command, request_of
    from skincli.render.gl import SKIN_COLOR, _add_lights, srgb_to_linear
    from skincli.run import Context, load_rig, render_setup
    from skincli.write import DEFAULT_CRF, ENCODER_PRESET

    with render_command.make_context("render", list(arguments)) as context:
        request = request_of(context.params)
    setup = render_setup(request, load_rig(request.rig, Context(quiet=True)), Context(quiet=True))
    plan = setup.plan(request.look, keep=True)
    chunks = list(plan.frames)
    shot = plan.shot

    class Lights:  # _add_lights with pyrender's light and scene.add standing in
        DirectionalLight = staticmethod(lambda color, intensity: intensity)
        add = staticmethod(lambda light: light)

    lights = _add_lights(Lights, Lights, request.look.light)
    np.savez(path, positions=np.concatenate([c.positions for c in chunks]).astype(np.float32),
             normals=np.concatenate([c.normals for c in chunks]).astype(np.float32),
             faces=setup.poser.rig.mesh.faces, poses=np.asarray(shot.poses),
             lens=[shot.yfov, shot.aspect, shot.znear, shot.zfar],
             light_poses=[pose for _, pose in lights], light_intensities=[i for i, _ in lights],
             color=srgb_to_linear(SKIN_COLOR), size=list(request.look.size), fps=setup.times.rate,
             crf=DEFAULT_CRF["mp4"], preset=ENCODER_PRESET)


def split_frames(frames: str) -> tuple[str, str]:
    """Key frames "a:b" -> its halves "a:m" and "m:b". Both draw the frame at m: the
    two halves are one frame more than the whole."""
    start, stop = (int(n) for n in frames.split(":"))
    middle = (start + stop) // 2
    return f"{start}:{middle}", f"{middle}:{stop}"


def render_figures(folder: Path, runs: int, quick: bool) -> dict:
    frames, fps = QUICK_RENDER_FRAMES if quick else RENDER_FRAMES
    output = folder / "cat.mp4"
    arguments = ["--frames", frames, "--fps", str(fps), "-o", str(output)]
    bare = folder / "bare.npz"
    bare_frames(bare, arguments)

    def argv(jobs):
        return [skincli(), "-q", "render", *arguments] + ([] if jobs is None else ["--jobs", str(jobs)])

    halves = [folder / "first-half.mp4", folder / "second-half.mp4"]

    def clean():
        for path in (output, *halves):
            path.unlink(missing_ok=True)

    variants = {f"jobs {j}": (argv(j), clean) for j in (1, 2)}
    variants["default"] = (argv(None), clean)
    variants["halves"] = ([[skincli(), "-q", "render", "--frames", half, "--fps", str(fps),
                            "--jobs", "1", "-o", str(path)]
                           for half, path in zip(split_frames(frames), halves)], clean)
    variants["bare"] = ([sys.executable, str(ROOT / "bench" / "bare_video.py"), str(bare),
                         str(output)], clean)
    traces = folder / "traces.jsonl"
    traced = Path("/proc/stat").exists()
    if traced:
        variants["jobs 1 traced"] = ([sys.executable, str(ROOT / "bench" / "traced_render.py"),
                                      str(traces), "--", *argv(1)[1:]], clean)
    figures = alternate(variants, runs)
    figures["frames"] = _frame_count(output)
    if traced:  # the first line is the untimed warm-up's
        figures["ceiling"] = ceiling([json.loads(line) for line in traces.read_text().splitlines()[1:]])
    return figures


def ceiling(traces: list[dict], cores: int | None = None) -> dict:
    """The most that spreading a render's frames over ``cores`` processes could gain
    (Amdahl's law), from traced ``--jobs 1`` runs: its start up to the first picture
    stays as it is, and the CPU time of everything after (drawing, encoding) is shared
    by every core with nothing lost. The second process's own start, GL context and
    pictures' trip back count as nothing, so no real ``--jobs`` reaches it."""
    from skincli.parallel import available_cores

    cores = cores or available_cores()
    runs = []
    for trace in traces:
        after = trace["wall_s"] - trace["first_frame_s"]
        best = trace["first_frame_s"] + trace["busy_after_s"] / cores
        runs.append({"wall_s": trace["wall_s"], "first_frame_s": trace["first_frame_s"],
                     "cores_after": trace["busy_after_s"] / after, "best_s": best,
                     "ratio": trace["wall_s"] / best})
    return {"cores": cores, "runs": runs,
            **{key: statistics.median(run[key] for run in runs)
               for key in ("wall_s", "first_frame_s", "cores_after", "best_s", "ratio")}}


def _frame_count(path: Path) -> int:
    import imageio.v3 as iio

    return sum(1 for _ in iio.imiter(path))


def batch_jobs(quick: bool) -> list[dict]:
    """20 jobs (6 quick) over the bundled rigs: the cat's two clips from five cameras to
    MP4, the twist rig's two clips with three skinning methods and views to PNG frames,
    at 320x240."""
    cameras = ["three-quarter", "front", "side", "top", "three-quarter"]
    jobs = []
    for index, camera in enumerate(cameras):
        for clip in ("walk", "idle"):
            jobs.append({"name": f"cat-{clip}-{index}", "rig": str(ROOT / "assets" / "cat"),
                         "animation": clip, "frames": "0:24", "camera": camera,
                         "output": f"cat-{clip}-{index}.mp4"})
    for index, (skinning, camera) in enumerate([("lbs", "front"), ("dqs", "front"), ("lbs", "top"),
                                                ("lbs", "side"), ("dqs", "side")]):
        for clip in ("twist", "bend"):
            jobs.append({"name": f"twist-{clip}-{index}", "rig": str(ROOT / "assets" / "twist"),
                         "animation": clip, "skinning": skinning, "camera": camera,
                         "output": f"twist-{clip}-{index}/"})
    return [jobs[i] for i in (0, 1, 10, 11, 14, 15)] if quick else jobs


def batch_figures(folder: Path, runs: int, quick: bool) -> dict:
    jobs = batch_jobs(quick)
    job_list = folder / "jobs.csv"
    columns = sorted({key for job in jobs for key in job})
    with open(job_list, "w", newline="") as stream:
        writer = csv.DictWriter(stream, columns)
        writer.writeheader()
        writer.writerows(jobs)
    outdir = folder / "batch"

    def argv(workers):
        return [skincli(), "batch", str(job_list), "-o", str(outdir), "--quiet", "--force",
                "-D", "size=320x240", "--workers", str(workers)]

    figures = alternate({f"workers {w}": (argv(w), lambda: shutil.rmtree(outdir, ignore_errors=True))
                         for w in (1, 2)}, runs)
    report = json.loads((outdir / "report.json").read_text())
    figures["jobs"] = len(jobs)
    figures["frames"] = report["summary"]["frames_rendered"]
    return figures


def run(quick: bool = False, runs: int | None = None) -> dict:
    """Every figure of this benchmark, as plain data."""
    runs = runs or (1 if quick else 3)
    with tempfile.TemporaryDirectory(prefix="skincli-bench-") as scratch:
        folder = Path(scratch)
        render = render_figures(folder, runs, quick)
        batch = batch_figures(folder, runs, quick)
    from skincli.parallel import available_cores

    cores = available_cores()
    return {
        "cores": cores, "quick": quick, "runs": runs,
        "load_average": list(os.getloadavg()),
        "render": {**render, "ratio": render["jobs 1"]["median_s"] / render["jobs 2"]["median_s"],
                   "halves_ratio": render["jobs 1"]["median_s"] / render["halves"]["median_s"],
                   "bare_ratio": render["bare"]["median_s"] / render["default"]["median_s"]},
        "batch": {**batch, "ratio": batch["workers 1"]["median_s"] / batch["workers 2"]["median_s"]},
    }


def rows(figures: dict) -> list:
    """bench.report rows: the --jobs 2 and 2-worker times beside their one-process runs."""
    from bench.report import Row

    render, batch = figures["render"], figures["batch"]
    one, two = render["jobs 1"], render["jobs 2"]
    solo, pair = batch["workers 1"], batch["workers 2"]
    default, bare, halves = render["default"], render["bare"], render["halves"]
    return [
        Row("end-to-end", f"skincli render cat {render['frames']} frames MP4 (default run)",
            default["median_s"], "s", bare["median_s"], "bare pyrender drawing + encoding",
            target=bare["median_s"], higher_is_better=False, median_s=default["median_s"],
            best_s=default["best_s"], runs=default["runs"],
            note="whole processes; bare pyrender given the frames posed, untimed"),
        Row("end-to-end", f"skincli render cat {render['frames']} frames MP4 --jobs 1",
            one["median_s"], "s", bare["median_s"], "bare pyrender drawing + encoding",
            higher_is_better=False, median_s=one["median_s"], best_s=one["best_s"],
            runs=one["runs"], note=f"used {one['cpu_s'] / one['median_s']:.2f} cores; bare "
            f"pyrender {bare['cpu_s'] / bare['median_s']:.2f}"),
        Row("end-to-end", f"skincli render cat {render['frames']} frames MP4 --jobs 2",
            two["median_s"], "s", one["median_s"], "--jobs 1", target=one["median_s"] / 1.3,
            higher_is_better=False, median_s=two["median_s"], best_s=two["best_s"], runs=two["runs"],
            note=f"--jobs 1 used {one['cpu_s'] / one['median_s']:.2f} cores; two independent "
            f"halves {render['halves_ratio']:.2f}x" + (
                f"; the ceiling {render['ceiling']['ratio']:.2f}x" if "ceiling" in render else "")),
        Row("end-to-end", "two independent --jobs 1 processes side by side, half the frames each",
            halves["median_s"], "s", one["median_s"], "--jobs 1", higher_is_better=False,
            median_s=halves["median_s"], best_s=halves["best_s"], runs=halves["runs"],
            note=f"--jobs 2 took {two['median_s'] / halves['median_s']:.2f}x their time"),
        *([] if "ceiling" not in render else [ceiling_row(render["ceiling"])]),
        Row("batch", f"skincli batch of {batch['jobs']} jobs ({batch['frames']} frames), 2 workers",
            pair["median_s"], "s", solo["median_s"], "1 worker", higher_is_better=False,
            median_s=pair["median_s"], best_s=pair["best_s"], runs=pair["runs"]),
    ]


def ceiling_row(ceiling: dict):
    from bench.report import Row

    return Row("end-to-end", f"--jobs ceiling on {ceiling['cores']} cores: --jobs 1's start, then "
               "its frames' CPU time on every core", ceiling["best_s"], "s", ceiling["wall_s"],
               "--jobs 1 traced", higher_is_better=False, median_s=ceiling["best_s"],
               runs=len(ceiling["runs"]),
               note=f"first picture at {ceiling['first_frame_s']:.2f} s; after it the frames kept "
               f"{ceiling['cores_after']:.2f} cores busy (whole machine, /proc/stat)")


def table(figures: dict) -> str:
    render, batch = figures["render"], figures["batch"]
    # Only the one-process CPU time is known: workers forked by multiprocessing's fork
    # server are not this benchmark's children, so their CPU time is not counted.
    lines = ["| measurement | 1 process | 2 processes | ratio | CPU used by 1 process |",
             "|---|---|---|---|---|"]
    for label, data, one, two, ratio in (
            (f"`skincli render` cat, {render['frames']} frames, 640x480 MP4 (--jobs)", render,
             "jobs 1", "jobs 2", "ratio"),
            ("the same frames, two independent `--jobs 1` halves side by side", render,
             "jobs 1", "halves", "halves_ratio"),
            (f"`skincli batch`, {batch['jobs']} jobs, {batch['frames']} frames, 320x240 (--workers)",
             batch, "workers 1", "workers 2", "ratio")):
        a, b = data[one], data[two]
        lines.append(f"| {label} | {a['median_s']:.2f} s | {b['median_s']:.2f} s | {data[ratio]:.2f}x "
                     f"| {a['cpu_s'] / a['median_s']:.2f} cores |")
    if "ceiling" in render:
        best = render["ceiling"]
        lines.append(f"| the ceiling: `--jobs 1` traced, its first picture at {best['first_frame_s']:.2f} s, "
                     f"then {best['cores_after']:.2f} cores busy, spread over {best['cores']} | "
                     f"{best['wall_s']:.2f} s | {best['best_s']:.2f} s | {best['ratio']:.2f}x | |")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="61 frames and 6 jobs, one run each.")
    parser.add_argument("--runs", type=int, help="Timed runs of each variant (default 3, quick 1).")
    parser.add_argument("--json", type=Path, help="Also write the figures here.")
    options = parser.parse_args(argv)
    os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    figures = run(options.quick, options.runs)
    print(f"{time.strftime('%Y-%m-%d')} · {figures['cores']} cores · median of {figures['runs']} run(s) "
          f"· load at the end {figures['load_average'][0]:.1f}\n")
    print(table(figures))
    if options.json:
        options.json.write_text(json.dumps(figures, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
