"""The working tree's fused kernels against another revision's, paired call by call in one process.

On the shared 2-core machines the speed of the same script moved by up to 1.7x between one
process and the next (docs/pcn.md, "Fifth run"), so a change to a kernel worth 5 % cannot be
seen by timing two separate runs. This script loads ``multipred/pcn/_kernels.py`` and
``_fused_kernels.py`` as they are at ``--against`` (a git revision, default ``HEAD``) beside the
working tree's, checks that both give the same result to float32 rounding, and then alternates
single calls of each (ABAB..., the order flipped every round) so that both see the same machine.
It prints, for each batch size, the median of the per-pair time ratios (above 1: the working
tree is faster) and each side's best and median time:

- ``cause_pass``: the visual layer's fused inference step at the paper's shape (1000 x 10800);
- ``epoch`` (with ``--epochs N``): N alternating training epochs of 100 samples at the paper
  configuration, the same model and start weights, the engine switched between the two kernel
  modules.

Usage: ``python benchmarks/ab_fused.py [--against REV] [--batch 10 1 16] [--pairs 200]
[--threads N] [--epochs 8]``. Stop other jobs on the machine first (or ``kill -STOP`` them).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
PAPER = {"modalities": {"visual": [1000, 300], "tactile": [50, 20]}, "latent": 100}
DIMS = {"visual": 10800, "tactile": 72}


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--against", default="HEAD", help="git revision to compare with (HEAD)")
    p.add_argument("--batch", type=int, nargs="+", default=[10], help="minibatch sizes (10)")
    p.add_argument("--pairs", type=int, default=200, help="paired calls per batch size (200)")
    p.add_argument("--threads", type=int, default=None, help="Numba threads (all)")
    p.add_argument("--epochs", type=int, default=0,
                   help="also N paired training epochs of 100 samples (0: none)")
    return p.parse_args(argv)


def module_at(rev: str, relpath: str, name: str, replace=()):
    """The module ``relpath`` (e.g. ``multipred/pcn/_kernels.py``) as it is at git revision
    ``rev``, compiled under the module name ``name`` without Numba's on-disk cache (two sources,
    one qualified name); ``replace``: ``(old, new)`` source edits made first (imports)."""
    try:
        src = subprocess.run(["git", "-C", ROOT, "show", f"{rev}:{relpath}"],
                             check=True, capture_output=True, text=True).stdout
    except subprocess.CalledProcessError as err:
        raise SystemExit(f"{os.path.basename(sys.argv[0])}: cannot read {relpath} at revision "
                         f"{rev!r}: {err.stderr.strip()}") from None
    for old, new in (*replace, ("cache=True", "cache=False")):
        src = src.replace(old, new)
    path = os.path.join(tempfile.mkdtemp(prefix="ab_"), f"{name}.py")
    with open(path, "w") as f:
        f.write(src)
    spec = importlib.util.spec_from_file_location(name, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod
    spec.loader.exec_module(mod)
    return mod


def revision_kernels(rev: str):
    """The ``_fused_kernels`` module compiled from ``rev``'s source, importing ``rev``'s
    ``_kernels`` (not cached)."""
    module_at(rev, "multipred/pcn/_kernels.py", "_ab_kernels")
    return module_at(rev, "multipred/pcn/_fused_kernels.py", "_ab_fused_kernels",
                     replace=[("from multipred.pcn._kernels import", "from _ab_kernels import")])


def paired(fns, pairs, setup=None):
    """Alternate one call of each of the two functions ``pairs`` times; times per side.

    ``setup(k)``, if given, runs untimed before each call of ``fns[k]``.
    """
    times = ([], [])
    for i in range(pairs):
        order = (0, 1) if i % 2 == 0 else (1, 0)
        for k in order:
            if setup is not None:
                setup(k)
            t = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t)
    return times


def report(label, np, times, unit_scale=1e3, unit="ms"):
    old, new = (np.asarray(t) for t in times)
    print(f"  {label}: against {np.median(old / new):.3f}x (median of {old.size} paired "
          f"ratios; above 1 = working tree faster); working tree best {new.min() * unit_scale:.2f} "
          f"median {np.median(new) * unit_scale:.2f} {unit}, revision best "
          f"{old.min() * unit_scale:.2f} median {np.median(old) * unit_scale:.2f} {unit}")


def main(argv=None):
    args = parse(argv)
    sys.path.insert(0, ROOT)
    import numba
    import numpy as np

    if args.threads:
        numba.set_num_threads(args.threads)
    from multipred.pcn import _fused_kernels as tree
    from multipred.pcn import _memory as mem
    from multipred.pcn import engine

    rev = revision_kernels(args.against)
    print(f"fused kernels: working tree against {args.against}, numba threads "
          f"{numba.get_num_threads()}, load average {os.getloadavg()[0]:.2f}")
    rng = np.random.default_rng(0)
    K, J = 1000, 10800
    W = mem.copy(rng.standard_normal((K, J)).astype(np.float32) * 0.01)
    for B in args.batch:
        dd = mem.copy(rng.standard_normal((B, J)).astype(np.float32))
        c0 = mem.copy(rng.standard_normal((B, K)).astype(np.float32))
        above = mem.copy(rng.standard_normal((B, K)).astype(np.float32))
        back = mem.empty((B, K), np.float32)
        parts = mem.empty((tree.CHUNKS, B, J), np.float32)
        outs = []
        for mod in (rev, tree):
            c, a = c0.copy(), mem.empty((B, J), np.float32)
            mod.cause_pass(W, dd, c, np.float32(1e-3), above, back, a, parts)
            outs.append((c, a))
        diff = max(float(np.abs(outs[0][i] - outs[1][i]).max()) for i in (0, 1))
        scale = max(float(np.abs(outs[0][i]).max()) for i in (0, 1))
        print(f"cause_pass, minibatch {B}: largest difference {diff:.2g} (values up to "
              f"{scale:.2g})")
        c, a = c0.copy(), mem.empty((B, J), np.float32)
        fns = [lambda m=m, dd=dd, c=c, above=above, back=back, a=a, parts=parts:
               m.cause_pass(W, dd, c, np.float32(0), above, back, a, parts) for m in (rev, tree)]
        report(f"minibatch {B}", np, paired(fns, args.pairs))

    if args.epochs:
        from multipred import MultiPredNet
        from multipred.data import make_synthetic
        data = make_synthetic(100, dims=DIMS, seed=0)[0]
        data = {m: np.ascontiguousarray(x, dtype=np.float32) for m, x in data.items()}
        net = MultiPredNet(**PAPER, seed=0).initialize(DIMS)
        mods = (rev, tree)

        def weights():
            return [w for ws in net.weights.values() for w in ws] + \
                list(net.latent_weights.values())

        start = [w.copy() for w in weights()]
        after = {}

        def reset(k):  # every epoch from the same weights, with side k's kernels
            engine._fused_kernels = mods[k]
            for w, w0 in zip(weights(), start):
                w[...] = w0

        def epoch(k):
            net.fit(data, epochs=1, shuffle=False, progress=False, reset_causes=True)
            after[k] = [w.copy() for w in weights()]

        try:
            for mod in mods:  # compile
                engine._fused_kernels = mod
                net.fit({m: x[:10] for m, x in data.items()}, epochs=1, shuffle=False,
                        progress=False)
            times = paired([lambda: epoch(0), lambda: epoch(1)], args.epochs, setup=reset)
        finally:
            engine._fused_kernels = tree
        d = max(float(np.abs(x - y).max()) for x, y in zip(after[0], after[1]))
        moved = max(float(np.abs(x - y).max()) for x, y in zip(after[1], start))
        print(f"training epochs of 100 samples (paper configuration) from the same weights: "
              f"after an epoch they differ by up to {d:.2g} between the two (the epoch moved "
              f"them by up to {moved:.2g}):")
        report("epoch", np, times, 1.0, "s")


if __name__ == "__main__":
    main()
