"""SLAM back-end latency on one core: the RatSLAM step alone, and a whole online step with it.

1. The SLAM part alone (:meth:`multipred.slam.RatSLAM.step`, default 21 x 21 x 36 pose cells,
   20 relaxation loops): a synthetic run of ``--steps`` whisks lapping a 4 m circle with
   drifting odometry and place-coded 100-d views that recognise revisits (so view cells
   inject, experiences close loops and the map relaxes every step once closed). Median and p95
   per step, Numba kernels and the NumPy twin (the runtime's), against the 5 ms target.
2. A whole online step at the paper's model size (visual 10800 -> 1000 -> 300, tactile
   72 -> 50 -> 20, latent 100; weights from one short training epoch on random inputs, which
   does not change the arithmetic per step): :class:`multipred.online.OnlineLocaliser` with
   the back-end, warm start, ``--iters`` inference updates, and the NumPy-only runtime
   (exported float16 file) with it; median and p95 against the 50 ms target.

Usage::

    python benchmarks/bench_slam.py [--steps 1500] [--online-steps 200] [--iters 5]
        [--out results.json]

Thread counts are fixed to one before NumPy is imported. Figures come from this one run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=1500, help="steps of the SLAM-alone run")
    p.add_argument("--online-steps", type=int, default=200, help="steps of the online runs")
    p.add_argument("--iters", type=int, default=5, help="inference updates per online step")
    p.add_argument("--out", default=None, help="write the figures to this JSON file")
    return p.parse_args(argv)


ARGS = parse() if __name__ == "__main__" else None
if ARGS is not None:
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS",
                "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"

import numpy as np


def synthetic_run(n, seed=0, dim=100):
    """Lapping a circle of radius 2 m (one lap per 300 steps) with drifting odometry, and views
    that code the place (one of 24 sectors) plus noise."""
    from multipred.slam.se2 import between, compose, wrap

    rng = np.random.default_rng(seed)
    t = np.arange(n) * 2 * np.pi / 300
    truth = np.column_stack([2 * np.cos(t), 2 * np.sin(t), wrap(t + np.pi / 2)])
    odo = [truth[0]]
    for i in range(1, n):
        m = between(truth[i - 1], truth[i]) * (1 + rng.normal(0, 0.02, 3)) + [0, 0, 0.002]
        odo.append(compose(odo[-1], m))
    codes = rng.normal(size=(24, dim))
    sector = (np.floor((t % (2 * np.pi)) / (2 * np.pi) * 24)).astype(int)
    Z = codes[sector] + 0.1 * rng.normal(size=(n, dim))
    return truth, np.array(odo), Z


def _stats(ms):
    ms = np.asarray(ms)
    return {"median_ms": float(np.median(ms)), "p95_ms": float(np.percentile(ms, 95)),
            "n": int(ms.size)}


def slam_alone(steps):
    from multipred.analysis import ate_rmse
    from multipred.slam import RatSLAM

    truth, odo, Z = synthetic_run(steps)
    out = {}
    for backend in ("numba", "numpy"):
        slam = RatSLAM(view_threshold=0.1, backend=backend)
        slam.step(Z[0], odo[0])             # compile / warm up, then restart
        slam.reset()
        ms = []
        for z, o in zip(Z, odo):
            t0 = time.perf_counter()
            slam.step(z, o)
            ms.append(1e3 * (time.perf_counter() - t0))
        out[backend] = _stats(ms) | {
            "closures": int(slam.loop_closures.sum()), "experiences": slam.map.n_nodes,
            "ate_slam_m": ate_rmse(slam.trajectory(), truth),
            "ate_odometry_m": ate_rmse(odo, truth)}
    return out


def online(steps, iters):
    from multipred import MultiPredNet
    from multipred.export import export_model
    from multipred.online import OnlineLocaliser
    from multipred.runtime import load
    from multipred.slam import RatSLAM

    rng = np.random.default_rng(0)
    sizes = {"visual": [1000, 300], "tactile": [50, 20]}
    X = {"visual": rng.random((20, 10800), dtype=np.float32),
         "tactile": rng.random((20, 72), dtype=np.float32)}
    net = MultiPredNet(sizes, latent=100, seed=0, n_threads=1)
    net.fit(X, epochs=1, batch_size=10, progress=False)
    _truth, odo, _Z = synthetic_run(steps)
    samples = [{"visual": rng.random(10800, dtype=np.float32),
                "tactile": rng.random(72, dtype=np.float32)} for _ in range(steps)]
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        path = export_model(net, os.path.join(tmp, "m.npz"))
        locs = {"package": OnlineLocaliser(net, warm_start=True, amortised=False,
                                           max_iter=iters, slam=RatSLAM(view_threshold=0.1)),
                "runtime": load(path, warm_start=True, amortised=False, max_iter=iters,
                                slam=RatSLAM(view_threshold=0.1))}
        for name, loc in locs.items():
            loc.step(samples[0], odometry=odo[0])
            loc.reset()
            total, part = [], []
            for x, o in zip(samples, odo):
                r = loc.step(x, odometry=o)
                total.append(1e3 * r.latency)
            # the SLAM part inside the same loop: time it on the representations just made
            slam = RatSLAM(view_threshold=0.1, backend=loc.slam.backend)
            for x, o in zip(samples, odo):
                z = loc.step(x, odometry=o).z.astype(np.float64)
                t0 = time.perf_counter()
                slam.step(z, o)
                part.append(1e3 * (time.perf_counter() - t0))
            out[name] = {"step": _stats(total), "slam_part": _stats(part),
                         "backend": loc.slam.backend}
    return out


def main(args):
    res = {"slam_alone": slam_alone(args.steps),
           "online": online(args.online_steps, args.iters), "iters": args.iters,
           "cpu": os.uname().machine, "python": sys.version.split()[0]}
    a = res["slam_alone"]
    for b in ("numba", "numpy"):
        print(f"SLAM alone ({b}, 21x21x36, {a[b]['n']} steps, {a[b]['experiences']} "
              f"experiences, {a[b]['closures']} closures): median {a[b]['median_ms']:.2f} ms, "
              f"p95 {a[b]['p95_ms']:.2f} ms = {a[b]['median_ms'] / 5.0:.2f} x the 5 ms target; "
              f"ATE {a[b]['ate_slam_m']:.3f} m vs odometry {a[b]['ate_odometry_m']:.3f} m")
    for name, o in res["online"].items():
        print(f"online step with SLAM ({name}, paper size, {args.iters} iterations): median "
              f"{o['step']['median_ms']:.1f} ms, p95 {o['step']['p95_ms']:.1f} ms = "
              f"{o['step']['median_ms'] / 50.0:.2f} x the 50 ms target; SLAM part median "
              f"{o['slam_part']['median_ms']:.2f} ms ({o['backend']})")
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(res, fh, indent=1)
    return res


if __name__ == "__main__":
    main(ARGS)
