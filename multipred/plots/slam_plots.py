"""SLAM figures: trajectories over the arena, the experience map, ATE along the run."""

from __future__ import annotations

import numpy as np

from multipred.plots._mpl import figure_and_axes


def _xy(a, name):
    a = np.asarray(a, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] < 2:
        raise ValueError(f"{name} must be an (n, 2+) array of positions, got shape {a.shape}")
    return a


def plot_trajectories(trajectories: dict, *, bounds=None, ax=None):
    """Named trajectories (name -> ``(n, 3)``) over the arena, in metres.

    Parameters
    ----------
    trajectories : dict
        E.g. ``{"ground truth": truth, "odometry": odo, "SLAM": slam}`` (aligned as wanted).
    bounds : (xmin, xmax, ymin, ymax), optional
        The arena's extent, drawn as a rectangle.
    ax : matplotlib Axes, optional
    """
    fig, ax = figure_and_axes(ax, figsize=(7.5, 4.8))
    styles = {"ground truth": {"color": "k", "lw": 1.2},
              "odometry": {"color": "tab:red", "lw": 0.8}}
    for name, tr in trajectories.items():
        tr = _xy(tr, f"trajectories[{name!r}]")
        ax.plot(tr[:, 0], tr[:, 1], label=name, **styles.get(name, {"lw": 0.9}))
    if bounds is not None:
        x0, x1, y0, y1 = bounds
        ax.plot([x0, x1, x1, x0, x0], [y0, y0, y1, y1, y0], color="0.5", lw=0.6)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    return fig


def plot_experience_map(poses, links, closures=None, *, ax=None):
    """Experience-map nodes and links; closure links in red.

    Parameters
    ----------
    poses : array_like, shape (n_nodes, 3)
    links : array_like, shape (n_links, 2+)
        From and to node of each link (:attr:`multipred.slam.ExperienceMap.links`).
    closures : array_like of bool, shape (n_links,), optional
        Which links closed a loop (default: links that do not join consecutive nodes).
    ax : matplotlib Axes, optional
    """
    fig, ax = figure_and_axes(ax, figsize=(7.5, 4.8))
    P = _xy(poses, "poses")
    L = np.asarray(links, dtype=np.float64)
    L = L.reshape(-1, L.shape[-1] if L.size else 2)
    f, t = L[:, 0].astype(int), L[:, 1].astype(int)
    closed = (t != f + 1) if closures is None else np.asarray(closures, dtype=bool)
    for sel, colour, lw, label in ((~closed, "0.6", 0.6, "odometry link"),
                                   (closed, "tab:red", 0.9, "loop closure")):
        if sel.any():
            xs = np.stack([P[f[sel], 0], P[t[sel], 0], np.full(sel.sum(), np.nan)], 1).ravel()
            ys = np.stack([P[f[sel], 1], P[t[sel], 1], np.full(sel.sum(), np.nan)], 1).ravel()
            ax.plot(xs, ys, color=colour, lw=lw, label=label)
    ax.plot(P[:, 0], P[:, 1], ".", color="tab:blue", ms=3, label="experience")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="best", fontsize=8)
    return fig


def plot_ate_along(errors: dict, *, times=None, ax=None):
    """Position error after alignment (m) along the run, one line per name -> ``(n,)``."""
    fig, ax = figure_and_axes(ax, figsize=(7.5, 3.2))
    for name, e in errors.items():
        e = np.asarray(e, dtype=np.float64).reshape(-1)
        x = np.arange(e.size) if times is None else np.asarray(times, np.float64)
        ax.plot(x, e, label=name, lw=0.9)
    ax.set_xlabel("step" if times is None else "time (s)")
    ax.set_ylabel("position error (m)")
    ax.legend(loc="best", fontsize=8)
    return fig
