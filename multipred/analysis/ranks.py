"""Row-wise average ranks (ties share the mean of their positions), vectorised."""

from __future__ import annotations

import numpy as np


def _tie_average(starts: np.ndarray) -> np.ndarray:
    """Average 1-based rank of each sorted position, given where each run of ties starts."""
    b, m = starts.shape
    pos = np.broadcast_to(np.arange(m), (b, m))
    ends = np.ones((b, m), dtype=bool)
    ends[:, :-1] = starts[:, 1:]
    first = np.maximum.accumulate(np.where(starts, pos, 0), axis=1)
    last = np.minimum.accumulate(np.where(ends, pos, m - 1)[:, ::-1], axis=1)[:, ::-1]
    return 0.5 * (first + last) + 1.0


def rank_rows(X: np.ndarray) -> np.ndarray:
    """Average ranks (1-based, float64) of each row of a 2-D array.

    Equivalent to ``scipy.stats.rankdata(X, method="average", axis=1)``, computed with one
    argsort of the whole block and no Python loop over rows; the tie bookkeeping runs only on
    the rows that have ties.

    Parameters
    ----------
    X : ndarray, shape (b, m)

    Returns
    -------
    ndarray, shape (b, m), float64
    """
    X = np.asarray(X)
    b, m = X.shape
    order = np.argsort(X, axis=1)  # any order of tied values gives the same averages
    s = np.take_along_axis(X, order, axis=1)
    starts = np.ones((b, m), dtype=bool)
    np.not_equal(s[:, 1:], s[:, :-1], out=starts[:, 1:])
    avg = np.empty((b, m))
    avg[:] = np.arange(1.0, m + 1.0)
    tied = np.flatnonzero(~starts.all(axis=1))
    if tied.size:
        avg[tied] = _tie_average(starts[tied])
    ranks = np.empty((b, m))
    np.put_along_axis(ranks, order, avg, axis=1)
    return ranks
