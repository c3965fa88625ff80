"""Numba kernels of the whisker model, each with the plain-NumPy twin the tests compare it with."""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def bisect_contact(lo_theta, hi_theta, length, fn, ln, h_b, splay, target, n_iter):
    """Angles in ``[lo, hi]`` where a shaft's tip lies ``target`` beyond its hit plane.

    The tip depth at protraction ``theta`` is ``-length (cos(phi) fn + sin(phi) ln) - h_b``
    with ``phi = splay - theta`` (``fn``, ``ln``: the plane normal along the whisker's forward
    and lateral in-plane axes; ``h_b``: the base's height above the plane). ``n_iter`` halvings
    of the interval; a whisker already at least ``target`` deep at ``lo`` keeps ``lo``.
    """
    out = np.empty(lo_theta.shape[0])
    for w in range(lo_theta.shape[0]):
        lo, hi = lo_theta[w], hi_theta[w]
        phi = splay - lo
        if -length[w] * (math.cos(phi) * fn[w] + math.sin(phi) * ln[w]) - h_b[w] >= target:
            out[w] = lo
            continue
        for _ in range(n_iter):
            mid = 0.5 * (lo + hi)
            phi = splay - mid
            if -length[w] * (math.cos(phi) * fn[w] + math.sin(phi) * ln[w]) - h_b[w] >= target:
                hi = mid
            else:
                lo = mid
        out[w] = lo
    return out


def bisect_contact_numpy(lo_theta, hi_theta, length, fn, ln, h_b, splay, target, n_iter):
    """NumPy twin of :func:`bisect_contact` (all whiskers at once)."""
    lo, hi = np.array(lo_theta, dtype=np.float64), np.array(hi_theta, dtype=np.float64)

    def depth_at(theta):
        phi = splay - theta
        return -length * (np.cos(phi) * fn + np.sin(phi) * ln) - h_b

    already = depth_at(lo) >= target
    start = lo.copy()
    for _ in range(n_iter):
        mid = 0.5 * (lo + hi)
        deeper = depth_at(mid) >= target
        hi = np.where(deeper, mid, hi)
        lo = np.where(deeper, lo, mid)
    return np.where(already, start, lo)
