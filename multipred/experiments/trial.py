"""``multipred reproduce --suite trial``: the SLAM comparison as a graph of cached stages.

Per seed: the trial data (the ``sim`` training set and the long ``run``), the preprocessing, the
trained models (MultiPredNet, JMVAE-zero, JMVAE-kl) and one stage per comparison row
(:data:`multipred.experiments.slam.ROWS`) that maps the run with RatSLAM over that row's views
and writes its TUM files and metrics. Every stage is cached by key, so an interrupted run
resumes where it stopped. The report gives each row's ATE, RPE, loop-closure precision and
recall and latency, per seed and over the seeds (mean and 95 % t interval).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from multipred.experiments.graph import Stage
from multipred.experiments.profiles import Profile
from multipred.experiments.slam import ROWS

#: bump when a trial stage's output changes meaning
TRIAL_VERSION = 2


def make_trial_data(folder: Path, paths: dict, *, seed: int, scale: float,
                    data_dir: str | None, progress: bool) -> dict:
    """Simulate the trial suite (or copy ``data_dir``'s train and run sets) into ``folder``."""
    from multipred.experiments.stages import load_sets

    if data_dir is not None:
        sets = load_sets(Path(data_dir))
    else:
        from simulation import generate_suite

        sets = generate_suite("trial", seed=seed, scale=scale, progress=progress)
    missing = [s for s in ("train", "run") if s not in sets]
    if missing:
        raise ValueError(f"the trial data needs train and run sets; missing {missing}")
    for name in ("train", "run"):
        sets[name].save(folder / f"{name}.npz")
    return {name: len(sets[name]) for name in ("train", "run")}


def make_slam_row(folder: Path, paths: dict, *, row: str, profile: Profile, seed: int,
                  figures: bool) -> dict:
    """Map the run with one row's views; ``metrics.json``, TUM files (and figures)."""
    from multipred.data import Preprocessor
    from multipred.experiments import slam as S
    from multipred.experiments.models import make_entry
    from multipred.experiments.stages import load_sets

    spec = {r[0]: r for r in ROWS}[row]
    _name, source, model, condition = spec
    sets = load_sets(paths["data"])
    train, run = sets["train"], sets["run"]
    pre = Preprocessor.from_dict(json.loads((paths["preprocess"] / "preprocessor.json")
                                            .read_text()))
    if source == "model":
        entry = make_entry(model, profile, seed, tuple(train.visual.shape[1:]))
        entry.load(paths[f"train-{model}"])
        if model == "multipred":   # as the robot runs it: online, a few updates a whisk
            v = S.online_views(entry.model, pre, train, run, condition)
        else:                      # the JMVAEs' encoders
            v = S.model_views(entry, pre, train, run, condition)
    elif source in ("pixels", "vita"):
        v = S.template_views(source, pre, train, run)
    elif source == "oracle":
        v = S.oracle_views(run)
    else:
        v = {"views": None, "metric": "euclidean", "threshold": 0.0}
    res = S.run_slam(v["views"], run.odometry, metric=v["metric"], threshold=v["threshold"],
                     relative_heading=v.get("relative_heading"))
    metrics = S.slam_metrics(res, run.base_poses, run.odometry)
    extra = {"row": row, "views": source, "model": model, "condition": condition,
             "view_threshold": float(v["threshold"]), "slam_settings": res["settings"]}
    bounds = (-5.0, 5.0, -3.0, 3.0)
    S.write_outputs(folder, run.times, run.base_poses, run.odometry, res, metrics,
                    figures=figures, bounds=bounds, extra=extra)
    return {"ate_slam": round(metrics["slam"]["ate_rmse"], 4),
            "ate_odometry": round(metrics["odometry"]["ate_rmse"], 4)}


def trial_graph(*, profile: Profile, seed: int, models, root: Path, data_dir=None,
                prefix: str = "", progress: bool = True, rows=None) -> list:
    """One seed's trial stages (ids prefixed with ``prefix`` when several seeds share a graph)."""
    from multipred.experiments import slam as S
    from multipred.experiments.models import make_entry
    from multipred.experiments.stages import files_digest, make_preprocess, make_train

    root = str(root)
    if data_dir is not None:
        data_settings = {"source": "files", "digest": files_digest(Path(data_dir))}
    else:
        from simulation import DATA_VERSION

        data_settings = {"source": "simulation", "suite": "trial", "seed": seed,
                         "scale": profile.scale, "simulator": DATA_VERSION}
    sid = (lambda name: f"{prefix}{name}")
    graph = [
        Stage(sid("data"), "data", root, (), data_settings, make_trial_data,
              {"seed": seed, "scale": profile.scale,
               "data_dir": None if data_dir is None else str(data_dir), "progress": progress}),
        Stage(sid("preprocess"), "preprocess", root, (sid("data"),), {"version": 1},
              make_preprocess),
    ]
    # the rows of the chosen models, and every row that needs no trained model
    wanted = [r for r in ROWS if (rows is None or r[0] in rows)
              and (r[2] is None or r[2] in models)]
    needed = [m for m in dict.fromkeys(r[2] for r in wanted if r[2] is not None)]
    for m in needed:
        entry = make_entry(m, profile, seed, (1, 1, 1))
        graph.append(Stage(sid(f"train-{m}"), f"train-{m}", root,
                           (sid("data"), sid("preprocess")), entry.settings(), make_train,
                           {"model": m, "profile": profile, "seed": seed}))
    for name, source, model, condition in wanted:
        inputs = (sid("data"), sid("preprocess"))
        reads: tuple = ()
        if model is not None:
            inputs, reads = (sid(f"train-{model}"),), inputs
        graph.append(Stage(
            sid(f"slam-{name}"), f"slam-{name}", root, inputs,
            {"row": name, "views": source, "model": model, "condition": condition,
             "version": TRIAL_VERSION} | (
                {"oracle": [S.ORACLE_RADIUS, S.ORACLE_HEADING_WEIGHT]} if source == "oracle"
                else {"online": S.ONLINE} if model == "multipred" else {}),
            make_slam_row, {"row": name, "profile": profile, "seed": seed,
                            "figures": name in ("multipred-both", "oracle", "odometry")},
            reads))
    return graph


# ------------------------------------------------------------------------------ report
def row_metrics(results: dict, prefix: str = "") -> dict:
    """``{row: metrics.json}`` of one seed's finished slam stages."""
    out = {}
    for name, *_rest in ROWS:
        r = results.get(f"{prefix}slam-{name}")
        if r is not None:
            out[name] = json.loads((Path(r.path) / "metrics.json").read_text())
    return out


def _fmt(a, digits=3):
    if a["mean"] is None:
        return "n/a"
    if a["ci95"] is None:
        return f"{a['mean']:.{digits}f}"
    lo, hi = a["ci95"]
    return f"{a['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def summarise(per_seed: dict) -> dict:
    """Each row's numbers over the seeds (:func:`multipred.experiments.seeds.across`)."""
    from multipred.experiments.seeds import across

    rows = {}
    for name, *_rest in ROWS:
        ms = [per_seed[s][name] for s in per_seed if name in per_seed[s]]
        if not ms:
            continue
        pick = {
            "ate_rmse": [m["slam"]["ate_rmse"] for m in ms],
            "ate_ratio": [m["slam"]["ate_rmse"] / m["odometry"]["ate_rmse"] for m in ms],
            "rpe_translation": [m["slam"]["rpe"]["translation_rmse"] for m in ms],
            "precision": [m["loop_closures"]["precision"] for m in ms],
            "recall": [m["loop_closures"]["recall"] for m in ms],
            "closures": [m["loop_closures"]["n"] for m in ms],
            "latency_median_ms": [m["latency_ms"]["median"] for m in ms],
        }
        # the range each quantity can take: an interval is clipped to it
        bounds = {"precision": (0.0, 1.0), "recall": (0.0, 1.0)}
        rows[name] = {k: across(v, bounds.get(k, (0.0, math.inf))) for k, v in pick.items()}
        rows[name]["view_threshold"] = [m.get("view_threshold") for m in ms]
    return rows


def write_trial_report(out: Path, per_seed: dict, *, profile: Profile, command=None,
                       total_seconds=None) -> dict:
    """``report.md`` and ``metrics.json`` of the trial comparison over ``per_seed``."""
    out = Path(out)
    rows = summarise(per_seed)
    seeds = sorted(per_seed)
    any_m = next(iter(per_seed[seeds[0]].values()))
    tol = any_m["loop_closures"]
    lines = ["# SLAM field trial: RatSLAM over each front end's views", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [(f"Profile {profile.name!r} (MultiPredNet {profile.pcn['epochs']} epochs, JMVAEs "
              f"{profile.jmvae['epochs']}), data scale {profile.scale}, seeds {seeds}; "
              f"{any_m['n_steps']} whisks in the run (seed {seeds[0]}). ATE: RMSE of the "
              "position error after a rigid SE(2) alignment (m); RPE over "
              f"{any_m['slam']['rpe']['delta']} whisks (translation, m); loop closures "
              f"correct within {tol['distance_tol']} m and {tol['heading_tol']:.2f} rad, "
              f"revisits at least {tol['min_gap']} whisks after the first visit. Mean over "
              "seeds with the 95 % t interval in brackets (one seed: the value). Only the "
              "oracle tells RatSLAM the relative heading of a re-activated view (the true "
              "one); every other row's views carry none."), ""]
    if any_m:
        from multipred.experiments.seeds import across

        oa = across([next(iter(per_seed[s].values()))["odometry"]["ate_rmse"] for s in seeds],
                    (0.0, math.inf))
        lines += [f"What the data holds: the run's odometry alone has an ATE of {_fmt(oa)} m.",
                  ""]
    lines += [("| row | ATE (m) | ATE / odometry | RPE (m) | precision | recall | closures | "
              "SLAM step median (ms) |"), "|---|---|---|---|---|---|---|---|"]
    for name, r in rows.items():
        lines.append(f"| {name} | {_fmt(r['ate_rmse'])} | {_fmt(r['ate_ratio'], 2)} | "
                     f"{_fmt(r['rpe_translation'])} | {_fmt(r['precision'], 2)} | "
                     f"{_fmt(r['recall'], 2)} | {_fmt(r['closures'], 0)} | "
                     f"{_fmt(r['latency_median_ms'], 2)} |")
    lines += ["", ("Targets (measured, never tuned against): MultiPredNet (both senses) at most "
              "half the ATE of odometry alone; touch only still below odometry alone.")]
    for name, want in (("multipred-both", 0.5), ("multipred-tactile", 1.0)):
        r = rows.get(name)
        if r and r["ate_ratio"]["mean"] is not None:
            vals = [v for v in r["ate_ratio"]["values"] if v is not None]
            k = sum(v <= want for v in vals)
            verdict = "met in every seed" if k == len(vals) else \
                f"met in {k} of {len(vals)} seeds"
            lines.append(f"- {name}: ATE / odometry {_fmt(r['ate_ratio'], 2)}: {verdict} "
                         f"(target <= {want})")
    lines.append("")
    (out / "report.md").write_text("\n".join(lines) + "\n")
    metrics = {"suite": "trial", "profile": profile.name, "scale": profile.scale,
               "seeds": seeds, "rows": rows,
               "per_seed": {str(s): per_seed[s] for s in seeds}, "command": command,
               "total_seconds": total_seconds}
    (out / "metrics.json").write_text(json.dumps(metrics, indent=1, default=_nan_safe))
    return metrics


def _nan_safe(o):
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return str(o)


def reproduce_trial(out: Path, profile: Profile, seeds, models, *, data=None, quiet=False,
                    command=None, workers=None, scheduler=None, t_start=None, rows=None):
    """Run the trial comparison for ``seeds`` and write ``out/report.md`` and metrics.

    Each seed's stages live in ``out/stages`` (one seed) or ``out/seed-<S>/stages``.
    """
    import time

    from multipred.experiments.graph import run_serial
    from multipred.experiments.runner import RunResult, prepare_threads

    t_start = time.perf_counter() if t_start is None else t_start
    say = (lambda s: None) if quiet else (lambda s: print(s, flush=True))
    single = len(seeds) == 1
    graph = []
    for s in seeds:
        folder = out if single else out / f"seed-{s}"
        graph += trial_graph(profile=profile, seed=s, models=models,
                             root=(folder / "stages").resolve(),
                             data_dir=None if data is None else Path(data).resolve(),
                             prefix="" if single else f"seed-{s}/", progress=not quiet,
                             rows=rows)
    if workers is None and scheduler is None:
        prepare_threads(models)
        results = run_serial(graph, log=say)
    else:
        from multipred.experiments.dask_engine import run_dask

        results = run_dask(graph, workers=workers, scheduler=scheduler, log=say)
    per_seed = {s: row_metrics(results, "" if single else f"seed-{s}/") for s in seeds}
    metrics = write_trial_report(out, per_seed, profile=profile, command=command,
                                 total_seconds=round(time.perf_counter() - t_start, 3))
    say(f"report: {out / 'report.md'}")
    stages = {sid: {"seconds": r.seconds, "reused": r.reused, "summary": r.summary}
              for sid, r in results.items()}
    return RunResult(out=out, report=out / "report.md", metrics=metrics, stages=stages)
