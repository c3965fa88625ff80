"""MultiPredNet: multimodal predictive coding in NumPy, with Numba kernels underneath."""

from multipred.pcn.model import MultiPredNet, TrainingDivergedError

__all__ = ["MultiPredNet", "TrainingDivergedError"]
