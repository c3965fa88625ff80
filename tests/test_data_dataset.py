import numpy as np
import pytest

from multipred._io import FileFormatError, save_npz
from multipred.data import Dataset, concatenate, load_suite, wrap_angle


def make(n=6, seed=0, **extra):
    rng = np.random.default_rng(seed)
    return Dataset(rng.integers(0, 256, (n, 45, 80, 3), dtype=np.uint8), rng.normal(size=(n, 72)),
                   rng.uniform(-9, 9, (n, 3)), visual_right=rng.integers(0, 256, (n, 45, 80, 3),
                                                                         dtype=np.uint8),
                   odometry=rng.normal(size=(n, 3)), contacts=rng.random((n, 24)) > 0.5,
                   times=np.arange(n) + 0.5, meta={"set": "s", "seed": seed}, **extra)


def test_fields_and_dtypes():
    ds = make()
    assert len(ds) == 6 and ds.image_shape == (45, 80, 3)
    assert ds.tactile.dtype == np.float32 and ds.poses.dtype == np.float64
    assert np.all(ds.poses[:, 2] >= -np.pi) and np.all(ds.poses[:, 2] < np.pi)
    assert ds.base_poses is None


def test_wrap_angle():
    a = np.array([np.pi, -np.pi, 3 * np.pi, 0.1, -7.0])
    w = wrap_angle(a)
    assert np.all(w >= -np.pi) and np.all(w < np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)
    assert w[0] == -np.pi


def test_subset_and_concatenate():
    ds = make(8)
    part = ds[2:5]
    assert len(part) == 3
    np.testing.assert_array_equal(part.visual, ds.visual[2:5])
    np.testing.assert_array_equal(ds.subset(ds.tactile[:, 0] > 0).tactile,
                                  ds.tactile[ds.tactile[:, 0] > 0])
    assert len(ds[-1]) == 1 and len(ds[[0, 7]]) == 2
    both = concatenate([ds[:3], ds[3:]], meta=ds.meta)
    assert both == ds
    no_right = Dataset(ds.visual[:2], ds.tactile[:2], ds.poses[:2])
    joined = concatenate([no_right, ds[:2]])
    assert joined.visual_right is None and len(joined) == 4
    with pytest.raises(ValueError, match="empty"):
        ds[5:2]


def test_refuses_bad_input():
    ds = make(3)
    with pytest.raises(ValueError, match="uint8"):
        Dataset(ds.visual.astype(float), ds.tactile, ds.poses)
    with pytest.raises(ValueError, match=r"tactile must have shape \(n, 72\)"):
        Dataset(ds.visual, ds.tactile[:, :70], ds.poses)
    with pytest.raises(ValueError, match="poses has 2 samples"):
        Dataset(ds.visual, ds.tactile, ds.poses[:2])
    bad = ds.tactile.copy()
    bad[0, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        Dataset(ds.visual, bad, ds.poses)
    with pytest.raises(ValueError, match="JSON"):
        Dataset(ds.visual, ds.tactile, ds.poses, meta={"x": object()})
    with pytest.raises(ValueError, match="shape of visual"):
        Dataset(ds.visual, ds.tactile, ds.poses, visual_right=ds.visual[:, :10])


def test_npz_round_trip_exact(tmp_path):
    ds = make(5, base_poses=np.ones((5, 3)))
    path = ds.save(tmp_path / "a.npz")
    back = Dataset.load(path)
    assert back == ds
    for k, v in ds.arrays().items():
        assert getattr(back, k).tobytes() == v.tobytes()
    assert [p.name for p in tmp_path.iterdir()] == ["a.npz"]


def test_bad_files_refused(tmp_path):
    with pytest.raises(FileNotFoundError):
        Dataset.load(tmp_path / "none.npz")
    path = make(3).save(tmp_path / "a.npz")
    raw = path.read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 3])
    with pytest.raises(FileFormatError, match="truncated or corrupt"):
        Dataset.load(tmp_path / "cut.npz")
    save_npz(tmp_path / "other.npz", {"a": np.ones(3)}, {"format": "x", "format_version": 1})
    with pytest.raises(FileFormatError, match="expected 'multipred.Dataset'"):
        Dataset.load(tmp_path / "other.npz")
    save_npz(tmp_path / "shape.npz", {"visual": np.zeros((2, 4, 4, 3), np.uint8),
                                      "tactile": np.zeros((2, 5)), "poses": np.zeros((2, 3))},
             {"format": "multipred.Dataset", "format_version": 1})
    with pytest.raises(FileFormatError, match="tactile must have shape"):
        Dataset.load(tmp_path / "shape.npz")


def test_load_suite_orders_sets(tmp_path):
    for name in ("test10", "test2", "train", "test1"):
        make(2).save(tmp_path / f"{name}.npz")
    suite = load_suite(tmp_path)
    assert list(suite) == ["train", "test1", "test2", "test10"]
    with pytest.raises(FileNotFoundError, match="no such suite folder"):
        load_suite(tmp_path / "train.npz")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="holds no dataset"):
        load_suite(tmp_path / "empty")


def test_range_round_trips_and_older_files_load(tmp_path):
    rng = np.random.default_rng(3)
    ranges = rng.uniform(0.04, 0.30, (5, 9))
    with_range = make(5, range=ranges)
    assert with_range.range.dtype == np.float32 and with_range.range.shape == (5, 9)
    back = Dataset.load(with_range.save(tmp_path / "r.npz"))
    assert back == with_range and back.range.tobytes() == with_range.range.tobytes()
    without = Dataset.load(make(5).save(tmp_path / "n.npz"))
    assert without.range is None and "range" not in without.arrays()
    # a file of format version 1 (written before the range sense existed) loads unchanged
    old = make(4)
    save_npz(tmp_path / "v1.npz", old.arrays(),
             {"format": "multipred.Dataset", "format_version": 1, "meta": old.meta,
              "n_samples": 4})
    assert Dataset.load(tmp_path / "v1.npz") == old
    # fields missing anywhere are dropped on concatenation; kept where all sets have them
    assert concatenate([with_range, make(2)]).range is None
    assert concatenate([with_range, with_range]).range.shape == (10, 9)
    assert "range" in repr(with_range)


def test_bad_range_refused():
    with pytest.raises(ValueError, match=r"range must have shape \(n, 9\), got \(6, 8\)"):
        make(range=np.ones((6, 8)))
    with pytest.raises(ValueError, match="range must hold distances >= 0 m"):
        make(range=np.full((6, 9), -0.1))
    with pytest.raises(ValueError, match="range contains NaN"):
        make(range=np.full((6, 9), np.nan))
    with pytest.raises(ValueError, match="range has 5 samples but visual has 6"):
        make(range=np.ones((5, 9)))
