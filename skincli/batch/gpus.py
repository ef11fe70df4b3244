"""One GPU per worker: which EGL device each worker on a host renders with.

Contract:

- ``devices(environ)``: the EGL device ids this host lends to skincli: ``SKINCLI_EGL_DEVICES``
  ("0,2"), else ``CUDA_VISIBLE_DEVICES`` (a launcher's allocation, such as SLURM's; EGL
  numbers NVIDIA GPUs as CUDA does in the usual set-up, an assumption ``SKINCLI_EGL_DEVICES``
  overrides), else one per NVIDIA device node (``/dev/nvidia0``, ...). No GPU: ``[]``.
- ``slot_environment(slot, devices)``: what worker ``slot`` of a host sets so that it takes
  its own device (``EGL_DEVICE_ID``, which pyrender's EGL platform reads): devices in
  turn, so N workers on N GPUs use one each. ``CUDA_VISIBLE_DEVICES`` is left as it is:
  NVIDIA drivers that honour it for EGL would hide the very device named.
- ``claim(devices, folder)``: for workers started by someone else (``dask worker
  --nworkers N --preload skincli.batch.gpus``): the first device no other live process on
  this host holds, held (an flock on a file per device, released by the kernel when the
  process ends, so a restarted worker gets one again) for the process's life.
  ``dask_setup`` is the Dask preload hook that does it before anything opens a GL context.
"""

from __future__ import annotations

import glob
import os
import re
import tempfile
from pathlib import Path

_HELD: list = []  # open lock files: a device stays claimed while its file is open


def devices(environ=None) -> list[str]:
    """The EGL device ids for skincli's workers on this host."""
    environ = os.environ if environ is None else environ
    for name in ("SKINCLI_EGL_DEVICES", "CUDA_VISIBLE_DEVICES"):
        listed = environ.get(name)
        if listed is not None:
            return [d.strip() for d in listed.split(",") if d.strip() not in ("", "-1")]
    nodes = [int(m.group(1)) for path in glob.glob("/dev/nvidia[0-9]*")
             if (m := re.fullmatch(r"/dev/nvidia(\d+)", path))]
    return [str(n) for n in sorted(nodes)]


def slot_environment(slot: int, devices: list[str]) -> dict:
    """The settings that give worker ``slot`` its own device (none without devices)."""
    if not devices:
        return {}
    return {"EGL_DEVICE_ID": devices[slot % len(devices)]}


def claim(devices: list[str], folder=None) -> str | None:
    """A device no other live process on this host holds, held from now on; None when
    there are no devices. With more workers than devices they share, in turn."""
    import fcntl

    if not devices:
        return None
    folder = Path(folder or Path(tempfile.gettempdir()) / f"skincli-gpus-{os.getuid()}")
    folder.mkdir(parents=True, exist_ok=True)
    for device in devices:
        handle = open(folder / f"{device}.lock", "a")
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        _HELD.append(handle)
        return device
    return devices[os.getpid() % len(devices)]  # all held: share one


def dask_setup(worker=None) -> None:
    """Dask's preload hook (``--preload skincli.batch.gpus``): this worker's device,
    before its first task opens a GL context."""
    device = claim(devices())
    if device is not None:
        os.environ["EGL_DEVICE_ID"] = device
