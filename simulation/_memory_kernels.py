"""Numba kernel of the attention memories' deposit (twin: ``WorldMemory.deposit_numpy``).

Each point lays ``weight * kernel`` on the grid around its nearest node, in order: taken as
the maximum with what is there (``mode_max``), or added and capped. The same operations on the
same values as the NumPy loop, so the same bits; it saves NumPy's overhead on small slices.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def deposit(grid, kernel, x0, y0, res, r, px, py, weights, mode_max, cap):
    """Deposit ``weights[q] * kernel`` centred at the node nearest ``(px[q], py[q])``.

    Parameters
    ----------
    grid : array (nx, ny)
        Updated in place.
    kernel : array (2 r + 1, 2 r + 1)
    x0, y0, res : float
        World position of node (0, 0) and the node spacing.
    r : int
        Kernel radius in nodes.
    px, py, weights : arrays (m,)
    mode_max : bool
        Keep the larger value; else add, then cap at ``cap`` (``inf``: no cap).
    """
    nx, ny = grid.shape
    for q in range(px.shape[0]):
        i = int(np.rint((px[q] - x0) / res))
        j = int(np.rint((py[q] - y0) / res))
        i0, i1, j0, j1 = i - r, i + r + 1, j - r, j + r + 1
        if i1 <= 0 or j1 <= 0 or i0 >= nx or j0 >= ny:
            continue
        w = weights[q]
        for a in range(max(i0, 0), min(i1, nx)):
            for b in range(max(j0, 0), min(j1, ny)):
                blob = w * kernel[a - i0, b - j0]
                if mode_max:
                    grid[a, b] = max(grid[a, b], blob)
                else:
                    v = grid[a, b] + blob
                    grid[a, b] = min(v, cap)
