"""multipred: multimodal predictive-coding place recognition.

The package imports with only NumPy, Numba and SciPy installed. Optional parts name the pip
extra that brings what they need: ``multipred[sim]`` (pybullet, OpenCV) for the simulator,
``multipred[jmvae]`` (torch) for the JMVAE baselines, ``multipred[plots]`` (matplotlib).

``MultiPredNet`` is imported on first use, so that :mod:`multipred.runtime` (NumPy alone) can
be imported where Numba and SciPy are not installed.
"""

__version__ = "0.1.0"

__all__ = ["MultiPredNet", "__version__"]


def __getattr__(name):
    if name == "MultiPredNet":
        from multipred.pcn import MultiPredNet

        return MultiPredNet
    raise AttributeError(f"module 'multipred' has no attribute {name!r}")
