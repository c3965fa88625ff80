"""Trajectory error as the SLAM field measures it: ATE, RPE, loop closures, TUM files.

Poses are ``(n, 3)`` arrays ``(x, y, theta)`` (m, m, rad; REP 103). ATE follows ``evo_ape tum
ref est -a``: the estimate is aligned to the reference by the rigid motion (rotation and
translation, no scale) that minimises the squared position error (Umeyama 1991, in the plane),
then the RMSE of the position error is reported. RPE follows ``evo_rpe`` with a fixed step
``delta``: the error of each relative motion over ``delta`` steps (every overlapping pair, as
``evo_rpe ... --delta D --delta_unit f --all_pairs``), translation and rotation parts, RMSE.
``benchmarks/evo_crosscheck.py`` compares both with evo's on the same TUM files.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from multipred._io import atomic_write
from multipred._validation import check_positive_float, check_positive_int
from multipred.analysis._common import check_poses, check_same_length


def _wrap(a):
    return np.mod(np.asarray(a, np.float64) + np.pi, 2.0 * np.pi) - np.pi


def _pair(estimate, reference):
    est = check_poses(estimate, "estimate")
    ref = check_poses(reference, "reference")
    check_same_length(est, ref, "estimate", "reference")
    return est, ref


def align_rigid(estimate, reference) -> tuple[np.ndarray, np.ndarray]:
    """The rigid planar motion that best maps ``estimate``'s positions onto ``reference``'s.

    Returns
    -------
    R : ndarray, shape (2, 2)
        Rotation (determinant +1).
    t : ndarray, shape (2,)
        Translation: ``aligned = estimate[:, :2] @ R.T + t``.
    """
    est, ref = _pair(estimate, reference)
    a, b = est[:, :2], ref[:, :2]
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    C = (b - mb).T @ (a - ma) / a.shape[0]
    U, _s, Vt = np.linalg.svd(C)
    S = np.eye(2)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[1, 1] = -1.0
    R = U @ S @ Vt
    return R, mb - R @ ma


def aligned(estimate, reference) -> np.ndarray:
    """``estimate`` moved by :func:`align_rigid` (headings rotated with it)."""
    est, _ref = _pair(estimate, reference)
    R, t = align_rigid(estimate, reference)
    out = est.copy()
    out[:, :2] = est[:, :2] @ R.T + t
    out[:, 2] = _wrap(est[:, 2] + np.arctan2(R[1, 0], R[0, 0]))
    return out


def ate_errors(estimate, reference, *, align=True) -> np.ndarray:
    """Per-step position error (m) after the rigid alignment (``align=False``: as given)."""
    est, ref = _pair(estimate, reference)
    if align:
        est = aligned(est, ref)
    return np.hypot(est[:, 0] - ref[:, 0], est[:, 1] - ref[:, 1])


def ate_rmse(estimate, reference, *, align=True) -> float:
    """Absolute trajectory error: RMSE of :func:`ate_errors` (m)."""
    e = ate_errors(estimate, reference, align=align)
    return float(np.sqrt(np.mean(e * e)))


def _relative(p, q):
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    dx, dy = q[:, 0] - p[:, 0], q[:, 1] - p[:, 1]
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, _wrap(q[:, 2] - p[:, 2])])


def rpe(estimate, reference, *, delta=1) -> dict:
    """Relative pose error over ``delta`` steps.

    Returns
    -------
    dict
        ``translation_rmse`` (m) and ``rotation_rmse`` (rad) of the error motions
        ``(ref_i^-1 ref_j)^-1 (est_i^-1 est_j)``, ``j = i + delta``; ``delta``; ``n`` pairs.
    """
    est, ref = _pair(estimate, reference)
    delta = check_positive_int(delta, "delta")
    if est.shape[0] <= delta:
        raise ValueError(f"delta must be smaller than the trajectory length {est.shape[0]}, "
                         f"got {delta}")
    de = _relative(est[:-delta], est[delta:])
    dr = _relative(ref[:-delta], ref[delta:])
    err = _relative(dr, de)
    t = np.hypot(err[:, 0], err[:, 1])
    return {"translation_rmse": float(np.sqrt(np.mean(t * t))),
            "rotation_rmse": float(np.sqrt(np.mean(err[:, 2] ** 2))),
            "delta": delta, "n": int(t.shape[0])}


def revisits(reference, *, distance_tol=0.5, heading_tol=np.pi / 2, min_gap=50) -> np.ndarray:
    """``(n,)`` bool: the steps where the robot is back at a place it visited at least
    ``min_gap`` steps earlier (within ``distance_tol`` m and ``heading_tol`` rad)."""
    ref = check_poses(reference, "reference")
    distance_tol = check_positive_float(distance_tol, "distance_tol")
    heading_tol = check_positive_float(heading_tol, "heading_tol")
    min_gap = check_positive_int(min_gap, "min_gap")
    out = np.zeros(ref.shape[0], bool)
    for i in range(min_gap, ref.shape[0]):
        old = ref[:i - min_gap + 1]
        close = np.hypot(old[:, 0] - ref[i, 0], old[:, 1] - ref[i, 1]) < distance_tol
        close &= np.abs(_wrap(old[:, 2] - ref[i, 2])) < heading_tol
        out[i] = bool(close.any())
    return out


def loop_closure_scores(reference, is_closure, place_step, *, distance_tol=0.5,
                        heading_tol=np.pi / 2, min_gap=50) -> dict:
    """Precision and recall of a SLAM run's loop closures against the ground truth.

    Parameters
    ----------
    reference : array_like, shape (n, 3)
        Ground-truth poses.
    is_closure : array_like of bool, shape (n,)
        The steps that closed a loop.
    place_step : array_like of int, shape (n,)
        For each step, the step at which the place the SLAM puts the robot in (its current
        experience) was first made.
    distance_tol, heading_tol : float
        A place is the same place when the true poses are within these (m, rad).
    min_gap : int
        Steps that must separate a revisit from the first visit.

    Returns
    -------
    dict
        ``precision``: fraction of closures whose place was made at a true pose within the
        tolerances of the robot's true pose (NaN without closures); ``recall``: fraction of the
        true revisits (:func:`revisits`) at which the robot is in a place made at least
        ``min_gap`` steps earlier within the tolerances (NaN without revisits); ``n``
        closures, ``n_revisits``, and the tolerances.
    """
    ref = check_poses(reference, "reference")
    closure = np.asarray(is_closure, dtype=bool)
    place = np.asarray(place_step)
    if closure.shape != (ref.shape[0],) or place.shape != (ref.shape[0],) or \
            not np.issubdtype(place.dtype, np.integer):
        raise ValueError(f"is_closure and place_step must be (n,) arrays (bool, int) with "
                         f"n = {ref.shape[0]}, got shapes {closure.shape} and {place.shape}")
    if np.any(place < 0) or np.any(place > np.arange(ref.shape[0])):
        raise ValueError("place_step must name an earlier (or the same) step at every step")
    rev = revisits(ref, distance_tol=distance_tol, heading_tol=heading_tol, min_gap=min_gap)
    src = ref[place]
    correct = (np.hypot(src[:, 0] - ref[:, 0], src[:, 1] - ref[:, 1]) < distance_tol) & \
        (np.abs(_wrap(src[:, 2] - ref[:, 2])) < heading_tol)
    n = int(closure.sum())
    old = place <= np.arange(ref.shape[0]) - min_gap
    return {"precision": float(np.mean(correct[closure])) if n else float("nan"),
            "recall": float(np.mean((correct & old)[rev])) if rev.any() else float("nan"),
            "n": n, "n_revisits": int(rev.sum()), "distance_tol": float(distance_tol),
            "heading_tol": float(heading_tol), "min_gap": int(min_gap)}


# ---------------------------------------------------------------------- TUM files
def write_tum(path, times, poses) -> Path:
    """Write a planar trajectory as a TUM file: ``t x y z qx qy qz qw`` (z = 0, yaw quaternion).

    Parameters
    ----------
    path : str or Path
    times : array_like, shape (n,)
        Timestamps (s), strictly increasing.
    poses : array_like, shape (n, 3)
    """
    p = check_poses(poses, "poses")
    t = np.asarray(times, dtype=np.float64)
    if t.shape != (p.shape[0],) or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise ValueError(f"times must be {p.shape[0]} finite, strictly increasing timestamps, "
                         f"got shape {t.shape}")
    half = p[:, 2] / 2.0
    rows = np.column_stack([t, p[:, 0], p[:, 1], np.zeros_like(t), np.zeros_like(t),
                            np.zeros_like(t), np.sin(half), np.cos(half)])
    text = "".join(" ".join(repr(float(v)) for v in r) + "\n" for r in rows)

    def write(tmp):
        with open(tmp, "w", encoding="ascii") as fh:
            fh.write(text)

    return atomic_write(path, write)


def read_tum(path) -> tuple[np.ndarray, np.ndarray]:
    """Read a TUM trajectory file into ``(times (n,), poses (n, 3))`` (yaw from the quaternion).

    Lines starting with ``#`` and blank lines are skipped.
    """
    rows = []
    with open(path, encoding="ascii") as fh:
        for k, line in enumerate(fh, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.split()
            if len(parts) != 8:
                raise ValueError(f"{path}:{k}: a TUM line holds 8 numbers "
                                 f"(t x y z qx qy qz qw), got {len(parts)}")
            try:
                rows.append([float(v) for v in parts])
            except ValueError as exc:
                raise ValueError(f"{path}:{k}: not a number ({exc})") from exc
    a = np.array(rows, dtype=np.float64).reshape(-1, 8)
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{path}: holds NaN or infinite values")
    qx, qy, qz, qw = a[:, 4], a[:, 5], a[:, 6], a[:, 7]
    yaw = np.arctan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return a[:, 0], np.column_stack([a[:, 1], a[:, 2], yaw])
