"""Fused small-batch kernels that read a large weight matrix once per inference step.

One inference step needs, for a layer with weights ``W`` ``(K, J)`` and causes ``c`` ``(B, K)``,
the back-projection ``back = dd @ W.T`` of this step's error and, for the next step, the
prediction ``a' = c' @ W`` from the moved causes ``c'``. Done apart, each walks the whole of
``W``. Here ``W`` is processed a block of ``ROWS`` rows at a time (``ROWS`` rows of the paper's
visual matrix are 346 kB, which stay in the 2 MB L2 cache):

1. ``back[:, k]`` for the rows ``k`` of the block: dot products over the full row (tiles of 10
   samples x 2 rows, as in ``_kernels.rowdot``); this needs the complete ``dd`` of the step;
2. ``c[:, k] <- c[:, k] - lr (2 e_above[:, k] - 2 back[:, k])``: the top-down term ``e_above``
   is already known from this step's errors, so the block's causes can move at once;
3. ``a' += c'[:, k] @ W[k, :]`` while the block is still in cache, by column slabs of ``SLAB``
   floats with a register tile of 4 rows x 5 samples (20 multiply-adds per 4 loads of ``W`` and
   5 loads and stores of ``a'``), so the slab of the block is read from L1.

This is an exact reordering of the synchronous step (every gradient of step t comes from the
state of step t); only the summation order of ``a'`` differs from ``c' @ W``. The rows are cut
into ``CHUNKS`` pieces that the Numba threads share (``prange``); each piece sums into its own
partial ``a'`` (``parts[i]``) and the partials are added at the end, in a fixed order, so the
result does not depend on the number of threads.

``rank_forward`` fuses the weight update ``W += alpha c.T @ dd`` with the first prediction of
the next minibatch, ``a' = c_next @ W`` (the updated block is still in cache), and
``forward_rows`` is step 3 alone (``a = c @ W`` without a transposed copy of ``W``).
Plain-NumPy twins are in ``_numpy_ops``; ``fastmath`` as in ``_kernels`` (no no-NaN/no-inf).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from multipred.pcn._kernels import FASTMATH, _rank_row, _rowdot_pairs

#: rows of W per block (kept in L2 between the dot products and the accumulation)
ROWS = 8
#: columns per slab in the accumulation (8 rows x SLAB floats stay in L1)
SLAB = 512
#: pieces the rows are cut into (threads share them; the result is independent of threads)
CHUNKS = 4


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _axpy_rows(C, W, k0, k1, part):
    """``part += C[:, k0:k1] @ W[k0:k1, :]``, by column slabs.

    Register tile: 4 rows of ``W`` x 5 samples, i.e. per vector of columns 4 loads of ``W``
    and 5 loads and stores of ``part`` feed 20 multiply-adds; leftover samples go one by one,
    leftover rows one by one.
    """
    B = C.shape[0]
    J = W.shape[1]
    B5 = (B // 5) * 5
    for j0 in range(0, J, SLAB):
        j1 = min(J, j0 + SLAB)
        nj = j1 - j0
        k = k0
        while k < k1:
            if k + 4 <= k1:
                w0 = W[k, j0:j1]
                w1 = W[k + 1, j0:j1]
                w2 = W[k + 2, j0:j1]
                w3 = W[k + 3, j0:j1]
                for b in range(0, B5, 5):
                    p0 = part[b, j0:j1]
                    p1 = part[b + 1, j0:j1]
                    p2 = part[b + 2, j0:j1]
                    p3 = part[b + 3, j0:j1]
                    p4 = part[b + 4, j0:j1]
                    a0, a1, a2, a3 = C[b, k], C[b, k + 1], C[b, k + 2], C[b, k + 3]
                    b0, b1, b2, b3 = C[b + 1, k], C[b + 1, k + 1], C[b + 1, k + 2], C[b + 1, k + 3]
                    c0, c1, c2, c3 = C[b + 2, k], C[b + 2, k + 1], C[b + 2, k + 2], C[b + 2, k + 3]
                    d0, d1, d2, d3 = C[b + 3, k], C[b + 3, k + 1], C[b + 3, k + 2], C[b + 3, k + 3]
                    e0, e1, e2, e3 = C[b + 4, k], C[b + 4, k + 1], C[b + 4, k + 2], C[b + 4, k + 3]
                    for j in range(nj):
                        x0 = w0[j]
                        x1 = w1[j]
                        x2 = w2[j]
                        x3 = w3[j]
                        p0[j] += (a0 * x0 + a1 * x1) + (a2 * x2 + a3 * x3)
                        p1[j] += (b0 * x0 + b1 * x1) + (b2 * x2 + b3 * x3)
                        p2[j] += (c0 * x0 + c1 * x1) + (c2 * x2 + c3 * x3)
                        p3[j] += (d0 * x0 + d1 * x1) + (d2 * x2 + d3 * x3)
                        p4[j] += (e0 * x0 + e1 * x1) + (e2 * x2 + e3 * x3)
                for b in range(B5, B):
                    pb = part[b, j0:j1]
                    a0, a1, a2, a3 = C[b, k], C[b, k + 1], C[b, k + 2], C[b, k + 3]
                    for j in range(nj):
                        pb[j] += (a0 * w0[j] + a1 * w1[j]) + (a2 * w2[j] + a3 * w3[j])
                k += 4
            else:
                w0 = W[k, j0:j1]
                for b in range(B):
                    pb = part[b, j0:j1]
                    a0 = C[b, k]
                    for j in range(nj):
                        pb[j] += a0 * w0[j]
                k += 1


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _dots_rows(A, M, out, k0, k1):
    """``out[:, k] = A @ M[k].T`` for ``k0 <= k < k1`` (``k0`` even)."""
    p1 = k0 // 2 + (k1 - k0) // 2
    _rowdot_pairs(A, M, out, k0 // 2, p1, False)
    if (k1 - k0) % 2 == 1:
        k = k1 - 1
        J = A.shape[1]
        for b in range(A.shape[0]):
            s = np.zeros(1, dtype=out.dtype)[0]
            for j in range(J):
                s += A[b, j] * M[k, j]
            out[b, k] = s


@njit(cache=True, boundscheck=False, inline="always")
def _chunk(K, ch, n_chunks):
    """Row range of piece ``ch``: boundaries on multiples of ``ROWS``."""
    nb = (K + ROWS - 1) // ROWS
    return min(K, ((nb * ch) // n_chunks) * ROWS), min(K, ((nb * (ch + 1)) // n_chunks) * ROWS)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def _sum_parts(parts, out):
    n, B, J = parts.shape
    for b in range(B):
        for j in range(J):
            out[b, j] = parts[0, b, j]
        for i in range(1, n):
            for j in range(J):
                out[b, j] += parts[i, b, j]


@njit(cache=True, fastmath=FASTMATH, parallel=True, boundscheck=False)
def cause_pass(W, dd, c, lr, e_above, back, a_next, parts):
    """One layer's share of an inference step, reading ``W`` once.

    ``back = dd @ W.T``; ``c <- c - lr (2 e_above - 2 back)`` in place; ``a_next = c @ W`` with
    the moved causes. ``parts`` ``(CHUNKS, B, J)`` is scratch for the per-piece partial sums.
    """
    K = W.shape[0]
    two = 2.0
    n_chunks = parts.shape[0]
    for ch in prange(n_chunks):
        part = parts[ch]
        part[:, :] = 0
        r0, r1 = _chunk(K, ch, n_chunks)
        for k0 in range(r0, r1, ROWS):
            k1 = min(r1, k0 + ROWS)
            _dots_rows(dd, W, back, k0, k1)
            for b in range(c.shape[0]):
                for k in range(k0, k1):
                    c[b, k] -= lr * (two * e_above[b, k] - two * back[b, k])
            _axpy_rows(c, W, k0, k1, part)
    _sum_parts(parts, a_next)


@njit(cache=True, fastmath=FASTMATH, parallel=True, boundscheck=False)
def rank_forward(W, alpha, c, dd, c_next, a_next, parts):
    """``W += alpha c.T @ dd`` in place, then ``a_next = c_next @ W`` (the updated ``W``)."""
    K = W.shape[0]
    n_chunks = parts.shape[0]
    for ch in prange(n_chunks):
        part = parts[ch]
        part[:, :] = 0
        r0, r1 = _chunk(K, ch, n_chunks)
        for k0 in range(r0, r1, ROWS):
            k1 = min(r1, k0 + ROWS)
            for k in range(k0, k1):
                _rank_row(W[k], alpha, c, dd, k)
            _axpy_rows(c_next, W, k0, k1, part)
    _sum_parts(parts, a_next)


@njit(cache=True, fastmath=FASTMATH, parallel=True, boundscheck=False)
def forward_rows(c, W, a, parts):
    """``a = c @ W`` by rows of ``W`` (no transposed copy)."""
    K = W.shape[0]
    n_chunks = parts.shape[0]
    for ch in prange(n_chunks):
        part = parts[ch]
        part[:, :] = 0
        r0, r1 = _chunk(K, ch, n_chunks)
        for k0 in range(r0, r1, ROWS):
            _axpy_rows(c, W, k0, min(r1, k0 + ROWS), part)
    _sum_parts(parts, a)
