import numpy as np
import pytest
from scipy.spatial.distance import pdist
from scipy.stats import spearmanr

from multipred.data import make_synthetic


def test_shapes_ranges_and_repeatability():
    data, poses = make_synthetic(50, {"a": 7, "b": 3, "c": 5}, seed=3)
    assert list(data) == ["a", "b", "c"]
    assert data["a"].shape == (50, 7) and poses.shape == (50, 3)
    assert all(((v > 0) & (v < 1)).all() for v in data.values())
    assert (poses[:, 2] >= -np.pi).all() and (poses[:, 2] < np.pi).all()
    again, poses2 = make_synthetic(50, {"a": 7, "b": 3, "c": 5}, seed=3)
    np.testing.assert_array_equal(poses, poses2)
    np.testing.assert_array_equal(data["b"], again["b"])
    other, _ = make_synthetic(50, {"a": 7, "b": 3, "c": 5}, seed=4)
    assert not np.allclose(other["a"], data["a"])


def test_inputs_carry_pose_structure():
    data, poses = make_synthetic(200, seed=0)
    d_pose = pdist(poses[:, :2])
    for x in data.values():
        assert spearmanr(pdist(x, "correlation"), d_pose)[0] > 0.2


@pytest.mark.parametrize("kw", [{"n_samples": 0}, {"dims": {}}, {"dims": {"a": 0}},
                                {"noise": -1.0}])
def test_bad_arguments(kw):
    with pytest.raises(ValueError):
        make_synthetic(**kw)
