"""Numba kernels of the template matcher, each with a plain-NumPy twin used by the tests.

Templates are ``(n, h, w)`` float32 grey images. The distance between templates a and b is the
smallest, over horizontal shifts ``s`` in ``[-shift, shift]``, of the mean absolute difference
over the overlapping columns: ``mean |a[:, x + s] - b[:, x]|`` for the x where both exist.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange


@njit(cache=True, parallel=True)
def shifted_mad_kernel(Q, R, shift, symmetric, out):  # pragma: no cover - compiled
    """Fill ``out[i, j]`` with the shifted mean absolute difference of ``Q[i]`` and ``R[j]``.

    With ``symmetric`` (Q is R, a within-set matrix) only j >= i is computed and mirrored.
    """
    nq, h, w = Q.shape
    nr = R.shape[0]
    for i in prange(nq):
        j0 = i if symmetric else 0
        for j in range(j0, nr):
            best = np.inf
            for s in range(-shift, shift + 1):
                a0 = max(0, s)
                b0 = max(0, -s)
                width = w - abs(s)
                acc = 0.0
                for y in range(h):
                    for x in range(width):
                        acc += abs(np.float64(Q[i, y, a0 + x]) - np.float64(R[j, y, b0 + x]))
                m = acc / (h * width)
                best = min(best, m)
            out[i, j] = best
            if symmetric:
                out[j, i] = best
    return out


def shifted_mad_numpy(Q: np.ndarray, R: np.ndarray, shift: int, *,
                      block_elements: int = 1 << 22) -> np.ndarray:
    """Plain-NumPy twin of :func:`shifted_mad_kernel` (blocks of queries, one pass per shift)."""
    nq, h, w = Q.shape
    nr = R.shape[0]
    out = np.full((nq, nr), np.inf)
    Q64 = Q.astype(np.float64)
    R64 = R.astype(np.float64)
    step = max(1, block_elements // max(1, nr * h * w))
    for start in range(0, nq, step):
        q = Q64[start:start + step]
        best = out[start:start + step]
        for s in range(-shift, shift + 1):
            a0, b0, width = max(s, 0), max(-s, 0), w - abs(s)
            diff = np.abs(q[:, None, :, a0:a0 + width] - R64[None, :, :, b0:b0 + width])
            np.minimum(best, diff.mean(axis=(2, 3)), out=best)
    return out
