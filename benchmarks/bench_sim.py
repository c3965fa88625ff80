"""Samples per second of the WhiskEye simulator on the ``sim`` suite, on one core.

Runs every batch of the suite (``--quick``: at scale 0.05) and splits the wall time into
physics (kinematic collision-checked motion), rays (whisker ray casts, contact and deflection),
rendering (two eyes per sample), range (the infrared ring, once per sample) and behaviour
(attention, control, odometry). The remainder
(building arenas, bookkeeping) is shown as "other". Ratios are measured side by side in this run.

    python benchmarks/bench_sim.py [--quick] [--suite sim|physical]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulation.arenas import get_arena
from simulation.recorder import WhiskEyeSim
from simulation.suites import SUITES, batch_seed, scaled


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="scale 0.05 smoke run")
    parser.add_argument("--suite", default="sim", choices=sorted(SUITES))
    parser.add_argument("--scale", type=float, default=None)
    args = parser.parse_args(argv)
    scale = args.scale if args.scale is not None else (0.05 if args.quick else 1.0)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    parts = {"physics": 0.0, "rays": 0.0, "rendering": 0.0, "range": 0.0, "behaviour": 0.0}
    n_total, t0 = 0, time.perf_counter()
    per_set = []
    for i, spec in enumerate(SUITES[args.suite]):
        ts = time.perf_counter()
        arena = get_arena(spec.arena, spec.layout)
        n_set = 0
        for b, batch in enumerate(spec.batches):
            with WhiskEyeSim(arena, seed=batch_seed(0, i, b)) as sim:
                n = scaled(batch.n, scale)
                sim.record(n, batch.start, region=batch.region)
                for k in parts:
                    parts[k] += sim.timings.get(k, 0.0)
            n_set += n
        per_set.append((spec.name, n_set, time.perf_counter() - ts))
        n_total += n_set
    wall = time.perf_counter() - t0
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"suite {args.suite!r} at scale {scale}: {n_total} samples in {wall:.1f} s on one core "
          f"= {n_total / wall:.1f} samples/s (load average {load:.1f})")
    for name, n, t in per_set:
        print(f"  {name:<7} {n:>5} samples {t:7.1f} s  {n / t:6.1f} samples/s")
    other = wall - sum(parts.values())
    print("time split (share of wall time, ms per sample):")
    for k, v in list(parts.items()) + [("other", other)]:
        print(f"  {k:<10} {100 * v / wall:5.1f} %  {1000 * v / n_total:6.2f} ms")
    print(f"real time ratio: {n_total / wall:.0f}x the paper's simulator (about 1 sample/s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
