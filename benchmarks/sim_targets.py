"""The simulated data's targets (issue 11): does touch reach surfaces, and carry place?

For one suite, seed and scale: generates the suite, then prints per set the share of samples
with any whisker touching, whiskers touching per such sample, stalls (and whether the robot
ever stood still: the least head motion over any 30-sample window), blocked orients, dwells,
and the raw-feature RSA of touch, vision and the random control with the one-sided Wilcoxon p
of touch above random (:func:`multipred.experiments.data_report.suite_diagnostics`). For the
``sim`` suite also the loop-closure layout: the share of each test set's head positions within
0.3 m of another set's. ``--json FILE`` appends the numbers as one JSON line.

    python benchmarks/sim_targets.py --suite sim --seed 0 --scale 1.0 [--json out.jsonl]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from multipred.data import Preprocessor
from multipred.experiments.data_report import suite_diagnostics
from simulation import generate_suite


def least_motion(poses: np.ndarray, window: int = 30) -> float:
    """Smallest head motion (x range + y range + heading range) over any ``window`` samples."""
    if len(poses) <= window:
        return float("nan")
    return float(min(np.ptp(poses[i:i + window, 0]) + np.ptp(poses[i:i + window, 1])
                     + np.ptp(np.unwrap(poses[i:i + window, 2]))
                     for i in range(0, len(poses) - window + 1, 5)))


def overlaps(sets: dict, radius: float = 0.3) -> dict:
    """Share of set a's head positions within ``radius`` of one of set b's, for a < b."""
    pos = {k: v.poses[:, :2] for k, v in sets.items() if k != "train"}
    out = {}
    for a in pos:
        for b in pos:
            if a < b:
                d = np.hypot(pos[a][:, None, 0] - pos[b][None, :, 0],
                             pos[a][:, None, 1] - pos[b][None, :, 1])
                out[f"{a}~{b}"] = float((d.min(axis=1) < radius).mean())
    return out


def measure(suite: str, seed: int, scale: float) -> dict:
    t0 = time.perf_counter()
    sets = generate_suite(suite, seed=seed, scale=scale, progress=False)
    seconds = time.perf_counter() - t0
    diag = suite_diagnostics(sets, Preprocessor().fit(sets["train"]))
    out = {"suite": suite, "seed": seed, "scale": scale,
           "samples": sum(len(d) for d in sets.values()), "seconds": seconds, "sets": {}}
    for name, ds in sets.items():
        b = [x["behaviour"] for x in ds.meta["batches"]]
        total = {k: sum(x[k] for x in b) for k in ("stalls", "recoveries", "blocked_orients",
                                                    "dwells", "dwell_timeouts")}
        d = dict(diag.get(name, {}))
        d["n_rsa"] = d.pop("n", None)  # samples in the RSA (constant frames left out)
        out["sets"][name] = {"n": len(ds), **total, "stall_share": total["stalls"] / len(ds),
                             "least_motion_30": least_motion(ds.poses), **d}
    if suite == "sim":
        out["overlap"] = overlaps(sets)
    return out


def show(r: dict) -> None:
    print(f"suite {r['suite']!r}, seed {r['seed']}, scale {r['scale']}: {r['samples']} samples "
          f"in {r['seconds']:.1f} s")
    print(f"{'set':<7}{'n':>6}{'contact':>8}{'whisk':>6}{'stalls':>8}{'blocked':>8}{'dwells':>7}"
          f"{'still':>6}   touch rho/sig    vision rho/sig   random rho/sig   touch>random p")
    for name, d in r["sets"].items():
        rs = d.get("rsa")
        line = (f"{name:<7}{d['n']:>6}{d.get('contact_share', float('nan')):>8.1%}"
                f"{d.get('whiskers_per_contact') or float('nan'):>6.1f}"
                f"{d['stalls']:>4} {100 * d['stall_share']:>3.1f}%{d['blocked_orients']:>6}"
                f"{d['dwells']:>7}{d['least_motion_30']:>6.2f}")
        if rs:
            line += "".join(f"   {rs[m]['mean_rho']:6.3f} / {100 * rs[m]['fraction_significant']:5.1f}%"
                            for m in ("tactile", "visual", "random"))
            line += f"   {d['above_random']['tactile']:.1e}"
        print(line)
    if "overlap" in r:
        print("overlap (share within 0.3 m):", ", ".join(
            f"{k} {v:.2f}" for k, v in r["overlap"].items()))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--suite", default="sim", choices=["sim", "physical"])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--scale", type=float, default=1.0)
    parser.add_argument("--json", default=None, help="append the numbers to this file")
    args = parser.parse_args(argv)
    r = measure(args.suite, args.seed, args.scale)
    show(r)
    if args.json:
        with open(args.json, "a") as f:
            f.write(json.dumps(r, default=float) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
