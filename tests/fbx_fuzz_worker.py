"""Mutated FBX files through the reader, in a process of its own (a crash of the C
loader must fail tests/test_fbx.py, not kill pytest). Usage:

    python tests/fbx_fuzz_worker.py FOLDER SEED COUNT BASE...

Each example mutates one BASE file (byte flips, 4-byte words overwritten with special
numbers, truncation at a random point or near the start), reads it with skincli.load,
and must end as a Rig whose model invariants hold (tests/test_fuzz.py's checks) or as a
one-line SkincliError naming the file. Prints one JSON line {"outcomes": {...}}; any
other outcome prints the seed and example and exits 1.
"""

from __future__ import annotations

import json
import struct
import sys
import traceback
from collections import Counter
from pathlib import Path

import numpy as np

SPECIAL_WORDS = [0, 1, 2, 255, 65535, 2**31 - 1, 2**31, 2**32 - 1, 0x7FC00000, 0x7F800000]


def mutate(rng: np.random.Generator, data: bytes) -> bytes:
    data = bytearray(data)
    for _ in range(int(rng.integers(1, 4))):
        kind = rng.choice(["flip", "word", "truncate", "head"])
        if kind == "flip" and data:
            data[int(rng.integers(len(data)))] = int(rng.integers(256))
        elif kind == "word" and len(data) >= 4:
            at = int(rng.integers(len(data) - 3))
            struct.pack_into("<I", data, at, int(rng.choice(SPECIAL_WORDS)))
        elif kind == "truncate":
            data = data[:int(rng.integers(len(data) + 1))]
        else:  # the header and first records, where sizes and versions are declared
            at = int(rng.integers(min(len(data), 600) or 1))
            if at < len(data):
                data[at] = int(rng.integers(256))
    return bytes(data)


def check(rig) -> None:
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
    from tests.test_fuzz import check_invariants

    check_invariants(rig)
    for clip in rig.animations[:1]:
        pose = rig.sample(np.array([clip.start, clip.start + clip.duration / 2]), 0)
        if rig.mesh is not None:
            rig.deform(pose)


def main(folder: str, seed: str, count: str, *bases: str) -> int:
    import skincli
    from skincli.errors import SkincliError

    rng = np.random.default_rng(int(seed))
    originals = [Path(b).read_bytes() for b in bases]
    outcomes: Counter = Counter()
    for example in range(int(count)):
        base = int(rng.integers(len(originals)))
        path = Path(folder) / f"fuzz{Path(bases[base]).suffix}"
        path.write_bytes(mutate(rng, originals[base]))
        try:
            rig = skincli.load(path)
        except SkincliError as error:
            text = str(error)
            if "\n" in text or not error.finding.file or error.code == "FBX_MALFORMED":
                print(f"seed {seed} example {example}: bad error {error.code}: {text!r}")
                return 1
            outcomes[error.code] += 1
            continue
        except Exception:
            print(f"seed {seed} example {example} ({bases[base]}): {traceback.format_exc()}")
            return 1
        try:
            check(rig)
        except Exception:
            print(f"seed {seed} example {example}: invariant broken\n{traceback.format_exc()}")
            return 1
        outcomes["read"] += 1
    print(json.dumps({"outcomes": outcomes}))
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
