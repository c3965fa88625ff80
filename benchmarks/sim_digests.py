"""Digests of every field of two simulated suites, to compare two revisions byte for byte.

Generates the ``sim`` suite at scale 0.03 and the ``physical`` suite at scale 0.1 (seed 0) and
prints one line per set and field: shape, dtype and the first 20 hex digits of the SHA-256 of
its bytes, then one for the set's meta (without the package version). Run it with each
revision's packages first on the path and compare the outputs with ``diff``:

    PYTHONPATH=OTHER_TREE python benchmarks/sim_digests.py > old.txt
    python benchmarks/sim_digests.py > new.txt && diff old.txt new.txt
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
from pathlib import Path

if not os.environ.get("PYTHONPATH"):  # this checkout, unless another tree is asked for
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulation.suites import generate_suite


def main() -> int:
    for suite, scale in (("sim", 0.03), ("physical", 0.1)):
        for name, ds in generate_suite(suite, seed=0, scale=scale, progress=False).items():
            for key, arr in sorted(ds.arrays().items()):
                digest = hashlib.sha256(arr.tobytes()).hexdigest()[:20]
                print(suite, name, key, arr.shape, arr.dtype, digest)
            meta = {k: v for k, v in ds.meta.items() if k != "version"}
            text = json.dumps(meta, sort_keys=True, default=str).encode()
            print(suite, name, "meta", hashlib.sha256(text).hexdigest()[:20])
    return 0


if __name__ == "__main__":
    sys.exit(main())
