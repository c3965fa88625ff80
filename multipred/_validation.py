"""Input checks shared by every model and analysis: one place, one wording.

Every failure raises ``ValueError`` (or ``TypeError`` for a wrong kind of object) with a message
that names the argument, what was expected and what was given.
"""

from __future__ import annotations

import numbers
from collections.abc import Mapping

import numpy as np


def check_positive_int(value, name: str, *, minimum: int = 1) -> int:
    """Return ``value`` as int if it is an integer >= ``minimum``, else raise ValueError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value}")
    return int(value)


def check_positive_float(value, name: str, *, allow_zero: bool = False) -> float:
    """Return ``value`` as float if it is finite and > 0 (or >= 0 with ``allow_zero``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a positive number, got {value!r}")
    v = float(value)
    if not np.isfinite(v) or v < 0 or (v == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be a finite number {bound}, got {value!r}")
    return v


def check_array(x, name: str, *, ndim: int | None = None, dtype=None, finite: bool = True,
                min_rows: int = 1, n_features: int | None = None) -> np.ndarray:
    """Convert ``x`` to an ndarray and check its rank, emptiness, finiteness and width.

    Parameters
    ----------
    x : array_like
    name : str
        The argument's name, used in messages.
    ndim : int, optional
        Required number of dimensions.
    dtype : numpy dtype, optional
        Convert to this dtype (after checking the input is numeric).
    finite : bool
        Refuse NaN and infinite values.
    min_rows : int
        Minimum length of the first axis.
    n_features : int, optional
        Required size of the last axis (for 2-D data).
    """
    try:
        arr = np.asarray(x)
    except Exception as exc:  # ragged lists and the like
        raise ValueError(f"{name} could not be converted to an array: {exc}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(f"{name} must hold numbers, got dtype {arr.dtype}")
    if ndim is not None and arr.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-D, got an array of shape {arr.shape}")
    if arr.ndim == 0 or arr.shape[0] < min_rows:
        raise ValueError(f"{name} must have at least {min_rows} row(s), got shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} is empty (shape {arr.shape})")
    if n_features is not None and arr.shape[-1] != n_features:
        raise ValueError(f"{name} must have {n_features} features (columns), "
                         f"got {arr.shape[-1]} (shape {arr.shape})")
    if dtype is not None:
        arr = arr.astype(dtype, copy=False)
    if finite and np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        bad = int(np.size(arr) - np.count_nonzero(np.isfinite(arr)))
        raise ValueError(f"{name} contains {bad} NaN or infinite value(s); clean the input first")
    return arr


def check_data(data, *, known: Mapping[str, int] | None = None, required: bool = False,
               dtype=None, name: str = "data", min_samples: int = 1) -> dict[str, np.ndarray]:
    """Validate a modality dict ``{name: (n_samples, n_features) array}``.

    Parameters
    ----------
    data : dict
        Maps modality name to a 2-D numeric array. Drop-out is expressed by leaving a modality
        out of the dict.
    known : mapping, optional
        The model's modalities and their feature counts. Unknown names are refused; each given
        array must have the known width.
    required : bool
        Every modality in ``known`` must be present (training needs all of them).
    dtype : numpy dtype, optional
        Convert every array to this dtype.
    name : str
        Argument name for messages.
    min_samples : int
        Minimum number of samples (rows).

    Returns
    -------
    dict
        A new dict with validated arrays, in the order of ``known`` when given.
    """
    if not isinstance(data, Mapping):
        raise TypeError(f"{name} must be a dict mapping modality name to a 2-D array "
                        f"(n_samples, n_features), got {type(data).__name__}")
    if len(data) == 0:
        raise ValueError(f"{name} is empty: give at least one modality")
    for key in data:
        if not isinstance(key, str):
            raise ValueError(f"{name} keys must be modality names (str), got {key!r}")
    if known is not None:
        unknown = [k for k in data if k not in known]
        if unknown:
            raise ValueError(f"{name} has unknown modality name(s) {unknown}; "
                             f"this model knows {list(known)}")
        if required:
            missing = [k for k in known if k not in data]
            if missing:
                raise ValueError(f"{name} is missing modality(ies) {missing}; "
                                 f"all of {list(known)} are needed here")
        order = [k for k in known if k in data]
    else:
        order = list(data)
    out: dict[str, np.ndarray] = {}
    n = None
    for key in order:
        width = None if known is None else known[key]
        arr = check_array(data[key], f"{name}[{key!r}]", ndim=2, dtype=dtype,
                          min_rows=min_samples, n_features=width)
        if n is None:
            n = arr.shape[0]
        elif arr.shape[0] != n:
            sizes = {k: np.shape(data[k])[0] for k in order}
            raise ValueError(f"{name}: modalities have different numbers of samples {sizes}")
        out[key] = arr
    return out


def n_samples(data: Mapping[str, np.ndarray]) -> int:
    """Number of rows of a validated modality dict."""
    return next(iter(data.values())).shape[0]


def check_image_shape(shape, expected, name: str, *, trained: str = "the model was trained on"
                      ) -> tuple[int, int, int]:
    """Refuse an image whose ``(height, width, channels)`` differs from ``expected``.

    One check for every reader of raw images (the preprocessor, the runtime, the command
    line): the shape is compared axis by axis, never by counting values, so a ``(5, 4, 3)``
    frame is refused by a model trained on ``(4, 5, 3)`` frames.

    Parameters
    ----------
    shape : sequence of int
        The image's shape (one frame, without the sample axis).
    expected : sequence of int
        ``(height, width, channels)`` the model or preprocessor was fitted on.
    name : str
        What the image is, for the message (e.g. ``"sample['visual']"``, a file name).
    trained : str
        How the message names the origin of ``expected``.

    Returns
    -------
    tuple of int
        ``expected`` as a tuple.
    """
    expected = tuple(int(s) for s in expected)
    shape = tuple(int(s) for s in shape)
    if shape != expected:
        raise ValueError(f"{name}: image shape {shape} (height, width, channels), but "
                         f"{trained} {expected}")
    return expected
