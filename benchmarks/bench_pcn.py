"""MultiPredNet speed at the paper configuration, side by side in one run, with its bounds.

Paper configuration: inputs visual 10800 + tactile 72, layers visual [1000, 300], tactile
[50, 20], latent 100, minibatch 10, 20 cause updates per minibatch, float32. Every figure is
printed beside:

- the NumPy twin (``backend="numpy"``), and
- a *plain* float32 NumPy implementation of the same math written below (two matrix products
  per layer per step, preallocated buffers, nothing clever), checked against the model;

and against the machine's own limits measured at the start of the run: the float32 GEMM peak
(a large ``sgemm`` through the BLAS) and the rate at which one read of the (1000, 10800) visual
matrix streams through the cores (a matrix-vector product). Configurations are timed in
interleaved rounds (best of the rounds; the BLAS-based ones with one and with all BLAS threads,
the better kept), so a burst of load from other processes does not
favour whichever ran at a quiet moment; the load average is printed with each section.

Usage: ``python benchmarks/bench_pcn.py [--quick] [--rounds N]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

PAPER = {"modalities": {"visual": [1000, 300], "tactile": [50, 20]}, "latent": 100}
DIMS = {"visual": 10800, "tactile": 72}
STEPS = 20
BATCH = 10


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="short smoke run")
    p.add_argument("--rounds", type=int, default=None, help="interleaved rounds (default 3)")
    return p.parse_args(argv)


def load():
    return f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores"


class Plain:
    """The same math as MultiPredNet, plainly: two matrix products per layer per step."""

    def __init__(self, net):
        import numpy as np

        self.np = np
        self.W = {m: [w.copy() for w in ws] for m, ws in net.weights.items()}
        self.Wz = {m: w.copy() for m, w in net.latent_weights.items()}
        self.lr_c = {k: np.float32(v) for k, v in net._cause_lr.items()}
        self.lr_w = {k: np.float32(v) for k, v in net._weight_lr.items()}
        self.leak = np.float32(net.leak)
        self.init = np.float32(net.cause_init)
        self.buf = {}

    def _buffers(self, B):
        np = self.np
        if B not in self.buf:
            b = {}
            for m, ws in self.W.items():
                for i, W in enumerate(ws):
                    b[m, i] = [np.empty((B, W.shape[1]), np.float32) for _ in range(3)] + [
                        np.empty((B, W.shape[0]), np.float32)]
                Wz = self.Wz[m]
                b[m, "z"] = [np.empty((B, Wz.shape[1]), np.float32) for _ in range(3)] + [
                    np.empty((B, Wz.shape[0]), np.float32)]
            self.buf[B] = b
        return self.buf[B]

    def _layer(self, c, W, target, bufs, back):
        np = self.np
        a, e, dd, bk = bufs
        np.matmul(c, W, out=a)
        pos = a > 0
        np.subtract(target, np.where(pos, a, self.leak * a), out=e)
        np.copyto(dd, np.where(pos, e, self.leak * e))
        if back:
            np.matmul(dd, W.T, out=bk)

    def errors(self, c, z, x, back=True):
        b = self._buffers(z.shape[0])
        for m, ws in self.W.items():
            for i, W in enumerate(ws):
                self._layer(c[m][i], W, x[m] if i == 0 else c[m][i - 1], b[m, i], back)
            self._layer(z, self.Wz[m], c[m][-1], b[m, "z"], back)
        return b

    def step(self, c, z, x, present):
        b = self.errors(c, z, x)
        for m, ws in self.W.items():
            for i in range(len(ws)):
                above = b[m, i + 1][1] if i + 1 < len(ws) else b[m, "z"][1]
                c[m][i] -= self.lr_c[m] * (2 * above - 2 * b[m, i][3])
        gz = sum(b[m, "z"][3] for m in present)
        z -= self.lr_c["latent"] * (-2 * gz)

    def fit_epoch(self, X, C, Z):
        """One epoch in order (no shuffle) with the per-sample causes ``C``, ``Z``."""
        n = Z.shape[0]
        present = list(self.W)
        for b0 in range(0, n, BATCH):
            sl = slice(b0, b0 + BATCH)
            c = {m: [cc[sl].copy() for cc in cs] for m, cs in C.items()}
            z = Z[sl].copy()
            x = {m: a[sl] for m, a in X.items()}
            for _ in range(STEPS):
                self.step(c, z, x, present)
            b = self.errors(c, z, x, back=False)
            for m, ws in self.W.items():
                for i, W in enumerate(ws):
                    W += (2 * self.lr_w[m]) * (c[m][i].T @ b[m, i][2])
                self.Wz[m] += (2 * self.lr_w["latent"]) * (z.T @ b[m, "z"][2])
            for m, cs in C.items():
                for cc, new in zip(cs, c[m]):
                    cc[sl] = new
            Z[sl] = z

    def infer(self, X, present, iters):
        """``iters`` steps from ``cause_init`` for all rows of ``X`` at once."""
        np = self.np
        n = next(iter(X.values())).shape[0]
        c = {m: [np.full((n, W.shape[0]), self.init, np.float32) for W in ws]
             for m, ws in self.W.items()}
        z = np.full((n, next(iter(self.Wz.values())).shape[0]), self.init, np.float32)
        for _ in range(iters):
            self.step(c, z, X, present)
        return z


def set_blas_threads(n):
    """Set the thread count of every OpenBLAS loaded in this process (best effort)."""
    import ctypes

    try:
        with open("/proc/self/maps") as fh:
            libs = sorted({line.split()[-1] for line in fh
                           if "openblas" in line.lower() and ".so" in line.split()[-1]})
    except OSError:
        return
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for sym in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                    "openblas_set_num_threads64_", "openblas_set_num_threads"):
            fn = getattr(lib, sym, None)
            if fn is not None:
                fn(int(n))
                break


def best_of(fns, rounds):
    """Interleaved rounds: ``fns`` name -> callable; best wall time of each.

    A name ending in ``@1`` runs with one BLAS thread (and, for a model made with
    ``n_threads=1``, one Numba thread), any other with all cores; ``merge`` then keeps the
    better of the two for each configuration.
    """
    best = dict.fromkeys(fns, float("inf"))
    for _ in range(rounds):
        for k, fn in fns.items():
            set_blas_threads(1 if k.endswith("@1") else os.cpu_count())
            t0 = time.perf_counter()
            fn()
            best[k] = min(best[k], time.perf_counter() - t0)
    set_blas_threads(os.cpu_count())
    return best


def misaligned(np, a, offset=16):
    """A copy of ``a`` starting ``offset`` bytes past a 64-byte cache line: where NumPy's
    allocator (glibc ``malloc``/``mmap``) usually puts a large array, and where the model's
    own arrays were before they were aligned (``multipred/pcn/_memory.py``)."""
    buf = np.empty(a.nbytes + 128, np.uint8)
    start = (-buf.ctypes.data) % 64 + offset
    out = buf[start:start + a.nbytes].view(a.dtype).reshape(a.shape)
    out[...] = a
    return out


def unaligned_placement(np, fn, offset=16):
    """``fn`` wrapped so that, while it runs, the model allocates its workspaces, cached
    predictions and minibatch copies ``offset`` bytes past a cache line (as before they were
    aligned: NumPy's usual placement of large arrays), instead of on a 64-byte boundary."""
    from multipred.pcn import _memory

    aligned_empty = _memory.empty

    def shifted_empty(shape, dtype):
        a = aligned_empty(shape, dtype)
        return misaligned(np, a, offset) if a.size else a

    def run():
        _memory.empty = shifted_empty
        try:
            return fn()
        finally:
            _memory.empty = aligned_empty
    return run


def merge(t):
    """Best over BLAS thread counts: ``{"x": .., "x@1": ..}`` -> ``{"x": min}``."""
    out = {}
    for k, v in t.items():
        base = k.removesuffix("@1")
        out[base] = min(out.get(base, float("inf")), v)
    return out


def machine_limits(np, W):
    """Measured float32 GEMM peak (GFLOP/s) and one-read rate of ``W`` (GB/s), each the
    better of one BLAS thread and all cores."""
    a = np.random.default_rng(0).standard_normal((2000, 2000)).astype(np.float32)
    a @ a
    t = min(best_of({"g": lambda: a @ a, "g@1": lambda: a @ a}, 5).values())
    peak = 2 * 2000 ** 3 / t / 1e9
    v = np.ones(W.shape[1], np.float32)
    W @ v
    t = min(best_of({"r": lambda: W @ v, "r@1": lambda: W @ v}, 10).values())
    return peak, W.nbytes / t / 1e9


def main(argv=None):
    args = parse(argv)
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    import numba
    import numpy as np

    from multipred import MultiPredNet
    from multipred.data import make_synthetic

    quick = args.quick
    rounds = args.rounds or (1 if quick else 3)
    n_train = 30 if quick else 100
    n_eval = 32 if quick else 96        # rows per drop-out condition in the inference test
    iters = 20 if quick else 50
    data = make_synthetic(n_train, dims=DIMS, seed=0)[0]
    data = {m: np.ascontiguousarray(a, dtype=np.float32) for m, a in data.items()}

    print(f"MultiPredNet benchmark ({'quick' if quick else 'full'}): inputs {DIMS}, layers "
          f"{PAPER['modalities']}, latent {PAPER['latent']}, minibatch {BATCH}, {STEPS} cause "
          f"updates, float32; numba threads {numba.get_num_threads()}")
    net0 = MultiPredNet(**PAPER, seed=0).initialize(DIMS)
    Wv = net0.weights["visual"][0]
    peak, bw = machine_limits(np, Wv)
    print(f"machine ({load()}): float32 GEMM peak {peak:.0f} GFLOP/s (2000^3 sgemm), one read "
          f"of the visual matrix ({Wv.nbytes / 1e6:.1f} MB) {Wv.nbytes / bw / 1e6:.2f} ms "
          f"= {bw:.1f} GB/s")
    fma = fma_peaks()
    if fma:
        print("  float32 FMA peak on registers (benchmarks/fma_peak.py), all cores: "
              + ", ".join(f"{fma[w]:.0f} GFLOP/s at {w} bits" for w in sorted(fma))
              + "; Numba's LLVM compiles the kernels to 256-bit vectors")
    from multipred._cpu import VECTOR_REGISTERS
    from multipred.pcn import _fused_kernels, _kernels
    print(f"  {VECTOR_REGISTERS} vector registers on Numba's target: fused register tiles of "
          f"{_fused_kernels.SAMPLES} samples x 5 rows, rowdot tiles of "
          f"{10 if _kernels.WIDE else 5} samples x 2 rows")

    # useful work: 2 products (prediction, back-projection) per layer per step, then the
    # final prediction and the weight update per minibatch
    sizes = sum(W.size for Ws in net0.weights.values() for W in Ws)
    sizes += sum(W.size for W in net0.latent_weights.values())
    flop_per_sample = 2 * sizes * (2 * STEPS + 2)

    # ---- training: one epoch in order, every configuration from the same start
    def numba_net(backend, n_threads=None, offset=None):
        net = MultiPredNet(**PAPER, seed=0, backend=backend, n_threads=n_threads)
        net.initialize(DIMS)
        if offset is not None:  # the weights where NumPy would have put them
            net.weights = {m: [misaligned(np, W, offset) for W in ws]
                           for m, ws in net.weights.items()}
        net.fit({m: a[:BATCH] for m, a in data.items()}, epochs=1, shuffle=False,
                progress=False)  # compile, warm caches
        return net

    nets = {"numba": numba_net("numba"), "twin": numba_net("numpy"),
            "numba@1": numba_net("numba", 1), "split": numba_net("numba", offset=16),
            "split@1": numba_net("numba", 1, offset=16)}
    plain = Plain(net0)
    C0 = {m: [np.full((n_train, s), np.float32(0.1)) for s in sz]
          for m, sz in PAPER["modalities"].items()}
    Z0 = np.full((n_train, PAPER["latent"]), np.float32(0.1))
    fns = {k: (lambda net=net: net.fit(data, epochs=1, shuffle=False, progress=False,
                                       reset_causes=True)) for k, net in nets.items()}
    for k in ("split", "split@1"):  # the weights and every buffer where NumPy puts them
        fns[k] = unaligned_placement(np, fns[k])
    fns["plain"] = lambda: plain.fit_epoch(data, {m: [c.copy() for c in cs]
                                                  for m, cs in C0.items()}, Z0.copy())
    fns["plain@1"] = fns["plain"]
    fns["twin@1"] = fns["twin"]  # (numba@1: one Numba thread)
    print("(each figure: the better of one thread and all cores, Numba and BLAS alike)")
    print(f"\ntraining, 1 epoch of {n_train} samples, best of {rounds} interleaved rounds "
          f"({load()}):")
    t = merge(best_of(fns, rounds))
    rate = {k: n_train / v for k, v in t.items()}
    for k, label in (("numba", "Numba backend"), ("twin", "NumPy twin"),
                     ("plain", "plain float32 NumPy")):
        gf = rate[k] * flop_per_sample / 1e9
        print(f"  {label:22s} {rate[k]:7.1f} samples/s  {gf:6.1f} GFLOP/s useful "
              f"({gf / peak:.0%} of the GEMM peak)")
    print(f"  Numba backend with its weights and buffers 16 bytes past a cache line (NumPy's "
          f"usual placement): {rate['split']:.1f} samples/s; aligned to 64 bytes "
          f"{rate['numba'] / rate['split']:.2f}x that")
    print(f"  Numba / plain {rate['numba'] / rate['plain']:.2f}x (target >= 3x), Numba / twin "
          f"{rate['numba'] / rate['twin']:.2f}x; Numba {rate['numba']:.1f} samples/s "
          "(target >= 150)")
    step_ms = 1e3 / (rate["numba"] / BATCH * (STEPS + 1))
    print(f"  per cause update at minibatch {BATCH}: {step_ms:.2f} ms; the fused path reads the "
          f"visual matrix once per update ({Wv.nbytes / 1e6:.0f} MB, floor "
          f"{Wv.nbytes / bw / 1e6:.2f} ms at the measured rate), the plain one twice; "
          f"the arithmetic floor at the GEMM peak is {2 * 2 * sizes * BATCH / peak / 1e6:.2f} ms")
    # the plain implementation computes the same numbers (a check of the benchmark itself)
    ref = MultiPredNet(**PAPER, seed=0).initialize(DIMS)
    ref.fit(data, epochs=1, shuffle=False, progress=False)
    chk = Plain(net0)
    chk.fit_epoch(data, {m: [c.copy() for c in cs] for m, cs in C0.items()}, Z0.copy())
    d = max(float(np.max(np.abs(ref.weights[m][0] - chk.W[m][0]))
                / np.max(np.abs(chk.W[m][0] - net0.weights[m][0]))) for m in DIMS)
    print(f"  check: plain vs Numba weights after the epoch differ by {d:.1e} of the update")
    fused_pass(np, nets["numba"], step_ms, fma, rounds, rate["numba"])
    sustained(np, MultiPredNet, make_synthetic, rate["numba"], quick)

    # ---- inference: three drop-out conditions, fixed iterations (tol=0)
    conds = [("visual", "tactile"), ("visual",), ("tactile",)]
    ev = {m: np.resize(a, (n_eval, a.shape[1])) for m, a in data.items()}
    sets = [{m: ev[m] for m in c} for c in conds]
    net, net1 = nets["numba"], nets["numba@1"]
    twin = nets["twin"]
    zeros = {m: np.zeros_like(a) for m, a in ev.items()}
    plain_sets = [({m: ev[m] if m in c else zeros[m] for m in DIMS}, list(c)) for c in conds]
    net.infer_many(sets, max_iter=2, tol=0)
    twin.infer_many(sets, max_iter=2, tol=0)
    fns = {"many": lambda: net.infer_many(sets, max_iter=iters, tol=0),
           "many@1": lambda: net1.infer_many(sets, max_iter=iters, tol=0),
           "each": lambda: [net.transform(s, max_iter=iters, tol=0) for s in sets],
           "each@1": lambda: [net1.transform(s, max_iter=iters, tol=0) for s in sets],
           "twin": lambda: twin.infer_many(sets, max_iter=iters, tol=0),
           "plain": lambda: [plain.infer(x, p, iters) for x, p in plain_sets]}
    fns["plain@1"] = fns["plain"]
    print(f"\ninference, {len(conds)} drop-out conditions x {n_eval} samples, {iters} "
          f"iterations (tol=0), best of {rounds} interleaved rounds ({load()}):")
    t = merge(best_of(fns, rounds))
    n_inf = len(conds) * n_eval
    fl = 2 * 2 * sizes * n_inf * iters
    for k, label in (("many", "Numba, infer_many (one run)"),
                     ("each", "Numba, one transform each"), ("twin", "NumPy twin, infer_many"),
                     ("plain", "plain float32 NumPy")):
        print(f"  {label:30s} {n_inf * iters / t[k]:8.0f} sample-iterations/s  "
              f"{fl / t[k] / 1e9:6.1f} GFLOP/s ({fl / t[k] / 1e9 / peak:.0%} of the GEMM peak)")
    print(f"  infer_many / plain {t['plain'] / t['many']:.2f}x, infer_many / one transform each "
          f"{t['each'] / t['many']:.2f}x")
    per = t["many"] / (n_inf * iters)
    print(f"  at this rate 7200 inferences of 500 iterations (the sim evaluation without early "
          f"stopping) take {7200 * 500 * per:.0f} s; the arithmetic floor at the GEMM peak is "
          f"{7200 * 500 * 4 * sizes / peak / 1e9:.0f} s")
    eval_shape(np, net, data, sizes, peak, quick, rounds)
    return 0


def sustained(np, MultiPredNet, make_synthetic, best_rate, quick):
    """Training as ``multipred reproduce`` runs it: shuffled epochs over a training set of the
    physical suite's size (1270 samples), each epoch timed, beside the best-of-rounds figure
    above (a short epoch of 100 samples in order, the best of the rounds)."""
    n = 60 if quick else 1270
    epochs = 1 if quick else 3
    data = make_synthetic(n, dims=DIMS, seed=1)[0]
    data = {m: np.ascontiguousarray(a, dtype=np.float32) for m, a in data.items()}
    net = MultiPredNet(**PAPER, seed=0).initialize(DIMS)
    net.fit({m: a[:BATCH] for m, a in data.items()}, epochs=1, progress=False)  # compile
    rates = []
    for _ in range(epochs):
        t0 = time.perf_counter()
        net.fit(data, epochs=1, shuffle=True, progress=False)
        rates.append(n / (time.perf_counter() - t0))
    print(f"  sustained, as in a reproduction: {epochs} shuffled epoch(s) of {n} samples "
          f"({load()}): " + ", ".join(f"{r:.1f}" for r in rates) + " samples/s; median "
          f"{float(np.median(rates)):.1f} = {float(np.median(rates)) / best_rate:.0%} of the "
          "best-of-rounds figure")


def fma_peaks():
    """All-core register-only FMA peak per vector width (bits -> GFLOP/s), or {} if the
    probe cannot run here."""
    try:
        from fma_peak import fma_peak
    except ImportError:  # run from another folder: benchmarks/ not on the path
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from fma_peak import fma_peak
    out = {}
    for lanes in (8, 16):
        try:
            out[32 * lanes] = fma_peak(lanes, os.cpu_count())
        except (RuntimeError, OSError, ValueError) as exc:  # LLVM cannot target this CPU
            print(f"  (FMA peak at {32 * lanes} bits not measured: {exc})")
    return out


def fused_pass(np, net, step_ms, fma, rounds, rate):
    """The visual layer's fused cause pass alone at minibatch 10: its rate against the FMA
    peaks, its share of a training cause update, and its traffic twin (the same loads and
    stores with about half the arithmetic, ``benchmarks/traffic_bound.py``), which bounds it
    from the memory side; from these, the training rate the two bounds would allow."""
    from multipred.pcn import _fused_kernels, _memory

    try:
        from traffic_bound import traffic_bytes, twin_module
    except ImportError:  # run from another folder: benchmarks/ not on the path
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        from traffic_bound import traffic_bytes, twin_module
    W = net.weights["visual"][0]
    K, J = W.shape
    rng = np.random.default_rng(2)
    dd = _memory.copy(rng.standard_normal((BATCH, J), dtype=np.float32))
    c = _memory.copy(rng.standard_normal((BATCH, K), dtype=np.float32))
    e_above = _memory.full((BATCH, K), 0, np.float32)
    back = _memory.empty((BATCH, K), np.float32)
    a = _memory.empty((BATCH, J), np.float32)
    parts = _memory.empty((_fused_kernels.CHUNKS, BATCH, J), np.float32)
    lr = np.float32(0)  # causes stay put, so every call does the same work
    traffic = twin_module()
    traffic(W, dd, c, lr, e_above, back, a, parts)  # compile

    def passes(fn):
        def run():
            for _ in range(20):
                fn(W, dd, c, lr, e_above, back, a, parts)
        return run

    t = best_of({"p": passes(_fused_kernels.cause_pass), "t": passes(traffic)},
                max(rounds, 5))
    t_pass, t_twin = t["p"] / 20, t["t"] / 20
    flop = 4 * BATCH * W.size
    gf = flop / t_pass / 1e9
    peaks = ", ".join(f"{gf / v:.0%} of the {w}-bit" for w, v in sorted(fma.items()))
    print(f"  the visual layer's fused cause pass alone (back-projection, move, next prediction; "
          f"{K} x {J} at minibatch {BATCH}): {t_pass * 1e3:.2f} ms, {gf:.0f} GFLOP/s"
          + (f" ({peaks} FMA peak)" if fma else "")
          + f", {t_pass * 1e3 / step_ms:.0%} of a cause update")
    nbytes = traffic_bytes(BATCH, K, J, _fused_kernels.ROWS)
    t_arith = flop / (fma[256] * 1e9) if 256 in fma else 0.0
    print(f"    its traffic twin (the same {nbytes / 1e6:.0f} MB of loads and stores between L2 "
          f"and the core, about half the arithmetic): {t_twin * 1e3:.2f} ms "
          f"({nbytes / t_twin / 1e9:.0f} GB/s); the pass is {t_pass / t_twin:.2f}x it"
          + (f"; its arithmetic at the 256-bit ceiling: {t_arith * 1e3:.2f} ms" if t_arith
             else ""))
    t_mb = BATCH / rate
    bound = max(t_twin, t_arith)
    at_bound = BATCH / (t_mb - STEPS * (t_pass - bound))
    print(f"    training with this pass at max(traffic twin, arithmetic) and everything else as "
          f"measured: {at_bound:.0f} samples/s (measured {rate:.1f}; {at_bound / rate:.2f}x)")


def eval_shape(np, net, data, sizes, peak, quick, rounds):
    """The ``sim`` evaluation's own batch shape against what bounds it.

    The evaluation queues 7200 rows (2400 test samples x 3 conditions) with ``batch_size``
    256, so ``infer_many`` keeps 249 rows in flight. At that shape a step is the visual
    layer's two BLAS products (prediction ``c @ W``, back-projection ``dd @ W.T``) plus
    everything else; timing those two products alone at the same shape, in the same run,
    gives the bound and how close the step comes to it.
    """
    n_queue = 7200
    rows = -(-n_queue // -(-n_queue // 256))  # 249, as Engine.infer chunks the queue
    if quick:
        rows = 48
    iters = 5 if quick else 20
    conds = [("visual", "tactile"), ("visual",), ("tactile",)]
    per = -(-rows // len(conds))
    ev = {m: np.resize(a, (per, a.shape[1])) for m, a in data.items()}
    sets = [{m: ev[m] for m in c} for c in conds]
    rows = per * len(conds)
    W = net.weights["visual"][0]
    rng = np.random.default_rng(1)
    c = rng.random((rows, W.shape[0]), dtype=np.float32)
    a = np.empty((rows, W.shape[1]), np.float32)
    back = np.empty_like(c)

    def products():
        for _ in range(iters):
            np.matmul(c, W, out=a)
            np.matmul(a, W.T, out=back)

    net.infer_many(sets, max_iter=2, tol=0)
    # a call pays once for checking the weights and queueing its rows (copies, masks,
    # results); the evaluation makes one call for all its rows and runs up to 500 iterations
    # per chunk, so the figure that matters is the marginal cost of a step: the time of
    # 2 * iters iterations minus that of iters, over iters
    fns = {"short": lambda: net.infer_many(sets, max_iter=iters, tol=0),
           "long": lambda: net.infer_many(sets, max_iter=2 * iters, tol=0),
           "gemm": products, "gemm@1": products}
    shape = "quick run; the sim evaluation keeps 249" if quick else \
        "the sim evaluation's chunk of its 7200-row queue"
    print(f"\nevaluation shape: {rows} rows in flight ({shape}), {iters} and {2 * iters} "
          f"iterations, best of {rounds} interleaved rounds ({load()}):")
    t = merge(best_of(fns, rounds))
    step = (t["long"] - t["short"]) / iters
    call = t["short"] - iters * step
    gemm = t["gemm"] / iters
    fl_gemm = 2 * 2 * rows * W.size
    fl_step = 2 * 2 * sizes * rows
    print(f"  one step {step * 1e3:.1f} ms ({rows / step:.0f} sample-iterations/s, "
          f"{fl_step / step / 1e9:.0f} GFLOP/s useful), plus {call * 1e3:.0f} ms per call "
          f"for queueing its {rows} rows (the {iters}-iteration call: "
          f"{t['short'] / iters * 1e3:.1f} ms a step)")
    print(f"  the visual layer's two products alone {gemm * 1e3:.1f} ms "
          f"({fl_gemm / gemm / 1e9:.0f} GFLOP/s, {fl_gemm / gemm / 1e9 / peak:.0%} of the "
          f"2000^3 GEMM peak): the step takes {step / gemm:.2f}x its bound "
          f"({W.size / sizes:.1%} of the step's multiply-adds are in them)")
    chunks = -(-n_queue // rows)
    print(f"  7200 inferences of 500 iterations at this rate: "
          f"{chunks * 500 * step + call:.0f} s ({chunks} chunks of 500 steps in one call); bound "
          f"by those products at "
          f"this shape: {chunks * 500 * gemm:.0f} s")


if __name__ == "__main__":
    sys.exit(main())
