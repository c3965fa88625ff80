"""A reproduction over several seeds: every headline number summarised across seeds and every
claim judged in each seed (``DIR/metrics.json`` and ``DIR/report.md`` over ``DIR/seed-<S>/``).

For each number: the mean, the standard deviation (n - 1) and a 95 % interval for the mean
(Student's t with n - 1 degrees of freedom) over seeds. A claim is *reproduced* when it holds in
every seed, *not reproduced* when it fails in every seed and *mixed* otherwise; its margins
(:func:`multipred.experiments.claims.claim_margins`, positive where the claim holds) are
within-seed, so comparisons between models are paired per-seed differences.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
from scipy import stats

from multipred._io import atomic_write
from multipred.experiments.claims import claim_margins

READINGS = ("pooled", "all_sets", "pooled_total_n")


def value_range(name: str):
    """The range a headline number can take, from its name (``None``: unbounded).

    Shares and areas (``fraction_significant``, ROC ``auc``, ``loop_closure_quality``) lie in
    [0, 1], correlations (``mean_rho``) in [-1, 1], errors (``mean_mse``) in [0, inf).
    """
    last = name.rsplit("/", 1)[-1]
    if last in ("fraction_significant", "auc", "loop_closure_quality"):
        return (0.0, 1.0)
    if last == "mean_rho":
        return (-1.0, 1.0)
    if last == "mean_mse":
        return (0.0, math.inf)
    return None


def across(values, bounds=None) -> dict:
    """``{"mean", "sd", "ci95", "n", "values"}`` of the finite numbers in ``values``.

    ``sd`` and ``ci95`` are ``None`` for fewer than two numbers; ``ci95`` is the t interval of
    the mean, ``[mean - t sd / sqrt(n), mean + t sd / sqrt(n)]``, t the 97.5 % quantile of
    Student's t with n - 1 degrees of freedom. With ``bounds`` ``(lo, hi)`` (the range the
    number can take, e.g. :func:`value_range`) the interval is clipped to it: with three seeds
    t is 4.3, and a share's interval would otherwise reach below 0 or above 1.
    """
    vals = [None if v is None or not math.isfinite(float(v)) else float(v) for v in values]
    x = np.array([v for v in vals if v is not None], dtype=np.float64)
    out = {"mean": None, "sd": None, "ci95": None, "n": int(x.size), "values": vals}
    if x.size:
        out["mean"] = float(x.mean())
    if x.size >= 2:
        sd = float(x.std(ddof=1))
        half = float(stats.t.ppf(0.975, x.size - 1)) * sd / math.sqrt(x.size)
        lo, hi = out["mean"] - half, out["mean"] + half
        if bounds is not None:
            lo, hi = max(lo, bounds[0]), min(hi, bounds[1])
        out["sd"], out["ci95"] = sd, [lo, hi]
    return out


def _get(d, *path):
    for k in path:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def seed_conditions(models: dict) -> tuple:
    """The conditions named in the ``rsa/<condition>/...`` headline numbers of ``models``
    (model -> {name: value}), in order of first appearance."""
    seen: dict = {}
    for numbers in models.values():
        for key in numbers:
            if key.startswith("rsa/"):
                seen.setdefault(key.split("/")[1], None)
    return tuple(seen)


def headline_numbers(model: dict) -> dict:
    """The flat ``{name: value}`` headline numbers of one model's metrics in one seed."""
    out = {}
    for c in model.get("rsa") or {}:
        for r in READINGS:
            for q in ("mean_rho", "fraction_significant"):
                v = _get(model, "rsa", c, r, q)
                if v is not None:
                    out[f"rsa/{c}/{r}/{q}"] = v
        for mod, v in (_get(model, "reconstruction", c) or {}).items():
            out[f"reconstruction/{c}/{mod}/mean_mse"] = v["mean_mse"]
    if model.get("roc_2_3"):
        out["roc_2_3/auc"] = model["roc_2_3"]["auc"]
    if model.get("viewcells"):
        out["viewcells/loop_closure_quality"] = model["viewcells"]["loop_closure_quality"]
    return out


def across_seeds(per_seed: dict) -> dict:
    """Headline numbers of every model and the claims' margins, summarised over seeds."""
    seeds = list(per_seed)
    models = list(dict.fromkeys(m for s in seeds for m in per_seed[s]["models"]))
    out: dict = {"models": {}, "claims": {}}
    for m in models:
        rows = [headline_numbers(per_seed[s]["models"].get(m, {})) for s in seeds]
        names = list(dict.fromkeys(k for r in rows for k in r))
        out["models"][m] = {k: across([r.get(k) for r in rows], value_range(k))
                            for k in names}
    first = per_seed[seeds[0]]
    suite, alpha = first["run"]["suite"], first["settings"]["rsa_alpha"]
    margins = {s: claim_margins(per_seed[s]["models"], suite, alpha) for s in seeds}
    for key, claim in first["claims"].items():
        held = [per_seed[s]["claims"][key]["reproduced"] for s in seeds]
        tested = [h for h in held if h is not None]
        k, n = sum(h is True for h in tested), len(tested)
        verdict = ("not tested" if n == 0 else "reproduced" if k == n
                   else "not reproduced" if k == 0 else "mixed")
        parts = list(dict.fromkeys(p for s in seeds for p in margins[s].get(key, {})))
        out["claims"][key] = {
            "text": claim["text"], "held_in": k, "of": n, "verdict": verdict,
            "per_seed": dict(zip([str(s) for s in seeds], held)),
            "margins": {p: across([margins[s].get(key, {}).get(p) for s in seeds])
                        for p in parts}}
    return out


def run_over_seeds(first_run: dict, command: str | None) -> dict:
    """The ``run`` entry of a report over seeds: the first seed's, without its seed, with the
    version and commit of the code writing this report (for ``multipred combine`` of seeds
    computed at other commits, each seed's own stays in ``per_seed``)."""
    import multipred
    from multipred._version import code_commit

    return {**{k: v for k, v in first_run.items() if k != "seed"},
            "multipred_version": multipred.__version__, "commit": code_commit(),
            "command": command}


def seeds_metrics(per_seed: dict, *, command: str | None = None,
                  total_seconds: float | None = None) -> dict:
    """The dict written to ``DIR/metrics.json`` for a run over several seeds."""
    seeds = list(per_seed)
    first = per_seed[seeds[0]]
    return {"seeds": seeds,
            "run": run_over_seeds(first["run"], command),
            "settings": first["settings"],
            "test_sets": first["test_sets"],
            "paper": first["paper"],
            "per_seed": {str(s): m for s, m in per_seed.items()},
            "across_seeds": across_seeds(per_seed),
            "total_seconds": total_seconds}


def write_seeds_report(out: Path, per_seed: dict, *, command: str | None = None,
                       total_seconds: float | None = None) -> dict:
    """Write ``out/metrics.json``, ``out/report.md`` and ``out/figures/`` over the seeds."""
    from multipred.experiments.seeds_report import render_seeds_markdown, seeds_figures

    out = Path(out)
    metrics = seeds_metrics(per_seed, command=command, total_seconds=total_seconds)
    figures = seeds_figures(out / "figures", metrics)
    text = json.dumps(metrics, indent=1)
    atomic_write(out / "metrics.json", lambda p: Path(p).write_text(text))
    md = render_seeds_markdown(metrics, figures)
    atomic_write(out / "report.md", lambda p: Path(p).write_text(md))
    return metrics
