"""The whiskers' contact bisection: a scalar loop per whisker, and its NumPy twin.

The scalar loop (Python floats and :mod:`math`) does the same floating-point operations in the
same order as the twin, so both give the same bits; it is faster for the few whiskers that
stop in one tick because it avoids NumPy's per-call overhead in the 18 sequential halvings.
"""

from __future__ import annotations

import math

import numpy as np


def bisect_contact(lo_theta, hi_theta, length, fn, ln, h_b, splay, target, n_iter):
    """Angles in ``[lo, hi]`` where a shaft's tip lies ``target`` beyond its hit plane.

    The tip depth at protraction ``theta`` is ``-length (cos(phi) fn + sin(phi) ln) - h_b``
    with ``phi = splay - theta`` (``fn``, ``ln``: the plane normal along the whisker's forward
    and lateral in-plane axes; ``h_b``: the base's height above the plane). ``n_iter`` halvings
    of the interval; a whisker already at least ``target`` deep at ``lo`` keeps ``lo``.
    """
    out = []
    cos, sin = math.cos, math.sin
    for lo, hi, neg_len, f, g, h in zip(np.asarray(lo_theta, dtype=np.float64).tolist(),
                                        np.asarray(hi_theta, dtype=np.float64).tolist(),
                                        (-np.asarray(length, dtype=np.float64)).tolist(),
                                        np.asarray(fn, dtype=np.float64).tolist(),
                                        np.asarray(ln, dtype=np.float64).tolist(),
                                        np.asarray(h_b, dtype=np.float64).tolist()):
        phi = splay - lo
        if neg_len * (cos(phi) * f + sin(phi) * g) - h >= target:
            out.append(lo)
            continue
        for _ in range(n_iter):
            mid = 0.5 * (lo + hi)
            phi = splay - mid
            if neg_len * (cos(phi) * f + sin(phi) * g) - h >= target:
                hi = mid
            else:
                lo = mid
        out.append(lo)
    return np.array(out, dtype=np.float64)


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
