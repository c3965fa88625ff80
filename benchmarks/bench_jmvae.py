"""JMVAE training speed at the paper's sizes (visual 10800 -> 1000 -> 300, tactile 72 -> 50 -> 20,
latent 100; 2400 samples, minibatch 10), for JMVAE-zero and JMVAE-kl.

Each configuration trains for a fraction of an epoch (``--steps`` minibatches after warm-up
steps) and the epoch and 200-epoch times are extrapolated from the measured time per step (the
script says so in its output). Side by side in one run it times:

* ``library``: the step as ``fit`` runs it: the three large weights updated inside the backward
  pass by the fused gradient + Adam kernel (``multipred.baselines._adam_kernels``), the next
  minibatch announced so the first layers precompute its product, every other parameter with
  in-place gradient buffers and torch's fused Adam;
* ``in-place grads + fused Adam``: the previous library step (torch's fused Adam for every
  parameter), and the textbook torch loop (fresh gradients each step, ``zero_grad()``, torch's
  default Adam) with the mixed variants;
* a breakdown of every step into forward + backward (which holds the fused kernel) and
  ``opt.step()``, with the bytes an Adam step must move and the time that takes at the measured
  copy bandwidth (the floor);
* the library step with 1 and 2 torch threads, and ``transform`` throughput.

Run: ``python benchmarks/bench_jmvae.py`` (about 5 minutes) or ``--quick`` (a short smoke run).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from multipred.baselines import JMVAE

PAPER = {"visual": [1000, 300], "tactile": [50, 20]}
DIMS = {"visual": 10800, "tactile": 72}
TARGET_MIN = 15.0


def make_data(n, seed=0):
    rng = np.random.default_rng(seed)
    return {m: rng.uniform(0, 1, (n, d)).astype(np.float32) for m, d in DIMS.items()}


def build(kind, data, threads):
    import torch

    m = JMVAE(kind=kind, modalities=PAPER, latent=100, n_threads=threads, seed=0)
    m._build({k: v.shape[1] for k, v in data.items()})
    m._noise = torch.Generator().manual_seed(1)
    return m


def batches(data, batch, steps, seed=0):
    import torch

    n = len(next(iter(data.values())))
    order = np.random.default_rng(seed).permutation(n)
    T = {k: torch.from_numpy(v) for k, v in data.items()}
    for s in range(steps):
        idx = torch.from_numpy(order[(s * batch) % n:(s * batch) % n + batch])
        yield [T[k].index_select(0, idx) for k in DIMS]


def time_variant(kind, data, *, direct, fused, threads, batch, steps, warm, kernel=False):
    """Seconds per minibatch step; also (fwd+bwd, optimizer) seconds per step and the number of
    parameters the fused kernel updates."""
    import torch

    from multipred.baselines import _jmvae_losses as L

    m = build(kind, data, threads)
    net = m._net
    names = list(DIMS)
    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        opt = torch.optim.Adam(net.parameters(), lr=m.lr, fused=fused or None)
        net.train()
        net.set_direct(direct)
        in_kernel = net.set_fused_adam(opt, JMVAE.fused_update_min) if kernel else []
        t_fb = t_opt = 0.0
        total = None
        mbs = list(batches(data, batch, warm + steps + 1))
        for i, xs in enumerate(mbs[:-1]):
            if i == warm:
                total = time.perf_counter()
                t_fb = t_opt = 0.0
            t0 = time.perf_counter()
            if direct:
                net.begin_step()
            else:
                opt.zero_grad()  # set_to_none=True, torch's default
            loss = m._terms(L, net, names, xs, 1.0)["loss"]
            if in_kernel:
                net.expect_inputs(dict(zip(names, mbs[i + 1])))
            loss.backward()
            t1 = time.perf_counter()
            opt.step()
            t2 = time.perf_counter()
            t_fb += t1 - t0
            t_opt += t2 - t1
        total = time.perf_counter() - total
        n_params = sum(p.numel() for p in net.parameters())
        n_kernel = sum(layer.weight.numel() for layer in in_kernel)
        net.set_direct(False)
    finally:
        torch.set_num_threads(old)
    return total / steps, t_fb / steps, t_opt / steps, n_params, n_kernel


def copy_bandwidth(threads):
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        a = torch.ones(64 * 2**20)  # 256 MB
        b = torch.empty_like(a)
        best = np.inf
        for _ in range(5):
            t = time.perf_counter()
            b.copy_(a)
            best = min(best, time.perf_counter() - t)
    finally:
        torch.set_num_threads(old)
    return 2 * a.numel() * 4 / best  # bytes read + written per second


def time_transform(kind, data, threads):
    m = build(kind, data, threads)
    m.transform({k: v[:50] for k, v in data.items()})
    t = time.perf_counter()
    m.transform(data)
    return len(data["visual"]) / (time.perf_counter() - t)


def time_fit(kind, data, threads, batch, steps):
    """Seconds per step of ``JMVAE.fit`` itself: one epoch on ``steps * batch`` samples."""
    sub = {k: v[:steps * batch] for k, v in data.items()}
    m = JMVAE(kind=kind, modalities=PAPER, latent=100, n_threads=threads, seed=0)
    m.fit({k: v[:2 * batch] for k, v in data.items()}, epochs=1, batch_size=batch,
          progress=False)  # builds the network and Adam state
    t = time.perf_counter()
    m.fit(sub, epochs=1, batch_size=batch, progress=False)
    return (time.perf_counter() - t) / steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="a short smoke run (few steps)")
    ap.add_argument("--samples", type=int, default=2400)
    ap.add_argument("--batch", type=int, default=10)
    ap.add_argument("--epochs", type=int, default=200)
    ap.add_argument("--steps", type=int, default=None, help="timed minibatches per config")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--kind", choices=["zero", "kl", "both"], default="both")
    args = ap.parse_args(argv)
    steps = args.steps or (4 if args.quick else 30)
    warm = 3 if args.quick else 5
    reps = 1 if args.quick else 2
    samples = 200 if args.quick else args.samples
    data = make_data(samples)
    steps_per_epoch = -(-args.samples // args.batch)
    import torch

    print(f"torch {torch.__version__}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f}; {args.samples} samples, batch {args.batch} "
          f"({steps_per_epoch} steps/epoch), {args.epochs} epochs")
    print(f"timed {steps} minibatch steps per configuration after {warm} warm-up steps; "
          f"epoch and {args.epochs}-epoch times are EXTRAPOLATED from the time per step\n")
    bw = copy_bandwidth(args.threads)
    print(f"torch copy bandwidth ({args.threads} threads, 256 MB): {bw / 1e9:.1f} GB/s "
          f"(read + write)\n")
    time_variant("zero", data, direct=True, fused=True, threads=args.threads,
                 batch=args.batch, steps=1, warm=warm, kernel=True)  # warm-up, not reported

    variants = [("library (fused gradient + Adam kernel)", True, True, True),
                ("in-place grads + fused Adam", True, True, False),
                ("autograd + fused Adam", False, True, False),
                ("in-place grads + foreach Adam", True, False, False),
                ("autograd + foreach Adam (textbook)", False, False, False)]
    summary = {}
    kinds = ("zero", "kl") if args.kind == "both" else (args.kind,)
    for kind in kinds:
        print(f"JMVAE-{kind}")
        best = {}
        for _ in range(reps):  # alternate the variants; keep each one's fastest repetition
            for label, direct, fused, kernel in variants:
                r = time_variant(kind, data, direct=direct, fused=fused, threads=args.threads,
                                 batch=args.batch, steps=steps, warm=warm, kernel=kernel)
                if label not in best or r[0] < best[label][0]:
                    best[label] = r
        lib = variants[0][0]
        ref = best[lib][0]
        for label, (step, fb, opt, _n, _k) in best.items():
            epoch = step * steps_per_epoch
            print(f"  {label:38s} {step * 1e3:7.1f} ms/step (fwd+bwd {fb * 1e3:6.1f}, Adam "
                  f"{opt * 1e3:6.1f})  epoch {epoch:6.1f} s  {args.epochs} epochs "
                  f"{epoch * args.epochs / 60:6.1f} min  x{step / ref:4.2f} of library")
        step, fb, opt, n_params, n_kernel = summary[kind] = best[lib]
        old_step, _fb, old_opt, _n, _k = best[variants[1][0]]
        print(f"  parameters {n_params / 1e6:.1f} M; torch's fused Adam over all of them moves "
              f"{28 * n_params / 1e9:.2f} GB a step (7 x 4 B x params) in {old_opt * 1e3:.1f} ms "
              f"({28 * n_params / old_opt / 1e9:.1f} GB/s)")
        floor_bytes = 24 * n_kernel + 28 * (n_params - n_kernel)
        rate = max(bw, 28 * n_params / old_opt)  # the faster of a copy and torch's own Adam
        print(f"  library: {n_kernel / 1e6:.1f} M parameters in the kernel (6 x 4 B each: W, m, v "
              f"read and written once), {(n_params - n_kernel) / 1e6:.1f} M in torch's Adam: "
              f"{floor_bytes / 1e9:.2f} GB a step of Adam traffic, {floor_bytes / rate * 1e3:.1f} "
              f"ms at {rate / 1e9:.1f} GB/s (the faster of the copy and torch's Adam above); the "
              f"step is {step * 1e3:.1f} ms (x{step * rate / floor_bytes:.2f} of that floor), the "
              f"previous library step {old_step * 1e3:.1f} ms (x{old_step / step:.2f} of this one)")
        n_fit = min(steps, samples // args.batch)
        t_fit = time_fit(kind, data, args.threads, args.batch, n_fit)
        print(f"  JMVAE.fit itself, one epoch of {n_fit} steps: {t_fit * 1e3:.1f} ms/step "
              f"(includes validation, the per-epoch snapshot and the history; "
              f"x{t_fit / step:.2f} of the bare step)")
        other = 1 if args.threads != 1 else 2
        s1 = min(time_variant(kind, data, direct=True, fused=True, threads=other,
                              batch=args.batch, steps=steps, warm=warm, kernel=True)[0]
                 for _ in range(reps))
        print(f"  library with {other} thread(s): {s1 * 1e3:.1f} ms/step "
              f"(x{s1 / step:.2f} of {args.threads} threads)")
        print(f"  transform: {time_transform(kind, data, args.threads):.0f} samples/s "
              f"({samples} samples)\n")

    for kind, (step, *_rest) in summary.items():
        total = step * steps_per_epoch * args.epochs / 60
        verdict = "meets" if total < TARGET_MIN else "misses"
        print(f"projected {args.epochs}-epoch JMVAE-{kind} training: {total:.1f} min "
              f"({verdict} the {TARGET_MIN:.0f}-minute target)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
