"""The ``Dataset``: one recorded set of WhiskEye samples (images, whiskers, poses) and its files.

A ``Dataset`` holds, for ``n`` samples taken at peak whisker protraction:

========================  ======================  ==============================================
field                     shape, dtype            meaning
========================  ======================  ==============================================
``visual``                (n, H, W, 3) uint8      left-eye RGB frame (the models' visual input)
``tactile``               (n, 72) float32         raw tactile vector in the authors' order:
                                                  24 protraction angles (rad), 24 x and 24 y
                                                  deflections (see :mod:`multipred.data.matlab`)
``poses``                 (n, 3) float64          ground-truth head pose x (m), y (m), theta
                                                  (rad, wrapped to [-pi, pi))
``visual_right``          (n, H, W, 3) uint8      right-eye frame (optional)
``odometry``              (n, 3) float64          base odometry x, y, theta with drift (optional)
``base_poses``            (n, 3) float64          ground-truth base pose (optional)
``contacts``              (n, 24) bool            whisker touching something (optional)
``times``                 (n,) float64            seconds since the start of the recording
``range``                 (n, 9) float32          the base's 9 infrared distances (m, >= 0;
                                                  optional; data version 3 and later)
========================  ======================  ==============================================

plus ``meta``, a JSON-able dict (suite, set name, seed, simulator settings, version).
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from multipred._io import FileFormatError, load_npz, save_npz

FORMAT = "multipred.Dataset"
FORMAT_VERSION = 2  # 2: the optional ``range`` field (files of version 1 load unchanged)
N_TACTILE = 72
N_WHISKERS = 24
N_RANGE = 9

#: optional per-sample fields: name -> (trailing shape or None for "same as visual", dtype)
_OPTIONAL = {
    "visual_right": (None, np.uint8),
    "odometry": ((3,), np.float64),
    "base_poses": ((3,), np.float64),
    "contacts": ((N_WHISKERS,), np.bool_),
    "times": ((), np.float64),
    "range": ((N_RANGE,), np.float32),
}
FIELDS = ("visual", "tactile", "poses") + tuple(_OPTIONAL)


def wrap_angle(theta):
    """Wrap angles (radians) to ``[-pi, pi)``."""
    theta = np.asarray(theta, dtype=np.float64)
    out = np.mod(theta + np.pi, 2.0 * np.pi) - np.pi
    return np.where(out >= np.pi, out - 2.0 * np.pi, out)


def _as_float(x, name, shape_tail, dtype):
    try:
        arr = np.asarray(x)
    except Exception as exc:
        raise ValueError(f"{name} could not be converted to an array: {exc}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.number) or arr.dtype == bool):
        raise ValueError(f"{name} must hold numbers, got dtype {arr.dtype}")
    if arr.ndim != 1 + len(shape_tail) or arr.shape[1:] != tuple(shape_tail):
        want = "(n" + "".join(f", {s}" for s in shape_tail) + ")"
        raise ValueError(f"{name} must have shape {want}, got {arr.shape}")
    arr = arr.astype(dtype, copy=False)
    if np.issubdtype(arr.dtype, np.floating) and not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} contains NaN or infinite values")
    return arr


def _as_images(x, name):
    arr = np.asarray(x)
    if arr.ndim != 4 or arr.shape[-1] != 3:
        raise ValueError(f"{name} must have shape (n, height, width, 3), got {arr.shape}")
    if arr.dtype != np.uint8:
        raise ValueError(f"{name} must be uint8 RGB images, got dtype {arr.dtype} "
                         "(convert float images in [0, 1] with np.round(x * 255).astype(np.uint8))")
    return arr


class Dataset:
    """One recorded set of multimodal samples; validated on construction.

    Parameters
    ----------
    visual : array_like, (n, H, W, 3) uint8
        Left-eye images.
    tactile : array_like, (n, 72)
        Raw tactile vectors in the authors' order; stored as float32.
    poses : array_like, (n, 3)
        Ground-truth head poses; theta is wrapped to [-pi, pi).
    visual_right, odometry, base_poses, contacts, times, range : array_like, optional
        Optional per-sample fields (see the module docstring); ``range`` holds distances in
        metres and must not be negative.
    meta : dict, optional
        JSON-able description (suite, set, seed, simulator settings, version).

    Raises
    ------
    ValueError
        Wrong shapes or dtypes, different numbers of samples, NaN/inf, meta not JSON-able.
    """

    def __init__(self, visual, tactile, poses, *, visual_right=None, odometry=None,
                 base_poses=None, contacts=None, times=None, range=None,
                 meta: Mapping | None = None):
        self.visual = _as_images(visual, "visual")
        n = self.visual.shape[0]
        if n < 1:
            raise ValueError("a Dataset needs at least one sample, got visual of shape "
                             f"{self.visual.shape}")
        self.tactile = _as_float(tactile, "tactile", (N_TACTILE,), np.float32)
        poses = _as_float(poses, "poses", (3,), np.float64).copy()
        poses[:, 2] = wrap_angle(poses[:, 2])
        self.poses = poses
        given = {"visual_right": visual_right, "odometry": odometry, "base_poses": base_poses,
                 "contacts": contacts, "times": times, "range": range}
        for key, value in given.items():
            if value is None:
                setattr(self, key, None)
                continue
            tail, dtype = _OPTIONAL[key]
            if tail is None:
                arr = _as_images(value, key)
                if arr.shape[1:] != self.visual.shape[1:]:
                    raise ValueError(f"{key} must have the shape of visual {self.visual.shape}, "
                                     f"got {arr.shape}")
            else:
                arr = _as_float(value, key, tail, dtype)
            if key == "range" and arr.size and float(arr.min()) < 0:
                raise ValueError(f"range must hold distances >= 0 m, got a minimum of "
                                 f"{float(arr.min())}")
            setattr(self, key, arr)
        for key in FIELDS:
            arr = getattr(self, key)
            if arr is not None and arr.shape[0] != n:
                raise ValueError(f"{key} has {arr.shape[0]} samples but visual has {n}; every "
                                 "field must have one row per sample")
        meta = dict(meta or {})
        try:
            json.dumps(meta)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"meta must be JSON-able (str, numbers, lists, dicts): {exc}") from exc
        self.meta = meta

    # -- basic protocol -------------------------------------------------------------------
    def __len__(self) -> int:
        return int(self.visual.shape[0])

    @property
    def image_shape(self) -> tuple[int, int, int]:
        """(height, width, 3) of the frames."""
        return tuple(int(s) for s in self.visual.shape[1:])

    def arrays(self) -> dict[str, np.ndarray]:
        """The per-sample fields present, by name (no copies)."""
        return {k: getattr(self, k) for k in FIELDS if getattr(self, k) is not None}

    def modalities(self, *, defaults_only: bool = False) -> dict[str, np.ndarray]:
        """The raw sensory arrays present, by registered modality name (no copies).

        See :mod:`multipred.data.modalities`; ``defaults_only`` leaves out the modalities used
        only when asked for (the right eye).
        """
        from multipred.data.modalities import MODALITIES, present

        return {n: getattr(self, MODALITIES[n].field)
                for n in present(self, defaults_only=defaults_only)}

    def __repr__(self) -> str:
        name = self.meta.get("set", "?")
        extra = ", ".join(k for k in _OPTIONAL if getattr(self, k) is not None)
        return (f"Dataset(set={name!r}, n={len(self)}, image={self.image_shape}, "
                f"optional=[{extra}])")

    def __eq__(self, other) -> bool:
        if not isinstance(other, Dataset):
            return NotImplemented
        a, b = self.arrays(), other.arrays()
        return (a.keys() == b.keys() and all(a[k].dtype == b[k].dtype and
                                             np.array_equal(a[k], b[k]) for k in a)
                and self.meta == other.meta)

    __hash__ = None

    def __getitem__(self, index) -> Dataset:
        return self.subset(index)

    def subset(self, index) -> Dataset:
        """A new Dataset holding the samples picked by a slice, integer array or boolean mask."""
        if isinstance(index, (int, np.integer)):
            index = slice(int(index), int(index) + 1 if int(index) != -1 else None)
        if not isinstance(index, slice):
            idx = np.asarray(index)
            if idx.dtype == bool:
                if idx.shape != (len(self),):
                    raise ValueError(f"boolean index must have shape ({len(self)},), "
                                     f"got {idx.shape}")
            elif not np.issubdtype(idx.dtype, np.integer):
                raise ValueError(f"index must be a slice, integers or booleans, got {idx.dtype}")
            index = idx
        picked = {k: v[index] for k, v in self.arrays().items()}
        if picked["visual"].shape[0] == 0:
            raise ValueError("the selection is empty; a Dataset needs at least one sample")
        return Dataset(meta=self.meta, **picked)

    # -- files ------------------------------------------------------------------------------
    def save(self, path) -> Path:
        """Write the dataset to ``path`` (.npz, atomic, no pickle); return the path written."""
        header = {"format": FORMAT, "format_version": FORMAT_VERSION, "meta": self.meta,
                  "n_samples": len(self)}
        return save_npz(path, self.arrays(), header)

    @classmethod
    def load(cls, path) -> Dataset:
        """Read a file written by :meth:`save`; every field is validated again."""
        header, arrays = load_npz(path, expected_format=FORMAT, max_version=FORMAT_VERSION)
        unknown = set(arrays) - set(FIELDS)
        missing = {"visual", "tactile", "poses"} - set(arrays)
        if missing:
            raise FileFormatError(f"{path}: missing array(s) {sorted(missing)}")
        if unknown:
            raise FileFormatError(f"{path}: unknown array(s) {sorted(unknown)}")
        try:
            ds = cls(meta=header.get("meta", {}), **arrays)
        except ValueError as exc:
            raise FileFormatError(f"{path}: {exc}") from exc
        if header.get("n_samples") not in (None, len(ds)):
            raise FileFormatError(f"{path}: header says {header['n_samples']} samples, "
                                  f"arrays hold {len(ds)}")
        return ds


def concatenate(datasets: Sequence[Dataset], *, meta: Mapping | None = None) -> Dataset:
    """Join datasets sample-wise (e.g. training batches); fields missing anywhere are dropped.

    ``times`` restart in every batch and are kept as recorded. ``meta`` defaults to the first
    dataset's meta with a ``"batches"`` list holding every part's meta.
    """
    datasets = list(datasets)
    if not datasets or not all(isinstance(d, Dataset) for d in datasets):
        raise ValueError("concatenate needs a non-empty sequence of Dataset objects")
    shapes = {d.image_shape for d in datasets}
    if len(shapes) > 1:
        raise ValueError(f"cannot concatenate datasets with different image shapes {shapes}")
    keys = [k for k in FIELDS if all(getattr(d, k) is not None for d in datasets)]
    joined = {k: np.concatenate([getattr(d, k) for d in datasets]) for k in keys}
    if meta is None:
        meta = dict(datasets[0].meta)
        meta["batches"] = [d.meta for d in datasets]
    return Dataset(meta=meta, **joined)


def _natural_key(name: str):
    order = 0 if name == "train" else 1
    return (order, [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", name)])


def read_sets(path) -> dict[str, Dataset]:
    """Read a data path given on the command line: one ``.npz`` file or a suite folder.

    A file gives ``{file stem: Dataset}``; a folder is read by :func:`load_suite`.
    """
    path = Path(path)
    if path.is_file():
        return {path.stem: Dataset.load(path)}
    if not path.is_dir():
        raise FileNotFoundError(f"no such data file or folder: {path}")
    return load_suite(path)


def load_suite(folder) -> dict[str, Dataset]:
    """Read every set of a suite folder into ``{set name: Dataset}`` ("train" first).

    The folder may hold one ``<name>.npz`` per set (as written by ``multipred simulate``), or
    the authors' ``.mat`` layout: either directly (one set, named after the folder) or one
    sub-folder per set (see :mod:`multipred.data.matlab`).
    """
    from multipred.data.matlab import is_matlab_set, missing_variables, read_matlab

    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no such suite folder: {folder}")
    sets: dict[str, Dataset] = {}
    for path in folder.glob("*.npz"):
        sets[path.stem] = Dataset.load(path)
    subs = sorted(sub for sub in folder.iterdir() if sub.is_dir())
    for place, name in [(folder, folder.name)] + [(sub, sub.name) for sub in subs]:
        missing = missing_variables(place)
        if missing:
            raise FileNotFoundError(
                f"{place}: set {name!r} of the authors' .mat layout is incomplete: missing "
                f"{', '.join(missing)} (a set needs images.mat, theta.mat, xy.mat and poses.mat)")
    if not sets:
        if is_matlab_set(folder):
            sets[folder.name] = read_matlab(folder)
        else:
            for sub in subs:
                if is_matlab_set(sub):
                    sets[sub.name] = read_matlab(sub)
    else:
        extra = [sub.name for sub in subs if is_matlab_set(sub) and sub.name not in sets]
        if extra:
            raise ValueError(f"{folder} holds <set>.npz files and also .mat sets "
                             f"{extra} with no .npz of the same name; keep one layout per folder "
                             "(the .mat sets would be left out)")
    if not sets:
        raise FileNotFoundError(f"{folder} holds no dataset: expected <set>.npz files or the "
                                "authors' .mat layout (images.mat, theta.mat, xy.mat, poses.mat)")
    return {k: sets[k] for k in sorted(sets, key=_natural_key)}
