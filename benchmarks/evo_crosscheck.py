"""Cross-check the project's ATE and RPE against ``evo`` (the field's tool) on TUM files.

Reads ``truth.tum`` and one or more estimates (``slam.tum``, ``odometry.tum``) from a folder
written by ``multipred slam``, computes ATE (rigid alignment) and RPE (translation and rotation
over ``--delta`` whisks, every pair) with :mod:`multipred.analysis`, runs ``evo_ape tum REF EST
-a`` and ``evo_rpe tum REF EST --delta D --delta_unit f --all_pairs`` on the same files, and
prints both and their ratio. ``evo`` is not a dependency of multipred: install it anywhere (e.g.
``python -m venv /tmp/evo && /tmp/evo/bin/pip install evo``) and pass ``--evo-bin /tmp/evo/bin``.

Usage::

    python benchmarks/evo_crosscheck.py OUT_FOLDER [--evo-bin DIR] [--delta 10]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess

from multipred.analysis import ate_rmse, read_tum, rpe


def _evo_rmse(cmd):
    p = subprocess.run(cmd, capture_output=True, text=True, check=True)
    m = re.search(r"rmse\s+([0-9.eE+-]+)", p.stdout)
    if m is None:
        raise RuntimeError(f"no rmse in the output of {' '.join(cmd)}:\n{p.stdout}{p.stderr}")
    return float(m.group(1))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("folder")
    ap.add_argument("--evo-bin", default="", help="folder of the evo_ape / evo_rpe scripts")
    ap.add_argument("--delta", type=int, default=10)
    ap.add_argument("--estimates", nargs="+", default=["slam", "odometry"])
    args = ap.parse_args(argv)
    ref_path = os.path.join(args.folder, "truth.tum")
    _t, ref = read_tum(ref_path)
    ape = os.path.join(args.evo_bin, "evo_ape")
    rpe_bin = os.path.join(args.evo_bin, "evo_rpe")
    rows = []
    for name in args.estimates:
        est_path = os.path.join(args.folder, f"{name}.tum")
        _t, est = read_tum(est_path)
        ours = {"ATE": ate_rmse(est, ref)}
        r = rpe(est, ref, delta=args.delta)
        ours["RPE trans"], ours["RPE rot"] = r["translation_rmse"], r["rotation_rmse"]
        base = [rpe_bin, "tum", ref_path, est_path, "--delta", str(args.delta),
                "--delta_unit", "f", "--all_pairs"]
        theirs = {"ATE": _evo_rmse([ape, "tum", ref_path, est_path, "-a"]),
                  "RPE trans": _evo_rmse(base),
                  "RPE rot": _evo_rmse(base + ["-r", "angle_rad"])}
        for k, value in ours.items():
            rows.append((name, k, value, theirs[k]))
    print(f"{'estimate':<10}{'metric':<11}{'multipred':>12}{'evo':>12}{'ratio':>10}")
    for name, k, a, b in rows:
        print(f"{name:<10}{k:<11}{a:>12.6f}{b:>12.6f}{a / b if b else float('nan'):>10.6f}")
    return rows


if __name__ == "__main__":
    main()
