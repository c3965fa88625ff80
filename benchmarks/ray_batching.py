"""What batching the whisker rays across ticks would save: the recorded batches replayed.

Records the first samples of the ``sim`` suite's first training batch, keeps every whisker
``rayTestBatch`` (the segments of one tick), then casts the same rays again in the same world,
one core, side by side in this run:

* per tick: one call per tick, as the simulator does;
* per whisk: the batches of 40 consecutive ticks in one call (what casting a whole whisk at
  once could at best give: the same rays, fewer calls);
* per ray: one call per ray (the per-call overhead, against the per-ray cost).

Prints microseconds per ray and per call and the ratios. Every ray's result is independent of
the batch it is in (checked here too), so only the time differs.

    python benchmarks/ray_batching.py [--samples 60] [--repeats 7]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import simulation.whiskers as whiskers_module
from simulation.arenas import get_arena
from simulation.recorder import WhiskEyeSim
from simulation.robot import WORLD_MASK
from simulation.suites import SUITES, batch_seed


def _record_batches(n_samples):
    real = whiskers_module.pybullet()
    batches = []

    class Recording:
        def __getattr__(self, name):
            return getattr(real, name)

        def rayTestBatch(self, starts, stops, **kw):
            batches.append((np.array(starts), np.array(stops)))
            return real.rayTestBatch(starts, stops, **kw)

    whiskers_module.pybullet = lambda: Recording()
    spec = SUITES["sim"][0]
    batch = spec.batches[0]
    sim = WhiskEyeSim(get_arena(spec.arena, spec.layout), seed=batch_seed(0, 0, 0))
    try:
        sim.record(n_samples, batch.start, region=batch.region)
    finally:
        whiskers_module.pybullet = lambda: real
    return sim, real, batches


def _cast(p, client, groups):
    out = []
    t0 = time.perf_counter()
    for starts, stops in groups:
        out.extend(p.rayTestBatch(starts, stops, collisionFilterMask=WORLD_MASK, numThreads=1,
                                  physicsClientId=client))
    return time.perf_counter() - t0, out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=60)
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    sim, p, batches = _record_batches(args.samples)
    starts = np.concatenate([b[0] for b in batches])
    stops = np.concatenate([b[1] for b in batches])
    n_rays = len(starts)
    layouts = {
        "per tick": batches,
        "per whisk": [(np.concatenate([b[0] for b in batches[i:i + 40]]),
                       np.concatenate([b[1] for b in batches[i:i + 40]]))
                      for i in range(0, len(batches), 40)],
        "per ray": [(starts[i:i + 1], stops[i:i + 1]) for i in range(n_rays)],
    }
    best, results = {}, {}
    for _ in range(args.repeats):  # interleaved repeats; the fastest of each
        for name, groups in layouts.items():
            seconds, res = _cast(p, sim.client, groups)
            best[name] = min(best.get(name, np.inf), seconds)
            results[name] = res
    sim.close()
    same = all(results[name] == results["per tick"] for name in layouts)
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"{n_rays} whisker rays in {len(batches)} batches ({n_rays / len(batches):.1f} rays a "
          f"batch) from {args.samples} samples; one core, load average {load:.1f}")
    for name, groups in layouts.items():
        t = best[name]
        print(f"  {name:<9} {len(groups):6d} calls  {1e3 * t:8.1f} ms  {1e6 * t / n_rays:6.2f} us a "
              f"ray  {1e6 * t / len(groups):8.2f} us a call  "
              f"{t / best['per tick']:5.2f}x the per-tick time")
    print(f"  identical results in every layout: {same}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
