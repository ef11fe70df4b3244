"""What a rerun of a large finished batch costs (issue 19): N export jobs (1 frame of the
arm each, so the first run is quick too) run once, then the same batch again, which must
skip every job, deciding from sizes and times and hashing nothing; then again after N/100
outputs were touched (same bytes: only those are hashed) and after 10 were changed (those
run again).

    python bench/batch_rerun.py                 # 10,000 jobs
    python bench/batch_rerun.py --jobs 1000

Prints the seconds of each run (the whole `skincli batch` command, Python's start
included) and writes FOLDER/rerun.json.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
ARM = ROOT / "tests" / "data" / "arm"


def write_jobs(path: Path, count: int) -> None:
    with open(path, "w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["name", "command", "rig", "animation", "frames", "output"])
        for number in range(count):
            writer.writerow([f"e{number:05d}", "export", ARM, "bend", str(number % 40),
                             f"e{number:05d}.npz"])


def timed_batch(job_list: Path, outdir: Path, workers: int) -> tuple[float, dict]:
    command = [str(Path(sys.executable).with_name("skincli")), "batch", str(job_list), "-o",
               str(outdir), "--workers", str(workers), "--quiet"]
    started = time.perf_counter()
    done = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    seconds = time.perf_counter() - started
    if done.returncode != 0:
        raise SystemExit(f"batch failed ({done.returncode}): {done.stderr[-2000:]}")
    summary = json.loads((outdir / "report.json").read_text())["summary"]
    return round(seconds, 2), {k: summary[k] for k in ("done", "skipped", "failed")}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=10_000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--folder", type=Path, default=None)
    args = parser.parse_args(argv)
    folder = args.folder or Path(tempfile.mkdtemp(prefix="skincli-rerun-"))
    folder.mkdir(parents=True, exist_ok=True)
    job_list, outdir = folder / "jobs.csv", folder / "out"
    write_jobs(job_list, args.jobs)
    results = {"jobs": args.jobs, "workers": args.workers}
    results["first_run_s"], results["first_run"] = timed_batch(job_list, outdir, args.workers)
    results["rerun_s"], results["rerun"] = timed_batch(job_list, outdir, args.workers)
    outputs = sorted(outdir.glob("e*.npz"))
    later = time.time() + 10
    for path in outputs[::100]:
        os.utime(path, (later, later))
    results["touched"] = len(outputs[::100])
    results["rerun_touched_s"], results["rerun_touched"] = timed_batch(job_list, outdir, args.workers)
    for path in outputs[1::1000][:10]:
        data = bytearray(path.read_bytes())
        data[-30] ^= 0xFF
        path.write_bytes(bytes(data))
    results["changed"] = len(outputs[1::1000][:10])
    results["rerun_changed_s"], results["rerun_changed"] = timed_batch(job_list, outdir, args.workers)
    (folder / "rerun.json").write_text(json.dumps(results, indent=1) + "\n")
    print(json.dumps(results, indent=1))
    print(folder)
    return 0


if __name__ == "__main__":
    sys.exit(main())
