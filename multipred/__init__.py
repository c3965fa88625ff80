"""multipred: multimodal predictive-coding place recognition.

The package imports with only NumPy, Numba and SciPy installed. Optional parts name the pip
extra that brings what they need: ``multipred[sim]`` (pybullet, OpenCV) for the simulator,
``multipred[jmvae]`` (torch) for the JMVAE baselines, ``multipred[plots]`` (matplotlib).
"""

__version__ = "0.1.0"

from multipred.pcn import MultiPredNet

__all__ = ["MultiPredNet", "__version__"]
