"""The report's RSA table with the three readings beside the paper, and which reading the
paper's own numbers fit (shared by the one-seed and the over-seeds report)."""

from __future__ import annotations

from collections.abc import Callable

from multipred.experiments.models import LABELS
from multipred.experiments.paper import PHYSICAL_RSA
from multipred.experiments.profiles import CONDITIONS

COND_LABEL = {"both": "both", "visual": "vision only", "tactile": "touch only"}


def cond_label(condition: str) -> str:
    """A condition's label in the tables: the paper's words, or the members (``a + b``)."""
    return COND_LABEL.get(condition, condition.replace("+", " + "))

#: the paper's physical data: 4 test sets of 73 samples, N = 292 together
PAPER_SET_N, PAPER_TOTAL_N = 73, 292

#: (column header, reading, quantity) of the table
COLUMNS = (("mean rho, per-set RDMs", "pooled", "mean_rho"),
           ("significant at per-set n (`pooled`)", "pooled", "fraction_significant"),
           ("significant at total N (`pooled_total_n`)", "pooled_total_n", "fraction_significant"),
           ("mean rho, one RDM (`all_sets`)", "all_sets", "mean_rho"),
           ("significant, one RDM (`all_sets`)", "all_sets", "fraction_significant"))


def rsa_table(models: list, cell: Callable[[str, str, str, str], str],
              conds=CONDITIONS) -> list[str]:
    """Markdown rows: condition x model, the three readings' numbers, and the paper's.

    ``cell(model, condition, reading, quantity)`` renders one number (``"-"`` if absent);
    ``conds`` are the drop-out conditions, in order.
    """
    lines = ["| condition | model | " + " | ".join(h for h, _, _ in COLUMNS)
             + " | paper mean rho | paper significant |",
             "|---|---|" + "---|" * (len(COLUMNS) + 2)]
    for c in conds:
        for name in models:
            paper = PHYSICAL_RSA.get(c, {}).get(name)
            lines.append(f"| {cond_label(c)} | {LABELS.get(name, name)} | "
                         + " | ".join(cell(name, c, r, q) for _, r, q in COLUMNS) + " | "
                         + (f"{paper[0]:.3f} | {100 * paper[1]:.2f} % |" if paper else "- | - |"))
    return lines


def paper_fit(alpha: float = 0.001) -> dict:
    """How many of the paper's nine (mean rho, % significant) rows agree with each reading's
    significance line, if a sample's rho spreads roughly symmetrically around the mean.

    With a symmetric spread, more than half of the samples clear the line exactly when the mean
    rho lies above it. Returns ``{"per_set": (rho_crit, agreeing rows), "total": (...),
    "rows": 9}``.
    """
    from multipred.analysis import rho_critical

    rows = [v for cond in PHYSICAL_RSA.values() for v in cond.values()]
    out = {"rows": len(rows)}
    for label, n in (("per_set", PAPER_SET_N), ("total", PAPER_TOTAL_N)):
        c = rho_critical(n, alpha)
        out[label] = [c, sum((r > c) == (f > 0.5) for r, f in rows)]
    return out


def reading_note(fit: dict | None) -> list[str]:
    """A paragraph saying which reading the paper's numbers fit best, and why, from
    :func:`paper_fit`'s result (``metrics["paper"]["rsa_reading_fit"]``; none: no paragraph)."""
    if not fit:
        return []
    (c_set, k_set), (c_tot, k_tot), n = fit["per_set"], fit["total"], fit["rows"]
    return [
        ("Three readings of the paper's \"N = 292\" (docs/protocol.md): `pooled` tests "
         "each sample's rho at its own set's n; `pooled_total_n` tests the same rhos at the total "
         "number of test samples (where figure 7 draws its line); `all_sets` builds one "
         "representation RDM and one pose RDM over all test samples."),
        "",
        (f"Which one the paper's numbers fit: if a sample's rho spreads roughly symmetrically "
        f"around the mean, more than half of the samples are significant exactly when the mean "
        f"rho lies above the significance line. At the per-set n = {PAPER_SET_N} the line is "
        f"rho = {c_set:.3f} and {k_set} of the paper's {n} rows agree (MultiPredNet's ~70 % "
        f"significant at a mean rho of ~0.29 cannot be); at N = {PAPER_TOTAL_N} the line is "
        f"rho = {c_tot:.3f} and {k_tot} of {n} agree. So the paper's significance was tested at "
        f"N = {PAPER_TOTAL_N}; of the two readings that do that, `pooled_total_n` is the one "
        "whose RDMs are per set, as in the authors' published figure script, so it fits best. "
        "The per-set figures (paper figure 6) use each set's own n. Fitting the paper is not "
        "being right: a per-set rho rests on one row of its set's RDM, so testing it at the "
        "total N overstates its significance, the more the smaller the sets; the random "
        "control's row shows by how much."),
    ]
