"""Pose cells: RatSLAM's 3-D continuous attractor over (x, y, theta), wrapping on every axis."""

from __future__ import annotations

import numpy as np

from multipred._validation import check_positive_float, check_positive_int
from multipred.slam import _numpy_ops

BACKENDS = ("auto", "numpy", "numba")


def _odd(value, name):
    v = check_positive_int(value, name)
    if v % 2 == 0:
        raise ValueError(f"{name} must be an odd number of cells, got {v}")
    return v


def numba_usable() -> bool:
    """True when Numba imports and its JIT is not disabled."""
    import importlib.util
    import os

    if os.environ.get("NUMBA_DISABLE_JIT", "0") not in ("", "0"):
        return False
    try:
        return importlib.util.find_spec("numba") is not None
    except (ImportError, ValueError):
        return False


class PoseCells:
    """The pose-cell network: activity, attractor dynamics, path integration, injection.

    Parameters
    ----------
    shape : (int, int, int)
        Cells in x, y and theta (OpenRatSLAM: 21, 21, 36).
    cell_size : float
        Metres per cell in x and y.
    excitation_width, inhibition_width : int
        Kernel widths in cells (odd; 7 and 5).
    excitation_variance, inhibition_variance : float
        Kernel variances in cells squared (1 and 2).
    global_inhibition : float
        Subtracted from every cell after local inhibition, clamped at 0 (0.00002).
    decode_radius : int
        Half-width in cells of the window around the peak that the population vector reads (3).
    backend : {"auto", "numpy", "numba"}
        ``"auto"`` uses the Numba kernels when Numba is installed and its JIT enabled, else
        the NumPy twin (which needs nothing but NumPy).
    """

    def __init__(self, shape=(21, 21, 36), cell_size=0.25, *, excitation_width=7,
                 excitation_variance=1.0, inhibition_width=5, inhibition_variance=2.0,
                 global_inhibition=0.00002, decode_radius=3, backend="auto"):
        try:
            shape = tuple(int(s) for s in shape)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"shape must be three cell counts (nx, ny, nth), got {shape!r}") \
                from exc
        if len(shape) != 3 or min(shape) < 3:
            raise ValueError(f"shape must be three cell counts >= 3 (nx, ny, nth), got {shape}")
        self.shape = shape
        self.cell_size = check_positive_float(cell_size, "cell_size")
        self.excitation_width = _odd(excitation_width, "excitation_width")
        self.inhibition_width = _odd(inhibition_width, "inhibition_width")
        self.excitation_variance = check_positive_float(excitation_variance,
                                                        "excitation_variance")
        self.inhibition_variance = check_positive_float(inhibition_variance,
                                                        "inhibition_variance")
        self.global_inhibition = check_positive_float(global_inhibition, "global_inhibition",
                                                      allow_zero=True)
        self.decode_radius = check_positive_int(decode_radius, "decode_radius", minimum=0)
        if 2 * self.decode_radius + 1 > min(shape):
            raise ValueError(f"decode_radius must leave the window (2 r + 1 cells) no wider "
                             f"than the smallest axis {min(shape)}, got {self.decode_radius}")
        self.set_backend(backend)
        self.k_exc = _numpy_ops.gaussian_kernel(self.excitation_width, self.excitation_variance)
        self.k_inh = _numpy_ops.gaussian_kernel(self.inhibition_width, self.inhibition_variance)
        self.reset()

    def set_backend(self, backend):
        """Switch the update between the Numba kernels and the NumPy twin (state is kept)."""
        if backend not in BACKENDS:
            raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
        if backend == "numba" and not numba_usable():
            raise ValueError("backend='numba' needs Numba installed with its JIT enabled; "
                             "use backend='numpy'")
        self.backend = "numba" if backend == "numba" or (backend == "auto" and
                                                         numba_usable()) else "numpy"
        self._ops = _numpy_ops
        if self.backend == "numba":
            from multipred.slam import _kernels

            self._ops = _kernels
        return self

    def reset(self, position=None):
        """All activity in one cell: the centre, or ``position`` (cells, rounded)."""
        self.activity = np.zeros(self.shape)
        c = tuple(s // 2 for s in self.shape) if position is None else self._cell(position)
        self.activity[c] = 1.0
        self.peak = np.array(c, dtype=np.float64)
        return self

    def _cell(self, position):
        return tuple(round(float(p)) % s for p, s in zip(position, self.shape))

    @property
    def layer_size(self) -> float:
        """Radians per theta layer."""
        return 2.0 * np.pi / self.shape[2]

    def step(self, forward, left, rotation):
        """Attractor dynamics then path integration by a robot-frame move; returns the peak.

        Parameters
        ----------
        forward, left : float
            Displacement since the last step in the robot's frame at the last step (m).
        rotation : float
            Change of heading (rad, counter-clockwise).

        Returns
        -------
        ndarray, shape (3,)
            The decoded position (cells, floats), also kept in :attr:`peak`.
        """
        cs = self.cell_size
        self.activity = self._ops.update(self.activity, self.k_exc, self.k_inh,
                                         self.global_inhibition, float(forward) / cs,
                                         float(left) / cs, float(rotation) / self.layer_size)
        self.peak = _numpy_ops.decode(self.activity, self.decode_radius)
        return self.peak

    def inject(self, position, energy):
        """Add ``energy`` to the cell nearest ``position`` (cells); ignored unless > 0."""
        if energy > 0:
            self.activity[self._cell(position)] += float(energy)

    def distance(self, a, b) -> np.ndarray:
        """Wrapped Euclidean distance in cells between positions ``a`` and ``b`` (broadcast)."""
        n = np.asarray(self.shape, dtype=np.float64)
        d = np.abs(np.asarray(a, np.float64) - np.asarray(b, np.float64)) % n
        d = np.minimum(d, n - d)
        return np.sqrt(np.sum(d * d, axis=-1))
