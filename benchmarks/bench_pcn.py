"""MultiPredNet speed at the paper configuration, as ratios measured side by side in one run.

Paper configuration: inputs visual 10800 + tactile 72, layers visual [1000, 300], tactile
[50, 20], latent 100, minibatch 10, 20 cause updates per minibatch, float32. Reported:

- training samples/s, Numba backend vs the plain-NumPy twin, and vs a "GEMM floor": the time the
  machine's BLAS needs for just the matrix products of one minibatch at the same shapes;
- transform samples/s at 500 iterations (tol=0), batched vs the NumPy twin vs the GEMM floor;
- batched transform vs sample-by-sample inference (batch_size=1, the authors' way).

Usage: ``python benchmarks/bench_pcn.py [--quick] [--blas-threads N] [--numba-threads N]``.
Thread counts must be set before NumPy is imported, so they are command-line options.
"""

from __future__ import annotations

import argparse
import ctypes
import os
import sys
import time

PAPER = {"modalities": {"visual": [1000, 300], "tactile": [50, 20]}, "latent": 100}
DIMS = {"visual": 10800, "tactile": 72}


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="short smoke run")
    p.add_argument("--blas-threads", type=int, default=None,
                   help="OpenBLAS threads (default: the environment's / OpenBLAS's own)")
    p.add_argument("--numba-threads", type=int, default=None,
                   help="Numba threads (default: all cores)")
    return p.parse_args(argv)


def blas_thread_counts():
    """Threads of every OpenBLAS loaded in this process (NumPy's and SciPy's are separate)."""
    out = {}
    try:
        with open("/proc/self/maps") as fh:
            libs = sorted({line.split()[-1] for line in fh
                           if "openblas" in line.lower() and ".so" in line.split()[-1]})
    except OSError:
        return out
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for sym in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
                    "openblas_get_num_threads64_", "openblas_get_num_threads"):
            fn = getattr(lib, sym, None)
            if fn is not None:
                out[os.path.basename(path)] = int(fn())
                break
    return out


def set_blas_threads(n):
    """Set the thread count of every loaded OpenBLAS (NumPy's and SciPy's); best effort."""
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


def timed(fn, repeat=1):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None):
    args = parse(argv)
    if args.blas_threads:
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
            os.environ[var] = str(args.blas_threads)
    if args.numba_threads:
        os.environ["NUMBA_NUM_THREADS"] = str(args.numba_threads)
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
    import numba
    import numpy as np
    import scipy.linalg.blas  # noqa: F401  (load SciPy's OpenBLAS so its threads are listed)

    from multipred import MultiPredNet

    quick = args.quick
    n_train = 30 if quick else 100
    n_tr = 20 if quick else 50           # samples for batched transform
    n_single = 2 if quick else 4         # samples for sample-by-sample inference
    iters = 50 if quick else 500
    rng = np.random.default_rng(0)
    data = {"visual": rng.uniform(0, 1, (n_train, DIMS["visual"])).astype(np.float32),
            "tactile": rng.uniform(0, 1, (n_train, DIMS["tactile"])).astype(np.float32)}

    print(f"MultiPredNet benchmark ({'quick' if quick else 'full'}): inputs {DIMS}, layers "
          f"{PAPER['modalities']}, latent {PAPER['latent']}, minibatch 10, 20 cause updates, "
          "float32")
    print(f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; numba threads "
          f"{numba.get_num_threads()}; OpenBLAS threads {blas_thread_counts()}")

    def make(backend, n_threads=None):
        net = MultiPredNet(**PAPER, backend=backend, seed=0, n_threads=n_threads)
        net.initialize(DIMS)
        return net

    repeat = 1 if quick else 3
    blas_default = max(blas_thread_counts().values() or [1])
    max_threads = numba.get_num_threads()

    # configurations measured in interleaved rounds (best of `repeat`), so that a burst of
    # load from other processes does not favour whichever configuration ran at a quiet moment
    configs = [(f"numba backend, {th} thread(s)", "numba", th, None)
               for th in sorted({1, max_threads})]
    configs += [(f"NumPy twin, {th} BLAS thread(s)", "numpy", None, th)
                for th in sorted({1, blas_default})]
    nets = {}
    warm = {m: a[:10] for m, a in data.items()}
    for label, backend, th, _ in configs:
        nets[label] = make(backend, th)
        nets[label].fit(warm, epochs=1, batch_size=10, progress=False)  # compile, warm caches
    best = dict.fromkeys(nets, float("inf"))
    for _ in range(repeat):
        for label, _, _, bt in configs:
            set_blas_threads(bt or blas_default)
            net = nets[label]
            best[label] = min(best[label], timed(
                lambda net=net: net.fit(data, epochs=1, batch_size=10, progress=False,
                                        reset_causes=True)))
    set_blas_threads(blas_default)
    print(f"\ntraining (1 epoch of {n_train} samples, best of {repeat} interleaved rounds):")
    for label in nets:
        print(f"  {label:32s} {n_train / best[label]:8.1f} samples/s")
    best_nb = max(n_train / best[k] for k in nets if k.startswith("numba"))
    best_tw = max(n_train / best[k] for k in nets if k.startswith("NumPy"))
    results = {"numba": best_nb, "numpy": best_tw}
    print(f"  best numba / best twin {best_nb / best_tw:.2f}x (target >= 1.7x); best numba "
          f"{best_nb:.1f} samples/s (target >= 100)")

    # GEMM floor for one training minibatch: the same products through BLAS, nothing else
    net = make("numpy")
    shapes = []  # (rows of c, W) for each layer's forward product and back-projection
    for m, Ws in net.weights.items():
        shapes += [W for W in Ws] + [net.latent_weights[m]]
    B = 10
    cs = [np.full((B, W.shape[0]), 0.1, np.float32) for W in shapes]
    ds = [np.full((B, W.shape[1]), 0.1, np.float32) for W in shapes]

    def minibatch_gemms():
        for _ in range(20):
            for c, d, W in zip(cs, ds, shapes):
                c @ W
                d @ W.T
        for c, d, W in zip(cs, ds, shapes):
            c @ W
            c.T @ d
    t_gemm = float("inf")
    for th in sorted({1, blas_default}):
        set_blas_threads(th)
        minibatch_gemms()
        t_gemm = min(t_gemm, timed(minibatch_gemms, repeat=3))
    set_blas_threads(blas_default)
    flops = 2 * B * sum(W.size for W in shapes) * (2 * 20 + 2)
    print(f"  GEMM floor (best BLAS threads) {B / t_gemm:8.1f} samples/s   (BLAS alone for the "
          f"same products: {flops / t_gemm / 1e9:.1f} GFLOP/s); best numba/GEMM-floor "
          f"{results['numba'] * t_gemm / B:.2f}x")
    print(f"  numba backend reaches {flops / B * results['numba'] / 1e9:.1f} GFLOP/s useful work")
    Wv = net.weights["visual"][0]
    c10 = np.full((10, 1000), 0.1, np.float32)
    d10 = np.full((10, 10800), 0.1, np.float32)
    t_f = timed(lambda: c10 @ Wv, 5)
    t_b = timed(lambda: d10 @ Wv.T, 5)
    t_1 = timed(lambda: Wv @ d10[0], 5)
    print(f"  (1000, 10800) at batch 10 through BLAS: c@W {t_f * 1e3:.2f} ms, d@W.T "
          f"{t_b * 1e3:.2f} ms; one read of W as a matrix-vector product {t_1 * 1e3:.2f} ms "
          f"= {Wv.nbytes / t_1 / 1e9:.1f} GB/s")
    from multipred.pcn import _kernels
    WT = np.ascontiguousarray(Wv.T)
    out_b = np.empty((10, 1000), np.float32)
    out_f = np.empty((10, 10800), np.float32)
    _kernels.rowdot(d10, Wv, out_b)
    _kernels.rowdot(c10, WT, out_f)
    t_kf = timed(lambda: _kernels.rowdot(c10, WT, out_f), 5)
    t_kb = timed(lambda: _kernels.rowdot(d10, Wv, out_b), 5)
    print(f"  same products through the rowdot kernel: {t_kf * 1e3:.2f} ms, {t_kb * 1e3:.2f} ms")

    # ---- transform
    tr = {m: a[:n_tr] for m, a in data.items()}
    if n_tr > n_train:
        tr = {m: np.resize(a, (n_tr, a.shape[1])) for m, a in data.items()}
    tnets = {"numba": make("numba"), "numpy": make("numpy")}
    single = {m: a[:n_single] for m, a in tr.items()}
    ones = {th: make("numba", th) for th in sorted({1, max_threads})}
    for net in list(tnets.values()) + list(ones.values()):
        net.transform({m: a[:2] for m, a in tr.items()}, max_iter=2, tol=0)
        net.transform({m: a[:1] for m, a in tr.items()}, max_iter=2, tol=0, batch_size=1)
    t_nb = t_np = t_1s = float("inf")
    for _ in range(1 if quick else 2):
        t_nb = min(t_nb, timed(lambda: tnets["numba"].transform(tr, max_iter=iters, tol=0,
                                                                batch_size=n_tr)))
        t_np = min(t_np, timed(lambda: tnets["numpy"].transform(tr, max_iter=iters, tol=0,
                                                                batch_size=n_tr)))
        for one in ones.values():
            t_1s = min(t_1s, timed(lambda one=one: one.transform(single, max_iter=iters, tol=0,
                                                                batch_size=1)))
    r_b, r_np, r_1 = n_tr / t_nb, n_tr / t_np, n_single / t_1s
    Bt = n_tr
    ct = [np.full((Bt, W.shape[0]), 0.1, np.float32) for W in shapes]
    dt_ = [np.full((Bt, W.shape[1]), 0.1, np.float32) for W in shapes]

    def transform_gemms():
        for c, d, W in zip(ct, dt_, shapes):
            c @ W
            d @ W.T
    transform_gemms()
    t_tg = timed(transform_gemms, repeat=3) * iters
    print(f"\ntransform at {iters} iterations (tol=0), batch of {n_tr}:")
    print(f"  numba backend   {r_b:8.2f} samples/s")
    print(f"  NumPy twin      {r_np:8.2f} samples/s   ratio numba/numpy {r_b / r_np:.2f}x")
    print(f"  GEMM floor      {Bt / t_tg:8.2f} samples/s   numba/GEMM-floor "
          f"{r_b * t_tg / Bt:.2f}x")
    print(f"  sample by sample (batch_size=1, {n_single} samples, best Numba threads) "
          f"{r_1:8.3f} samples/s; "
          f"batched / sample-by-sample {r_b / r_1:.1f}x (target >= 3x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
