"""``multipred demo``: train a small MultiPredNet on synthetic data in a few seconds.

The data come from :func:`multipred.data.make_synthetic`: two modalities generated from a known
pose trajectory. The demo trains, prints the training error every few epochs, then scores how
well the latent representation's distances (1 - Pearson) follow the pose distances (row-wise
Spearman, as in the paper's RSA) with both modalities, with each modality alone (drop-out), and
for a random representation as the control. With ``--out`` the trained model is saved.
"""

from __future__ import annotations

import logging
import time

import numpy as np

HELP = "train a small MultiPredNet on synthetic data and score its representation"
DESCRIPTION = __doc__

log = logging.getLogger(__name__)


def add_arguments(parser):
    """Options of ``multipred demo``."""
    parser.add_argument("--samples", type=int, default=300, help="synthetic samples")
    parser.add_argument("--epochs", type=int, default=20, help="training epochs")
    parser.add_argument("--latent", type=int, default=8, help="size of the latent layer")
    parser.add_argument("--seed", type=int, default=0, help="seed of data and model")
    parser.add_argument("--every", type=int, default=5, help="print the error every N epochs")
    parser.add_argument("--dtype", choices=("float32", "float64"), default="float32")
    parser.add_argument("--out", default=None, help="save the trained model to this .npz file")


def pose_distances(poses):
    """The paper's pose RDM: 0.3 |wrapped d theta| + ||d xy||, divided by its maximum."""
    dth = np.abs((poses[:, None, 2] - poses[None, :, 2] + np.pi) % (2 * np.pi) - np.pi)
    d = 0.3 * dth + np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=-1)
    return d / d.max()


def row_spearman(rep, poses):
    """Mean over samples of Spearman's rho between a row of each RDM (diagonal included)."""
    from scipy.stats import rankdata

    rdm = 1.0 - np.corrcoef(rep)
    a = rankdata(rdm, axis=1)
    b = rankdata(pose_distances(poses), axis=1)
    a -= a.mean(axis=1, keepdims=True)
    b -= b.mean(axis=1, keepdims=True)
    rho = (a * b).sum(axis=1) / np.sqrt((a * a).sum(axis=1) * (b * b).sum(axis=1))
    return float(rho.mean())


def run(args) -> int:
    """Train, report, optionally save; returns the exit status."""
    from multipred import MultiPredNet
    from multipred._validation import check_positive_int
    from multipred.data import make_synthetic

    n = check_positive_int(args.samples, "--samples", minimum=10)
    epochs = check_positive_int(args.epochs, "--epochs")
    every = check_positive_int(args.every, "--every")
    latent = check_positive_int(args.latent, "--latent")
    out = None
    if args.out is not None:
        from multipred.cli._output import check_file_output

        out = check_file_output(args.out, command="demo", suffix=".npz")
    data, poses = make_synthetic(n, seed=args.seed)
    net = MultiPredNet({"visual": [32, 16], "tactile": [16, 8]},
                       latent=latent,
                       cause_lr=0.02, weight_lr=0.005, dtype=args.dtype, seed=args.seed)
    dims = {m: a.shape[1] for m, a in data.items()}
    print(f"synthetic data: {n} samples, inputs {dims}; MultiPredNet layers {net.modalities}, "
          f"latent {net.latent}")
    t0 = time.perf_counter()
    done = 0
    while done < epochs:
        step = min(every, epochs - done)
        net.fit(data, epochs=step, batch_size=10, inference_steps=20, progress=False)
        done += step
        h = net.history_[-1]
        mse = ", ".join(f"{m} {v[0]:.4f}" for m, v in h["mse"].items())
        print(f"epoch {done:4d}: energy {h['energy']:9.4f} per sample; input MSE {mse}")
    print(f"trained in {time.perf_counter() - t0:.1f} s")

    rng = np.random.default_rng(args.seed + 1)
    rows = [("both modalities", data), ("visual only", {"visual": data["visual"]}),
            ("tactile only", {"tactile": data["tactile"]})]
    print("\nrow-wise Spearman rho, latent distances (1 - Pearson) vs pose distances:")
    for label, subset in rows:
        Z = net.transform(subset, max_iter=500, tol="reference")
        print(f"  {label:16s} {row_spearman(Z, poses):+.3f}   (mean inference iterations "
              f"{net.n_iter_.mean():.0f})")
    control = row_spearman(rng.standard_normal((n, net.latent)), poses)
    print(f"  {'random control':16s} {control:+.3f}")
    if out is not None:
        path = net.save(out)
        print(f"\nmodel saved to {path}")
    return 0
