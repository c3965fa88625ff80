"""Planar rigid motions (x, y, theta) as used by the experience map: compose and relate."""

from __future__ import annotations

import numpy as np


def wrap(theta):
    """Angles wrapped to ``[-pi, pi)``."""
    return np.mod(np.asarray(theta, np.float64) + np.pi, 2.0 * np.pi) - np.pi


def compose(a, b):
    """``a`` followed by ``b`` expressed in ``a``'s frame (broadcast over leading axes)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([a[..., 0] + c * b[..., 0] - s * b[..., 1],
                     a[..., 1] + s * b[..., 0] + c * b[..., 1],
                     wrap(a[..., 2] + b[..., 2])], axis=-1)


def between(a, b):
    """The motion from ``a`` to ``b`` in ``a``'s frame (``compose(a, between(a, b)) == b``)."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap(b[..., 2] - a[..., 2])], axis=-1)
