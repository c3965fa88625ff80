"""The working tree's JMVAE Adam kernel against another revision's, paired call by call.

The companion of ``ab_fused.py`` (same pairing, same report) for
``multipred/baselines/_adam_kernels.py``: it loads that file as it is at ``--against`` (a git
revision, default ``HEAD``) beside the working tree's, checks that both give the same weights,
moments and next product to float32 rounding, and alternates single calls (the order flipped
every pair) of the kernel's three calls at the paper's sizes, each on three sets of weights in
turn so that none is in cache (as inside a training step):

- the first layer (1000 x 10800) with the next minibatch's product;
- the decoder's last layer (10800 x 1000) with the input gradient;
- the first layer with a one-sample gradient and nothing else (Adam's own arithmetic).

With ``--fits N`` it also alternates N one-epoch ``JMVAE.fit`` calls (300 random samples,
batch 10, 30 steps) on one model with the kernel switched between the two revisions, for
``--kind`` kl or zero: the gain inside a real step, where the caches hold other things.

Usage: ``python benchmarks/ab_adam.py [--against REV] [--pairs 60] [--fits 8] [--kind kl]``.
Stop other jobs on the machine first (or ``kill -STOP`` them). Measured with it: docs/jmvae.md,
"Whole rows".
"""

from __future__ import annotations

import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.join(HERE, "..")
PAPER = {"visual": [1000, 300], "tactile": [50, 20]}
#: (label, rows, columns, batch, input gradient, next minibatch)
CALLS = [("first layer + next product", 1000, 10800, 10, False, 10),
         ("decoder + input gradient", 10800, 1000, 10, True, 0),
         ("first layer, Adam only (1 sample)", 1000, 10800, 1, False, 0)]


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--against", default="HEAD", help="git revision to compare with (HEAD)")
    p.add_argument("--pairs", type=int, default=60, help="paired calls per kernel call (60)")
    p.add_argument("--fits", type=int, default=0,
                   help="also N paired one-epoch JMVAE.fit calls (0: none; needs torch)")
    p.add_argument("--kind", choices=["kl", "zero"], default="kl", help="JMVAE for --fits")
    return p.parse_args(argv)


def _rotating_calls(mods, sets, rest):
    """One zero-argument call per module of ``adam_rows(*W_m_v, *rest)``, each call on the next
    of the weight sets (shared between the two, so that neither finds its weights in cache)."""
    turn = [0]

    def call(mod):
        S = sets[turn[0] % len(sets)]
        turn[0] += 1
        mod.adam_rows(*S, *rest)

    return [lambda mod=mod: call(mod) for mod in mods]


def main(argv=None):
    args = parse(argv)
    sys.path.insert(0, ROOT)
    sys.path.insert(0, HERE)
    import numba
    import numpy as np
    from ab_fused import module_at, paired, report

    from multipred.baselines import _adam_kernels as tree

    rev = module_at(args.against, "multipred/baselines/_adam_kernels.py", "_ab_adam_kernels")
    parts = numba.get_num_threads()
    f32 = np.float32
    scalars = (f32(1e-4), f32(0.9), f32(0.1), f32(0.999), f32(1e-3), f32(1e-8), f32(30.0))
    print(f"JMVAE Adam kernel: working tree against {args.against}, numba threads {parts}, "
          f"load average {os.getloadavg()[0]:.2f}")
    rng = np.random.default_rng(0)
    for label, n_out, n_in, K, need_gx, Kn in CALLS:
        g = rng.random((K, n_out), dtype=f32)
        x = rng.random((K, n_in), dtype=f32)
        nx = rng.random((Kn, n_in), dtype=f32)
        sets = [[rng.random((n_out, n_in), dtype=f32) * f32(0.01) for _ in range(3)]
                for _ in range(3)]
        gxp = np.zeros((parts if need_gx else 0, K, n_in), f32)
        pre = np.zeros((n_out, Kn), f32)
        outs = []
        for mod in (rev, tree):  # compiles both; the same start, compared after one call
            S, p, q = [a.copy() for a in sets[0]], pre.copy(), gxp.copy()
            mod.adam_rows(*S, g, x, *scalars, q, nx, p, parts)
            outs.append(S + [p, q.sum(0)])
        rel = max(float(np.abs(a - b).max() / max(float(np.abs(a).max()), 1e-30))
                  for a, b in zip(*outs) if a.size)
        print(f"{label} ({n_out} x {n_in}, batch {K}): largest relative difference {rel:.2g}")
        report(label, np, paired(_rotating_calls((rev, tree), sets, (g, x, *scalars, gxp, nx,
                                                                      pre, parts)), args.pairs))

    if args.fits:
        from multipred.baselines import JMVAE
        from multipred.baselines import _jmvae_nets as nets

        data = {"visual": rng.random((300, 10800), dtype=f32),
                "tactile": rng.random((300, 72), dtype=f32)}
        model = JMVAE(kind=args.kind, modalities=PAPER, latent=100, n_threads=parts, seed=0)
        kernels = (rev.adam_rows, tree.adam_rows)

        def fit(k):
            nets.adam_rows = kernels[k]
            model.fit(data, epochs=1, progress=False)

        try:
            model.fit({m: v[:20] for m, v in data.items()}, epochs=1, progress=False)
            for k in (0, 1):  # compile and warm both inside a step
                nets.adam_rows = kernels[k]
                model.fit({m: v[:20] for m, v in data.items()}, epochs=1, progress=False)
            t = paired([lambda: fit(0), lambda: fit(1)], args.fits)
        finally:
            nets.adam_rows = tree.adam_rows
        steps = len(next(iter(data.values()))) // 10
        report(f"JMVAE-{args.kind} fit, one epoch of {steps} steps, per step", np,
               tuple([s / steps for s in side] for side in t))


if __name__ == "__main__":
    main()
