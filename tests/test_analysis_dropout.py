import numpy as np
import pytest
from scipy import stats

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


# ---- value-level checks of every setting and refusal (each one changes what a user reads) ----

def _oracle_rowwise(Z, poses, *, rot_scale, trans_scale):
    """Float64 oracle: cosine RDM and weighted pose distance by definition, scipy Spearman."""
    u = Z / np.linalg.norm(Z, axis=1, keepdims=True)
    D = 1.0 - u @ u.T
    dxy = np.hypot(poses[:, None, 0] - poses[None, :, 0], poses[:, None, 1] - poses[None, :, 1])
    dth = np.abs((poses[:, None, 2] - poses[None, :, 2] + np.pi) % (2 * np.pi) - np.pi)
    P = trans_scale * dxy + rot_scale * dth
    res = [stats.spearmanr(D[i], P[i]) for i in range(len(Z))]
    return np.array([r[0] for r in res]), np.array([r[1] for r in res])


def test_per_sample_mse_flattens_either_side_and_names_it():
    rng = np.random.default_rng(3)
    x3 = rng.random((2, 3, 4))
    flat = rng.random((2, 12))
    oracle = ((x3.reshape(2, 12) - flat) ** 2).mean(axis=1)
    np.testing.assert_allclose(per_sample_mse(x3, flat), oracle, rtol=1e-14)
    np.testing.assert_allclose(per_sample_mse(flat, x3), oracle, rtol=1e-14)
    np.testing.assert_allclose(per_sample_mse(flat, x3.reshape(2, 3, 2, 2)), oracle, rtol=1e-14)
    with pytest.raises(ValueError, match=r"^x and its reconstruction must have the same"):
        per_sample_mse(flat, flat[:1])
    bad = flat.copy()
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"^x contains 1 NaN"):
        per_sample_mse(bad, flat)
    with pytest.raises(ValueError, match=r"^reconstruction of x contains 1 NaN"):
        per_sample_mse(flat, bad)


def test_reconstruction_mse_names_the_modality_of_each_dict():
    data = {"a": np.zeros((3, 2))}
    with pytest.raises(ValueError, match=r"^data\['a'\] must be 2-D"):
        reconstruction_mse({"a": np.zeros(3)}, data)
    with pytest.raises(ValueError, match=r"^reconstruction\['a'\] must be 2-D"):
        reconstruction_mse(data, {"a": np.zeros(3)})
    with pytest.raises(ValueError, match=r"^data\['a'\] and its reconstruction must have the same"):
        reconstruction_mse(data, {"a": np.zeros((3, 5))})


def test_score_dropout_reads_every_setting():
    data, poses = make_synthetic(14, seed=4)
    model = FakeModel()
    scores = score_dropout(model.transform, data, poses, alpha=0.2, metric="cosine",
                           rot_scale=0.7, trans_scale=2.0, n_boot=40, seed=7)
    summ = scores.summary()
    P = pose_rdm(poses, rot_scale=0.7, trans_scale=2.0)
    for key, given in (("both", ["visual", "tactile"]), ("visual", ["visual"]),
                       ("tactile", ["tactile"])):
        Z = model.transform({m: data[m] for m in given})
        np.testing.assert_array_equal(scores[key].representation, Z)
        rho, p = _oracle_rowwise(Z.astype(np.float64), poses, rot_scale=0.7, trans_scale=2.0)
        res = scores[key].rsa
        np.testing.assert_allclose(res.rho, rho, atol=1e-5)
        frac = float(np.mean((p < 0.2) & (rho > 0)))
        assert res.fraction_significant == frac and summ[key]["fraction_significant"] == frac
        assert summ[key]["given"] == given
        # the bootstrap interval: 40 resamples drawn with seed 7
        ref = rsa(representation_rdm(Z, metric="cosine"), P, alpha=0.2, n_boot=40, seed=7)
        assert (res.ci_low, res.ci_high) == (ref.ci_low, ref.ci_high)
        other = rsa(representation_rdm(Z, metric="cosine"), P, alpha=0.2, n_boot=40, seed=0)
        assert (other.ci_low, other.ci_high) != (ref.ci_low, ref.ci_high)
    r, p = _oracle_rowwise(model.transform(data).astype(np.float64), poses, rot_scale=0.7,
                           trans_scale=2.0)
    assert float(np.mean((p < 0.001) & (r > 0))) != float(np.mean((p < 0.2) & (r > 0)))


def test_score_dropout_defaults_are_the_papers_bootstrap():
    data, poses = make_synthetic(8, seed=2)
    model = FakeModel()
    scores = score_dropout(model.transform, data, poses, conditions={"v": ("visual",)})
    ref = rsa(representation_rdm(model.transform({"visual": data["visual"]})), pose_rdm(poses),
              n_boot=1000, seed=0)
    res = scores["v"].rsa
    assert (res.ci_low, res.ci_high) == (ref.ci_low, ref.ci_high)
    for n_boot, seed in ((1001, 0), (1000, 1)):
        alt = rsa(representation_rdm(model.transform({"visual": data["visual"]})),
                  pose_rdm(poses), n_boot=n_boot, seed=seed)
        assert (alt.ci_low, alt.ci_high) != (ref.ci_low, ref.ci_high)


def test_score_dropout_refusals_name_the_argument():
    data, poses = make_synthetic(6, seed=1)
    model = FakeModel()
    bad = dict(data, visual=data["visual"].copy())
    bad["visual"][0, 0] = np.nan
    with pytest.raises(ValueError, match=r"^data\['visual'\] contains 1 NaN"):
        score_dropout(model.transform, bad, poses, n_boot=0)
    two = {k: v[:2] for k, v in data.items()}
    with pytest.raises(ValueError, match=r"^data\['visual'\] must have at least 3 row"):
        score_dropout(model.transform, two, poses[:2], n_boot=0)
    three = {k: v[:3] for k, v in data.items()}
    assert len(score_dropout(model.transform, three, poses[:3], n_boot=0)["both"].rsa.rho) == 3
    with pytest.raises(ValueError, match=r"^poses must have 3 features"):
        score_dropout(model.transform, data, poses[:, :2], n_boot=0)
    with pytest.raises(ValueError, match=r"^transform output for condition 'both' must be 2-D"):
        score_dropout(lambda d: np.zeros(6), data, poses, n_boot=0)
    with pytest.raises(ValueError, match=r"^transform output for condition 'both' and poses must "
                                         r"have the same number of samples"):
        score_dropout(lambda d: np.ones((5, 3)), data, poses, n_boot=0)
