"""``multipred combine``: one report over seeds from runs made separately."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

HELP = "combine separately made runs of several seeds into one report over seeds"
DESCRIPTION = (
    "Read finished runs of the same experiment (one-seed runs written by 'multipred reproduce "
    "--seed S', or runs over seeds written with --seeds), made on other machines, in other "
    "sessions or by other invocations, and write OUT/report.md, OUT/metrics.json and "
    "OUT/figures/ over all their seeds, exactly as 'multipred reproduce --seeds ...' would have "
    "written them. Nothing is recomputed. Each seed's report, metrics and figures are copied "
    "to OUT/seed-<S>/ (or linked with --link). The runs must agree in suite, profile, "
    "settings, data, test sets and models; the first difference is named.")


def add_arguments(p):
    p.add_argument("runs", nargs="+", metavar="RUN",
                   help="finished run folders (each with metrics.json)")
    p.add_argument("--out", required=True, help="output folder of the report over seeds")
    p.add_argument("--link", action="store_true",
                   help="link each seed's folder (relative symbolic link) instead of copying it")


def run(args) -> int:
    from multipred._record import write_record
    from multipred.cli._output import check_folder_output, writing
    from multipred.experiments.combine import combine_runs

    for r in args.runs:
        if not Path(r).is_dir():
            raise ValueError(f"RUN {r}: no such run folder")
    for r in args.runs:
        if args.out.strip() and _inside(Path(args.out).resolve(), Path(r).resolve()) and \
                not _run_over_seeds(Path(r), None):
            raise ValueError(f"--out {args.out} is or lies inside the one-seed run {r}, one of "
                             "the inputs; its report would be overwritten: choose another folder")
    out = check_folder_output(args.out, command="combine", owned=_run_over_seeds)
    command = shlex.join(["multipred", *getattr(args, "_argv", ["combine"])])
    with writing(out):
        m = combine_runs(out, args.runs, link=args.link, command=command)
        write_record(out, "combine", ["metrics.json", "report.md"], seeds=m["seeds"])
    verdicts = [c["verdict"] for c in m["across_seeds"]["claims"].values()
                if c["verdict"] != "not tested"]
    print(f"seeds {m['seeds']}: of {len(verdicts)} tested claims {verdicts.count('reproduced')} "
          f"reproduced in every seed, {verdicts.count('mixed')} mixed, "
          f"{verdicts.count('not reproduced')} not reproduced in any")
    print(f"report over seeds: {args.out}/report.md")
    return 0


def _inside(a: Path, b: Path) -> bool:
    return a == b or b in a.parents


def _run_over_seeds(folder: Path, record) -> bool:
    """A run over seeds (``reproduce --seeds`` or ``combine``), which ``combine`` may extend."""
    if record is not None and record["command"] not in ("combine", "reproduce"):
        return False
    try:
        return "per_seed" in json.loads((folder / "metrics.json").read_text())
    except (OSError, ValueError, TypeError):
        return False
