"""Cost of each extra modality: MultiPredNet against JMVAE-zero and JMVAE-kl, M = 1, 2, 3, 4.

The paper's Discussion says a predictive-coding network takes an extra modality "with a linear
increase in complexity" while JMVAE-kl "would require a combinatorial increase in
encoder-decoder pairs". This script measures both sides in one run, at the paper's layer sizes:

* ``visual``: 10800 -> 1000 -> 300 (the 45 x 80 x 3 camera image, Bernoulli likelihood);
* ``tactile``: 72 -> 50 -> 20 (the whisker array, Gaussian);
* ``range``: 9 -> 20 -> 10 (a ring of 9 infrared distance sensors, Gaussian);
* ``visual_right``: 10800 -> 1000 -> 300 (the right eye, another visual module, Bernoulli);

M modalities are the first M of that list; the latent has 100 units. The models:

* ``MultiPredNet``: one module per modality, the authors' learning rates, 20 inference steps
  per minibatch in training, the default stopping criteria in inference;
* ``JMVAE-zero``: the joint encoder over the M inputs and M decoders;
* ``JMVAE-kl``: plus one unimodal encoder per modality (Eq. 7, ``subsets="unimodal"``);
* ``JMVAE-kl all``: plus an encoder for every non-empty proper subset (``subsets="all"``:
  ``2^M - 1`` encoders with the joint one), the form that infers any subset from its own
  encoder the way MultiPredNet can.

Each (model, M) runs in a fresh process with one thread (``OMP/MKL/OPENBLAS/NUMBA`` threads 1,
``n_threads=1``), on uniform random data in [0, 1] (``--train`` samples, minibatch 10): one
warm-up epoch (first allocations), then ``--epochs`` epochs timed together in one ``fit`` call;
then ``transform`` of ``--infer`` samples with every modality present (MultiPredNet once, a
JMVAE's single pass the median of 7 calls). Before the measured processes, one small untimed
run of each model fills the JIT caches, so that no measured process compiles. It reports

* parameters (MultiPredNet: its weight matrices, it has no biases; JMVAE: every tensor);
* training seconds per epoch and inference milliseconds per sample, as wall-clock time and as
  the process's CPU time (on a shared machine the CPU time is the steadier figure), and
  MultiPredNet's mean inference iterations;
* peak resident memory of the process (``ru_maxrss``) and its rise over the resident memory
  after imports and data creation, before the model is built.

A figure of each quantity against M is written if matplotlib is installed (the ``plots``
extra). Run::

    nice -n 10 python benchmarks/bench_modalities.py [--out bench_modalities.json]
        [--figure bench_modalities.png] [--train 50] [--epochs 3] [--infer 20]

(about 10-20 minutes of one core with the defaults; ``--quick`` is a short smoke run at the
same layer sizes).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, ".."))

#: name, input width, hidden sizes (input side first), JMVAE likelihood
SENSES = [("visual", 10800, [1000, 300], "bernoulli"),
          ("tactile", 72, [50, 20], "gaussian"),
          ("range", 9, [20, 10], "gaussian"),
          ("visual_right", 10800, [1000, 300], "bernoulli")]
LATENT = 100
BATCH = 10
#: JMVAE inference is one pass, a few milliseconds: the median of this many calls is reported
INFER_REPEATS = 7
MODELS = ("MultiPredNet", "JMVAE-zero", "JMVAE-kl", "JMVAE-kl all")
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS")


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def rss_mb() -> float:
    """Current resident memory of this process in MB (Linux ``/proc``; else the peak)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return peak_mb()


def peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def make_data(M: int, n: int, seed: int) -> dict:
    rng = np.random.default_rng(seed)
    return {name: rng.uniform(0.0, 1.0, (n, d)).astype(np.float32)
            for name, d, _, _ in SENSES[:M]}


def build(model: str, M: int):
    layers = {name: list(h) for name, _, h, _ in SENSES[:M]}
    if model == "MultiPredNet":
        from multipred.pcn import MultiPredNet

        return MultiPredNet(layers, latent=LATENT, n_threads=1, seed=0)
    from multipred.baselines import JMVAE

    like = {name: lk for name, _, _, lk in SENSES[:M]}
    kind = "zero" if model == "JMVAE-zero" else "kl"
    subsets = "all" if model == "JMVAE-kl all" else None
    return JMVAE(kind=kind, modalities=layers, latent=LATENT, likelihoods=like,
                 subsets=subsets, n_threads=1, seed=0)


def count_parameters(model, name: str) -> tuple[int, int]:
    """(parameters, encoders): weights (and biases) of the model, and its encoder count."""
    if name == "MultiPredNet":
        n = sum(w.size for ws in model.weights.values() for w in ws)
        n += sum(w.size for w in model.latent_weights.values())
        return int(n), 0
    n = sum(p.numel() for p in model._net.parameters())
    return int(n), 1 + len(model._net.subsets)  # the joint encoder and the subsets' own


def worker(model_name: str, M: int, n_train: int, epochs: int, n_infer: int) -> dict:
    """One configuration, in this process: build, warm up, time training and inference."""
    data = make_data(M, n_train, seed=1)
    test = make_data(M, n_infer, seed=2)
    model = build(model_name, M)
    base = rss_mb()
    fit_kw = {"batch_size": BATCH, "progress": False}
    model.fit(data, epochs=1, **fit_kw)  # warm-up epoch
    w0, c0 = time.perf_counter(), time.process_time()
    model.fit(data, epochs=epochs, **fit_kw)
    wall, cpu = time.perf_counter() - w0, time.process_time() - c0
    model.transform({m: x[:2] for m, x in test.items()})  # warm-up
    walls, cpus = [], []
    for _ in range(1 if model_name == "MultiPredNet" else INFER_REPEATS):
        w1, c1 = time.perf_counter(), time.process_time()
        model.transform(test)
        walls.append(time.perf_counter() - w1)
        cpus.append(time.process_time() - c1)
    n_iter = (float(np.mean(model.n_iter_)) if model_name == "MultiPredNet" else None)
    params, encoders = count_parameters(model, model_name)
    return {"model": model_name, "M": M, "modalities": [s[0] for s in SENSES[:M]],
            "parameters": params, "encoders": encoders,
            "train_s_per_epoch": wall / epochs, "train_cpu_s_per_epoch": cpu / epochs,
            "train_ms_per_sample": 1e3 * wall / (epochs * n_train),
            "infer_ms_per_sample": 1e3 * float(np.median(walls)) / n_infer,
            "infer_cpu_ms_per_sample": 1e3 * float(np.median(cpus)) / n_infer,
            "infer_iterations": n_iter,
            "peak_rss_mb": peak_mb(), "rss_before_model_mb": base,
            "peak_rise_mb": peak_mb() - base}


def run_one(model: str, M: int, train: int, epochs: int, infer: int) -> dict:
    env = dict(os.environ, **{v: "1" for v in THREAD_VARS})
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", model, str(M),
           "--train", str(train), "--epochs", str(epochs), "--infer", str(infer)]
    out = subprocess.run(cmd, check=False, env=env, capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{model} M={M} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def table(rows: list[dict]) -> str:
    head = (f"{'model':<13} {'M':>1} {'enc':>3} {'parameters':>12} {'train s/ep':>10} "
            f"{'cpu s/ep':>9} {'infer ms/smp':>12} {'cpu ms/smp':>10} {'iters':>6} "
            f"{'peak MB':>8} {'rise MB':>8}")
    lines = [head, "-" * len(head)]
    for r in rows:
        it = "" if r["infer_iterations"] is None else f"{r['infer_iterations']:.0f}"
        enc = "" if r["model"] == "MultiPredNet" else str(r["encoders"])
        lines.append(f"{r['model']:<13} {r['M']:>1} {enc:>3} {r['parameters']:>12,} "
                     f"{r['train_s_per_epoch']:>10.3f} {r['train_cpu_s_per_epoch']:>9.3f} "
                     f"{r['infer_ms_per_sample']:>12.3f} {r['infer_cpu_ms_per_sample']:>10.3f} "
                     f"{it:>6} {r['peak_rss_mb']:>8.0f} "
                     f"{r['peak_rise_mb']:>8.0f}")
    return "\n".join(lines)


def growth(rows: list[dict], key: str) -> str:
    """Each model's quantity at M = 2, 3, 4 relative to M = 1."""
    out = []
    for model in MODELS:
        v = {r["M"]: r[key] for r in rows if r["model"] == model}
        if 1 in v and v[1] > 0:
            out.append(f"  {model:<13} " + "  ".join(f"M={M}: {v[M] / v[1]:6.2f}x"
                                                       for M in sorted(v) if M > 1))
    return "\n".join(out)


def figure(rows: list[dict], path: str) -> bool:
    try:
        from multipred._optional import require

        require("matplotlib", "the figure")
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError as exc:
        print(f"no figure: {exc}")
        return False
    panels = [("parameters", "parameters", True),
              ("train_cpu_s_per_epoch", "training CPU s / epoch", True),
              ("infer_cpu_ms_per_sample", "inference CPU ms / sample", True),
              ("peak_rise_mb", "peak memory rise (MB)", True)]
    fig, axes = plt.subplots(1, 4, figsize=(16, 3.8))
    for ax, (key, label, log) in zip(axes, panels):
        for model in MODELS:
            pts = sorted((r["M"], r[key]) for r in rows if r["model"] == model)
            if pts:
                ax.plot(*zip(*pts), marker="o", label=model)
        ax.set_xlabel("modalities M")
        ax.set_ylabel(label)
        ax.set_xticks(sorted({r["M"] for r in rows}))
        if log:
            ax.set_yscale("log")
    axes[0].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--worker", nargs=2, metavar=("MODEL", "M"), help=argparse.SUPPRESS)
    p.add_argument("--train", type=int, default=50, help="training samples (default 50)")
    p.add_argument("--epochs", type=int, default=3, help="timed epochs (default 3)")
    p.add_argument("--infer", type=int, default=20, help="inference samples (default 20)")
    p.add_argument("--max-m", type=int, default=4, choices=[1, 2, 3, 4])
    p.add_argument("--quick", action="store_true", help="10 samples, 1 epoch, M <= 2")
    p.add_argument("--out", default="bench_modalities.json", help="JSON file of every figure")
    p.add_argument("--figure", default="bench_modalities.png", help="figure file (matplotlib)")
    args = p.parse_args(argv)
    if args.worker:
        model, M = args.worker[0], int(args.worker[1])
        print(json.dumps(worker(model, M, args.train, args.epochs, args.infer)))
        return 0
    if args.quick:
        args.train, args.epochs, args.infer, args.max_m = 10, 1, 4, 2
    info = {"cpu": cpu_name(), "python": platform.python_version(), "threads": 1,
            "train_samples": args.train, "timed_epochs": args.epochs,
            "infer_samples": args.infer, "batch_size": BATCH, "latent": LATENT,
            "senses": [{"name": s[0], "input": s[1], "hidden": s[2], "likelihood": s[3]}
                       for s in SENSES],
            "command": " ".join(["python", "benchmarks/bench_modalities.py", *sys.argv[1:]]),
            "load_average_at_start": os.getloadavg()[0]}
    print(f"CPU {info['cpu']}; one thread per process; {args.train} training samples, "
          f"minibatch {BATCH}, {args.epochs} timed epochs after one warm-up; inference on "
          f"{args.infer} samples", flush=True)
    t0 = time.perf_counter()
    for model in MODELS:  # untimed: fills the JIT caches, so no measured process compiles
        run_one(model, 2, 10, 1, 2)
    print(f"  caches primed ({time.perf_counter() - t0:.0f} s)", flush=True)
    rows = []
    for M in range(1, args.max_m + 1):
        for model in MODELS:
            r = run_one(model, M, args.train, args.epochs, args.infer)
            rows.append(r)
            print(f"  {model} M={M}: {r['parameters']:,} parameters, "
                  f"{r['train_s_per_epoch']:.3f} s/epoch ({time.perf_counter() - t0:.0f} s)",
                  flush=True)
    print()
    print(table(rows))
    for key, label in (("parameters", "parameters"), ("train_cpu_s_per_epoch", "training CPU time"),
                       ("infer_cpu_ms_per_sample", "inference CPU time"),
                       ("peak_rise_mb", "memory rise")):
        print(f"\n{label} relative to M = 1:")
        print(growth(rows, key))
    info["load_average_at_end"] = os.getloadavg()[0]
    info["wall_s"] = time.perf_counter() - t0
    with open(args.out, "w") as fh:
        json.dump({"info": info, "rows": rows}, fh, indent=1)
    print(f"\nwrote {args.out}")
    if figure(rows, args.figure):
        print(f"wrote {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
