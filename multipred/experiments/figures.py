"""The report's figures (PNG), drawn by :mod:`multipred.plots` from a run's saved arrays."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from multipred._io import load_npz
from multipred.experiments.models import LABELS
from multipred.experiments.profiles import CONDITIONS

COND_TITLE = {"both": "both modalities", "visual": "vision only", "tactile": "touch only"}
MODEL_COLOURS = {"multipred": "c", "jmvae-zero": "r", "jmvae-kl": "k", "random": "m",
                 "templates": "tab:orange"}


def _arrays(eval_dirs: dict) -> dict:
    out = {}
    for name, folder in eval_dirs.items():
        _, out[name] = load_npz(Path(folder) / "arrays.npz", expected_format="multipred.eval",
                                max_version=1)
    return out


def _pooled(arr: dict, kind: str, tests, cond) -> np.ndarray:
    return np.concatenate([arr[f"{kind}/{t}/{cond}"] for t in tests])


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


def make_figures(folder: Path, metrics: dict, sets: dict, test_names, eval_dirs: dict):
    """Draw every figure the run supports into ``folder``; return ``[(relative path, caption)]``."""
    import matplotlib

    matplotlib.use("Agg", force=False)
    from matplotlib.figure import Figure

    from multipred import plots
    from multipred.analysis import rho_critical

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    arrays = _arrays(eval_dirs)
    alpha = metrics["settings"]["rsa_alpha"]
    pose_thr = metrics["settings"]["pose_threshold"]
    tests = list(test_names)
    names = list(arrays)
    colours = [MODEL_COLOURS.get(m, "b") for m in names]
    out = []

    def save(fig, fname, caption):
        fig.savefig(folder / fname, dpi=90, bbox_inches="tight")
        out.append((f"{folder.name}/{fname}", caption))

    # trajectories (figures 2 and 3)
    all_sets = ["train"] + tests
    poses = np.concatenate([np.asarray(sets[s].poses) for s in all_sets])
    starts = np.cumsum([0] + [len(sets[s]) for s in all_sets])[:-1]
    fig = plots.plot_relocalisation_quiver(poses, None, set_starts=starts,
                                           colors=["0.3", "b", "r", "g", "m", "c", "y"])
    fig.axes[0].set_title("head poses: training set (grey) and test sets " + ", ".join(tests))
    save(fig, "trajectories.png", "Head poses of the training and test sets (paper figures 2, 3)")

    # RDMs of the first test set (figure 5)
    first = tests[0]
    from multipred.analysis import pose_rdm

    rdms = {LABELS.get(m, m): arrays[m][f"rdm/{first}/both"] for m in names}
    rdms["pose"] = pose_rdm(sets[first].poses)
    fig = plots.plot_rdms(rdms, max_samples=100)
    save(fig, "rdms.png", f"RDMs of test set {first} (first 100 samples) and of the poses "
                          "(paper figures 5, 6)")

    # rowwise RSA under the three conditions (figure 7)
    n_min = min(len(sets[t]) for t in tests)
    crit = float(rho_critical(n_min, alpha))
    fig = Figure(figsize=(13, 9))
    axes = fig.subplots(3, 3)
    for j, cond in enumerate(CONDITIONS):
        rhos = {LABELS.get(m, m): _pooled(arrays[m], "rho", tests, cond) for m in names}
        sig = {LABELS.get(m, m): (_pooled(arrays[m], "p", tests, cond) < alpha)
               & (_pooled(arrays[m], "rho", tests, cond) > 0) for m in names}
        plots.plot_rho_traces(rhos, rho_critical=crit, ax=axes[0, j], colors=colours)
        plots.plot_cumulative_significant(sig, ax=axes[1, j], colors=colours)
        plots.plot_rho_boxplots(rhos, rho_critical=crit, ax=axes[2, j], colors=colours)
        axes[0, j].set_title(COND_TITLE[cond])
    fig.tight_layout()
    save(fig, "rsa_conditions.png", "Per-sample Spearman rho over all test sets, cumulative "
                                    "significant samples and box plots, for both modalities, "
                                    f"vision only and touch only; green: p < {alpha} at n = "
                                    f"{n_min} (paper figure 7)")

    # MultiPredNet per test set (figure 6 lower panel)
    if "multipred" in arrays:
        rhos = {t: arrays["multipred"][f"rho/{t}/both"] for t in tests}
        fig = plots.plot_rho_boxplots(rhos, rho_critical=crit,
                                      colors=["b", "r", "g", "m", "c", "y"][:len(tests)])
        fig.axes[0].set_title("MultiPredNet: rho per test set")
        save(fig, "rsa_per_set.png", "MultiPredNet's per-sample rho in each test set (paper "
                                     "figure 6)")

    # reconstruction (figures 8 to 11)
    gen = [m for m in names if f"mse/{first}/both/visual" in arrays[m]]
    if gen:
        fig = Figure(figsize=(12, 4.5))
        axes = fig.subplots(1, 2)
        for ax, mod in zip(axes, ("tactile", "visual")):
            mse = {LABELS.get(m, m): {c: _pooled(arrays[m], "mse", tests, f"{c}/{mod}")
                                      for c in CONDITIONS} for m in gen}
            plots.plot_mse_boxplots(mse, ax=ax, colors=[MODEL_COLOURS[m] for m in gen],
                                    title=f"{mod} reconstruction")
        fig.tight_layout()
        save(fig, "reconstruction_mse.png", "Reconstruction MSE of each modality under the "
                                            "three conditions (paper figure 8)")
        fig = Figure(figsize=(12, 4.5))
        axes = fig.subplots(1, 2)
        for ax, (mod, cond) in zip(axes, (("tactile", "visual"), ("visual", "tactile"))):
            mse = {LABELS.get(m, m): np.concatenate(
                [arrays[m][f"mse/{t}/{cond}/{mod}"] for t in tests]) for m in gen}
            plots.plot_mse_traces(mse, ax=ax, colors=[MODEL_COLOURS[m] for m in gen],
                                  title=f"{mod} rebuilt from {cond} only")
        fig.tight_layout()
        save(fig, "reconstruction_traces.png", "Per-sample error of the missing modality "
                                               "rebuilt from the other (paper figure 9)")
        ds = sets[first]
        k = arrays[gen[0]][f"recon/{first}/tactile/visual"].shape[0]
        truth = np.asarray(ds.visual[:k])
        recs = {f"{LABELS.get(m, m)} ({c} only)": arrays[m][f"recon/{first}/{c}/visual"]
                for m in gen for c in ("visual", "tactile")}
        fig = plots.plot_image_reconstructions(truth, recs, sample_ids=list(range(k)),
                                               image_shape=truth.shape[1:])
        save(fig, "reconstruction_images.png", f"Images of test set {first} and their "
                                               "reconstructions with vision only and with touch "
                                               "only (paper figure 10)")
        # tactile in the models' scaled units: the preprocessed input is what was rebuilt
        tac_truth = arrays[gen[0]].get(f"input/{first}/tactile")
        if tac_truth is not None:
            recs = {f"{LABELS.get(m, m)} ({c} only)": arrays[m][f"recon/{first}/{c}/tactile"]
                    for m in gen for c in ("visual", "tactile")}
            fig = plots.plot_tactile_reconstructions(tac_truth, recs, sample_ids=list(range(k)))
            save(fig, "reconstruction_tactile.png", f"Tactile vectors of test set {first} and "
                                                    "their reconstructions (paper figure 11)")

    # view cells (figure 12) and ROC (figure 13)
    if "multipred" in arrays and "viewcell/cell" in arrays["multipred"]:
        arr = arrays["multipred"]
        res = rebuild_viewcells(arr, pose_thr)
        fig = Figure(figsize=(10, 10))
        axes = fig.subplots(2, 1)
        plots.plot_relocalisation_quiver(res.poses, res, set_starts=arr["viewcell/set_starts"],
                                         ax=axes[0])
        plots.plot_viewcell_index(res, set_starts=arr["viewcell/set_starts"], ax=axes[1])
        fig.tight_layout()
        save(fig, "viewcells.png", "View-cell memory over the test sets in sequence: poses "
                                   "with re-localisations starred, and the view-cell index of "
                                   "each sample (paper figure 12)")
    if "multipred" in arrays and "roc/tp" in arrays["multipred"]:
        arr = arrays["multipred"]
        roc = rebuild_roc(arr, pose_thr)
        fig = plots.plot_roc_summary(roc, arr["roc/pose_distances"], arr["roc/distances"])
        save(fig, "roc_2_3.png", "Place recognition between test sets 2 and 3: pose and "
                                 "representation distances with the chosen matches, ROC, "
                                 "geometric mean and confusion matrix (paper figure 13)")
    return out
