"""Dissimilarity matrices: representation RDMs (1 - Pearson and friends) and pose RDMs.

Memory: an ``(n, m)`` result is the only ``O(n m)`` allocation (float32 by default, so
n = 10 000 takes 400 MB); it is filled block by block with float64 temporaries of bounded size.
"""

from __future__ import annotations

import numpy as np

from multipred._validation import check_array, check_positive_float
from multipred.analysis._common import check_dtype, check_poses, row_blocks

METRICS = ("correlation", "cosine", "euclidean")


def _prepare(Z: np.ndarray, metric: str, name: str) -> np.ndarray:
    """Rows turned into the form whose dot products give the metric (float64)."""
    X = np.asarray(Z, dtype=np.float64)
    if metric == "euclidean":
        return X
    if metric == "correlation":
        X = X - X.mean(axis=1, keepdims=True)
    norms = np.sqrt(np.einsum("ij,ij->i", X, X))
    bad = np.flatnonzero(norms <= 1e-12 * max(1.0, float(np.abs(Z).max())))
    if bad.size:
        what = "constant" if metric == "correlation" else "all-zero"
        raise ValueError(f"{name} has {bad.size} {what} row(s) (first at index {int(bad[0])}); "
                         f"the {metric} distance is undefined for them")
    return X / norms[:, None]


def representation_distance(Z_a, Z_b=None, *, metric: str = "correlation",
                            dtype=np.float32) -> np.ndarray:
    """Cross distances between two sets of representations.

    Parameters
    ----------
    Z_a : array_like, shape (n_a, d)
        First set (e.g. the query samples), one representation per row.
    Z_b : array_like, shape (n_b, d), optional
        Second set (e.g. the reference samples). ``None`` means ``Z_a`` itself.
    metric : {"correlation", "cosine", "euclidean"}
        ``"correlation"`` is the paper's ``1 - Pearson(z_i, z_j)`` (values in [0, 2]);
        ``"cosine"`` is ``1 - cos``; ``"euclidean"`` is the L2 norm of the difference.
    dtype : float32 or float64
        Output precision (the computation runs in float64).

    Returns
    -------
    ndarray, shape (n_a, n_b)
        ``D[i, j]`` = distance between ``Z_a[i]`` and ``Z_b[j]``.

    Notes
    -----
    Memory is ``O(n_a n_b)`` in ``dtype`` (float32: 400 MB for 10 000 x 10 000) plus bounded
    float64 blocks. Rows that are constant (correlation) or zero (cosine) are refused.
    """
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
    dtype = check_dtype(dtype)
    A = check_array(Z_a, "Z_a", ndim=2)
    B = A if Z_b is None else check_array(Z_b, "Z_b", ndim=2)
    if B.shape[1] != A.shape[1]:
        raise ValueError(f"Z_a and Z_b must have the same number of features, "
                         f"got {A.shape[1]} and {B.shape[1]}")
    PA = _prepare(A, metric, "Z_a" if Z_b is not None else "Z")
    PB = PA if Z_b is None else _prepare(B, metric, "Z_b")
    out = np.empty((A.shape[0], B.shape[0]), dtype=dtype)
    if metric == "euclidean":
        sq_b = np.einsum("ij,ij->i", PB, PB)
    for rows in row_blocks(A.shape[0], B.shape[0]):
        G = PA[rows] @ PB.T
        if metric == "euclidean":
            sq_a = np.einsum("ij,ij->i", PA[rows], PA[rows])
            np.maximum(sq_a[:, None] + sq_b[None, :] - 2.0 * G, 0.0, out=G)
            np.sqrt(G, out=G)
        else:
            np.clip(G, -1.0, 1.0, out=G)
            np.subtract(1.0, G, out=G)
        out[rows] = G
    return out


def representation_rdm(Z, *, metric: str = "correlation", dtype=np.float32) -> np.ndarray:
    """Representational dissimilarity matrix of one set of representations.

    Parameters
    ----------
    Z : array_like, shape (n, d)
        One representation per row (e.g. a model's 100-d latent causes).
    metric : {"correlation", "cosine", "euclidean"}
        Default: the paper's ``d(i, j) = 1 - Pearson(z_i, z_j)`` (its Eq. 8).
    dtype : float32 or float64
        Output precision.

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric, with an exact zero diagonal.

    Notes
    -----
    Memory ``O(n^2)`` in ``dtype``: float32 n = 10 000 takes 400 MB. A constant row (for the
    correlation metric) is refused with a ValueError naming its index.
    """
    Z = check_array(Z, "Z", ndim=2, min_rows=2)
    D = representation_distance(Z, None, metric=metric, dtype=dtype)
    # the Gram trick leaves rounding noise: make the result exactly symmetric, zero diagonal
    for rows in row_blocks(D.shape[0], D.shape[0]):
        s, e = rows.start, rows.stop
        D[s:e, :s] = D[:s, s:e].T          # lower part <- the upper part of earlier rows
        sq = D[s:e, s:e]
        D[s:e, s:e] = np.where(np.triu(np.ones(sq.shape, dtype=bool)), sq, sq.T)
    np.fill_diagonal(D, 0.0)
    return D


def wrap_angle(a, *, degrees: bool = False) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)`` (or ``[-180, 180)`` with ``degrees=True``)."""
    half = 180.0 if degrees else np.pi
    a = np.asarray(a, dtype=np.float64)
    return (a + half) % (2.0 * half) - half


def _abs_wrapped_difference(a: np.ndarray, b: np.ndarray, full: float) -> np.ndarray:
    """``|wrap(a_i - b_j)|`` for all pairs, i.e. ``min(r, full - r)`` with ``r = |a_i - b_j| mod full``."""
    r = np.abs(np.subtract.outer(a, b))
    if r.size and r.max() >= full:
        np.fmod(r, full, out=r)
    np.minimum(r, full - r, out=r)
    return r


def pose_distance(poses_a, poses_b=None, *, rot_scale: float = 0.3, trans_scale: float = 1.0,
                  degrees: bool = False, dtype=np.float32) -> np.ndarray:
    """Cross distances between two sets of planar poses (the paper's Eq. 9), unnormalised.

    ``d(i, j) = rot_scale * |wrap(theta_i - theta_j)| + trans_scale * ||xy_i - xy_j||``,
    with the angle difference wrapped to ``[-pi, pi)`` so that 359 deg vs 1 deg is 2 deg.

    Parameters
    ----------
    poses_a : array_like, shape (n_a, 3)
        Poses ``(x, y, theta)``; theta in radians (degrees with ``degrees=True``).
    poses_b : array_like, shape (n_b, 3), optional
        Second set; ``None`` means ``poses_a``.
    rot_scale : float
        The weight ``a`` of Eq. 9 (paper: 0.3), >= 0.
    trans_scale : float
        The weight ``b`` of Eq. 9 (paper: 1.0), >= 0.
    degrees : bool
        Theta is given in degrees (the rotation term is then in degrees, too).
    dtype : float32 or float64
        Output precision.

    Returns
    -------
    ndarray, shape (n_a, n_b)

    Notes
    -----
    Memory ``O(n_a n_b)`` in ``dtype`` plus bounded float64 blocks.
    """
    rot_scale = check_positive_float(rot_scale, "rot_scale", allow_zero=True)
    trans_scale = check_positive_float(trans_scale, "trans_scale", allow_zero=True)
    dtype = check_dtype(dtype)
    A = check_poses(poses_a, "poses_a" if poses_b is not None else "poses")
    B = A if poses_b is None else check_poses(poses_b, "poses_b")
    full = 360.0 if degrees else 2.0 * np.pi
    out = np.empty((A.shape[0], B.shape[0]), dtype=dtype)
    for rows in row_blocks(A.shape[0], B.shape[0]):
        a = A[rows]
        dxy = np.subtract.outer(a[:, 0], B[:, 0])
        dy = np.subtract.outer(a[:, 1], B[:, 1])
        dxy *= dxy
        dy *= dy
        dxy += dy
        np.sqrt(dxy, out=dxy)
        dxy *= trans_scale
        dth = _abs_wrapped_difference(a[:, 2], B[:, 2], full)
        dth *= rot_scale
        dxy += dth
        out[rows] = dxy
    return out


def paired_pose_distance(poses_a, poses_b, *, rot_scale: float = 0.3, trans_scale: float = 1.0,
                         degrees: bool = False) -> np.ndarray:
    """Distance between ``poses_a[i]`` and ``poses_b[i]`` for every i (same metric, float64).

    Parameters
    ----------
    poses_a, poses_b : array_like, shape (n, 3)
    rot_scale : float
        Weight of the rotation term (paper: 0.3).
    trans_scale : float
        Weight of the translation term (paper: 1.0).
    degrees : bool

    Returns
    -------
    ndarray, shape (n,)
    """
    rot_scale = check_positive_float(rot_scale, "rot_scale", allow_zero=True)
    trans_scale = check_positive_float(trans_scale, "trans_scale", allow_zero=True)
    A = check_poses(poses_a, "poses_a")
    B = check_poses(poses_b, "poses_b")
    if A.shape != B.shape:
        raise ValueError(f"poses_a and poses_b must have the same shape, got {A.shape} and "
                         f"{B.shape}")
    dth = np.abs(wrap_angle(A[:, 2] - B[:, 2], degrees=degrees))
    return rot_scale * dth + trans_scale * np.hypot(A[:, 0] - B[:, 0], A[:, 1] - B[:, 1])


def pose_rdm(poses, *, rot_scale: float = 0.3, trans_scale: float = 1.0, normalise: bool = True,
             degrees: bool = False, dtype=np.float32) -> np.ndarray:
    """Pose dissimilarity matrix: :func:`pose_distance` within one set, divided by its maximum.

    Parameters
    ----------
    poses : array_like, shape (n, 3)
        Poses ``(x, y, theta)``.
    rot_scale : float
        Weight of the rotation term (paper: 0.3).
    trans_scale : float
        Weight of the translation term (paper: 1.0).
    normalise : bool
        Divide by the global maximum as the authors did (the ranks, hence RSA, do not change).
    degrees : bool
        Theta is given in degrees.
    dtype : float32 or float64
        Output precision.

    Returns
    -------
    ndarray, shape (n, n)
        Symmetric with a zero diagonal; values in [0, 1] when normalised.

    Notes
    -----
    Memory ``O(n^2)`` in ``dtype`` (float32 n = 10 000: 400 MB).
    """
    poses = check_poses(poses, "poses", min_rows=2)
    D = pose_distance(poses, None, rot_scale=rot_scale, trans_scale=trans_scale,
                      degrees=degrees, dtype=dtype)
    np.fill_diagonal(D, 0.0)
    if normalise:
        top = float(D.max())
        if top <= 0.0:
            raise ValueError("poses are all identical (under rot_scale/trans_scale): the pose "
                             "RDM is all zeros and cannot be normalised")
        D /= D.dtype.type(top)
    return D
