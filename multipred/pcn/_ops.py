"""Backends: the operations one inference step needs, on Numba kernels or on NumPy alone.

A backend object offers ``forward(c, W, WT, out)`` (``c @ W``), ``back(dd, W, out)``
(``dd @ W.T``), ``act_error``, ``update_causes``, ``update_latent`` and ``weight_step``. The
Numba backend sends small-batch products of large matrices to the ``rowdot`` kernel (which needs
the transposed weights ``WT`` for the forward product) and everything else to BLAS; the NumPy
backend is the plain twin used as the reference in tests and benchmarks.
"""

from __future__ import annotations

import contextlib

import numpy as np
from numba import config as numba_config

from multipred.pcn import _fused_kernels, _kernels, _memory, _numpy_ops

#: batches at most this large use the rowdot kernel for big products; larger ones use BLAS
SMALL_BATCH = 32
#: products with fewer multiply-adds per sample than this always use BLAS
SMALL_PRODUCT = 4096
#: module layers of batches at most this large run on the fused kernels (measured crossover
#: with BLAS, one thread: fused 33-38 GFLOP/s at any batch, OpenBLAS 20 / 28 / 43 / 58 at
#: 10 / 16 / 32 / 64 rows)
FUSED_BATCH = 16
#: products with at least this many multiply-adds are shared between the Numba threads
PARALLEL_MIN = 1 << 21
#: rows per call of :meth:`NumbaOps.product` (its scratch is CHUNKS x rows x width)
PRODUCT_ROWS = 64


class NumpyOps:
    """Plain NumPy / BLAS operations (the twin of :class:`NumbaOps`)."""

    name = "numpy"
    needs_transpose = False
    #: module layers of small batches run on the fused kernels of ``_fused_kernels``
    fused = False

    def use_kernel(self, batch, W):
        return False

    def forward(self, c, W, WT, out):
        np.matmul(c, W, out=out)
        return out

    def back(self, dd, W, out):
        np.matmul(dd, W.T, out=out)
        return out

    @staticmethod
    def product(h, W):
        """``h @ W`` (BLAS)."""
        return h @ W

    act_error = staticmethod(_numpy_ops.act_error)
    update_causes = staticmethod(_numpy_ops.update_causes)
    update_latent = staticmethod(_numpy_ops.update_latent)

    @staticmethod
    def weight_step(W, lr, c, dd, WT=None):
        """``W <- W - lr * (-2 c.T @ dd)`` in place (``WT`` is unused: no transposed copies)."""
        _numpy_ops.weight_step(W, lr, c, dd)


class NumbaOps(NumpyOps):
    """Numba kernels for the small-batch products and element-wise passes, BLAS elsewhere."""

    name = "numba"
    needs_transpose = True
    fused = True

    def use_kernel(self, batch, W):
        return batch <= SMALL_BATCH and W.size >= SMALL_PRODUCT

    def forward(self, c, W, WT, out):
        if WT is not None and self.use_kernel(c.shape[0], W):
            return _rowdot(c, WT, out)
        np.matmul(c, W, out=out)
        return out

    def back(self, dd, W, out):
        if self.use_kernel(dd.shape[0], W):
            return _rowdot(dd, W, out)
        np.matmul(dd, W.T, out=out)
        return out

    @staticmethod
    def act_error(a, t, leak, e, dd, sse):
        """The fused activation / error pass; ``e=None`` skips writing the error (the input
        layer's error is never read: 0.5 ms less per step at the sim evaluation's 249 x 10800).

        One thread: sharing the rows between the Numba threads was measured slower at that
        shape, in the middle of the BLAS products (their threads are still spinning)."""
        if e is None:
            _kernels.act_delta(a, t, leak, dd, sse)
        else:
            _kernels.act_error(a, t, leak, e, dd, sse)

    update_causes = staticmethod(_kernels.update_causes)
    update_latent = staticmethod(_kernels.update_latent)

    @staticmethod
    def product(h, W):
        """``h @ W`` with the same bits whatever the number of threads.

        OpenBLAS's float32 products are not thread-count invariant on every CPU (on an AMD Zen
        3, 1 and 2 threads gave different bits at most shapes tried; on the Intel AVX-512
        machine they agreed), so a Dask worker with one thread and a serial run with two would
        decode different reconstructions. This runs the rows of ``h`` through ``forward_rows``
        (fixed pieces, partial sums added in a fixed order), ``PRODUCT_ROWS`` at a time.
        """
        h = np.ascontiguousarray(h, dtype=W.dtype)
        W = np.ascontiguousarray(W)
        n, J = h.shape[0], W.shape[1]
        out = _memory.empty((n, J), W.dtype)
        scratch = {}
        for i in range(0, n, PRODUCT_ROWS):
            k = min(n, i + PRODUCT_ROWS) - i
            if k not in scratch:
                scratch[k] = _memory.empty((_fused_kernels.CHUNKS, k, J), W.dtype)
            _fused_kernels.forward_rows(h[i:i + k], W, out[i:i + k], scratch[k])
        return out

    def weight_step(self, W, lr, c, dd, WT=None):
        """``W <- W - lr * (-2 c.T @ dd)`` in place, and the same on the transposed copy.

        Small batches use the ``rank_update`` kernel: a multi-threaded BLAS call here would
        leave OpenBLAS threads spinning while the Numba threads run the next inference step
        (measured: 10x slower training on 2 cores).
        """
        alpha = W.dtype.type(2.0 * lr)
        if self.use_kernel(c.shape[0], W):
            _kernels.rank_update(W, alpha, c, dd)
            if WT is not None:
                _kernels.rank_update(WT, alpha, dd, c)
        else:
            W += alpha * (c.T @ dd)
            if WT is not None:
                WT += alpha * (dd.T @ c)


def _rowdot(A, M, out):
    if A.size * M.shape[0] >= PARALLEL_MIN:
        return _kernels.rowdot(A, M, out, False, _n_threads())
    return _kernels.rowdot_serial(A, M, out, False)


def _n_threads():
    if numba_config.DISABLE_JIT:
        return 1
    import numba
    return numba.get_num_threads()


@contextlib.contextmanager
def numba_threads(n):
    """Run the block with ``n`` Numba threads (None: leave the current setting)."""
    if n is None or numba_config.DISABLE_JIT:
        yield
        return
    import numba
    old = numba.get_num_threads()
    numba.set_num_threads(min(int(n), numba_config.NUMBA_NUM_THREADS))
    try:
        yield
    finally:
        numba.set_num_threads(old)


BACKENDS = ("auto", "numba", "numpy")


def get_ops(backend: str):
    """The operations object for ``backend`` ("auto" = Numba unless its JIT is disabled)."""
    if backend == "auto":
        backend = "numpy" if numba_config.DISABLE_JIT else "numba"
    if backend == "numba":
        return NumbaOps()
    if backend == "numpy":
        return NumpyOps()
    raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
