"""Controls: the paper's random-representation baseline."""

from __future__ import annotations

import numpy as np

from multipred._validation import check_positive_int
from multipred.analysis._common import check_dtype


def random_control(n: int, dim: int = 100, seed=0, *, dtype=np.float32) -> np.ndarray:
    """Random representations, the paper's chance-level control.

    The authors drew ``rand(N, dim)``: independent uniform values in [0, 1). Put them through
    the same RDM and RSA code as a model's representations to get the chance level.

    Parameters
    ----------
    n : int
        Number of samples.
    dim : int
        Representation size (paper: 100, the latent size of every model).
    seed : int or None
        Seed; the same seed gives the same array.
    dtype : float32 or float64

    Returns
    -------
    ndarray, shape (n, dim)
    """
    n = check_positive_int(n, "n")
    dim = check_positive_int(dim, "dim", minimum=2)
    return np.random.default_rng(seed).random((n, dim)).astype(check_dtype(dtype))
