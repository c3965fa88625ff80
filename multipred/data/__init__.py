"""Datasets, file formats and preprocessing; no pybullet needed to read anything here."""

from multipred.data.dataset import Dataset, concatenate, load_suite, read_sets, wrap_angle
from multipred.data.matlab import read_matlab, write_matlab
from multipred.data.preprocess import Preprocessor
from multipred.data.synthetic import make_synthetic

__all__ = ["Dataset", "Preprocessor", "concatenate", "load_suite", "make_synthetic",
           "read_matlab", "read_sets", "wrap_angle", "write_matlab"]
