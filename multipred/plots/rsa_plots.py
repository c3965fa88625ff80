"""RDM heat maps and Spearman's rho plots (the paper's figures 5, 6 and 7)."""

from __future__ import annotations

import numpy as np

from multipred.plots._mpl import MODEL_COLOURS, colour_list, figure_and_axes, new_figure


def _matrix(D, name="D") -> np.ndarray:
    D = np.asarray(D, dtype=float)
    if D.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got shape {D.shape}")
    return D


def plot_rdm(D, *, ax=None, title: str | None = None, cmap: str = "jet", colorbar: bool = True,
             vmin=None, vmax=None):
    """Heat map of a dissimilarity matrix.

    Parameters
    ----------
    D : array_like, shape (n, m)
    ax : matplotlib Axes, optional
        Draw there; otherwise a new figure is made.
    title : str, optional
    cmap : str
        Colour map (the authors' MATLAB figures used ``jet``).
    colorbar : bool
    vmin, vmax : float, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    D = _matrix(D)
    fig, ax = figure_and_axes(ax, (4.2, 4.0))
    im = ax.imshow(D, cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest", aspect="auto")
    ax.set_xlabel("sample")
    ax.set_ylabel("sample")
    if title:
        ax.set_title(title)
    if colorbar:
        fig.colorbar(im, ax=ax, shrink=0.8)
    return fig


def plot_rdms(rdms: dict, *, cmap: str = "jet", max_samples: int | None = None,
              colorbar: bool = False):
    """A row of RDM heat maps (figure 5 top row, figure 6 top rows).

    Parameters
    ----------
    rdms : dict
        ``{title: (n, n) matrix}``.
    cmap : str
    max_samples : int, optional
        Show only the first ``max_samples`` samples of each (figure 6 shows 100).
    colorbar : bool

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(rdms, dict) or not rdms:
        raise ValueError("rdms must be a non-empty dict {title: matrix}")
    fig = new_figure((2.8 * len(rdms), 3.0))
    axes = fig.subplots(1, len(rdms), squeeze=False)[0]
    for ax, (title, D) in zip(axes, rdms.items(), strict=True):
        D = _matrix(D, f"rdms[{title!r}]")
        if max_samples is not None:
            D = D[:max_samples, :max_samples]
        plot_rdm(D, ax=ax, title=str(title), cmap=cmap, colorbar=colorbar)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_xlabel("")
        ax.set_ylabel("")
    return fig


def _rho_dict(rhos) -> dict:
    if not isinstance(rhos, dict) or not rhos:
        raise ValueError("rhos must be a non-empty dict {label: per-sample rho array}")
    out = {}
    for k, v in rhos.items():
        r = np.asarray(getattr(v, "rho", v), dtype=float)
        if r.ndim != 1:
            raise ValueError(f"rhos[{k!r}] must be a 1-D array of per-sample rho, got shape "
                             f"{r.shape}")
        out[str(k)] = r
    return out


def plot_rho_boxplots(rhos: dict, *, rho_critical: float | None = None, ax=None, colors=None,
                      show_means: bool = True, significance_colour: str = "g"):
    """Box plots of per-sample Spearman's rho, one box per label, with the significance line.

    Parameters
    ----------
    rhos : dict
        ``{label: (n,) rho array or RSAResult}``.
    rho_critical : float, optional
        The rho at which p = alpha (``RSAResult.rho_critical``); drawn as a horizontal line.
    ax : matplotlib Axes, optional
    colors : sequence, optional
        Box colours (default: the paper's model colours).
    show_means : bool
        Print each mean rho under its box's label (figure 6).
    significance_colour : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    rhos = _rho_dict(rhos)
    fig, ax = figure_and_axes(ax, (1.3 * len(rhos) + 2.0, 3.6))
    cols = colour_list(colors, len(rhos), MODEL_COLOURS)
    bp = ax.boxplot(list(rhos.values()), patch_artist=True)
    # the means go under the box labels, where they cannot run into whiskers or each other
    ax.set_xticks(range(1, len(rhos) + 1),
                  [f"{k}\nmean {np.mean(r):.3f}" if show_means else k for k, r in rhos.items()])
    for patch, c in zip(bp["boxes"], cols, strict=True):
        patch.set_facecolor(c)
        patch.set_alpha(0.5)
    if rho_critical is not None:
        ax.axhline(rho_critical, color=significance_colour, linestyle="--", label="p = alpha")
    ax.set_ylabel("Spearman's rho")
    return fig


def plot_rho_traces(rhos: dict, *, rho_critical: float | None = None, ax=None, colors=None,
                    show_means: bool = True, significance_colour: str = "g"):
    """Per-sample rho traces with each mean as a horizontal line (figure 5 right, 7 top).

    Parameters
    ----------
    rhos : dict
        ``{label: (n,) rho array or RSAResult}``.
    rho_critical : float, optional
        Significance line.
    ax : matplotlib Axes, optional
    colors : sequence, optional
    show_means : bool
    significance_colour : str

    Returns
    -------
    matplotlib.figure.Figure
    """
    rhos = _rho_dict(rhos)
    fig, ax = figure_and_axes(ax, (7.0, 3.2))
    cols = colour_list(colors, len(rhos), MODEL_COLOURS)
    for (label, r), c in zip(rhos.items(), cols, strict=True):
        ax.plot(np.arange(r.size), r, color=c, linewidth=0.8, label=label)
        if show_means:
            ax.axhline(float(np.mean(r)), color=c, linewidth=1.5, alpha=0.8)
    if rho_critical is not None:
        ax.axhline(rho_critical, color=significance_colour, linestyle="--", label="p = alpha")
    ax.set_xlabel("sample")
    ax.set_ylabel("Spearman's rho")
    ax.legend(fontsize=8, loc="best")
    return fig


def plot_cumulative_significant(significant: dict, *, ax=None, colors=None):
    """Cumulative count of samples with a significant positive rho (figure 7 middle row).

    Parameters
    ----------
    significant : dict
        ``{label: (n,) bool array or RSAResult}`` (``RSAResult.significant`` is used).
    ax : matplotlib Axes, optional
    colors : sequence, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(significant, dict) or not significant:
        raise ValueError("significant must be a non-empty dict {label: bool array}")
    fig, ax = figure_and_axes(ax, (7.0, 3.2))
    cols = colour_list(colors, len(significant), MODEL_COLOURS)
    for (label, s), c in zip(significant.items(), cols, strict=True):
        s = np.asarray(getattr(s, "significant", s))
        if s.ndim != 1:
            raise ValueError(f"significant[{label!r}] must be 1-D, got shape {s.shape}")
        ax.plot(np.arange(1, s.size + 1), np.cumsum(s.astype(bool)), color=c, label=str(label))
    ax.set_xlabel("sample")
    ax.set_ylabel("cumulative significant samples")
    ax.legend(fontsize=8, loc="upper left")
    return fig


def plot_rsa_summary(results: dict, *, colors=None, title: str | None = None):
    """One column of figure 7: rho traces, cumulative significant samples and box plots.

    Parameters
    ----------
    results : dict
        ``{label: RSAResult}`` (rowwise results).
    colors : sequence, optional
    title : str, optional

    Returns
    -------
    matplotlib.figure.Figure
    """
    if not isinstance(results, dict) or not results:
        raise ValueError("results must be a non-empty dict {label: RSAResult}")
    crit = float(np.mean([getattr(r, "rho_critical", np.nan) for r in results.values()]))
    crit = None if np.isnan(crit) else crit
    fig = new_figure((7.0, 8.0))
    axes = fig.subplots(3, 1)
    plot_rho_traces(results, rho_critical=crit, ax=axes[0], colors=colors)
    plot_cumulative_significant(results, ax=axes[1], colors=colors)
    plot_rho_boxplots(results, rho_critical=crit, ax=axes[2], colors=colors)
    if title:
        fig.suptitle(title)
    return fig
