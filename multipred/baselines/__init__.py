"""Baseline models the paper compares MultiPredNet with.

``JMVAE`` (JMVAE-zero and JMVAE-kl, torch) is loaded on first access, so importing this
package never imports torch.
"""

from __future__ import annotations

__all__ = ["JMVAE"]


def __getattr__(name):
    if name == "JMVAE":
        from multipred.baselines.jmvae import JMVAE

        return JMVAE
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
