"""Private helpers shared by the analysis modules: matrix checks and row-block evaluation.

Everything that builds an ``(n, m)`` matrix does it in blocks of rows, so that the only
``O(n m)`` allocation is the float32 result itself; temporaries stay ``O(block x m)``.
"""

from __future__ import annotations

import numpy as np

from multipred._validation import check_array

#: number of float64 elements a block of temporaries may hold (about 16 MB)
BLOCK_ELEMENTS = 1 << 21


def row_blocks(n_rows: int, n_cols: int, *, elements: int | None = None):
    """Yield ``slice`` objects covering ``range(n_rows)`` in blocks of about ``elements``.

    ``elements`` defaults to the module's ``BLOCK_ELEMENTS`` (read at call time, so tests can
    shrink it to exercise the block boundaries).
    """
    elements = BLOCK_ELEMENTS if elements is None else elements
    step = max(1, elements // max(1, n_cols))
    for start in range(0, n_rows, step):
        yield slice(start, min(n_rows, start + step))


def check_dtype(dtype, name: str = "dtype") -> np.dtype:
    """Accept float32 or float64 (the project's two precisions) and return the numpy dtype."""
    dt = np.dtype(dtype)
    if dt not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise ValueError(f"{name} must be float32 or float64, got {dt}")
    return dt


def check_square(D, name: str, *, min_n: int = 3) -> np.ndarray:
    """Check that ``D`` is a finite square matrix with at least ``min_n`` rows."""
    D = check_array(D, name, ndim=2)
    if D.shape[0] != D.shape[1]:
        raise ValueError(f"{name} must be a square (n, n) dissimilarity matrix, got shape {D.shape}")
    if D.shape[0] < min_n:
        raise ValueError(f"{name} must have at least {min_n} samples (rows), got {D.shape[0]}")
    if not np.issubdtype(D.dtype, np.floating):
        D = D.astype(np.float64)
    return D


def check_matrix(D, name: str, *, shape: tuple[int, int] | None = None) -> np.ndarray:
    """Check that ``D`` is a finite 2-D matrix (of the given shape, if any)."""
    D = check_array(D, name, ndim=2)
    if shape is not None and D.shape != tuple(shape):
        raise ValueError(f"{name} must have shape {tuple(shape)}, got {D.shape}")
    if not np.issubdtype(D.dtype, np.floating):
        D = D.astype(np.float64)
    return D


def check_poses(poses, name: str = "poses", *, min_rows: int = 1) -> np.ndarray:
    """Check an ``(n, 3)`` array of poses ``(x, y, theta)`` and return it as float64."""
    return check_array(poses, name, ndim=2, n_features=3, dtype=np.float64, min_rows=min_rows)


def check_same_length(a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> None:
    """Refuse two arrays whose first axes differ."""
    if a.shape[0] != b.shape[0]:
        raise ValueError(f"{name_a} and {name_b} must have the same number of samples, "
                         f"got {a.shape[0]} and {b.shape[0]}")


def check_symmetric(D: np.ndarray, name: str, *, rtol: float = 1e-5) -> None:
    """Refuse a square matrix that is not symmetric (checked block by block)."""
    scale = max(1.0, float(np.abs(D).max()))
    for rows in row_blocks(D.shape[0], D.shape[0]):
        diff = np.abs(D[rows].astype(np.float64) - D[:, rows].T)
        if diff.max() > rtol * scale:
            i, j = np.unravel_index(int(diff.argmax()), diff.shape)
            raise ValueError(f"{name} must be symmetric for this method; "
                             f"{name}[{rows.start + i}, {j}] != {name}[{j}, {rows.start + i}]")
