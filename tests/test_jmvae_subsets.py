"""JMVAE with M modalities and per-subset encoders (``subsets=``): objectives against a NumPy
float64 evaluation, subsets by name, inference from a subset, files, refusals."""

from itertools import combinations, pairwise

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from multipred.baselines import JMVAE
from multipred.baselines import _jmvae_losses as L

RNG = np.random.default_rng(11)
DIMS = {"a": 7, "b": 5, "c": 3}
LAYERS = {"a": [6, 4], "b": [4], "c": [3, 3, 2]}  # different depths per modality
LAT = 3


def t64(a):
    return torch.from_numpy(np.asarray(a, dtype=np.float64))


def data(n, seed=0):
    rng = np.random.default_rng(seed)
    return {m: rng.uniform(size=(n, d)) for m, d in DIMS.items()}


def make(kind="kl", subsets=None, **kw):
    args = {"modalities": LAYERS, "latent": LAT, "alpha": 0.3, "likelihoods": {"a": "bernoulli"},
            "dtype": "float64", "n_threads": 1, "lr": 3e-3, "warmup_epochs": 0, "seed": 2, **kw}
    return JMVAE(kind=kind, subsets=subsets, **args)


# ------------------------------------------------------------------ a float64 NumPy evaluation
def np_mlp(sd, prefix, x, act_last):
    i = 0
    while f"{prefix}.layers.{i}.weight" in sd:
        x = x @ sd[f"{prefix}.layers.{i}.weight"].T + sd[f"{prefix}.layers.{i}.bias"]
        if act_last or f"{prefix}.layers.{i + 1}.weight" in sd:
            x = np.maximum(x, 0.0)
        i += 1
    return x


def np_encoder(sd, prefix, X, members):
    h = np.concatenate([np_mlp(sd, f"{prefix}.branches.{m}", X[m], True) for m in members], 1)
    out = h @ sd[f"{prefix}.head.weight"].T + sd[f"{prefix}.head.bias"]
    return out[:, :LAT], out[:, LAT:]


def np_kl(mq, lq, mp, lp):
    """KL(N(mq, e^lq) || N(mp, e^lp)) per row, from the two densities' log-ratio."""
    return np.sum(0.5 * (lp - lq) + (np.exp(lq) + (mq - mp) ** 2) / (2 * np.exp(lp)) - 0.5, 1)


def encoder_prefix(subset):
    return f"unimodal.{subset[0]}" if len(subset) == 1 else "subset_encoders." + "+".join(subset)


def np_terms(model, X, eps, beta, subsets):
    """Every term of -Eq. 6 / -Eq. 7 for M modalities and the given subset encoders."""
    sd = {k: v.numpy() for k, v in model._net.state_dict().items()}
    mu, lv = np_encoder(sd, "joint", X, list(DIMS))
    z = mu + np.exp(0.5 * lv) * eps
    out = {"kl_prior": 0.5 * np.sum(np.exp(lv) + mu ** 2 - 1 - lv, 1)}
    loss = beta * out["kl_prior"]
    for m, x in X.items():
        p = 1 / (1 + np.exp(-np_mlp(sd, f"decoders.{m}", z, False)))
        if model.likelihoods[m] == "bernoulli":
            out[f"nll_{m}"] = -np.sum(x * np.log(p) + (1 - x) * np.log1p(-p), 1)
        else:
            out[f"nll_{m}"] = np.sum((x - p) ** 2, 1) / (2 * model.gaussian_var)
        loss = loss + out[f"nll_{m}"]
    for s in subsets:
        mu_s, lv_s = np_encoder(sd, encoder_prefix(s), X, s)
        out["kl_" + "+".join(s)] = np_kl(mu, lv, mu_s, lv_s)
        loss = loss + model.alpha * beta * out["kl_" + "+".join(s)]
    out["loss"] = loss
    return {k: float(np.mean(v)) for k, v in out.items()}


ALL_PROPER = [s for k in (1, 2) for s in combinations("abc", k)]


@pytest.mark.parametrize("kind, subsets, expect", [
    ("zero", None, []),
    ("kl", None, [("a",), ("b",), ("c",)]),
    ("kl", "all", ALL_PROPER),
    ("kl", [["c", "a"], ["b"]], [("b",), ("a", "c")]),
])
def test_three_modality_objective_matches_numpy(kind, subsets, expect):
    X = data(6)
    model = make(kind, subsets)
    model._build(DIMS)
    assert model._net.subsets == expect
    eps = RNG.standard_normal((6, LAT))
    got = model._terms(L, model._net, list(DIMS), [t64(X[m]) for m in DIMS], 0.4, eps=t64(eps))
    want = np_terms(model, X, eps, 0.4, expect)
    assert sorted(got) == sorted(want)
    for k, v in want.items():
        assert got[k].item() == pytest.approx(v, rel=1e-12), k


def test_all_subsets_counts_and_inference_from_each_subset():
    X = data(40, seed=1)
    model = make("kl", "all").fit(X, epochs=3, progress=False)
    assert model.encoder_subsets == [("a", "b", "c"), *ALL_PROPER]  # 2^3 - 1 encoders
    assert {k for k in model.history_ if k.startswith("kl_")} == {
        "kl_prior", *("kl_" + "+".join(s) for s in ALL_PROPER)}
    sd = {k: v.numpy() for k, v in model._net.state_dict().items()}
    # every encoder has its own branches: parameters = joint + 6 subset encoders + 3 decoders
    def branch(m):
        sizes = [DIMS[m], *LAYERS[m]]
        return sum(i * o + o for i, o in pairwise(sizes))

    def encoder(s):
        return sum(branch(m) for m in s) + (sum(LAYERS[m][-1] for m in s) + 1) * 2 * LAT

    def decoder(m):
        sizes = [LAT, *reversed(LAYERS[m]), DIMS[m]]
        return sum(i * o + o for i, o in pairwise(sizes))

    expected = (encoder("abc") + sum(encoder(s) for s in ALL_PROPER)
                + sum(decoder(m) for m in DIMS))
    assert sum(p.numel() for p in model._net.parameters()) == expected
    for s in model.encoder_subsets:
        given = {m: X[m] for m in s}
        Z = model.transform(given, missing="subset")
        prefix = "joint" if len(s) == 3 else encoder_prefix(s)
        np.testing.assert_allclose(Z, np_encoder(sd, prefix, X, s)[0], rtol=1e-10, atol=1e-12)
        assert model.reconstruct(given, missing="subset")["c"].shape == (40, 3)
    # the joint encoder with zeros is another thing than the pair's own encoder
    pair = {"a": X["a"], "c": X["c"]}
    assert not np.allclose(model.transform(pair), model.transform(pair, missing="subset"))


def test_subset_inference_refused_without_its_encoder():
    X = data(20)
    kl = make("kl").fit(X, epochs=1, progress=False)
    with pytest.raises(ValueError, match=r"no encoder for the subset \['a', 'c'\].*subsets='all'"):
        kl.transform({"a": X["a"], "c": X["c"]}, missing="subset")
    np.testing.assert_array_equal(kl.transform({"b": X["b"]}, missing="subset"),
                                  kl.transform({"b": X["b"]}, missing="unimodal"))
    zero = make("zero").fit(X, epochs=1, progress=False)
    with pytest.raises(ValueError, match="JMVAE-zero has no encoder for the subset"):
        zero.transform({"b": X["b"]}, missing="subset")
    np.testing.assert_array_equal(zero.transform(X, missing="subset"), zero.transform(X))
    with pytest.raises(ValueError, match="unknown modality"):  # not trained on it
        kl.transform({"range": X["c"]}, missing="subset")


def test_two_modalities_all_is_the_default_network():
    """With two modalities every proper subset is one modality: the same network, the same
    seeded numbers, the same file names as the default JMVAE-kl."""
    X = {m: x for m, x in data(30, seed=4).items() if m != "c"}
    kw = {"modalities": {"a": [6, 4], "b": [4]}}
    models = [make("kl", s, **kw).fit(X, epochs=2, progress=False)
              for s in (None, "unimodal", "all", [["b"], ["a"]])]
    ref = models[0]._net.state_dict()
    for m in models[1:]:
        sd = m._net.state_dict()
        assert list(sd) == list(ref)
        for k in ref:
            torch.testing.assert_close(sd[k], ref[k], rtol=0, atol=0)
        assert m.history_ == models[0].history_


@pytest.mark.parametrize("subsets, match", [
    ("pairs", "subsets must be one of"),
    (3, "subsets must be"),
    (["a", "b"], r"lists of modality names.*\['a'\]"),
    ([[]], "empty subset"),
    ([["a", "range"]], r"unknown modality\(s\) \['range'\]"),
    ([["a", "b", "a"]], r"names \['a'\] twice"),
    ([["a", "b"], ["b", "a"]], r"lists the subset \['a', 'b'\] twice"),
])
def test_bad_subsets_refused(subsets, match):
    with pytest.raises(ValueError, match=match):
        make("kl", subsets)


def test_subsets_need_kl_and_names_without_plus():
    with pytest.raises(ValueError, match="subsets needs kind='kl'"):
        make("zero", "all")
    three = {"a+b": [3], "c": [2], "d": [2]}
    with pytest.raises(ValueError, match="must not contain '\\+'"):
        make("kl", "all", modalities=three, likelihoods={})
    make("kl", "all", modalities={"a+b": [3], "c": [2]}, likelihoods={})  # pairs: no join
    # one-modality subsets do not join names, so '+' is harmless there
    make("kl", "unimodal", modalities=three, likelihoods={})


def test_subsets_by_name_normalised_and_listed():
    m = make("kl", [["c", "a"], ["b"], ["a", "b", "c"]])
    assert m.get_params()["subsets"] == [["b"], ["a", "c"]]  # the full set is the joint one
    assert m.encoder_subsets == [("a", "b", "c"), ("b",), ("a", "c")]
    assert "subsets" not in make("kl").get_params()  # the default's parameters are as before
    assert JMVAE(**m.get_params()).get_params() == m.get_params()


def test_save_load_round_trip_three_modalities(tmp_path):
    X = data(30, seed=3)
    model = make("kl", "all").fit(X, epochs=2, progress=False)
    path = model.save(tmp_path / "m3.pt", training_state=True)
    assert torch.load(path, weights_only=True)["format_version"] == 2
    back = JMVAE.load(path)
    assert back.get_params() == model.get_params()
    assert back.encoder_subsets == model.encoder_subsets
    assert back.history_ == model.history_ and back.input_dims_ == DIMS
    for s in model.encoder_subsets:
        given = {m: X[m] for m in s}
        np.testing.assert_array_equal(back.transform(given, missing="subset"),
                                      model.transform(given, missing="subset"))
    model.fit(X, epochs=1, progress=False)
    back.fit(X, epochs=1, progress=False)  # a checkpoint continues exactly
    np.testing.assert_array_equal(back.transform(X), model.transform(X))
    default = make("kl").fit(X, epochs=1, progress=False).save(tmp_path / "d.pt")
    assert torch.load(default, weights_only=True)["format_version"] == 1
    three = make("zero").fit(X, epochs=1, progress=False)
    back3 = JMVAE.load(three.save(tmp_path / "z.pt"))
    np.testing.assert_array_equal(back3.transform({"b": X["b"]}), three.transform({"b": X["b"]}))


def test_fused_kernel_trains_subset_encoders_like_torch_adam(monkeypatch):
    """Every weight of the 7 encoders through the fused gradient + Adam kernel (float64)."""
    from multipred.baselines import _jmvae_nets as nets

    calls, real = [], nets.adam_rows
    monkeypatch.setattr(nets, "adam_rows", lambda *a: calls.append(a[0].shape) or real(*a))
    X = data(30, seed=5)
    plain = make("kl", "all")
    plain.fused_update_min = None
    plain.fit(X, epochs=2, progress=False)
    fused = make("kl", "all")
    fused.fused_update_min = 1  # every weight, at these small sizes
    fused.fit(X, epochs=2, progress=False)
    n_weights = sum(1 for k, _ in fused._net.named_parameters() if k.endswith("weight"))
    assert len(calls) == 2 * 3 * n_weights  # 30 samples, batch 10: three steps an epoch
    assert sum(1 for k, _ in fused._net.named_parameters()
               if k.startswith("subset_encoders.") and k.endswith("weight")) > 0
    for (k, a), b in zip(plain._net.state_dict().items(), fused._net.state_dict().values()):
        np.testing.assert_allclose(b.numpy(), a.numpy(), rtol=1e-9, atol=1e-12, err_msg=k)
    np.testing.assert_allclose(fused.history_["loss"], plain.history_["loss"], rtol=1e-12)
    start = make("kl", "all")
    start._build(DIMS)  # the same seed's initial weights: the subset encoders did train
    key = "subset_encoders.a+c.head.weight"
    assert not np.allclose(plain._net.state_dict()[key].numpy(),
                           start._net.state_dict()[key].numpy())
