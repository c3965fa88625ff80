"""Datasets, file formats and preprocessing; no pybullet needed to read anything here."""

from multipred.data.synthetic import make_synthetic

__all__ = ["make_synthetic"]
