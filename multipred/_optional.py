"""Lazy imports of optional dependencies that name the pip extra to install."""

from __future__ import annotations

import importlib
from types import ModuleType

#: module name -> (pip distribution, multipred extra)
_EXTRAS = {
    "torch": ("torch", "jmvae"),
    "pybullet": ("pybullet", "sim"),
    "cv2": ("opencv-python-headless", "sim"),
    "rosbags": ("rosbags", "ros"),
    "tomli": ("tomli", "ros"),
    "matplotlib": ("matplotlib", "plots"),
    "matplotlib.pyplot": ("matplotlib", "plots"),
}


def require(module: str, feature: str | None = None) -> ModuleType:
    """Import ``module`` or raise an ImportError that names the extra bringing it.

    Parameters
    ----------
    module : str
        Importable module name, e.g. ``"torch"``.
    feature : str, optional
        What the caller wanted to use, for the message (e.g. ``"JMVAE"``).
    """
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        dist, extra = _EXTRAS.get(module, (module.split(".")[0], None))
        what = f"{feature} needs" if feature else "this feature needs"
        hint = (f"pip install 'multipred[{extra}]'" if extra else f"pip install {dist}")
        raise ImportError(f"{what} the optional dependency '{dist}', which is not installed; "
                          f"install it with: {hint}") from exc
