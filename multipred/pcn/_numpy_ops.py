"""Plain-NumPy twins of the Numba kernels in :mod:`multipred.pcn._kernels`.

Each function here computes exactly what its kernel namesake computes, written the obvious way
with NumPy (and BLAS through ``@``). The tests compare every kernel against its twin, and the
``backend="numpy"`` model runs on these alone.

Conventions (row vectors): causes ``c`` are ``(batch, n_l)``, a layer's weights ``W`` are
``(n_l, n_below)`` and the layer predicts the layer below as ``f(c @ W)``.
"""

from __future__ import annotations

import numpy as np


def rowdot(A, M, out, accumulate=False):
    """``out[b, k] (+)= sum_j A[b, j] * M[k, j]``, i.e. ``A @ M.T``; returns ``out``."""
    if accumulate:
        out += A @ M.T
    else:
        out[...] = A @ M.T
    return out


def act_error(a, t, leak, e, dd, sse):
    """Fused activation, error and derivative pass.

    ``p = f(a)`` with ``f(v) = v`` for ``v > 0`` else ``leak * v``; ``e = t - p``;
    ``dd = e * f'(a)``; ``sse[b] = sum_j e[b, j]**2``. Writes ``e``, ``dd``, ``sse`` in place;
    ``e=None`` computes the error without keeping it (the kernels' ``act_delta``).
    """
    pos = a > 0
    p = np.where(pos, a, leak * a)
    err = t - p
    if e is not None:
        e[...] = err
    dd[...] = np.where(pos, err, leak * err)
    sse[...] = np.einsum("ij,ij->i", err, err, dtype=np.float64)


def update_causes(c, lr, back, e_above):
    """One gradient step on a layer's causes, in place.

    ``g = -2 back + 2 e_above`` where ``back = ((t - f(cW)) * f'(cW)) @ W.T`` and
    ``e_above = c - p_above`` (the error of the layer above, whose target is ``c``);
    ``c <- c - lr * g``.
    """
    c -= lr * (2 * e_above - 2 * back)


def update_latent(z, lr, back):
    """Latent step in place: ``g = -2 back`` (bottom-up terms only), ``z <- z - lr * g``."""
    z -= lr * (-2 * back)


def weight_step(W, lr, c, dd):
    """Weight step in place: ``G = -2 c.T @ dd`` (summed over the batch), ``W <- W - lr * G``."""
    W -= lr * (-2 * (c.T @ dd))


def layer_mse(sse, width):
    """Per-sample mean squared error of a layer from its per-sample sum of squared errors."""
    return sse / width


def rank_update(W, alpha, c, dd):
    """``W += alpha * c.T @ dd`` in place."""
    W += alpha * (c.T @ dd)


def cause_pass(W, dd, c, lr, e_above, back, a_next, parts=None):
    """Twin of the fused kernel: ``back = dd @ W.T``; ``c`` moves; ``a_next = c @ W``."""
    np.matmul(dd, W.T, out=back)
    update_causes(c, lr, back, e_above)
    np.matmul(c, W, out=a_next)


def rank_forward(W, alpha, c, dd, c_next, a_next, parts=None):
    """Twin of the fused kernel: ``W += alpha c.T @ dd``, then ``a_next = c_next @ W``."""
    rank_update(W, alpha, c, dd)
    np.matmul(c_next, W, out=a_next)


def forward_rows(c, W, a, parts=None):
    """Twin of the kernel: ``a = c @ W``."""
    np.matmul(c, W, out=a)
