"""``multipred simulate``: generate a data suite and write one ``.npz`` per set."""

from __future__ import annotations

import time

import numpy as np

HELP = "generate the simulated WhiskEye data suites (one .npz file per set)"
DESCRIPTION = (
    "Run the pybullet WhiskEye simulator to generate a data suite as the paper used it: "
    "'sim' (four-quadrant arena, 2400 training samples and 6 test sets of 400) or 'physical' "
    "(elliptical arena, 1270 training samples and 4 test sets of 73) or 'trial' (the sim arena's "
    "training set and one 3000-whisk run lapping the arena with wheel-odometry drift, to map "
    "with 'multipred slam'). Writes DIR/<set>.npz for "
    "every set (and, with --mat, the authors' .mat layout in DIR/<set>/). The same seed gives "
    "the same bytes; --scale shrinks every count for quick runs.")


def add_arguments(parser) -> None:
    from simulation.suites import suite_names

    parser.add_argument("--suite", choices=suite_names(), default="sim", help="which suite")
    parser.add_argument("--seed", type=int, default=0, help="suite seed (>= 0)")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="multiply every sample count (e.g. 0.05 for a quick run)")
    parser.add_argument("--out", required=True, metavar="DIR", help="output folder")
    parser.add_argument("--sets", nargs="+", metavar="SET", default=None,
                        help="generate only these sets (default: all)")
    parser.add_argument("--mat", action="store_true",
                        help="also write the authors' .mat layout (DIR/<set>/images.mat, ...)")
    parser.add_argument("--bag", metavar="BAGS", default=None,
                        help="also write every set as a ROS 2 bag, BAGS/<set>/, with "
                             "BAGS/topics.toml for 'multipred import-bag' (needs the 'ros' extra)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    parser.add_argument("--no-diagnostics", action="store_true",
                        help="skip the per-set data diagnostics (contact share, raw-feature RSA)")


def run(args) -> int:
    from multipred._optional import require
    from multipred._record import write_record
    from multipred.cli._output import check_folder_output, writing
    from multipred.data.matlab import write_matlab
    from simulation.suites import generate_suite

    if args.seed < 0:
        raise ValueError(f"--seed must be >= 0, got {args.seed}")
    if not np.isfinite(args.scale) or args.scale <= 0:
        raise ValueError(f"--scale must be a positive number, got {args.scale}")
    if args.sets is not None:
        from simulation.suites import suite_sizes

        known = list(suite_sizes(args.suite))
        unknown = [s for s in args.sets if s not in known]
        if unknown:
            raise ValueError(f"--sets {' '.join(unknown)}: not a set of suite {args.suite!r} "
                             f"(its sets: {', '.join(known)})")
    if args.bag is not None:
        from multipred.data.bags.writer import check_new_folder, write_suite_bags

        require("rosbags", "simulate --bag")
        check_new_folder(args.bag)
    out = check_folder_output(args.out, command="simulate", data_output=True)
    with writing(out):
        suite = _simulate(args, out, generate_suite, write_matlab)
        if args.bag is not None:
            print(f"bags: {write_suite_bags(suite, args.bag)}/<set>/ and topics.toml")
        files = [f"{n}.npz" for n in suite]
        if args.mat:
            files += [p.relative_to(out).as_posix() for n in suite for p in (out / n).iterdir()
                      if p.is_file()]
        write_record(out, "simulate", files, suite=args.suite, seed=args.seed,
                     scale=args.scale)
    if not args.no_diagnostics:
        print_diagnostics(suite)
        print_odometry(suite)
    return 0


def _simulate(args, out, generate_suite, write_matlab) -> dict:
    t0 = time.perf_counter()
    suite = generate_suite(args.suite, seed=args.seed, scale=args.scale,
                           progress=not args.no_progress, sets=args.sets)
    elapsed = time.perf_counter() - t0
    total = sum(len(d) for d in suite.values())
    print(f"suite {args.suite!r}, seed {args.seed}, scale {args.scale}: {total} samples in "
          f"{elapsed:.1f} s ({total / max(elapsed, 1e-9):.1f} samples/s) -> {out}/")
    print(f"{'set':<8}{'samples':>8}{'contact':>9}{'x range (m)':>16}{'y range (m)':>16}"
          f"{'stalls':>8}  file")
    for name, ds in suite.items():
        path = ds.save(out / f"{name}.npz")
        if args.mat:
            write_matlab(ds, out / name)
        lo, hi = ds.poses.min(0), ds.poses.max(0)
        touch = float(ds.contacts.any(axis=1).mean())
        stalls = sum(b["behaviour"]["stalls"] for b in ds.meta["batches"])
        print(f"{name:<8}{len(ds):>8}{touch:>9.0%}{lo[0]:>8.2f}..{hi[0]:<6.2f}"
              f"{lo[1]:>8.2f}..{hi[1]:<6.2f}{stalls:>8}  {path.name}")
    return suite


def print_odometry(suite: dict) -> None:
    """Print the odometry-only trajectory error of each set recorded in one continuous run."""
    from simulation.suites import odometry_ate

    rows = [(name, odometry_ate(ds)) for name, ds in suite.items()
            if len(ds.meta.get("batches", [])) == 1 and len(ds) >= 3]
    if not rows:
        return
    print("odometry alone (continuous recordings; ATE after a rigid SE(2) alignment):")
    for name, r in rows:
        print(f"  {name}: ATE {r['ate_rmse']:.3f} m, end error {r['final_error']:.3f} m over "
              f"{r['path_length']:.1f} m of path")


def print_diagnostics(suite: dict) -> None:
    """Print what each set's senses hold (contact statistics, raw-feature RSA vs random)."""
    from multipred.analysis.diagnostics import format_diagnostics
    from multipred.data import Preprocessor
    from multipred.experiments.data_report import suite_diagnostics

    pre = Preprocessor().fit(suite.get("train", next(iter(suite.values()))))
    diag = suite_diagnostics(suite, pre)
    small = [name for name in suite if name not in diag]
    if not diag:
        print("data diagnostics skipped: every set has fewer than 3 samples")
        return
    print("data diagnostics (raw features, rowwise RSA against the pose RDM, p < 0.001):")
    for line in format_diagnostics(diag):
        print("  " + line)
    if small:
        print(f"  (sets with fewer than 3 samples left out: {', '.join(small)})")
