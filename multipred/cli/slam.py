"""``multipred slam``: map a recorded run with RatSLAM over a front end's views."""

from __future__ import annotations

HELP = "map a run with the RatSLAM back-end and measure it (ATE, RPE, loop closures)"
DESCRIPTION = (
    "Feed the run of DATA (run.npz, or the only non-training set) to RatSLAM, one whisk at a "
    "time, with the robot's odometry and the views of a front end: a trained model's "
    "representations (--model: a MultiPredNet, from a trained-model folder or an exported .npz "
    "through the NumPy-only runtime, infers online as on the robot: warm start, the amortised "
    "first guess, --max-iter updates a whisk; a JMVAE uses its encoder), RatSLAM's pixel "
    "templates, a "
    "ViTa-SLAM-style visual + tactile template, or the ground-truth place (the oracle); "
    "--views odometry maps with odometry alone. The view threshold is set from the training set "
    "(the distance only 1 % of its pairs more than 1 m apart fall below) unless --threshold is "
    "given. Writes OUT/truth.tum, OUT/odometry.tum, OUT/slam.tum, OUT/metrics.json and the "
    "figures trajectories.png, experience_map.png and ate.png.")


def add_arguments(p):
    from multipred.experiments.slam import VIEWS

    p.add_argument("--model", default=None,
                   help="trained-model folder (multipred train) or exported file (.npz); "
                        "needed with --views model")
    p.add_argument("--data", required=True, help="data folder with train.npz and the run")
    p.add_argument("--out", required=True, metavar="OUT", help="output folder")
    p.add_argument("--condition", choices=["both", "visual", "tactile"], default="both",
                   help="the senses the model sees (drop-out condition)")
    p.add_argument("--views", choices=VIEWS, default="model", help="view source")
    p.add_argument("--run", default=None, help="name of the set to map (default: run)")
    p.add_argument("--threshold", type=float, default=None,
                   help="view threshold (default: set from the training set)")
    p.add_argument("--cell-size", type=float, default=0.25, help="pose-cell size (m)")
    p.add_argument("--max-iter", type=int, default=5,
                   help="MultiPredNet: inference updates per whisk (a trained folder without "
                        "an amortised guess gets one fitted on 240 training samples; an "
                        "exported file without one starts warm alone)")
    p.add_argument("--no-figures", action="store_true", help="write no figures")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _run_set(sets, name):
    if name is not None:
        if name not in sets:
            raise ValueError(f"--run {name!r} is not in the data (has {sorted(sets)})")
        return name
    if "run" in sets:
        return "run"
    others = [s for s in sets if s != "train"]
    if len(others) != 1:
        raise ValueError(f"the data holds several sets {sorted(others)}; name one with --run")
    return others[0]


def _online(args, sets, run, settings):
    """An exported file: the NumPy-only runtime with the back-end, raw samples, online."""
    import numpy as np

    from multipred._progress import progress
    from multipred.experiments import slam as S
    from multipred.runtime import Localiser, read_spec
    from multipred.slam import RatSLAM

    mods = S.CONDITIONS[args.condition]
    train = sets["train"]

    def sample(ds, i):
        return {m: (ds.visual[i] if m == "visual" else ds.tactile[i]) for m in mods}

    spec = read_spec(args.model)  # read once; both localisers are built from it
    amortised = spec.get("amortiser") is not None
    thr = args.threshold
    if thr is None:
        # the same inference settings as the run (warm start on), over evenly spaced samples
        loc = Localiser(spec, amortised=amortised, max_iter=args.max_iter)
        idx = S._subsample(len(train), 400)
        Zt = np.stack([loc.step(sample(train, i), raw=True).z for i in idx])
        thr = S.calibrate_threshold(S.correlation_matrix(Zt), train.poses[idx])
    slam = RatSLAM(view_threshold=thr, **settings)
    loc = Localiser(spec, max_iter=args.max_iter, amortised=amortised, slam=slam)
    lat = []
    for i in progress(range(len(run)), enable=not args.no_progress, desc="slam", unit="whisk"):
        r = loc.step(sample(run, i), raw=True, odometry=run.odometry[i])
        lat.append(1e3 * r.latency)
    out = S.map_result(slam, lat)
    return out, thr, "online step (runtime: inference and RatSLAM)"


def run(args) -> int:
    from pathlib import Path

    from multipred._record import write_record
    from multipred.cli._output import check_folder_output, writing
    from multipred.data import Preprocessor, read_sets
    from multipred.experiments import slam as S

    out = check_folder_output(args.out, command="slam", inputs=[args.data, args.model])
    if args.views == "model" and args.model is None:
        raise ValueError("--views model needs --model (a trained-model folder or an exported "
                         ".npz)")
    sets = read_sets(args.data)
    if "train" not in sets and args.views not in ("oracle", "odometry"):
        raise ValueError(f"--data {args.data} has no train.npz (needed for the preprocessing "
                         "and the view threshold)")
    name = _run_set(sets, args.run)
    run = sets[name]
    if run.odometry is None or run.base_poses is None:
        raise ValueError(f"set {name!r} holds no odometry or base poses; record it with the "
                         "simulator (multipred simulate --suite trial) or a robot's odometry")
    if args.max_iter < 0:
        raise ValueError(f"--max-iter must be >= 0, got {args.max_iter}")
    if args.cell_size <= 0:
        raise ValueError(f"--cell-size must be > 0 m, got {args.cell_size}")
    settings = {"cell_size": args.cell_size}
    latency_of = "RatSLAM.step"
    model = None
    if args.views == "model":
        if Path(args.model).is_file():
            res, thr, latency_of = _online(args, sets, run, settings)
            model = "exported"
        else:
            from multipred.experiments.single import load_trained

            entry, pre = load_trained(args.model)
            model = entry.name
            if not hasattr(entry, "represent") or entry.name == "templates":
                raise ValueError(f"--model {args.model} holds {entry.name!r}, which gives no "
                                 "representations; use --views pixels or vita")
            if entry.name == "multipred":
                v = S.online_views(entry.model, pre, sets["train"], run, args.condition,
                                   online={**S.ONLINE, "max_iter": args.max_iter})
            else:
                v = S.model_views(entry, pre, sets["train"], run, args.condition)
    elif args.views in ("pixels", "vita"):
        pre = Preprocessor().fit(sets["train"])
        v = S.template_views(args.views, pre, sets["train"], run)
    elif args.views == "oracle":
        v = S.oracle_views(run)
    else:
        v = {"views": None, "metric": None, "threshold": 0.0}
    if latency_of == "RatSLAM.step":
        thr = v["threshold"] if args.threshold is None else args.threshold
        res = S.run_slam(v["views"], run.odometry, metric=v["metric"] or "euclidean",
                         threshold=thr, settings=settings,
                         relative_heading=v.get("relative_heading"),
                         progress=not args.no_progress)
    metrics = S.slam_metrics(res, run.base_poses, run.odometry)
    metrics["latency_ms"]["of"] = latency_of
    extra = {"views": args.views, "model": model, "condition": args.condition,
             "view_threshold": float(thr), "run": name, "slam_settings": res["settings"]}
    bounds = None
    arena = run.meta.get("arena") if isinstance(run.meta, dict) else None
    if isinstance(arena, dict) and "bounds" in arena:
        bounds = tuple(arena["bounds"])
    with writing(out):
        files = S.write_outputs(out, run.times, run.base_poses, run.odometry, res, metrics,
                                figures=not args.no_figures, bounds=bounds, extra=extra)
        write_record(out, "slam", [Path(f).name for f in files], views=args.views,
                     model=model, condition=args.condition)
    m = metrics
    print(f"{name}: {m['n_steps']} whisks, views {args.views}"
          f"{'' if model is None else ' (' + model + ', ' + args.condition + ')'}, view "
          f"threshold {float(thr):.4g}: {m['n_view_cells']} view cells, {m['n_experiences']} "
          f"experiences, {m['loop_closures']['n']} loop closures")
    print(f"  ATE: SLAM {m['slam']['ate_rmse']:.3f} m, odometry {m['odometry']['ate_rmse']:.3f} "
          f"m; RPE ({m['slam']['rpe']['delta']} whisks): SLAM "
          f"{m['slam']['rpe']['translation_rmse']:.3f} m, odometry "
          f"{m['odometry']['rpe']['translation_rmse']:.3f} m")
    lc = m["loop_closures"]
    print(f"  loop closures: precision {lc['precision']:.2f}, recall {lc['recall']:.2f} "
          f"(within {lc['distance_tol']} m and {lc['heading_tol']:.2f} rad, revisits >= "
          f"{lc['min_gap']} whisks later); latency ({latency_of}) median "
          f"{m['latency_ms']['median']:.2f} ms, p95 {m['latency_ms']['p95']:.2f} ms")
    print(f"  -> {out}/")
    return 0
