"""Simulator speed of this checkout against another git revision, side by side in one run.

Every batch of the suite is recorded once by each side, in a fresh process per recording, the
two sides alternating (old first on even batches, new first on odd ones) so that the load of a
shared machine falls on both alike. Each process first records one untimed sample (loading
compiled kernels and other one-time costs of a process), then times building the arena and the
simulator and recording the batch. Prints samples per
second of each side over the whole suite and their ratio.

    python benchmarks/ab_sim.py --old REV [--scale 0.05] [--suite sim]

``REV`` is any git revision of this repository (e.g. the commit a branch started from); its
``simulation`` and ``multipred`` packages are extracted to a temporary folder and run from
there.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _worker(set_index: int, batch_index: int, scale: float, suite: str) -> None:
    from simulation.arenas import get_arena
    from simulation.recorder import WhiskEyeSim
    from simulation.suites import SUITES, batch_seed, scaled

    spec = SUITES[suite][set_index]
    batch = spec.batches[batch_index]
    n = scaled(batch.n, scale)
    with WhiskEyeSim(get_arena(spec.arena, spec.layout), seed=1) as sim:  # warm-up, untimed
        sim.record(1, batch.start, region=batch.region)
    t0 = time.perf_counter()
    arena = get_arena(spec.arena, spec.layout)
    with WhiskEyeSim(arena, seed=batch_seed(0, set_index, batch_index)) as sim:
        ds = sim.record(n, batch.start, region=batch.region)
    print(json.dumps({"n": len(ds), "seconds": time.perf_counter() - t0,
                      "range": getattr(ds, "range", None) is not None}))


def _extract(rev: str) -> str:
    folder = tempfile.mkdtemp(prefix="ab_sim_")
    archive = os.path.join(folder, "src.tar")
    try:
        subprocess.run(["git", "-C", str(ROOT), "archive", "-o", archive, rev, "simulation",
                        "multipred"], check=True, capture_output=True, text=True)
    except subprocess.CalledProcessError as err:
        raise SystemExit(f"ab_sim.py: cannot read revision {rev!r}: {err.stderr.strip()}") \
            from None
    with tarfile.open(archive) as tar:
        tar.extractall(folder, filter="data")
    return folder


def _run(tree: str, set_index: int, batch_index: int, scale: float, suite: str) -> dict:
    env = dict(os.environ, PYTHONPATH=tree)
    out = subprocess.run([sys.executable, __file__, "--worker", str(set_index), str(batch_index),
                          "--scale", str(scale), "--suite", suite], env=env, check=True,
                         capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", help="git revision to compare with (required)")
    parser.add_argument("--scale", type=float, default=0.05)
    parser.add_argument("--suite", default="sim")
    parser.add_argument("--worker", nargs=2, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.worker:
        _worker(*args.worker, args.scale, args.suite)
        return 0
    if not args.old:
        parser.error("--old REV is required")
    sys.path.insert(0, str(ROOT))
    from simulation.suites import SUITES

    trees = {"old": _extract(args.old), "new": str(ROOT)}
    totals = {side: {"n": 0, "seconds": 0.0} for side in trees}
    jobs = [(i, b) for i, spec in enumerate(SUITES[args.suite]) for b in range(len(spec.batches))]
    for k, (i, b) in enumerate(jobs):
        for side in (("old", "new") if k % 2 == 0 else ("new", "old")):
            res = _run(trees[side], i, b, args.scale, args.suite)
            totals[side]["n"] += res["n"]
            totals[side]["seconds"] += res["seconds"]
            print(f"  {SUITES[args.suite][i].name} batch {b} {side}: {res['n']} samples "
                  f"{res['seconds']:.2f} s (range recorded: {res['range']})", flush=True)
    rate = {side: t["n"] / t["seconds"] for side, t in totals.items()}
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"suite {args.suite!r} at scale {args.scale}, interleaved, one process per batch "
          f"(load average {load:.1f}):")
    for side in trees:
        print(f"  {side:<4} {totals[side]['n']} samples {totals[side]['seconds']:.1f} s = "
              f"{rate[side]:.1f} samples/s")
    print(f"  new / old speed: {rate['new'] / rate['old']:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
