"""``report.md``'s numbers bound to their row, column and model.

Every number of the metrics below is different from every other (drawn from one counter), so a
JMVAE value in the MultiPredNet row, a visual number in the tactile column or one reading's
figure under another's header makes a cell disagree with what is read here from the metrics.
"""

import itertools

import pytest

from multipred.experiments.claims import check_claims
from multipred.experiments.models import LABELS
from multipred.experiments.paper import PHYSICAL_RSA, SIM_ROC
from multipred.experiments.profiles import CONDITIONS, QUICK
from multipred.experiments.report import render_markdown
from multipred.experiments.report_rsa import COLUMNS, COND_LABEL, paper_fit

MODELS = ("multipred", "jmvae-zero", "jmvae-kl", "random", "templates")
SETS = ("test1", "test2", "test3")
READINGS = ("pooled", "pooled_total_n", "all_sets")


def _metrics():
    count = itertools.count(1)

    def u():  # a fresh value in (0, 1), unique at 3 decimals and at 2 decimals of a percentage
        return round(next(count) * 0.0071 % 0.99 + 0.001, 6)

    models = {}
    for name in MODELS:
        rsa = {c: {**{r: {"mean_rho": u(), "fraction_significant": u(), "n": 30,
                          "p_mean_rho": u() / 100, "n_test": 30} for r in READINGS},
                   "sets": {s: {"mean_rho": u(), "fraction_significant": u(), "n": 10}
                            for s in SETS}} for c in CONDITIONS}
        models[name] = {"rsa": rsa, "reconstruction": {}}
        if name.startswith(("multipred", "jmvae")):
            models[name]["reconstruction"] = {c: {m: {"mean_mse": u() / 10, "median_mse": u()}
                                                  for m in ("visual", "tactile")}
                                              for c in CONDITIONS}
        if name != "random":
            models[name]["roc_2_3"] = {"auc": u(), "best_threshold": u(), "precision": u(),
                                       "recall": u(), "f1": u(), "pr_auc": u(),
                                       "recall_at_100_precision": u()}
            models[name]["viewcells"] = {"threshold": u(), "threshold_source": "roc",
                                         "n_cells": next(count), "n_relocalisations": next(count),
                                         "loop_closure_quality": u(),
                                         "closures": {"test3->test2": next(count)}}
    return {"run": {"suite": "sim", "profile": "quick", "seed": 0, "data": "simulated",
                    "command": None, "multipred_version": "0", "commit": None},
            "settings": QUICK.to_dict(), "data": {"sizes": {"train": 10, **dict.fromkeys(SETS, 10)}},
            "test_sets": list(SETS), "models": models,
            "paper": {"physical_rsa": PHYSICAL_RSA, "sim_roc": SIM_ROC,
                      "rsa_reading_fit": paper_fit(0.001)},
            "claims": check_claims(models, "sim", 0.001), "stages": {}}


def _rows(text, header_start):
    """The cells of every row of the table whose header line starts with ``header_start``."""
    lines = text.splitlines()
    i = next(k for k, line in enumerate(lines) if line.startswith(header_start))
    rows = []
    for line in lines[i + 2:]:
        if not line.startswith("|"):
            break
        rows.append([c.strip() for c in line.strip("|").split("|")])
    return rows


def _f3(x):
    return f"{x:.3f}"


def _pct(x):
    return f"{100 * x:.2f} %"


@pytest.fixture(scope="module")
def report():
    m = _metrics()
    return m, render_markdown(m, [])


def test_rsa_table_cells_are_their_models_condition_and_reading(report):
    m, text = report
    rows = _rows(text, "| condition | model | mean rho, per-set RDMs")
    assert len(rows) == len(CONDITIONS) * len(MODELS)
    for row, (c, name) in zip(rows, itertools.product(CONDITIONS, MODELS)):
        assert row[:2] == [COND_LABEL[c], LABELS[name]]
        for cell, (_h, reading, q) in zip(row[2:], COLUMNS):
            v = m["models"][name]["rsa"][c][reading][q]
            assert cell == (_f3(v) if q == "mean_rho" else _pct(v)), (c, name, reading, q)
        paper = PHYSICAL_RSA[c].get(name)
        assert row[-2:] == ([f"{paper[0]:.3f}", f"{100 * paper[1]:.2f} %"] if paper
                            else ["-", "-"])


def test_per_set_table(report):
    m, text = report
    rows = _rows(text, "| model | test1 |")
    assert [r[0] for r in rows] == [LABELS[n] for n in MODELS]
    for row, name in zip(rows, MODELS):
        sets = m["models"][name]["rsa"]["both"]["sets"]
        assert row[1:] == [f"{_f3(sets[s]['mean_rho'])} / {_pct(sets[s]['fraction_significant'])}"
                           for s in SETS]


def test_reconstruction_table(report):
    m, text = report
    rows = _rows(text, "| condition | model | visual MSE")
    gen = ("multipred", "jmvae-zero", "jmvae-kl")
    assert len(rows) == 3 * len(gen)
    for row, (c, name) in zip(rows, itertools.product(CONDITIONS, gen)):
        r = m["models"][name]["reconstruction"][c]
        assert row == [COND_LABEL[c], LABELS[name], f"{r['visual']['mean_mse']:.5f}",
                       f"{r['tactile']['mean_mse']:.5f}"]


def test_roc_and_viewcell_tables(report):
    m, text = report
    with_roc = [n for n in MODELS if n != "random"]
    rows = _rows(text, "| model | AUC |")
    assert [r[0] for r in rows] == [LABELS[n] for n in with_roc] + ["paper (MultiPredNet)"]
    for row, name in zip(rows, with_roc):
        r = m["models"][name]["roc_2_3"]
        assert row[1:] == [_f3(r["auc"]), _f3(r["best_threshold"]), _pct(r["precision"]),
                           _pct(r["recall"]), _pct(r["f1"]), _f3(r["pr_auc"]),
                           _pct(r["recall_at_100_precision"])]
    assert rows[-1][1:3] == [str(SIM_ROC["auc"]), str(SIM_ROC["best_threshold"])]
    rows = _rows(text, "| model | threshold (source)")
    for row, name in zip(rows, with_roc):
        v = m["models"][name]["viewcells"]
        assert row[1:] == [f"{_f3(v['threshold'])} (roc)", str(v["n_cells"]),
                           str(v["n_relocalisations"]), _pct(v["loop_closure_quality"]),
                           f"test3->test2: {v['closures']['test3->test2']}"]


def test_claims_table_quotes_the_claims(report):
    m, text = report
    rows = _rows(text, "| claim | reproduced |")
    word = {True: "yes", False: "**no**", None: "not tested"}
    assert rows == [[c["text"], word[c["reproduced"]], c["evidence"]]
                    for c in m["claims"].values()]
