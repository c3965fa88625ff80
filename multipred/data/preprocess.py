"""Turn a :class:`~multipred.data.Dataset` into model input, one documented transform per kind of
sensor (:mod:`multipred.data.modalities` says which kind each modality is):

* ``image`` (``visual``, ``visual_right``): uint8 -> float in [0, 1], flattened in (H, W, C)
  order, e.g. 45 x 80 x 3 = 10800;
* ``bounded`` (``tactile``): min-max scaled per feature with the minimum and maximum of the
  TRAINING set; test sets get the same scaler unchanged (their values may leave [0, 1]).
  Features that are constant in the training set are mapped to 0;
* ``range`` (``range``): distances clipped to the sensor's measuring range, read from the
  training set's simulator settings (0.04 m to 0.30 m if it does not say), and scaled to [0, 1].
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from multipred._io import load_npz, save_npz
from multipred._kinds import bounded_input, image_input, range_input
from multipred._validation import check_image_shape
from multipred.data.dataset import N_TACTILE, Dataset
from multipred.data.modalities import (
    MODALITIES,
    check_modalities,
    get_modality,
    present,
    range_limits,
)

FORMAT = "multipred.Preprocessor"
FORMAT_VERSION = 2  # 2: one fitted state per modality (files of version 1 load unchanged)


class Preprocessor:
    """The fitted preprocessing of every modality of a training set.

    Parameters
    ----------
    dtype : {"float32", "float64"}
        dtype of the arrays :meth:`transform` returns.
    eye : {"left", "right"}
        Which camera feeds the ``"visual"`` modality.
    modalities : sequence of str, optional
        The modalities to fit; by default every registered default modality the training set
        holds (``visual``, ``tactile`` and, when recorded, ``range``).
    """

    def __init__(self, dtype: str = "float32", eye: str = "left", modalities=None):
        if np.dtype(dtype) not in (np.float32, np.float64):
            raise ValueError(f"dtype must be 'float32' or 'float64', got {dtype!r}")
        if eye not in ("left", "right"):
            raise ValueError(f"eye must be 'left' or 'right', got {eye!r}")
        self.dtype = np.dtype(dtype).name
        self.eye = eye
        self.modalities = (None if modalities is None
                           else check_modalities(modalities, option="modalities"))
        #: name -> fitted state ({"kind": ..., and "shape" or "min" / "max"}), after fit
        self.states_: dict | None = None

    # -- fitted state of the paper's two senses (kept for older callers) --------------------
    @property
    def tactile_min_(self):
        s = (self.states_ or {}).get("tactile")
        return None if s is None else s["min"]

    @property
    def tactile_max_(self):
        s = (self.states_ or {}).get("tactile")
        return None if s is None else s["max"]

    @property
    def image_shape_(self):
        s = (self.states_ or {}).get("visual")
        return None if s is None else s["shape"]

    def fitted_modalities(self) -> list[str]:
        """The modalities this preprocessor was fitted on, in order."""
        self._check_fitted()
        return list(self.states_)

    def _raw(self, dataset: Dataset, name: str):
        field = get_modality(name).field
        if name == "visual" and self.eye == "right":
            field = "visual_right"
        arr = getattr(dataset, field, None)
        if arr is None:
            raise ValueError(f"the data set has no {name!r} modality (Dataset.{field} is None); "
                             f"it has {', '.join(present(dataset)) or 'none'}")
        return arr

    def fit(self, dataset: Dataset) -> Preprocessor:
        """Learn every modality's state (image shape, min/max, sensor range) from ``dataset``."""
        if not isinstance(dataset, Dataset):
            raise ValueError(f"fit needs a Dataset, got {type(dataset).__name__}")
        names = self.modalities or present(dataset, defaults_only=True)
        states = {}
        for name in names:
            raw = self._raw(dataset, name)
            kind = MODALITIES[name].kind
            if kind == "image":
                states[name] = {"kind": kind, "shape": tuple(int(s) for s in raw.shape[1:])}
            elif kind == "bounded":
                t = raw.astype(np.float64)
                states[name] = {"kind": kind, "min": t.min(axis=0), "max": t.max(axis=0)}
            else:
                lo, hi = range_limits(dataset)
                states[name] = {"kind": kind, "min": lo, "max": hi}
        self.states_ = states
        return self

    def _check_fitted(self):
        if self.states_ is None:
            raise ValueError("this Preprocessor is not fitted yet; call fit(training_dataset)")

    def scale_tactile(self, tactile) -> np.ndarray:
        """Apply the training min-max scaler to raw (n, 72) tactile vectors."""
        self._check_fitted()
        if "tactile" not in self.states_:
            raise ValueError("this Preprocessor was not fitted on the 'tactile' modality")
        t = np.asarray(tactile, dtype=np.float64)
        if t.ndim != 2 or t.shape[1] != N_TACTILE:
            raise ValueError(f"tactile must have shape (n, {N_TACTILE}), got {t.shape}")
        return bounded_input(t, self.tactile_min_, self.tactile_max_, self.dtype)

    def transform(self, dataset: Dataset, modalities=None) -> dict[str, np.ndarray]:
        """Model input by modality name: ``visual`` (n, H*W*3) in [0, 1], ``tactile`` (n, 72)
        scaled, ``range`` (n, 9) in [0, 1], ...

        By default every fitted modality that ``dataset`` holds; ``modalities`` asks for some
        by name, and one that was not fitted or that ``dataset`` lacks is refused.
        """
        self._check_fitted()
        if not isinstance(dataset, Dataset):
            raise ValueError(f"transform needs a Dataset, got {type(dataset).__name__}")
        names = [n for n in self.states_ if n == "visual" or getattr(  # visual: always
            dataset, MODALITIES[n].field, None) is not None] if modalities is None \
            else check_modalities(
            modalities, available=list(self.states_), where="the preprocessor",
            option="modalities")
        out = {}
        for name in names:
            state, raw = self.states_[name], self._raw(dataset, name)
            if state["kind"] == "image":
                check_image_shape(raw.shape[1:], state["shape"], "images" if name == "visual"
                                  else name, trained="the preprocessor was fitted on")
                out[name] = image_input(raw, self.dtype)
            elif state["kind"] == "bounded":
                if raw.shape[1:] != state["min"].shape:
                    raise ValueError(f"{name} must have shape (n, {state['min'].shape[0]}), got "
                                     f"{raw.shape}")
                out[name] = bounded_input(raw, state["min"], state["max"], self.dtype)
            else:
                out[name] = range_input(raw, state["min"], state["max"], self.dtype)
        return out

    def fit_transform(self, dataset: Dataset) -> dict[str, np.ndarray]:
        """``fit(dataset).transform(dataset)``."""
        return self.fit(dataset).transform(dataset)

    # -- storage ----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-able description (format, settings, fitted states) for storing with a model."""
        d = {"format": FORMAT, "format_version": FORMAT_VERSION, "dtype": self.dtype,
             "eye": self.eye, "fitted": self.states_ is not None}
        if self.states_ is not None:
            if self.tactile_min_ is not None:
                d["tactile_min"] = [float(v) for v in self.tactile_min_]
                d["tactile_max"] = [float(v) for v in self.tactile_max_]
            if self.image_shape_ is not None:
                d["image_shape"] = list(self.image_shape_)
            d["modalities"] = {n: _state_json(s) for n, s in self.states_.items()}
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Preprocessor:
        """Rebuild a preprocessor from :meth:`to_dict` output (validated; version 1 too)."""
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} description: format is "
                             f"{d.get('format') if isinstance(d, dict) else type(d).__name__!r}")
        if d.get("format_version") not in range(1, FORMAT_VERSION + 1):
            raise ValueError(f"{FORMAT} format_version {d.get('format_version')!r} is not supported")
        pre = cls(dtype=d.get("dtype", "float32"), eye=d.get("eye", "left"))
        if d.get("fitted"):
            raw = d.get("modalities")
            if raw is None:  # version 1: the two senses of the paper
                raw = {"visual": {"kind": "image", "shape": d["image_shape"]},
                       "tactile": {"kind": "bounded", "min": d["tactile_min"],
                                   "max": d["tactile_max"]}}
            if not isinstance(raw, dict) or not raw:
                raise ValueError(f"modalities must be a non-empty dict of fitted states, got "
                                 f"{raw!r}")
            pre.states_ = {get_modality(n).name: _state_from_json(n, s) for n, s in raw.items()}
            pre.modalities = list(pre.states_)
        return pre

    def save(self, path) -> Path:
        """Write the preprocessor to ``path`` (.npz with a JSON header)."""
        header = {"format": FORMAT, "format_version": FORMAT_VERSION,
                  "state": json.loads(json.dumps(self.to_dict()))}
        return save_npz(path, {}, header)

    @classmethod
    def load(cls, path) -> Preprocessor:
        """Read a preprocessor written by :meth:`save`."""
        header, _ = load_npz(path, expected_format=FORMAT, max_version=FORMAT_VERSION)
        return cls.from_dict(header["state"])


def _state_json(s: dict) -> dict:
    if s["kind"] == "image":
        return {"kind": "image", "shape": list(s["shape"])}
    if s["kind"] == "bounded":
        return {"kind": "bounded", "min": [float(v) for v in s["min"]],
                "max": [float(v) for v in s["max"]]}
    return {"kind": "range", "min": float(s["min"]), "max": float(s["max"])}


def _state_from_json(name: str, s) -> dict:
    kind = get_modality(name).kind
    if not isinstance(s, dict) or s.get("kind") != kind:
        raise ValueError(f"the fitted state of {name!r} must be of kind {kind!r}, got {s!r}")
    if kind == "image":
        shape = tuple(int(v) for v in s["shape"])
        if len(shape) != 3 or shape[2] != 3:
            raise ValueError(f"image_shape must be (H, W, 3), got {shape}")
        return {"kind": kind, "shape": shape}
    if kind == "bounded":
        lo, hi = np.asarray(s["min"], np.float64), np.asarray(s["max"], np.float64)
        want = (N_TACTILE,) if name == "tactile" else lo.shape
        if lo.ndim != 1 or lo.shape != want or hi.shape != want or not (
                np.all(np.isfinite(lo)) and np.all(np.isfinite(hi))) or np.any(hi < lo):
            raise ValueError(f"{name}_min/{name}_max must be {want[0] if want else '?'} finite "
                             "values each with max >= min")
        return {"kind": kind, "min": lo, "max": hi}
    lo, hi = float(s["min"]), float(s["max"])
    if not (np.isfinite(lo) and np.isfinite(hi) and 0 <= lo < hi):
        raise ValueError(f"the {name} limits must satisfy 0 <= min < max, got {lo}, {hi}")
    return {"kind": kind, "min": lo, "max": hi}
