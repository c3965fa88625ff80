"""Synthetic multimodal data with a known generating latent, for tests, demos and notebooks.

A 2-D agent pose ``(x, y, theta)`` follows a smooth random walk; each modality is a fixed random
non-linear function of the pose (random Fourier features passed through a sigmoid), so that
nearby poses give similar inputs in every modality and distances in input space carry the pose
structure that place recognition needs.
"""

from __future__ import annotations

import numpy as np

from multipred._validation import check_positive_float, check_positive_int


def make_synthetic(n_samples: int = 200, dims: dict[str, int] | None = None, *,
                   n_basis: int = 16, noise: float = 0.02, extent: float = 2.0,
                   seed: int = 0) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Draw ``n_samples`` multimodal samples generated from a known pose trajectory.

    Parameters
    ----------
    n_samples : int
        Number of samples.
    dims : dict, optional
        Modality name -> number of features. Default ``{"visual": 120, "tactile": 24}``.
    n_basis : int
        Number of random Fourier features behind each modality.
    noise : float
        Standard deviation of Gaussian noise added before the sigmoid (>= 0).
    extent : float
        Half-width in metres of the square the agent walks in.
    seed : int
        Seed of the generator; the same seed gives the same arrays.

    Returns
    -------
    data : dict
        Modality name -> ``(n_samples, d)`` float64 array with values in (0, 1).
    poses : ndarray
        ``(n_samples, 3)`` generating poses ``(x, y, theta)``, theta wrapped to [-pi, pi).
    """
    n_samples = check_positive_int(n_samples, "n_samples")
    n_basis = check_positive_int(n_basis, "n_basis")
    noise = check_positive_float(noise, "noise", allow_zero=True)
    extent = check_positive_float(extent, "extent")
    dims = {"visual": 120, "tactile": 24} if dims is None else dict(dims)
    if not dims:
        raise ValueError("dims must name at least one modality")
    for name, d in dims.items():
        check_positive_int(d, f"dims[{name!r}]")
    rng = np.random.default_rng(seed)

    # smooth walk that reflects off the square's walls
    pos = np.empty((n_samples, 2))
    heading = np.empty(n_samples)
    p, h = rng.uniform(-extent / 2, extent / 2, 2), rng.uniform(-np.pi, np.pi)
    step = 0.08 * extent
    for i in range(n_samples):
        h += rng.normal(0.0, 0.35)
        q = p + step * np.array([np.cos(h), np.sin(h)])
        if abs(q[0]) > extent:  # reflect off a vertical wall
            q[0] = np.sign(q[0]) * (2 * extent - abs(q[0]))
            h = np.pi - h
        if abs(q[1]) > extent:  # reflect off a horizontal wall
            q[1] = np.sign(q[1]) * (2 * extent - abs(q[1]))
            h = -h
        p = q
        pos[i], heading[i] = p, h
    theta = (heading + np.pi) % (2 * np.pi) - np.pi
    poses = np.column_stack([pos, theta])

    # pose features: position and heading on the unit circle (so that theta wraps smoothly)
    feats = np.column_stack([pos / extent, np.cos(theta), np.sin(theta)])
    data = {}
    for name, d in dims.items():
        freq = rng.normal(0.0, 0.8, (feats.shape[1], n_basis))
        phase = rng.uniform(0, 2 * np.pi, n_basis)
        basis = np.cos(feats @ freq + phase)
        mix = rng.normal(0.0, 1.0 / np.sqrt(n_basis), (n_basis, d)) * 3.0
        pre = basis @ mix + noise * rng.standard_normal((n_samples, d))
        data[name] = 1.0 / (1.0 + np.exp(-pre))
    return data, poses
