"""View-cell memory plots (the paper's figure 12)."""

from __future__ import annotations

import numpy as np

from multipred.plots._mpl import (
    SET_COLOURS,
    check_set_starts,
    colour_list,
    figure_and_axes,
)


def _result_arrays(result):
    try:
        cell = np.asarray(result.cell)
        reloc = np.asarray(result.is_relocalisation, dtype=bool)
        cell_samples = np.asarray(result.cell_samples)
    except AttributeError:
        raise ValueError("result must be a ViewCellResult (from ViewCellMemory.run/result)") \
            from None
    return cell, reloc, cell_samples


def plot_viewcell_index(result, *, set_starts=None, colors=None, ax=None):
    """View-cell index against sample number (figure 12, lower panel).

    Black dots: the cell each sample is associated with (a drop in index is a re-localisation
    to an older cell). Coloured horizontal panes: the cell-index range created during each set;
    coloured vertical lines: where each set starts.

    Parameters
    ----------
    result : ViewCellResult
    set_starts : sequence of int, optional
        First sample of each concatenated set (starting with 0).
    colors : sequence, optional
        One colour per set (default: the paper's blue, red, green, magenta, cyan, yellow).
    ax : matplotlib Axes, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    cell, reloc, cell_samples = _result_arrays(result)
    n = cell.size
    starts = check_set_starts(set_starts, n)
    cols = colour_list(colors, starts.size, SET_COLOURS)
    fig, ax = figure_and_axes(ax, (8.0, 3.6))
    bounds = np.append(starts, n)
    for k in range(starts.size):
        made = np.flatnonzero((cell_samples >= bounds[k]) & (cell_samples < bounds[k + 1]))
        if made.size:
            ax.axhspan(made[0] - 0.5, made[-1] + 0.5, color=cols[k], alpha=0.2, linewidth=0)
        ax.axvline(bounds[k], color=cols[k], linewidth=1.2)
    ax.plot(np.arange(n), cell, "k.", markersize=2, label="cell index")
    idx = np.flatnonzero(reloc)
    ax.plot(idx, cell[idx], "k*", markersize=4, label="re-localisation")
    ax.set_xlabel("sample")
    ax.set_ylabel("view-cell index")
    ax.set_xlim(-0.5, n - 0.5)
    ax.legend(fontsize=8, loc="upper left")
    return fig


def plot_relocalisation_quiver(poses, result=None, *, set_starts=None, colors=None, ax=None,
                               arrow_length: float = 0.1, labels=None):
    """Quiver plot of head poses coloured by set, re-localisation samples starred (fig 12 top).

    Parameters
    ----------
    poses : array_like, shape (n, 3)
        ``(x, y, theta)`` of every sample in presentation order.
    result : ViewCellResult, optional
        Its re-localisation samples get a black asterisk.
    set_starts : sequence of int, optional
    colors : sequence, optional
    ax : matplotlib Axes, optional
    arrow_length : float
        Length of the heading arrows in pose units.
    labels : sequence of str, optional
        Legend name of each set (default ``"set 1"``, ``"set 2"``, ...).

    Returns
    -------
    matplotlib.figure.Figure
    """
    P = np.asarray(poses, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise ValueError(f"poses must be (n, 3), got shape {P.shape}")
    n = P.shape[0]
    starts = check_set_starts(set_starts, n)
    cols = colour_list(colors, starts.size, SET_COLOURS)
    names = [f"set {k + 1}" for k in range(starts.size)] if labels is None else list(labels)
    if len(names) != starts.size:
        raise ValueError(f"labels names {len(names)} sets, set_starts has {starts.size}")
    fig, ax = figure_and_axes(ax, (6.0, 6.0))
    bounds = np.append(starts, n)
    for k in range(starts.size):
        s = slice(bounds[k], bounds[k + 1])
        ax.quiver(P[s, 0], P[s, 1], arrow_length * np.cos(P[s, 2]),
                  arrow_length * np.sin(P[s, 2]), color=cols[k], angles="xy",
                  scale_units="xy", scale=1.0, width=0.003, label=names[k])
    if result is not None:
        _, reloc, _ = _result_arrays(result)
        if reloc.size != n:
            raise ValueError(f"result covers {reloc.size} samples but poses has {n}")
        ax.plot(P[reloc, 0], P[reloc, 1], "k*", markersize=5, label="re-localisation")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(fontsize=7, loc="best")
    return fig
