"""Train or evaluate one model on one data folder (``multipred train`` / ``multipred evaluate``).

A trained model is a folder: ``entry.json`` (model name, profile, seed, input sizes),
``preprocessor.json`` (fitted on the training set) and the model's own file.
"""

from __future__ import annotations

import hashlib
import json
import shutil
from dataclasses import replace
from pathlib import Path

import numpy as np

from multipred._io import FileFormatError
from multipred._record import read_record, read_trained_folder, write_json, write_record
from multipred.data.dataset import read_sets
from multipred.data.modalities import MODALITIES, check_modalities, layer_sizes, present
from multipred.experiments.models import make_entry
from multipred.experiments.profiles import conditions, get_profile

#: the file each trainable model writes into its folder
MODEL_FILES = {"multipred": "model.npz", "jmvae-zero": "model.pt", "jmvae-kl": "model.pt"}


def _training_fingerprint(model: str, prof, seed: int, train) -> str:
    """Digest of everything a checkpoint's training depends on: model, settings, seed, data."""
    h = hashlib.sha256(json.dumps({"model": model, "profile": prof.to_dict(), "seed": seed},
                                  sort_keys=True, default=str).encode())
    extra = tuple(MODALITIES[n].field for n in prof.modalities if n not in ("visual", "tactile"))
    for m in ("visual", "tactile", "poses") + extra:
        h.update(np.ascontiguousarray(getattr(train, m)).tobytes())
    return h.hexdigest()[:16]


#: training samples (evenly spaced) the amortised first guess is fitted on by default
AMORTISE_SAMPLES = 240


def amortise_subset(n: int, samples: int | None) -> np.ndarray:
    """Indices of ``samples`` evenly spaced samples out of ``n`` (all of them for None)."""
    if samples is None or samples >= n:
        return np.arange(n)
    if samples < 2:
        raise ValueError(f"amortise_samples must be >= 2, got {samples}")
    return np.unique(np.linspace(0, n - 1, samples).round().astype(int))


def train_model(model: str, data, out, *, profile: str = "quick", seed: int = 0,
                epochs: int | None = None, resume: bool = True, amortise: bool = True,
                amortise_samples: int | None = AMORTISE_SAMPLES, modalities=None) -> Path:
    """Fit ``model`` on the training set of ``data`` and save it, with its preprocessor, in ``out``.

    ``modalities`` names the senses to train on (:mod:`multipred.data.modalities`); by default
    every registered default modality the training set holds (``visual``, ``tactile`` and, when
    recorded, ``range``). The layer sizes are the registry's.

    For MultiPredNet, ``amortise`` (default) then fits the amortised first guess that the
    online localiser and the exported runtime start inference from
    (:meth:`MultiPredNet.fit_amortiser`) on ``amortise_samples`` evenly spaced training
    samples (all of them for None), with the profile's inference settings; it is saved in the
    model file. Its cost is one inference of those samples under each drop-out condition.

    With ``resume`` (default) training checkpoints go to ``out/checkpoints/<fingerprint>/``
    every ``CHECKPOINT_EVERY`` epochs, where the fingerprint digests the model, its settings,
    the seed and the training data: running the same command again after an interruption
    continues from the last checkpoint (exactly: the optimiser and random-generator states are
    kept), while any change starts afresh. The checkpoints are deleted once the model is saved.
    """
    from multipred.data import Preprocessor

    prof = get_profile(profile).with_overrides(epochs=epochs)
    sets = read_sets(data)
    train = sets.get("train") or (next(iter(sets.values())) if len(sets) == 1 else None)
    if train is None:
        raise ValueError(f"{data}: no training set (train.npz) among {sorted(sets)}")
    names = choose_modalities(modalities, train, f"the training set of {data}")
    prof = replace(prof, modalities=layer_sizes(names, prof.modalities))
    entry = make_entry(model, prof, seed, train.visual.shape[1:])
    if not entry.trainable:
        raise ValueError(f"model {model!r} has nothing to train; use 'multipred evaluate' directly")
    pre = Preprocessor(modalities=names).fit(train)
    inputs = {m: v for m, v in pre.transform(train).items() if m in prof.modalities}
    out = Path(out)
    rec = read_record(out) if out.is_dir() else None
    if rec is not None and (rec["command"], rec.get("model")) != ("train", model):
        raise ValueError(f"{out} holds the output of 'multipred {rec['command']}' "
                         f"({rec.get('model') or 'not a model'}); train {model!r} into another "
                         "folder")
    out.mkdir(parents=True, exist_ok=True)
    scratch = None
    if resume:
        scratch = out / "checkpoints" / _training_fingerprint(model, prof, seed, train)
        scratch.mkdir(parents=True, exist_ok=True)
    summary = entry.fit(inputs, scratch=scratch)
    if amortise and model == "multipred":
        idx = amortise_subset(len(train), amortise_samples)
        entry.model.fit_amortiser({m: v[idx] for m, v in inputs.items()},
                                  max_iter=prof.pcn["max_iter"], tol=prof.pcn["tol"])
        summary["amortiser_samples"] = int(idx.size)
    entry.save(out)
    if scratch is not None:
        shutil.rmtree(scratch.parent, ignore_errors=True)
    write_json(out / "preprocessor.json", pre.to_dict())
    write_json(out / "entry.json",
               {"model": model, "profile": prof.to_dict(), "seed": seed,
                "image_shape": list(train.visual.shape[1:]), "n_train": len(train),
                "summary": {k: v for k, v in summary.items() if k != "history"}})
    write_record(out, "train", [MODEL_FILES[model], "preprocessor.json", "entry.json"],
                 model=model,
                 seed=seed, data=str(data), data_digest=data_digest(train))
    return out


def choose_modalities(modalities, dataset, where: str) -> list:
    """``modalities`` checked against ``dataset`` (refused by name), or its default ones."""
    if modalities is None:
        return present(dataset, defaults_only=True)
    return check_modalities(modalities, available=present(dataset), where=where)


def data_digest(ds) -> str:
    """Short SHA-256 of a data set's images, tactile vectors and poses."""
    h = hashlib.sha256()
    for m in ("visual", "tactile", "poses"):
        a = np.ascontiguousarray(getattr(ds, m))
        h.update(f"{m}{a.dtype}{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()[:16]


def load_trained(model_dir):
    """The runner entry and preprocessor saved by :func:`train_model`."""
    from multipred.experiments.profiles import Profile

    model_dir = Path(model_dir)
    info, pre = read_trained_folder(model_dir)
    try:
        prof = dict(info["profile"])
        prof["models"] = tuple(prof["models"])
        entry = make_entry(info["model"], Profile(**prof), info["seed"],
                           tuple(info["image_shape"]))
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{model_dir / 'entry.json'}: incomplete or malformed ({exc!r})"
                              ) from exc
    entry.load(model_dir)
    return entry, pre


def evaluate_folder(model_dir, data, *, model: str | None = None, profile: str = "quick",
                    seed: int = 0, modalities=None) -> dict:
    """RSA (every drop-out condition) and reconstruction MSE of a model on every test set of
    ``data``.

    ``model_dir`` is a folder from :func:`train_model`; for the untrained controls
    (``random``, ``templates``) give ``model`` instead and a preprocessor is fitted on the
    data's training set. ``modalities`` are the senses evaluated: by default every modality the
    model was trained on (for a control, the data's default ones; ``templates`` compares
    ``visual`` and ``tactile`` only); the conditions are their non-empty subsets.
    """
    from multipred.data import Preprocessor
    from multipred.experiments.evaluate import evaluate_model

    if model_dir is not None:
        entry, pre = load_trained(model_dir)
        prof = entry.profile
        trained = list(prof.modalities)
        names = trained if modalities is None else check_modalities(
            modalities, available=trained, where=f"the model in {model_dir}")
        sets = read_sets(data)
    else:
        sets = read_sets(data)
        prof = get_profile(profile)
        if "train" not in sets:
            raise ValueError(f"{data}: needs train.npz to fit the preprocessing for {model!r}")
        any_set = next(iter(sets.values()))
        names = choose_modalities(modalities, sets["train"], f"the training set of {data}")
        if model == "templates":
            if modalities is None:
                names = [n for n in names if n in ("visual", "tactile")]
            elif set(names) - {"visual", "tactile"}:
                raise ValueError("--modalities: the templates control compares visual and tactile "
                                 f"only, got {', '.join(names)}")
        prof = replace(prof, modalities=layer_sizes(names, prof.modalities))
        entry = make_entry(model, prof, seed, any_set.visual.shape[1:])
        if entry.trainable:
            raise ValueError(f"model {model!r} must be trained first: 'multipred train'")
        pre = Preprocessor(modalities=names).fit(sets["train"])
    tests = {n: s for n, s in sets.items() if n != "train"} or sets
    notes = data_notes(sets, tests)
    for n, s in tests.items():
        lacking = [m for m in names if m not in present(s)]
        if lacking:
            raise ValueError(f"--data {data}: set {n!r} has no {', '.join(lacking)}, which the "
                             f"evaluation needs (it has {', '.join(present(s))})")
    inputs = {n: pre.transform(s, names) for n, s in tests.items()}
    for n, x in inputs.items():
        if len(next(iter(x.values()))) < 3:
            raise ValueError(f"test set {n!r} has fewer than 3 samples; RSA needs at least 3")
    poses = {n: np.asarray(s.poses, np.float64) for n, s in tests.items()}
    suite = "sim" if {"test2", "test3"} <= set(tests) else "physical"
    metrics, _ = evaluate_model(entry, inputs, poses, prof, suite, modalities=names)
    return {"model": entry.name, "sets": {n: len(s) for n, s in tests.items()},
            "modalities": names, "conditions": list(conditions(names)), "notes": notes,
            **metrics}


def data_notes(sets: dict, tests: dict) -> list[str]:
    """What a reader of the scores must know about the sets: no test sets, mixed origins."""
    notes = []
    if "train" in tests:
        notes.append(f"the data holds no test sets; scoring {', '.join(tests)} instead")
    for key in ("suite", "seed", "scale"):
        seen = {n: s.meta[key] for n, s in sets.items() if key in s.meta}
        if len({json.dumps(v, sort_keys=True) for v in seen.values()}) > 1:
            notes.append(f"the sets come from different {key}s: "
                         + ", ".join(f"{n} {v}" for n, v in seen.items()))
    return notes
