"""JMVAE estimator behaviour on small synthetic data: learning, drop-out, files, refusals."""

import numpy as np
import pytest
from scipy.stats import spearmanr

torch = pytest.importorskip("torch")

from multipred._io import FileFormatError
from multipred.baselines import JMVAE
from multipred.data import make_synthetic

LAYERS = {"visual": [48, 24], "tactile": [16, 8]}
SMALL = {"modalities": LAYERS, "latent": 8, "lr": 2e-3, "warmup_epochs": 3, "gaussian_var": 0.05,
         "n_threads": 1, "seed": 0}


@pytest.fixture(scope="module")
def synth():
    return make_synthetic(240, seed=1)


@pytest.fixture(scope="module", params=["zero", "kl"])
def fitted(request, synth):
    data, _ = synth
    return JMVAE(kind=request.param, **SMALL).fit(data, epochs=25, progress=False)


def pose_distances(poses):
    dth = np.abs((poses[:, None, 2] - poses[None, :, 2] + np.pi) % (2 * np.pi) - np.pi)
    d = 0.3 * dth + np.linalg.norm(poses[:, None, :2] - poses[None, :, :2], axis=2)
    return d / d.max()


def rsa(Z, poses):
    """Spearman rho between representation (1 - Pearson) and pose distances, upper triangle."""
    iu = np.triu_indices(len(Z), 1)
    return spearmanr((1 - np.corrcoef(Z))[iu], pose_distances(poses)[iu])[0]


# --------------------------------------------------------------------------------- learning
def test_training_lowers_the_loss(fitted):
    h = fitted.history_
    assert len(h["loss"]) == fitted.n_epochs_ == 25
    assert np.all(np.isfinite(h["loss"]))
    assert np.mean(h["loss"][-3:]) < 0.85 * np.mean(h["loss"][:2])
    assert h["beta"][0] == 0.0 and h["beta"][-1] == 1.0
    assert {"kl_prior", "nll_visual", "nll_tactile"} <= set(h)
    assert ("kl_visual" in h) == (fitted.kind == "kl")


def test_reconstruction_beats_the_mean_predictor(fitted, synth):
    data, _ = synth
    R = fitted.reconstruct(data)
    assert set(R) == set(data)
    for m, x in data.items():
        assert R[m].shape == x.shape and R[m].dtype == np.float32
        mse = np.mean((R[m] - x) ** 2)
        mean_mse = np.mean((x.mean(axis=0) - x) ** 2)
        bound = {"visual": 0.6, "tactile": 0.8}[m]  # measured: ~0.4 and ~0.55-0.66
        assert mse < bound * mean_mse, (m, mse, mean_mse)


def test_representation_tracks_the_generating_poses(fitted, synth):
    data, poses = synth
    Z = fitted.transform(data)
    assert Z.shape == (240, 8) and Z.dtype == np.float32
    rho = rsa(Z, poses)
    control = rsa(np.random.default_rng(0).standard_normal(Z.shape), poses)
    assert abs(control) < 0.05
    assert rho > 0.12 and rho > control + 0.1, (rho, control)


@pytest.mark.parametrize("given", ["visual", "tactile"])
def test_joint_zeros_dropout(fitted, synth, given):
    data, poses = synth
    sub = {given: data[given]}
    Z = fitted.transform(sub)
    assert Z.shape == (240, 8)
    zeros = {m: (x if m == given else np.zeros_like(x)) for m, x in data.items()}
    np.testing.assert_array_equal(Z, fitted.transform(zeros))  # the same as feeding zeros
    R = fitted.reconstruct(sub)
    assert set(R) == set(data) and all(np.all(np.isfinite(r)) for r in R.values())
    assert rsa(Z, poses) > 0.1  # measured 0.16-0.27; random control ~0


@pytest.mark.parametrize("given", ["visual", "tactile"])
def test_unimodal_dropout_kl(synth, fitted, given):
    data, poses = synth
    if fitted.kind != "kl":
        with pytest.raises(ValueError, match="kind='kl'"):
            fitted.transform({given: data[given]}, missing="unimodal")
        return
    Z = fitted.transform({given: data[given]}, missing="unimodal")
    assert Z.shape == (240, 8)
    assert not np.allclose(Z, fitted.transform({given: data[given]}))
    assert rsa(Z, poses) > 0.1
    # the unimodal encoder was pulled towards the joint posterior: cross-modal reconstruction
    R = fitted.reconstruct({given: data[given]}, missing="unimodal")
    other = "tactile" if given == "visual" else "visual"
    x = data[other]
    assert np.mean((R[other] - x) ** 2) < np.mean((x.mean(0) - x) ** 2)
    # with every modality present, 'unimodal' is the joint encoder
    np.testing.assert_array_equal(fitted.transform(data, missing="unimodal"),
                                  fitted.transform(data))


def test_three_modalities_and_float64():
    data, _ = make_synthetic(120, dims={"a": 20, "b": 12, "c": 8}, seed=2)
    m = JMVAE(kind="kl", modalities={"a": [16, 8], "b": [8], "c": [6, 4, 3]}, latent=4,
              likelihoods={"a": "bernoulli"}, gaussian_output="linear", dtype="float64",
              lr=3e-3, warmup_epochs=0, n_threads=1, seed=0)
    m.fit(data, epochs=15, batch_size=10, progress=False)
    assert m.likelihoods == {"a": "bernoulli", "b": "gaussian", "c": "gaussian"}
    assert m.input_dims_ == {"a": 20, "b": 12, "c": 8}
    assert m.history_["loss"][-1] < m.history_["loss"][0]
    Z = m.transform({"a": data["a"], "c": data["c"]})
    assert Z.shape == (120, 4) and Z.dtype == np.float64
    with pytest.raises(ValueError, match="exactly one modality"):
        m.transform({"a": data["a"], "c": data["c"]}, missing="unimodal")
    assert m.reconstruct({"b": data["b"]}, missing="unimodal")["c"].shape == (120, 8)


# --------------------------------------------------------------------------------- determinism
def test_same_seed_same_model_and_fit_continues(synth):
    data, _ = synth
    small = {m: x[:60] for m, x in data.items()}
    a = JMVAE(kind="kl", **SMALL).fit(small, epochs=2, progress=False)
    b = JMVAE(kind="kl", **SMALL).fit(small, epochs=2, progress=False)
    np.testing.assert_array_equal(a.transform(small), b.transform(small))
    c = JMVAE(kind="kl", **{**SMALL, "seed": 5}).fit(small, epochs=2, progress=False)
    assert not np.allclose(a.transform(small), c.transform(small))
    a.fit(small, epochs=1, progress=False)  # continues: 3 epochs in all
    assert a.n_epochs_ == 3 and len(a.history_["loss"]) == 3
    assert not np.array_equal(a.transform(small), b.transform(small))


def test_threads_restored(synth):
    data, _ = synth
    before = torch.get_num_threads()
    target = 1 if before != 1 else 2
    m = JMVAE(kind="zero", **{**SMALL, "n_threads": target})
    m.fit({k: v[:20] for k, v in data.items()}, epochs=1, progress=False)
    m.transform(data)
    assert torch.get_num_threads() == before


# --------------------------------------------------------------------------------- files
def test_save_load_round_trip(fitted, synth, tmp_path):
    data, _ = synth
    path = fitted.save(tmp_path / "model.pt")
    back = JMVAE.load(path)
    assert back.get_params() == fitted.get_params()
    assert back.input_dims_ == fitted.input_dims_ and back.n_epochs_ == fitted.n_epochs_
    assert back.history_ == fitted.history_
    np.testing.assert_array_equal(back.transform(data), fitted.transform(data))
    np.testing.assert_array_equal(back.reconstruct({"tactile": data["tactile"]})["visual"],
                                  fitted.reconstruct({"tactile": data["tactile"]})["visual"])
    assert [p.name for p in tmp_path.iterdir()] == ["model.pt"]  # no temporary left behind
    back.fit(data, epochs=1, progress=False)  # a loaded model trains on
    assert back.n_epochs_ == fitted.n_epochs_ + 1


def _payload(path):
    return torch.load(path, weights_only=True)


def test_load_refuses_bad_files(fitted, tmp_path):
    good = fitted.save(tmp_path / "good.pt")
    raw = good.read_bytes()
    (tmp_path / "trunc.pt").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FileFormatError, match="truncated"):
        JMVAE.load(tmp_path / "trunc.pt")
    (tmp_path / "text.pt").write_text("hello")
    with pytest.raises(FileFormatError, match="cannot be read"):
        JMVAE.load(tmp_path / "text.pt")
    with pytest.raises(FileNotFoundError):
        JMVAE.load(tmp_path / "absent.pt")

    def variant(name, edit):
        p = _payload(good)
        edit(p)
        torch.save(p, tmp_path / name)
        return tmp_path / name

    with pytest.raises(FileFormatError, match="expected 'multipred.jmvae'"):
        JMVAE.load(variant("kind.pt", lambda p: p.update(format="multipred.pcn")))
    with pytest.raises(FileFormatError, match="format_version 99"):
        JMVAE.load(variant("ver.pt", lambda p: p.update(format_version=99)))
    with pytest.raises(FileFormatError, match="not a multipred JMVAE file"):
        JMVAE.load(variant("plain.pt", lambda p: p.pop("format")))

    def shrink(p):
        k = "decoders.visual.layers.2.weight"
        p["state_dict"][k] = p["state_dict"][k][:-1]

    with pytest.raises(FileFormatError, match="decoders.visual.layers.2.weight.*shape"):
        JMVAE.load(variant("shape.pt", shrink))
    with pytest.raises(FileFormatError, match="tensor names"):
        JMVAE.load(variant("names.pt", lambda p: p["state_dict"].pop("joint.head.bias")))
    np.save(tmp_path / "array.npy", np.zeros(3))
    with pytest.raises(FileFormatError):
        JMVAE.load(tmp_path / "array.npy")


# --------------------------------------------------------------------------------- refusals
def test_bad_input_refused(fitted, synth):
    data, _ = synth
    with pytest.raises(ValueError, match="not fitted"):
        JMVAE(kind="zero", **SMALL).transform(data)
    with pytest.raises(ValueError, match="unknown modality"):
        fitted.transform({"sonar": data["visual"]})
    with pytest.raises(ValueError, match="missing modality"):
        JMVAE(kind="zero", **SMALL).fit({"visual": data["visual"]}, epochs=1, progress=False)
    with pytest.raises(ValueError, match="features"):
        fitted.transform({"visual": data["visual"][:, :5]})
    with pytest.raises(ValueError, match="2-D"):
        fitted.transform({"visual": data["visual"][0]})
    bad = data["tactile"].copy()
    bad[3, 2] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fitted.transform({"tactile": bad})
    with pytest.raises(ValueError, match="different numbers of samples"):
        fitted.transform({"visual": data["visual"], "tactile": data["tactile"][:10]})
    with pytest.raises(ValueError, match="missing"):
        fitted.transform(data, missing="mean")
    with pytest.raises(ValueError, match=r"\[0, 1\] for a Bernoulli"):
        JMVAE(kind="zero", **SMALL).fit({"visual": data["visual"] * 2, "tactile": data["tactile"]},
                                        epochs=1, progress=False)
    with pytest.raises(TypeError):
        fitted.transform(data["visual"])


@pytest.mark.parametrize("kwargs, match", [
    ({"kind": "mvae"}, "kind"),
    ({"latent": 0}, "latent"),
    ({"alpha": -1.0}, "alpha"),
    ({"lr": 0.0}, "lr"),
    ({"modalities": {"visual": [10, 0]}}, "layer size"),
    ({"modalities": {"visual": []}}, "at least one"),
    ({"modalities": {"vis.ual": [3]}}, "without '.'"),
    ({"likelihoods": {"visual": "poisson"}}, "likelihoods"),
    ({"likelihoods": {"sonar": "gaussian"}}, "unknown modality"),
    ({"dtype": "float16"}, "dtype"),
    ({"n_threads": 0}, "n_threads"),
    ({"seed": -1}, "seed"),
    ({"warmup_epochs": -2}, "warmup_epochs"),
])
def test_bad_configuration_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        JMVAE(**kwargs)


def test_fit_arguments_refused(synth):
    data, _ = synth
    m = JMVAE(kind="zero", **SMALL)
    with pytest.raises(ValueError, match="epochs"):
        m.fit(data, epochs=0)
    with pytest.raises(ValueError, match="batch_size"):
        m.fit(data, batch_size=0)


def test_divergence_stops_and_restores(synth):
    data, _ = synth
    small = {k: v[:30] for k, v in data.items()}
    m = JMVAE(kind="kl", **SMALL).fit(small, epochs=2, progress=False)
    twin = JMVAE(kind="kl", **SMALL).fit(small, epochs=2, progress=False)
    m.lr = 1e30  # a huge step: the parameters blow up within the epoch
    with pytest.raises(FloatingPointError, match="lower lr"):
        m.fit(small, epochs=3, progress=False)
    assert m.n_epochs_ == 2 and len(m.history_["loss"]) == 2
    np.testing.assert_array_equal(m.transform(small), twin.transform(small))
    for p, q in zip(m._net.parameters(), twin._net.parameters()):
        st, st2 = m._opt.state[p], twin._opt.state[q]
        assert torch.equal(p, q)
        assert all(torch.equal(st[k], st2[k]) for k in ("exp_avg", "exp_avg_sq", "step"))


def test_divergence_in_the_first_epoch_leaves_the_initial_weights(synth):
    data, _ = synth
    small = {k: v[:30] for k, v in data.items()}
    m = JMVAE(kind="zero", **{**SMALL, "lr": 1e30})
    with pytest.raises(FloatingPointError, match="lower lr"):
        m.fit(small, epochs=1, progress=False)
    assert m.n_epochs_ == 0 and m.input_dims_ is None
    with pytest.raises(ValueError, match="not fitted"):
        m.transform(small)
    m.lr = 1e-3  # the same object trains normally afterwards
    m.fit(small, epochs=1, progress=False)
    assert m.n_epochs_ == 1
