"""``multipred export``: write a trained MultiPredNet as one runtime file (NumPy-only loading)."""

from __future__ import annotations

from pathlib import Path

HELP = "export a trained MultiPredNet for the NumPy-only runtime (one .npz)"
DESCRIPTION = (
    "Write MODEL (a folder from 'multipred train', or a MultiPredNet .npz) as one .npz for "
    "multipred.runtime: the weights, the preprocessing (if MODEL is a folder) and the amortised "
    "first guess ('multipred train' fits one; --amortise DATA fits it anew). No pickle.")


def add_arguments(p):
    p.add_argument("model", metavar="MODEL", help="trained-model folder or MultiPredNet .npz")
    p.add_argument("--out", required=True, help="file to write (.npz)")
    p.add_argument("--dtype", choices=["float16", "float32"], default="float16",
                   help="storage dtype of the weights (the runtime computes in float32)")
    p.add_argument("--amortise", metavar="DATA", default=None,
                   help="fit the amortised guess anew on the training set of this data folder")
    p.add_argument("--modalities", nargs="+", default=None, metavar="NAME",
                   help="the senses the file carries, by name (default: every one the model was "
                        "trained on); a subset is the model with the others absent and carries "
                        "no amortised guess")
    p.add_argument("--amortise-samples", type=int, default=None,
                   help="fit it on this many evenly spaced training samples (default: all)")


def run(args) -> int:
    from multipred.cli._output import check_file_output, writing

    out = check_file_output(args.out, command="export", inputs=[args.model, args.amortise],
                            suffix=".npz")
    if args.amortise is not None and not Path(args.amortise).exists():
        raise FileNotFoundError(f"--amortise {args.amortise}: no such data folder or file")
    if args.amortise_samples is not None and args.amortise_samples < 2:
        raise ValueError(f"--amortise-samples must be >= 2, got {args.amortise_samples}")
    with writing(out.parent, lock=False):
        return _export(args, out)


def _export(args, out) -> int:
    from multipred.experiments.single import amortise_subset
    from multipred.export import export_model, load_for_export

    net, pre = load_for_export(args.model)
    subset = False
    if args.modalities is not None:
        from multipred.data.modalities import check_modalities

        names = check_modalities(args.modalities, available=list(net.modalities),
                                 where=f"the model {args.model}")
        subset = set(names) != set(net.modalities)
        if subset and args.amortise is not None:
            raise ValueError("--amortise fits a guess for every modality of the model; it "
                             "cannot go with --modalities naming a subset")
    if args.amortise is not None:
        from multipred.data import Preprocessor, read_sets

        sets = read_sets(args.amortise)
        train = sets.get("train") or (next(iter(sets.values())) if len(sets) == 1 else None)
        if train is None:
            raise ValueError(f"--amortise {args.amortise}: no training set (train.npz) among "
                             f"{list(sets)}")
        if pre is None:
            pre = Preprocessor().fit(train)
        X = {m: v for m, v in pre.transform(train).items() if m in net.modalities}
        n = len(next(iter(X.values())))
        idx = amortise_subset(n, args.amortise_samples)
        net.fit_amortiser({m: v[idx] for m, v in X.items()})
    if pre is None:
        print("note: no preprocessing in the file (MODEL is not a trained-model folder); the "
              "runtime then takes preprocessed input only")
    if net.amortiser_ is None or subset:
        print("note: no amortised guess in the file; localise it with --no-amortised "
              "(or export with --amortise DATA)")
    out = export_model(net, out, preprocessor=pre, dtype=args.dtype, source=args.model,
                       modalities=args.modalities)
    print(f"exported {args.model} -> {out} ({out.stat().st_size / 1e6:.1f} MB, {args.dtype})")
    return 0
