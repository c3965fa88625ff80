"""Export a trained MultiPredNet as one light-weight file for :mod:`multipred.runtime`.

The file is an ``.npz`` (no pickle, atomic write) of format ``"multipred.Runtime"``: the
weights ``W_<i>_<l>`` and ``Wz_<i>`` in the storage dtype (float16 halves the file; the runtime
computes in float32), the amortised map's ``A_*`` arrays in the same dtype, and a JSON header
with the layer sizes, input widths, cause learning rates, ``cause_init``, the activation slope,
the authors' stopping criteria resolved for this model, the preprocessing of every modality
(its kind and fitted state: image shape, the training set's min-max scaler, the sensor's range;
the visual and tactile entries also under their version-1 keys) and where the model came from.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from multipred._io import save_npz
from multipred.runtime import FORMAT, FORMAT_VERSION, STORAGE_DTYPES


def export_model(net, path, *, preprocessor=None, dtype="float16", source=None,
                 modalities=None) -> Path:
    """Write ``net`` (and its preprocessing) to ``path`` for :func:`multipred.runtime.load`.

    Parameters
    ----------
    net : MultiPredNet
        A trained model; its amortised map (``net.amortiser_``) is included if fitted.
    path : str or Path
        Output file (``.npz`` appended if missing).
    preprocessor : multipred.data.Preprocessor, optional
        The fitted preprocessing of the model's training data (lets the runtime take raw
        sensor values).
    dtype : {"float16", "float32"}
        Storage dtype of the weights and the amortised map.
    source : str, optional
        Recorded in the header (e.g. the model's path).
    modalities : sequence of str, optional
        The modalities the file carries (default: all of the model's). A strict subset gives
        the model with the others absent, as under drop-out, and carries no amortised guess
        (it maps every modality's layers together).

    Returns
    -------
    Path
        The file written.
    """
    from multipred.pcn.amortiser import amortiser_arrays
    from multipred.pcn.engine import criteria
    from multipred.pcn.model import MultiPredNet

    if not isinstance(net, MultiPredNet):
        raise ValueError(f"net must be a MultiPredNet, got {type(net).__name__}")
    if dtype not in STORAGE_DTYPES:
        raise ValueError(f"dtype must be one of {STORAGE_DTYPES}, got {dtype!r}")
    net._checked_weights()
    dt = np.dtype(dtype)
    names = list(net.modalities)
    if modalities is not None:
        from multipred.data.modalities import check_modalities

        names = [m for m in names if m in check_modalities(
            modalities, available=names, where="the model", option="modalities")]
    full = names == list(net.modalities)
    arrays = {}
    for i, m in enumerate(names):
        for l, W in enumerate(net.weights[m]):
            arrays[f"W_{i}_{l}"] = _cast(W, dt, f"weights[{m!r}][{l}]")
        arrays[f"Wz_{i}"] = _cast(net.latent_weights[m], dt, f"latent_weights[{m!r}]")
    amort = None
    if net.amortiser_ is not None and full:
        amort, a_arrays = amortiser_arrays(net.amortiser_)
        arrays.update({k: _cast(v, dt, f"amortiser array {k}") for k, v in a_arrays.items()})
    pre = None
    if preprocessor is not None:
        preprocessor._check_fitted()
        state = preprocessor.to_dict()  # the fitted states by modality
        lacking = [m for m in names if m not in state["modalities"]]
        if lacking:
            raise ValueError(f"preprocessor holds no preprocessing of {', '.join(lacking)}, "
                             f"which the model takes (it has {', '.join(state['modalities'])})")
        pre = {k: state[k] for k in ("tactile_min", "tactile_max", "image_shape") if k in state}
        pre["eye"] = preprocessor.eye
        pre["modalities"] = {m: state["modalities"][m] for m in names}
    crit = criteria(net, "reference")
    header = {"format": FORMAT, "format_version": FORMAT_VERSION, "dtype": dt.name,
              "modality_order": names,
              "modalities": {m: list(net.modalities[m]) for m in names},
              "latent": net.latent, "input_dims": {m: net.input_dims_[m] for m in names},
              "cause_lr": {k: v for k, v in net._cause_lr.items() if k in names or k == "latent"},
              "cause_init": net.cause_init,
              "slope": float(net._slope), "criteria": {m: [float(v) for v in crit[m]]
                                                       for m in names},
              "preprocessing": pre, "amortiser": amort,
              "source": None if source is None else str(source),
              "model_dtype": net.dtype}
    return save_npz(path, arrays, header)


def _cast(a, dt, name):
    a = np.asarray(a)
    if dt == np.float16:
        big = np.abs(a).max() if a.size else 0.0
        if big > np.finfo(np.float16).max:  # float16's largest number, 65504, is exported
            raise ValueError(f"{name} holds values up to {big:g}, beyond float16's range; "
                             "export with dtype='float32'")
    return a.astype(dt)


def load_for_export(model):
    """``(net, preprocessor or None)`` from a trained-model folder or a model ``.npz`` file."""
    from multipred._record import read_json, read_trained_folder
    from multipred.pcn.model import MultiPredNet

    model = Path(model)
    if model.is_dir():
        path = model / "model.npz"
        if (model / "entry.json").exists():  # a folder from 'multipred train': checked whole
            _, pre = read_trained_folder(model, model="multipred")
        elif (model / "preprocessor.json").exists():  # a model and its preprocessing alone
            from multipred.data import Preprocessor

            pre = Preprocessor.from_dict(read_json(model / "preprocessor.json"))
        else:
            pre = None
        if not path.exists():
            raise FileNotFoundError(f"{model}: no model.npz in this folder (a MultiPredNet "
                                    "folder from 'multipred train' holds one)")
        return MultiPredNet.load(path), pre
    return MultiPredNet.load(model), None
