"""The pose-cell update in plain NumPy: the reference twin of ``_kernels`` and the runtime's copy.

Activity ``P`` has shape ``(nx, ny, nth)`` and wraps on every axis. Kernels are 1-D, odd
length, normalised to sum 1; the 3-D Gaussians of RatSLAM are their products (a 3-D Gaussian
with one variance on every axis is separable), so each 3-D convolution is three 1-D passes.
"""

from __future__ import annotations

import numpy as np


def gaussian_kernel(width: int, variance: float) -> np.ndarray:
    """1-D Gaussian over ``width`` cells (odd) centred on the middle one, summing to 1."""
    o = np.arange(width, dtype=np.float64) - width // 2
    w = np.exp(-o * o / (2.0 * variance))
    return w / w.sum()


def wrap_convolve(P: np.ndarray, k: np.ndarray, wrap=(True, True, True)) -> np.ndarray:
    """Convolve ``P`` with the separable kernel ``k x k x k``, wrapping on every axis
    (``wrap[axis]`` False: zeros beyond the ends of that axis instead)."""
    h = k.shape[0] // 2
    out = P
    for axis in range(3):
        n = out.shape[axis]
        pad = [(0, 0)] * 3
        pad[axis] = (h, h)
        # W[i + h] = out[i mod n] along the axis (or 0 beyond the ends)
        W = np.pad(out, pad, mode="wrap" if wrap[axis] else "constant")
        acc = np.zeros_like(out)
        for j in range(k.shape[0]):              # tap j reads out[i + j - h]
            idx = [slice(None)] * 3
            idx[axis] = slice(j, j + n)
            acc += k[j] * W[tuple(idx)]
        out = acc
    return out


def _support(P, margin):
    """Per axis, the wrapped indices covering every active cell plus ``margin`` cells either
    side, or None where that covers the whole axis."""
    out = []
    for axis in range(3):
        n = P.shape[axis]
        occ = np.flatnonzero(P.any(axis=tuple(a for a in range(3) if a != axis)))
        if occ.size == 0 or occ.size == n:
            out.append(None)
            continue
        gaps = np.diff(np.concatenate([occ, occ[:1] + n]))   # circular gaps after each cell
        j = int(np.argmax(gaps))
        start = int(occ[(j + 1) % occ.size])
        length = n - int(gaps[j]) + 1                          # the arc from start to occ[j]
        if length + 2 * margin >= n:
            out.append(None)
        else:
            out.append((start - margin + np.arange(length + 2 * margin)) % n)
    return out


def attractor(P, k_exc, k_inh, global_inhibition):
    """Excite, inhibit, inhibit globally (subtract, clamp at 0), normalise to sum 1.

    Returns a new array; if nothing survives the inhibition the input is returned unchanged.
    Only the box around the active cells (plus both kernels' reach) is computed: outside it
    every term is zero, so the result is the full computation's to rounding (the convolutions
    are value for value the same; the normalising sum adds its terms in another grouping).
    """
    sup = _support(P, k_exc.shape[0] // 2 + k_inh.shape[0] // 2)
    idx = tuple(np.arange(n) if s is None else s for s, n in zip(sup, P.shape))
    wrap = tuple(s is None for s in sup)
    S = P[np.ix_(*idx)]
    E = wrap_convolve(S, k_exc, wrap)
    A = E - wrap_convolve(E, k_inh, wrap)
    A = np.where(A >= global_inhibition, A - global_inhibition, 0.0)
    total = A.sum()
    if not total > 0.0:
        return P.copy()
    out = np.zeros_like(P)
    out[np.ix_(*idx)] = A / total
    return out


def _split(shift):
    """Integer floor and fraction of a shift (cells)."""
    f = np.floor(shift)
    return f.astype(np.int64), shift - f


def path_integrate(P, forward, left, rotation):
    """Shift the activity by a planar displacement and a rotation (all in cells / layers).

    Each theta layer ``k`` (heading ``2 pi k / nth``) moves by the robot-frame displacement
    ``(forward, left)`` rotated to its heading, then the layers shift by ``rotation``; sub-cell
    parts are split linearly between neighbouring cells (bilinear in x, y).
    """
    nx, ny, nth = P.shape
    a = 2.0 * np.pi * np.arange(nth) / nth
    dx = np.cos(a) * forward - np.sin(a) * left
    dy = np.sin(a) * forward + np.cos(a) * left
    fx, rx = _split(dx)
    fy, ry = _split(dy)
    xs, ys = np.arange(nx)[:, None], np.arange(ny)[:, None]
    K = np.arange(nth)[None, None, :]
    out = np.zeros_like(P)
    for ax, wx in ((0, 1.0 - rx), (1, rx)):
        ix = ((xs - fx[None, :] - ax) % nx)[:, None, :]          # (nx, 1, nth)
        for ay, wy in ((0, 1.0 - ry), (1, ry)):
            iy = ((ys - fy[None, :] - ay) % ny)[None, :, :]      # (1, ny, nth)
            out += (wx * wy)[None, None, :] * P[ix, iy, K]
    fr, rr = _split(np.float64(rotation))
    return (1.0 - rr) * np.roll(out, int(fr), axis=2) + rr * np.roll(out, int(fr) + 1, axis=2)


def update(P, k_exc, k_inh, global_inhibition, forward, left, rotation):
    """One pose-cell step in OpenRatSLAM's order: attractor dynamics, then path integration."""
    return path_integrate(attractor(P, k_exc, k_inh, global_inhibition), forward, left, rotation)


def decode(P, radius: int):
    """Population vector around the peak: ``(x, y, th)`` in cells (floats, wrapped to [0, n)).

    The maximum cell, a window of ``+-radius`` cells (wrapped) around it, and on each axis the
    circular mean of the window's marginal activity.
    """
    shape = P.shape
    peak = np.unravel_index(int(np.argmax(P)), shape)
    o = np.arange(-radius, radius + 1)
    idx = [(peak[d] + o) % shape[d] for d in range(3)]
    W = P[np.ix_(*idx)]
    out = np.empty(3)
    for d in range(3):
        m = W.sum(axis=tuple(a for a in range(3) if a != d))
        ang = 2.0 * np.pi * idx[d] / shape[d]
        mean = np.arctan2(np.sum(m * np.sin(ang)), np.sum(m * np.cos(ang)))
        out[d] = (mean * shape[d] / (2.0 * np.pi)) % shape[d]
    return out
