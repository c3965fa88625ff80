import numpy as np
import pytest

from multipred.analysis import (
    dropout_conditions,
    mean_mse,
    per_sample_mse,
    pose_rdm,
    reconstruction_mse,
    representation_rdm,
    rsa,
    score_dropout,
)
from multipred.data.synthetic import make_synthetic


def test_per_sample_mse_hand_case():
    x = np.array([[0.0, 0.0], [1.0, 3.0]])
    y = np.array([[1.0, 1.0], [1.0, 1.0]])
    np.testing.assert_allclose(per_sample_mse(x, y), [1.0, 2.0])
    imgs = np.zeros((2, 3, 4, 3))
    np.testing.assert_allclose(per_sample_mse(imgs, imgs.reshape(2, -1) + 0.5), [0.25, 0.25])
    with pytest.raises(ValueError, match="same"):
        per_sample_mse(x, y[:1])
    with pytest.raises(ValueError, match="NaN"):
        per_sample_mse(x, np.full((2, 2), np.nan))


def test_reconstruction_mse_dict():
    data = {"a": np.zeros((3, 2)), "b": np.ones((3, 4))}
    rec = {"a": np.full((3, 2), 2.0), "b": np.ones((3, 4)), "c": np.zeros((3, 1))}
    mse = reconstruction_mse(data, rec)
    assert list(mse) == ["a", "b"]
    np.testing.assert_allclose(mse["a"], 4.0)
    assert mean_mse(mse) == {"a": 4.0, "b": 0.0}
    with pytest.raises(ValueError, match="no modality of data"):
        reconstruction_mse(data, {"c": np.zeros((3, 1))})


def test_dropout_conditions():
    assert dropout_conditions(["visual", "tactile"]) == {
        "both": ("visual", "tactile"), "visual": ("visual",), "tactile": ("tactile",)}
    assert next(iter(dropout_conditions(["a", "b", "c"]))) == "all"
    assert dropout_conditions(["a"]) == {"all": ("a",)}


class FakeModel:
    """Concatenates the given modalities, zero-filling missing ones (like JMVAE-zero)."""

    def __init__(self):
        self.dims = {"visual": 120, "tactile": 24}
        self.calls = []

    def transform(self, data):
        self.calls.append(tuple(data))
        n = next(iter(data.values())).shape[0]
        return np.hstack([data.get(k, np.zeros((n, d))) for k, d in self.dims.items()])

    def reconstruct(self, data):
        n = next(iter(data.values())).shape[0]
        return {k: data.get(k, np.full((n, d), 0.5)) for k, d in self.dims.items()}


def test_score_dropout_against_direct_computation():
    data, poses = make_synthetic(50, seed=1)
    model = FakeModel()
    scores = score_dropout(model.transform, data, poses, reconstruct=model.reconstruct,
                           n_boot=0)
    assert model.calls == [("visual", "tactile"), ("visual",), ("tactile",)]
    P = pose_rdm(poses)
    for key in ("both", "visual", "tactile"):
        Z = model.transform({m: data[m] for m in scores[key].given})
        ref = rsa(representation_rdm(Z), P, n_boot=0)
        np.testing.assert_array_equal(scores[key].rsa.rho, ref.rho)
    np.testing.assert_array_equal(scores["both"].mse["visual"], 0.0)
    np.testing.assert_allclose(scores["visual"].mse["tactile"],
                               np.mean((data["tactile"] - 0.5) ** 2, axis=1))
    np.testing.assert_array_equal(scores["visual"].mse["visual"], 0.0)
    summ = scores.summary()
    assert summ["tactile"]["mse_visual"] == pytest.approx(np.mean((data["visual"] - 0.5) ** 2))
    assert set(summ["both"]) >= {"mean_rho", "fraction_significant", "mse_visual", "mse_tactile"}
    only = score_dropout(model.transform, data, poses, conditions={"v": ("visual",)}, n_boot=0)
    assert list(only.conditions) == ["v"] and only["v"].mse == {}


def test_score_dropout_refusals():
    data, poses = make_synthetic(20, seed=1)
    model = FakeModel()
    with pytest.raises(TypeError, match="transform must be callable"):
        score_dropout(None, data, poses)
    with pytest.raises(ValueError, match="same number of samples"):
        score_dropout(model.transform, data, poses[:10])
    with pytest.raises(ValueError, match="condition 'x' must name modalities"):
        score_dropout(model.transform, data, poses, conditions={"x": ("audio",)})
    with pytest.raises(ValueError, match="must return a dict"):
        score_dropout(model.transform, data, poses, reconstruct=lambda d: np.zeros((20, 3)))
    with pytest.raises(ValueError, match="transform output"):
        score_dropout(lambda d: np.zeros((5, 3)), data, poses)
