"""Numba kernels of the pose-cell update; ``_numpy_ops`` holds their plain-NumPy twins.

The same arithmetic as the twins (same tap order in each 1-D pass), in loops that need no
temporary arrays per tap.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def _wrapped(n, k):
    """``idx[i, q] = (i + q - h) % n``: the cell read by tap ``q`` for output ``i``."""
    h = k.shape[0] // 2
    idx = np.empty((n, k.shape[0]), np.int64)
    for i in range(n):
        for q in range(k.shape[0]):
            idx[i, q] = (i + q - h) % n
    return idx


@njit(cache=True)
def _convolve(P, k, a, b):
    """``P * (k x k x k)`` into ``b`` (``a`` is scratch); taps summed in the twin's order."""
    nx, ny, nth = P.shape
    nk = k.shape[0]
    ix, iy, it = _wrapped(nx, k), _wrapped(ny, k), _wrapped(nth, k)
    for i in range(nx):                      # along x
        for j in range(ny):
            for t in range(nth):
                a[i, j, t] = 0.0
            for q in range(nk):
                w = k[q]
                src = ix[i, q]
                for t in range(nth):
                    a[i, j, t] += w * P[src, j, t]
    for i in range(nx):                      # along y
        for j in range(ny):
            for t in range(nth):
                b[i, j, t] = 0.0
            for q in range(nk):
                w = k[q]
                src = iy[j, q]
                for t in range(nth):
                    b[i, j, t] += w * a[i, src, t]
    for i in range(nx):                      # along theta
        for j in range(ny):
            for t in range(nth):
                acc = 0.0
                for q in range(nk):
                    acc += k[q] * b[i, j, it[t, q]]
                a[i, j, t] = acc
    b[:] = a


@njit(cache=True)
def attractor(P, k_exc, k_inh, global_inhibition):
    a = np.empty_like(P)
    E = np.empty_like(P)
    I = np.empty_like(P)
    _convolve(P, k_exc, a, E)
    _convolve(E, k_inh, a, I)
    total = 0.0
    out = np.empty_like(P)
    for i in range(P.shape[0]):
        for j in range(P.shape[1]):
            for t in range(P.shape[2]):
                v = E[i, j, t] - I[i, j, t]
                v = v - global_inhibition if v >= global_inhibition else 0.0
                out[i, j, t] = v
                total += v
    if not total > 0.0:
        return P.copy()
    return out / total


@njit(cache=True)
def path_integrate(P, forward, left, rotation):
    nx, ny, nth = P.shape
    tmp = np.zeros_like(P)
    for t in range(nth):
        a = 2.0 * np.pi * t / nth
        dx = np.cos(a) * forward - np.sin(a) * left
        dy = np.sin(a) * forward + np.cos(a) * left
        fx = np.floor(dx)
        fy = np.floor(dy)
        rx = dx - fx
        ry = dy - fy
        ifx = int(fx)
        ify = int(fy)
        w00 = (1.0 - rx) * (1.0 - ry)
        w01 = (1.0 - rx) * ry
        w10 = rx * (1.0 - ry)
        w11 = rx * ry
        for i in range(nx):
            i0 = (i - ifx) % nx
            i1 = (i - ifx - 1) % nx
            for j in range(ny):
                j0 = (j - ify) % ny
                j1 = (j - ify - 1) % ny
                tmp[i, j, t] = (w00 * P[i0, j0, t] + w01 * P[i0, j1, t]
                                + w10 * P[i1, j0, t] + w11 * P[i1, j1, t])
    fr = np.floor(rotation)
    rr = rotation - fr
    ifr = int(fr)
    out = np.empty_like(P)
    for t in range(nth):
        t0 = (t - ifr) % nth
        t1 = (t - ifr - 1) % nth
        for i in range(nx):
            for j in range(ny):
                out[i, j, t] = (1.0 - rr) * tmp[i, j, t0] + rr * tmp[i, j, t1]
    return out


@njit(cache=True)
def update(P, k_exc, k_inh, global_inhibition, forward, left, rotation):
    return path_integrate(attractor(P, k_exc, k_inh, global_inhibition), forward, left, rotation)
