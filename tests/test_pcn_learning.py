"""MultiPredNet learns: error falls, representations carry the generating poses, drop-out."""

import numpy as np
import pytest
from scipy.stats import spearmanr

from multipred import MultiPredNet
from multipred.data import make_synthetic


def pose_distances(P):
    dth = np.abs((P[:, None, 2] - P[None, :, 2] + np.pi) % (2 * np.pi) - np.pi)
    return 0.3 * dth + np.linalg.norm(P[:, None, :2] - P[None, :, :2], axis=-1)


def rsa(Z, P):
    """Spearman rho between representation (1 - Pearson) and pose distances, all pairs."""
    iu = np.triu_indices(len(P), 1)
    return spearmanr((1 - np.corrcoef(Z))[iu], pose_distances(P)[iu])[0]


@pytest.fixture(scope="module")
def trained():
    data, poses = make_synthetic(160, seed=3)
    net = MultiPredNet({"visual": [32, 16], "tactile": [16, 8]}, latent=8, cause_lr=0.02,
                       weight_lr=0.005, seed=1)
    net.fit(data, epochs=15, batch_size=10, inference_steps=20, progress=False)
    return net, data, poses


def test_error_falls(trained):
    net, _, _ = trained
    energies = [h["energy"] for h in net.history_]
    assert len(energies) == 15
    assert energies[-1] < 0.2 * energies[0]
    assert energies[-1] < energies[len(energies) // 2]
    assert net.history_[-1]["mse"]["visual"][0] < net.history_[0]["mse"]["visual"][0]


def test_representation_tracks_poses_far_above_control(trained):
    net, data, poses = trained
    control = max(abs(rsa(np.random.default_rng(s).standard_normal((160, 8)), poses))
                  for s in range(3))
    rho = rsa(net.transform(data, max_iter=200, tol=0), poses)
    assert control < 0.06
    assert rho > 0.25 and rho > 5 * control
    for m in ("visual", "tactile"):  # drop-out of either modality stays above the control
        rho_m = rsa(net.transform({m: data[m]}, max_iter=200, tol=0), poses)
        assert rho_m > 0.2 and rho_m > 4 * control


def test_reconstruct_every_modality(trained):
    net, data, _ = trained
    for linear in (False, True):
        R = net.reconstruct({"visual": data["visual"]}, linear=linear, max_iter=100, tol=0)
        assert set(R) == {"visual", "tactile"}
        assert R["visual"].shape == data["visual"].shape
        assert R["tactile"].shape == data["tactile"].shape
    R = net.reconstruct({"visual": data["visual"]}, max_iter=200, tol=0)
    # the missing tactile input is predicted better than by a constant at its mean? at least
    # better than the zeros the network was given in its place
    err = np.mean((R["tactile"] - data["tactile"]) ** 2)
    assert err < np.mean(data["tactile"] ** 2)
    Z = net.transform({"visual": data["visual"]}, max_iter=200, tol=0)
    lin = net.decode(Z, linear=True)
    expect = Z @ net.latent_weights["tactile"] @ net.weights["tactile"][1] @ \
        net.weights["tactile"][0]
    assert np.allclose(lin["tactile"], expect, rtol=1e-4, atol=1e-5)


def test_three_modalities_and_warm_start():
    data, poses = make_synthetic(120, dims={"a": 40, "b": 20, "c": 12}, seed=5)
    kw = {"modalities": {"a": [16, 8], "b": [12], "c": [10, 6]}, "latent": 6, "cause_lr": 0.02,
              "weight_lr": 0.005, "dtype": "float64", "seed": 2}
    net = MultiPredNet(**kw).fit(data, epochs=4, progress=False)
    net.fit(data, epochs=3, progress=False)  # continues: same as one fit of 7 epochs
    ref = MultiPredNet(**kw).fit(data, epochs=7, progress=False)
    assert [h["epoch"] for h in net.history_] == list(range(1, 8))
    for m in data:
        for W, V in zip(net.weights[m], ref.weights[m]):
            assert np.array_equal(W, V)
    assert ref.history_[-1]["energy"] < ref.history_[0]["energy"]
    Z = net.transform(data, max_iter=150, tol=0)
    assert Z.shape == (120, 6)
    assert rsa(Z, poses) > 0.15
    Zab = net.transform({"a": data["a"], "c": data["c"]}, max_iter=50)
    assert Zab.shape == (120, 6) and np.all(np.isfinite(Zab))


def test_seed_repeatability_and_float64():
    data, _ = make_synthetic(30, seed=1)
    out = []
    for _ in range(2):
        net = MultiPredNet({"visual": [10], "tactile": [6]}, latent=4, cause_lr=0.01,
                           weight_lr=0.002, seed=11, dtype="float64")
        out.append(net.fit(data, epochs=2, progress=False).transform(data, max_iter=20))
    assert out[0].dtype == np.float64 and np.array_equal(out[0], out[1])
    other = MultiPredNet({"visual": [10], "tactile": [6]}, latent=4, cause_lr=0.01,
                         weight_lr=0.002, seed=12, dtype="float64")
    other.fit(data, epochs=2, progress=False)
    assert not np.allclose(other.transform(data, max_iter=20), out[0])


def test_thread_count_and_random_state_alias_do_not_change_results(monkeypatch):
    from multipred.pcn import _ops
    monkeypatch.setattr(_ops, "PARALLEL_MIN", 1)  # every product goes to a threaded kernel
    monkeypatch.setattr(_ops, "SMALL_PRODUCT", 1)
    data, _ = make_synthetic(20, dims={"visual": 30, "tactile": 8}, seed=2)
    mods = {"visual": [12, 4], "tactile": [4]}
    out = []
    for kw in ({"seed": 7}, {"random_state": 7, "n_threads": 1}):
        net = MultiPredNet(mods, latent=3, cause_lr=0.005, weight_lr=0.001, backend="numba",
                           **kw)
        net.fit(data, epochs=1, inference_steps=5, progress=False)
        out.append(net.transform(data, max_iter=20, batch_size=8))
    assert np.array_equal(out[0], out[1])


def test_decode_is_the_same_with_any_thread_count_and_matches_numpy(trained):
    """Decoding goes through the thread-independent fused product (BLAS's float32 sums change
    with its thread count on some CPUs), so a one-thread Dask worker and a two-thread serial
    run reconstruct the same bits; it equals the NumPy backend's BLAS decode to rounding."""
    import copy

    net, _, _ = trained
    rng = np.random.default_rng(0)
    Z = rng.standard_normal((150, 8)).astype(np.float32)  # more rows than one product call
    outs = []
    for n in (1, 2):
        twin = copy.deepcopy(net)
        twin.n_threads = n
        outs.append(twin.decode(Z))
    for m in outs[0]:
        assert np.array_equal(outs[0][m], outs[1][m])
    numpy_net = copy.deepcopy(net)
    numpy_net.backend = "numpy"
    ref = numpy_net.decode(Z)
    for m in ref:
        assert outs[0][m].dtype == ref[m].dtype == np.float32
        np.testing.assert_allclose(outs[0][m], ref[m], rtol=1e-4, atol=1e-5)


# --- mutation survivors: construction, initialisation and the finiteness / divergence checks (MultiPredNet.__init__, initialize, get_params, _resolve_rates, _check_weights_finite, _check_finite, _diverged)
SMALL_MODS = {"visual": [9, 5], "tactile": [6, 4]}
SMALL_RATES_C = {"visual": 0.01, "tactile": 0.03, "latent": 0.02}
SMALL_RATES_W = {"visual": 0.004, "tactile": 0.01, "latent": 0.005}


def small_data(n=12, seed=0):
    rng = np.random.default_rng(seed)
    return {"visual": rng.uniform(0, 1, (n, 12)), "tactile": rng.uniform(0, 1, (n, 7))}


def test_default_latent_size_and_the_authors_rates_with_a_third_modality():
    from multipred.pcn.engine import Engine

    net = MultiPredNet({"visual": [5], "tactile": [4], "whisker": [3]})
    assert net.latent == 100 and net.get_params()["latent"] == 100
    net.initialize({"visual": 8, "tactile": 6, "whisker": 2})
    assert net.latent_weights["whisker"].shape == (100, 3)
    # the authors' values; a modality they did not have gets the visual ones
    cause = {"visual": 4e-4, "tactile": 4e-3, "whisker": 4e-4, "latent": 4e-4}
    weight = {"visual": 1e-4, "tactile": 1e-3, "whisker": 1e-4, "latent": 1e-4}
    params = net.get_params()
    assert params["cause_lr"] == cause and params["weight_lr"] == weight
    engine = Engine(net)  # the rates training runs at
    assert engine.cause_lr == {k: np.float32(v) for k, v in cause.items()}
    assert engine.weight_lr == {k: np.float32(v) for k, v in weight.items()}


def test_constructor_refusals_name_their_argument():
    cases = [
        ({"latent": 0}, r"^latent must be an integer >= 1, got 0"),
        ({"cause_lr": -1.0}, r"^cause_lr must be a finite number > 0"),
        ({"weight_lr": -1.0}, r"^weight_lr must be a finite number > 0"),
        ({"cause_lr": {**SMALL_RATES_C, "tactile": 0.0}}, r"^cause_lr\['tactile'\] must be"),
        ({"weight_lr": {**SMALL_RATES_W, "latent": 0.0}}, r"^weight_lr\['latent'\] must be"),
        ({"cause_lr": {"visual": 0.1}}, r"^cause_lr must give a rate for each of"),
        ({"weight_lr": {"visual": 0.1}}, r"^weight_lr must give a rate for each of"),
        ({"cause_init": True}, r"^cause_init must be a finite number, got True"),
        ({"cause_init": "0.1"}, r"^cause_init must be a finite number, got '0.1'"),
        ({"cause_init": float("inf")}, r"^cause_init must be a finite number, got inf"),
    ]
    for kw, match in cases:
        with pytest.raises(ValueError, match=match):
            MultiPredNet(SMALL_MODS, **{"latent": 3, **kw})
    net = MultiPredNet(SMALL_MODS, latent=3)
    with pytest.raises(ValueError, match=r"^input_dims must name exactly the modalities "
                       r"\['visual', 'tactile'\]; unknown \['sonar'\], missing \[\]"):
        net.initialize({"visual": 12, "tactile": 7, "sonar": 3})
    assert not net.is_initialized


def test_get_params_reports_an_integer_seed_only_and_keeps_the_arguments_as_given():
    import json

    net = MultiPredNet(SMALL_MODS, latent=3, cause_lr=SMALL_RATES_C, weight_lr=0.007,
                       seed=np.int64(7))
    params = net.get_params()
    assert params["seed"] == 7 and type(params["seed"]) is int
    assert params["cause_lr"] == SMALL_RATES_C
    assert params["weight_lr"] == {"visual": 0.007, "tactile": 0.007, "latent": 0.007}
    assert net.cause_lr == SMALL_RATES_C and net.weight_lr == 0.007  # the arguments as given
    assert MultiPredNet(SMALL_MODS, random_state=5).get_params()["seed"] == 5
    for seed in (None, np.random.default_rng(1)):
        params = MultiPredNet(SMALL_MODS, latent=3, seed=seed).get_params()
        assert params["seed"] is None
        json.dumps(params)


def glorot_oracle(seed, mods, latent, dims, dtype):
    """Glorot-uniform draws in the documented order: modalities in order, layers input side
    first, then one latent matrix per modality; drawn in float64, then cast."""
    rng = np.random.default_rng(seed)

    def draw(n, nb):
        r = np.sqrt(6.0 / (n + nb))
        return rng.uniform(-r, r, size=(n, nb)).astype(dtype)

    W = {m: [draw(n, nb) for n, nb in zip(s, [dims[m]] + s[:-1])] for m, s in mods.items()}
    Wz = {m: draw(latent, s[-1]) for m, s in mods.items()}
    return W, Wz


def assert_weights_equal(net, W, Wz, dtype):
    for m in W:
        assert len(net.weights[m]) == len(W[m])
        for A, B in zip(net.weights[m], W[m]):
            assert A.dtype == dtype and np.array_equal(A, B)
        assert net.latent_weights[m].dtype == dtype
        assert np.array_equal(net.latent_weights[m], Wz[m])


def test_initialize_draws_glorot_weights_in_order_cast_and_restarted_by_an_integer_seed():
    mods = {"visual": [9, 5, 3], "tactile": [6]}
    dims = {"visual": 12, "tactile": 7}
    W, Wz = glorot_oracle(7, mods, 4, dims, np.float32)
    net = MultiPredNet(mods, latent=4, cause_lr=SMALL_RATES_C, weight_lr=SMALL_RATES_W, seed=7,
                       backend="numpy")
    assert_weights_equal(net.initialize(dims), W, Wz, np.float32)
    net.fit(small_data(), epochs=1, inference_steps=2, progress=False)  # draws a shuffle
    assert len(net.history_) == 1
    net.initialize(dims)  # the integer seed restarts the generator: the same start
    assert_weights_equal(net, W, Wz, np.float32)
    assert net.history_ == [] and net.input_dims_ == dims
    # a Generator is not restarted: the second start continues its stream
    gen = MultiPredNet(mods, latent=4, seed=np.random.default_rng(7), dtype="float64")
    W64, Wz64 = glorot_oracle(7, mods, 4, dims, np.float64)
    assert_weights_equal(gen.initialize(dims), W64, Wz64, np.float64)
    assert not np.array_equal(gen.initialize(dims).weights["visual"][0], W64["visual"][0])


def small_net(**settings):
    kw = {"latent": 3, "cause_lr": SMALL_RATES_C, "weight_lr": SMALL_RATES_W, "seed": 4,
          "dtype": "float64", "backend": "numpy", **settings}
    return MultiPredNet(SMALL_MODS, **kw)


def assert_same_state(net, ref):
    for m in SMALL_MODS:
        for W, V in zip(net.weights[m], ref.weights[m]):
            assert np.array_equal(W, V)
        assert np.array_equal(net.latent_weights[m], ref.latent_weights[m])
        for c, d in zip(net._train.c[m], ref._train.c[m]):
            assert np.array_equal(c, d)
    assert np.array_equal(net._train.z, ref._train.z)
    assert net.history_ == ref.history_
    assert net._rng.bit_generator.state == ref._rng.bit_generator.state


def test_divergence_in_a_later_epoch_names_it_and_restores_the_model_before_it():
    import warnings

    from multipred.pcn.model import TrainingDivergedError

    X = small_data()
    fit = {"batch_size": 5, "inference_steps": 1, "progress": False}
    net = small_net().fit(X, epochs=2, **fit)
    ref = small_net().fit(X, epochs=2, **fit)
    huge = {"visual": X["visual"], "tactile": X["tactile"] * 1e200}  # finite; its square is not
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TrainingDivergedError) as err:
            net.fit(huge, epochs=2, **fit)
    assert str(err.value) == (
        "training diverged in epoch 3: the energy of modality 'tactile' (layer 0) became "
        "non-finite; lower cause_lr['tactile'] (now 0.03) or weight_lr['tactile'] (now 0.01). "
        "The model was restored to its state before epoch 3.")
    assert_same_state(net, ref)


@pytest.mark.parametrize("settings, cause_init, message", [
    # the weights of a module layer after the weight update (_check_weights_finite); with relu,
    # the columns whose units are off for every sample keep their finite weights
    ({"weight_lr": {**SMALL_RATES_W, "tactile": 1e308}, "activation": "relu"}, 10.0,
     ("the energy of modality 'tactile' (weights of layer 0) became non-finite; lower "
      "cause_lr['tactile'] (now 0.03) or weight_lr['tactile'] (now 1e+308)")),
    # the latent weights after the weight update (_check_weights_finite), also only some
    ({"weight_lr": {**SMALL_RATES_W, "latent": 1e308}, "activation": "relu"}, 10.0,
     ("the latent -> 'visual' prediction error became non-finite; lower cause_lr['latent'] "
      "(now 0.02), weight_lr['latent'] (now 1e+308) or cause_lr['visual'] (now 0.01)")),
    # the latent -> top errors after inference, every module layer still finite (_check_finite)
    ({"cause_lr": {**SMALL_RATES_C, "latent": 1e300}}, 0.1,
     ("the latent -> 'visual' prediction error became non-finite; lower cause_lr['latent'] "
      "(now 1e+300), weight_lr['latent'] (now 0.005) or cause_lr['visual'] (now 0.01)")),
], ids=["module-weights", "latent-weights", "latent-errors"])
def test_divergence_of_weights_and_latent_errors_names_its_rates(settings, cause_init, message):
    import warnings

    from multipred.pcn.model import TrainingDivergedError

    X = small_data()
    net = small_net(cause_init=cause_init, **settings)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TrainingDivergedError) as err:
            net.fit(X, epochs=2, batch_size=12, inference_steps=1, progress=False)
    assert str(err.value) == (f"training diverged in epoch 1: {message}. "
                              "The model was restored to its state before epoch 1.")
    ref = small_net(cause_init=cause_init, **settings).initialize({"visual": 12, "tactile": 7})
    ref._train = net._train  # checked against cause_init below
    assert_same_state(net, ref)
    assert np.all(net._train.z == cause_init)
    assert all(np.all(c == cause_init) for m in SMALL_MODS for c in net._train.c[m])


@pytest.mark.parametrize("dtype, big", [("float32", 2e38), ("float64", 1e308)])
def test_finite_weights_whose_sum_overflows_are_not_divergence(dtype, big):
    """Relu, causes starting at 0: nothing moves, so finite weights whose sum is not finite
    (in float32, or even in float64) stay as they are and every error is the input itself."""
    import warnings

    X = small_data()
    net = small_net(dtype=dtype, activation="relu", cause_init=0.0)
    net.initialize({"visual": 12, "tactile": 7})
    net.weights["visual"][0][...] = big
    net.latent_weights["tactile"][...] = big
    before = [W.copy() for W in net.weights["visual"]] + [net.latent_weights["tactile"].copy()]
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        net.fit(X, epochs=1, batch_size=12, inference_steps=2, progress=False)
    after = net.weights["visual"] + [net.latent_weights["tactile"]]
    assert all(np.array_equal(W, V) for W, V in zip(after, before))
    xd = {m: a.astype(dtype).astype(np.float64) for m, a in X.items()}
    expect = sum(float(np.sum(a ** 2)) for a in xd.values()) / 12
    assert net.history_[0]["energy"] == pytest.approx(expect, rel=1e-12)
