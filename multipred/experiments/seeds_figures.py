"""Figures of a reproduction over seeds: each number as one point per seed with its 95 %
interval over seeds (needs matplotlib)."""

from __future__ import annotations

import numpy as np

from multipred.experiments.models import LABELS
from multipred.experiments.seeds import seed_conditions
from multipred.plots._mpl import new_figure

SEED_MARKERS = "osD^vP*Xh<>"


def _points(ax, y: float, a: dict, colour="k"):
    """One row: the seeds' values as markers, the mean as a bar and its interval as a line."""
    vals = [v for v in a["values"] if v is not None]
    for i, v in enumerate(a["values"]):
        if v is not None:
            ax.plot(v, y, SEED_MARKERS[i % len(SEED_MARKERS)], color=colour, ms=5,
                    alpha=0.8, mfc="none")
    if a["ci95"] is not None:
        ax.plot(a["ci95"], [y, y], "-", color=colour, lw=2, alpha=0.6)
    if vals:
        ax.plot([a["mean"]] * 2, [y - 0.25, y + 0.25], "-", color=colour, lw=2)


def _seed_legend(fig, seeds) -> None:
    """Which marker is which seed, above the panels."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], ls="none", marker=SEED_MARKERS[i % len(SEED_MARKERS)], color="k",
                      mfc="none", ms=5, label=f"seed {s}") for i, s in enumerate(seeds)]
    fig.legend(handles=handles, loc="outside upper center", ncol=len(handles), fontsize=8,
               frameon=False)


def claims_figure(m: dict):
    """One panel per tested claim: its margins per seed (positive: the claim holds)."""
    claims = {k: c for k, c in m["across_seeds"]["claims"].items()
              if any(a["n"] for a in c["margins"].values())}
    if not claims:
        return None
    cols = 2
    rows = -(-len(claims) // cols)
    fig = new_figure((12, 2.1 * rows + 0.6))
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, (key, c) in zip(axes, claims.items()):
        parts = list(c["margins"])
        for y, p in enumerate(parts):
            _points(ax, y, c["margins"][p])
        ax.axvline(0, color="g", ls="--", lw=1)
        ax.set_yticks(range(len(parts)), parts, fontsize=8)
        ax.set_ylim(-0.6, len(parts) - 0.4)
        ax.invert_yaxis()
        ax.tick_params(axis="x", labelsize=8)
        ax.set_title(f"{key}: {c['verdict']} ({c['held_in']} of {c['of']})", fontsize=9)
    for ax in axes[len(claims):]:
        ax.set_visible(False)
    _seed_legend(fig, m["seeds"])
    seeds = ", ".join(str(s) for s in m["seeds"])
    return fig, (f"Each claim's margins over seeds {seeds} (markers: one per seed, as in the "
                 "legend; bar: mean; thick line: 95 % interval of the mean; right of the dashed "
                 "line the claim holds)")


def rsa_figure(m: dict):
    """Mean rho per model and condition over seeds, for the per-set and the one-RDM readings."""
    acr = m["across_seeds"]["models"]
    conds = seed_conditions(acr)
    models = [k for k in acr if f"rsa/{conds[0]}/pooled/mean_rho" in acr[k]] if conds else []
    if not models:
        return None
    fig = new_figure((12, 0.45 * len(models) * len(conds) + 1.5))
    axes = fig.subplots(1, 2, sharey=True)
    labels = [f"{LABELS.get(k, k)}, {c}" for c in conds for k in models]
    for ax, (reading, title) in zip(axes, (("pooled", "per-set RDMs (pooled)"),
                                           ("all_sets", "one RDM over all test sets"))):
        y = 0
        for c in conds:
            for k in models:
                a = acr[k].get(f"rsa/{c}/{reading}/mean_rho")
                if a is not None:
                    _points(ax, y, a)
                y += 1
        ax.axvline(0, color="0.5", lw=0.8)
        ax.set_title(f"mean rho, {title}", fontsize=10)
        ax.tick_params(axis="x", labelsize=8)
    axes[0].set_yticks(range(len(labels)), labels, fontsize=8)
    axes[0].invert_yaxis()
    _seed_legend(fig, m["seeds"])
    return fig, ("Mean rho of every model and condition over seeds, per-set RDMs and one RDM "
                 "over all test samples (markers: one per seed, as in the legend; bar: mean; line: "
                 "95 % interval)")
