"""Reconstruction plots for the drop-out experiments (the paper's figures 8 to 11)."""

from __future__ import annotations

import numpy as np

from multipred.plots._mpl import MODEL_COLOURS, colour_list, figure_and_axes, new_figure


def plot_mse_boxplots(mse: dict, *, ax=None, colors=None, title: str | None = None,
                      ylabel: str = "MSE"):
    """Grouped box plots of per-sample MSE: conditions along x, one box per model (figure 8).

    Parameters
    ----------
    mse : dict
        ``{model: {condition: (n,) per-sample MSE}}``, e.g. the tactile reconstruction errors of
        each model under "both", "visual" and "tactile".
    ax : matplotlib Axes, optional
    colors : sequence, optional
        One per model.
    title : str, optional
        Figure title (none by default).
    ylabel : str
        Label of the y axis.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(mse, dict) or not mse or not all(isinstance(v, dict) and v
                                                      for v in mse.values()):
        raise ValueError("mse must be a non-empty dict {model: {condition: per-sample MSE}}")
    conditions = list(dict.fromkeys(c for v in mse.values() for c in v))
    models = list(mse)
    cols = colour_list(colors, len(models), MODEL_COLOURS)
    fig, ax = figure_and_axes(ax, (2.2 * len(conditions) + 2, 3.8))
    width = 0.8 / len(models)
    for m, (model, c) in enumerate(zip(models, cols, strict=True)):
        data, pos = [], []
        for k, cond in enumerate(conditions):
            if cond in mse[model]:
                data.append(np.asarray(mse[model][cond], dtype=float).ravel())
                pos.append(k + (m - (len(models) - 1) / 2) * width)
        bp = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True,
                        manage_ticks=False)
        for patch in bp["boxes"]:
            patch.set_facecolor(c)
            patch.set_alpha(0.5)
        bp["boxes"][0].set_label(str(model))
    ax.set_xticks(range(len(conditions)), conditions)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title)
    ax.legend(fontsize=8, loc="best")
    return fig


def plot_mse_traces(mse: dict, *, ax=None, colors=None, title: str | None = None):
    """Per-sample MSE of each model with its mean as a horizontal line (figure 9).

    Parameters
    ----------
    mse : dict
        ``{model: (n,) per-sample MSE}``.
    ax, colors, title
        As elsewhere.

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(mse, dict) or not mse:
        raise ValueError("mse must be a non-empty dict {model: per-sample MSE}")
    fig, ax = figure_and_axes(ax, (8.0, 3.2))
    for (model, v), c in zip(mse.items(), colour_list(colors, len(mse), MODEL_COLOURS),
                             strict=True):
        v = np.asarray(v, dtype=float).ravel()
        ax.plot(v, color=c, linewidth=0.7, label=str(model))
        ax.axhline(v.mean(), color=c, linewidth=1.5)
    ax.set_xlabel("sample")
    ax.set_ylabel("MSE")
    if title:
        ax.set_title(title)
    ax.legend(fontsize=8, loc="best")
    return fig


def _images(x, image_shape, name):
    a = np.asarray(x, dtype=float)
    if a.ndim == 2:
        if a.shape[1] != int(np.prod(image_shape)):
            raise ValueError(f"{name} rows must hold {int(np.prod(image_shape))} values "
                             f"(image_shape {tuple(image_shape)}), got {a.shape}")
        a = a.reshape((a.shape[0], *image_shape))
    if a.ndim not in (3, 4):
        raise ValueError(f"{name} must be images (n, H, W[, C]) or flattened rows, got "
                         f"{a.shape}")
    if a.max() > 1.0 + 1e-6:  # uint8-scaled
        a = a / 255.0
    return np.clip(a, 0.0, 1.0)


def plot_image_reconstructions(images, reconstructions: dict, *, sample_ids=None,
                               image_shape=(45, 80, 3)):
    """Grid of ground-truth images and each model's reconstruction (figure 10).

    Parameters
    ----------
    images : array_like, shape (k, H, W, C) or (k, H*W*C)
        Ground truth (uint8 or [0, 1] floats).
    reconstructions : dict
        ``{label: array like images}``; values are clipped to [0, 1] for display.
    sample_ids : sequence of int, optional
        Row labels (the sample numbers).
    image_shape : tuple
        Shape of one image for flattened rows.

    Returns
    -------
    matplotlib.figure.Figure
    """
    truth = _images(images, image_shape, "images")
    recs = {str(k): _images(v, image_shape, f"reconstructions[{k!r}]")
            for k, v in reconstructions.items()}
    for k, v in recs.items():
        if v.shape != truth.shape:
            raise ValueError(f"reconstructions[{k!r}] has shape {v.shape}, images {truth.shape}")
    k = truth.shape[0]
    ids = list(range(k)) if sample_ids is None else list(sample_ids)
    if len(ids) != k:
        raise ValueError(f"sample_ids must have {k} entries, got {len(ids)}")
    cols = 1 + len(recs)
    fig = new_figure((2.0 * cols, 1.3 * k + 0.4))
    axes = fig.subplots(k, cols, squeeze=False)
    for i in range(k):
        for j, (label, arr) in enumerate([("ground truth", truth), *recs.items()]):
            ax = axes[i, j]
            ax.imshow(arr[i], cmap="gray" if arr.ndim == 3 else None, vmin=0, vmax=1)
            ax.set_xticks([])
            ax.set_yticks([])
            if i == 0:
                ax.set_title(label, fontsize=8)
            if j == 0:
                ax.set_ylabel(str(ids[i]))
    return fig


def plot_tactile_reconstructions(tactile, reconstructions: dict, *, sample_ids=None,
                                 colors=None, groups=(24, 24, 24)):
    """Rows of tactile vectors: ground truth and each model's reconstruction (figure 11).

    Parameters
    ----------
    tactile : array_like, shape (k, d)
        Ground-truth tactile vectors (paper: 72 = 24 protraction angles, 24 x-, 24
        y-deflections).
    reconstructions : dict
        ``{label: (k, d) array}``.
    sample_ids : sequence of int, optional
    colors : sequence, optional
        One per reconstruction.
    groups : sequence of int
        Sizes of consecutive feature groups, separated by dotted lines (must sum to d, or be
        empty).

    Returns
    -------
    matplotlib.figure.Figure
    """
    T = np.asarray(tactile, dtype=float)
    if T.ndim != 2:
        raise ValueError(f"tactile must be (k, d), got shape {T.shape}")
    recs = {str(k): np.asarray(v, dtype=float) for k, v in reconstructions.items()}
    for k, v in recs.items():
        if v.shape != T.shape:
            raise ValueError(f"reconstructions[{k!r}] has shape {v.shape}, tactile {T.shape}")
    if groups and sum(groups) != T.shape[1]:
        groups = ()
    ids = list(range(T.shape[0])) if sample_ids is None else list(sample_ids)
    if len(ids) != T.shape[0]:
        raise ValueError(f"sample_ids must have {T.shape[0]} entries, got {len(ids)}")
    cols = 1 + len(recs)
    fig = new_figure((3.0 * cols, 1.4 * T.shape[0] + 0.4))
    axes = fig.subplots(T.shape[0], cols, squeeze=False, sharey=True)
    palette = ["k", *colour_list(colors, len(recs), MODEL_COLOURS)]
    for i in range(T.shape[0]):
        for j, (label, arr) in enumerate([("ground truth", T), *recs.items()]):
            ax = axes[i, j]
            ax.plot(arr[i], color=palette[j], linewidth=0.9)
            for edge in np.cumsum(groups)[:-1] if groups else ():
                ax.axvline(edge - 0.5, color="0.6", linestyle=":", linewidth=0.8)
            if i == 0:
                ax.set_title(label, fontsize=8)
            if j == 0:
                ax.set_ylabel(str(ids[i]))
            if i < T.shape[0] - 1:
                ax.set_xticks([])
    return fig
