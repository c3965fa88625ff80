"""``multipred reproduce``: regenerate the paper's experiments and write a report."""

from __future__ import annotations

import shlex
from pathlib import Path

from multipred.experiments.models import MODEL_NAMES
from multipred.experiments.profiles import PROFILES, SUITES

HELP = "reproduce the paper's experiments end to end and write a report"
DESCRIPTION = (
    "Simulate the chosen data suite (or read --data), train MultiPredNet, JMVAE-zero and "
    "JMVAE-kl, score them with the random-representation control and template matching, and "
    "write OUT/report.md, OUT/metrics.json and OUT/figures/. Every stage is cached under "
    "OUT/stages keyed by a hash of its inputs: running the same command again skips finished "
    "stages, and changing a setting reruns only the stages that depend on it.")


def add_arguments(p):
    p.add_argument("--suite", choices=SUITES, default="sim",
                   help="data suite: 'sim' (four quadrants, 6 test sets; view cells and ROC), "
                        "'physical' (the elliptical arena, 4 test sets) or 'trial' (the SLAM "
                        "comparison on one long run: ATE, RPE, loop closures per front end)")
    p.add_argument("--profile", choices=sorted(PROFILES), default="quick",
                   help="'quick': reduced counts and epochs (minutes); 'paper': the paper's "
                        "settings (200 epochs, full data; hours)")
    p.add_argument("--out", default="runs/quick", help="output folder for the report and stages")
    p.add_argument("--seed", type=int, default=0, help="seed of data generation and of every model")
    p.add_argument("--seeds", type=int, nargs="+", default=None, metavar="S",
                   help="one complete run per seed into OUT/seed-<S>/ and OUT/report.md over "
                        "all of them (mean, sd, 95 %% interval; each claim judged per seed); "
                        "overrides --seed")
    p.add_argument("--data", default=None,
                   help="folder of existing data sets (train.npz, test1.npz, ... as written by "
                        "'multipred simulate', or the authors' .mat layout) instead of simulating")
    p.add_argument("--models", nargs="+", choices=MODEL_NAMES, default=None,
                   help="run only these models (default: all)")
    p.add_argument("--scale", type=float, default=None,
                   help="override the profile's data scale (fraction of the paper's counts)")
    p.add_argument("--epochs", type=int, default=None,
                   help="override the training epochs of every model")
    p.add_argument("--rows", nargs="+", default=None, metavar="ROW",
                   help="with --suite trial: run only these comparison rows (default: all: "
                        "odometry, multipred-both, multipred-visual, multipred-tactile, "
                        "jmvae-zero, jmvae-kl, pixels, vita, oracle)")
    p.add_argument("--modalities", nargs="+", default=None, metavar="NAME",
                   help="the senses the models use, by name (visual, tactile, range, "
                        "visual_right); default: the paper's visual and tactile, since this "
                        "command reproduces the paper (the paper's claims are judged only for "
                        "that pair)")
    p.add_argument("--quiet", action="store_true", help="no progress bars or stage lines")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="run independent stages (seeds x models) at the same time on a Dask "
                        "LocalCluster of N processes (needs the 'dask' extra)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run the stages on an existing Dask cluster; its workers need multipred "
                        "installed and OUT on a shared filesystem (needs the 'dask' extra)")


def run(args) -> int:
    from multipred._record import write_record
    from multipred.cli._options import check_seeds
    from multipred.cli._output import check_folder_output, writing
    from multipred.experiments.runner import reproduce

    check_seeds(args.seed, args.seeds)
    if args.scale is not None and not (0 < args.scale <= 1):
        raise ValueError(f"--scale must be in (0, 1], got {args.scale}")
    if args.epochs is not None and args.epochs < 1:
        raise ValueError(f"--epochs must be >= 1, got {args.epochs}")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be >= 1, got {args.workers}")
    if args.workers is not None and args.scheduler is not None:
        raise ValueError("give --workers or --scheduler, not both")
    if args.workers is not None or args.scheduler is not None:
        from multipred.experiments.dask_engine import _distributed

        _distributed()  # fail now, in one line naming the extra, not after simulating
    if args.rows is not None:
        from multipred.experiments.slam import ROWS

        names = [r[0] for r in ROWS]
        unknown = [r for r in args.rows if r not in names]
        if args.suite != "trial" or unknown:
            raise ValueError(f"--rows needs --suite trial and row names from {names}, got "
                             f"{args.rows}")
    if args.modalities is not None:
        from multipred.data.modalities import check_modalities

        check_modalities(args.modalities)
    if args.data is not None:
        _check_data(args.data, args.modalities)
    out = check_folder_output(args.out, command="reproduce", inputs=[args.data], owned=_a_run)
    with writing(out, lock=False):  # the stage cache locks each stage itself
        res = reproduce(args.suite, args.profile, out, seed=args.seed, seeds=args.seeds,
                        data=args.data, models=args.models, scale=args.scale,
                        epochs=args.epochs, quiet=args.quiet, workers=args.workers,
                        scheduler=args.scheduler, rows=args.rows,
                        modalities=args.modalities,
                        command=shlex.join(["multipred", *getattr(args, "_argv",
                                                                  ["reproduce"])]))
        if (out / "metrics.json").is_file() and (out / "report.md").is_file():
            write_record(out, "reproduce", ["metrics.json", "report.md"], suite=args.suite,
                         profile=args.profile)
    if not args.quiet and args.suite == "trial":
        for name, r in res.metrics["rows"].items():
            a = r["ate_rmse"]
            print(f"{name}: ATE {a['mean']:.3f} m (mean of {a['n']} seed(s))")
        print(f"report: {res.report}")
    elif not args.quiet:
        if "across_seeds" in res.metrics:
            claims = res.metrics["across_seeds"]["claims"].values()
            words = [c["verdict"] for c in claims if c["verdict"] != "not tested"]
            print(f"over {len(res.metrics['seeds'])} seeds: "
                  + ", ".join(f"{words.count(w)} {w}" for w in
                              ("reproduced", "mixed", "not reproduced"))
                  + f" of {len(words)} tested claims; report: {res.report}")
        else:
            claims = res.metrics["claims"].values()
            ok = sum(c["reproduced"] is True for c in claims)
            tested = sum(c["reproduced"] is not None for c in claims)
            print(f"{ok} of {tested} tested claims reproduced; report: {res.report}")
    return 0


def _check_data(data, modalities=None) -> None:
    """``--data`` must be a folder of sets (any layout ``train`` and ``evaluate`` read) holding
    a training set and at least one test set; checked before anything is written."""
    from multipred.data import load_suite

    path = Path(data)
    if path.is_file():
        raise ValueError(f"--data {path} is a file; reproduce needs a folder holding train.npz "
                         "and test sets (<set>.npz files or one .mat sub-folder per set)")
    if not path.is_dir():
        raise FileNotFoundError(f"--data {path}: no such folder")
    sets = load_suite(path)
    if "train" not in sets or len(sets) < 2:
        raise ValueError(f"--data {path} holds the sets {list(sets)}; reproduce needs 'train' "
                         "and at least one test set")
    if modalities is not None:
        from multipred.data.modalities import check_modalities, present

        for name, ds in sets.items():
            check_modalities(modalities, available=present(ds), where=f"--data set {name!r}")


def _a_run(folder: Path, record) -> bool:
    """An earlier run (of ``reproduce`` or ``combine``), which ``reproduce`` resumes."""
    if record is not None:
        return record["command"] in ("reproduce", "combine")
    # an interrupted run holds its stage cache (one seed: stages/; several: seed-<S>/stages/)
    return ((folder / "stages").is_dir() or (folder / "metrics.json").is_file()
            or any(q.is_dir() for q in folder.glob("seed-*/stages")))
