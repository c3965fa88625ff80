"""What bounds the fused cause pass: its memory traffic, timed by a twin with the arithmetic cut.

``_fused_kernels.cause_pass`` at the paper's visual shape (1000 x 10800, minibatch 10) runs at
about 60-75 % of the 256-bit multiply-add ceiling (docs/pcn.md), and 512-bit vectors, a
second chain per element and prefetching did not make it faster. The twin mirrors the kernels'
blocks (``ROWS`` = 10) and tiles; it refuses to run if ``ROWS`` changes. That is what a pass bound by
moving data between L2 and the core looks like, and this script measures it directly: a
*traffic twin* of ``cause_pass`` makes exactly the same loads and stores of ``W``, ``dd``,
``c`` and the partial sums, in the same order, blocks, tiles and threads, but replaces each
tile's multiply-adds by fewer additions (the dot-product tile, 5 samples x 5 rows: 10
additions per 10 vector loads, one per stream, instead of 25 multiply-adds; the accumulation
tile, 5 rows x 5 samples: 7 additions per 10 loads and 5 stores instead of 25). On CPUs with 16
vector registers the kernels' tiles are 2 samples x 5 rows (``_fused_kernels.SAMPLES``), and the
twin makes those tiles' loads and stores (7 additions per 7 loads; 5 per 7 loads and 2 stores). Its time is
therefore what this access pattern costs on this machine with the arithmetic mostly out of the
way: if the real pass takes about as long, the traffic,
not the arithmetic, is the bound.

Printed, with the two timed alternately call by call in one process (median of the paired
ratios, as ``ab_fused.py`` does, because the machine's speed moves between processes):

- the real pass and its twin (best and median ms), the ratio real / twin;
- the bytes the tiles move between L2 and the core per pass (a count from the tiling, below),
  and the bandwidth the twin reaches with them;
- the same pass's arithmetic at the 256-bit multiply-add ceiling (``--fma-peak`` GFLOP/s,
  from ``benchmarks/fma_peak.py``), the other bound.

Usage: ``python benchmarks/traffic_bound.py [--batch 10 1 16] [--pairs 200] [--threads N]
[--fma-peak 216]``. Stop other jobs on the machine first (or ``kill -STOP`` them).
"""

from __future__ import annotations

import argparse
import os
import sys

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--batch", type=int, nargs="+", default=[10], help="minibatch sizes (10)")
    p.add_argument("--pairs", type=int, default=200, help="paired calls per batch size (200)")
    p.add_argument("--threads", type=int, default=None, help="Numba threads (all)")
    p.add_argument("--fma-peak", type=float, default=None,
                   help="256-bit multiply-add ceiling in GFLOP/s (default: measure it with "
                        "benchmarks/fma_peak.py's kernel)")
    return p.parse_args(argv)


def traffic_bytes(B: int, K: int, J: int, rows: int = 10, tile: int = 5,
                  samples: int | None = None) -> int:
    """Bytes the tiles of ``cause_pass`` move between L2 and the core in one pass.

    Per block of ``rows`` rows of ``W`` and per group of up to ``samples`` samples (the kernels'
    ``SAMPLES``: 5, or 2 on CPUs with 16 vector registers): the dot-product tiles (``samples``
    x ``tile`` rows) read the group's rows of ``dd`` once per ``tile`` rows of ``W`` and the
    block's rows once; the accumulation tiles (``tile`` rows x ``samples``) read the block's rows
    once and read and write the group's partial sums once per ``tile`` rows. float32, whole
    rows of ``J``.
    """
    if samples is None:
        from multipred.pcn._fused_kernels import SAMPLES as samples
    groups = -(-B // samples)
    row = 4 * J
    per_block = 0
    for g in range(groups):
        n = min(samples, B - samples * g)
        per_block += n * (rows // tile) + rows          # dot products: dd, then W
        per_block += rows + 2 * n * (rows // tile)      # accumulation: W, then part in and out
    return (K // rows) * per_block * row


def twin_module(samples: int | None = None):
    """The traffic twin of ``cause_pass`` with the kernels' tiles of ``samples`` samples (their
    ``SAMPLES`` by default), compiled here (not part of the package)."""
    import numpy as np
    from numba import njit, prange

    from multipred.pcn._fused_kernels import ROWS, SAMPLES, _chunk, _sum_parts
    from multipred.pcn._kernels import FASTMATH

    S = SAMPLES if samples is None else samples
    if S not in (5, 2):
        raise ValueError(f"samples must be 5 or 2 (the kernels' tiles), got {samples!r}")

    if ROWS != 10:
        raise RuntimeError(f"the traffic twin mirrors the fused kernels' blocks of 10 rows; they "
                           f"now use ROWS = {ROWS}: update benchmarks/traffic_bound.py")

    @njit(fastmath=FASTMATH, boundscheck=False, inline="always")
    def dots5x5(A, M, out, b, k):
        # one addition per load, into one accumulator per stream: no chain of additions
        # longer than the real tile's (one multiply-add per accumulator and vector)
        zero = np.zeros(1, dtype=out.dtype)[0]
        a0, a1, a2, a3, a4 = A[b], A[b + 1], A[b + 2], A[b + 3], A[b + 4]
        m0, m1, m2, m3, m4 = M[k], M[k + 1], M[k + 2], M[k + 3], M[k + 4]
        s0 = s1 = s2 = s3 = s4 = t0 = t1 = t2 = t3 = t4 = zero
        for j in range(A.shape[1]):
            s0 += a0[j]
            s1 += a1[j]
            s2 += a2[j]
            s3 += a3[j]
            s4 += a4[j]
            t0 += m0[j]
            t1 += m1[j]
            t2 += m2[j]
            t3 += m3[j]
            t4 += m4[j]
        out[b, k], out[b + 1, k + 1], out[b + 2, k + 2], out[b + 3, k + 3] = s0, s1, s2, s3
        out[b + 4, k + 4] = s4
        out[b, k + 1], out[b, k + 2], out[b, k + 3], out[b, k + 4], out[b + 1, k] = \
            t0, t1, t2, t3, t4

    @njit(fastmath=FASTMATH, boundscheck=False, inline="always")
    def dots2x5(A, M, out, b, k):
        # the AVX2 tile's loads: 2 rows of A and 5 of M per vector of columns
        zero = np.zeros(1, dtype=out.dtype)[0]
        a0, a1 = A[b], A[b + 1]
        m0, m1, m2, m3, m4 = M[k], M[k + 1], M[k + 2], M[k + 3], M[k + 4]
        s0 = s1 = t0 = t1 = t2 = t3 = t4 = zero
        for j in range(A.shape[1]):
            s0 += a0[j]
            s1 += a1[j]
            t0 += m0[j]
            t1 += m1[j]
            t2 += m2[j]
            t3 += m3[j]
            t4 += m4[j]
        out[b, k], out[b + 1, k + 1], out[b, k + 2], out[b, k + 3] = s0, s1, t0, t1
        out[b, k + 4], out[b + 1, k], out[b + 1, k + 2] = t2, t3, t4

    @njit(fastmath=FASTMATH, boundscheck=False, inline="always")
    def dots1(A, M, out, b, k):
        zero = np.zeros(1, dtype=out.dtype)[0]
        a0, m0 = A[b], M[k]
        s = zero
        for j in range(A.shape[1]):
            s += a0[j] + m0[j]
        out[b, k] = s

    @njit(fastmath=FASTMATH, boundscheck=False, inline="always")
    def dots_rows(A, M, out, k0, k1):
        B = A.shape[0]
        B5 = (B // S) * S
        for b in range(0, B5, S):
            for k in range(k0, k1, 5):
                if S == 5:
                    dots5x5(A, M, out, b, k)
                else:
                    dots2x5(A, M, out, b, k)
        for b in range(B5, B):  # leftovers: one read of A and M per row, as _dot1x5
            for k in range(k0, k1):
                dots1(A, M, out, b, k)

    @njit(fastmath=FASTMATH, boundscheck=False, inline="always")
    def axpy5(C, W, k, part, s0, s1):
        J = W.shape[1]
        w0, w1, w2, w3, w4 = W[k], W[k + 1], W[k + 2], W[k + 3], W[k + 4]
        if s1 - s0 == 5:
            p0, p1, p2, p3, p4 = part[s0], part[s0 + 1], part[s0 + 2], part[s0 + 3], part[s0 + 4]
            for j in range(J):
                x0, x1 = w0[j], w1[j]
                p0[j] += x0 + x1
                p1[j] += w2[j] + w3[j]
                p2[j] += w4[j]
                p3[j] += x0
                p4[j] += x1
        elif s1 - s0 == 2:
            p0, p1 = part[s0], part[s0 + 1]
            for j in range(J):
                p0[j] += (w0[j] + w1[j]) + w2[j]
                p1[j] += w3[j] + w4[j]
        else:
            for b in range(s0, s1):
                pb = part[b]
                for j in range(J):
                    pb[j] += (w0[j] + w1[j]) + (w2[j] + w3[j]) + w4[j]

    @njit(fastmath=FASTMATH, parallel=True, boundscheck=False)
    def cause_pass_traffic(W, dd, c, lr, e_above, back, a_next, parts):
        K = W.shape[0]
        two = 2.0
        n_chunks = parts.shape[0]
        for ch in prange(n_chunks):
            part = parts[ch]
            part[:, :] = 0
            r0, r1 = _chunk(K, ch, n_chunks)
            for k0 in range(r0, r1, ROWS):
                k1 = min(r1, k0 + ROWS)
                dots_rows(dd, W, back, k0, k1)
                for b in range(c.shape[0]):
                    for k in range(k0, k1):
                        c[b, k] -= lr * (two * e_above[b, k] - two * back[b, k])
                for k in range(k0, k1, 5):
                    for b in range(0, c.shape[0], S):
                        axpy5(c, W, k, part, b, min(c.shape[0], b + S))
        _sum_parts(parts, a_next)

    return cause_pass_traffic


def fma_peak_gflops() -> float:
    """The 256-bit register-only multiply-add ceiling on all cores (``fma_peak.py``'s kernel)."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import fma_peak

    return fma_peak.fma_peak(8, os.cpu_count())


def main(argv=None):
    args = parse(argv)
    sys.path.insert(0, ROOT)
    import numba
    import numpy as np

    if args.threads:
        numba.set_num_threads(args.threads)
    from multipred.pcn import _fused_kernels as fk
    from multipred.pcn import _memory as mem

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from ab_fused import paired  # one call of each side, alternating, as ab_fused times them

    twin = twin_module()
    peak = args.fma_peak if args.fma_peak else fma_peak_gflops()
    print(f"cause_pass against its traffic twin: numba threads {numba.get_num_threads()}, load "
          f"average {os.getloadavg()[0]:.2f}; 256-bit multiply-add ceiling {peak:.0f} GFLOP/s")
    rng = np.random.default_rng(0)
    K, J = 1000, 10800
    W = mem.copy(rng.standard_normal((K, J)).astype(np.float32) * 0.01)
    for B in args.batch:
        dd = mem.copy(rng.standard_normal((B, J)).astype(np.float32) * 0.01)
        c = mem.copy(rng.standard_normal((B, K)).astype(np.float32))
        above = mem.copy(rng.standard_normal((B, K)).astype(np.float32))
        back = mem.empty((B, K), np.float32)
        a = mem.empty((B, J), np.float32)
        parts = mem.empty((fk.CHUNKS, B, J), np.float32)
        lr = np.float32(0)  # the causes stay put, so every call does the same work
        args_ = (W, dd, c, lr, above, back, a, parts)
        fns = [lambda f=f, args_=args_: f(*args_) for f in (twin, fk.cause_pass)]
        for f in fns:
            f()
        tw, real = (np.asarray(t) for t in paired(fns, args.pairs))
        nbytes = traffic_bytes(B, K, J)
        flop = 4.0 * B * K * J
        print(f"  minibatch {B}: real {real.min() * 1e3:.2f} ms best, {np.median(real) * 1e3:.2f} "
              f"median; twin {tw.min() * 1e3:.2f} best, {np.median(tw) * 1e3:.2f} median; "
              f"real / twin {np.median(real / tw):.3f} (median of {real.size} paired ratios)")
        print(f"    traffic {nbytes / 1e6:.0f} MB per pass between L2 and the core: the twin "
              f"moves it at {nbytes / np.median(tw) / 1e9:.0f} GB/s, the real pass at "
              f"{nbytes / np.median(real) / 1e9:.0f} GB/s")
        print(f"    arithmetic {flop / 1e6:.0f} MFLOP: {flop / peak / 1e6:.2f} ms at the 256-bit "
              f"ceiling; the real pass reaches {flop / np.median(real) / 1e9:.0f} GFLOP/s "
              f"({flop / np.median(real) / 1e9 / peak:.0%} of it)")


if __name__ == "__main__":
    main()
