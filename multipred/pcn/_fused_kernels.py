"""Fused small-batch kernels that read a large weight matrix once per inference step.

One inference step needs, for a layer with weights ``W`` ``(K, J)`` and causes ``c`` ``(B, K)``,
the back-projection ``back = dd @ W.T`` of this step's error and, for the next step, the
prediction ``a' = c' @ W`` from the moved causes ``c'``. Done apart, each walks the whole of
``W``. Here ``W`` is processed a block of ``ROWS`` rows at a time (``ROWS`` rows of the paper's
visual matrix are 432 kB, which stay in the 2 MB L2 cache):

1. ``back[:, k]`` for the rows ``k`` of the block: dot products over whole rows with a register
   tile of 5 samples x 5 rows (25 multiply-adds per 5 loads of ``dd`` and 5 of ``W``; ``dd``,
   432 kB at the paper's shapes, is read from L2); this needs the complete ``dd`` of the step;
2. ``c[:, k] <- c[:, k] - lr (2 e_above[:, k] - 2 back[:, k])``: the top-down term ``e_above``
   is already known from this step's errors, so the block's causes can move at once;
3. ``a' += c'[:, k] @ W[k, :]`` while the block is still in L2, over whole rows with a register
   tile of 5 rows x 5 samples (25 multiply-adds per 5 loads of ``W`` and 5 loads and stores of
   ``a'``; the five products are summed in registers before ``a'`` is touched, and the 25
   coefficients stay in registers).

The 5 x 5 tiles need 31 vector registers (AVX-512 CPUs, also for 256-bit code). With 16 (AVX2
without AVX-512) they spill, and both halves use 2 samples x 5 rows instead (:data:`SAMPLES`;
the same bits, since each output element is summed in the same order). On a CPU with a smaller
L2 (512 kB on AMD Zen 3) the block, ``dd`` and the partial sums come from L3; column slabs that
would fit were measured slower there (benchmarks/HISTORY.md, "A second CPU").

This is an exact reordering of the synchronous step (every gradient of step t comes from the
state of step t); only the summation order of ``a'`` differs from ``c' @ W``. The rows are cut
into ``CHUNKS`` pieces that the Numba threads share (``prange``); each piece sums into its own
partial ``a'`` (``parts[i]``) and the partials are added at the end, in a fixed order, so the
result does not depend on the number of threads.

``rank_forward`` fuses the weight update ``W += alpha c.T @ dd`` with the first prediction of
the next minibatch, ``a' = c_next @ W`` (the updated block is still in cache), and
``forward_rows`` is step 3 alone (``a = c @ W`` without a transposed copy of ``W``).
Plain-NumPy twins are in ``_numpy_ops``; ``fastmath`` as in ``_kernels`` (no no-NaN/no-inf).
The tiles were chosen by paired timings against the earlier ones (benchmarks/HISTORY.md, "Fifth run" and
"Sixth run"); ``benchmarks/ab_fused.py`` repeats such a comparison against any git revision, and
``benchmarks/traffic_bound.py`` mirrors these blocks and tiles (update it with them).
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

from multipred._cpu import VECTOR_REGISTERS
from multipred.pcn._kernels import FASTMATH, _rank_row

#: rows of W per block (kept in L2 between the dot products and the accumulation)
ROWS = 10
#: pieces the rows are cut into (threads share them; the result is independent of threads)
CHUNKS = 4
#: samples per register tile (with 5 rows of ``W``): 5 x 5 needs 31 vector registers, which
#: AVX-512 CPUs have (also for 256-bit code); with AVX2's 16 registers that tile spills, and
#: 2 samples x 5 rows (13 registers in the dot products, 16 in the accumulation) is used
SAMPLES = 5 if VECTOR_REGISTERS >= 32 else 2


@njit(cache=True, boundscheck=False, inline="always")
def _coef5(C, b, k):
    """``C[b, k:k+5]`` as five scalars (held in registers by the caller's loop)."""
    return C[b, k], C[b, k + 1], C[b, k + 2], C[b, k + 3], C[b, k + 4]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _axpy5(C, W, k, part, s0, s1):
    """``part[b] += C[b, k:k+5] @ W[k:k+5, :]`` for ``s0 <= b < s1`` (at most 5 samples).

    Per vector of columns 5 loads of ``W`` and 5 loads and stores of ``part`` feed 25
    multiply-adds, with the 25 coefficients in registers. (8 rows x 5 samples touches ``part``
    less often, but 17 of its 40 coefficients are reloaded from the stack; with the dot products'
    5 x 5 tile this one was faster, benchmarks/HISTORY.md, "Sixth run".) Exactly 2 samples (the AVX2 tile,
    :data:`SAMPLES`): 10 coefficients, 5 values of ``W`` and one sum, 16 registers. Other counts
    (leftovers, the online step's single sample) go one at a time with the same 5 rows.
    """
    J = W.shape[1]
    w0, w1, w2, w3, w4 = W[k], W[k + 1], W[k + 2], W[k + 3], W[k + 4]
    if s1 - s0 == 5:
        p0, p1, p2, p3, p4 = part[s0], part[s0 + 1], part[s0 + 2], part[s0 + 3], part[s0 + 4]
        a0, a1, a2, a3, a4 = _coef5(C, s0, k)
        b0, b1, b2, b3, b4 = _coef5(C, s0 + 1, k)
        c0, c1, c2, c3, c4 = _coef5(C, s0 + 2, k)
        d0, d1, d2, d3, d4 = _coef5(C, s0 + 3, k)
        e0, e1, e2, e3, e4 = _coef5(C, s0 + 4, k)
        for j in range(J):
            x0, x1, x2, x3, x4 = w0[j], w1[j], w2[j], w3[j], w4[j]
            p0[j] += a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3 + a4 * x4
            p1[j] += b0 * x0 + b1 * x1 + b2 * x2 + b3 * x3 + b4 * x4
            p2[j] += c0 * x0 + c1 * x1 + c2 * x2 + c3 * x3 + c4 * x4
            p3[j] += d0 * x0 + d1 * x1 + d2 * x2 + d3 * x3 + d4 * x4
            p4[j] += e0 * x0 + e1 * x1 + e2 * x2 + e3 * x3 + e4 * x4
    elif s1 - s0 == 2:
        p0, p1 = part[s0], part[s0 + 1]
        a0, a1, a2, a3, a4 = _coef5(C, s0, k)
        b0, b1, b2, b3, b4 = _coef5(C, s0 + 1, k)
        for j in range(J):
            x0, x1, x2, x3, x4 = w0[j], w1[j], w2[j], w3[j], w4[j]
            p0[j] += a0 * x0 + a1 * x1 + a2 * x2 + a3 * x3 + a4 * x4
            p1[j] += b0 * x0 + b1 * x1 + b2 * x2 + b3 * x3 + b4 * x4
    else:
        for b in range(s0, s1):
            pb = part[b]
            a0, a1, a2, a3, a4 = _coef5(C, b, k)
            for j in range(J):
                pb[j] += a0 * w0[j] + a1 * w1[j] + a2 * w2[j] + a3 * w3[j] + a4 * w4[j]


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _axpy_rows(C, W, k0, k1, part, samples):
    """``part += C[:, k0:k1] @ W[k0:k1, :]``.

    Register tile: 5 rows of ``W`` x ``samples`` samples (5 or 2) over whole rows
    (:func:`_axpy5`); the rows left over after the last group of 5 (only at the end of a piece)
    go one at a time.
    """
    B = C.shape[0]
    k = k0
    while k + 5 <= k1:
        for b in range(0, B, samples):
            _axpy5(C, W, k, part, b, min(B, b + samples))
        k += 5
    while k < k1:
        w0 = W[k]
        for b in range(B):
            pb = part[b]
            a0 = C[b, k]
            for j in range(W.shape[1]):
                pb[j] += a0 * w0[j]
        k += 1


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _dot5x5(A, M, out, b, k):
    """``out[b:b+5, k:k+5] = A[b:b+5] @ M[k:k+5].T`` over whole rows.

    25 accumulators (with the 5 values of ``A`` and one of ``M`` 31 of the 32 vector
    registers): per vector of columns 5 loads of ``A`` and 5 of ``M`` feed 25 multiply-adds.
    Against the 5 x 4 tile before it, ``A`` (the step's whole error, in L2) is read once per 5
    rows of ``M`` instead of per 4.
    """
    zero = np.zeros(1, dtype=out.dtype)[0]
    a0, a1, a2, a3, a4 = A[b], A[b + 1], A[b + 2], A[b + 3], A[b + 4]
    m0, m1, m2, m3, m4 = M[k], M[k + 1], M[k + 2], M[k + 3], M[k + 4]
    s00 = s01 = s02 = s03 = s04 = zero
    s10 = s11 = s12 = s13 = s14 = zero
    s20 = s21 = s22 = s23 = s24 = zero
    s30 = s31 = s32 = s33 = s34 = zero
    s40 = s41 = s42 = s43 = s44 = zero
    for j in range(A.shape[1]):
        v0, v1, v2, v3, v4 = a0[j], a1[j], a2[j], a3[j], a4[j]
        x = m0[j]
        s00 += v0 * x
        s01 += v1 * x
        s02 += v2 * x
        s03 += v3 * x
        s04 += v4 * x
        x = m1[j]
        s10 += v0 * x
        s11 += v1 * x
        s12 += v2 * x
        s13 += v3 * x
        s14 += v4 * x
        x = m2[j]
        s20 += v0 * x
        s21 += v1 * x
        s22 += v2 * x
        s23 += v3 * x
        s24 += v4 * x
        x = m3[j]
        s30 += v0 * x
        s31 += v1 * x
        s32 += v2 * x
        s33 += v3 * x
        s34 += v4 * x
        x = m4[j]
        s40 += v0 * x
        s41 += v1 * x
        s42 += v2 * x
        s43 += v3 * x
        s44 += v4 * x
    out[b, k], out[b + 1, k], out[b + 2, k], out[b + 3, k], out[b + 4, k] = \
        s00, s01, s02, s03, s04
    out[b, k + 1], out[b + 1, k + 1], out[b + 2, k + 1], out[b + 3, k + 1], out[b + 4, k + 1] = \
        s10, s11, s12, s13, s14
    out[b, k + 2], out[b + 1, k + 2], out[b + 2, k + 2], out[b + 3, k + 2], out[b + 4, k + 2] = \
        s20, s21, s22, s23, s24
    out[b, k + 3], out[b + 1, k + 3], out[b + 2, k + 3], out[b + 3, k + 3], out[b + 4, k + 3] = \
        s30, s31, s32, s33, s34
    out[b, k + 4], out[b + 1, k + 4], out[b + 2, k + 4], out[b + 3, k + 4], out[b + 4, k + 4] = \
        s40, s41, s42, s43, s44


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _dot2x5(A, M, out, b, k):
    """``out[b:b+2, k:k+5] = A[b:b+2] @ M[k:k+5].T``: the AVX2 tile (10 sums, 2 values of ``A``
    and one of ``M``: 13 of the 16 vector registers)."""
    zero = np.zeros(1, dtype=out.dtype)[0]
    a0, a1 = A[b], A[b + 1]
    m0, m1, m2, m3, m4 = M[k], M[k + 1], M[k + 2], M[k + 3], M[k + 4]
    s00 = s01 = s10 = s11 = s20 = s21 = s30 = s31 = s40 = s41 = zero
    for j in range(A.shape[1]):
        v0, v1 = a0[j], a1[j]
        x = m0[j]
        s00 += v0 * x
        s01 += v1 * x
        x = m1[j]
        s10 += v0 * x
        s11 += v1 * x
        x = m2[j]
        s20 += v0 * x
        s21 += v1 * x
        x = m3[j]
        s30 += v0 * x
        s31 += v1 * x
        x = m4[j]
        s40 += v0 * x
        s41 += v1 * x
    out[b, k], out[b, k + 1], out[b, k + 2], out[b, k + 3], out[b, k + 4] = \
        s00, s10, s20, s30, s40
    out[b + 1, k], out[b + 1, k + 1], out[b + 1, k + 2], out[b + 1, k + 3], out[b + 1, k + 4] = \
        s01, s11, s21, s31, s41


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _dot1x5(A, M, out, b, k):
    """``out[b, k:k+5] = M[k:k+5] @ A[b]`` (a leftover sample, or the online step's one)."""
    zero = np.zeros(1, dtype=out.dtype)[0]
    a0 = A[b]
    m0, m1, m2, m3, m4 = M[k], M[k + 1], M[k + 2], M[k + 3], M[k + 4]
    s0 = s1 = s2 = s3 = s4 = zero
    for j in range(A.shape[1]):
        v = a0[j]
        s0 += v * m0[j]
        s1 += v * m1[j]
        s2 += v * m2[j]
        s3 += v * m3[j]
        s4 += v * m4[j]
    out[b, k], out[b, k + 1], out[b, k + 2], out[b, k + 3], out[b, k + 4] = s0, s1, s2, s3, s4


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _dot1x1(A, M, out, b, k):
    """``out[b, k] = A[b] @ M[k]`` (leftover rows)."""
    s = np.zeros(1, dtype=out.dtype)[0]
    a0, m0 = A[b], M[k]
    for j in range(A.shape[1]):
        s += a0[j] * m0[j]
    out[b, k] = s


@njit(cache=True, fastmath=FASTMATH, boundscheck=False, inline="always")
def _dots_rows(A, M, out, k0, k1, samples):
    """``out[:, k] = A @ M[k].T`` for ``k0 <= k < k1``.

    Tiles of ``samples`` (5 or 2) samples x 5 rows (:func:`_dot5x5`, :func:`_dot2x5`) over
    whole rows; leftover samples go one at a time, 5 rows at once, and leftover rows one at a
    time.
    """
    B = A.shape[0]
    B5 = (B // samples) * samples
    k5 = k0 + ((k1 - k0) // 5) * 5
    for b in range(0, B5, samples):
        for k in range(k0, k5, 5):
            if samples == 5:
                _dot5x5(A, M, out, b, k)
            else:
                _dot2x5(A, M, out, b, k)
    for b in range(B5, B):
        for k in range(k0, k5, 5):
            _dot1x5(A, M, out, b, k)
    for b in range(B):
        for k in range(k5, k1):
            _dot1x1(A, M, out, b, k)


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
def cause_pass(W, dd, c, lr, e_above, back, a_next, parts, samples=SAMPLES):
    """One layer's share of an inference step, reading ``W`` once.

    ``back = dd @ W.T``; ``c <- c - lr (2 e_above - 2 back)`` in place; ``a_next = c @ W`` with
    the moved causes. ``parts`` ``(CHUNKS, B, J)`` is scratch for the per-piece partial sums.
    ``samples`` (5 or 2) is the register tile's height, :data:`SAMPLES` for this CPU by default
    (the results agree to float32 rounding either way; tests run both).
    """
    if samples != 5 and samples != 2:
        raise ValueError("samples (the register tile's height) must be 5 or 2")
    K = W.shape[0]
    two = 2.0
    n_chunks = parts.shape[0]
    for ch in prange(n_chunks):
        part = parts[ch]
        part[:, :] = 0
        r0, r1 = _chunk(K, ch, n_chunks)
        for k0 in range(r0, r1, ROWS):
            k1 = min(r1, k0 + ROWS)
            _dots_rows(dd, W, back, k0, k1, samples)
            for b in range(c.shape[0]):
                for k in range(k0, k1):
                    c[b, k] -= lr * (two * e_above[b, k] - two * back[b, k])
            _axpy_rows(c, W, k0, k1, part, samples)
    _sum_parts(parts, a_next)


@njit(cache=True, fastmath=FASTMATH, parallel=True, boundscheck=False)
def rank_forward(W, alpha, c, dd, c_next, a_next, parts, samples=SAMPLES):
    """``W += alpha c.T @ dd`` in place, then ``a_next = c_next @ W`` (the updated ``W``)."""
    if samples != 5 and samples != 2:
        raise ValueError("samples (the register tile's height) must be 5 or 2")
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
            _axpy_rows(c_next, W, k0, k1, part, samples)
    _sum_parts(parts, a_next)


@njit(cache=True, fastmath=FASTMATH, parallel=True, boundscheck=False)
def forward_rows(c, W, a, parts, samples=SAMPLES):
    """``a = c @ W`` by rows of ``W`` (no transposed copy)."""
    if samples != 5 and samples != 2:
        raise ValueError("samples (the register tile's height) must be 5 or 2")
    K = W.shape[0]
    n_chunks = parts.shape[0]
    for ch in prange(n_chunks):
        part = parts[ch]
        part[:, :] = 0
        r0, r1 = _chunk(K, ch, n_chunks)
        for k0 in range(r0, r1, ROWS):
            _axpy_rows(c, W, k0, min(r1, k0 + ROWS), part, samples)
    _sum_parts(parts, a)
