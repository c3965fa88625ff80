"""Speed of the analysis code, with the naive alternatives measured side by side in one run.

    python benchmarks/bench_analysis.py            # the sizes of the paper (n = 2400, 400 x 400)
    python benchmarks/bench_analysis.py --quick    # a short smoke run (smaller sizes)
    python benchmarks/bench_analysis.py --large    # also peak memory of RSA at n = 10 000

Each figure is the best of a few repetitions (wall time, seconds). The machine may be shared:
absolute times are noisy, ratios measured in the same run are the meaningful numbers.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import tracemalloc

import numpy as np
from scipy import stats
from scipy.spatial.distance import pdist, squareform

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from multipred.analysis import (
    ViewCellMemory,
    place_recognition_roc,
    pose_rdm,
    representation_rdm,
    rsa,
)
from multipred.analysis.roc import sweep_counts
from multipred.baselines.templates import TemplateMatcher, template_distance_matrix


def best_of(fn, repeat: int):
    times, out = [], None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t)
    return min(times), out


def poses_and_reps(n: int, d: int, seed: int):
    rng = np.random.default_rng(seed)
    poses = np.column_stack([rng.uniform(-2, 2, (n, 2)), rng.uniform(-np.pi, np.pi, n)])
    W = rng.normal(size=(3, d))
    Z = np.tanh(np.column_stack([poses[:, :2], np.cos(poses[:, 2])]) @ W) \
        + 1.5 * rng.normal(size=(n, d))
    return Z.astype(np.float32), poses


def bench_rsa(n: int, repeat: int, naive: bool) -> None:
    Z, poses = poses_and_reps(n, 100, 0)
    P = pose_rdm(poses)
    t_rdm, D = best_of(lambda: representation_rdm(Z), repeat)
    t_rsa, res = best_of(lambda: rsa(D, P), repeat)
    t_pose, _ = best_of(lambda: pose_rdm(poses), repeat)
    print(f"RSA, n = {n}, d = 100 (float32 RDMs)")
    print(f"  representation_rdm             {t_rdm:8.3f} s")
    print(f"  pose_rdm                       {t_pose:8.3f} s")
    print(f"  rsa rowwise (+1000 bootstrap)  {t_rsa:8.3f} s")
    print(f"  representation_rdm + rsa       {t_rdm + t_rsa:8.3f} s   (target < 2 s at n = 2400)")
    print(f"  mean rho {res.mean_rho:.3f}, fraction significant {res.fraction_significant:.3f}")
    if naive:
        t_pd, _ = best_of(lambda: squareform(pdist(Z.astype(np.float64), "correlation")), 1)

        def per_row():
            return np.array([stats.spearmanr(D[i], P[i])[0] for i in range(n)])

        t_sp, rho = best_of(per_row, 1)
        err = float(np.max(np.abs(rho - res.rho)))
        print(f"  naive: scipy pdist + squareform {t_pd:7.3f} s  (ratio {t_pd / t_rdm:6.1f}x)")
        print(f"  naive: scipy spearmanr per row {t_sp:8.3f} s  (ratio {t_sp / t_rsa:6.1f}x, "
              f"max |rho diff| {err:.1e})")


def bench_roc(n: int, k: int, repeat: int) -> None:
    Z, poses = poses_and_reps(2 * n, 100, 1)
    thr = np.linspace(0.001, 1.0, k)
    zq, pq, zr, pr = Z[:n], poses[:n], Z[n:], poses[n:]
    t_roc, roc = best_of(lambda: place_recognition_roc(zq, pq, zr, pr, pose_threshold=0.5,
                                                       thresholds=thr), repeat)

    def naive():  # one pass of boolean masks per threshold, as a script would loop
        d, true = roc.candidate_distance, roc.candidate_is_true
        out = np.empty((k, 4), dtype=np.int64)
        for i, t in enumerate(thr):
            pos = d < t
            out[i] = (np.sum(pos & true), np.sum(pos & ~true), np.sum(~pos & true),
                      np.sum(~pos & ~true))
        return out

    d, true = roc.candidate_distance, roc.candidate_is_true
    t_sweep, _ = best_of(lambda: sweep_counts(d, true, thr), repeat)
    t_naive, counts = best_of(naive, repeat)
    assert np.array_equal(counts[:, 0], roc.tp) and np.array_equal(counts[:, 1], roc.fp)
    print(f"ROC, {n} x {n} queries x references, {k} thresholds")
    print(f"  place_recognition_roc (distances + candidates + sweep) {t_roc:8.4f} s   "
          f"(target < 1 s)")
    print(f"  the sweep alone (sort + searchsorted)  {t_sweep * 1e3:8.3f} ms")
    print(f"  naive sweep, a Python loop of masks over thresholds {t_naive * 1e3:8.3f} ms  "
          f"(ratio {t_naive / t_sweep:6.1f}x)")
    print(f"  AUC {roc.auc:.3f}, best threshold {roc.best_threshold:.3f}, "
          f"precision {roc.precision:.3f}, recall {roc.recall:.3f}, f1 {roc.f1:.3f}")


def bench_templates(n: int, n_numpy: int, repeat: int) -> None:
    rng = np.random.default_rng(2)
    imgs = rng.integers(0, 256, (2 * n, 45, 80, 3), dtype=np.uint8)
    m = TemplateMatcher()
    t0 = time.perf_counter()
    template_distance_matrix(m.templates(imgs[:2]), m.templates(imgs[2:4]))  # compile / load
    t_first = time.perf_counter() - t0
    t_cross, _ = best_of(lambda: m.distances(imgs[:n], imgs[n:]), repeat)
    t_within, _ = best_of(lambda: m.distances(imgs[:n]), repeat)
    Tq, Tr = m.templates(imgs[:n_numpy]), m.templates(imgs[n:n + n_numpy])
    t_nb, a = best_of(lambda: template_distance_matrix(Tq, Tr), repeat)
    t_np, b = best_of(lambda: template_distance_matrix(Tq, Tr, use_numba=False), 1)
    print("Template matching, 45 x 80 RGB -> 22 x 40 grey, shift +-5 px")
    print(f"  first call (Numba compile or cache load)  {t_first:8.3f} s")
    print(f"  {n} x {n} query x reference (images in)  {t_cross:8.3f} s   (target < 10 s)")
    print(f"  {n} within-set (symmetric half)         {t_within:8.3f} s")
    print(f"  {n_numpy} x {n_numpy} templates: Numba {t_nb:.3f} s, NumPy twin {t_np:.3f} s "
          f"(ratio {t_np / t_nb:5.1f}x, max diff {float(np.max(np.abs(a - b))):.1e})")


def bench_viewcells(n: int, repeat: int) -> None:
    Z, poses = poses_and_reps(n, 100, 3)
    mem = ViewCellMemory(threshold=0.5)
    t, out = best_of(lambda: mem.run(Z, poses), repeat)
    print(f"View-cell memory, {n} samples of 100-d: {t:.3f} s, {out.n_cells} cells, "
          f"{out.relocalisations.size} re-localisations")


def bench_memory(n: int) -> None:
    Z, poses = poses_and_reps(n, 100, 4)
    tracemalloc.start()
    t = time.perf_counter()
    D = representation_rdm(Z)
    P = pose_rdm(poses)
    res = rsa(D, P)
    dt = time.perf_counter() - t
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f"Memory, n = {n}: two float32 RDMs = {2 * n * n * 4 / 1e6:.0f} MB; peak traced "
          f"{peak / 1e6:.0f} MB; representation_rdm + pose_rdm + rsa {dt:.1f} s "
          f"(mean rho {res.mean_rho:.3f})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short smoke run with small sizes")
    ap.add_argument("--large", action="store_true", help="also measure n = 10 000 memory")
    args = ap.parse_args(argv)
    print(f"numpy {np.__version__}, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f}" if hasattr(os, "getloadavg") else "")
    if args.quick:
        bench_rsa(400, 1, naive=True)
        bench_roc(100, 1000, 1)
        bench_templates(60, 30, 1)
        bench_viewcells(300, 1)
    else:
        bench_rsa(2400, 3, naive=True)
        bench_roc(400, 1000, 5)
        bench_templates(400, 100, 2)
        bench_viewcells(2400, 2)
    if args.large:
        bench_memory(10_000)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
