"""The authors' MATLAB layout: one folder per set holding ``images.mat``, ``theta.mat``,
``xy.mat`` and ``poses.mat``.

* ``images.mat``, variable ``images``: a 1 x N cell array of H x W x 3 uint8 images
  (float images in [0, 1] are accepted on reading and rounded to uint8);
* ``theta.mat``, variable ``theta``: (4, 6, N) protraction angles (rad), axis 0 = whisker
  column (front to back), axis 1 = row (1-3 right, 4-6 left);
* ``xy.mat``, variable ``xy``: (2, 4, 6, N) x and y deflections;
* ``poses.mat``, variable ``poses``: N x 3 head poses (x m, y m, theta rad in [-pi, pi)).

The tactile vector is ``concat(theta.reshape(-1, N).T, xy.reshape(-1, N).T)`` in C order, so
whisker ``w = column * 6 + row`` sits at tactile index ``w`` (angle), ``24 + w`` (x) and
``48 + w`` (y). Writing also stores the fields the authors' layout has no place for
(``images_right.mat``, ``odometry.mat``, ``base_poses.mat``, ``contacts.mat``, ``times.mat``,
``range.mat`` and ``meta.json``); their scripts ignore them and :func:`read_matlab` restores them,
so a round trip is exact. ``range.mat``, variable ``range``: N x 9 single-precision infrared
distances in metres (the base's ring, sensor 0 straight ahead, then counter-clockwise).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from multipred._io import FileFormatError, atomic_write
from multipred.data.dataset import N_TACTILE, Dataset

_CORE = ("images", "theta", "xy", "poses")
_EXTRA = {"images_right": "visual_right", "odometry": "odometry", "base_poses": "base_poses",
          "contacts": "contacts", "times": "times", "range": "range"}


def is_matlab_set(folder) -> bool:
    """True when ``folder`` holds the four files of the authors' layout."""
    folder = Path(folder)
    return all((folder / f"{name}.mat").is_file() for name in _CORE)


def missing_variables(folder) -> list[str]:
    """The required ``.mat`` files ``folder`` lacks, when it holds some but not all of them.

    An empty list means the folder is either a complete set or holds none of the files.
    """
    folder = Path(folder)
    have = [name for name in _CORE if (folder / f"{name}.mat").is_file()]
    return [] if not have else [f"{name}.mat" for name in _CORE if name not in have]


def tactile_to_matlab(tactile: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Split (N, 72) tactile vectors into ``theta`` (4, 6, N) and ``xy`` (2, 4, 6, N)."""
    tactile = np.asarray(tactile)
    if tactile.ndim != 2 or tactile.shape[1] != N_TACTILE:
        raise ValueError(f"tactile must have shape (n, {N_TACTILE}), got {tactile.shape}")
    n = tactile.shape[0]
    theta = tactile[:, :24].T.reshape(4, 6, n)
    xy = tactile[:, 24:].T.reshape(2, 4, 6, n)
    return theta, xy


def tactile_from_matlab(theta: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """Join ``theta`` (4, 6, N) and ``xy`` (2, 4, 6, N) into (N, 72) in the authors' order."""
    theta, xy = np.asarray(theta), np.asarray(xy)
    if theta.ndim != 3 or theta.shape[:2] != (4, 6):
        raise ValueError(f"theta must have shape (4, 6, N), got {theta.shape}")
    n = theta.shape[2]
    if xy.shape != (2, 4, 6, n):
        raise ValueError(f"xy must have shape (2, 4, 6, {n}) to match theta, got {xy.shape}")
    return np.concatenate([theta.reshape(-1, n).T, xy.reshape(-1, n).T], axis=1)


def _savemat(path: Path, name: str, value) -> None:
    import scipy.io

    def write(tmp):
        with open(tmp, "wb") as fh:
            scipy.io.savemat(fh, {name: value}, do_compression=True)

    atomic_write(path, write)


def _loadmat(path: Path, name: str):
    import scipy.io

    try:
        content = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises several kinds for corrupt files
        raise FileFormatError(f"{path}: cannot be read as a MATLAB file: {exc}") from exc
    if name not in content:
        found = sorted(k for k in content if not k.startswith("__"))
        raise FileFormatError(f"{path}: no variable {name!r} (found {found})")
    return content[name]


def _cell_to_images(cell, path) -> np.ndarray:
    cell = np.asarray(cell)
    if cell.dtype != object:
        if cell.ndim == 4:  # a plain (H, W, 3, N) array instead of a cell array
            cell_items = [cell[..., i] for i in range(cell.shape[-1])]
        else:
            raise FileFormatError(f"{path}: 'images' must be a 1 x N cell array of "
                                  f"H x W x 3 images, got an array of shape {cell.shape}")
    else:
        cell_items = list(cell.ravel())
    images = []
    for i, img in enumerate(cell_items):
        img = np.asarray(img)
        if img.ndim != 3 or img.shape[2] != 3:
            raise FileFormatError(f"{path}: image {i} has shape {img.shape}, expected H x W x 3")
        if img.dtype != np.uint8:
            if not np.issubdtype(img.dtype, np.floating) or img.min() < 0 or img.max() > 1:
                raise FileFormatError(f"{path}: image {i} must be uint8 or float in [0, 1], "
                                      f"got {img.dtype} in [{img.min()}, {img.max()}]")
            img = np.round(img * 255.0).astype(np.uint8)
        images.append(img)
    if not images:
        raise FileFormatError(f"{path}: the images cell array is empty")
    if len({im.shape for im in images}) > 1:
        raise FileFormatError(f"{path}: images have different shapes")
    return np.stack(images)


def _images_to_cell(images: np.ndarray) -> np.ndarray:
    cell = np.empty((1, images.shape[0]), dtype=object)
    for i in range(images.shape[0]):
        cell[0, i] = np.ascontiguousarray(images[i])
    return cell


def write_matlab(dataset: Dataset, folder) -> Path:
    """Write ``dataset`` into ``folder`` in the authors' layout (plus the extra fields)."""
    if not isinstance(dataset, Dataset):
        raise ValueError(f"dataset must be a Dataset, got {type(dataset).__name__}")
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    theta, xy = tactile_to_matlab(dataset.tactile.astype(np.float64))
    _savemat(folder / "images.mat", "images", _images_to_cell(dataset.visual))
    _savemat(folder / "theta.mat", "theta", theta)
    _savemat(folder / "xy.mat", "xy", xy)
    _savemat(folder / "poses.mat", "poses", dataset.poses)
    for fname, field in _EXTRA.items():
        value = getattr(dataset, field)
        if value is None:
            continue
        if field == "visual_right":
            value = _images_to_cell(value)
        elif field == "contacts":
            value = value.astype(np.uint8)
        elif field == "times":
            value = value.reshape(-1, 1)
        _savemat(folder / f"{fname}.mat", fname, value)
    meta = json.dumps(dataset.meta, sort_keys=True, indent=1)
    atomic_write(folder / "meta.json", lambda tmp: Path(tmp).write_text(meta))
    return folder


def read_matlab(folder) -> Dataset:
    """Read a set stored in the authors' layout (and the extra files, when present).

    Raises
    ------
    FileNotFoundError
        A required file is missing.
    FileFormatError
        A file is unreadable or holds the wrong shapes.
    """
    folder = Path(folder)
    for name in _CORE:
        if not (folder / f"{name}.mat").is_file():
            raise FileNotFoundError(f"{folder}: missing {name}.mat (the authors' layout needs "
                                    "images.mat, theta.mat, xy.mat and poses.mat)")
    images = _cell_to_images(_loadmat(folder / "images.mat", "images"), folder / "images.mat")
    theta = _loadmat(folder / "theta.mat", "theta")
    xy = _loadmat(folder / "xy.mat", "xy")
    poses = np.asarray(_loadmat(folder / "poses.mat", "poses"), dtype=np.float64)
    n = images.shape[0]
    if theta.ndim == 2 and theta.shape == (4, 6):  # MATLAB drops a trailing singleton N = 1
        theta = theta[..., None]
    if xy.ndim == 3 and xy.shape == (2, 4, 6):
        xy = xy[..., None]
    try:
        tactile = tactile_from_matlab(theta, xy)
    except ValueError as exc:
        raise FileFormatError(f"{folder}: {exc}") from exc
    if poses.shape == (3, n) and n != 3:
        poses = poses.T
    if tactile.shape[0] != n or poses.shape != (n, 3):
        raise FileFormatError(f"{folder}: {n} images but theta/xy hold {tactile.shape[0]} "
                              f"samples and poses has shape {poses.shape} (expected ({n}, 3))")
    extra = {}
    for fname, field in _EXTRA.items():
        path = folder / f"{fname}.mat"
        if not path.is_file():
            continue
        value = _loadmat(path, fname)
        if field == "visual_right":
            value = _cell_to_images(value, path)
        elif field == "contacts":
            value = np.asarray(value).astype(bool)
        elif field == "times":
            value = np.asarray(value, dtype=np.float64).reshape(-1)
        extra[field] = value
    meta = {}
    if (folder / "meta.json").is_file():
        meta = json.loads((folder / "meta.json").read_text())
    else:
        meta = {"set": folder.name, "source": "authors' .mat layout"}
    try:
        return Dataset(images, tactile, poses, meta=meta, **extra)
    except ValueError as exc:
        raise FileFormatError(f"{folder}: {exc}") from exc
