"""Summarise a mutmut run (``tox -e mutation``): killed share per module and the survivors.

Reads the ``*.meta`` files mutmut writes under ``mutants/``. A mutant counts as killed when a
test failed on it, or when it made the tests time out or crash (timeouts are also shown apart:
mutmut's limit is on wall-clock time too, which a loaded machine reaches without a slow mutant); survivors, mutants that no
selected test reaches and suspicious ones (the test runner itself raised) count against the
score; mutants not checked yet are reported apart.

    python .ci/mutation_summary.py [--survivors] [--min-killed 90]
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from pathlib import Path

KILLED = {1, 3, 36, 24, -24, 152, 255, -11, -9, 37}
SURVIVED = {0}
NO_TESTS = {5, 33}
SUSPICIOUS = {35}  # the test runner itself raised: neither a kill nor a survival
TIMEOUT = {36, -24, 24, 152, 255}  # counted as killed; shown apart (a wall-clock limit fires
                                   # on a loaded machine too)


def summarise(mutants: Path) -> tuple[dict, list]:
    per_module, survivors = {}, []
    for meta in sorted(mutants.rglob("*.py.meta")):
        module = ".".join(meta.relative_to(mutants).with_suffix("").with_suffix("").parts)
        codes = json.loads(meta.read_text())["exit_code_by_key"]
        if not codes:
            continue
        c = Counter(timeout=0)
        for key, code in codes.items():
            kind = ("not checked" if code is None else "killed" if code in KILLED
                    else "survived" if code in SURVIVED else "no tests" if code in NO_TESTS
                    else "suspicious" if code in SUSPICIOUS else "other")
            c[kind] += 1
            c["timeout"] += code in TIMEOUT
            if kind in ("survived", "no tests", "suspicious", "other"):
                survivors.append((key, kind))
        per_module[module] = c
    return per_module, survivors


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mutants", default="mutants", help="mutmut's folder (default: mutants)")
    ap.add_argument("--survivors", action="store_true", help="list every surviving mutant")
    ap.add_argument("--min-killed", type=float, default=None,
                    help="exit 1 if the killed share of the checked mutants is below this %%")
    args = ap.parse_args(argv)
    per_module, survivors = summarise(Path(args.mutants))
    if not per_module:
        print(f"no mutmut results under {args.mutants}/ (run 'mutmut run' first)")
        return 1
    total = Counter()
    print(f"{'module':<40}{'mutants':>8}{'killed':>8}{'timeout':>8}{'survived':>9}"
          f"{'no tests':>9}{'suspic.':>8}{'unchecked':>10}{'killed %':>9}")
    for module, c in per_module.items():
        total.update(c)
        _row(module, c)
    _row("all", total)
    if args.survivors:
        for key, kind in survivors:
            print(f"{kind:>9}  {key}")
    checked = _n(total) - total["not checked"]
    share = 100 * total["killed"] / checked if checked else 0.0
    if args.min_killed is not None and share < args.min_killed:
        print(f"killed {share:.1f} % of {checked} checked mutants, below {args.min_killed} %")
        return 1
    return 0


def _n(c):
    """Mutants in a tally (the timeouts are a subset of the killed ones)."""
    return sum(v for k, v in c.items() if k != "timeout")


def _row(name, c):
    checked = _n(c) - c["not checked"]
    share = f"{100 * c['killed'] / checked:.1f}" if checked else "-"
    print(f"{name:<40}{_n(c):>8}{c['killed']:>8}{c['timeout']:>8}{c['survived']:>9}"
          f"{c['no tests']:>9}{c['suspicious'] + c['other']:>8}{c['not checked']:>10}{share:>9}")


if __name__ == "__main__":
    sys.exit(main())
