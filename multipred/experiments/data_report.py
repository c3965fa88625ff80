"""The data section of every report: per set, what the senses hold before any model speaks.

Turns Datasets into the plain arrays :func:`multipred.analysis.diagnostics.data_diagnostics`
takes (the preprocessed tactile vectors and pixels, as the template baseline sees them, the
raw infrared ranges in metres when every set has them, compared by Euclidean distance, the
head poses and the contact flags) and renders the result as Markdown.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from multipred.analysis.diagnostics import RANDOM, data_diagnostics

LABEL = {"tactile": "touch alone", "visual": "vision alone", "range": "range alone",
         RANDOM: "random control"}


def suite_diagnostics(sets: Mapping, preprocessor=None, *, alpha: float = 0.001,
                      seed: int = 0) -> dict:
    """Diagnostics of every set of a suite (``{name: Dataset}``) with at least 3 samples.

    Sets with fewer than 3 samples (too few for an RSA) are left out of the result.

    Parameters
    ----------
    sets : dict
        Set name -> :class:`~multipred.data.Dataset`.
    preprocessor : multipred.data.Preprocessor, optional
        Fitted preprocessor; default: one fitted on ``sets["train"]`` (or, without a training
        set, on the first set).
    alpha : float
        Significance level of the rowwise RSA.
    seed : int
        Seed of the random control.
    """
    from multipred.data import Preprocessor

    if not sets:
        raise ValueError("sets must hold at least one Dataset")
    if preprocessor is None:
        preprocessor = Preprocessor().fit(sets.get("train", next(iter(sets.values()))))
    arrays = {}
    with_range = all(getattr(ds, "range", None) is not None for ds in sets.values())
    for name, ds in sets.items():
        if len(ds) < 3:
            continue
        x = preprocessor.transform(ds)
        features = {m: x[m] for m in ("tactile", "visual") if m in x}
        metrics = {}
        # raw metres: the same scale on every sensor, no preprocessing; a set whose ranges
        # take fewer than 3 distinct values (e.g. nothing ever in reach) has no range RSA
        if with_range and len(np.unique(ds.range, axis=0)) >= 3:
            features["range"], metrics["range"] = ds.range, "euclidean"
        arrays[name] = {"features": features, "poses": ds.poses, "contacts": ds.contacts,
                        "metrics": metrics}
    diag = data_diagnostics(arrays, alpha=alpha, seed=seed)
    for d in diag.values():  # JSON has no NaN: a set without any contact says None
        if _missing(d.get("whiskers_per_contact", 0.0)):
            d["whiskers_per_contact"] = None
    return diag


def _missing(x) -> bool:
    return x is None or (isinstance(x, float) and math.isnan(x))


def _pct(x) -> str:
    return "n/a" if _missing(x) else f"{100 * x:.1f} %"


def diagnostics_markdown(diag: Mapping, alpha: float = 0.001) -> list[str]:
    """Markdown lines (a paragraph and a table) of :func:`suite_diagnostics` output."""
    if not diag:
        return []
    mods = list(dict.fromkeys(m for d in diag.values() for m in d["rsa"] if m != RANDOM))
    mods.append(RANDOM)
    lines = [("Per set, before any model: the share of samples with any whisker touching, the "
              "mean number of whiskers touching over those samples, and the rowwise RSA (mean "
              f"rho / share significant at p < {alpha}) of each sense's raw features (1 - Pearson "
              "RDM of the preprocessed vectors: the template baseline; the infrared ranges, "
              "when recorded, raw in metres with the Euclidean RDM) and of random vectors. "
              "*touch > random* (and *range > random*) is the one-sided Wilcoxon signed-rank p "
              "of the per-sample rho. "
              "Samples whose features are constant in a sense (a camera frame filled by one "
              "wall) have no correlation distance and are left out of the RSA (*constant*)."),
             "", "| set | samples | contact | whiskers per contact | "
             + " | ".join(LABEL.get(m, m) for m in mods) + " | touch > random (p) |"
             + (" range > random (p) |" if "range" in mods else ""),
             "|---|---|---|---|" + "---|" * len(mods) + "---|" * (2 if "range" in mods else 1)]
    for name, d in diag.items():
        cells = [f"{d['rsa'][m]['mean_rho']:.3f} / {_pct(d['rsa'][m]['fraction_significant'])}"
                 if m in d["rsa"] else "n/a" for m in mods]
        p = d["above_random"].get("tactile")
        wpc = d.get("whiskers_per_contact")
        n = f"{d['n']}" + (f" (+{d['n_constant']} constant)" if d.get("n_constant") else "")
        pr = d["above_random"].get("range")
        lines.append(f"| {name} | {n} | {_pct(d.get('contact_share'))} | "
                     f"{'n/a' if _missing(wpc) else f'{wpc:.1f}'} | " + " | ".join(cells)
                     + f" | {'-' if p is None else f'{p:.1e}'} |"
                     + ("" if "range" not in mods else f" {'-' if pr is None else f'{pr:.1e}'} |"))
    return lines
