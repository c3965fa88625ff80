"""multipred: multimodal predictive-coding place recognition.

The package imports with only NumPy, Numba and SciPy installed. Optional parts name the pip
extra that brings what they need: ``multipred[sim]`` (pybullet, OpenCV) for the simulator,
``multipred[jmvae]`` (torch) for the JMVAE baselines, ``multipred[plots]`` (matplotlib).

``MultiPredNet`` is imported on first use, so that :mod:`multipred.runtime` (NumPy alone) can
be imported where Numba and SciPy are not installed.
"""

from multipred._version import __version__, code_commit

__all__ = ["MultiPredNet", "__version__", "code_commit"]


def __getattr__(name):
    if name == "MultiPredNet":
        from multipred.pcn import MultiPredNet

        return MultiPredNet
    raise AttributeError(f"module 'multipred' has no attribute {name!r}")
