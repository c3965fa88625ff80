"""What the data itself holds, before any model speaks: contact statistics and raw-feature RSA.

For one data set (arrays only, no model): how often any whisker touches, how many whiskers touch
when one does, and how well each sense's raw features already code place: the rowwise RSA
(:func:`~multipred.analysis.rsa.rsa`) between the ``1 - Pearson`` RDM of the raw feature vectors
(the template baseline's representation) and the pose RDM, next to the paper's random control
put through the same code. A one-sided Wilcoxon signed-rank test on the per-sample rho says
whether a sense codes place above chance.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from scipy import stats

from multipred._validation import check_array, check_positive_float, check_positive_int
from multipred.analysis._common import check_poses
from multipred.analysis.controls import random_control
from multipred.analysis.rdm import METRICS, pose_rdm, representation_rdm
from multipred.analysis.rsa import rsa

#: the name under which the random control is reported
RANDOM = "random"
_SENSE = {"tactile": "touch", "range": "range"}


def contact_statistics(contacts) -> dict:
    """Share of samples with any whisker touching, and whiskers touching per such sample.

    Parameters
    ----------
    contacts : array_like of bool, shape (n, n_whiskers)
        Contact flag of every whisker at every sample.

    Returns
    -------
    dict
        ``contact_share`` (fraction of samples with at least one contact) and
        ``whiskers_per_contact`` (mean number of touching whiskers over those samples; NaN when
        no sample has a contact).
    """
    c = check_array(contacts, "contacts", ndim=2)
    if c.dtype != bool and not np.all((c == 0) | (c == 1)):
        raise ValueError("contacts must be boolean (or 0/1) flags, got other values")
    count = c.sum(axis=1)  # of 0/1 flags: the number of touching whiskers, whatever the dtype
    touching = count > 0
    return {"contact_share": float(touching.mean()),
            "whiskers_per_contact": float(count[touching].mean()) if touching.any() else
            float("nan")}


def _rsa_summary(res) -> dict:
    return {"mean_rho": float(res.mean_rho), "fraction_significant": float(res.fraction_significant)}


def set_diagnostics(features: Mapping, poses, contacts=None, *, alpha: float = 0.001,
                    random_dim: int = 100, seed=0,
                    metrics: Mapping | None = None) -> tuple[dict, dict]:
    """Diagnostics of one data set.

    Parameters
    ----------
    features : dict
        Modality name -> raw feature array ``(n, d)`` (e.g. the preprocessed ``"tactile"``
        72-value vectors and ``"visual"`` pixels).
    poses : array_like, shape (n, 3)
        Ground-truth poses ``(x, y, theta)``.
    contacts : array_like of bool, shape (n, n_whiskers), optional
        Whisker contact flags; adds :func:`contact_statistics`.
    alpha : float
        Significance level of the rowwise RSA (paper: 0.001).
    random_dim : int
        Width of the random control (paper: 100).
    seed : int
        Seed of the random control.
    metrics : dict, optional
        Modality -> RDM metric (``"correlation"``, ``"cosine"`` or ``"euclidean"``); a modality
        not named uses ``"correlation"`` (``1 - Pearson``). Distances in common physical units
        (e.g. the infrared ``"range"`` in metres, whose all-clear reading is the same value
        on every sensor) are compared with ``"euclidean"``.

    Returns
    -------
    summary : dict
        ``n`` (samples in the RSA), ``n_constant`` (samples left out of the RSA because their
        features are constant in some modality compared by correlation, e.g. a camera frame
        filled by one wall: the ``1 - Pearson`` distance is undefined for them), the contact statistics (over all
        samples), ``rsa`` (per modality and ``"random"``: mean rho and fraction significant)
        and ``above_random`` (per modality: the one-sided Wilcoxon signed-rank p of
        "per-sample rho above the random control's").
    rho : dict
        Per-sample rho arrays (of the samples in the RSA), by the same names as
        ``summary["rsa"]``.
    """
    alpha = check_positive_float(alpha, "alpha")
    random_dim = check_positive_int(random_dim, "random_dim", minimum=2)
    if not isinstance(features, Mapping) or not features:
        raise ValueError(f"features must be a non-empty dict of modality -> (n, d) array, "
                         f"got {type(features).__name__}")
    if RANDOM in features:
        raise ValueError(f"features must not contain a modality named {RANDOM!r} "
                         "(that name is the random control's)")
    metrics = dict(metrics or {})
    for name, metric in metrics.items():
        if name not in features:
            raise ValueError(f"metrics names {name!r}, which is not in features "
                             f"{sorted(features)}")
        if metric not in METRICS:
            raise ValueError(f"metrics[{name!r}] must be one of {METRICS}, got {metric!r}")
    poses = check_poses(poses, "poses")
    n = poses.shape[0]
    summary: dict = {}
    if contacts is not None:
        c = np.asarray(contacts)
        if c.ndim != 2 or c.shape[0] != n:
            raise ValueError(f"contacts must have shape ({n}, n_whiskers), got {c.shape}")
        summary.update(contact_statistics(c))
    reps = {}
    for name, x in features.items():
        x = check_array(x, f"features[{name!r}]", ndim=2)
        if x.shape[0] != n:
            raise ValueError(f"features[{name!r}] has {x.shape[0]} rows, poses has {n}")
        reps[name] = x
    keep = np.ones(n, bool)
    for name, x in reps.items():
        metric = metrics.get(name, "correlation")
        if metric == "correlation":
            keep &= ~_constant_rows(x)
        elif metric == "cosine":
            keep &= ~_constant_rows(x, about_mean=False)
    m = int(keep.sum())
    if m < 3:
        raise ValueError(f"poses must hold at least 3 samples with non-constant features for an "
                         f"RSA, got {m} (of {n})")
    summary = {"n": m, "n_constant": n - m, **summary}
    reps = {name: x[keep] for name, x in reps.items()}
    reps[RANDOM] = random_control(m, random_dim, seed)
    P = pose_rdm(poses[keep])
    rho, summary["rsa"] = {}, {}
    for name, x in reps.items():
        res = rsa(representation_rdm(x, metric=metrics.get(name, "correlation")), P,
                  alpha=alpha, n_boot=0)
        rho[name] = np.asarray(res.rho)
        summary["rsa"][name] = _rsa_summary(res)
    summary["above_random"] = {name: _wilcoxon_greater(rho[name], rho[RANDOM])
                               for name in features}
    return summary, rho


def _constant_rows(x: np.ndarray, about_mean: bool = True) -> np.ndarray:
    """Rows whose values are all equal (the test the correlation distance refuses), or with
    ``about_mean=False`` all zero (the cosine distance's)."""
    x = np.asarray(x, dtype=np.float64)
    c = x - x.mean(axis=1, keepdims=True) if about_mean else x
    return np.sqrt(np.einsum("ij,ij->i", c, c)) <= 1e-12 * max(1.0, float(np.abs(x).max()))


def _wilcoxon_greater(a: np.ndarray, b: np.ndarray) -> float:
    """One-sided Wilcoxon signed-rank p of ``a > b`` (paired); 1.0 when every pair ties."""
    d = a - b
    if not np.any(d != 0):
        return 1.0
    return float(stats.wilcoxon(a, b, alternative="greater").pvalue)


def data_diagnostics(sets: Mapping, *, alpha: float = 0.001, random_dim: int = 100,
                     seed=0) -> dict:
    """:func:`set_diagnostics` for every set of a suite.

    Parameters
    ----------
    sets : dict
        Set name -> dict with ``"features"`` (modality -> ``(n, d)`` array), ``"poses"`` and
        optionally ``"contacts"`` and ``"metrics"`` (see :func:`set_diagnostics`).
    alpha, random_dim, seed
        As in :func:`set_diagnostics`; each set's random control is drawn with ``seed``.

    Returns
    -------
    dict
        Set name -> summary (JSON-able).
    """
    if not isinstance(sets, Mapping):
        raise ValueError(f"sets must be a dict of set name -> arrays, got {type(sets).__name__}")
    out = {}
    for name, s in sets.items():
        if not isinstance(s, Mapping) or "features" not in s or "poses" not in s:
            raise ValueError(f"sets[{name!r}] must be a dict with 'features' and 'poses' "
                             "(and optionally 'contacts')")
        out[name] = set_diagnostics(s["features"], s["poses"], s.get("contacts"), alpha=alpha,
                                    random_dim=random_dim, seed=seed,
                                    metrics=s.get("metrics"))[0]
    return out


def format_diagnostics(diag: Mapping, alpha: float = 0.001) -> list[str]:
    """Plain-text table lines of :func:`data_diagnostics` output (for consoles and reports)."""
    names = list(dict.fromkeys(m for d in diag.values() for m in d["rsa"] if m != RANDOM))
    names += [RANDOM] if diag else []
    tests = [m for m in ("tactile", "range") if m in names]
    head = f"{'set':<8}{'n':>6}{'contact':>9}{'whiskers':>9}" + "".join(
        f"{m + ' rho/sig':>20}" for m in names) + "".join(
        f"  {_SENSE[m]} > random (p)" for m in tests)
    lines = [head]
    for set_name, d in diag.items():
        row = f"{set_name:<8}{d['n']:>6}"
        share, wpc = d.get("contact_share"), d.get("whiskers_per_contact")
        row += f"{share:>9.0%}" if share is not None else f"{'n/a':>9}"
        row += f"{wpc:>9.1f}" if wpc is not None else f"{'n/a':>9}"
        for m in names:
            r = d["rsa"].get(m)
            row += (f"{r['mean_rho']:>12.3f} /{100 * r['fraction_significant']:>5.1f}%" if r
                    else f"{'n/a':>20}")
        for m in tests:
            p = d["above_random"].get(m)
            width = len(f"  {_SENSE[m]} > random (p)")
            cell = "-" if p is None else f"{p:.1e}{' yes' if p < alpha else ' NO'}"
            row += f"{cell:>{width}}"
        lines.append(row)
    return lines
