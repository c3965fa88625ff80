"""Three readings of "RSA over all test sets" (the paper's N = 292), side by side.

The paper reports one mean rho and one percentage of significant samples "across all test data
sets, N = 292" and draws figure 7's significance line at N = 292; its text allows three readings,
which give different numbers:

``"pooled"``
    One representation RDM and one pose RDM per test set; each sample's rowwise rho and its
    significance at that set's n; the per-sample results of all sets concatenated.
``"all_sets"``
    ONE representation RDM and ONE pose RDM over all test samples together (the pose RDM
    normalised by its own maximum); rho and significance at n = the total number of samples.
``"pooled_total_n"``
    The rhos of ``"pooled"`` (per-set RDMs), significance tested at n = the total number of
    test samples, as figure 7's line is drawn.

Every reading is summarised as ``{"mean_rho", "fraction_significant", "n", "p_mean_rho"}``:
``n`` is the number of per-sample rhos, ``fraction_significant`` counts ``p < alpha`` and
``rho > 0``, ``p_mean_rho`` is the one-sided Wilcoxon signed-rank p that the rhos are centred
above zero. ``"n_test"`` adds the row length the significance test used (a list, one per set,
for ``"pooled"``).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from multipred._validation import check_positive_float
from multipred.analysis.rsa import rowwise_spearman, spearman_p

READINGS = ("pooled", "all_sets", "pooled_total_n")


def wilcoxon_positive(rho) -> float:
    """One-sided Wilcoxon signed-rank p that the values ``rho`` are centred above zero."""
    rho = np.asarray(rho, dtype=np.float64).ravel()
    rho = rho[np.isfinite(rho)]
    if rho.size < 3 or np.all(rho == 0):
        return 1.0
    return float(stats.wilcoxon(rho, alternative="greater").pvalue)


def _summary(rho: np.ndarray, p: np.ndarray, alpha: float, n_test) -> dict:
    return {"mean_rho": float(np.mean(rho)),
            "fraction_significant": float(np.mean((p < alpha) & (rho > 0))),
            "n": int(rho.size), "p_mean_rho": wilcoxon_positive(rho), "n_test": n_test}


def rsa_readings(per_set, joint=None, *, alpha: float = 0.001) -> dict:
    """Summaries of the three readings of RSA over several test sets.

    Parameters
    ----------
    per_set : sequence of (D, P)
        For each test set its representation RDM ``D`` and pose RDM ``P`` (both ``(n_s, n_s)``).
    joint : (D, P), optional
        The RDMs over all test samples together (``(N, N)``, N = the sum of the ``n_s``, in the
        order of ``per_set``); ``None`` leaves ``"all_sets"`` out.
    alpha : float
        Significance level (paper: 0.001).

    Returns
    -------
    dict
        ``{reading: {"mean_rho", "fraction_significant", "n", "p_mean_rho", "n_test"}}`` for the
        readings of :data:`READINGS` (``"all_sets"`` only when ``joint`` is given).
    """
    alpha = check_positive_float(alpha, "alpha")
    if alpha >= 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    per_set = list(per_set)
    if not per_set:
        raise ValueError("per_set must hold at least one (D, P) pair, got none")
    rhos, ps, sizes = [], [], []
    for i, pair in enumerate(per_set):
        D, P = (np.asarray(a) for a in pair)
        if D.ndim != 2 or D.shape[0] != D.shape[1] or D.shape != P.shape or D.shape[0] < 3:
            raise ValueError(f"per_set[{i}] must be two square matrices of the same shape with "
                             f"n >= 3, got {D.shape} and {P.shape}")
        rho = rowwise_spearman(D, P)
        rhos.append(rho)
        ps.append(spearman_p(rho, D.shape[0]))
        sizes.append(int(D.shape[0]))
    rho, p = np.concatenate(rhos), np.concatenate(ps)
    total = int(rho.size)
    out = {"pooled": _summary(rho, p, alpha, sizes),
           "pooled_total_n": _summary(rho, spearman_p(rho, total), alpha, total)}
    if joint is not None:
        D, P = (np.asarray(a) for a in joint)
        if D.shape != (total, total) or P.shape != (total, total):
            raise ValueError(f"joint must be two ({total}, {total}) matrices (all test samples "
                             f"together), got {D.shape} and {P.shape}")
        rj = rowwise_spearman(D, P)
        out["all_sets"] = _summary(rj, spearman_p(rj, total), alpha, total)
    return {k: out[k] for k in READINGS if k in out}
