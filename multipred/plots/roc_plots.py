"""Place-recognition ROC plots (the paper's figure 13) and the precision-recall curve."""

from __future__ import annotations

import numpy as np

from multipred.plots._mpl import figure_and_axes, new_figure


def _check_roc(roc):
    for attr in ("tpr", "fpr", "gmean", "thresholds", "confusion"):
        if not hasattr(roc, attr):
            raise ValueError("roc must be an ROCResult (from place_recognition_roc)")
    return roc


def plot_match_heatmaps(pose_distances, representation_distances, candidates=None, *,
                        cmap: str = "jet", axes=None):
    """Inter-set pose and representation distance heat maps with the chosen matches (fig 13 top).

    As in the paper, columns are the query samples and rows the reference samples; white dots
    mark each query's candidate (its nearest reference in representation space), drawn on both.

    Parameters
    ----------
    pose_distances, representation_distances : array_like, shape (n_query, n_ref)
    candidates : array_like of int, shape (n_query,), optional
        Default: the row-wise argmin of ``representation_distances``.
    cmap : str
    axes : pair of matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    PD = np.asarray(pose_distances, dtype=float)
    RD = np.asarray(representation_distances, dtype=float)
    if PD.ndim != 2 or PD.shape != RD.shape:
        raise ValueError(f"pose_distances and representation_distances must be 2-D of the same "
                         f"shape, got {PD.shape} and {RD.shape}")
    cand = np.argmin(RD, axis=1) if candidates is None else np.asarray(candidates, dtype=int)
    if cand.shape != (RD.shape[0],):
        raise ValueError(f"candidates must have one entry per query ({RD.shape[0]}), got "
                         f"shape {cand.shape}")
    if axes is None:
        fig = new_figure((10.0, 4.5))
        axes = fig.subplots(1, 2)
    else:
        fig = axes[0].figure
    q = np.arange(RD.shape[0])
    for ax, M, title in zip(axes, (PD, RD), ("pose distance", "representation distance"),
                            strict=True):
        im = ax.imshow(M.T, cmap=cmap, aspect="auto", interpolation="nearest", origin="upper")
        ax.plot(q, cand, "w.", markersize=3)
        ax.set_xlabel("query sample")
        ax.set_ylabel("reference sample")
        ax.set_title(title)
        fig.colorbar(im, ax=ax, shrink=0.8)
    return fig


def plot_roc_curve(roc, *, ax=None, colour: str = "b"):
    """The ROC curve (TPR against FPR over the threshold sweep) with its AUC and best point."""
    _check_roc(roc)
    fig, ax = figure_and_axes(ax, (4.5, 4.2))
    ax.plot(np.r_[0.0, roc.fpr, 1.0], np.r_[0.0, roc.tpr, 1.0], color=colour,
            label=f"AUC = {roc.auc:.3f}")
    ax.plot([0, 1], [0, 1], color="0.6", linestyle=":")
    k = roc.best_index
    ax.plot(roc.fpr[k], roc.tpr[k], "ko", label=f"best threshold {roc.best_threshold:.3g}")
    ax.set_xlabel("false positive rate")
    ax.set_ylabel("true positive rate")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=8, loc="lower right")
    return fig


def plot_gmean(roc, *, ax=None, colour: str = "b"):
    """Geometric mean sqrt(TPR (1 - FPR)) against the threshold, the peak dashed."""
    _check_roc(roc)
    fig, ax = figure_and_axes(ax, (4.5, 4.2))
    ax.plot(roc.thresholds, roc.gmean, color=colour)
    ax.axvline(roc.best_threshold, color="k", linestyle="--",
               label=f"peak at {roc.best_threshold:.3g}")
    ax.set_xlabel("representation threshold")
    ax.set_ylabel("geometric mean")
    ax.legend(fontsize=8, loc="best")
    return fig


def plot_confusion(roc, *, ax=None, cmap: str = "Blues"):
    """The confusion matrix at the best threshold, with precision, recall and F1."""
    _check_roc(roc)
    fig, ax = figure_and_axes(ax, (4.2, 3.8))
    C = np.asarray(roc.confusion)
    ax.imshow(C, cmap=cmap)
    names = (("TP", "FN"), ("FP", "TN"))
    for i in range(2):
        for j in range(2):
            ax.text(j, i, f"{names[i][j]}\n{C[i, j]}", ha="center", va="center",
                    color="k" if C[i, j] < C.max() * 0.6 else "w")
    ax.set_xticks([0, 1], ["Positive", "Negative"])
    ax.set_yticks([0, 1], ["True", "False"])
    ax.set_xlabel("predicted (distance below threshold)")
    ax.set_ylabel("actual (pose within threshold)")
    ax.set_title(f"precision {roc.precision:.1%}  recall {roc.recall:.1%}  F1 {roc.f1:.1%}",
                 fontsize=9)
    return fig


def plot_pr_curve(roc, *, ax=None, colour: str = "b"):
    """Precision against VPR-Bench recall over the threshold sweep, with PR-AUC."""
    _check_roc(roc)
    fig, ax = figure_and_axes(ax, (4.5, 4.2))
    p = roc.precision_curve
    ok = ~np.isnan(p)
    ax.plot(roc.vpr_recall_curve[ok], p[ok], color=colour,
            label=f"PR-AUC = {roc.pr_auc:.3f}\nR@100%P = {roc.recall_at_100_precision:.3f}")
    ax.set_xlabel("recall (queries with a true match)")
    ax.set_ylabel("precision")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=8, loc="lower left")
    return fig


def plot_roc_summary(roc, pose_distances=None, representation_distances=None):
    """Figure 13 in one figure: the two heat maps (if given), ROC, geometric mean, confusion.

    Parameters
    ----------
    roc : ROCResult
    pose_distances, representation_distances : array_like, shape (n_query, n_ref), optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    _check_roc(roc)
    maps = pose_distances is not None and representation_distances is not None
    fig = new_figure((13.0, 8.0 if maps else 4.2))
    if maps:
        grid = fig.add_gridspec(2, 6)
        top = [fig.add_subplot(grid[0, 0:3]), fig.add_subplot(grid[0, 3:6])]
        plot_match_heatmaps(pose_distances, representation_distances, roc.candidate, axes=top)
        row = 1
    else:
        grid = fig.add_gridspec(1, 6)
        row = 0
    plot_roc_curve(roc, ax=fig.add_subplot(grid[row, 0:2]))
    plot_gmean(roc, ax=fig.add_subplot(grid[row, 2:4]))
    plot_confusion(roc, ax=fig.add_subplot(grid[row, 4:6]))
    return fig
