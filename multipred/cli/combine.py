"""``multipred combine``: one report over seeds from runs made separately."""

from __future__ import annotations

import shlex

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
    from multipred.experiments.combine import combine_runs

    command = shlex.join(["multipred", *getattr(args, "_argv", ["combine"])])
    m = combine_runs(args.out, args.runs, link=args.link, command=command)
    verdicts = [c["verdict"] for c in m["across_seeds"]["claims"].values()
                if c["verdict"] != "not tested"]
    print(f"seeds {m['seeds']}: of {len(verdicts)} tested claims {verdicts.count('reproduced')} "
          f"reproduced in every seed, {verdicts.count('mixed')} mixed, "
          f"{verdicts.count('not reproduced')} not reproduced in any")
    print(f"report over seeds: {args.out}/report.md")
    return 0
