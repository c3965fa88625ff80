"""Numba kernels behind MultiPredNet; each has a plain-NumPy twin in ``_numpy_ops``.

``rowdot`` is the small-batch matrix product ``A @ M.T`` for C-contiguous ``A`` (batch, J) and
``M`` (K, J): every output element is a dot product over a contiguous row, computed for a tile of
10 samples x 2 rows of ``M`` at once (then 5 x 2, then single samples; on CPUs with 16 vector
registers 5 x 2 from the start, :data:`WIDE`) so that each loaded
element of ``M`` feeds ten multiply-adds, with ``J`` split into blocks that keep the sample
tile in L1 cache. The rows of ``M`` are divided between threads (``prange``), so threads never write the same output.
At minibatch 10 this beats OpenBLAS, whose small-m GEMM path is slow here (see
``benchmarks/bench_pcn.py``); large batches go to BLAS instead (the model decides).

The element-wise passes (activation, error, derivative, squared-error sums; cause updates) are
fused loops. ``fastmath`` allows re-association and FMA contraction but *not* the no-NaN /
no-inf assumptions, so a diverging run still produces non-finite values that the model detects.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from multipred._cpu import VECTOR_REGISTERS

#: LLVM fast-math flags: re-association and contraction, never "no NaNs" / "no infs"
FASTMATH = {"reassoc", "contract", "nsz", "arcp"}

#: columns per block in rowdot (a tile of 10 samples x BLOCK floats stays in L1)
BLOCK = 1024

#: rowdot's widest tile, 10 samples x 2 rows, keeps 20 sums and 2 values of ``M`` in vector
#: registers: with AVX-512's 32 it is the fastest, with AVX2's 16 it spills and the 5 x 2 tile
#: is faster (one pass over ``M`` at minibatch 10: docs/pcn.md, "An AVX2 machine")
WIDE = VECTOR_REGISTERS >= 32


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _rowdot_pairs(A, M, out, p0, p1, accumulate, wide):
    """``rowdot`` for the rows ``2 p0 .. 2 p1 - 1`` of ``M`` (one thread's share); ``wide``:
    use the 10-sample tile (else 5-sample tiles only)."""
    B, J = A.shape
    zero = np.zeros(1, dtype=out.dtype)[0]
    B10 = (B // 10) * 10 if wide else 0
    B5 = B10 + ((B - B10) // 5) * 5
    if not accumulate:
        for b in range(B):
            for k in range(2 * p0, 2 * p1):
                out[b, k] = zero
    for j0 in range(0, J, BLOCK):
        j1 = min(J, j0 + BLOCK)
        nj = j1 - j0
        for b0 in range(0, B10, 10):  # 10 samples x 2 rows: each row element feeds 10 FMAs
            a0 = A[b0, j0:j1]
            a1 = A[b0 + 1, j0:j1]
            a2 = A[b0 + 2, j0:j1]
            a3 = A[b0 + 3, j0:j1]
            a4 = A[b0 + 4, j0:j1]
            a5 = A[b0 + 5, j0:j1]
            a6 = A[b0 + 6, j0:j1]
            a7 = A[b0 + 7, j0:j1]
            a8 = A[b0 + 8, j0:j1]
            a9 = A[b0 + 9, j0:j1]
            for p in range(p0, p1):
                k = 2 * p
                w0 = M[k, j0:j1]
                w1 = M[k + 1, j0:j1]
                s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = zero
                t0 = t1 = t2 = t3 = t4 = t5 = t6 = t7 = t8 = t9 = zero
                for j in range(nj):
                    x = w0[j]
                    y = w1[j]
                    v0 = a0[j]
                    v1 = a1[j]
                    v2 = a2[j]
                    v3 = a3[j]
                    v4 = a4[j]
                    v5 = a5[j]
                    v6 = a6[j]
                    v7 = a7[j]
                    v8 = a8[j]
                    v9 = a9[j]
                    s0 += v0 * x
                    s1 += v1 * x
                    s2 += v2 * x
                    s3 += v3 * x
                    s4 += v4 * x
                    s5 += v5 * x
                    s6 += v6 * x
                    s7 += v7 * x
                    s8 += v8 * x
                    s9 += v9 * x
                    t0 += v0 * y
                    t1 += v1 * y
                    t2 += v2 * y
                    t3 += v3 * y
                    t4 += v4 * y
                    t5 += v5 * y
                    t6 += v6 * y
                    t7 += v7 * y
                    t8 += v8 * y
                    t9 += v9 * y
                out[b0, k] += s0
                out[b0 + 1, k] += s1
                out[b0 + 2, k] += s2
                out[b0 + 3, k] += s3
                out[b0 + 4, k] += s4
                out[b0 + 5, k] += s5
                out[b0 + 6, k] += s6
                out[b0 + 7, k] += s7
                out[b0 + 8, k] += s8
                out[b0 + 9, k] += s9
                out[b0, k + 1] += t0
                out[b0 + 1, k + 1] += t1
                out[b0 + 2, k + 1] += t2
                out[b0 + 3, k + 1] += t3
                out[b0 + 4, k + 1] += t4
                out[b0 + 5, k + 1] += t5
                out[b0 + 6, k + 1] += t6
                out[b0 + 7, k + 1] += t7
                out[b0 + 8, k + 1] += t8
                out[b0 + 9, k + 1] += t9
        for b0 in range(B10, B5, 5):
            a0 = A[b0, j0:j1]
            a1 = A[b0 + 1, j0:j1]
            a2 = A[b0 + 2, j0:j1]
            a3 = A[b0 + 3, j0:j1]
            a4 = A[b0 + 4, j0:j1]
            for p in range(p0, p1):
                k = 2 * p
                w0 = M[k, j0:j1]
                w1 = M[k + 1, j0:j1]
                s00 = s01 = s02 = s03 = s04 = zero
                s10 = s11 = s12 = s13 = s14 = zero
                for j in range(nj):
                    x0 = w0[j]
                    x1 = w1[j]
                    s00 += a0[j] * x0
                    s01 += a1[j] * x0
                    s02 += a2[j] * x0
                    s03 += a3[j] * x0
                    s04 += a4[j] * x0
                    s10 += a0[j] * x1
                    s11 += a1[j] * x1
                    s12 += a2[j] * x1
                    s13 += a3[j] * x1
                    s14 += a4[j] * x1
                out[b0, k] += s00
                out[b0 + 1, k] += s01
                out[b0 + 2, k] += s02
                out[b0 + 3, k] += s03
                out[b0 + 4, k] += s04
                out[b0, k + 1] += s10
                out[b0 + 1, k + 1] += s11
                out[b0 + 2, k + 1] += s12
                out[b0 + 3, k + 1] += s13
                out[b0 + 4, k + 1] += s14
        for b in range(B5, B):  # remaining samples, one at a time
            ab = A[b, j0:j1]
            for p in range(p0, p1):
                k = 2 * p
                w0 = M[k, j0:j1]
                w1 = M[k + 1, j0:j1]
                s0 = s1 = zero
                for j in range(nj):
                    s0 += ab[j] * w0[j]
                    s1 += ab[j] * w1[j]
                out[b, k] += s0
                out[b, k + 1] += s1


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _rowdot_last(A, M, out, accumulate):
    """The last row of ``M`` when its number of rows is odd."""
    B, J = A.shape
    K = M.shape[0]
    if K % 2 == 1:
        k = K - 1
        for b in range(B):
            s = np.zeros(1, dtype=out.dtype)[0]
            for j in range(J):
                s += A[b, j] * M[k, j]
            if accumulate:
                out[b, k] += s
            else:
                out[b, k] = s


@njit(cache=True, fastmath=FASTMATH, parallel=True, boundscheck=False)
def rowdot(A, M, out, accumulate=False, n_chunks=64, wide=WIDE):
    """``out[b, k] (+)= sum_j A[b, j] * M[k, j]`` (``A @ M.T``), rows of ``M`` over threads.

    The rows are cut into ``n_chunks`` contiguous pieces (best: the number of threads, so
    that each thread reads the sample tile once). ``wide``: whether tiles of 10 samples are
    used (:data:`WIDE`, from this CPU's vector registers; the same bits either way).
    """
    n_pairs = M.shape[0] // 2
    n_chunks = max(1, min(n_pairs, n_chunks))
    for ch in prange(n_chunks):
        _rowdot_pairs(A, M, out, (n_pairs * ch) // n_chunks, (n_pairs * (ch + 1)) // n_chunks,
                      accumulate, wide)
    _rowdot_last(A, M, out, accumulate)
    return out


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def rowdot_serial(A, M, out, accumulate=False, wide=WIDE):
    """:func:`rowdot` on the calling thread (for products too small to share)."""
    _rowdot_pairs(A, M, out, 0, M.shape[0] // 2, accumulate, wide)
    _rowdot_last(A, M, out, accumulate)
    return out


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _act_row(a, t, leak, e, dd, b, with_e):
    """Row ``b`` of the activation / error pass; returns the row's sum of squared errors."""
    s = 0.0
    for j in range(a.shape[1]):
        v = a[b, j]
        if v > 0:
            err = t[b, j] - v
            dd[b, j] = err
        else:
            err = t[b, j] - leak * v
            dd[b, j] = leak * err
        if with_e:
            e[b, j] = err
        s += err * err
    return s


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def act_error(a, t, leak, e, dd, sse):
    """Fused ``p = f(a)``, ``e = t - p``, ``dd = e * f'(a)``, ``sse[b] = sum_j e**2``."""
    for b in range(a.shape[0]):
        sse[b] = _act_row(a, t, leak, e, dd, b, True)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def act_delta(a, t, leak, dd, sse):
    """:func:`act_error` without writing ``e`` (a layer whose error nobody reads: the input
    layer's, whose only uses are ``dd`` and ``sse``)."""
    for b in range(a.shape[0]):
        sse[b] = _act_row(a, t, leak, dd, dd, b, False)


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def update_causes(c, lr, back, e_above):
    """``c <- c - lr * (2 e_above - 2 back)`` in place."""
    B, K = c.shape
    two = 2.0
    for b in range(B):
        for k in range(K):
            c[b, k] -= lr * (two * e_above[b, k] - two * back[b, k])


@njit(cache=True, fastmath=FASTMATH, boundscheck=False)
def update_latent(z, lr, back):
    """``z <- z - lr * (-2 back)`` in place."""
    B, K = z.shape
    for b in range(B):
        for k in range(K):
            z[b, k] -= lr * (-2.0 * back[b, k])


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _rank_row(wk, alpha, c, dd, k):
    """``wk += alpha * sum_b c[b, k] * dd[b]`` for one row ``wk = W[k]`` of ``W``.

    Five samples at a time: one load and one store of ``W`` per five multiply-adds; leftover
    samples one by one. Shared by :func:`rank_update` and the fused ``rank_forward``.
    """
    B = c.shape[0]
    J = wk.shape[0]
    b = 0
    while b + 5 <= B:
        s0 = alpha * c[b, k]
        s1 = alpha * c[b + 1, k]
        s2 = alpha * c[b + 2, k]
        s3 = alpha * c[b + 3, k]
        s4 = alpha * c[b + 4, k]
        d0 = dd[b]
        d1 = dd[b + 1]
        d2 = dd[b + 2]
        d3 = dd[b + 3]
        d4 = dd[b + 4]
        for j in range(J):
            wk[j] = wk[j] + (s0 * d0[j] + s1 * d1[j] + s2 * d2[j] + s3 * d3[j] + s4 * d4[j])
        b += 5
    while b < B:
        s = alpha * c[b, k]
        db = dd[b]
        for j in range(J):
            wk[j] = wk[j] + s * db[j]
        b += 1


@njit(cache=True, fastmath=FASTMATH, parallel=True, boundscheck=False)
def rank_update(W, alpha, c, dd):
    """``W[k, j] += alpha * sum_b c[b, k] * dd[b, j]`` in place (``W += alpha c.T @ dd``).

    Rows of ``W`` are split between threads; each row is updated by :func:`_rank_row`.
    """
    K = W.shape[0]
    n_chunks = min(K, 64)
    for ch in prange(n_chunks):
        for k in range((K * ch) // n_chunks, (K * (ch + 1)) // n_chunks):
            _rank_row(W[k], alpha, c, dd, k)
