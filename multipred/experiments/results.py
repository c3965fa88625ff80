"""Read what ``multipred reproduce`` left in its output folder (for notebooks and scripts)."""

from __future__ import annotations

import json
import os
from functools import cached_property
from pathlib import Path

from multipred._io import load_npz
from multipred.experiments.cache import MARKER


class RunResults:
    """The artefacts of one reproduction folder.

    Parameters
    ----------
    out : path
        The ``--out`` folder of ``multipred reproduce``.

    Attributes
    ----------
    metrics : dict
        The contents of ``metrics.json`` (every number of the report).
    """

    def __init__(self, out):
        self.out = Path(out)
        if not (self.out / "metrics.json").exists():
            raise FileNotFoundError(f"{self.out}: no metrics.json; run 'multipred reproduce "
                                    f"--out {self.out}' first")
        self.metrics = json.loads((self.out / "metrics.json").read_text())

    def _stage(self, name: str) -> Path:
        if not (self.out / "stages").is_dir():
            raise FileNotFoundError(
                f"{self.out}: no stage cache here, so no {name!r} arrays or models: a seed that "
                f"'multipred combine' copied keeps only its report, metrics and figures; read the "
                f"run it came from ({self.metrics.get('run', {}).get('command', 'its own --out')}), "
                f"or combine with --link")
        found = [p for p in (self.out / "stages").glob(f"{name}-*") if (p / MARKER).exists()]
        if not found:
            raise FileNotFoundError(f"{self.out}: no finished stage {name!r}")
        return max(found, key=lambda p: (p / MARKER).stat().st_mtime)

    @property
    def seeds(self) -> list[int] | None:
        """The seeds of a run over several seeds (``--seeds``), else ``None``."""
        return self.metrics.get("seeds")

    def seed(self, s: int) -> RunResults:
        """The complete run of seed ``s`` inside a run over several seeds."""
        if not self.seeds or s not in self.seeds:
            raise ValueError(f"{self.out}: seed {s!r} is not one of this run's seeds "
                             f"({self.seeds})")
        return RunResults(self.out / f"seed-{s}")

    @property
    def models(self) -> list[str]:
        if "models" not in self.metrics and self.seeds:
            return list(self.metrics["across_seeds"]["models"])
        return list(self.metrics["models"])

    @property
    def test_sets(self) -> list[str]:
        return list(self.metrics["test_sets"])

    @cached_property
    def sets(self) -> dict:
        """Every data set of the run, as :class:`multipred.data.Dataset`."""
        from multipred.data import load_suite

        return load_suite(self._stage("data"))

    def arrays(self, model: str) -> dict:
        """The evaluation arrays of ``model``: keys like ``"z/test1/both"``, ``"rho/test1/visual"``,
        ``"mse/test1/tactile/visual"``, ``"rdm/test1/both"``, ``"roc/tpr"``, ``"viewcell/cell"``."""
        _, arrays = load_npz(self._stage(f"eval-{model}") / "arrays.npz",
                             expected_format="multipred.eval", max_version=1)
        return arrays

    def figure_inputs(self):
        """What :mod:`multipred.experiments.figures` draws from (every model's arrays)."""
        from multipred.experiments.figures import FigureInputs

        return FigureInputs(metrics=self.metrics, sets=self.sets,
                            arrays={m: self.arrays(m) for m in self.models})

    def figure(self, name: str, **kwargs):
        """One of the report's figures by name (see ``figures.FIGURES``): ``(Figure, caption)``."""
        from multipred.experiments.figures import FIGURES

        if name not in FIGURES:
            raise ValueError(f"unknown figure {name!r}; choose from {sorted(FIGURES)}")
        return FIGURES[name](self.figure_inputs(), **kwargs)

    def stage_summary(self, name: str) -> dict:
        """The summary a stage stored in its marker (e.g. ``"train-multipred"``: its history)."""
        return json.loads((self._stage(name) / MARKER).read_text()).get("summary", {})

    def trained_model(self, model: str):
        """The runner entry of a trained model (``.model`` is the MultiPredNet / JMVAE object)."""
        from multipred.experiments.models import make_entry
        from multipred.experiments.profiles import Profile

        prof = dict(self.metrics["settings"])
        prof["models"] = tuple(prof["models"])
        shape = self.sets["train"].visual.shape[1:]
        entry = make_entry(model, Profile(**prof), self.metrics["run"]["seed"], shape)
        if entry.trainable:
            entry.load(self._stage(f"train-{model}"))
        return entry


def notebook_run(out=None, *, suite: str = "sim", scale: float | None = None,
                 epochs: int | None = None, quiet: bool = True) -> RunResults:
    """The quick-profile run that the notebooks share: computed by the first notebook that asks,
    reused (from its stage cache) by the others.

    The folder defaults to ``runs/notebooks`` in the current folder's parent (the checkout when
    a notebook runs from ``notebooks/``) or ``$MULTIPRED_NOTEBOOK_RUN``; ``scale`` and ``epochs``
    default to ``$MULTIPRED_NOTEBOOK_SCALE`` (0.05) and ``$MULTIPRED_NOTEBOOK_EPOCHS`` (4), small
    enough for the test suite. Use ``scale=0.1, epochs=10`` for the full quick profile.
    """
    from multipred.experiments.runner import reproduce

    if out is None:
        out = os.environ.get("MULTIPRED_NOTEBOOK_RUN") or (Path.cwd().parent / "runs" / "notebooks")
    scale = float(os.environ.get("MULTIPRED_NOTEBOOK_SCALE", "0.05")) if scale is None else scale
    epochs = int(os.environ.get("MULTIPRED_NOTEBOOK_EPOCHS", "4")) if epochs is None else epochs
    reproduce(suite, "quick", out, scale=scale, epochs=epochs, quiet=quiet)
    return RunResults(out)
