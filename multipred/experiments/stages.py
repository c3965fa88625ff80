"""The stages of ``multipred reproduce`` and the graph that connects them.

Per seed: ``data`` (simulate the suite or read ``--data DIR``), ``preprocess`` (image scaling and
the tactile min-max scaler fitted on the training set), ``train-<model>`` for every trainable
model, ``eval-<model>`` for every model and ``figures``. Each stage function is a pure function
of the folders of the stages it reads and of its settings: it reads its inputs from those
folders, never from the memory of the process that built the graph, so any worker can run it.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np

from multipred._io import save_npz
from multipred.experiments.graph import Stage
from multipred.experiments.models import make_entry
from multipred.experiments.profiles import Profile

#: version of the evaluation's metrics layout (2: the three RSA readings)
EVAL_VERSION = 2
#: version of the data diagnostics (1: contact statistics, raw-feature RSA per set)
DIAGNOSTICS_VERSION = 1
#: version of the figures (3: legible labels, per-set significance line)
FIGURES_VERSION = 3


def files_digest(folder: Path) -> str:
    """A digest of the names and bytes of the data files in ``folder``.

    The files are the folder's own ``.npz`` / ``.mat`` files and those of its sub-folders
    that hold a set of the authors' ``.mat`` layout (as ``multipred simulate --mat`` writes).
    """
    from multipred.data.matlab import is_matlab_set

    folder = Path(folder)
    h = hashlib.sha256()
    places = [folder] + sorted(p for p in folder.iterdir() if p.is_dir() and is_matlab_set(p))
    files = sorted(p for place in places for p in place.iterdir()
                   if p.is_file() and p.suffix in (".npz", ".mat"))
    if not files:
        raise FileNotFoundError(f"{folder}: no .npz or .mat data files found")
    for p in files:
        h.update(p.relative_to(folder).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def load_sets(folder: Path) -> dict:
    """Read the data sets a ``data`` stage (or ``multipred simulate``) left in ``folder``."""
    from multipred.data import load_suite

    return load_suite(folder)


def set_order(name: str):
    """Sort key of data-set names: ``test2`` before ``test10``."""
    digits = "".join(c for c in name if c.isdigit())
    return (int(digits) if digits else 0, name)


def test_names_of(sets: dict) -> list:
    """The test sets' names in order; refuses data without any."""
    names = sorted((n for n in sets if n != "train"), key=set_order)
    if not names:
        raise ValueError("the data has no test sets (test1.npz, test2.npz, ...)")
    return names


def _inputs(pre, ds, prof: Profile) -> dict:
    fitted = pre.fitted_modalities()
    lacking = [m for m in prof.modalities if m not in fitted]
    if lacking:
        raise ValueError(f"the modalities {', '.join(lacking)} are not in the training set "
                         f"{ds.meta.get('set', '')!r} (it has {', '.join(fitted)})")
    return pre.transform(ds, list(prof.modalities))


def _prepared(paths: dict, prof: Profile):
    """Data sets, test names and the preprocessed inputs, from the data and preprocess folders."""
    from multipred.data import Preprocessor

    sets = load_sets(paths["data"])
    names = test_names_of(sets)
    pre = Preprocessor.from_dict(json.loads((paths["preprocess"] / "preprocessor.json")
                                            .read_text()))
    tests = {n: _inputs(pre, sets[n], prof) for n in names}
    poses = {n: np.asarray(sets[n].poses, np.float64) for n in names}
    return sets, names, pre, tests, poses


# ------------------------------------------------------------------------------ stage functions
def make_data(folder: Path, paths: dict, *, suite: str, seed: int, scale: float,
              data_dir: str | None, progress: bool) -> dict:
    """Simulate the suite (or copy ``data_dir``'s sets) into ``folder``."""
    if data_dir is not None:
        sets = load_sets(Path(data_dir))
    else:
        from simulation import generate_suite

        sets = generate_suite(suite, seed=seed, scale=scale, progress=progress)
    if "train" not in sets:
        raise ValueError(f"the data has no training set (found {sorted(sets)})")
    test_names_of(sets)
    for name, ds in sets.items():
        ds.save(folder / f"{name}.npz")
    return {name: len(ds) for name, ds in sets.items()}


def make_preprocess(folder: Path, paths: dict) -> dict:
    """Fit the preprocessor on the training set."""
    from multipred.data import Preprocessor

    train = load_sets(paths["data"])["train"]
    pre = Preprocessor().fit(train)
    (folder / "preprocessor.json").write_text(json.dumps(pre.to_dict(), indent=1))
    return {"n_train": len(train)}


def make_diagnostics(folder: Path, paths: dict, *, profile: Profile, seed: int) -> dict:
    """What the data itself holds, per set: contact statistics and raw-feature RSA."""
    from multipred.experiments.data_report import suite_diagnostics

    sets, _names, pre, _tests, _poses = _prepared(paths, profile)
    diag = suite_diagnostics(sets, pre, alpha=profile.rsa_alpha, seed=seed)
    (folder / "diagnostics.json").write_text(json.dumps(diag, indent=1))
    return {"sets": len(diag)}


def make_train(folder: Path, paths: dict, *, model: str, profile: Profile, seed: int) -> dict:
    """Train ``model`` on the preprocessed training set (resumable from checkpoints)."""
    from multipred.data import Preprocessor

    train = load_sets(paths["data"])["train"]
    pre = Preprocessor.from_dict(json.loads((paths["preprocess"] / "preprocessor.json")
                                            .read_text()))
    entry = make_entry(model, profile, seed, tuple(train.visual.shape[1:]))
    summary = entry.fit(_inputs(pre, train, profile), scratch=folder)
    entry.save(folder)
    return summary


def make_eval(folder: Path, paths: dict, *, model: str, profile: Profile, seed: int,
              suite: str) -> dict:
    """Score ``model`` on every test set: ``metrics.json`` and ``arrays.npz``."""
    from multipred.experiments.evaluate import evaluate_model

    sets, _, _, tests, poses = _prepared(paths, profile)
    entry = make_entry(model, profile, seed, tuple(sets["train"].visual.shape[1:]))
    if entry.trainable:
        entry.load(paths[f"train-{model}"])
    names = list(profile.modalities)
    if model == "templates":  # template matching compares images and whiskers only
        names = [m for m in names if m in ("visual", "tactile")]
    metrics, arrays = evaluate_model(entry, tests, poses, profile, suite, modalities=names)
    save_npz(folder / "arrays.npz", arrays, {"format": "multipred.eval", "format_version": 1})
    (folder / "metrics.json").write_text(json.dumps(metrics, indent=1))
    both = next(iter(metrics["rsa"].values()))["pooled"]  # every modality present
    return {"mean_rho": round(both["mean_rho"], 4),
            "significant": round(both["fraction_significant"], 4)}


def model_metrics(paths: dict, models) -> dict:
    """``{model: metrics}`` read from the evaluation folders in ``paths``."""
    return {m: json.loads((Path(paths[f"eval-{m}"]) / "metrics.json").read_text())
            for m in models}


def make_figures(folder: Path, paths: dict, *, suite: str, profile: Profile, seed: int,
                 data_dir: str | None, models: list) -> dict:
    """Draw the report's figures from the evaluations (``figures/`` and ``figures.json``)."""
    from multipred.experiments.report import build_metrics, write_figures

    sets = load_sets(paths["data"])
    metrics = build_metrics(suite=suite, profile=profile, sets=sets,
                            test_names=test_names_of(sets), metrics=model_metrics(paths, models),
                            stages={}, seed=seed, data=data_dir)
    captions = write_figures(folder, metrics, sets,
                             {m: paths[f"eval-{m}"] for m in models})
    return {"figures": len(captions)}


# ------------------------------------------------------------------------------ the graph
def seed_graph(*, suite: str, profile: Profile, seed: int, models, root: Path,
               data_dir: str | None = None, prefix: str = "", progress: bool = True) -> list:
    """The stages of one seed's complete run, with stage folders under ``root``.

    ``prefix`` makes the ids unique when several seeds share a graph (``"seed-1/"``).
    """
    from multipred.experiments.models import make_entry as _entry

    root = str(root)
    if data_dir is not None:
        data_settings = {"source": "files", "digest": files_digest(Path(data_dir))}
    else:
        from simulation import DATA_VERSION

        data_settings = {"source": "simulation", "suite": suite, "seed": seed,
                         "scale": profile.scale, "simulator": DATA_VERSION}
    data_dir = None if data_dir is None else str(data_dir)
    sid = (lambda name: f"{prefix}{name}")
    graph = [
        Stage(sid("data"), "data", root, (), data_settings, make_data,
              {"suite": suite, "seed": seed, "scale": profile.scale, "data_dir": data_dir,
               "progress": progress}),
        Stage(sid("preprocess"), "preprocess", root, (sid("data"),), {"version": 1},
              make_preprocess),
        Stage(sid("diagnostics"), "diagnostics", root, (sid("data"), sid("preprocess")),
              {"version": DIAGNOSTICS_VERSION, "rsa_alpha": profile.rsa_alpha}, make_diagnostics,
              {"profile": profile, "seed": seed}),
    ]
    analysis = {k: getattr(profile, k) for k in ("rsa_alpha", "pose_threshold", "n_thresholds",
                                                 "viewcell_threshold")}
    for name in models:
        entry = _entry(name, profile, seed, (1, 1, 1))
        upstream = (sid("data"), sid("preprocess"))
        reads: tuple = ()
        if entry.trainable:
            graph.append(Stage(sid(f"train-{name}"), f"train-{name}", root, upstream,
                               entry.settings(), make_train,
                               {"model": name, "profile": profile, "seed": seed}))
            upstream, reads = (sid(f"train-{name}"),), upstream
        graph.append(Stage(
            sid(f"eval-{name}"), f"eval-{name}", root, upstream,
            {"model": name, "inference": entry.eval_settings(), "suite": suite,
             "analysis": analysis, "version": EVAL_VERSION},
            make_eval, {"model": name, "profile": profile, "seed": seed, "suite": suite},
            reads))
    graph.append(Stage(
        sid("figures"), "figures", root, (sid("data"),) + tuple(sid(f"eval-{m}") for m in models),
        {"version": FIGURES_VERSION, "suite": suite}, make_figures,
        {"suite": suite, "profile": profile, "seed": seed, "data_dir": data_dir,
         "models": list(models)}))
    return graph
