"""``multipred evaluate``: score a trained model (or a control) on a data folder."""

from __future__ import annotations

from pathlib import Path

HELP = "score a trained model (or the random / template controls) on test sets"
DESCRIPTION = (
    "Compute the paper's measures on every test set of DATA: rowwise RSA between the "
    "representation and pose RDMs under every drop-out condition (every non-empty subset of the "
    "modalities; for vision and touch: both, vision only, touch only), and the "
    "reconstruction error of each modality; for a suite with test sets 2 and 3 also the ROC and "
    "the view-cell memory. Prints a table and optionally writes the metrics as JSON.")


def add_arguments(p):
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--model-dir", help="folder written by 'multipred train'")
    src.add_argument("--control", choices=["random", "templates"],
                     help="score an untrained control instead of a trained model")
    p.add_argument("--data", required=True, help="data folder (test1.npz, ...) or one .npz file")
    p.add_argument("--out", default=None, help="write the metrics to this JSON file")
    p.add_argument("--seed", type=int, default=0, help="seed of the random control")
    p.add_argument("--modalities", nargs="+", default=None, metavar="NAME",
                   help="the senses to evaluate, by name; the drop-out conditions are their "
                        "non-empty subsets. Default: every sense the model was trained on (for "
                        "a control, every sense in the data except the right eye)")


def run(args) -> int:
    from multipred._record import write_json
    from multipred.cli._options import check_seeds
    from multipred.cli._output import JSON_MARK, check_file_output, writing
    from multipred.experiments.single import evaluate_folder

    check_seeds(args.seed)
    out = None
    if args.out is not None:
        out = check_file_output(args.out, command="evaluate", inputs=[args.data, args.model_dir])
    with writing(Path("." if out is None else out.parent), lock=False):
        res = evaluate_folder(args.model_dir, args.data, model=args.control, seed=args.seed,
                              modalities=args.modalities)
        _print(res)
        if out is not None:
            write_json(out, {JSON_MARK: "multipred evaluate", **res})
            print(f"metrics written to {out}")
    return 0


def _print(res) -> None:
    for note in res["notes"]:
        print(f"note: {note}")
    print(f"{res['model']} on {', '.join(f'{k} ({v})' for k, v in res['sets'].items())}")
    width = max(10, *(len(c) for c in res["conditions"]))
    print(f"{'condition':<{width}} {'mean rho':>9} {'significant':>12}")
    for c in res["conditions"]:
        pooled = res["rsa"][c]["pooled"]
        print(f"{c:<{width}} {pooled['mean_rho']:>9.3f} {100 * pooled['fraction_significant']:>11.1f}%")
    roc = res.get("roc_2_3")
    if roc:
        print(f"ROC test2 against test3: AUC {roc['auc']:.3f}, best threshold "
              f"{roc['best_threshold']:.3f} (precision {roc['precision']:.1%}, recall "
              f"{roc['recall']:.1%}); a view-cell threshold for 'multipred localise --threshold' "
              "and multipred.runtime.load(..., threshold=...)")
    elif res.get("roc_2_3_skipped"):
        print(f"ROC test2 against test3 skipped: {res['roc_2_3_skipped']}")
    cells = res.get("viewcells")
    if cells:
        closures = ", ".join(f"{k}: {v}" for k, v in cells["closures"].items()) or "none"
        print(f"view cells at threshold {cells['threshold']:.3f} ({cells['threshold_source']}): "
              f"{cells['n_cells']} cells, {cells['n_relocalisations']} re-localisations; "
              f"across sets {closures}")
