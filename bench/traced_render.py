"""One ``skincli`` command run in this process, with the machine's busy CPU time sampled
every 10 ms (Linux's /proc/stat) and the moment the first picture reaches the writer:
how long a render's start (imports, the rig, the camera fit, GL) keeps the frames
waiting, and how many cores the frames keep busy after it. bench_parallel works out
from these the most that any number of processes could gain (Amdahl's law).

    python bench/traced_render.py OUT.jsonl -- -q render --frames 0:48 --fps 120 --jobs 1 -o x.mp4

Appends one line of JSON to OUT.jsonl: wall_s, first_frame_s, frames, busy_before_s and
busy_after_s (CPU-seconds of the whole machine, so run it on an otherwise idle one).
"""

from __future__ import annotations

import time

STARTED = time.perf_counter()

import json  # noqa: E402
import os  # noqa: E402
import sys  # noqa: E402
import threading  # noqa: E402

SAMPLE_SECONDS = 0.01


def busy_seconds() -> float:
    """CPU-seconds this machine's processes have run since boot: user, nice, system,
    irq and softirq; not idle, iowait, nor steal (another machine's, on a shared host)."""
    with open("/proc/stat") as stream:
        user, nice, system, _idle, _iowait, irq, softirq = (
            int(n) for n in stream.readline().split()[1:8])
    return (user + nice + system + irq + softirq) / os.sysconf("SC_CLK_TCK")


class Sampler(threading.Thread):
    """(seconds since start, busy CPU-seconds) every SAMPLE_SECONDS until stopped."""

    def __init__(self):
        super().__init__(daemon=True)
        self.samples, self.stopping = [], threading.Event()

    def run(self):
        while not self.stopping.is_set():
            self.samples.append((time.perf_counter() - STARTED, busy_seconds()))
            self.stopping.wait(SAMPLE_SECONDS)

    def busy_at(self, moment: float) -> float:
        return min(self.samples, key=lambda sample: abs(sample[0] - moment))[1]


def main(output: str, arguments: list[str]) -> int:
    sampler = Sampler()
    sampler.start()
    import skincli.write
    from skincli.__main__ import main as skincli_main

    frame_times = []
    write = skincli.write.FrameWriter.write

    def traced_write(self, frame):
        frame_times.append(time.perf_counter() - STARTED)
        return write(self, frame)

    skincli.write.FrameWriter.write = traced_write
    sys.argv = ["skincli", *arguments]  # run as the command itself is (its signals, its exit)
    status = skincli_main()
    wall = time.perf_counter() - STARTED
    sampler.stopping.set()
    sampler.join()
    sampler.samples.append((wall, busy_seconds()))
    if status or not frame_times:
        return status or 1
    first = frame_times[0]
    start, at_first, end = (sampler.busy_at(t) for t in (0.0, first, wall))
    with open(output, "a") as stream:
        stream.write(json.dumps({"wall_s": wall, "first_frame_s": first, "frames": len(frame_times),
                                 "busy_before_s": at_first - start,
                                 "busy_after_s": end - at_first}) + "\n")
    return 0


if __name__ == "__main__":  # workers started from a fork server import this file again
    separator = sys.argv.index("--")
    sys.exit(main(sys.argv[1], sys.argv[separator + 1:]))
