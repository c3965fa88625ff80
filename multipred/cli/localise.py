"""``multipred localise``: replay a recorded or simulated sequence through the runtime."""

from __future__ import annotations

HELP = "replay a data folder through the NumPy-only runtime, sample by sample"
DESCRIPTION = (
    "Load an exported model (multipred export) with multipred.runtime and feed it the samples of "
    "DATA (its test sets in order, or --sets) one at a time, raw, as a robot would. Prints the "
    "re-localisation events of the view-cell memory (with --threshold) and latency percentiles.")


def add_arguments(p):
    p.add_argument("--model", required=True, help="exported model file (.npz)")
    p.add_argument("--data", required=True, help="data folder (<set>.npz files) or one .npz")
    p.add_argument("--sets", default=None,
                   help="comma-separated set names in order (default: every set but 'train')")
    p.add_argument("--threshold", type=float, default=None,
                   help="view-cell novelty threshold (1 - Pearson); without it, no memory. "
                        "Pick it from the ROC of two overlapping sets: the best threshold "
                        "'multipred evaluate' reports for test sets 2 and 3")
    p.add_argument("--max-iter", type=int, default=5,
                   help="most inference updates per sample (5 from the amortised guess is the "
                        "operating point measured in docs/online.md; 500 is the offline "
                        "evaluation's budget)")
    p.add_argument("--tol", default="reference",
                   help="'reference' (the authors' criteria) or one number for every layer")
    p.add_argument("--no-warm-start", action="store_true", help="start every sample afresh")
    p.add_argument("--no-amortised", action="store_true", help="do not use the amortised guess")
    p.add_argument("--modalities", nargs="+", default=None, metavar="NAME",
                   help="the senses fed to the model, by name (default: every one it was "
                        "trained on); the others are left out, as under sensor drop-out")
    p.add_argument("--drop", choices=["visual", "tactile", "range"], default=None,
                   help="leave this modality out (sensor drop-out)")
    p.add_argument("--events", type=int, default=20, help="re-localisation events to list")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args) -> int:
    import numpy as np

    from multipred._progress import progress
    from multipred.cli._options import check_localise_options, check_sets_fit_model
    from multipred.data import read_sets
    from multipred.runtime import Localiser, read_spec

    tol = check_localise_options(args)
    spec = read_spec(args.model)
    if spec["amortiser"] is None and not args.no_amortised:
        raise ValueError(f"--model {args.model} holds no amortised guess; give --no-amortised "
                         "(or export it with --amortise DATA)")
    sets = read_sets(args.data)
    check_sets_fit_model(sets, spec, args.data)
    fields = _fields(args, spec, sets)
    loc = Localiser(spec, threshold=args.threshold, warm_start=not args.no_warm_start,
                    amortised=not args.no_amortised, max_iter=args.max_iter, tol=tol)
    if args.sets is None:
        names = [s for s in sets if s != "train"] or list(sets)
    else:
        names = [s.strip() for s in args.sets.split(",") if s.strip()]
        if not names:
            raise ValueError(f"--sets names no set (got {args.sets!r}); give set names such as "
                             "test1,test2")
    missing = [s for s in names if s not in sets]
    if missing:
        raise ValueError(f"--sets names {missing}, not in {args.data} (has {sorted(sets)})")
    owner, lat, iters = [], [], []
    total = sum(len(sets[s]) for s in names)
    bar = progress(total=total, enable=not args.no_progress, desc="localise", unit="sample")
    for s in names:
        ds = sets[s]
        for i in range(len(ds)):
            sample = {m: getattr(ds, f)[i] for m, f in fields.items()}
            r = loc.step(sample, pose=ds.poses[i], raw=True)
            owner.append((s, i))
            lat.append(r.latency)
            iters.append(r.n_iter)
            bar.update(1)
    bar.close()
    lat_ms = 1e3 * np.asarray(lat)
    p50, p95, p99 = np.percentile(lat_ms, [50, 95, 99])
    print(f"{total} samples from {', '.join(names)}: latency median {p50:.1f} ms, p95 {p95:.1f} "
          f"ms, p99 {p99:.1f} ms, max {lat_ms.max():.1f} ms; updates per sample median "
          f"{np.median(iters):.0f}, max {max(iters)}")
    if loc.memory is None:
        print("view-cell memory off (give --threshold)")
        return 0
    res = loc.result()
    idx = res.relocalisations
    print(f"view cells: {res.n_cells}; re-localisations: {idx.size}")
    for t in idx[:args.events]:
        src = owner[res.cell_samples[res.matched_cell[t]]]
        print(f"  {owner[t][0]}[{owner[t][1]}] -> cell {res.matched_cell[t]} (made by "
              f"{src[0]}[{src[1]}]), distance {res.distance[t]:.3f}")
    if idx.size > args.events:
        print(f"  ... {idx.size - args.events} more")
    starts = np.cumsum([0] + [len(sets[s]) for s in names])[:-1]
    if len(names) > 1:
        C = res.cross_set_relocalisations(starts)
        pairs = [f"{names[a]}->{names[b]}: {C[a, b]}" for a in range(len(names))
                 for b in range(len(names)) if a != b and C[a, b]]
        print("across sets: " + (", ".join(pairs) if pairs else "none"))
    return 0


def _fields(args, spec, sets) -> dict:
    """Modality -> Dataset field of the senses fed to the model, refused by name."""
    from multipred.data.modalities import check_modalities, get_modality, present

    trained = list(spec["modalities"])
    names = trained if args.modalities is None else check_modalities(
        args.modalities, available=trained, where=f"--model {args.model}")
    if args.drop:
        if args.drop not in names:
            raise ValueError(f"--drop {args.drop}: the model is fed {', '.join(names)} only")
        names = [m for m in names if m != args.drop]
        if not names:
            raise ValueError(f"--drop {args.drop} leaves no modality to feed the model")
    for set_name, ds in sets.items():
        check_modalities(names, available=present(ds), where=f"--data set {set_name!r}",
                         option="the model's modalities" if args.modalities is None
                         else "--modalities")
    return {m: get_modality(m).field for m in names}
