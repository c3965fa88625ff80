"""Configuration checks and the model-file reader of the JMVAE baselines (no torch import here)."""

from __future__ import annotations

import json
import pickle
import zipfile
from collections.abc import Mapping
from pathlib import Path

from multipred._io import FileFormatError
from multipred._validation import check_positive_int

LIKELIHOODS = ("bernoulli", "gaussian")
SUBSET_FORMS = ("unimodal", "all")
#: joins the members of a subset in its encoder's name (``"visual+tactile"``)
SUBSET_SEP = "+"


def check_layers(modalities) -> dict[str, list[int]]:
    """Validate ``{name: [hidden sizes, input side first]}``; return a clean copy."""
    if not isinstance(modalities, Mapping) or len(modalities) == 0:
        raise ValueError("modalities must be a non-empty dict mapping modality name to a list of "
                         f"hidden layer sizes, got {modalities!r}")
    out = {}
    for name, sizes in modalities.items():
        if not isinstance(name, str) or not name or "." in name:
            raise ValueError(f"modality names must be non-empty strings without '.', got {name!r}")
        if isinstance(sizes, (str, bytes)) or not hasattr(sizes, "__iter__"):
            raise ValueError(f"modalities[{name!r}] must be a list of layer sizes, got {sizes!r}")
        sizes = [check_positive_int(s, f"modalities[{name!r}] layer size") for s in sizes]
        if not sizes:
            raise ValueError(f"modalities[{name!r}] needs at least one hidden layer size")
        out[name] = sizes
    return out


def check_likelihoods(likelihoods, modalities, defaults) -> dict[str, str]:
    """Fill in the per-modality likelihood names and refuse unknown names or values."""
    given = {} if likelihoods is None else dict(likelihoods)
    unknown = [m for m in given if m not in modalities]
    if unknown:
        raise ValueError(f"likelihoods has unknown modality name(s) {unknown}; "
                         f"this model knows {list(modalities)}")
    out = {}
    for m in modalities:
        v = given.get(m, defaults.get(m, "gaussian"))
        if v not in LIKELIHOODS:
            raise ValueError(f"likelihoods[{m!r}] must be one of {list(LIKELIHOODS)}, got {v!r}")
        out[m] = v
    return out


def check_subsets(subsets, kind: str, names: list[str]):
    """Validate the ``subsets`` argument of ``JMVAE``; return ``(clean value, encoder subsets)``.

    The clean value is what ``get_params`` reports: None, ``"unimodal"``, ``"all"`` or a list of
    subsets, each a list of names in the model's modality order, sorted by size and then by that
    order, the full set left out. The encoder subsets are the tuples that get an encoder of their
    own besides the joint one, in the order the encoders are built.
    """
    if subsets is None:
        return None, ([(m,) for m in names] if kind == "kl" else [])
    if kind != "kl":
        raise ValueError(f"subsets needs kind='kl', got kind={kind!r} with subsets={subsets!r}: "
                         "JMVAE-zero trains the joint encoder only, so a subset encoder would "
                         "never learn; leave subsets=None")
    rank = {m: i for i, m in enumerate(names)}
    if isinstance(subsets, str):
        if subsets not in SUBSET_FORMS:
            raise ValueError(f"subsets must be one of {list(SUBSET_FORMS)} or a list of subsets "
                             f"(lists of modality names), got {subsets!r}")
        if subsets == "unimodal":
            return subsets, [(m,) for m in names]
        chosen = [tuple(m for i, m in enumerate(names) if mask >> i & 1)
                  for mask in range(1, (1 << len(names)) - 1)]
    else:
        if not hasattr(subsets, "__iter__"):
            raise ValueError(f"subsets must be 'unimodal', 'all' or a list of subsets (lists of "
                             f"modality names), got {subsets!r}")
        chosen, seen = [], set()
        for s in subsets:
            if isinstance(s, str) or not hasattr(s, "__iter__"):
                raise ValueError(f"subsets must hold lists of modality names, got the element "
                                 f"{s!r}; write [{s!r}] for a one-modality subset")
            s = list(s)
            if not s:
                raise ValueError("subsets holds an empty subset; every subset needs at least "
                                 "one modality")
            unknown = [m for m in s if m not in rank]
            if unknown:
                raise ValueError(f"subsets names unknown modality(s) {unknown} in {s}; this "
                                 f"model knows {names}")
            twice = sorted({m for m in s if s.count(m) > 1})
            if twice:
                raise ValueError(f"subsets names {twice} twice in the subset {s}")
            key = tuple(sorted(s, key=rank.__getitem__))
            if key in seen:
                raise ValueError(f"subsets lists the subset {list(key)} twice")
            seen.add(key)
            if len(key) < len(names):  # the full set is the joint encoder
                chosen.append(key)
    chosen.sort(key=lambda s: (len(s), [rank[m] for m in s]))
    if any(len(s) > 1 for s in chosen):
        joined = [m for m in names if SUBSET_SEP in m]
        if joined:
            raise ValueError(f"modality names used in multi-modality subsets must not contain "
                             f"{SUBSET_SEP!r}, got {joined}")
    clean = subsets if isinstance(subsets, str) else [list(s) for s in chosen]
    return clean, chosen


def read_model_file(cls, path, torch):
    """Load and validate a file written by ``JMVAE.save``; return the model."""
    from multipred.baselines.jmvae import FORMAT, FORMAT_VERSION

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except (RuntimeError, EOFError, OSError, ValueError, KeyError, pickle.UnpicklingError,
            zipfile.BadZipFile) as exc:
        raise FileFormatError(f"{path}: cannot be read as a JMVAE model file "
                              f"(truncated, corrupt or another kind of file?): {exc}") from exc
    if not isinstance(payload, dict) or "format" not in payload:
        raise FileFormatError(f"{path}: not a multipred JMVAE file (no 'format' entry)")
    if payload["format"] != FORMAT:
        raise FileFormatError(f"{path}: holds a {payload['format']!r} file, expected {FORMAT!r}")
    version = payload.get("format_version")
    if not isinstance(version, int) or version < 1 or version > FORMAT_VERSION:
        raise FileFormatError(f"{path}: format_version {version!r} is not supported "
                              f"(this multipred reads versions 1 to {FORMAT_VERSION})")
    try:
        header = json.loads(payload["header"])
        order = [str(m) for m in header["modality_order"]]
        params = dict(header["params"])
        # the modality order fixes how the encoder branches are concatenated: restore it
        params["modalities"] = {m: params["modalities"][m] for m in order}
        params["likelihoods"] = {m: params["likelihoods"][m] for m in order}
        input_dims = {m: int(header["input_dims"][m]) for m in order}
        state = payload["state_dict"]
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: damaged header: {exc}") from exc
    try:
        model = cls(**params)
    except (TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: invalid configuration in the header: {exc}") from exc
    if list(input_dims) != list(model.modalities):
        raise FileFormatError(f"{path}: input_dims names {list(input_dims)} do not match the "
                              f"modalities {list(model.modalities)}")
    for m, d in input_dims.items():
        if d < 1:
            raise FileFormatError(f"{path}: input_dims[{m!r}] = {d} is not a positive size")
    model._build(input_dims)
    expected = model._net.state_dict()
    if not isinstance(state, Mapping):
        raise FileFormatError(f"{path}: state_dict is a {type(state).__name__}, not a dict")
    missing = [k for k in expected if k not in state]
    extra = [k for k in state if k not in expected]
    if missing or extra:
        raise FileFormatError(f"{path}: tensor names do not match the configuration; missing "
                              f"{missing[:5]}, unexpected {extra[:5]}")
    for k, ref in expected.items():
        t = state[k]
        if not isinstance(t, torch.Tensor) or tuple(t.shape) != tuple(ref.shape):
            shape = tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
            raise FileFormatError(f"{path}: tensor {k!r} has shape {shape}, expected "
                                  f"{tuple(ref.shape)}")
        if t.dtype != ref.dtype:
            raise FileFormatError(f"{path}: tensor {k!r} has dtype {t.dtype}, expected {ref.dtype}")
        if not bool(torch.isfinite(t).all()):
            raise FileFormatError(f"{path}: tensor {k!r} holds NaN or infinite values")
    model._net.load_state_dict(state)
    model._net.eval()
    model.n_epochs_ = int(header.get("n_epochs", 0))
    model.history_ = {str(k): [float(x) for x in v] for k, v in header.get("history", {}).items()}
    if "training" in payload:  # a training checkpoint: continue exactly where it stopped
        _restore_training(model, payload["training"], path, torch)
    return model


def _restore_training(model, training, path, torch) -> None:
    """Adam's state and the two random generators of a checkpoint written with
    ``save(..., training_state=True)``."""
    import numpy as np

    try:
        opt = torch.optim.Adam(model._net.parameters(), lr=model.lr, fused=True)
        opt.load_state_dict(training["optimizer"])
        noise = torch.Generator()
        noise.set_state(training["noise"])
        order = np.random.default_rng()
        order.bit_generator.state = json.loads(training["order_rng"])
    except (KeyError, TypeError, ValueError, RuntimeError) as exc:
        raise FileFormatError(f"{path}: damaged training state: {exc}") from exc
    model._opt, model._noise, model._order_rng = opt, noise, order
