"""Numba kernel of the JMVAE baselines: a linear layer's backward pass fused with its Adam update.

For a weight ``W`` (out, in) of ``y = x @ W.T + b``, minibatch ``x`` (K, in) and output gradient
``g`` (K, out), one call of :func:`adam_rows` does, row of ``W`` by row of ``W``:

1. the weight gradient row ``G[o] = sum_k g[k, o] x[k]`` (it is never stored whole);
2. optionally, the input gradient ``gx = g @ W`` from the *old* weights, summed per thread into
   ``gx_parts`` (the caller adds the parts);
3. Adam's update of ``W[o]`` and its moments ``m[o]``, ``v[o]`` with that gradient, in the form
   of ``torch.optim.Adam(fused=True)``::

       m = b1 m + (1 - b1) G ;  v = b2 v + (1 - b2) G^2
       W = W - step_size * m / (sqrt(v) * inv_bc2 + eps)

   with ``step_size = lr / (1 - b1^t)`` and ``inv_bc2 = 1 / sqrt(1 - b2^t)`` computed by the
   caller in double precision (torch divides by ``sqrt(1 - b2^t)``; a multiply is cheaper and
   differs by rounding only);
4. optionally, the *next* step's product ``preT[o, k] = W_new[o] . nx[k]`` (for a first layer,
   whose next input is known in advance), while the new row is still in cache.

Blocking. The rows are split between threads in contiguous ranges, so no two threads write the
same row; the input gradient is the only sum across rows, hence one partial sum per thread.
Within a thread, ``GROUP`` rows at a time go through the columns in blocks (whole rows up to
``WHOLE_ROW`` columns, ``BLOCK`` columns beyond that): the block of ``x`` (and of ``nx``, and of
the thread's input-gradient part) is shared by the group, and each row's block of ``W``, ``m``
and ``v`` is read from memory once and written back once, which is the minimum of six passes
over the three matrices that an Adam step must make (plain autograd plus ``torch.optim.Adam``
makes about ten: the products, the gradient's write and read, Adam's seven accesses). The sums
over the minibatch are register tiles of five samples (and, for the input gradient, four rows),
so that each load feeds several multiply-adds.

Whole rows rather than blocks that keep ``x`` in L1: every block costs each of its short loops a
set-up (the slices, LLVM's run-time checks that the arrays do not overlap, the vector loop's
remainder), and at the paper's first layer (1000 x 10800, with the next product) that cost
exceeded the cache misses of streaming ``x`` and ``nx`` from L2/L3 for every row: whole rows were
1.25-1.39x faster than blocks of 256 on an AMD Zen 3 (512 kB L2), paired call by call; blocks of
2048 and 4096 were in between (1.28x, 1.34x). The group size made no difference (within 1 %).

``fastmath`` allows re-association and contraction, never approximate square roots or
reciprocals; ``error_model="numpy"`` drops Python's division-by-zero check, which would stop
the loops from being vectorised. Moments that fall below the smallest normal number are set to
zero, as flush-to-zero does in torch's threads (see ``multipred.baselines.jmvae._torch``): the
kernel's threads may not have that mode, and a moment that decays into the subnormal range would
otherwise stay there and make every later step slow.

:func:`adam_rows_numpy` is the same computation in plain NumPy, the tests' oracle.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

#: rows up to this long are done whole, in one block (the module docstring says why; at the
#: paper's decoder, 10800 x 1000 with the input gradient, one block of 1000 took 8.9 ms against
#: 10.6 ms with blocks of 256)
WHOLE_ROW = 16384

#: columns per block of a row longer than ``WHOLE_ROW`` (x and nx blocks of 10 samples: 160 kB)
BLOCK = 4096

#: rows that go through a column block together (they share the loads of the block of x)
GROUP = 8

_FASTMATH = {"reassoc", "contract", "nsz"}


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", boundscheck=False)
def _grad_block(acc, g, x, o, j0, j1):
    """``acc[:nb] = sum_k g[k, o] x[k, j0:j1]``, five samples per pass over ``acc``."""
    K = g.shape[0]
    nb = j1 - j0
    k = 0
    first = True
    while k + 5 <= K:
        s0, s1, s2, s3, s4 = g[k, o], g[k + 1, o], g[k + 2, o], g[k + 3, o], g[k + 4, o]
        x0, x1, x2, x3, x4 = (x[k, j0:j1], x[k + 1, j0:j1], x[k + 2, j0:j1], x[k + 3, j0:j1],
                              x[k + 4, j0:j1])
        if first:
            for j in range(nb):
                acc[j] = s0 * x0[j] + s1 * x1[j] + s2 * x2[j] + s3 * x3[j] + s4 * x4[j]
        else:
            for j in range(nb):
                acc[j] += s0 * x0[j] + s1 * x1[j] + s2 * x2[j] + s3 * x3[j] + s4 * x4[j]
        first = False
        k += 5
    while k < K:  # the samples left over, one at a time
        s0 = g[k, o]
        x0 = x[k, j0:j1]
        if first:
            for j in range(nb):
                acc[j] = s0 * x0[j]
        else:
            for j in range(nb):
                acc[j] += s0 * x0[j]
        first = False
        k += 1


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", boundscheck=False)
def _gx_tile(gxp, g, W, o, k, j0, j1):
    """``gxp[k:k+5, j0:j1] += g[k:k+5, o:o+4] @ W[o:o+4, j0:j1]``: a register tile of five
    samples x four rows, so each loaded element of ``W`` feeds five multiply-adds and each
    load and store of ``gxp`` four."""
    nb = j1 - j0
    w0, w1, w2, w3 = W[o, j0:j1], W[o + 1, j0:j1], W[o + 2, j0:j1], W[o + 3, j0:j1]
    c0, c1, c2, c3, c4 = (gxp[k, j0:j1], gxp[k + 1, j0:j1], gxp[k + 2, j0:j1],
                          gxp[k + 3, j0:j1], gxp[k + 4, j0:j1])
    s00, s01, s02, s03 = g[k, o], g[k, o + 1], g[k, o + 2], g[k, o + 3]
    s10, s11, s12, s13 = g[k + 1, o], g[k + 1, o + 1], g[k + 1, o + 2], g[k + 1, o + 3]
    s20, s21, s22, s23 = g[k + 2, o], g[k + 2, o + 1], g[k + 2, o + 2], g[k + 2, o + 3]
    s30, s31, s32, s33 = g[k + 3, o], g[k + 3, o + 1], g[k + 3, o + 2], g[k + 3, o + 3]
    s40, s41, s42, s43 = g[k + 4, o], g[k + 4, o + 1], g[k + 4, o + 2], g[k + 4, o + 3]
    for j in range(nb):
        a, b, c, d = w0[j], w1[j], w2[j], w3[j]
        c0[j] += s00 * a + s01 * b + s02 * c + s03 * d
        c1[j] += s10 * a + s11 * b + s12 * c + s13 * d
        c2[j] += s20 * a + s21 * b + s22 * c + s23 * d
        c3[j] += s30 * a + s31 * b + s32 * c + s33 * d
        c4[j] += s40 * a + s41 * b + s42 * c + s43 * d


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", boundscheck=False)
def _gx_block(gxp, g, W, q0, q1, j0, j1):
    """``gxp[:, j0:j1] += g[:, q0:q1] @ W[q0:q1, j0:j1]``: tiles of :func:`_gx_tile` where they
    fit, single rows and samples at the edges."""
    K = g.shape[0]
    nb = j1 - j0
    o = q0
    while o < q1:
        four = o + 4 <= q1
        k = 0
        while four and k + 5 <= K:
            _gx_tile(gxp, g, W, o, k, j0, j1)
            k += 5
        for r in range(o, min(q1, o + 4) if four else o + 1):
            w0 = W[r, j0:j1]
            for kk in range(k, K):
                s0 = g[kk, r]
                gb = gxp[kk, j0:j1]
                for j in range(nb):
                    gb[j] += s0 * w0[j]
        o += 4 if four else 1


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", boundscheck=False)
def _next_block(preT, Wb, nx, o, j0, j1):
    """``preT[o, k] += Wb . nx[k, j0:j1]`` for every k, five dot products per pass."""
    Kn = nx.shape[0]
    nb = j1 - j0
    k = 0
    while k + 5 <= Kn:
        n0, n1, n2, n3, n4 = (nx[k, j0:j1], nx[k + 1, j0:j1], nx[k + 2, j0:j1],
                              nx[k + 3, j0:j1], nx[k + 4, j0:j1])
        a0 = a1 = a2 = a3 = a4 = Wb.dtype.type(0.0)
        for j in range(nb):
            w = Wb[j]
            a0 += w * n0[j]
            a1 += w * n1[j]
            a2 += w * n2[j]
            a3 += w * n3[j]
            a4 += w * n4[j]
        preT[o, k] += a0
        preT[o, k + 1] += a1
        preT[o, k + 2] += a2
        preT[o, k + 3] += a3
        preT[o, k + 4] += a4
        k += 5
    while k < Kn:
        n0 = nx[k, j0:j1]
        a0 = Wb.dtype.type(0.0)
        for j in range(nb):
            a0 += Wb[j] * n0[j]
        preT[o, k] += a0
        k += 1


@njit(cache=True, fastmath=_FASTMATH, error_model="numpy", boundscheck=False)
def _rows(W, m, v, g, x, step_size, b1, c1, b2, c2, eps, inv_bc2, gxp, nx, preT, r0, r1,
          need_gx, has_next, block):
    """Rows ``r0 .. r1-1`` of :func:`adam_rows` on the calling thread; ``gxp`` is (K, in)."""
    n_in = W.shape[1]
    dt = W.dtype.type
    zero = dt(0.0)
    tiny = dt(np.finfo(W.dtype).tiny)
    if block <= 0:
        block = n_in if n_in <= WHOLE_ROW else BLOCK
    block = max(1, min(block, n_in))
    acc = np.empty(block, W.dtype)
    for q0 in range(r0, r1, GROUP):
        q1 = min(r1, q0 + GROUP)
        if has_next:
            preT[q0:q1, :] = zero
        for j0 in range(0, n_in, block):
            j1 = min(n_in, j0 + block)
            nb = j1 - j0
            if need_gx:  # from the old weights of the group, before any of them is updated
                _gx_block(gxp, g, W, q0, q1, j0, j1)
            for o in range(q0, q1):
                # slices, not offsets: indices from range() are known non-negative, which lets
                # LLVM vectorise the loops (an offset index would need a wrap-around check)
                Wb, mb, vb = W[o, j0:j1], m[o, j0:j1], v[o, j0:j1]
                _grad_block(acc, g, x, o, j0, j1)
                for j in range(nb):
                    gj = acc[j]
                    mj = b1 * mb[j] + c1 * gj
                    vj = b2 * vb[j] + c2 * (gj * gj)
                    mj = mj if abs(mj) >= tiny else zero
                    vj = vj if vj >= tiny else zero
                    mb[j] = mj
                    vb[j] = vj
                    Wb[j] -= step_size * mj / (np.sqrt(vj) * inv_bc2 + eps)
                if has_next:
                    _next_block(preT, Wb, nx, o, j0, j1)


@njit(cache=True, parallel=True, boundscheck=False)
def adam_rows(W, m, v, g, x, step_size, b1, c1, b2, c2, eps, inv_bc2, gx_parts, nx, preT,
              parts, block=0):
    """Fused weight gradient, input gradient, Adam update and next product (module docstring).

    ``W``, ``m``, ``v`` (out, in) are updated in place. ``gx_parts`` (P, K, in) receives one
    partial input gradient per thread range (zeroed here; P = 0 skips the input gradient),
    ``nx`` (Kn, in) and ``preT`` (out, Kn) the next product (Kn = 0 skips it). The scalars must
    have ``W``'s dtype; ``c1 = 1 - b1`` and ``c2 = 1 - b2`` are rounded from double precision
    (in float32, ``1 - float32(0.999)`` is 4.7e-5 away from 0.001). All arrays C-contiguous.
    ``parts``: how many contiguous row ranges (one per thread: ``numba.get_num_threads()``).
    ``block``: columns per block; 0 (the default) chooses whole rows up to ``WHOLE_ROW`` columns
    and blocks of ``BLOCK`` beyond. The result does not depend on it except for the summation
    order of ``preT`` (float rounding).
    """
    n_out = W.shape[0]
    P = gx_parts.shape[0]
    need_gx = P > 0
    has_next = nx.shape[0] > 0
    if need_gx:
        parts = min(parts, P)
    for p in prange(parts):
        gxp = x  # a placeholder of the right type when no input gradient is wanted
        if need_gx:
            gxp = gx_parts[p]
            gxp[:, :] = 0.0
        _rows(W, m, v, g, x, step_size, b1, c1, b2, c2, eps, inv_bc2, gxp, nx, preT,
              (n_out * p) // parts, (n_out * (p + 1)) // parts, need_gx, has_next, block)


def adam_rows_numpy(W, m, v, g, x, step_size, b1, b2, eps, bc2_sqrt, need_gx, nx):
    """:func:`adam_rows` in plain NumPy (the oracle): returns ``(gx or None, preT or None)``."""
    G = g.T @ x
    gx = g @ W if need_gx else None
    m *= b1
    m += (1 - b1) * G
    v *= b2
    v += (1 - b2) * G * G
    tiny = np.finfo(W.dtype).tiny
    m[np.abs(m) < tiny] = 0
    v[v < tiny] = 0
    W -= step_size * m / (np.sqrt(v) / bc2_sqrt + eps)
    preT = W @ nx.T if nx is not None and len(nx) else None
    return gx, preT
