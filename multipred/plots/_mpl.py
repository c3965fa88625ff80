"""Lazy matplotlib access for the plotting functions (``import multipred.plots`` needs none)."""

from __future__ import annotations

import numpy as np

from multipred._io import atomic_write
from multipred._optional import require

#: the paper's colours of the 6 simulated test sets (figure 3, 12): blue, red, green, magenta,
#: cyan, yellow
SET_COLOURS = ("b", "r", "g", "m", "c", "y")
#: the paper's model colours (figure 5): MultiPredNet cyan, JMVAE-zero red, JMVAE-kl black,
#: random magenta
MODEL_COLOURS = ("c", "r", "k", "m", "tab:orange", "tab:purple", "tab:brown", "tab:olive")


def new_figure(figsize=(6.4, 4.8), **kwargs):
    """A Figure that is not registered with pyplot (no leak, no implicit ``show``)."""
    require("matplotlib.pyplot", "multipred.plots")
    from matplotlib.figure import Figure
    return Figure(figsize=figsize, layout="constrained", **kwargs)


def figure_and_axes(ax=None, figsize=(6.4, 4.8)):
    """Return ``(fig, ax)``: the given axes and its figure, or a new single-axes figure."""
    if ax is not None:
        return ax.figure, ax
    fig = new_figure(figsize)
    return fig, fig.add_subplot(1, 1, 1)


def colour_list(colours, n: int, default) -> list:
    """``n`` colours: the given ones (cycled) or the default palette (cycled)."""
    base = list(default if colours is None else colours)
    if not base:
        raise ValueError("colours must not be empty")
    return [base[i % len(base)] for i in range(n)]


def as_named(values, name: str) -> dict:
    """Accept a dict ``{label: array}`` or a single array (labelled by its index)."""
    if isinstance(values, dict):
        if not values:
            raise ValueError(f"{name} must not be empty")
        return {str(k): v for k, v in values.items()}
    arr = np.asarray(values)
    if arr.ndim == 1:
        return {"0": arr}
    return {str(i): row for i, row in enumerate(arr)}


def check_set_starts(set_starts, n: int) -> np.ndarray:
    """Validate the sample index at which each concatenated set starts."""
    if set_starts is None:
        return np.array([0])
    s = np.asarray(set_starts, dtype=np.int64)
    if s.ndim != 1 or s.size == 0 or s[0] != 0 or np.any(np.diff(s) <= 0) or s[-1] >= n:
        raise ValueError(f"set_starts must be increasing sample indices starting at 0 and "
                         f"below {n}, got {np.asarray(set_starts).tolist()}")
    return s


def save_figures(folder, makers, arg) -> list[tuple[str, str]]:
    """Draw ``fn(arg)`` for every ``(name, fn)`` of ``makers`` into ``folder/<name>.png``.

    A maker returns ``(Figure, caption)`` or ``None`` (nothing to draw for this run). Returns
    ``[(path, caption)]`` with paths relative to the folder's parent (the report's folder).
    """
    from pathlib import Path

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    for name, fn in makers:
        made = fn(arg)
        if made is None:
            continue
        fig, caption = made
        atomic_write(folder / f"{name}.png",
                     lambda p, fig=fig: fig.savefig(p, format="png", dpi=90, bbox_inches="tight"))
        out.append((f"{folder.name}/{name}.png", caption))
    return out
