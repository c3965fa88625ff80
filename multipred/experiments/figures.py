"""The report's figures, drawn by :mod:`multipred.plots` from a run's saved arrays.

Each ``fig_*`` function takes a :class:`FigureInputs` and returns ``(Figure, caption)``, or
``None`` when the run has nothing to show for it (e.g. no ROC on the physical suite); the report
saves them as PNG and the notebooks display the same figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from multipred._io import load_npz
from multipred.experiments.models import LABELS
from multipred.experiments.profiles import CONDITIONS, present_conditions

COND_TITLE = {"both": "both modalities", "visual": "vision only", "tactile": "touch only"}
MODEL_COLOURS = {"multipred": "c", "jmvae-zero": "r", "jmvae-kl": "k", "random": "m",
                 "templates": "tab:orange"}
SET_COLOURS = ["b", "r", "g", "m", "c", "y"]


@dataclass
class FigureInputs:
    """What the figures read: the metrics dict, the data sets and each model's eval arrays."""

    metrics: dict
    sets: dict
    arrays: dict

    @property
    def tests(self) -> list:
        return list(self.metrics["test_sets"])

    @property
    def models(self) -> list:
        return list(self.arrays)

    @property
    def alpha(self) -> float:
        return self.metrics["settings"]["rsa_alpha"]

    @property
    def pose_threshold(self) -> float:
        return self.metrics["settings"]["pose_threshold"]

    @property
    def conditions(self) -> tuple:
        """The drop-out conditions of the run (the full set first)."""
        return present_conditions(self.metrics.get("models") or {}) or CONDITIONS

    @property
    def full(self) -> str:
        """The condition with every modality present (``"both"`` for the paper's senses)."""
        return self.conditions[0]

    def full_of(self, model: str) -> str:
        """``model``'s own condition with every modality it was evaluated on present."""
        own = ((self.metrics.get("models") or {}).get(model) or {}).get("rsa") or {}
        return next(iter(own), self.full)

    def has(self, model: str, cond: str) -> bool:
        """``model`` was evaluated under ``cond``."""
        return f"rho/{self.tests[0]}/{cond}" in self.arrays[model]

    def pooled(self, model: str, kind: str, cond: str) -> np.ndarray:
        """``kind/<set>/cond`` arrays of ``model`` concatenated over the test sets."""
        return np.concatenate([self.arrays[model][f"{kind}/{t}/{cond}"] for t in self.tests])

    def colours(self, models) -> list:
        return [MODEL_COLOURS.get(m, "b") for m in models]

    @property
    def generative(self) -> list:
        first = self.tests[0]
        return [m for m in self.models if f"mse/{first}/{self.full_of(m)}/visual" in self.arrays[m]]


def load_eval_arrays(eval_dirs: dict) -> dict:
    """``{model: arrays}`` from the ``arrays.npz`` of each evaluation stage folder."""
    out = {}
    for name, folder in eval_dirs.items():
        _, out[name] = load_npz(Path(folder) / "arrays.npz", expected_format="multipred.eval",
                                max_version=1)
    return out


def rebuild_viewcells(arr: dict, pose_threshold: float):
    """The :class:`~multipred.analysis.ViewCellResult` saved by the evaluation stage."""
    from multipred.analysis import ViewCellResult
    from multipred.experiments.evaluate import VIEWCELL_FIELDS

    return ViewCellResult(**{f: arr[f"viewcell/{f}"] for f in VIEWCELL_FIELDS},
                          pose_threshold=pose_threshold)


def rebuild_roc(arr: dict, pose_threshold: float):
    """The :class:`~multipred.analysis.ROCResult` saved by the evaluation stage."""
    from multipred.analysis import ROCResult
    from multipred.experiments.evaluate import ROC_FIELDS

    return ROCResult(**{f: arr[f"roc/{f}"] for f in ROC_FIELDS}, pose_threshold=pose_threshold)


def _figure(size):
    from multipred.plots._mpl import new_figure

    return new_figure(size)


def _rho_critical(fi: FigureInputs) -> float:
    from multipred.analysis import rho_critical

    return float(rho_critical(min(len(fi.sets[t]) for t in fi.tests), fi.alpha))


def fig_trajectories(fi: FigureInputs):
    """Head poses of the training and test sets (figures 2 and 3)."""
    from multipred import plots

    names = ["train"] + fi.tests
    poses = np.concatenate([np.asarray(fi.sets[s].poses) for s in names])
    starts = np.cumsum([0] + [len(fi.sets[s]) for s in names])[:-1]
    fig = plots.plot_relocalisation_quiver(poses, None, set_starts=starts,
                                           colors=["0.6"] + SET_COLOURS[:len(fi.tests)],
                                           labels=names)
    fig.axes[0].set_title("head poses of the training and test sets")
    return fig, "Head poses of the training and test sets (paper figures 2 and 3)"


def fig_rdms(fi: FigureInputs, set_name: str | None = None):
    """RDMs of every model and of the poses for one test set (figures 5 and 6)."""
    from multipred import plots
    from multipred.analysis import pose_rdm

    set_name = set_name or fi.tests[0]
    rdms = {LABELS.get(m, m): fi.arrays[m][f"rdm/{set_name}/{fi.full_of(m)}"]
            for m in fi.models}
    rdms["pose"] = pose_rdm(fi.sets[set_name].poses)
    fig = plots.plot_rdms(rdms, max_samples=100)
    return fig, (f"RDMs of test set {set_name} (first 100 samples at most) for every model and "
                 "for the ground-truth poses (paper figures 5 and 6)")


def _total_rho_critical(fi: FigureInputs) -> float:
    from multipred.analysis import rho_critical

    return float(rho_critical(sum(len(fi.sets[t]) for t in fi.tests), fi.alpha))


def fig_rsa_conditions(fi: FigureInputs):
    """Rho traces, cumulative significant samples and box plots per condition (figure 7)."""
    from multipred import plots

    crit, crit_total = _rho_critical(fi), _total_rho_critical(fi)
    conds = fi.conditions
    fig = _figure((max(13, 4.3 * len(conds)), 10))
    axes = fig.subplots(3, len(conds), height_ratios=(1, 1, 1.25), squeeze=False)
    for j, cond in enumerate(conds):
        here = [m for m in fi.models if fi.has(m, cond)]
        colours = fi.colours(here)
        rhos = {LABELS.get(m, m): fi.pooled(m, "rho", cond) for m in here}
        sig = {LABELS.get(m, m): (fi.pooled(m, "p", cond) < fi.alpha)
               & (fi.pooled(m, "rho", cond) > 0) for m in here}
        plots.plot_rho_traces(rhos, rho_critical=crit, ax=axes[0, j], colors=colours)
        plots.plot_cumulative_significant(sig, ax=axes[1, j], colors=colours)
        box = axes[2, j]
        plots.plot_rho_boxplots(rhos, rho_critical=crit, ax=box, colors=colours)
        for label in box.get_xticklabels():  # slanted, so that five models' labels fit
            label.set(rotation=35, ha="right", rotation_mode="anchor", fontsize=8)
        for ax in (axes[0, j], box):
            ax.axhline(crit_total, color="g", linestyle=":", lw=1.2)
        axes[0, j].set_title(COND_TITLE.get(cond, cond.replace("+", " + ")))
    return fig, ("Per-sample Spearman rho over all test sets, the cumulative count of "
                 "significant samples, and box plots, with both modalities, vision only and "
                 f"touch only; green dashed line: p < {fi.alpha} at a test set's n (the per-set "
                 "reading), dotted: at the total number of test samples (as the paper's "
                 "figure 7 draws it; paper figure 7)")


def fig_rsa_per_set(fi: FigureInputs, model: str = "multipred"):
    """One model's per-sample rho in each test set (figure 6, lower panel)."""
    from multipred import plots

    if model not in fi.arrays:
        return None
    rhos = {t: fi.arrays[model][f"rho/{t}/{fi.full_of(model)}"] for t in fi.tests}
    fig = plots.plot_rho_boxplots(rhos, rho_critical=_rho_critical(fi),
                                  colors=SET_COLOURS[:len(fi.tests)])
    fig.axes[0].set_title(f"{LABELS.get(model, model)}: rho per test set")
    return fig, f"{LABELS.get(model, model)}'s per-sample rho in each test set (paper figure 6)"


def fig_reconstruction_mse(fi: FigureInputs):
    """Reconstruction MSE of each modality under the three conditions (figure 8)."""
    from multipred import plots

    gen = fi.generative
    if not gen:
        return None
    fig = _figure((12, 4.5))
    axes = fig.subplots(1, 2)
    for ax, mod in zip(axes, ("tactile", "visual")):
        mse = {LABELS.get(m, m): {c: fi.pooled(m, "mse", f"{c}/{mod}") for c in fi.conditions
                                  if fi.has(m, c)}
               for m in gen}
        plots.plot_mse_boxplots(mse, ax=ax, colors=fi.colours(gen), title=f"{mod} reconstruction")
    return fig, "Reconstruction MSE of each modality under the three conditions (paper figure 8)"


def fig_reconstruction_traces(fi: FigureInputs):
    """Per-sample error of the missing modality rebuilt from the other (figure 9)."""
    from multipred import plots

    gen = fi.generative
    if not gen:
        return None
    fig = _figure((12, 4.5))
    axes = fig.subplots(1, 2)
    for ax, (mod, cond) in zip(axes, (("tactile", "visual"), ("visual", "tactile"))):
        mse = {LABELS.get(m, m): fi.pooled(m, "mse", f"{cond}/{mod}") for m in gen}
        plots.plot_mse_traces(mse, ax=ax, colors=fi.colours(gen),
                              title=f"{mod} rebuilt from {cond} only")
    return fig, "Per-sample error of the missing modality rebuilt from the other (paper figure 9)"


def _reconstructions(fi: FigureInputs, modality: str):
    """The first test set's name and, per generative model and drop-out condition, its
    reconstructions of ``modality`` (``None`` when no model reconstructs)."""
    if not fi.generative:
        return None
    first = fi.tests[0]
    recs = {f"{LABELS.get(m, m)} ({c} only)": fi.arrays[m][f"recon/{first}/{c}/{modality}"]
            for m in fi.generative for c in ("visual", "tactile")}
    return first, recs


def fig_reconstruction_images(fi: FigureInputs):
    """Example images and their reconstructions under drop-out (figure 10)."""
    from multipred import plots

    found = _reconstructions(fi, "visual")
    if found is None:
        return None
    first, recs = found
    k = next(iter(recs.values())).shape[0]
    truth = np.asarray(fi.sets[first].visual[:k])
    fig = plots.plot_image_reconstructions(truth, recs, sample_ids=list(range(k)),
                                           image_shape=truth.shape[1:])
    return fig, (f"The first images of {first} and their reconstructions from vision only and "
                 "from touch only (paper figure 10)")


def fig_reconstruction_tactile(fi: FigureInputs):
    """Example tactile vectors and their reconstructions under drop-out (figure 11)."""
    from multipred import plots

    found = _reconstructions(fi, "tactile")
    if found is None:
        return None
    first, recs = found
    truth = fi.arrays[fi.generative[0]][f"input/{first}/tactile"]
    fig = plots.plot_tactile_reconstructions(truth, recs, sample_ids=list(range(len(truth))))
    return fig, (f"The first tactile vectors of {first} (min-max scaled, as the models see "
                 "them) and their reconstructions (paper figure 11)")


def fig_viewcells(fi: FigureInputs, model: str = "multipred"):
    """View-cell memory over the test sets in sequence (figure 12)."""
    from multipred import plots

    arr = fi.arrays.get(model, {})
    if "viewcell/cell" not in arr:
        return None
    res = rebuild_viewcells(arr, fi.pose_threshold)
    starts = arr["viewcell/set_starts"]
    fig = _figure((10, 10))
    axes = fig.subplots(2, 1)
    plots.plot_relocalisation_quiver(res.poses, res, set_starts=starts, ax=axes[0],
                                     labels=fi.tests)
    plots.plot_viewcell_index(res, set_starts=starts, ax=axes[1])
    return fig, (f"{LABELS.get(model, model)} view-cell memory over the test sets in sequence: "
                 "poses with re-localisations starred, and each sample's view-cell index "
                 "(paper figure 12)")


def fig_roc(fi: FigureInputs, model: str = "multipred"):
    """Place recognition between test sets 2 and 3 (figure 13)."""
    from multipred import plots

    arr = fi.arrays.get(model, {})
    if "roc/tp" not in arr:
        return None
    roc = rebuild_roc(arr, fi.pose_threshold)
    fig = plots.plot_roc_summary(roc, arr["roc/pose_distances"], arr["roc/distances"])
    return fig, (f"{LABELS.get(model, model)} between test sets 2 and 3: pose and representation "
                 "distances with the chosen matches, ROC, geometric mean and confusion matrix "
                 "(paper figure 13)")


FIGURES = {"trajectories": fig_trajectories, "rdms": fig_rdms,
           "rsa_conditions": fig_rsa_conditions, "rsa_per_set": fig_rsa_per_set,
           "reconstruction_mse": fig_reconstruction_mse,
           "reconstruction_traces": fig_reconstruction_traces,
           "reconstruction_images": fig_reconstruction_images,
           "reconstruction_tactile": fig_reconstruction_tactile,
           "viewcells": fig_viewcells, "roc_2_3": fig_roc}


def make_figures(folder: Path, fi: FigureInputs) -> list[tuple[str, str]]:
    """Save every figure the run supports as PNG into ``folder``; return ``[(path, caption)]``
    with paths relative to the folder's parent (the report's folder)."""
    from multipred.plots._mpl import save_figures

    return save_figures(folder, FIGURES.items(), fi)
