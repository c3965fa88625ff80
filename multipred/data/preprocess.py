"""Turn a :class:`~multipred.data.Dataset` into model input, as the authors did.

* images: uint8 -> float in [0, 1], flattened in (H, W, C) order, e.g. 45 x 80 x 3 = 10800;
* tactile: min-max scaled per feature with the minimum and maximum of the TRAINING set; test sets
  get the same scaler unchanged (their values may leave [0, 1]). Features that are constant in
  the training set are mapped to 0.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from multipred._io import load_npz, save_npz
from multipred._validation import check_image_shape
from multipred.data.dataset import N_TACTILE, Dataset

FORMAT = "multipred.Preprocessor"
FORMAT_VERSION = 1


class Preprocessor:
    """Image scaling and the training-set tactile min-max scaler.

    Parameters
    ----------
    dtype : {"float32", "float64"}
        dtype of the arrays :meth:`transform` returns.
    eye : {"left", "right"}
        Which camera feeds the ``"visual"`` modality.
    """

    def __init__(self, dtype: str = "float32", eye: str = "left"):
        if np.dtype(dtype) not in (np.float32, np.float64):
            raise ValueError(f"dtype must be 'float32' or 'float64', got {dtype!r}")
        if eye not in ("left", "right"):
            raise ValueError(f"eye must be 'left' or 'right', got {eye!r}")
        self.dtype = np.dtype(dtype).name
        self.eye = eye
        self.tactile_min_: np.ndarray | None = None
        self.tactile_max_: np.ndarray | None = None
        self.image_shape_: tuple[int, int, int] | None = None

    def _images(self, dataset: Dataset) -> np.ndarray:
        images = dataset.visual if self.eye == "left" else dataset.visual_right
        if images is None:
            raise ValueError("this dataset has no right-eye images (visual_right is None)")
        return images

    def fit(self, dataset: Dataset) -> Preprocessor:
        """Learn the tactile min/max (and the image shape) from the training ``dataset``."""
        if not isinstance(dataset, Dataset):
            raise ValueError(f"fit needs a Dataset, got {type(dataset).__name__}")
        t = dataset.tactile.astype(np.float64)
        self.tactile_min_ = t.min(axis=0)
        self.tactile_max_ = t.max(axis=0)
        self.image_shape_ = tuple(self._images(dataset).shape[1:])
        return self

    def _check_fitted(self):
        if self.tactile_min_ is None:
            raise ValueError("this Preprocessor is not fitted yet; call fit(training_dataset)")

    def scale_tactile(self, tactile) -> np.ndarray:
        """Apply the training min-max scaler to raw (n, 72) tactile vectors."""
        self._check_fitted()
        t = np.asarray(tactile, dtype=np.float64)
        if t.ndim != 2 or t.shape[1] != N_TACTILE:
            raise ValueError(f"tactile must have shape (n, {N_TACTILE}), got {t.shape}")
        span = self.tactile_max_ - self.tactile_min_
        safe = np.where(span > 0, span, 1.0)
        return ((t - self.tactile_min_) / safe).astype(self.dtype)

    def transform(self, dataset: Dataset) -> dict[str, np.ndarray]:
        """Return ``{"visual": (n, H*W*3) in [0, 1], "tactile": (n, 72) scaled}``."""
        self._check_fitted()
        if not isinstance(dataset, Dataset):
            raise ValueError(f"transform needs a Dataset, got {type(dataset).__name__}")
        images = self._images(dataset)
        check_image_shape(images.shape[1:], self.image_shape_, "images",
                          trained="the preprocessor was fitted on")
        visual = images.reshape(images.shape[0], -1).astype(self.dtype) / np.array(255.0, dtype=self.dtype)
        return {"visual": visual, "tactile": self.scale_tactile(dataset.tactile)}

    def fit_transform(self, dataset: Dataset) -> dict[str, np.ndarray]:
        """``fit(dataset).transform(dataset)``."""
        return self.fit(dataset).transform(dataset)

    # -- storage ----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """A JSON-able description (format, settings, fitted scaler) for storing with a model."""
        d = {"format": FORMAT, "format_version": FORMAT_VERSION, "dtype": self.dtype,
             "eye": self.eye, "fitted": self.tactile_min_ is not None}
        if self.tactile_min_ is not None:
            d["tactile_min"] = [float(v) for v in self.tactile_min_]
            d["tactile_max"] = [float(v) for v in self.tactile_max_]
            d["image_shape"] = list(self.image_shape_)
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Preprocessor:
        """Rebuild a preprocessor from :meth:`to_dict` output (validated)."""
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            raise ValueError(f"not a {FORMAT} description: format is "
                             f"{d.get('format') if isinstance(d, dict) else type(d).__name__!r}")
        if d.get("format_version") not in range(1, FORMAT_VERSION + 1):
            raise ValueError(f"{FORMAT} format_version {d.get('format_version')!r} is not supported")
        pre = cls(dtype=d.get("dtype", "float32"), eye=d.get("eye", "left"))
        if d.get("fitted"):
            lo = np.asarray(d["tactile_min"], dtype=np.float64)
            hi = np.asarray(d["tactile_max"], dtype=np.float64)
            if lo.shape != (N_TACTILE,) or hi.shape != (N_TACTILE,) or np.any(hi < lo):
                raise ValueError("tactile_min/tactile_max must be 72 values each with max >= min")
            shape = tuple(int(s) for s in d["image_shape"])
            if len(shape) != 3 or shape[2] != 3:
                raise ValueError(f"image_shape must be (H, W, 3), got {shape}")
            pre.tactile_min_, pre.tactile_max_, pre.image_shape_ = lo, hi, shape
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
