"""Sensor drop-out scoring: reconstruction errors and place recognition per input condition.

Drop-out follows the project convention: a condition is the sub-dict of the modalities that are
given; a missing modality is simply left out of the dict handed to the model's callables. This
module never imports a model: it takes the model's ``transform`` (and optionally
``reconstruct``) as plain callables.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from multipred._validation import check_array, check_data
from multipred.analysis._common import check_poses, check_same_length
from multipred.analysis.rdm import pose_rdm, representation_rdm
from multipred.analysis.rsa import RSAResult, rsa


def per_sample_mse(x, x_hat, *, name: str = "x") -> np.ndarray:
    """Mean squared error of each row: ``mean((x - x_hat)^2, axis=1)`` (float64).

    Parameters
    ----------
    x, x_hat : array_like, shape (n, d)
        Ground truth and reconstruction (images may be flattened to ``(n, h*w*c)``).
    name : str
        Used in messages.

    Returns
    -------
    ndarray, shape (n,)
    """
    x = check_array(x, name, dtype=np.float64)
    x_hat = check_array(x_hat, f"reconstruction of {name}", dtype=np.float64)
    if x.ndim > 2:
        x = x.reshape(x.shape[0], -1)
    if x_hat.ndim > 2:
        x_hat = x_hat.reshape(x_hat.shape[0], -1)
    if x.ndim != 2 or x.shape != x_hat.shape:
        raise ValueError(f"{name} and its reconstruction must have the same (n, d) shape, got "
                         f"{x.shape} and {x_hat.shape}")
    return np.mean((x - x_hat) ** 2, axis=1)


def reconstruction_mse(data, reconstruction) -> dict[str, np.ndarray]:
    """Per-sample MSE of every modality present in both dicts.

    Parameters
    ----------
    data : dict
        ``{name: (n, d) array}`` ground truth.
    reconstruction : dict
        ``{name: (n, d) array}`` a model's reconstructions.

    Returns
    -------
    dict
        ``{name: (n,) per-sample MSE}``, in the order of ``data``.
    """
    data = check_data(data, name="data")
    reconstruction = check_data(reconstruction, name="reconstruction")
    common = [k for k in data if k in reconstruction]
    if not common:
        raise ValueError(f"reconstruction has no modality of data: data has {list(data)}, "
                         f"reconstruction has {list(reconstruction)}")
    return {k: per_sample_mse(data[k], reconstruction[k], name=f"data[{k!r}]") for k in common}


def mean_mse(mse: Mapping[str, np.ndarray]) -> dict[str, float]:
    """Mean over samples of each entry of a :func:`reconstruction_mse` result."""
    return {k: float(np.mean(v)) for k, v in mse.items()}


def dropout_conditions(modalities) -> dict[str, tuple[str, ...]]:
    """The paper's input conditions: all modalities, then each modality alone.

    Parameters
    ----------
    modalities : sequence of str

    Returns
    -------
    dict
        ``{"both": (all names), "<name>": (name,), ...}``; with other than two modalities the
        first key is ``"all"`` instead of ``"both"``.
    """
    names = tuple(modalities)
    if not names:
        raise ValueError("modalities must name at least one modality")
    out = {("both" if len(names) == 2 else "all"): names}
    if len(names) > 1:
        out.update({m: (m,) for m in names})
    return out


@dataclass
class ConditionScore:
    """Scores of one input condition.

    Attributes
    ----------
    given : tuple of str
        The modalities handed to the model.
    representation : ndarray, shape (n, k)
        What ``transform`` returned.
    rsa : RSAResult
        Rowwise RSA of the representation RDM against the pose RDM.
    mse : dict
        ``{name: (n,) per-sample MSE}`` of the reconstructions (empty without ``reconstruct``).
    """

    given: tuple[str, ...]
    representation: np.ndarray = field(repr=False)
    rsa: RSAResult = field(repr=False)
    mse: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def mean_mse(self) -> dict[str, float]:
        return mean_mse(self.mse)


@dataclass
class DropoutScores:
    """Outcome of :func:`score_dropout`: one :class:`ConditionScore` per condition."""

    conditions: dict[str, ConditionScore]

    def __getitem__(self, key: str) -> ConditionScore:
        return self.conditions[key]

    def summary(self) -> dict[str, dict]:
        """``{condition: {"mean_rho", "fraction_significant", "mse_<name>"...}}``."""
        out = {}
        for key, c in self.conditions.items():
            row = {"given": list(c.given), "mean_rho": c.rsa.mean_rho,
                   "fraction_significant": c.rsa.fraction_significant}
            row.update({f"mse_{k}": v for k, v in c.mean_mse.items()})
            out[key] = row
        return out


def score_dropout(transform: Callable, data, poses, *, reconstruct: Callable | None = None,
                  conditions: Mapping[str, tuple[str, ...]] | None = None,
                  alpha: float = 0.001, metric: str = "correlation", rot_scale: float = 0.3,
                  trans_scale: float = 1.0, n_boot: int = 1000, seed=0) -> DropoutScores:
    """Score a model under the paper's sensor drop-out conditions.

    For each condition the model's ``transform`` receives the sub-dict of the given modalities;
    the returned representations go through :func:`representation_rdm` and a rowwise
    :func:`rsa` against the pose RDM. With ``reconstruct``, its output (a dict holding every
    modality, the missing ones inferred) is compared with the full ``data``.

    Parameters
    ----------
    transform : callable
        ``transform(data_subset) -> (n, k) array``.
    data : dict
        ``{name: (n, d) array}``, every modality.
    poses : array_like, shape (n, 3)
    reconstruct : callable, optional
        ``reconstruct(data_subset) -> {name: (n, d) array}``.
    conditions : dict, optional
        ``{label: modality names given}``; default :func:`dropout_conditions` of ``data``.
    alpha, metric, rot_scale, trans_scale, n_boot, seed
        Passed to :func:`rsa`, :func:`representation_rdm` and :func:`pose_rdm`.

    Returns
    -------
    DropoutScores
    """
    if not callable(transform):
        raise TypeError(f"transform must be callable, got {type(transform).__name__}")
    if reconstruct is not None and not callable(reconstruct):
        raise TypeError(f"reconstruct must be callable, got {type(reconstruct).__name__}")
    data = check_data(data, name="data", min_samples=3)
    n = next(iter(data.values())).shape[0]
    poses = check_poses(poses, "poses")
    if poses.shape[0] != n:
        raise ValueError(f"data and poses must have the same number of samples, got {n} and "
                         f"{poses.shape[0]}")
    conds = dropout_conditions(list(data)) if conditions is None else dict(conditions)
    for key, given in conds.items():
        missing = [m for m in given if m not in data]
        if not given or missing:
            raise ValueError(f"condition {key!r} must name modalities of data {list(data)}, "
                             f"got {list(given)}")
    P = pose_rdm(poses, rot_scale=rot_scale, trans_scale=trans_scale)
    out = {}
    for key, given in conds.items():
        subset = {m: data[m] for m in given}
        Z = check_array(transform(subset), f"transform output for condition {key!r}", ndim=2)
        check_same_length(Z, poses, f"transform output for condition {key!r}", "poses")
        res = rsa(representation_rdm(Z, metric=metric), P, alpha=alpha, n_boot=n_boot, seed=seed)
        mse = {}
        if reconstruct is not None:
            rec = reconstruct(subset)
            if not isinstance(rec, Mapping):
                raise ValueError(f"reconstruct must return a dict {{name: (n, d) array}}, got "
                                 f"{type(rec).__name__} for condition {key!r}")
            mse = reconstruction_mse(data, rec)
        out[key] = ConditionScore(tuple(given), Z, res, mse)
    return DropoutScores(out)
