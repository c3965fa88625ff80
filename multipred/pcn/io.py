"""Saving and loading MultiPredNet models (``.npz``, no pickle, JSON header, atomic write).

Format ``"multipred.MultiPredNet"``, version 2. Arrays: ``W_<i>_<l>`` (weights of layer ``l`` of
the ``i``-th modality), ``Wz_<i>`` (latent weights), if saved the per-sample training causes
``C_<i>_<l>`` and ``Z`` so that ``fit`` can continue exactly, and, if fitted, the amortised map
(``A_*`` arrays, see :func:`multipred.pcn.amortiser.amortiser_arrays`). The header holds the
constructor configuration, the input widths, the modality order, the training history, the
state of the random generator and ``"amortiser"`` (null or the map's description).

Version 1 (no amortiser) is still read.
"""

from __future__ import annotations

import numpy as np

from multipred._io import FileFormatError, load_npz, save_npz
from multipred.pcn import _memory

FORMAT = "multipred.MultiPredNet"
FORMAT_VERSION = 2


def save_model(net, path, *, include_training_state=True):
    """Write ``net`` to ``path`` (``.npz`` appended if missing); returns the final path."""
    net._checked_weights()
    names = list(net.modalities)
    arrays = {}
    for i, m in enumerate(names):
        for l, W in enumerate(net.weights[m]):
            arrays[f"W_{i}_{l}"] = W
        arrays[f"Wz_{i}"] = net.latent_weights[m]
    train = include_training_state and net._train is not None
    if train:
        for i, m in enumerate(names):
            for l, c in enumerate(net._train.c[m]):
                arrays[f"C_{i}_{l}"] = c
        arrays["Z"] = net._train.z
    amort = None
    if getattr(net, "amortiser_", None) is not None:
        from multipred.pcn.amortiser import amortiser_arrays

        amort, a_arrays = amortiser_arrays(net.amortiser_)
        arrays.update(a_arrays)
    header = {"format": FORMAT, "format_version": FORMAT_VERSION,
              "config": net.get_params(), "modality_order": names,
              "input_dims": dict(net.input_dims_), "history": net.history_,
              "rng_state": net._rng.bit_generator.state, "has_training_state": bool(train),
              "amortiser": amort}
    return save_npz(path, arrays, header)


def load_model(path):
    """Read a model written by :func:`save_model`, checking every field and shape."""
    from multipred.pcn.engine import State
    from multipred.pcn.model import MultiPredNet

    header, arrays = load_npz(path, expected_format=FORMAT, max_version=FORMAT_VERSION)
    try:
        config = dict(header["config"])
        names = list(header["modality_order"])
        dims = {str(k): int(v) for k, v in dict(header["input_dims"]).items()}
        history = list(header["history"])
        has_train = bool(header["has_training_state"])
        rng_state = header["rng_state"]
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: header is incomplete or malformed ({exc!r})") from exc
    try:  # the JSON header is written with sorted keys: restore the modality order
        config["modalities"] = {m: config["modalities"][m] for m in names}
        net = MultiPredNet(**config)
    except (KeyError, TypeError, ValueError) as exc:
        raise FileFormatError(f"{path}: stored configuration is invalid: {exc}") from exc
    if names != list(net.modalities) or sorted(dims) != sorted(names):
        raise FileFormatError(f"{path}: modality lists disagree: order {names}, "
                              f"configuration {list(net.modalities)}, input_dims {list(dims)}")
    dt = net._dtype
    expected = {}
    for i, m in enumerate(names):
        below = [dims[m]] + net.modalities[m][:-1]
        for l, (n, nb) in enumerate(zip(net.modalities[m], below)):
            expected[f"W_{i}_{l}"] = (n, nb)
        expected[f"Wz_{i}"] = (net.latent, net.modalities[m][-1])
    n_train = None
    if has_train:
        if "Z" not in arrays:
            raise FileFormatError(f"{path}: training state announced but array 'Z' is missing")
        n_train = arrays["Z"].shape[0] if arrays["Z"].ndim == 2 else -1
        expected["Z"] = (n_train, net.latent)
        for i, m in enumerate(names):
            for l, s in enumerate(net.modalities[m]):
                expected[f"C_{i}_{l}"] = (n_train, s)
    amort = header.get("amortiser") if header.get("format_version", 1) >= 2 else None
    a_keys = [k for k in arrays if k.startswith("A_")]
    if amort is not None:
        from multipred.pcn.amortiser import amortiser_from_arrays

        net.amortiser_ = amortiser_from_arrays(amort, {k: arrays[k] for k in a_keys},
                                               net.modalities, net.latent, dims,
                                               where=str(path))
        used = [f"A_{t}_{i}" for i in range(len(names)) for t in ("mu", "P")] + \
            [f"A_{t}_{j}" for j in range(len(net.amortiser_.maps)) for t in ("y", "B")]
        expected.update({k: arrays[k].shape for k in used})
    missing = [k for k in expected if k not in arrays]
    extra = [k for k in arrays if k not in expected]
    if missing or extra:
        raise FileFormatError(f"{path}: arrays missing {missing}, unexpected {extra}")
    for k, shape in expected.items():
        if k in a_keys:
            continue  # checked by amortiser_from_arrays
        a = arrays[k]
        if a.shape != shape:
            raise FileFormatError(f"{path}: array {k!r} has shape {a.shape}, expected {shape}")
        if a.dtype != dt:
            raise FileFormatError(f"{path}: array {k!r} has dtype {a.dtype}, expected {dt}")
        if not np.all(np.isfinite(a)):
            raise FileFormatError(f"{path}: array {k!r} holds NaN or infinite values")
    net.input_dims_ = {m: dims[m] for m in names}
    copy = _memory.copy  # 64-byte aligned, as initialize() allocates them
    net.weights = {m: [copy(arrays[f"W_{i}_{l}"]) for l in range(len(net.modalities[m]))]
                   for i, m in enumerate(names)}
    net.latent_weights = {m: copy(arrays[f"Wz_{i}"]) for i, m in enumerate(names)}
    if has_train:
        net._train = State({m: [copy(arrays[f"C_{i}_{l}"])
                                 for l in range(len(net.modalities[m]))]
                             for i, m in enumerate(names)}, copy(arrays["Z"]))
    net.history_ = history
    try:
        net._rng.bit_generator.state = rng_state
    except (TypeError, ValueError, KeyError) as exc:
        raise FileFormatError(f"{path}: stored random-generator state is invalid") from exc
    return net
