"""Place-recognition ROC and precision-recall, as in the paper's figure 13 and VPR-Bench.

Conventions (the paper's section 2.4 / 4.3.3):

* For each query sample the reference sample with the lowest representation distance is its
  *candidate* match.
* The candidate is *Positive* if its distance is strictly below the representation threshold,
  *Negative* otherwise.
* It is *True* if the pose distance (unnormalised Eq. 9) of the pair is strictly below
  ``pose_threshold`` (paper: 0.2), *False* otherwise.
* TP = Positive and True, FP = Positive and False, FN = Negative and True, TN = Negative and
  False; TPR = TP / (TP + FN), FPR = FP / (FP + TN), geometric mean sqrt(TPR (1 - FPR)).
* The best threshold is the first one with the highest geometric mean; ``confusion``,
  ``precision``, ``recall`` and ``f1`` are reported there.
* ``auc``: trapezoidal area under the swept (FPR, TPR) points, closed with (0, 0) and (1, 1).

VPR-Bench-style numbers use the same TP and FP but take recall over every query that *has* a
true match somewhere in the reference set (``has_match``): ``vpr_recall = TP / n_matchable``.
``pr_auc`` is the trapezoidal area under (vpr_recall, precision) over the thresholds with at
least one Positive; ``recall_at_100_precision`` is the largest vpr_recall with no FP (0 if none).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipred._validation import check_array, check_positive_float, check_positive_int
from multipred.analysis._common import check_matrix, check_poses, check_same_length
from multipred.analysis.rdm import METRICS, pose_distance, representation_distance


def _trapezoid(y: np.ndarray, x: np.ndarray) -> float:
    return float(np.sum(np.diff(x) * (y[1:] + y[:-1]) * 0.5))


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    # the inner where keeps every divisor positive: no division by zero, no warning
    return np.where(den > 0, num / np.where(den > 0, den, 1), np.nan)


def cross_distances(Z_query, poses_query, Z_ref=None, poses_ref=None, *,
                    metric: str = "correlation", rot_scale: float = 0.3,
                    trans_scale: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Query x reference representation distances and pose distances, checked for shape.

    With ``metric="precomputed"``, ``Z_query`` is already the ``(n_query, n_ref)`` distance
    matrix and ``Z_ref`` must be None.

    Returns
    -------
    D : ndarray, shape (n_query, n_ref)
        Representation distances.
    PD : ndarray, shape (n_query, n_ref)
        Pose distances (unnormalised Eq. 9), float64.
    """
    pq = check_poses(poses_query, "poses_query")
    if poses_ref is None:
        raise ValueError("poses_ref is required: the poses of the reference samples")
    pr = check_poses(poses_ref, "poses_ref")
    if metric == "precomputed":
        if Z_ref is not None:
            raise ValueError("with metric='precomputed', Z_query is the (n_query, n_ref) "
                             "distance matrix and Z_ref must be None")
        D = check_matrix(Z_query, "distances (Z_query)", shape=(pq.shape[0], pr.shape[0]))
    elif metric in METRICS:
        if Z_ref is None:
            raise ValueError("Z_ref is required (or pass metric='precomputed' with a "
                             "query x reference distance matrix as Z_query)")
        Zq = check_array(Z_query, "Z_query", ndim=2)
        Zr = check_array(Z_ref, "Z_ref", ndim=2)
        check_same_length(Zq, pq, "Z_query", "poses_query")
        check_same_length(Zr, pr, "Z_ref", "poses_ref")
        D = representation_distance(Zq, Zr, metric=metric)
    else:
        raise ValueError(f"metric must be one of {METRICS + ('precomputed',)}, got {metric!r}")
    PD = pose_distance(pq, pr, rot_scale=rot_scale, trans_scale=trans_scale, dtype=np.float64)
    return D, PD


@dataclass
class ROCResult:
    """Outcome of :func:`place_recognition_roc` (conventions in the module docstring).

    Attributes
    ----------
    thresholds : ndarray, shape (k,)
    tp, fp, fn, tn : ndarray of int, shape (k,)
        Confusion counts at each threshold.
    tpr, fpr, gmean : ndarray, shape (k,)
    precision_curve, recall_curve, f1_curve, vpr_recall_curve : ndarray, shape (k,)
        Precision TP/(TP+FP) (NaN without Positives), recall TP/(TP+FN) (= tpr),
        F1 2TP/(2TP+FP+FN), and the VPR-Bench recall TP / n_matchable.
    auc : float
    best_index : int
    best_threshold : float
    confusion : ndarray of int, shape (2, 2)
        At the best threshold: ``[[TP, FN], [FP, TN]]`` (rows: actually True / False;
        columns: predicted Positive / Negative).
    precision, recall, f1 : float
        At the best threshold.
    pr_auc, recall_at_100_precision : float
        VPR-Bench conventions.
    candidate : ndarray of int, shape (n_query,)
        Index of each query's nearest reference (in representation space).
    candidate_distance, candidate_pose_distance : ndarray, shape (n_query,)
    candidate_is_true : ndarray of bool, shape (n_query,)
    has_match : ndarray of bool, shape (n_query,)
        The query has some reference within ``pose_threshold``.
    pose_threshold : float
    """

    thresholds: np.ndarray
    tp: np.ndarray
    fp: np.ndarray
    fn: np.ndarray
    tn: np.ndarray
    candidate: np.ndarray
    candidate_distance: np.ndarray
    candidate_pose_distance: np.ndarray
    has_match: np.ndarray
    pose_threshold: float

    @property
    def candidate_is_true(self) -> np.ndarray:
        return self.candidate_pose_distance < self.pose_threshold

    @property
    def tpr(self) -> np.ndarray:
        return _ratio(self.tp, self.tp + self.fn)

    @property
    def fpr(self) -> np.ndarray:
        return _ratio(self.fp, self.fp + self.tn)

    @property
    def gmean(self) -> np.ndarray:
        return np.sqrt(self.tpr * (1.0 - self.fpr))

    @property
    def precision_curve(self) -> np.ndarray:
        return _ratio(self.tp, self.tp + self.fp)

    @property
    def recall_curve(self) -> np.ndarray:
        return self.tpr

    @property
    def f1_curve(self) -> np.ndarray:
        return _ratio(2 * self.tp, 2 * self.tp + self.fp + self.fn)

    @property
    def vpr_recall_curve(self) -> np.ndarray:
        return self.tp / float(np.count_nonzero(self.has_match))

    @property
    def auc(self) -> float:
        fpr = np.concatenate([[0.0], self.fpr, [1.0]])
        tpr = np.concatenate([[0.0], self.tpr, [1.0]])
        return _trapezoid(tpr, fpr)

    @property
    def best_index(self) -> int:
        return int(np.argmax(self.gmean))

    @property
    def best_threshold(self) -> float:
        return float(self.thresholds[self.best_index])

    @property
    def confusion(self) -> np.ndarray:
        k = self.best_index
        return np.array([[self.tp[k], self.fn[k]], [self.fp[k], self.tn[k]]], dtype=np.int64)

    @property
    def precision(self) -> float:
        return float(self.precision_curve[self.best_index])

    @property
    def recall(self) -> float:
        return float(self.recall_curve[self.best_index])

    @property
    def f1(self) -> float:
        return float(self.f1_curve[self.best_index])

    @property
    def pr_auc(self) -> float:
        p = self.precision_curve
        ok = ~np.isnan(p)
        if np.count_nonzero(ok) < 2:
            return float("nan")
        return _trapezoid(p[ok], self.vpr_recall_curve[ok])

    @property
    def recall_at_100_precision(self) -> float:
        ok = (self.fp == 0) & (self.tp > 0)
        return float(self.vpr_recall_curve[ok].max()) if np.any(ok) else 0.0

    def summary(self) -> dict:
        """The headline numbers as a plain dict (JSON friendly)."""
        c = self.confusion
        return {"auc": self.auc, "best_threshold": self.best_threshold,
                "precision": self.precision, "recall": self.recall, "f1": self.f1,
                "pr_auc": self.pr_auc, "recall_at_100_precision": self.recall_at_100_precision,
                "tp": int(c[0, 0]), "fn": int(c[0, 1]), "fp": int(c[1, 0]), "tn": int(c[1, 1]),
                "pose_threshold": self.pose_threshold, "n_queries": int(self.candidate.size)}


def _check_thresholds(thresholds) -> np.ndarray:
    if thresholds is None:
        return np.linspace(0.001, 1.0, 1000)
    t = check_array(thresholds, "thresholds", ndim=1, dtype=np.float64, min_rows=2)
    if np.any(np.diff(t) <= 0):
        raise ValueError("thresholds must be strictly increasing")
    return t


def sweep_counts(distance: np.ndarray, true: np.ndarray, thresholds: np.ndarray):
    """TP and FP counts at every threshold: candidates with ``distance < threshold``.

    One sort of each class and one ``searchsorted``: ``O((n + k) log n)`` for n candidates and
    k thresholds. FN and TN follow as ``n_true - TP`` and ``n_false - FP``.
    """
    tp = np.searchsorted(np.sort(distance[true]), thresholds, side="left").astype(np.int64)
    fp = np.searchsorted(np.sort(distance[~true]), thresholds, side="left").astype(np.int64)
    return tp, fp


def place_recognition_roc(Z_query, poses_query, Z_ref=None, poses_ref=None, *,
                          pose_threshold: float = 0.2, thresholds=None,
                          metric: str = "correlation", rot_scale: float = 0.3,
                          trans_scale: float = 1.0) -> ROCResult:
    """The paper's place-recognition ROC between a query set and a reference set.

    Parameters
    ----------
    Z_query : array_like, shape (n_query, d) or (n_query, n_ref)
        Query representations; with ``metric="precomputed"`` the query x reference distance
        matrix (e.g. from a template matcher).
    poses_query : array_like, shape (n_query, 3)
    Z_ref : array_like, shape (n_ref, d), optional
        Reference representations (None with ``metric="precomputed"``).
    poses_ref : array_like, shape (n_ref, 3)
    pose_threshold : float
        A candidate pair is True when its pose distance is below this (paper: 0.2).
    thresholds : array_like, optional
        Increasing representation thresholds; default ``np.linspace(0.001, 1, 1000)``.
    metric : {"correlation", "cosine", "euclidean", "precomputed"}
    rot_scale : float
        Weight of the rotation term of the pose metric.
    trans_scale : float
        Weight of the translation term of the pose metric.

    Returns
    -------
    ROCResult

    Notes
    -----
    Memory ``O(n_query n_ref)`` for the two distance matrices; the sweep itself is
    ``O((n_query + k) log n_query)`` (sorted candidate distances and one ``searchsorted``).
    Refused when every candidate is True or every one is False (the ROC is then undefined).
    """
    pose_threshold = check_positive_float(pose_threshold, "pose_threshold")
    thr = _check_thresholds(thresholds)
    D, PD = cross_distances(Z_query, poses_query, Z_ref, poses_ref, metric=metric,
                            rot_scale=rot_scale, trans_scale=trans_scale)
    q = np.arange(D.shape[0])
    cand = np.argmin(D, axis=1)
    cd = D[q, cand].astype(np.float64)
    cpd = PD[q, cand]
    true = cpd < pose_threshold
    n_true = int(np.count_nonzero(true))
    if n_true == 0 or n_true == true.size:
        kind = "no" if n_true == 0 else "every"
        raise ValueError(f"{kind} query's candidate match is within pose_threshold="
                         f"{pose_threshold}: the ROC needs both True and False candidates; "
                         f"choose another pose_threshold")
    tp, fp = sweep_counts(cd, true, thr)
    return ROCResult(thresholds=thr, tp=tp, fp=fp, fn=n_true - tp, tn=(true.size - n_true) - fp,
                     candidate=cand, candidate_distance=cd, candidate_pose_distance=cpd,
                     has_match=np.any(PD < pose_threshold, axis=1),
                     pose_threshold=pose_threshold)


def recall_at_n(Z_query, poses_query, Z_ref=None, poses_ref=None, *, n=(1, 5, 10, 20),
                pose_threshold: float = 0.2, metric: str = "correlation",
                rot_scale: float = 0.3, trans_scale: float = 1.0) -> dict[int, float]:
    """Recall@N: the fraction of queries with a true match among their N nearest references.

    A reference is a true match when its pose distance to the query is below
    ``pose_threshold``. As in VPR benchmarks, the fraction is taken over the queries that have
    at least one true match in the reference set. References at the same distance rank in
    the order of their index (a stable sort of each row of distances).

    Parameters
    ----------
    Z_query, poses_query, Z_ref, poses_ref, metric, rot_scale, trans_scale
        As in :func:`place_recognition_roc` (``metric="precomputed"`` accepted).
    n : int or sequence of int
        The N values (each between 1 and n_ref).
    pose_threshold : float

    Returns
    -------
    dict
        ``{N: recall}`` for each N, in the order given.

    Notes
    -----
    ``O(n_query n_ref)`` time and memory, with no sort: a query's rank is the number of
    references ahead of its first true match.
    """
    pose_threshold = check_positive_float(pose_threshold, "pose_threshold")
    D, PD = cross_distances(Z_query, poses_query, Z_ref, poses_ref, metric=metric,
                            rot_scale=rot_scale, trans_scale=trans_scale)
    ns = [n] if np.isscalar(n) else list(n)
    if not ns:
        raise ValueError("n must name at least one N")
    n_ref = D.shape[1]
    for v in ns:
        check_positive_int(v, "n")
        if v > n_ref:
            raise ValueError(f"n values must be at most the number of references ({n_ref}), "
                             f"got {v}")
    good = PD < pose_threshold
    matchable = np.any(good, axis=1)
    if not np.any(matchable):
        raise ValueError(f"no query has a reference within pose_threshold={pose_threshold}; "
                         f"Recall@N is undefined")
    # rank of each query's first true match: the references strictly nearer, and those at the
    # same distance with a lower index (the order of a stable sort of the row)
    q = np.arange(D.shape[0])
    j = np.argmin(np.where(good, D, np.inf), axis=1)  # lowest-index true match at the least distance
    d = D[q, j][:, None]
    ahead = (D < d) | ((D == d) & (np.arange(n_ref) < j[:, None]))
    first = np.count_nonzero(ahead, axis=1)[matchable]
    return {int(v): float(np.mean(first < v)) for v in ns}
