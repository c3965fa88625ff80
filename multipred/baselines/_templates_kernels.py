"""Numba kernels of the template matcher, each with a plain-NumPy twin used by the tests.

Templates are ``(n, h, w)`` float32 grey images. The distance between templates a and b is the
smallest, over horizontal shifts ``s`` in ``[-shift, shift]``, of the mean absolute difference
over the overlapping columns: ``mean |a[:, x + s] - b[:, x]|`` for the x where both exist.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: references per block of the kernel: the block's accumulators (2 shift + 1 per reference,
#: 5.6 KB at shift 5) and its slab of one template row (w x BLOCK float64, 20 KB at w = 40)
#: stay in L1 at the default sizes (400 x 400 templates, one run: 16 is 1.4x slower, 32-256
#: within the noise of about 15 %)
BLOCK = 64


@njit(cache=True, parallel=True)
def shifted_mad_kernel(Q, R, shift, symmetric, out):  # pragma: no cover - compiled
    """Fill ``out[i, j]`` with the shifted mean absolute difference of ``Q[i]`` and ``R[j]``.

    With ``symmetric`` (Q is R, a within-set matrix) only j >= i is computed and mirrored.

    Vectorised across references: ``R`` is copied once to float64 with the reference index
    innermost, ``(h, w, n_r)``, so the innermost loop adds ``|q - r|`` for one query pixel to
    the accumulators of :data:`BLOCK` consecutive references at once. Each (query, reference,
    shift) keeps its own float64 accumulator and adds its terms in the same order as a plain
    loop over rows then columns, so the result is exactly that loop's. In the symmetric case
    loop index k takes the query rows from both ends in turn (0, n-1, 1, n-2, ...), which
    gives the threads' equal chunks of k about equal numbers of pairs.
    """
    nq, h, w = Q.shape
    nr = R.shape[0]
    n_s = 2 * shift + 1
    RT = np.empty((h, w, nr))
    for j in prange(nr):
        for y in range(h):
            for x in range(w):
                RT[y, x, j] = R[j, y, x]
    for k in prange(nq):
        i = np.int64(k)  # (the loop index may be unsigned; keep the arithmetic signed)
        if symmetric:
            i = i // 2 if i % 2 == 0 else nq - 1 - i // 2
        acc = np.empty((n_s, BLOCK))
        for jb in range(i if symmetric else 0, nr, BLOCK):
            nj = min(BLOCK, nr - jb)
            acc[:, :nj] = 0.0
            for y in range(h):
                for si in range(n_s):
                    s = si - shift
                    a0 = max(0, s)
                    b0 = max(0, -s)
                    a = acc[si]
                    for x in range(w - abs(s)):
                        q = np.float64(Q[i, y, a0 + x])
                        # a view: LLVM then sees unit stride and indices >= 0; indexing RT
                        # with [y, b0 + x, jb + jj] compiled to gathers, at half the speed
                        r = RT[y, b0 + x, jb:jb + nj]
                        for jj in range(nj):
                            a[jj] += abs(q - r[jj])
            for jj in range(nj):
                best = np.inf
                for si in range(n_s):
                    best = min(best, acc[si, jj] / (h * (w - abs(si - shift))))
                out[i, jb + jj] = best
                if symmetric:
                    out[jb + jj, i] = best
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
