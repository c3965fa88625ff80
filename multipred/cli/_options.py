"""Option checks shared by the commands: each bad value is named by its option."""

from __future__ import annotations

import math


def check_localise_options(args):
    """Check the numeric options; return ``--tol`` as ``"reference"`` or a float."""
    tol = args.tol
    if tol != "reference":
        try:
            tol = float(tol)
        except ValueError:
            raise ValueError(f"--tol must be 'reference' or a number >= 0, got {tol!r}") from None
        if not math.isfinite(tol) or tol < 0:
            raise ValueError(f"--tol must be 'reference' or a number >= 0, got {args.tol!r}")
    if args.max_iter < 0:
        raise ValueError(f"--max-iter must be an integer >= 0, got {args.max_iter}")
    if args.max_iter == 0 and args.no_amortised:
        raise ValueError("--max-iter 0 needs the amortised start (a warm start alone has "
                         "nothing to start the first sample from); drop --no-amortised")
    if args.threshold is not None and not (math.isfinite(args.threshold)
                                           and 0 < args.threshold <= 2):
        raise ValueError(f"--threshold must be a distance in (0, 2] (1 - Pearson), got "
                         f"{args.threshold}")
    if args.events < 0:
        raise ValueError(f"--events must be >= 0, got {args.events}")
    return tol


def check_sets_fit_model(sets: dict, spec: dict, data) -> None:
    """Every set's frames have the exported model's ``(height, width, channels)``."""
    from multipred._validation import check_image_shape

    pre = spec.get("preprocessing")
    if pre is None:
        raise ValueError("--model holds no preprocessing (it was exported from a bare model "
                         "file), so it cannot take the raw data of --data; export a "
                         "trained-model folder instead")
    for name, ds in sets.items():
        for m, state in (pre.get("modalities") or {"visual": {"kind": "image", "shape":
                                                               pre["image_shape"]}}).items():
            raw = getattr(ds, m, None)
            if state["kind"] == "image" and raw is not None:
                check_image_shape(raw.shape[1:], state["shape"],
                                  f"--data {data}: set {name!r}" + ("" if m == "visual"
                                                                    else f" ({m})"))


def check_seeds(seed, seeds=None) -> None:
    """``--seed`` (and ``--seeds``, when given) are distinct integers >= 0."""
    if seed is not None and seed < 0:
        raise ValueError(f"--seed must be an integer >= 0, got {seed}")
    if seeds is not None:
        bad = [s for s in seeds if s < 0]
        if bad:
            raise ValueError(f"--seeds must be integers >= 0, got {bad}")
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"--seeds must be distinct, got {list(seeds)}")
