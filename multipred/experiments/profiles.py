"""Experiment profiles: the paper's settings (``paper``) and a reduced first-contact run (``quick``).

A profile is plain data (JSON-able), so its fields enter the stage keys of the resumable runner
and a changed setting reruns exactly the stages that depend on it.
"""

from __future__ import annotations

import copy
from dataclasses import asdict, dataclass, field, replace
from itertools import combinations

SUITES = ("sim", "physical", "trial")
#: the drop-out conditions of the paper's two senses (see :func:`conditions`)
CONDITIONS = ("both", "visual", "tactile")
#: the name the paper's full two-sense condition keeps
BOTH = "both"


def conditions(modalities) -> tuple:
    """The drop-out conditions of a model trained on ``modalities``: every non-empty subset.

    A subset is named by its members joined with ``+`` in the model's order, largest subsets
    first (the full set first, single modalities last); for the paper's ``visual`` + ``tactile``
    the full set keeps its name ``"both"``, so the conditions are ``("both", "visual",
    "tactile")``. Three modalities give 7 conditions, M give ``2**M - 1``.
    """
    names = list(modalities)
    if not names or len(set(names)) != len(names) or any(
            not isinstance(n, str) or "+" in n or n == BOTH for n in names):
        raise ValueError(f"modalities must be distinct names without '+', got {names}")
    out = ["+".join(c) for k in range(len(names), 0, -1) for c in combinations(names, k)]
    if names == ["visual", "tactile"]:
        out[0] = BOTH
    return tuple(out)


def condition_members(condition: str, modalities) -> list:
    """The modalities present under ``condition`` (a name from :func:`conditions`)."""
    names = list(modalities)
    if condition == BOTH:
        return names
    members = condition.split("+")
    unknown = [m for m in members if m not in names]
    if unknown or len(set(members)) != len(members):
        raise ValueError(f"condition {condition!r} names no subset of the modalities {names}")
    return members


def full_condition(modalities) -> str:
    """The condition with every modality present (``"both"`` for the paper's two senses)."""
    return conditions(modalities)[0]


def present_conditions(models: dict) -> tuple:
    """The conditions found in the ``"rsa"`` metrics of ``models`` (name -> metrics), in the
    order they first appear; ``("both", "visual", "tactile")`` for the paper's runs."""
    seen: dict = {}
    for mm in models.values():
        for c in (mm or {}).get("rsa") or {}:
            seen.setdefault(c, None)
    return tuple(seen)


@dataclass(frozen=True)
class Profile:
    """Every setting of one reproduction run.

    Attributes
    ----------
    name : str
    scale : float
        Fraction of the paper's sample counts generated for each data set.
    modalities : dict
        Layer sizes per modality, input side first (docs/protocol.md).
    latent : int
        Size of every model's joint representation (100 in the paper).
    pcn : dict
        MultiPredNet training and inference settings (epochs, batch_size, inference_steps,
        shuffle, max_iter, tol).
    jmvae : dict
        JMVAE training settings shared by both kinds (epochs, batch_size, alpha, ...).
    models : tuple of str
        The models to train and evaluate.
    rsa_alpha : float
        Significance level of the per-sample RSA test (0.001 in the paper).
    pose_threshold : float
        Pose distance below which a match is a true place match (0.2 in the paper).
    n_thresholds : int
        Representation thresholds swept from 0.001 to 1 for the ROC (1000 in the paper).
    viewcell_threshold : float or None
        View-cell novelty threshold; ``None`` uses the ROC's best threshold of the same model.
    """

    name: str
    scale: float
    modalities: dict = field(default_factory=lambda: {"visual": [1000, 300], "tactile": [50, 20]})
    latent: int = 100
    pcn: dict = field(default_factory=dict)
    jmvae: dict = field(default_factory=dict)
    models: tuple = ("multipred", "jmvae-zero", "jmvae-kl", "random", "templates")
    rsa_alpha: float = 0.001
    pose_threshold: float = 0.2
    n_thresholds: int = 1000
    viewcell_threshold: float | None = None

    def to_dict(self) -> dict:
        d = asdict(self)
        d["models"] = list(self.models)
        return d

    def with_overrides(self, *, scale: float | None = None, epochs: int | None = None) -> Profile:
        """A copy with the data scale and/or the training epochs of every model replaced."""
        p = self
        if scale is not None:
            p = replace(p, scale=float(scale))
        if epochs is not None:
            pcn, jm = copy.deepcopy(p.pcn), copy.deepcopy(p.jmvae)
            pcn["epochs"] = jm["epochs"] = int(epochs)
            p = replace(p, pcn=pcn, jmvae=jm)
        return p


PAPER = Profile(
    name="paper",
    scale=1.0,
    pcn={"epochs": 200, "batch_size": 10, "inference_steps": 20, "shuffle": True,
         "max_iter": 500, "tol": "reference"},
    jmvae={"epochs": 200, "batch_size": 10, "alpha": 0.1, "warmup_epochs": 10},
)

QUICK = Profile(
    name="quick",
    scale=0.1,
    pcn={"epochs": 10, "batch_size": 10, "inference_steps": 20, "shuffle": True,
         "max_iter": 100, "tol": "reference"},
    jmvae={"epochs": 10, "batch_size": 10, "alpha": 0.1, "warmup_epochs": 2},
)

PROFILES = {"paper": PAPER, "quick": QUICK}


def get_profile(name: str) -> Profile:
    """The profile called ``name`` (``"quick"`` or ``"paper"``)."""
    try:
        return PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; choose one of {sorted(PROFILES)}") from None
