"""Where a MultiPredNet training epoch's time goes, at the paper configuration.

Times one epoch of 100 samples (best of ``--rounds``) with the engine's phases and the fused
kernels wrapped by timers: ``Engine.errors`` / ``update`` / ``weight_update`` and each call of
``cause_pass`` (by layer height), ``rank_forward`` and ``forward_rows``. The wrappers cost a few
microseconds per call against milliseconds per kernel. Prints each as a share of the epoch, so a
reader sees how much of a cause update the visual layer's fused pass is and what is left for
the rest.

Usage: ``python benchmarks/pcn_breakdown.py [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

PAPER = {"modalities": {"visual": [1000, 300], "tactile": [50, 20]}, "latent": 100}
DIMS = {"visual": 10800, "tactile": 72}


class _Timed:
    """A stand-in for ``_fused_kernels`` in the engine's namespace whose kernels are timed."""

    def __init__(self, module, totals):
        self._module = module
        self._totals = totals

    def __getattr__(self, name):
        value = getattr(self._module, name)
        if not callable(value):
            return value
        totals = self._totals

        def timed(*args):
            t0 = time.perf_counter()
            out = value(*args)
            key = f"{name} ({args[0].shape[0]} x {args[0].shape[1]})" if name == "cause_pass" \
                else name
            totals[key] = totals.get(key, 0.0) + time.perf_counter() - t0
            return out
        return timed


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--rounds", type=int, default=4)
    args = p.parse_args(argv)
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    import numpy as np

    from multipred import MultiPredNet
    from multipred.data import make_synthetic
    from multipred.pcn import _fused_kernels
    from multipred.pcn import engine as engine_module

    data = make_synthetic(100, dims=DIMS, seed=0)[0]
    data = {m: np.ascontiguousarray(a, dtype=np.float32) for m, a in data.items()}
    net = MultiPredNet(**PAPER, seed=0).initialize(DIMS)
    net.fit({m: a[:10] for m, a in data.items()}, epochs=1, shuffle=False, progress=False)

    totals: dict = {}
    engine_module._fused_kernels = _Timed(_fused_kernels, totals)
    for meth in ("errors", "update", "weight_update"):
        orig = getattr(engine_module.Engine, meth)

        def phase(self, *a, _orig=orig, _key=f"Engine.{meth}", **k):
            t0 = time.perf_counter()
            out = _orig(self, *a, **k)
            totals[_key] = totals.get(_key, 0.0) + time.perf_counter() - t0
            return out
        setattr(engine_module.Engine, meth, phase)

    best = None
    for _ in range(args.rounds):
        totals.clear()
        t0 = time.perf_counter()
        net.fit(data, epochs=1, shuffle=False, progress=False, reset_causes=True)
        wall = time.perf_counter() - t0
        if best is None or wall < best[0]:
            best = (wall, dict(totals))
    wall, parts = best
    n_updates = 10 * 21  # 10 minibatches x (20 cause updates + the final errors)
    print(f"one epoch of 100 samples, paper configuration: {wall:.3f} s ({100 / wall:.1f} "
          f"samples/s), {wall / n_updates * 1e3:.2f} ms per cause update; "
          f"load average {os.getloadavg()[0]:.2f}")
    for k, v in sorted(parts.items(), key=lambda kv: -kv[1]):
        print(f"  {k:32s} {v * 1e3:8.1f} ms  {v / wall:6.1%}")
    print("(Engine.update contains the cause_pass calls; Engine.weight_update contains "
          "rank_forward)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
