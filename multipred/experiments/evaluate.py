"""Evaluation of one trained model on every test set, as the paper does it.

For every test set and sensory condition (every non-empty subset of the modalities: "both",
representations (or the model's own distances), the representation RDM, the pose RDM and the
rowwise RSA; for generative models the reconstruction of every modality and its per-sample MSE.
Per-sample RSA results of all test sets are also pooled (the paper's N = 292 for the physical
suite). For the ``sim`` suite, the view-cell memory over the 6 test sets in sequence and the ROC /
precision-recall analysis between test sets 2 and 3.
"""

from __future__ import annotations

import numpy as np

from multipred.experiments.profiles import Profile, condition_members, conditions, full_condition


def condition_inputs(inputs: dict, condition: str) -> dict:
    """The model inputs under a sensory condition: drop-out leaves modalities out of the dict.

    ``condition`` is ``"both"`` (every modality) or modality names joined with ``+``.
    """
    return {m: inputs[m] for m in condition_members(condition, inputs)}


def _summary(res) -> dict:
    return {"mean_rho": float(res.mean_rho), "fraction_significant": float(res.fraction_significant),
            "n": len(res.rho)}


def evaluate_model(entry, tests: dict, poses: dict, profile: Profile, suite: str,
                   modalities=None):
    """Score ``entry`` on every test set.

    Parameters
    ----------
    entry : runner model entry (see :mod:`multipred.experiments.models`)
    tests : dict
        Test-set name -> preprocessed modality dict.
    poses : dict
        Test-set name -> ``(n, 3)`` ground-truth head poses.
    profile : Profile
    suite : str
    modalities : sequence of str, optional
        The modalities evaluated (default: every modality of the profile); the conditions are
        their non-empty subsets (:func:`multipred.experiments.profiles.conditions`).

    Returns
    -------
    metrics : dict
        JSON-able numbers.
    arrays : dict
        Named arrays for figures and notebooks (representations, per-sample rho and MSE).
    """
    from multipred.analysis import per_sample_mse, pose_rdm, representation_rdm, rsa
    from multipred.analysis.rsa_readings import rsa_readings

    names = list(profile.modalities) if modalities is None else list(modalities)
    conds = conditions(names)
    tests = {s: {m: x[m] for m in names} for s, x in tests.items()}
    metrics: dict = {"rsa": {}, "reconstruction": {}}
    arrays: dict[str, np.ndarray] = {}
    pose_all = pose_rdm(np.concatenate([poses[s] for s in tests]))
    all_distances: dict = {}
    # a model that can infer many inputs at once gets every set under every condition together
    known = {}
    if hasattr(entry, "represent_many"):
        known = entry.represent_many({(s, c): condition_inputs(x, c)
                                      for c in conds for s, x in tests.items()})
    for cond in conds:
        pairs, zs = [], []
        per_set = {}
        recon = {m: [] for m in names} if entry.generative else None
        for set_name, inputs in tests.items():
            sub = condition_inputs(inputs, cond)
            z = known[(set_name, cond)] if known else entry.represent(sub, tag=set_name)
            if z is not None:
                arrays[f"z/{set_name}/{cond}"] = np.asarray(z, dtype=np.float32)
                d = representation_rdm(z)
            else:
                d = entry.distances(sub, sub, tags=(set_name, set_name))
            arrays[f"rdm/{set_name}/{cond}"] = np.asarray(d, dtype=np.float32)
            p_set = pose_rdm(poses[set_name])
            res = rsa(d, p_set, alpha=profile.rsa_alpha, n_boot=0)
            per_set[set_name] = _summary(res)
            pairs.append((d, p_set))
            zs.append(z)
            arrays[f"rho/{set_name}/{cond}"] = np.asarray(res.rho)
            arrays[f"p/{set_name}/{cond}"] = np.asarray(res.p)
            if recon is not None:
                rec = entry.reconstruct(sub, z=z)
                for m in names:
                    err = per_sample_mse(inputs[m], rec[m], name=m)
                    recon[m].append(err)
                    arrays[f"mse/{set_name}/{cond}/{m}"] = err
                    if set_name == next(iter(tests)):  # a few examples for figures 10 and 11
                        arrays[f"recon/{set_name}/{cond}/{m}"] = np.asarray(rec[m][:4], np.float32)
                        arrays[f"input/{set_name}/{m}"] = np.asarray(inputs[m][:4], np.float32)
        if all(z is not None for z in zs):  # one RDM over every test sample together
            d_all = representation_rdm(np.concatenate(zs))
        else:  # a model that only gives distances
            everything = {m: np.concatenate([condition_inputs(tests[s], cond)[m] for s in tests])
                          for m in condition_inputs(next(iter(tests.values())), cond)}
            d_all = all_distances[cond] = entry.distances(everything, everything,
                                                          tags=("all", "all"))
        metrics["rsa"][cond] = {**rsa_readings(pairs, (d_all, pose_all),
                                               alpha=profile.rsa_alpha),
                                "sets": per_set}
        del d_all
        if recon is not None:
            metrics["reconstruction"][cond] = {
                m: {"mean_mse": float(np.concatenate(v).mean()),
                    "median_mse": float(np.median(np.concatenate(v)))}
                for m, v in recon.items()}
    if suite == "sim":
        full = full_condition(names)
        metrics.update(_sim_place_recognition(entry, tests, poses, profile, arrays,
                                              all_distances.get(full), full))
    return metrics, arrays


#: without a ROC (and no threshold in the profile), the view-cell threshold is the distance that
#: this fraction of all pairs of test samples falls below
VIEWCELL_QUANTILE = 0.05

ROC_FIELDS = ("thresholds", "tp", "fp", "fn", "tn", "candidate", "candidate_distance",
              "candidate_pose_distance", "has_match")
VIEWCELL_FIELDS = ("cell", "is_relocalisation", "matched_cell", "matched_pose", "distance",
                   "poses", "cell_poses", "cell_samples")


def _sim_place_recognition(entry, tests, poses, profile, arrays, all_distances, full) -> dict:
    """View-cell memory over the test sets in sequence and the ROC between sets 2 and 3.

    ``full`` names the condition with every modality present; ``all_distances`` holds the
    distances between every pair of test samples under it when the model gives no
    representation (:func:`evaluate_model` computes them for the pooled RSA), else None.
    """
    from multipred.analysis import ViewCellMemory, place_recognition_roc, pose_distance
    from multipred.experiments.models import _Entry, correlation_distances

    out: dict = {}
    names = list(tests)
    if "test2" in tests and "test3" in tests:
        if type(entry).distances is _Entry.distances and f"z/test2/{full}" in arrays:
            # the default distances of representations already inferred: do not infer again
            d23 = correlation_distances(arrays[f"z/test2/{full}"], arrays[f"z/test3/{full}"])
        else:
            d23 = entry.distances(tests["test2"], tests["test3"], tags=("test2", "test3"))
        try:
            roc = place_recognition_roc(d23, poses["test2"], None, poses["test3"],
                                        metric="precomputed",
                                        pose_threshold=profile.pose_threshold,
                                        thresholds=np.linspace(0.001, 1, profile.n_thresholds))
        except ValueError as exc:  # e.g. short sets whose paths never come close
            out["roc_2_3"] = None
            out["roc_2_3_skipped"] = str(exc)
        else:
            out["roc_2_3"] = {k: _num(v) if isinstance(v, float) else v
                              for k, v in roc.summary().items()}
            out["roc_2_3"]["confusion"] = np.asarray(roc.confusion).tolist()
            for f in ROC_FIELDS:
                arrays[f"roc/{f}"] = np.asarray(getattr(roc, f))
            arrays["roc/distances"] = np.asarray(d23, np.float32)
            arrays["roc/pose_distances"] = pose_distance(poses["test2"], poses["test3"])
    pose = np.concatenate([poses[s] for s in names])
    starts = np.cumsum([0] + [len(poses[s]) for s in names])[:-1]
    z_all = [arrays.get(f"z/{s}/{full}") for s in names]
    if all(z is not None for z in z_all):
        x, metric = np.concatenate(z_all), "correlation"
    else:  # a model that only gives distances: the memory reads those of the pooled RSA
        x, metric = all_distances, "precomputed"
    threshold, source = profile.viewcell_threshold, "profile"
    if threshold is None and out.get("roc_2_3"):
        threshold, source = out["roc_2_3"]["best_threshold"], "roc"
    if threshold is None:  # no ROC: the distance that 5 % of all sample pairs fall below
        from multipred.analysis import representation_rdm

        d_all = representation_rdm(x) if metric == "correlation" else x
        off = d_all[~np.eye(len(d_all), dtype=bool)]
        threshold, source = float(np.quantile(off, VIEWCELL_QUANTILE)), "quantile"
    mem = ViewCellMemory(threshold=max(float(threshold), 1e-12), metric=metric,
                         pose_threshold=profile.pose_threshold)
    res = mem.run(x, pose)
    for f in VIEWCELL_FIELDS:
        arrays[f"viewcell/{f}"] = np.asarray(getattr(res, f))
    arrays["viewcell/set_starts"] = starts
    closures = res.cross_set_relocalisations(starts)
    out["viewcells"] = {
        "threshold": float(threshold),
        "threshold_source": source,
        "n_cells": int(res.n_cells),
        "n_relocalisations": int(np.count_nonzero(res.is_relocalisation)),
        "loop_closure_quality": _num(res.loop_closure_quality()),
        "closures": {f"{names[a]}->{names[b]}": int(closures[a, b])
                     for a in range(len(names)) for b in range(len(names))
                     if a != b and closures[a, b]},
        "within_set": {names[a]: int(closures[a, a]) for a in range(len(names))},
    }
    return out


def _num(x):
    x = float(x)
    return x if np.isfinite(x) else None
