"""Online place recognition: latency per sample on one core, and agreement with the reference.

The reference is the paper's test-time inference (500 iterations from cause_init, the authors'
per-layer stopping criteria), batched. Each configuration streams the ``sim`` suite's six test
sets in order (2400 samples at full scale), one sample at a time, through
:class:`multipred.online.OnlineLocaliser` (Numba kernels, one thread) or the NumPy-only
:mod:`multipred.runtime`, and is compared with the reference on:

- latency: median and p95 of ``step`` (checks, start, inference, view-cell memory);
- RSA: pooled mean rho (per-set RDMs, every sample's rho pooled, as ``multipred evaluate``) and
  all-sets mean rho (one RDM over the whole sequence), each against the reference's;
- the Pearson correlation of the per-sample (pooled) rhos with the reference's;
- the view-cell memory over the sequence at the reference's ROC threshold (sets 2 vs 3): the
  loop closures 3->2, 6->5 and 5->1 (re-localisations of a later set to cells of an earlier one).

Usage::

    python benchmarks/bench_online.py --model MODEL_DIR --data SIM_DIR [--cache DIR]
        [--iters 5] [--extra-iters 15] [--amortise-samples 400] [--limit N] [--out results.json]

``MODEL_DIR`` is a folder from ``multipred train`` (model.npz, preprocessor.json). Thread
counts are fixed to one before NumPy is imported (one core); ``--ref-threads`` sets the threads
of the batched reference and of the amortiser fit only (they are not timed). Ratios and figures
come from this one run.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time


def parse(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--model", required=True, help="trained-model folder (multipred train)")
    p.add_argument("--data", required=True, help="sim suite folder (multipred simulate)")
    p.add_argument("--cache", default=None, help="folder to keep the reference and amortiser in")
    p.add_argument("--iters", default="5", help="max_iter budgets of every option")
    p.add_argument("--extra-iters", default="15",
                   help="further max_iter budgets, for all options together only ('' for none)")
    p.add_argument("--amortise-samples", type=int, default=400,
                   help="evenly spaced training samples the amortiser is fitted on")
    p.add_argument("--limit", type=int, default=None, help="first N samples of each test set")
    p.add_argument("--ref-threads", type=int, default=2, help="threads of the untimed parts")
    p.add_argument("--cold-samples", type=int, default=10,
                   help="samples timed for the 500-iteration streaming reference")
    p.add_argument("--runtime-dtypes", default="float16",
                   help="storage dtypes of the exported files streamed through the runtime")
    p.add_argument("--only", choices=["reference", "amortiser"], default=None,
                   help="only compute (and cache) this part; two such runs can go in parallel")
    p.add_argument("--out", default=None, help="write every figure to this JSON file")
    return p.parse_args(argv)


ARGS = parse() if __name__ == "__main__" else None
if ARGS is not None:  # one core for everything timed, before NumPy loads BLAS
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        # an --only run times nothing: its BLAS may use --ref-threads
        os.environ[var] = str(ARGS.ref_threads) if ARGS.only else "1"
    os.environ.setdefault("NUMBA_NUM_THREADS", str(max(1, ARGS.ref_threads)))
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

import numpy as np

CLOSURES = (("test3", "test2"), ("test6", "test5"), ("test5", "test1"))


def load_inputs(model_dir, data, limit):
    from multipred.data import read_sets
    from multipred.export import load_for_export

    net, pre = load_for_export(model_dir)
    if pre is None:
        raise SystemExit(f"{model_dir}: needs preprocessor.json (a multipred train folder)")
    sets = read_sets(data)
    names = [f"test{i}" for i in range(1, 7)]
    missing = [s for s in names if s not in sets]
    if missing:
        raise SystemExit(f"{data}: not a sim suite (missing {missing})")
    X, P = {}, {}
    for s in names:
        x = pre.transform(sets[s])
        k = len(sets[s]) if limit is None else min(limit, len(sets[s]))
        X[s] = {m: x[m][:k] for m in net.modalities}
        P[s] = np.asarray(sets[s].poses[:k], np.float64)
    return net, pre, sets, X, P


def scores(Z, P, names, threshold=None):
    """RSA (pooled per-set, all-sets), per-sample rhos, view-cell closures."""
    from multipred.analysis import (
        ViewCellMemory,
        place_recognition_roc,
        pose_rdm,
        representation_rdm,
        rsa,
    )

    rhos, start = [], 0
    cuts = {}
    for s in names:
        n = len(P[s])
        cuts[s] = (start, start + n)
        z = Z[start:start + n]
        rhos.append(np.asarray(rsa(representation_rdm(z), pose_rdm(P[s])).rho))
        start += n
    rho = np.concatenate(rhos)
    poses = np.concatenate([P[s] for s in names])
    all_sets = rsa(representation_rdm(Z), pose_rdm(poses))
    if threshold is None:
        a, b = cuts["test2"], cuts["test3"]
        try:
            roc = place_recognition_roc(Z[a[0]:a[1]], P["test2"], Z[b[0]:b[1]], P["test3"])
            threshold = float(roc.best_threshold)
        except ValueError:  # short sets whose paths never meet: as multipred evaluate does
            d = representation_rdm(Z)
            threshold = float(np.quantile(d[~np.eye(len(d), dtype=bool)], 0.05))
    res = ViewCellMemory(threshold=threshold).run(Z, poses)
    C = res.cross_set_relocalisations([cuts[s][0] for s in names])
    closures = {f"{a}->{b}": int(C[names.index(a), names.index(b)]) for a, b in CLOSURES}
    return {"pooled_rho": float(rho.mean()), "all_sets_rho": float(all_sets.mean_rho),
            "rho": rho, "closures": closures, "threshold": threshold,
            "n_cells": int(res.n_cells), "n_reloc": int(res.is_relocalisation.sum())}


def reference(net, X, names, cache, limit=None):
    tag = "all" if limit is None else f"first{limit}"
    path = None if cache is None else os.path.join(cache, f"reference-{tag}.npz")
    if path and os.path.exists(path):
        with np.load(path) as z:  # "threads": how many computed it (older caches: unknown)
            threads = int(z["threads"]) if "threads" in z.files else None
            return z["Z"], z["n_iter"], z["converged"], float(z["seconds"]), threads
    allx = {m: np.concatenate([X[s][m] for s in names]) for m in net.modalities}
    t0 = time.perf_counter()
    Z, info = net.transform(allx, max_iter=500, tol="reference", return_info=True)
    sec = time.perf_counter() - t0
    if path:
        np.savez(path, Z=Z, n_iter=info["n_iter"], converged=info["converged"], seconds=sec,
                 threads=net.n_threads)
    return Z, info["n_iter"], info["converged"], sec, net.n_threads


def amortiser(net, sets, pre, n, cache):
    from multipred.pcn.amortiser import amortiser_from_arrays

    path = None if cache is None else os.path.join(cache, f"amortiser-{n}.npz")
    if path and os.path.exists(path):
        with np.load(path) as z:
            arrays = {k: z[k] for k in z.files if k != "header"}
            header = json.loads(str(z["header"][()]))
        net.amortiser_ = amortiser_from_arrays(header["amortiser"], arrays, net.modalities,
                                               net.latent, net.input_dims_)
        return header["seconds"]
    from multipred.pcn.amortiser import amortiser_arrays

    train = pre.transform(sets["train"])
    idx = np.unique(np.linspace(0, len(sets["train"]) - 1, n).astype(int))
    t0 = time.perf_counter()
    net.fit_amortiser({m: train[m][idx] for m in net.modalities})
    sec = time.perf_counter() - t0
    if path:
        h, arrays = amortiser_arrays(net.amortiser_)
        np.savez(path, header=np.array(json.dumps({"amortiser": h, "seconds": sec})), **arrays)
    return sec


def stream(loc, X, P, names):
    loc.reset()
    loc.step({m: a[0] for m, a in X[names[0]].items()})  # warm-up (kernel loading), not timed
    loc.reset()
    Z, lat, its, starts = [], [], [], []
    for s in names:
        for i in range(len(P[s])):
            r = loc.step({m: a[i] for m, a in X[s].items()}, pose=P[s][i])
            Z.append(r.z)
            lat.append(r.latency)
            its.append(r.n_iter)
            starts.append(r.start)
    return np.asarray(Z), 1e3 * np.asarray(lat), np.asarray(its), starts


def row(label, ref, Z, lat, its, P, names, starts=None):
    sc = scores(Z, P, names, ref["threshold"])
    r = {"config": label, "median_ms": float(np.median(lat)), "p95_ms": float(np.percentile(lat, 95)),
         "median_iter": float(np.median(its)), "pooled_rho": sc["pooled_rho"],
         "all_sets_rho": sc["all_sets_rho"],
         "d_pooled": sc["pooled_rho"] - ref["pooled_rho"],
         "d_all_sets": sc["all_sets_rho"] - ref["all_sets_rho"],
         "rho_corr": float(np.corrcoef(sc["rho"], ref["rho"])[0, 1]),
         "closures": sc["closures"], "n_cells": sc["n_cells"], "n_reloc": sc["n_reloc"],
         "load_average": os.getloadavg()[0]}
    if starts is not None:
        r["starts"] = {k: starts.count(k) for k in sorted(set(starts))}
    print(f"{label:34s} {r['median_ms']:7.1f} {r['p95_ms']:7.1f} {r['median_iter']:5.0f} "
          f"{r['pooled_rho']:7.3f} {r['d_pooled']:+7.3f} {r['all_sets_rho']:7.3f} "
          f"{r['d_all_sets']:+7.3f} {r['rho_corr']:6.3f}  "
          + " ".join(f"{k}:{v}" for k, v in r["closures"].items())
          + f"  load {r['load_average']:.1f}" + (f"  starts {r['starts']}" if starts else ""),
          flush=True)
    return r


def main(args):
    from multipred.export import export_model
    from multipred.online import OnlineLocaliser
    from multipred.runtime import load

    if args.cache:
        os.makedirs(args.cache, exist_ok=True)
    net, pre, sets, X, P = load_inputs(args.model, args.data, args.limit)
    names = list(X)
    n = sum(len(P[s]) for s in names)
    print(f"model {args.model}; {n} samples ({', '.join(names)}); one core for every timed "
          f"step (OPENBLAS_NUM_THREADS=1, n_threads=1)", flush=True)
    net.n_threads = args.ref_threads
    if args.only == "amortiser":
        sec = amortiser(net, sets, pre, args.amortise_samples, args.cache)
        print(f"amortiser fitted in {sec:.0f} s")
        return 0
    Zr, it_r, conv_r, sec_r, thr_r = reference(net, X, names, args.cache, args.limit)
    if args.only == "reference":
        print(f"reference computed in {sec_r:.0f} s")
        return 0
    ref = scores(Zr, P, names)
    print(f"reference (batched, 500 iterations max, tol='reference', {thr_r or '?'} threads,"
          f" {sec_r:.0f} s): iterations median {np.median(it_r):.0f}, {conv_r.mean():.1%} met "
          f"the criteria; pooled rho {ref['pooled_rho']:.4f}, all-sets rho "
          f"{ref['all_sets_rho']:.4f}, view-cell threshold {ref['threshold']:.3f}, closures "
          f"{ref['closures']}", flush=True)
    sec_a = amortiser(net, sets, pre, args.amortise_samples, args.cache)
    print(f"amortiser: fitted on {args.amortise_samples} training samples in {sec_a:.0f} s "
          f"(subsets {net.amortiser_.subsets})", flush=True)
    net.n_threads = 1
    results = {"model": os.path.abspath(args.model), "n_samples": n,
               "reference": {k: v for k, v in ref.items() if k != "rho"} | {
                   "seconds": sec_r, "median_iter": float(np.median(it_r)),
                   "fraction_converged": float(conv_r.mean())},
               "amortiser_seconds": sec_a, "rows": []}
    print(f"{'configuration':34s} {'med ms':>7s} {'p95 ms':>7s} {'iter':>5s} {'pooled':>7s} "
          f"{'d':>7s} {'all':>7s} {'d':>7s} {'r(rho)':>6s}  closures", flush=True)
    rows = results["rows"]
    # the 500-iteration reference streamed (identical results to the batch; timed on a few)
    cold = OnlineLocaliser(net, warm_start=False, amortised=False, max_iter=500)
    lat = []
    for s in names:
        for i in range(min(args.cold_samples, len(P[s]))):
            lat.append(cold.step({m: a[i] for m, a in X[s].items()}).latency)
        if len(lat) >= args.cold_samples:
            break
    lat = 1e3 * np.asarray(lat)
    rows.append({"config": "reference, streamed (500 max)", "median_ms": float(np.median(lat)),
                 "p95_ms": float(np.percentile(lat, 95)), "timed_samples": len(lat)})
    print(f"{'reference, streamed (500 max)':34s} {np.median(lat):7.1f} "
          f"{np.percentile(lat, 95):7.1f}   (timed on {len(lat)} samples)", flush=True)
    for k in [int(v) for v in args.iters.split(",")]:
        for label, warm, am in (("cold start", False, False), ("warm start", True, False),
                                ("amortised", False, True), ("warm + amortised", True, True)):
            loc = OnlineLocaliser(net, warm_start=warm, amortised=am, max_iter=k)
            Z, lat, its, st = stream(loc, X, P, names)
            rows.append(row(f"{label}, max_iter={k}", ref, Z, lat, its, P, names,
                            st if warm and am else None))
    for k in [int(v) for v in args.extra_iters.split(",") if v.strip()]:
        loc = OnlineLocaliser(net, warm_start=True, amortised=True, max_iter=k)
        Z, lat, its, st = stream(loc, X, P, names)
        rows.append(row(f"warm + amortised, max_iter={k}", ref, Z, lat, its, P, names, st))
    loc = OnlineLocaliser(net, warm_start=False, amortised=True, max_iter=0)
    Z, lat, its, _ = stream(loc, X, P, names)
    rows.append(row("amortised guess alone (0 updates)", ref, Z, lat, its, P, names))
    tmp = args.cache or "."
    k = int(args.iters.split(",")[0])
    for dt in [v.strip() for v in args.runtime_dtypes.split(",") if v.strip()]:
        path = export_model(net, os.path.join(tmp, f"export-{dt}.npz"), preprocessor=pre,
                            dtype=dt)
        size = os.path.getsize(path) / 1e6
        loc = load(path, warm_start=True, amortised=True, max_iter=k)
        Z, lat, its, _ = stream(loc, X, P, names)
        r = row(f"runtime {dt} file ({size:.1f} MB), max_iter={k}", ref, Z, lat, its, P, names)
        r["file_mb"] = size
        rows.append(r)
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main(ARGS))
