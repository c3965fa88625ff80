"""Atomic, pickle-free ``.npz`` files with a JSON header, shared by every saved object.

Layout: the arrays under their own names plus ``__header__``, a 0-d unicode array holding
JSON with at least ``{"format": <kind>, "format_version": <int>}``.
"""

from __future__ import annotations

import json
import os
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

HEADER_KEY = "__header__"


class FileFormatError(ValueError):
    """A file that cannot be read as what it claims to be (truncated, wrong kind, bad shapes)."""


def current_umask() -> int:
    """The process's file-mode creation mask (read without changing it where possible)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def atomic_write(path, write, *, suffix: str = ".tmp") -> Path:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path``.

    The temporary file lives in the destination folder, so the rename is atomic on POSIX and a
    crash never leaves a half-written file under the final name. The file gets the mode an
    ordinary ``open`` would give it (``0o666`` less the user's umask), not the private mode of
    a temporary file, so every file of a run is readable alike.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError as exc:
        raise OSError(exc.errno, f"{path}: cannot write this file ({exc.strerror or exc})"
                      ) from exc
    os.close(fd)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~current_umask())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def save_npz(path, arrays: Mapping[str, np.ndarray], header: Mapping, *,
             compress: bool = True) -> Path:
    """Write ``arrays`` and a JSON ``header`` to ``path`` (.npz) atomically, without pickle."""
    path = Path(path)
    if path.suffix != ".npz":
        path = path.with_suffix(path.suffix + ".npz") if path.suffix else path.with_suffix(".npz")
    if HEADER_KEY in arrays:
        raise ValueError(f"array name {HEADER_KEY!r} is reserved")
    for key, arr in arrays.items():
        if np.asarray(arr).dtype == object:
            raise ValueError(f"array {key!r} has dtype object, which cannot be saved without pickle")
    payload = {k: np.asarray(v) for k, v in arrays.items()}
    payload[HEADER_KEY] = np.array(json.dumps(dict(header), sort_keys=True))
    saver = np.savez_compressed if compress else np.savez

    def write(tmp):
        with open(tmp, "wb") as fh:
            saver(fh, **payload)

    return atomic_write(path, write)


def load_npz(path, *, expected_format: str, max_version: int) -> tuple[dict, dict[str, np.ndarray]]:
    """Read a file written by :func:`save_npz`; return ``(header, arrays)``.

    Raises
    ------
    FileNotFoundError
        No such file.
    FileFormatError
        The file is not a readable .npz, has no header, is of another kind, or is newer than
        this version of multipred understands.
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    if path.is_dir():
        raise FileFormatError(f"{path}: is a folder, expected an .npz file")
    if not zipfile.is_zipfile(path):
        raise FileFormatError(f"{path}: not an .npz file (no zip archive: truncated or corrupt, "
                              "a text file or another format)")
    try:
        with np.load(path, allow_pickle=False) as z:
            if HEADER_KEY not in z.files:
                raise FileFormatError(f"{path}: not a multipred file (no {HEADER_KEY} entry)")
            header = json.loads(str(z[HEADER_KEY][()]))
            arrays = {k: z[k] for k in z.files if k != HEADER_KEY}
    except FileFormatError:
        raise
    except (zipfile.BadZipFile, EOFError, OSError, ValueError, KeyError) as exc:
        raise FileFormatError(f"{path}: cannot be read as an .npz file "
                              f"(truncated or corrupt?): {exc}") from exc
    kind = header.get("format")
    if kind != expected_format:
        raise FileFormatError(f"{path}: holds a {kind!r} file, expected {expected_format!r}")
    version = header.get("format_version")
    if not isinstance(version, int) or version < 1 or version > max_version:
        raise FileFormatError(f"{path}: format_version {version!r} is not supported "
                              f"(this multipred reads versions 1 to {max_version})")
    return header, arrays
