"""MultiPredNet: multimodal predictive coding in NumPy, with Numba kernels underneath.

The estimator is imported on first use (``from multipred.pcn import MultiPredNet``), so the
NumPy-only modules here (:mod:`~multipred.pcn.amortiser`, :mod:`~multipred.pcn._numpy_ops`)
import without Numba.
"""

__all__ = ["MultiPredNet", "TrainingDivergedError"]


def __getattr__(name):
    if name in __all__:
        from multipred.pcn import model

        return getattr(model, name)
    raise AttributeError(f"module 'multipred.pcn' has no attribute {name!r}")
