"""``multipred reproduce``: the paper's experiments as resumable, hash-keyed stages.

Stages, in order: ``data`` (simulate the suite or read ``--data DIR``), ``preprocess`` (image
scaling and the tactile min-max scaler fitted on the training set), ``train-<model>`` for every
trainable model, ``eval-<model>`` for every model, and ``report``. Each stage's artefacts live in
``OUT/stages/<stage>-<key>/``; see :mod:`multipred.experiments.cache` for how keys make the run
resumable.
"""

from __future__ import annotations

import hashlib
import json
import logging
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from multipred._io import save_npz
from multipred.experiments.cache import StageCache
from multipred.experiments.models import MODEL_NAMES, make_entry
from multipred.experiments.profiles import SUITES, Profile, get_profile

log = logging.getLogger(__name__)


@dataclass
class RunResult:
    """Where a reproduction wrote its report, its metrics and how long each stage took."""

    out: Path
    report: Path
    metrics: dict
    stages: dict


def _files_digest(folder: Path) -> str:
    h = hashlib.sha256()
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix in (".npz", ".mat"))
    if not files:
        raise FileNotFoundError(f"{folder}: no .npz or .mat data files found")
    for p in files:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def load_sets(folder: Path) -> dict:
    """Read the data sets a ``data`` stage (or ``multipred simulate``) left in ``folder``."""
    from multipred.data import load_suite

    return load_suite(folder)


def reproduce(suite: str = "sim", profile: str | Profile = "quick", out="runs/quick", *,
              seed: int = 0, data: str | Path | None = None, models=None,
              scale: float | None = None, epochs: int | None = None,
              quiet: bool = False, command: str | None = None) -> RunResult:
    """Run the paper's experiments end to end and write ``out/report.md``.

    Parameters
    ----------
    suite : {"sim", "physical"}
        Which data suite to generate (ignored when ``data`` is given, except for the
        suite-specific analyses: view cells and ROC need the ``sim`` suite's six test sets).
    profile : {"quick", "paper"} or Profile
    out : path
        Output folder; stage artefacts go to ``out/stages``.
    seed : int
        Seed of data generation and of every model.
    data : path, optional
        Folder of existing data sets (``train.npz``, ``test1.npz``, ... or the authors' .mat
        layout) to use instead of simulating.
    models : list of str, optional
        Subset of the models to run (default: all of the profile's).
    scale, epochs : optional
        Override the profile's data scale and the training epochs of every model.
    quiet : bool
        No progress bars and no per-stage lines.
    command : str, optional
        The command line that started the run, recorded in the report (``multipred
        reproduce`` passes its own).
    """
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; choose one of {list(SUITES)}")
    prof = get_profile(profile) if isinstance(profile, str) else profile
    prof = prof.with_overrides(scale=scale, epochs=epochs)
    models = list(prof.models if models is None else models)
    for m in models:
        if m not in MODEL_NAMES:
            raise ValueError(f"unknown model {m!r}; choose from {list(MODEL_NAMES)}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    say = (lambda s: None) if quiet else (lambda s: print(s, flush=True))
    cache = StageCache(out / "stages", log=say)
    show = not quiet
    t_start = time.perf_counter()

    # 1. data -----------------------------------------------------------------------------
    if data is not None:
        data = Path(data)
        if not data.is_dir():
            raise FileNotFoundError(f"--data {data}: no such folder")
        data_settings = {"source": "files", "digest": _files_digest(data)}
    else:
        from simulation import DATA_VERSION

        data_settings = {"source": "simulation", "suite": suite, "seed": seed,
                         "scale": prof.scale, "simulator": DATA_VERSION}

    def make_data(folder: Path):
        if data is not None:
            sets = load_sets(data)
        else:
            from simulation import generate_suite

            sets = generate_suite(suite, seed=seed, scale=prof.scale, progress=show)
        if "train" not in sets:
            raise ValueError(f"the data has no training set (found {sorted(sets)})")
        for name, ds in sets.items():
            ds.save(folder / f"{name}.npz")
        return {name: len(ds) for name, ds in sets.items()}

    r_data = cache.run("data", data_settings, make_data)
    sets = load_sets(r_data.path)
    test_names = sorted((n for n in sets if n != "train"), key=_set_order)
    if not test_names:
        raise ValueError("the data has no test sets (test1.npz, test2.npz, ...)")
    image_shape = tuple(sets["train"].visual.shape[1:])

    # 2. preprocessing --------------------------------------------------------------------
    def make_pre(folder: Path):
        from multipred.data import Preprocessor

        pre = Preprocessor().fit(sets["train"])
        (folder / "preprocessor.json").write_text(json.dumps(pre.to_dict(), indent=1))
        return {"n_train": len(sets["train"])}

    r_pre = cache.run("preprocess", {"version": 1}, make_pre, depends=("data",))
    from multipred.data import Preprocessor

    pre = Preprocessor.from_dict(json.loads((r_pre.path / "preprocessor.json").read_text()))
    train_inputs = _inputs(pre, sets["train"], prof)
    tests = {n: _inputs(pre, sets[n], prof) for n in test_names}
    poses = {n: np.asarray(sets[n].poses, np.float64) for n in test_names}
    from multipred.experiments.data_report import suite_diagnostics

    data_diagnostics = suite_diagnostics(sets, pre, alpha=prof.rsa_alpha, seed=seed)

    # 3. models and 4. evaluation -----------------------------------------------------------
    from multipred.experiments.evaluate import evaluate_model

    all_metrics: dict = {}
    for name in models:
        entry = make_entry(name, prof, seed, image_shape)
        deps = ("data", "preprocess")
        if entry.trainable:
            def make_model(folder: Path, entry=entry):
                summary = entry.fit(train_inputs, scratch=folder)
                entry.save(folder)
                return summary

            r_model = cache.run(f"train-{name}", entry.settings(), make_model, depends=deps)
            entry.load(r_model.path)
            deps = (f"train-{name}",)

        def make_eval(folder: Path, entry=entry):
            metrics, arrays = evaluate_model(entry, tests, poses, prof, suite)
            save_npz(folder / "arrays.npz", arrays, {"format": "multipred.eval",
                                                     "format_version": 1})
            (folder / "metrics.json").write_text(json.dumps(metrics, indent=1))
            both = metrics["rsa"]["both"]["pooled"]
            return {"mean_rho": round(both["mean_rho"], 4),
                    "significant": round(both["fraction_significant"], 4)}

        eval_settings = {"model": name, "inference": entry.eval_settings(), "suite": suite,
                         "analysis": {k: getattr(prof, k) for k in
                                      ("rsa_alpha", "pose_threshold", "n_thresholds",
                                       "viewcell_threshold")},
                         "version": 1}
        r_eval = cache.run(f"eval-{name}", eval_settings, make_eval, depends=deps)
        all_metrics[name] = json.loads((r_eval.path / "metrics.json").read_text())

    # 5. figures (a stage: drawing is the slow part) and 6. the report itself --------------
    from multipred.experiments.report import build_metrics, write_figures, write_report

    eval_dirs = {m: cache.results[f"eval-{m}"].path for m in models}

    def base_metrics(stage_results):
        return build_metrics(suite=suite, profile=prof, sets=sets, test_names=test_names,
                             metrics=all_metrics, stages=stage_results, seed=seed, data=data,
                             command=command, data_diagnostics=data_diagnostics)

    def make_figures(folder: Path):
        captions = write_figures(folder, base_metrics(cache.results), sets, eval_dirs)
        return {"figures": len(captions)}

    r_fig = cache.run("figures", {"version": 2, "suite": suite},
                      make_figures, depends=("data",) + tuple(f"eval-{m}" for m in models))
    dest = out / "figures"
    shutil.rmtree(dest, ignore_errors=True)
    shutil.copytree(r_fig.path / "figures", dest)
    total = time.perf_counter() - t_start
    metrics = base_metrics(cache.results)
    metrics["total_seconds"] = round(total, 3)
    write_report(out, metrics, r_fig.path / "figures.json")
    say(f"report: {out / 'report.md'} (total {total:.1f} s)")
    return RunResult(out=out, report=out / "report.md", metrics=metrics, stages=metrics["stages"])


def _inputs(pre, ds, prof: Profile) -> dict:
    x = pre.transform(ds)
    return {m: x[m] for m in prof.modalities}


def _set_order(name: str):
    digits = "".join(c for c in name if c.isdigit())
    return (int(digits) if digits else 0, name)
