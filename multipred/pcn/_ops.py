"""Backends: the operations one inference step needs, on Numba kernels or on NumPy alone.

A backend object offers ``forward(c, W, WT, out)`` (``c @ W``), ``back(dd, W, out)``
(``dd @ W.T``), ``act_error``, ``update_causes``, ``update_latent`` and ``weight_step``. The
Numba backend sends small-batch products of large matrices to the ``rowdot`` kernel (which needs
the transposed weights ``WT`` for the forward product) and everything else to BLAS; the NumPy
backend is the plain twin used as the reference in tests and benchmarks.
"""

from __future__ import annotations

import numpy as np
from numba import config as numba_config

from multipred.pcn import _kernels, _numpy_ops

#: batches at most this large use the rowdot kernel for big products; larger ones use BLAS
SMALL_BATCH = 32
#: products with fewer multiply-adds per sample than this always use BLAS
SMALL_PRODUCT = 4096


class NumpyOps:
    """Plain NumPy / BLAS operations (the twin of :class:`NumbaOps`)."""

    name = "numpy"
    needs_transpose = False

    def use_kernel(self, batch, W):
        return False

    def forward(self, c, W, WT, out):
        np.matmul(c, W, out=out)
        return out

    def back(self, dd, W, out):
        np.matmul(dd, W.T, out=out)
        return out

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

    def use_kernel(self, batch, W):
        return batch <= SMALL_BATCH and W.size >= SMALL_PRODUCT

    def forward(self, c, W, WT, out):
        if WT is not None and self.use_kernel(c.shape[0], W):
            return _kernels.rowdot(c, WT, out, False)
        np.matmul(c, W, out=out)
        return out

    def back(self, dd, W, out):
        if self.use_kernel(dd.shape[0], W):
            return _kernels.rowdot(dd, W, out, False)
        np.matmul(dd, W.T, out=out)
        return out

    act_error = staticmethod(_kernels.act_error)
    update_causes = staticmethod(_kernels.update_causes)
    update_latent = staticmethod(_kernels.update_latent)

    @staticmethod
    def weight_step(W, lr, c, dd, WT=None):
        """``W <- W + 2 lr c.T @ dd`` (and the same on ``WT``) in place through BLAS gemm."""
        _gemm_update(W, 2.0 * lr, c, dd)
        if WT is not None:
            _gemm_update_t(WT, 2.0 * lr, c, dd)


def _gemm(dtype):
    from scipy.linalg import blas
    return blas.sgemm if dtype == np.float32 else blas.dgemm


def _gemm_update(W, alpha, c, dd):
    # W (C order, (n, d)) is W.T in Fortran order (d, n): W.T += alpha * dd.T @ c
    gemm = _gemm(W.dtype)
    res = gemm(alpha, dd, c, beta=1.0, c=W.T, trans_a=1, overwrite_c=1)
    if not np.shares_memory(res, W):  # pragma: no cover - scipy made a copy
        W[...] = res.T


def _gemm_update_t(WT, alpha, c, dd):
    # WT (C order, (d, n)) is WT.T in Fortran order (n, d): WT.T += alpha * c.T @ dd
    gemm = _gemm(WT.dtype)
    res = gemm(alpha, c, dd, beta=1.0, c=WT.T, trans_a=1, overwrite_c=1)
    if not np.shares_memory(res, WT):  # pragma: no cover
        WT[...] = res.T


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
