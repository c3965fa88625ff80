"""The inference engine: starting causes (``init=``), per-row drop-out masks, slot refilling."""

import numpy as np
import pytest

from multipred import MultiPredNet
from multipred.data import make_synthetic
from multipred.pcn.engine import Engine, criteria

MODS = {"visual": [9, 4], "tactile": [5, 3]}


@pytest.fixture(scope="module")
def trained():
    data = make_synthetic(14, dims={"visual": 16, "tactile": 6}, seed=4)[0]
    data = {m: a.astype(np.float64) for m, a in data.items()}
    net = MultiPredNet(MODS, latent=4, cause_lr=0.02, weight_lr=0.005, seed=1, dtype="float64")
    net.fit(data, epochs=3, batch_size=5, progress=False)
    return net, data


@pytest.mark.parametrize("sub", [("visual", "tactile"), ("visual",), ("tactile",)])
def test_init_continues_exactly_as_one_longer_run(trained, sub):
    net, data = trained
    x = {m: data[m] for m in sub}
    whole = net.infer(x, max_iter=30, tol=0)
    first = net.infer(x, max_iter=12, tol=0)
    kept = {"latent": first["latent"].copy(),
            "causes": {m: [c.copy() for c in cs] for m, cs in first["causes"].items()}}
    rest = net.infer(x, max_iter=18, tol=0, init=first)
    assert np.array_equal(rest["latent"], whole["latent"])
    for m in MODS:
        for a, b in zip(rest["causes"][m], whole["causes"][m]):
            assert np.array_equal(a, b)
    assert np.all(rest["n_iter"] == 18)
    assert np.array_equal(first["latent"], kept["latent"])  # init is not modified
    assert all(np.array_equal(a, b) for m in MODS
               for a, b in zip(first["causes"][m], kept["causes"][m]))


def test_init_latent_only_starts_module_causes_at_cause_init(trained):
    net, data = trained
    n = data["visual"].shape[0]
    z0 = np.full((n, net.latent), net.cause_init)
    a = net.infer(data, max_iter=7, tol=0, init={"latent": z0})
    b = net.infer(data, max_iter=7, tol=0)
    assert np.array_equal(a["latent"], b["latent"])
    z1 = np.random.default_rng(0).uniform(-0.2, 0.4, (n, net.latent))
    c = net.infer(data, max_iter=7, tol=0, init={"latent": z1})
    assert not np.allclose(c["latent"], b["latent"])
    assert np.array_equal(net.transform(data, max_iter=7, tol=0, init={"latent": z1}),
                          c["latent"])


def test_init_with_early_stopping_and_small_batches(trained):
    net, data = trained
    z1 = np.random.default_rng(1).uniform(-0.2, 0.4, (data["visual"].shape[0], net.latent))
    a = net.infer(data, max_iter=60, tol=0.2, init={"latent": z1}, batch_size=3)
    b = net.infer(data, max_iter=60, tol=0.2, init={"latent": z1}, batch_size=100)
    assert np.array_equal(a["n_iter"], b["n_iter"]) and a["n_iter"].min() < 60
    assert np.max(np.abs(a["latent"] - b["latent"])) < 1e-12


@pytest.mark.parametrize("bad, match", [
    ([1, 2], "init must be a dict"),
    ({"causes": {}}, "must hold 'latent'"),
    ({"latent": np.zeros((14, 3))}, r"init\['latent'\] must have shape \(14, 4\)"),
    ({"latent": np.full((14, 4), np.nan)}, r"init\['latent'\] holds NaN"),
    ({"latent": np.zeros((14, 4)), "extra": 1}, "unknown key"),
    ({"latent": np.zeros((14, 4)), "causes": {"visual": [np.zeros((14, 9))] * 2}},
     "missing"),
    ({"latent": np.zeros((14, 4)),
      "causes": {"visual": [np.zeros((14, 9)), np.zeros((14, 5))],
                 "tactile": [np.zeros((14, 5)), np.zeros((14, 3))]}},
     r"init\['causes'\]\['visual'\]\[1\] must have shape \(14, 4\)"),
    ({"latent": np.zeros((14, 4)),
      "causes": {"visual": [np.zeros((14, 9)), np.zeros((14, 4))],
                 "tactile": [np.zeros((14, 5)), np.full((14, 3), np.inf)]}},
     r"init\['causes'\]\['tactile'\]\[1\] holds NaN or infinite"),
    ({"latent": np.zeros((14, 4)), "causes": {"visual": [np.zeros((14, 9))],
                                              "tactile": [np.zeros((14, 5))] * 2}},
     r"must be a list of 2 arrays"),
])
def test_bad_init_refused(trained, bad, match):
    net, data = trained
    with pytest.raises(ValueError, match=match):
        net.infer(data, max_iter=3, init=bad)


def test_per_row_masks_equal_separate_conditions(trained):
    """Three drop-out conditions as one batch give each condition's own result."""
    net, data = trained
    conds = [("visual", "tactile"), ("visual",), ("tactile",)]
    n = data["visual"].shape[0]
    sep = [net.infer({m: data[m] for m in c}, max_iter=80, tol=0.2) for c in conds]
    X = {m: np.vstack([data[m] if m in c else np.zeros_like(data[m]) for c in conds])
         for m in MODS}
    present = {m: np.concatenate([np.full(n, m in c) for c in conds]) for m in MODS}
    net._checked_weights()
    eng = Engine(net)
    out, n_iter, conv = eng.infer(X, present, 80, criteria(net, 0.2), batch_size=8)
    for k, res in enumerate(sep):
        rows = slice(k * n, (k + 1) * n)
        assert np.array_equal(n_iter[rows], res["n_iter"])
        assert np.array_equal(conv[rows], res["converged"])
        assert np.max(np.abs(out.z[rows] - res["latent"])) < 1e-12
    assert 0 < np.count_nonzero(conv) < conv.size  # some rows stopped early, some did not


@pytest.mark.parametrize("dtype", ["float64", "float32"])
def test_infer_many_equals_separate_calls(dtype):
    data = make_synthetic(13, dims={"visual": 150, "tactile": 6}, seed=5)[0]
    net = MultiPredNet({"visual": [37, 4], "tactile": [5, 3]}, latent=4, cause_lr=0.02,
                       weight_lr=0.005, seed=2, dtype=dtype)
    net.fit(data, epochs=2, batch_size=5, progress=False)
    sets = [data, {"visual": data["visual"][:9]}, {"tactile": data["tactile"][4:]}]
    many = net.infer_many(sets, max_iter=70, tol=0.1, batch_size=6)
    assert len(many) == 3
    for d, res in zip(sets, many):
        one = net.infer(d, max_iter=70, tol=0.1)
        assert np.array_equal(res["n_iter"], one["n_iter"])
        assert np.array_equal(res["converged"], one["converged"])
        bound = 1e-12 if dtype == "float64" else 1e-5
        assert np.max(np.abs(res["latent"] - one["latent"])) < bound
        assert res["latent"].dtype == np.dtype(dtype)
    n_it = np.concatenate([r["n_iter"] for r in many])
    assert n_it.min() < 70 and len(set(n_it.tolist())) > 3


def test_infer_many_refuses_bad_input(trained):
    net, data = trained
    with pytest.raises(ValueError, match="non-empty list"):
        net.infer_many([])
    with pytest.raises(ValueError, match="non-empty list"):
        net.infer_many(data)
    with pytest.raises(ValueError, match=r"datasets\[1\]"):
        net.infer_many([data, {"visual": data["visual"][:, :3]}])
