"""``report.md`` and figures of a reproduction over several seeds (from its metrics dict)."""

from __future__ import annotations

import logging
from pathlib import Path

from multipred.experiments.models import LABELS
from multipred.experiments.report_rsa import cond_label, reading_note, rsa_table
from multipred.experiments.seeds import seed_conditions

log = logging.getLogger(__name__)

VERDICT = {"reproduced": "reproduced", "not reproduced": "**not reproduced**",
           "mixed": "*mixed*", "not tested": "not tested"}


def _num(x, digits=3, pct=False):
    if x is None:
        return "n/a"
    return f"{100 * x:.{max(digits - 2, 0)}f} %" if pct else f"{x:.{digits}g}"


def fmt_across(a: dict | None, *, pct: bool = False, digits: int = 3) -> str:
    """``mean ± sd [lo, hi]`` of an :func:`~multipred.experiments.seeds.across` summary."""
    if not a or a.get("mean") is None:
        return "-"
    scale = 100.0 if pct else 1.0
    unit = " %" if pct else ""
    f = (lambda v: f"{scale * v:.1f}") if pct else (lambda v: f"{v:.{digits}f}")
    if a["sd"] is None:
        return f"{f(a['mean'])}{unit}"
    lo, hi = a["ci95"]
    return f"{f(a['mean'])} ± {f(a['sd'])}{unit} [{f(lo)}, {f(hi)}]"


def _margin_text(margins: dict) -> str:
    parts = []
    for part, a in margins.items():
        if a.get("mean") is None:
            continue
        ci = "" if a["ci95"] is None else f" [{a['ci95'][0]:.3g}, {a['ci95'][1]:.3g}]"
        parts.append(f"{part}: {a['mean']:.3g}{ci}")
    return "; ".join(parts) or "-"


def _provenance_lines(m: dict) -> list:
    """Each seed's commit and command when the seeds were not computed by one run (e.g.
    combined by ``multipred combine``)."""
    per = {s: v.get("run", {}) for s, v in m.get("per_seed", {}).items()}
    if len({(r.get("commit"), r.get("command"), r.get("machine")) for r in per.values()}) <= 1:
        return []
    lines = ["- the seeds were computed separately:"]
    for s, r in per.items():
        lines.append(f"  - seed {s}: commit `{r.get('commit')}` on {r.get('machine')}, "
                     f"`{r.get('command')}`")
    return lines + [""]


def _stage_time_lines(m: dict) -> list:
    """A table of every stage's compute time in each seed (the time it took when computed,
    also for a stage this run reused from its cache)."""
    per = m.get("per_seed", {})
    if not per or not any(v.get("stages") for v in per.values()):
        return []
    seeds = list(per)
    names = list(dict.fromkeys(k for v in per.values() for k in v.get("stages", {})))
    lines = ["", "## Stage times per seed", "",
             ("Seconds each stage took when it was computed (for a stage resumed from a "
              "checkpoint, the last attempt, with all attempts in brackets)."), "",
             "| stage | " + " | ".join(f"seed {s}" for s in seeds) + " |",
             "|---|" + "---|" * len(seeds)]

    def cell(st):
        if not st:
            return "-"
        text = f"{st['seconds']:.1f}"
        if st.get("train_seconds_all_attempts") is not None:
            text += f" ({st['train_seconds_all_attempts']:.1f})"
        return text

    for k in names:
        lines.append(f"| {k} | " + " | ".join(cell(per[s].get("stages", {}).get(k))
                                               for s in seeds) + " |")
    totals = [sum(st.get("train_seconds_all_attempts", st["seconds"])
                  for st in per[s].get("stages", {}).values()) for s in seeds]
    lines.append("| all stages, all attempts | " + " | ".join(f"{t:.1f}" for t in totals)
                 + " |")
    return lines


def render_seeds_markdown(m: dict, figures: list) -> str:
    """The text of the over-seeds ``report.md``."""
    run, seeds, acr = m["run"], m["seeds"], m["across_seeds"]
    models = list(acr["models"])
    lines = [(f"# multipred reproduction over {len(seeds)} seeds: `{run['suite']}` suite, "
              f"`{run['profile']}` profile"), ""]
    lines += [f"- command: `{run['command']}`" if run.get("command") else
              "- command: (library call)",
              f"- written by multipred {run['multipred_version']}, commit `{run['commit']}`; seeds "
              + ", ".join(str(s) for s in seeds) + " (data and model seeds follow the seed)",
              "- each seed's complete run: "
              + ", ".join(f"[seed-{s}](seed-{s}/report.md)" for s in seeds), ""]
    lines += _provenance_lines(m)
    if m.get("total_seconds") is not None:
        lines += [f"- wall time of this run: {m['total_seconds']:.1f} s", ""]
    lines += [("Every number below is given over seeds as mean ± standard deviation [95 % "
               "interval of the mean, Student's t with n - 1 degrees of freedom, clipped to "
               "the range the number can take]."), ""]
    lines += ["## The paper's claims, judged in every seed", "",
              ("*reproduced*: holds in every seed; *not reproduced*: fails in every seed; "
               "*mixed*: otherwise. Margins are positive where the claim holds; comparisons "
               "between models are paired per-seed differences."), "",
              "| claim | verdict | held in | margins over seeds |", "|---|---|---|---|"]
    for c in acr["claims"].values():
        lines.append(f"| {c['text']} | {VERDICT[c['verdict']]} | {c['held_in']} of {c['of']} | "
                     f"{_margin_text(c['margins'])} |")
    lines += ["", "## Place recognition: rowwise RSA", ""]
    lines += reading_note(m["paper"].get("rsa_reading_fit")) + [""]

    def cell(name, c, reading, q):
        return fmt_across(acr["models"][name].get(f"rsa/{c}/{reading}/{q}"),
                          pct=q == "fraction_significant")

    conds = seed_conditions(acr["models"])
    lines += rsa_table(models, cell, conds)
    gen = [k for k in models if any(n.startswith("reconstruction/") for n in acr["models"][k])]
    if gen:
        lines += ["", "## Reconstruction MSE under sensor drop-out", "",
                  "| condition | model | visual MSE | tactile MSE |", "|---|---|---|---|"]
        for c in conds:
            for name in gen:
                a = acr["models"][name]
                lines.append(f"| {cond_label(c)} | {LABELS.get(name, name)} | "
                             + " | ".join(fmt_across(a.get(f"reconstruction/{c}/{mod}/mean_mse"),
                                                     digits=5) for mod in ("visual", "tactile"))
                             + " |")
    place = [k for k in models if {"roc_2_3/auc", "viewcells/loop_closure_quality"}
             & set(acr["models"][k])]
    if place:
        lines += ["", "## Place recognition in the simulated suite", "",
                  "| model | ROC AUC, sets 2 vs 3 | loop-closure quality |", "|---|---|---|"]
        for name in place:
            a = acr["models"][name]
            lines.append(f"| {LABELS.get(name, name)} | {fmt_across(a.get('roc_2_3/auc'))} | "
                         f"{fmt_across(a.get('viewcells/loop_closure_quality'), pct=True)} |")
    lines += _stage_time_lines(m)
    if figures:
        lines += ["", "## Figures", ""]
        for fname, caption in figures:
            lines += [f"![{caption}]({fname})", "", f"*{caption}*", ""]
    return "\n".join(lines) + "\n"


def seeds_figures(folder: Path, m: dict) -> list:
    """Draw the over-seeds figures into ``folder``; ``[(relative path, caption)]`` (empty
    without matplotlib)."""
    try:
        from multipred.experiments.seeds_figures import claims_figure, rsa_figure
    except ImportError as exc:  # matplotlib missing: the report still has every number
        log.warning("figures skipped: %s", exc)
        return []
    from multipred.plots._mpl import save_figures

    return save_figures(folder, (("claims_over_seeds", claims_figure),
                                 ("rsa_over_seeds", rsa_figure)), m)
