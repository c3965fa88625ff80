"""Figures of the paper's analyses; matplotlib is imported only when a function is called.

Every function returns a :class:`matplotlib.figure.Figure` (not registered with pyplot, never
shown): save it with ``fig.savefig(path)`` or let a notebook display it. Functions that draw a
single panel accept ``ax=`` to draw into an existing axes instead.
"""

from multipred.plots.reconstruction_plots import (
    plot_image_reconstructions,
    plot_mse_boxplots,
    plot_mse_traces,
    plot_tactile_reconstructions,
)
from multipred.plots.roc_plots import (
    plot_confusion,
    plot_gmean,
    plot_match_heatmaps,
    plot_pr_curve,
    plot_roc_curve,
    plot_roc_summary,
)
from multipred.plots.rsa_plots import (
    plot_cumulative_significant,
    plot_rdm,
    plot_rdms,
    plot_rho_boxplots,
    plot_rho_traces,
    plot_rsa_summary,
)
from multipred.plots.slam_plots import plot_ate_along, plot_experience_map, plot_trajectories
from multipred.plots.viewcell_plots import (
    plot_relocalisation_quiver,
    plot_viewcell_index,
)

__all__ = [
    "plot_ate_along", "plot_confusion", "plot_cumulative_significant", "plot_experience_map",
    "plot_gmean", "plot_image_reconstructions",
    "plot_match_heatmaps", "plot_mse_boxplots", "plot_mse_traces", "plot_pr_curve", "plot_rdm",
    "plot_rdms", "plot_relocalisation_quiver", "plot_rho_boxplots", "plot_rho_traces",
    "plot_roc_curve", "plot_roc_summary", "plot_rsa_summary", "plot_tactile_reconstructions",
    "plot_trajectories",
    "plot_viewcell_index",
]
