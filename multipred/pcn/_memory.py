"""Arrays aligned to cache lines, for the buffers the Numba kernels stream through.

NumPy's allocator gives large arrays the alignment of ``malloc``, which on glibc is 16 bytes
past a page boundary for anything ``mmap`` serves (a few hundred kB and up). A row-major float32
array whose start sits 16 bytes into a 64-byte cache line makes every other 32-byte vector load
or store of a row cross two cache lines, and such split accesses cost the load/store units
about twice as much. The fused kernels' inner loops are made of exactly such accesses (8 loads of
``W`` and 5 loads and stores of the partial sums per 40 multiply-adds), so the model allocates
its weights, workspaces and cached predictions here, starting on a 64-byte boundary. Rows of a
matrix stay aligned when the row length in bytes is a multiple of 64 (the paper's 10800 floats
are 675 cache lines).

Alignment never changes a result: the kernels compute the same sums in the same order whatever
the address (tested); it only changes their speed. Arrays a user passes in (weights assigned
to ``net.weights``, data) are used where they are, and cost the split accesses when unaligned.
Measured in docs/pcn.md ("Fourth idle run: cache-line alignment and the multiply-add ceiling").
"""

from __future__ import annotations

import numpy as np

#: bytes; a cache line of x86-64 and of most ARM cores
ALIGN = 64


def empty(shape, dtype) -> np.ndarray:
    """Like ``np.empty(shape, dtype)`` (C order), starting on an ``ALIGN``-byte boundary."""
    shape = (int(shape),) if np.ndim(shape) == 0 else tuple(int(s) for s in shape)
    dtype = np.dtype(dtype)
    nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    buf = np.empty(nbytes + ALIGN, np.uint8)
    start = (-buf.ctypes.data) % ALIGN
    return buf[start:start + nbytes].view(dtype).reshape(shape)


def full(shape, value, dtype) -> np.ndarray:
    """Like ``np.full(shape, value, dtype)``, aligned as :func:`empty`."""
    out = empty(shape, dtype)
    out[...] = value
    return out


def copy(a, dtype=None) -> np.ndarray:
    """An aligned C-ordered copy of ``a`` (converted to ``dtype`` if given)."""
    a = np.asarray(a)
    out = empty(a.shape, a.dtype if dtype is None else dtype)
    out[...] = a
    return out


def take_rows(a: np.ndarray, rows) -> np.ndarray:
    """``a[rows]`` (indices or a boolean mask along the first axis), aligned as :func:`empty`."""
    rows = np.asarray(rows)
    if rows.dtype == bool:
        if rows.shape != a.shape[:1]:
            raise IndexError(f"boolean mask of shape {rows.shape} does not match the "
                             f"{a.shape[0]} rows")
        rows = np.flatnonzero(rows)
    out = empty((rows.shape[0],) + a.shape[1:], a.dtype)
    np.take(a, rows, axis=0, out=out)
    return out


def is_aligned(a: np.ndarray) -> bool:
    """Whether ``a``'s first element starts on an ``ALIGN``-byte boundary (an empty array, which
    has no element to access, counts as aligned)."""
    return a.size == 0 or a.ctypes.data % ALIGN == 0
