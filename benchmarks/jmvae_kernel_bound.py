"""What bounds the fused gradient + Adam kernel of the JMVAE baselines: memory or arithmetic.

For each of the kernel's three calls at the paper's sizes (batch 10, float32, the machine's
Numba threads) it times, side by side in one process:

* ``from memory``: the call on 10800 x 1000 weights and moments, cycling through three sets so
  that none is in cache (as inside a training step, where Adam's stream evicts them);
* ``in cache``: the same work on a tenth of the rows, ten times over, whose weights and moments
  stay in the CPU's cache (its arithmetic with almost no memory traffic);
* ``traffic``: the six passes over W, m and v the call must make, at the rate torch's own fused
  Adam reaches on the same arrays (measured here, 7 passes).

The larger of ``in cache`` and ``traffic`` is the call's bound; the script prints the call
against it. The calls: a first layer (1000 x 10800) with the next minibatch's product, the
decoder's last layer (10800 x 1000) with its input gradient, and both with a one-sample
gradient and nothing else (Adam's own arithmetic).

Run: ``python benchmarks/jmvae_kernel_bound.py`` (about a minute).
"""

from __future__ import annotations

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from multipred.baselines._adam_kernels import adam_rows

F32 = np.float32
SCALARS = (F32(1e-4), F32(0.9), F32(0.1), F32(0.999), F32(1e-3), F32(1e-8), F32(30.0))
CASES = [("first layer + next product", 1000, 10800, 10, False, 10),
         ("first layer, Adam only (1 sample)", 1000, 10800, 1, False, 0),
         ("decoder + input gradient", 10800, 1000, 10, True, 0),
         ("decoder, Adam only (1 sample)", 10800, 1000, 1, False, 0)]


def torch_adam_rate(sets, reps):
    """Bytes per second of torch's fused Adam (7 float32 passes) on one set of these arrays."""
    import torch

    W, m, v = (torch.from_numpy(a) for a in sets[0])
    g = torch.rand_like(W)
    step = torch.tensor(5.0)
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        torch._fused_adam_([W], [g], [m], [v], [], [step], amsgrad=False, lr=1e-4, beta1=0.9,
                           beta2=0.999, weight_decay=0.0, eps=1e-8, maximize=False,
                           grad_scale=None, found_inf=None)
        times.append(time.perf_counter() - t)
    return 7 * 4 * W.numel() / np.median(times)


def main(reps=8):
    import numba

    parts = numba.get_num_threads()
    rng = np.random.default_rng(0)
    print(f"numba {numba.__version__}, {parts} threads, load average {os.getloadavg()[0]:.2f}; "
          f"medians of {reps} rounds\n")
    rate = None
    for label, n_out, n_in, K, need_gx, Kn in CASES:
        g = rng.random((K, n_out), dtype=F32)
        x = rng.random((K, n_in), dtype=F32)
        nx = rng.random((Kn, n_in), dtype=F32)
        gxp = np.zeros((parts if need_gx else 0, K, n_in), F32)
        big = [[rng.random((n_out, n_in), dtype=F32) * F32(0.01) for _ in range(3)]
               for _ in range(3)]
        rows = n_out // 10
        small = [rng.random((rows, n_in), dtype=F32) * F32(0.01) for _ in range(3)]
        gs = np.ascontiguousarray(g[:, :rows])
        pre, pre_s = np.zeros((n_out, Kn), F32), np.zeros((rows, Kn), F32)
        if rate is None:
            rate = torch_adam_rate(big, reps)
        adam_rows(*big[0], g, x, *SCALARS, gxp, nx, pre, parts)  # compile, warm
        adam_rows(*small, gs, x, *SCALARS, gxp, nx, pre_s, parts)
        mem, hot = [], []
        for _ in range(reps):  # alternate the two settings
            for S in big:
                t = time.perf_counter()
                adam_rows(*S, g, x, *SCALARS, gxp, nx, pre, parts)
                mem.append(time.perf_counter() - t)
            t = time.perf_counter()
            for _ in range(10):
                adam_rows(*small, gs, x, *SCALARS, gxp, nx, pre_s, parts)
            hot.append(time.perf_counter() - t)
        t_mem, t_hot = np.median(mem), np.median(hot)
        traffic = 6 * 4 * n_out * n_in / rate
        bound = max(t_hot, traffic)
        which = "arithmetic" if t_hot >= traffic else "traffic"
        print(f"{label:36s} from memory {t_mem * 1e3:6.2f} ms | in cache {t_hot * 1e3:6.2f} ms | "
              f"6 passes at {rate / 1e9:.1f} GB/s {traffic * 1e3:5.2f} ms | bound: {which}, "
              f"x{t_mem / bound:.2f} of it")
    return 0


if __name__ == "__main__":
    sys.exit(main())
