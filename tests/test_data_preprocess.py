import json

import numpy as np
import pytest

from multipred.data import Preprocessor
from tests.test_data_dataset import make


def test_transform_shapes_and_ranges():
    train, test = make(10, seed=1), make(6, seed=2)
    pre = Preprocessor().fit(train)
    out = pre.transform(train)
    assert out["visual"].shape == (10, 10800) and out["visual"].dtype == np.float32
    np.testing.assert_allclose(out["visual"][3, :5],
                               train.visual[3].reshape(-1)[:5] / np.float32(255))
    # flattened in (H, W, C) order
    assert out["visual"][0, (2 * 80 + 7) * 3 + 1] == np.float32(train.visual[0, 2, 7, 1]) / 255
    t = out["tactile"]
    assert t.shape == (10, 72) and t.dtype == np.float32
    np.testing.assert_allclose(t.min(0), 0, atol=1e-6)
    np.testing.assert_allclose(t.max(0), 1, atol=1e-6)
    # test sets use the TRAINING scaler unchanged
    lo, hi = train.tactile.min(0).astype(float), train.tactile.max(0).astype(float)
    expect = (test.tactile - lo) / (hi - lo)
    np.testing.assert_allclose(pre.transform(test)["tactile"], expect, rtol=1e-5, atol=1e-6)
    assert pre.transform(test)["tactile"].max() > 1 or pre.transform(test)["tactile"].min() < 0


def test_constant_feature_and_float64():
    ds = make(4)
    ds.tactile[:, 5] = 3.0
    out = Preprocessor(dtype="float64").fit_transform(ds)
    assert out["tactile"].dtype == np.float64 and np.all(out["tactile"][:, 5] == 0)


def test_storage_round_trip(tmp_path):
    train, test = make(8, seed=3), make(3, seed=4)
    pre = Preprocessor(eye="right").fit(train)
    d = json.loads(json.dumps(pre.to_dict()))
    again = Preprocessor.from_dict(d)
    for k in ("visual", "tactile"):
        np.testing.assert_array_equal(again.transform(test)[k], pre.transform(test)[k])
    path = pre.save(tmp_path / "pre.npz")
    loaded = Preprocessor.load(path)
    np.testing.assert_array_equal(loaded.transform(test)["tactile"], pre.transform(test)["tactile"])
    assert loaded.eye == "right"


def test_refusals():
    with pytest.raises(ValueError, match="not fitted"):
        Preprocessor().transform(make(2))
    with pytest.raises(ValueError, match="dtype"):
        Preprocessor(dtype="int8")
    with pytest.raises(ValueError, match="eye"):
        Preprocessor(eye="middle")
    with pytest.raises(ValueError, match="not a multipred.Preprocessor"):
        Preprocessor.from_dict({"format": "x"})
    pre = Preprocessor().fit(make(3))
    small = make(2)
    small = type(small)(small.visual[:, :20], small.tactile, small.poses)
    with pytest.raises(ValueError, match="fitted on"):
        pre.transform(small)
    with pytest.raises(ValueError, match="shape"):
        pre.scale_tactile(np.zeros((2, 5)))
