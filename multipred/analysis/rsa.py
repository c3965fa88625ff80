"""Representational similarity analysis: Spearman correlation between two RDMs.

Two variants, labelled because they give different numbers:

``"rowwise"`` (the authors' analysis, the default)
    For every sample i, Spearman's rho between row i of the representation RDM and row i of the
    pose RDM (the diagonal included unless ``include_diagonal=False``; ties get average ranks),
    with the two-sided p from ``t = rho sqrt((m - 2) / (1 - rho^2))``, m - 2 degrees of
    freedom, m the row length. Reported: the mean rho and the fraction of samples whose
    correlation is positive and significant (p < alpha).
``"matrix"`` (rsatoolbox's ``compare_spearman`` way)
    One Spearman's rho over the upper triangles (diagonal excluded) of the two RDMs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from multipred._validation import check_positive_float, check_positive_int
from multipred.analysis import _common
from multipred.analysis._common import check_square, check_symmetric, row_blocks
from multipred.analysis.ranks import rank_rows

METHODS = ("rowwise", "matrix")


def spearman_p(rho, m: int) -> np.ndarray:
    """Two-sided p-value of Spearman's rho over ``m`` pairs (t approximation, m - 2 dof)."""
    rho = np.clip(np.asarray(rho, dtype=np.float64), -1.0, 1.0)
    df = m - 2
    with np.errstate(divide="ignore", invalid="ignore"):
        t = rho * np.sqrt(df / ((1.0 - rho) * (1.0 + rho)))
    from scipy import stats

    return 2.0 * stats.t.sf(np.abs(t), df)


def rho_critical(m: int, alpha: float = 0.001) -> float:
    """Smallest positive rho whose two-sided p over ``m`` pairs is below ``alpha``.

    This is the "significance line" of the paper's figures 5-7.
    """
    m = check_positive_int(m, "m", minimum=3)
    alpha = check_positive_float(alpha, "alpha")
    df = m - 2
    from scipy import stats

    t = stats.t.isf(alpha / 2.0, df)
    return float(t / np.sqrt(df + t * t))


def _bootstrap(rho: np.ndarray, level: float, n_boot: int, seed) -> tuple[float, float]:
    rng = np.random.default_rng(seed)
    n = rho.shape[0]
    means = np.empty(n_boot)
    step = max(1, (1 << 22) // n)
    for start in range(0, n_boot, step):
        k = min(step, n_boot - start)
        means[start:start + k] = rho[rng.integers(0, n, size=(k, n))].mean(axis=1)
    lo, hi = np.quantile(means, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return float(lo), float(hi)


@dataclass
class RSAResult:
    """Outcome of :func:`rsa`.

    Attributes
    ----------
    method : str
        ``"rowwise"`` or ``"matrix"``.
    rho : ndarray of shape (n,) or float
        Per-sample Spearman's rho (rowwise), or the single rho (matrix).
    p : ndarray of shape (n,) or float
        Two-sided p-values from the t approximation.
    alpha : float
        Significance level.
    n_pairs : int
        Number of entries each rho was computed over (row length, or upper-triangle size).
    mean_rho : float
        Mean of ``rho`` (the paper's first number); equals ``rho`` for the matrix method.
    significant : ndarray of bool, shape (n,)
        Rowwise only: ``(p < alpha) & (rho > 0)`` (an above-chance positive correlation).
    fraction_significant : float
        Rowwise: mean of ``significant`` (the paper's second number, as a fraction);
        matrix: NaN (a single test has no fraction).
    fraction_significant_two_sided : float
        Rowwise: fraction with ``p < alpha`` whatever the sign; matrix: NaN.
    rho_critical : float
        The positive rho at which p equals alpha (for the significance line of plots).
    ci_low, ci_high : float
        Percentile bootstrap interval of ``mean_rho`` (rowwise; resampling samples with
        replacement). The rows of an RDM are not independent, so read it as a lower bound on the
        real uncertainty. NaN for the matrix method.
    ci_level : float
        Coverage of the interval.
    n_boot : int
        Number of bootstrap resamples.
    """

    method: str
    rho: np.ndarray | float
    p: np.ndarray | float
    alpha: float
    n_pairs: int
    rho_critical: float
    ci_low: float = float("nan")
    ci_high: float = float("nan")
    ci_level: float = 0.95
    n_boot: int = 0
    significant: np.ndarray | None = field(default=None, repr=False)

    @property
    def mean_rho(self) -> float:
        return float(np.mean(self.rho))

    @property
    def fraction_significant(self) -> float:
        if self.significant is None:
            return float("nan")
        return float(np.mean(self.significant))

    @property
    def fraction_significant_two_sided(self) -> float:
        if self.method != "rowwise":
            return float("nan")
        return float(np.mean(np.asarray(self.p) < self.alpha))

    def bootstrap_ci(self, level: float = 0.95, n_boot: int = 1000, seed=0) -> tuple[float, float]:
        """Percentile bootstrap interval of the mean rho (rowwise method only)."""
        if self.method != "rowwise":
            raise ValueError("bootstrap_ci is defined for the rowwise method only")
        level = check_positive_float(level, "level")
        if level >= 1.0:
            raise ValueError(f"level must be in (0, 1), got {level}")
        n_boot = check_positive_int(n_boot, "n_boot")
        return _bootstrap(np.asarray(self.rho), level, n_boot, seed)

    def summary(self) -> dict:
        """The headline numbers as a plain dict (JSON friendly)."""
        return {"method": self.method, "mean_rho": self.mean_rho,
                "fraction_significant": self.fraction_significant,
                "alpha": self.alpha, "n_pairs": self.n_pairs,
                "rho_critical": self.rho_critical,
                "ci_low": self.ci_low, "ci_high": self.ci_high, "ci_level": self.ci_level}


def _pearson_of_ranks(rx: np.ndarray, ry: np.ndarray) -> np.ndarray:
    rx = rx - rx.mean(axis=1, keepdims=True)
    ry = ry - ry.mean(axis=1, keepdims=True)
    sxy = np.einsum("ij,ij->i", rx, ry)
    sxx = np.einsum("ij,ij->i", rx, rx)
    syy = np.einsum("ij,ij->i", ry, ry)
    return sxy, sxx, syy


def rowwise_spearman(D: np.ndarray, P: np.ndarray, *, include_diagonal: bool = True,
                     names: tuple[str, str] = ("D", "P")) -> np.ndarray:
    """Spearman's rho between row i of ``D`` and row i of ``P``, for every i (float64).

    Works block by block of rows, so temporaries stay bounded whatever n is. Constant rows
    (whose rank correlation is undefined) are refused.
    """
    n = D.shape[0]
    m = n if include_diagonal else n - 1
    rho = np.empty(n)
    for rows in row_blocks(n, n, elements=_common.BLOCK_ELEMENTS // 2):
        a, b = D[rows], P[rows]
        if not include_diagonal:
            keep = np.ones(a.shape, dtype=bool)
            keep[np.arange(a.shape[0]), np.arange(rows.start, rows.stop)] = False
            a = a[keep].reshape(a.shape[0], m)
            b = b[keep].reshape(b.shape[0], m)
        sxy, sxx, syy = _pearson_of_ranks(rank_rows(a), rank_rows(b))
        for s, nm in ((sxx, names[0]), (syy, names[1])):
            bad = np.flatnonzero(s <= 0.0)
            if bad.size:
                raise ValueError(f"{nm} has {bad.size} constant row(s) (first at index "
                                 f"{rows.start + int(bad[0])}); Spearman's rho is undefined there")
        rho[rows] = sxy / np.sqrt(sxx * syy)
    return np.clip(rho, -1.0, 1.0)


def rsa(D, P, *, alpha: float = 0.001, method: str = "rowwise", include_diagonal: bool = True,
        n_boot: int = 1000, ci_level: float = 0.95, seed=0) -> RSAResult:
    """Compare two RDMs (e.g. representation vs pose) by Spearman's rank correlation.

    Parameters
    ----------
    D, P : array_like, shape (n, n)
        The two dissimilarity matrices (n >= 3, finite), e.g. from :func:`representation_rdm`
        and :func:`pose_rdm`, or a within-set distance matrix of a template matcher.
    alpha : float
        Significance level (paper: 0.001).
    method : {"rowwise", "matrix"}
        ``"rowwise"``: one rho per sample, row i of ``D`` against row i of ``P`` (the authors'
        analysis). ``"matrix"``: one rho over the upper triangles (rsatoolbox's
        ``compare_spearman``); both matrices must then be symmetric.
    include_diagonal : bool
        Rowwise only: keep the diagonal entry of each row (as the authors did).
    n_boot : int
        Bootstrap resamples for the interval of the mean rho (rowwise); 0 skips it.
    ci_level : float
        Coverage of that interval.
    seed : int or None
        Seed of the bootstrap.

    Returns
    -------
    RSAResult

    Notes
    -----
    Vectorised: rows are ranked block by block with one argsort each (no Python loop over
    samples); memory is the two inputs (``O(n^2)``, float32 recommended: 800 MB for two
    n = 10 000 matrices) plus bounded blocks.
    """
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    alpha = check_positive_float(alpha, "alpha")
    if alpha >= 1.0:
        raise ValueError(f"alpha must be in (0, 1), got {alpha}")
    D = check_square(D, "D", min_n=3 if include_diagonal or method == "matrix" else 4)
    P = check_square(P, "P", min_n=3)
    if D.shape != P.shape:
        raise ValueError(f"D and P must describe the same samples: got shapes {D.shape} "
                         f"and {P.shape}")
    n = D.shape[0]
    if method == "matrix":
        check_symmetric(D, "D")
        check_symmetric(P, "P")
        iu = np.triu_indices(n, k=1)
        m = iu[0].size
        sxy, sxx, syy = _pearson_of_ranks(rank_rows(D[iu][None, :]), rank_rows(P[iu][None, :]))
        for s, nm in ((sxx, "D"), (syy, "P")):
            if s[0] <= 0.0:
                raise ValueError(f"{nm} is constant off the diagonal; Spearman's rho is undefined")
        r = float(np.clip(sxy[0] / np.sqrt(sxx[0] * syy[0]), -1.0, 1.0))
        return RSAResult(method=method, rho=r, p=float(spearman_p(r, m)), alpha=alpha,
                         n_pairs=m, rho_critical=rho_critical(m, alpha), ci_level=ci_level)
    n_boot = check_positive_int(n_boot, "n_boot", minimum=0)
    rho = rowwise_spearman(D, P, include_diagonal=include_diagonal)
    m = n if include_diagonal else n - 1
    p = spearman_p(rho, m)
    res = RSAResult(method=method, rho=rho, p=p, alpha=alpha, n_pairs=m,
                    rho_critical=rho_critical(m, alpha), ci_level=ci_level, n_boot=n_boot,
                    significant=(p < alpha) & (rho > 0))
    if n_boot:
        res.ci_low, res.ci_high = res.bootstrap_ci(ci_level, n_boot, seed)
    return res
