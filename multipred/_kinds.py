"""The three kinds of sensor transform, NumPy only (shared by the Preprocessor and the runtime).

* ``image``: uint8 frames ``(n, H, W, C)`` -> float in [0, 1], flattened in (H, W, C) order;
* ``bounded``: per-feature min-max scaling with the training set's minimum ``lo`` and maximum
  ``hi``; features constant in the training set map to 0, and values outside the training range
  leave [0, 1];
* ``range``: distances clipped to the sensor's measuring range ``[lo, hi]`` (metres) and scaled
  to [0, 1], so a saturated reading (nothing within reach) is 1.
"""

from __future__ import annotations

import numpy as np

KINDS = ("image", "bounded", "range")


def image_input(images, dtype="float32") -> np.ndarray:
    """``(n, H, W, C)`` uint8 frames -> ``(n, H*W*C)`` floats in [0, 1]."""
    a = np.asarray(images)
    dt = np.dtype(dtype)
    return a.reshape(a.shape[0], -1).astype(dt) / np.array(255.0, dtype=dt)


def bounded_input(x, lo, hi, dtype="float32") -> np.ndarray:
    """Min-max scaling ``(x - lo) / (hi - lo)`` per feature (0 where ``hi == lo``)."""
    x = np.asarray(x, dtype=np.float64)
    lo, hi = np.asarray(lo, np.float64), np.asarray(hi, np.float64)
    span = hi - lo
    return ((x - lo) / np.where(span > 0, span, 1.0)).astype(dtype)


def range_input(x, lo, hi, dtype="float32") -> np.ndarray:
    """Distances clipped to ``[lo, hi]`` (scalars, metres) and scaled to [0, 1]."""
    x = np.asarray(x, dtype=np.float64)
    return ((np.clip(x, lo, hi) - lo) / (hi - lo)).astype(dtype)
