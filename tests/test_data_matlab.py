import numpy as np
import pytest
import scipy.io

from multipred._io import FileFormatError
from multipred.data import Dataset, load_suite, read_matlab, write_matlab
from multipred.data.matlab import tactile_from_matlab, tactile_to_matlab
from tests.test_data_dataset import make


def test_round_trip_exact(tmp_path):
    ds = make(7, base_poses=np.zeros((7, 3)))
    write_matlab(ds, tmp_path / "set")
    back = read_matlab(tmp_path / "set")
    assert back == ds
    for k, v in ds.arrays().items():
        assert getattr(back, k).tobytes() == v.tobytes(), k


def test_authors_layout_and_order(tmp_path):
    ds = make(4)
    write_matlab(ds, tmp_path)
    theta = scipy.io.loadmat(tmp_path / "theta.mat")["theta"]
    xy = scipy.io.loadmat(tmp_path / "xy.mat")["xy"]
    images = scipy.io.loadmat(tmp_path / "images.mat")["images"]
    poses = scipy.io.loadmat(tmp_path / "poses.mat")["poses"]
    assert theta.shape == (4, 6, 4) and xy.shape == (2, 4, 6, 4) and poses.shape == (4, 3)
    assert images.shape == (1, 4) and images[0, 2].shape == (45, 80, 3)
    assert images[0, 2].dtype == np.uint8
    # whisker w = column * 6 + row: angle at index w, x at 24 + w, y at 48 + w
    col, row, i = 2, 5, 3
    assert theta[col, row, i] == np.float64(ds.tactile[i, col * 6 + row])
    assert xy[1, col, row, i] == np.float64(ds.tactile[i, 48 + col * 6 + row])
    np.testing.assert_array_equal(tactile_from_matlab(*tactile_to_matlab(ds.tactile)), ds.tactile)


def test_reads_bare_authors_files(tmp_path):
    """Only the four files the authors' scripts write, float images in [0, 1], one sample."""
    rng = np.random.default_rng(1)
    img = rng.integers(0, 256, (45, 80, 3)).astype(np.float64) / 255.0
    cell = np.empty((1, 1), dtype=object)
    cell[0, 0] = img
    scipy.io.savemat(tmp_path / "images.mat", {"images": cell})
    scipy.io.savemat(tmp_path / "theta.mat", {"theta": rng.normal(size=(4, 6, 1))})
    scipy.io.savemat(tmp_path / "xy.mat", {"xy": rng.normal(size=(2, 4, 6, 1))})
    scipy.io.savemat(tmp_path / "poses.mat", {"poses": [[0.1, 0.2, 0.3]]})
    ds = read_matlab(tmp_path)
    assert len(ds) == 1 and ds.visual.dtype == np.uint8
    np.testing.assert_array_equal(ds.visual[0], np.round(img * 255).astype(np.uint8))
    assert load_suite(tmp_path)[tmp_path.name] == ds


def test_refusals(tmp_path):
    with pytest.raises(FileNotFoundError, match="missing images.mat"):
        read_matlab(tmp_path)
    write_matlab(make(3), tmp_path)
    scipy.io.savemat(tmp_path / "xy.mat", {"xy": np.zeros((2, 4, 6, 5))})
    with pytest.raises(FileFormatError, match="xy must have shape"):
        read_matlab(tmp_path)
    scipy.io.savemat(tmp_path / "xy.mat", {"other": np.zeros(3)})
    with pytest.raises(FileFormatError, match="no variable 'xy'"):
        read_matlab(tmp_path)
    (tmp_path / "xy.mat").write_bytes(b"not a mat file")
    with pytest.raises(FileFormatError, match="cannot be read"):
        read_matlab(tmp_path)
    with pytest.raises(ValueError, match="must be a Dataset"):
        write_matlab({"visual": 1}, tmp_path / "x")
    assert isinstance(make(1), Dataset)


def test_range_written_as_its_own_file(tmp_path):
    ranges = np.random.default_rng(2).uniform(0.04, 0.30, (7, 9))
    ds = make(7, range=ranges)
    write_matlab(ds, tmp_path / "set")
    stored = scipy.io.loadmat(tmp_path / "set" / "range.mat")["range"]
    assert stored.shape == (7, 9) and stored.dtype == np.float32
    back = read_matlab(tmp_path / "set")
    assert back.range.tobytes() == ds.range.tobytes() and back == ds
    write_matlab(make(3), tmp_path / "plain")
    assert not (tmp_path / "plain" / "range.mat").exists()
    assert read_matlab(tmp_path / "plain").range is None
