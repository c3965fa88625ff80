"""The report of a reproduction: ``report.md``, ``metrics.json`` and PNG figures beside them.

Every number in ``report.md`` is rendered from the ``metrics`` dict that is written to
``metrics.json``, so the two can never disagree.
"""

from __future__ import annotations

import json
import logging
import platform
from pathlib import Path

import numpy as np

import multipred
from multipred._io import atomic_write
from multipred._version import code_commit
from multipred.experiments.claims import check_claims
from multipred.experiments.models import LABELS
from multipred.experiments.paper import PHYSICAL_RSA, SIM_ROC
from multipred.experiments.profiles import present_conditions
from multipred.experiments.report_rsa import cond_label, paper_fit, reading_note, rsa_table

log = logging.getLogger(__name__)


def build_metrics(*, suite, profile, sets, test_names, metrics, stages, seed, data,
                  command: str | None = None, data_diagnostics: dict | None = None) -> dict:
    """Everything the report shows, as one JSON-able dict; ``command`` is the command line that
    started the run (``None``: a library call); ``data_diagnostics`` what each set's senses hold
    (:func:`multipred.experiments.data_report.suite_diagnostics`), stored under
    ``metrics["data"]["diagnostics"]``."""
    return {
        "run": {"suite": suite, "profile": profile.name, "seed": seed,
                "data": str(data) if data is not None else "simulated",
                "command": command,
                "multipred_version": multipred.__version__, "commit": code_commit(),
                "python": platform.python_version(), "machine": platform.machine()},
        "settings": profile.to_dict(),
        "data": {"sizes": {name: len(ds) for name, ds in sets.items()},
                 "diagnostics": data_diagnostics or {}},
        "test_sets": list(test_names),
        "models": metrics,
        "paper": {"physical_rsa": PHYSICAL_RSA, "sim_roc": SIM_ROC,
                  "rsa_reading_fit": paper_fit(profile.rsa_alpha)},
        "claims": check_claims(metrics, suite, profile.rsa_alpha),
        "stages": {k: _stage_times(v) for k, v in stages.items()},
    }


def _stage_times(res) -> dict:
    """A stage's wall time; a training stage resumed from a checkpoint also says from which
    epoch and how many training seconds all its attempts took together."""
    out = {"seconds": round(res.seconds, 3), "reused": res.reused}
    summary = res.summary or {}
    if summary.get("resumed_from_epoch"):
        out["resumed_from_epoch"] = summary["resumed_from_epoch"]
        if summary.get("train_seconds") is not None:
            out["train_seconds_all_attempts"] = round(summary["train_seconds"], 3)
    return out


def _stage_note(v: dict) -> str:
    if "resumed_from_epoch" not in v:
        return ""
    note = f"resumed from epoch {v['resumed_from_epoch']}"
    if "train_seconds_all_attempts" in v:
        note += f"; training over all attempts {v['train_seconds_all_attempts']:.1f} s"
    return note


def _fmt(x, digits=3):
    return "n/a" if x is None else f"{x:.{digits}f}"


def _pct(x):
    return "n/a" if x is None else f"{100 * x:.2f} %"


def render_markdown(m: dict, figures: list[tuple[str, str]]) -> str:
    """The text of ``report.md`` from the metrics dict and a list of (file, caption)."""
    run, models = m["run"], m["models"]
    lines = [f"# multipred reproduction: `{run['suite']}` suite, `{run['profile']}` profile", ""]
    lines += [f"- command: `{run['command']}`" if run["command"] else "- command: (library call)",
              f"- multipred {run['multipred_version']}, commit `{run['commit']}`, seed {run['seed']}",
              f"- data: {run['data']}; sets: "
              + ", ".join(f"{k} ({v})" for k, v in m["data"]["sizes"].items()), ""]
    if m["data"].get("diagnostics"):
        from multipred.experiments.data_report import diagnostics_markdown

        lines += ["## The data: what each sense holds before any model", ""]
        lines += diagnostics_markdown(m["data"]["diagnostics"], m["settings"]["rsa_alpha"]) + [""]
    lines += ["## Place recognition: rowwise RSA", "",
              ("Spearman's rho between each sample's row of the representation RDM (1 - Pearson) "
               "and of the pose RDM; *significant* counts samples with "
               f"p < {m['settings']['rsa_alpha']} and rho > 0. The paper's figures are from its "
               "physical data set (N = 292)."), ""]
    lines += reading_note(m["paper"].get("rsa_reading_fit")) + [""]

    def cell(name, c, reading, q):
        v = models[name]["rsa"].get(c, {}).get(reading, {}).get(q)
        return "-" if v is None else (_fmt(v) if q == "mean_rho" else _pct(v))

    conds = present_conditions(models)
    lines += rsa_table(list(models), cell, conds)
    lines += ["", "Per test set (every modality present), mean rho / significant:", ""]
    tests = m["test_sets"]
    lines += ["| model | " + " | ".join(tests) + " |", "|---|" + "---|" * len(tests)]
    for name, mm in models.items():
        sets = next(iter(mm["rsa"].values()))["sets"]  # its full set of modalities
        lines.append(f"| {LABELS.get(name, name)} | " + " | ".join(
            f"{_fmt(sets[t]['mean_rho'])} / {_pct(sets[t]['fraction_significant'])}"
            for t in tests) + " |")
    gen = {k: v for k, v in models.items() if v.get("reconstruction")}
    if gen:
        lines += ["", "## Reconstruction under sensor drop-out", "",
                  ("Mean squared error of each modality rebuilt from the joint representation, "
                  "all test sets together (inputs in the models' scaled units)."), "",
                  "| condition | model | visual MSE | tactile MSE |", "|---|---|---|---|"]
        for c in conds:
            for name, mm in gen.items():
                if c not in mm["reconstruction"]:
                    continue
                r = mm["reconstruction"][c]
                lines.append(f"| {cond_label(c)} | {LABELS.get(name, name)} | "
                             f"{_fmt(r['visual']['mean_mse'], 5)} | "
                             f"{_fmt(r['tactile']['mean_mse'], 5)} |")
    roc_models = {k: v["roc_2_3"] for k, v in models.items() if v.get("roc_2_3")}
    if roc_models:
        lines += ["", "## Place recognition between test sets 2 and 3 (ROC / precision-recall)", "",
                  "| model | AUC | best threshold | precision | recall | F1 | PR-AUC | recall at 100 % precision |",
                  "|---|---|---|---|---|---|---|---|"]
        for name, r in roc_models.items():
            lines.append(f"| {LABELS.get(name, name)} | {_fmt(r['auc'])} | "
                         f"{_fmt(r['best_threshold'])} | {_pct(r['precision'])} | "
                         f"{_pct(r['recall'])} | {_pct(r['f1'])} | {_fmt(r['pr_auc'])} | "
                         f"{_pct(r['recall_at_100_precision'])} |")
        p = m["paper"]["sim_roc"]
        lines.append(f"| paper (MultiPredNet) | {p['auc']} | {p['best_threshold']} | "
                     f"{_pct(p['precision'])} | {_pct(p['recall'])} | {_pct(p['f1'])} | - | - |")
    skipped = {k: v["roc_2_3_skipped"] for k, v in models.items() if v.get("roc_2_3_skipped")}
    for why in dict.fromkeys(skipped.values()):  # one line per distinct reason
        who = ", ".join(LABELS.get(k, k) for k, w in skipped.items() if w == why)
        lines += ["", f"ROC between test sets 2 and 3 not computed for {who}: {why}"]
    vc_models = {k: v["viewcells"] for k, v in models.items() if v.get("viewcells")}
    if vc_models:
        lines += ["", "## View-cell memory over the test sets in sequence", "",
                  ("The novelty threshold is the ROC's best threshold of the same model when "
                   "there is one (source *roc*), else the distance that 5 % of all pairs of test "
                   "samples fall below (source *quantile*)."), "",
                  ("| model | threshold (source) | cells | re-localisations | loop-closure quality | "
                  "closures between sets (query->cell: events) |"), "|---|---|---|---|---|---|"]
        for name, v in vc_models.items():
            cl = ", ".join(f"{k}: {n}" for k, n in sorted(v["closures"].items())) or "none"
            lines.append(f"| {LABELS.get(name, name)} | {_fmt(v['threshold'])} "
                         f"({v.get('threshold_source', '-')}) | {v['n_cells']} | "
                         f"{v['n_relocalisations']} | {_pct(v['loop_closure_quality'])} | {cl} |")
    lines += ["", "## The paper's claims", "", "| claim | reproduced | evidence |", "|---|---|---|"]
    word = {True: "yes", False: "**no**", None: "not tested"}
    for c in m["claims"].values():
        lines.append(f"| {c['text']} | {word[c['reproduced']]} | {c['evidence']} |")
    if figures:
        lines += ["", "## Figures", ""]
        for fname, caption in figures:
            lines += [f"![{caption}]({fname})", "", f"*{caption}*", ""]
    lines += ["", "## Stage wall times", "",
              ("Seconds each stage took when it was computed (by its last attempt, for a training "
               "stage resumed from a checkpoint); *reused* stages were read from the stage cache "
               "by this run."), "", "| stage | seconds | reused | note |", "|---|---|---|---|"]
    for k, v in m["stages"].items():
        lines.append(f"| {k} | {v['seconds']:.1f} | {'yes' if v['reused'] else 'no'} | "
                     f"{_stage_note(v)} |")
    if m.get("total_seconds") is not None:
        lines.append(f"| (this run, total) | {m['total_seconds']:.1f} | | |")
    return "\n".join(lines) + "\n"


def write_figures(folder: Path, metrics: dict, sets: dict, eval_dirs: dict) -> list:
    """Draw the figures into ``folder/figures`` and list them in ``folder/figures.json``."""
    folder = Path(folder)
    figures = []
    try:
        from multipred.experiments.figures import FigureInputs, load_eval_arrays, make_figures

        fi = FigureInputs(metrics=metrics, sets=sets, arrays=load_eval_arrays(eval_dirs))
        figures = make_figures(folder / "figures", fi)
    except ImportError as exc:  # matplotlib missing: the report still has every number
        log.warning("figures skipped: %s", exc)
        (folder / "figures").mkdir(exist_ok=True)
    text = json.dumps(figures, indent=1)
    atomic_write(folder / "figures.json", lambda p: Path(p).write_text(text))
    return figures


def write_report(out: Path, metrics: dict, figures_json: Path) -> None:
    """Write ``out/metrics.json`` and ``out/report.md`` (atomically) from ``metrics``."""
    out = Path(out)
    figures = [tuple(f) for f in json.loads(Path(figures_json).read_text())]
    text = json.dumps(metrics, indent=1, default=_json_default)
    atomic_write(out / "metrics.json", lambda p: Path(p).write_text(text))
    md = render_markdown(metrics, figures)
    atomic_write(out / "report.md", lambda p: Path(p).write_text(md))


def _json_default(o):
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON-able: {type(o).__name__}")
