"""The JMVAE's three large products at batch 10 against the memory traffic they cannot avoid.

At the paper's sizes every JMVAE step runs, for each 10800 x 1000 weight matrix (the visual
branch of the joint encoder, of the visual encoder in JMVAE-kl, and the decoder's visual output
layer), a forward product, the weight gradient ``g.T @ x`` and, for the decoder, the input
gradient ``g @ W``. With 10 rows each of these touches the 43 MB matrix once and does little
else, so its floor is the time to stream 43 MB: a read (forward, input gradient) or a write
(weight gradient, ``out=`` an existing buffer). The script times each product as the library
calls it, beside a plain read (``W.sum()``) and a plain write (``W.fill_()``) of the same
matrix, and a few other ways of calling the same product (the other storage order, ``addmm``),
all alternating in one process so the ratios are comparable.

Run: ``python benchmarks/jmvae_layers.py [--reps 30] [--threads 2]``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np


def best_ms(fn, reps):
    """Median of ``reps`` timed calls after two warm-ups, in ms."""
    fn()
    fn()
    t = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(t))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--reps", type=int, default=30)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--batch", type=int, default=10)
    a = p.parse_args(argv)

    import torch
    import torch.nn.functional as F

    torch.set_num_threads(a.threads)
    torch.set_flush_denormal(True)
    g = torch.Generator().manual_seed(0)
    n_in, n_out, m = 10800, 1000, a.batch
    W = torch.rand(n_out, n_in, generator=g) - 0.5          # encoder layer: (out, in)
    Wt = W.t().contiguous()                                  # the same, stored (in, out)
    D = torch.rand(n_in, n_out, generator=g) - 0.5          # decoder output layer: (10800, 1000)
    Dt = D.t().contiguous()
    b_enc, b_dec = torch.zeros(n_out), torch.zeros(n_in)
    x = torch.rand(m, n_in, generator=g)                    # visual input
    h = torch.rand(m, n_out, generator=g)                   # decoder's hidden layer
    g_enc = torch.rand(m, n_out, generator=g)               # gradient at the encoder's output
    g_dec = torch.rand(m, n_in, generator=g)                # gradient at the decoder's output
    grad = torch.empty_like(W)
    grad_d = torch.empty_like(D)
    mb = W.numel() * 4 / 1e6

    cases = {
        "read W (W.sum)": lambda: W.sum(),
        "write W (fill_)": lambda: grad.fill_(0.0),
        "enc forward F.linear(x, W, b)": lambda: F.linear(x, W, b_enc),
        "enc forward x @ Wt (in, out storage)": lambda: torch.addmm(b_enc, x, Wt),
        "enc dW mm(g.T, x, out=)": lambda: torch.mm(g_enc.t(), x, out=grad),
        "enc dW mm(x.T, g, out=) (in, out storage)": lambda: torch.mm(x.t(), g_enc, out=Wt),
        "dec forward F.linear(h, D, b)": lambda: F.linear(h, D, b_dec),
        "dec forward h @ Dt (in, out storage)": lambda: torch.addmm(b_dec, h, Dt),
        "dec dX g @ D": lambda: g_dec @ D,
        "dec dX g @ Dt.T (in, out storage)": lambda: g_dec @ Dt.t(),
        "dec dW mm(g.T, h, out=)": lambda: torch.mm(g_dec.t(), h, out=grad_d),
        "dec dW mm(h.T, g, out=) (in, out storage)": lambda: torch.mm(h.t(), g_dec, out=Dt),
    }
    times = {k: [] for k in cases}
    for _ in range(3):  # alternate the cases so slow phases of the machine hit them all
        for k, fn in cases.items():
            times[k].append(best_ms(fn, a.reps))
    read = min(times["read W (W.sum)"])
    write = min(times["write W (fill_)"])
    print(f"batch {m}, {a.threads} threads, {n_out} x {n_in} float32 ({mb:.1f} MB); "
          f"best of 3 medians of {a.reps} calls")
    print(f"{'product':45s} {'ms':>7s} {'GB/s':>6s} {'x floor':>8s}")
    for k, v in times.items():
        t = min(v)
        floor = write if ("dW" in k or "write" in k) else read
        print(f"{k:45s} {t:7.2f} {mb / t:6.1f} {t / floor:8.2f}")


if __name__ == "__main__":
    main()
