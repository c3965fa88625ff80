"""The SLAM comparison: views of a run from each front end, RatSLAM over them, the field's metrics.

A *view source* turns a recording into what RatSLAM compares: representations with a metric
(MultiPredNet or JMVAE latents, 1 - Pearson; the oracle's true positions, Euclidean) or a
within-run distance matrix (template matching: RatSLAM's pixel templates, ViTa-SLAM's combined
visual + tactile template). Each source's view threshold is set by one rule from the training
set, never from the run: the distance below which only :data:`FALSE_MATCH_RATE` of the
training pairs more than :data:`FAR` metres apart fall. The oracle's views are the true poses
(:func:`oracle_views`).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from multipred._io import atomic_write
from multipred._record import write_json
from multipred.analysis.trajectory import (
    aligned,
    ate_errors,
    ate_rmse,
    loop_closure_scores,
    rpe,
    write_tum,
)

#: view sources of ``multipred slam --views`` ("model": the --model's representations)
VIEWS = ("model", "pixels", "vita", "oracle", "odometry")
#: the comparison's rows: (row name, view source, model, condition)
ROWS = (("odometry", "odometry", None, None),
        ("multipred-both", "model", "multipred", "both"),
        ("multipred-visual", "model", "multipred", "visual"),
        ("multipred-tactile", "model", "multipred", "tactile"),
        ("jmvae-zero", "model", "jmvae-zero", "both"),
        ("jmvae-kl", "model", "jmvae-kl", "both"),
        ("pixels", "pixels", None, "visual"),
        ("vita", "vita", None, "both"),
        ("oracle", "oracle", None, None))
#: training pairs farther apart than this (m) count as different places for the threshold rule
FAR = 1.0
#: fraction of those pairs a view threshold lets match
FALSE_MATCH_RATE = 0.01
#: the oracle's views are the true poses as (x, y, w cos theta, w sin theta); a stored view
#: within ORACLE_RADIUS (Euclidean, m) is re-activated
ORACLE_RADIUS = 0.25
#: w (m per rad): 0.25 m of view distance is 0.125 rad (7 degrees) of heading, about the
#: heading resolution of RatSLAM's image templates (5 px shifts of an 80 px, ~80 degree wide
#: frame); see docs/slam.md for what other weights measure
ORACLE_HEADING_WEIGHT = 2.0
#: loop-closure tolerances: distance (m), heading (rad), steps between first visit and revisit
TOLERANCES = {"distance_tol": 0.5, "heading_tol": float(np.pi / 2), "min_gap": 50}
#: RPE step (whisks)
RPE_DELTA = 10
CONDITIONS = {"both": ("visual", "tactile"), "visual": ("visual",), "tactile": ("tactile",)}


def calibrate_threshold(D, poses, *, far=FAR, rate=FALSE_MATCH_RATE) -> float:
    """The distance below which ``rate`` of the pairs more than ``far`` m apart fall.

    Parameters
    ----------
    D : ndarray, shape (n, n)
        Within-set view distances of a training set.
    poses : ndarray, shape (n, 3)
        Its true poses.
    """
    D = np.asarray(D, dtype=np.float64)
    P = np.asarray(poses, dtype=np.float64)
    i, j = np.triu_indices(P.shape[0], 1)
    apart = np.hypot(P[i, 0] - P[j, 0], P[i, 1] - P[j, 1]) > far
    if not apart.any():
        raise ValueError(f"no training pairs lie more than {far} m apart; cannot set a "
                         "view threshold")
    return float(np.quantile(D[i[apart], j[apart]], rate))


def _subsample(n, k):
    return np.unique(np.linspace(0, n - 1, min(n, k)).round().astype(int))


def correlation_matrix(A, B=None):
    """1 - Pearson between the rows of ``A`` and ``B`` (default ``A``), float64."""
    def z(X):
        X = np.asarray(X, np.float64)
        X = X - X.mean(axis=1, keepdims=True)
        return X / np.maximum(np.linalg.norm(X, axis=1, keepdims=True), 1e-300)
    a = z(A)
    return 1.0 - a @ (a if B is None else z(B)).T


def model_views(entry, pre, train, run, condition, *, calibration_samples=400):
    """Representations of ``run`` under ``condition`` and the threshold from ``train``."""
    mods = CONDITIONS[condition]
    x_run = pre.transform(run)
    x_train = pre.transform(train)
    idx = _subsample(len(train), calibration_samples)
    Z = entry.represent({m: x_run[m] for m in mods})
    Zt = entry.represent({m: x_train[m][idx] for m in mods})
    thr = calibrate_threshold(correlation_matrix(Zt), train.poses[idx])
    return {"views": np.asarray(Z, np.float64), "metric": "correlation", "threshold": thr}


#: MultiPredNet's online inference in the trial: the amortised first guess (fitted on this many
#: evenly spaced training samples), warm start, this many updates (docs/online.md: per-sample
#: RSA correlated 0.998 with the 500-iteration reference at 17 ms a sample)
ONLINE = {"amortise_samples": 240, "warm_start": True, "amortised": True, "max_iter": 5}


def online_views(net, pre, train, run, condition, *, calibration_samples=400, online=None):
    """MultiPredNet's representations of ``run`` under ``condition`` as the robot computes them.

    A :class:`~multipred.online.OnlineLocaliser` (settings :data:`ONLINE`) streams the run one
    sample at a time; the threshold comes from ``calibration_samples`` evenly spaced training
    samples streamed the same way. A model without an amortised guess for the condition gets
    one fitted first (on a copy: the trained model is not changed).
    """
    import copy

    from multipred.online import OnlineLocaliser, replay

    cfg = dict(ONLINE if online is None else online)
    mods = list(CONDITIONS[condition])
    x_run, x_train = pre.transform(run), pre.transform(train)
    from multipred.pcn.amortiser import subset_key

    am = net.amortiser_
    if cfg["amortised"] and (am is None or subset_key(
            [m for m in am.modalities if m in mods]) not in am.subsets):
        net = copy.deepcopy(net)
        fit = _subsample(len(train), cfg["amortise_samples"])
        net.fit_amortiser({m: x_train[m][fit] for m in net.modalities}, subsets=[mods])

    def stream(x, idx=None):
        loc = OnlineLocaliser(net, warm_start=cfg["warm_start"], amortised=cfg["amortised"],
                              max_iter=cfg["max_iter"])
        sel = {m: (x[m] if idx is None else x[m][idx]) for m in mods}
        return np.stack([r.z for r in replay(loc, sel)]).astype(np.float64)

    idx = _subsample(len(train), calibration_samples)
    Z, Zt = stream(x_run), stream(x_train, idx)
    thr = calibrate_threshold(correlation_matrix(Zt), train.poses[idx])
    return {"views": Z, "metric": "correlation", "threshold": thr}


def template_views(kind, pre, train, run, *, calibration_samples=400):
    """RatSLAM's pixel templates (``"pixels"``) or ViTa-SLAM's combined template (``"vita"``)."""
    from multipred.experiments.models import make_entry
    from multipred.experiments.profiles import get_profile

    entry = make_entry("templates", get_profile("quick"), 0, tuple(run.visual.shape[1:]))
    mods = ("visual",) if kind == "pixels" else ("visual", "tactile")
    x_run, x_train = pre.transform(run), pre.transform(train)
    idx = _subsample(len(train), calibration_samples)
    q = {m: x_run[m] for m in mods}
    D = np.asarray(entry.distances(q, q), np.float64)
    qt = {m: x_train[m][idx] for m in mods}
    thr = calibrate_threshold(entry.distances(qt, qt), train.poses[idx])
    return {"views": D, "metric": "precomputed", "threshold": thr}


def oracle_views(run, *, radius=ORACLE_RADIUS, heading_weight=ORACLE_HEADING_WEIGHT):
    """The true poses as views (the upper bound of any front end): a view re-activates a
    stored one within ``radius`` in ``(x, y, w cos theta, w sin theta)``, and tells its true
    heading relative to every earlier view (``"relative_heading"``, ``(n, n)``)."""
    P = np.asarray(run.base_poses, np.float64)
    Z = np.column_stack([P[:, 0], P[:, 1], heading_weight * np.cos(P[:, 2]),
                         heading_weight * np.sin(P[:, 2])])
    from multipred.slam.se2 import wrap

    return {"views": Z, "metric": "euclidean", "threshold": float(radius),
            "relative_heading": wrap(P[:, 2, None] - P[None, :, 2])}


def run_slam(views, odometry, *, metric="correlation", threshold=0.1, settings=None,
             relative_heading=None, progress=False) -> dict:
    """Stream ``views`` and ``odometry`` through a :class:`~multipred.slam.RatSLAM`.

    ``views`` is ``(n, d)``, or ``(n, n)`` distances with ``metric="precomputed"``, or None for
    odometry alone (``view_threshold=0``: every step its own view). ``relative_heading``, when
    the front end measures it, is ``(n, n)``: row ``i`` goes to step ``i`` (see
    :meth:`~multipred.slam.RatSLAM.step`). Returns the trajectory, closures, the step that made
    each step's experience, per-step latency (ms) and the map.
    """
    from multipred.slam import RatSLAM

    odometry = np.asarray(odometry, np.float64)
    n = odometry.shape[0]
    kw = dict(settings or {})
    if views is None:
        slam = RatSLAM(view_threshold=0.0, view_metric="euclidean", **kw)
        views_iter = (np.array([float(i)]) for i in range(n))
    else:
        slam = RatSLAM(view_threshold=threshold, view_metric=metric, **kw)
        views_iter = (views[i, :i] if metric == "precomputed" else views[i] for i in range(n))
    from multipred._progress import progress as bar

    lat = np.empty(n)
    for i, z in bar(enumerate(views_iter), total=n, enable=progress, desc="slam", unit="step"):
        t0 = time.perf_counter()
        slam.step(z, odometry[i],
                  None if relative_heading is None else relative_heading[i, :i])
        lat[i] = 1e3 * (time.perf_counter() - t0)
    return map_result(slam, lat)


def map_result(slam, latency_ms) -> dict:
    """The arrays :func:`slam_metrics` and :func:`write_outputs` read, from a finished run."""
    m = slam.map
    return {"trajectory": slam.trajectory(), "closures": slam.loop_closures,
            "place_step": m.steps[slam.experiences], "latency_ms": np.asarray(latency_ms),
            "map_poses": m.poses, "map_links": m.links, "map_closures": m.link_closures,
            "n_experiences": m.n_nodes, "n_view_cells": slam.views.n_cells,
            "settings": slam.settings()}


def slam_metrics(run, truth, odometry, *, rpe_delta=RPE_DELTA, tolerances=None) -> dict:
    """``ate_rmse`` and ``rpe`` for ``slam`` and ``odometry``, ``loop_closures``, ``latency_ms``."""
    tol = dict(TOLERANCES if tolerances is None else tolerances)
    traj = run["trajectory"]
    lat = run["latency_ms"]
    lc = loop_closure_scores(truth, run["closures"], run["place_step"], **tol)
    return {"slam": {"ate_rmse": ate_rmse(traj, truth), "rpe": rpe(traj, truth, delta=rpe_delta)},
            "odometry": {"ate_rmse": ate_rmse(odometry, truth),
                         "rpe": rpe(odometry, truth, delta=rpe_delta)},
            "loop_closures": lc,
            "latency_ms": {"median": float(np.median(lat)), "p95": float(np.percentile(lat, 95)),
                           "of": "RatSLAM.step"},
            "n_steps": int(traj.shape[0]), "n_experiences": int(run["n_experiences"]),
            "n_view_cells": int(run["n_view_cells"])}


def _save(fig, path) -> None:
    """Write a figure atomically (temporary file + rename) and close it."""
    import matplotlib.pyplot as plt

    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=120, format="png"))
    plt.close(fig)


def write_outputs(out, times, truth, odometry, run, metrics, *, figures=True, bounds=None,
                  extra=None) -> list:
    """``truth.tum``, ``odometry.tum``, ``slam.tum``, ``metrics.json`` and (optionally) the
    figures ``trajectories.png``, ``experience_map.png``, ``ate.png`` in ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    written = [write_tum(out / "truth.tum", times, truth),
               write_tum(out / "odometry.tum", times, odometry),
               write_tum(out / "slam.tum", times, run["trajectory"])]
    doc = dict(metrics)
    doc.update(extra or {})
    written.append(write_json(out / "metrics.json", doc))
    if figures:
        from multipred.plots.slam_plots import (
            plot_ate_along,
            plot_experience_map,
            plot_trajectories,
        )

        traj = run["trajectory"]
        fig = plot_trajectories({"ground truth": truth, "odometry": aligned(odometry, truth),
                                 "SLAM": aligned(traj, truth)}, bounds=bounds)
        _save(fig, out / "trajectories.png")
        fig = plot_experience_map(run["map_poses"], run["map_links"], run["map_closures"])
        _save(fig, out / "experience_map.png")
        fig = plot_ate_along({"odometry": ate_errors(odometry, truth),
                              "SLAM": ate_errors(traj, truth)}, times=times)
        _save(fig, out / "ate.png")
        written += [out / "trajectories.png", out / "experience_map.png", out / "ate.png"]
    return written
