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


# --- mutation survivors: the training loop (MultiPredNet.fit, _fit_epochs, _record_epoch, _snapshot)
# A float64 model whose settings no default shares (a rate per modality and for the latent
# layer, leak 0.35, cause_init 0.23) on 7 samples in minibatches of 3, 3 and 1.
LOOP_MODS = {"visual": [5, 4], "tactile": [4, 3]}
LOOP_C = {"visual": 0.02, "tactile": 0.05, "latent": 0.03}
LOOP_W = {"visual": 0.01, "tactile": 0.02, "latent": 0.015}
LOOP_LEAK, LOOP_INIT = 0.35, 0.23


def _loop_data(n=7, seed=4):
    rng = np.random.default_rng(seed)
    return {"visual": rng.uniform(0, 1, (n, 6)), "tactile": rng.uniform(0, 1, (n, 5))}


def _loop_net(**kw):
    args = {"latent": 2, "cause_lr": LOOP_C, "weight_lr": LOOP_W, "cause_init": LOOP_INIT,
            "leak": LOOP_LEAK, "dtype": "float64", "seed": 6}
    return MultiPredNet(LOOP_MODS, **{**args, **kw})


def _weights_of(net):
    return ({m: [w.copy() for w in ws] for m, ws in net.weights.items()},
            {m: w.copy() for m, w in net.latent_weights.items()})


def _loop_oracle(X, W, Wz, epochs, batch, steps, C=None, Z=None):
    """The training loop in float64, minibatches in sample order (no shuffle).

    Per modality, error k compares target ``T_k`` (the input, then each layer's causes) with
    ``f(S_k @ M_k)`` (``S``: each layer's causes, then the latent causes; ``M``: the layers'
    weights, then the latent weights). Returns the weights, the training causes and, per epoch,
    the summed squared errors of every error k (measured before each weight update).
    """
    W = {m: [w.copy() for w in ws] for m, ws in W.items()}
    Wz = {m: w.copy() for m, w in Wz.items()}
    n = len(next(iter(X.values())))
    if C is None:
        C = {m: [np.full((n, w.shape[0]), LOOP_INIT) for w in ws] for m, ws in W.items()}
        Z = np.full((n, next(iter(Wz.values())).shape[0]), LOOP_INIT)
    C = {m: [c.copy() for c in cs] for m, cs in C.items()}
    Z = Z.copy()
    sums = []

    def errors(x, c, z):
        out = {}
        for m in W:
            T = [x[m]] + c[m]
            S = c[m] + [z]
            M = W[m] + [Wz[m]]
            out[m] = []
            for t, s, w in zip(T, S, M):
                a = s @ w
                out[m].append((t - np.where(a > 0, a, LOOP_LEAK * a),
                               np.where(a > 0, 1.0, LOOP_LEAK)))
        return out

    for _ in range(epochs):
        epoch = {m: np.zeros(len(W[m]) + 1) for m in W}
        for b0 in range(0, n, batch):
            rows = np.arange(b0, min(n, b0 + batch))
            x = {m: X[m][rows] for m in X}
            c = {m: [cs[rows] for cs in C[m]] for m in W}
            z = Z[rows]
            for _ in range(steps):
                e = errors(x, c, z)
                gz = 0.0
                for m in W:
                    L = len(W[m])
                    M = W[m] + [Wz[m]]
                    g = [-2 * (e[m][k][0] * e[m][k][1]) @ M[k].T + 2 * e[m][k + 1][0]
                         for k in range(L)]
                    gz = gz - 2 * (e[m][L][0] * e[m][L][1]) @ Wz[m].T
                    c[m] = [cl - LOOP_C[m] * gl for cl, gl in zip(c[m], g)]
                z = z - LOOP_C["latent"] * gz
            e = errors(x, c, z)
            for m in W:
                S = c[m] + [z]
                for k, (err, slope) in enumerate(e[m]):
                    epoch[m][k] += np.sum(err ** 2)
                    G = -2 * S[k].T @ (err * slope)
                    if k < len(W[m]):
                        W[m][k] = W[m][k] - LOOP_W[m] * G
                    else:
                        Wz[m] = Wz[m] - LOOP_W["latent"] * G
                for cs, cl in zip(C[m], c[m]):
                    cs[rows] = cl
            Z[rows] = z
        sums.append(epoch)
    return W, Wz, C, Z, sums


def _close(a, b):
    return np.max(np.abs(a - b)) <= 1e-9 * max(np.max(np.abs(b)), 1e-300)


def test_history_holds_each_epochs_energy_and_per_layer_mse_against_an_oracle():
    X = _loop_data()
    net = _loop_net()
    net.initialize({m: a.shape[1] for m, a in X.items()})
    W0, Wz0 = _weights_of(net)
    net.fit(X, epochs=2, batch_size=3, inference_steps=4, shuffle=False, progress=False)
    W, Wz, C, Z, sums = _loop_oracle(X, W0, Wz0, epochs=2, batch=3, steps=4)
    assert _close(net._train.z, Z)  # the training itself follows the oracle
    for m in LOOP_MODS:
        assert all(_close(a, b) for a, b in zip(net.weights[m], W[m]))
        assert all(_close(a, b) for a, b in zip(net._train.c[m], C[m]))
        assert _close(net.latent_weights[m], Wz[m])
    widths = {"visual": [6, 5, 4], "tactile": [5, 4, 3]}  # input, layer 0's causes, top
    assert [h["epoch"] for h in net.history_] == [1, 2]
    for h, s in zip(net.history_, sums):
        assert set(h) == {"epoch", "energy", "mse"} and list(h["mse"]) == list(LOOP_MODS)
        energy = sum(s[m].sum() for m in LOOP_MODS) / 7
        assert abs(h["energy"] - energy) <= 1e-9 * energy
        for m in LOOP_MODS:
            mse = s[m] / (7 * np.array(widths[m]))
            assert len(h["mse"][m]) == 3 and _close(np.array(h["mse"][m]), mse)
            assert all(type(v) is float for v in h["mse"][m])
    assert type(net.history_[0]["energy"]) is float
    # every error contributes, and the numbers of the two epochs differ
    assert all(np.all(s[m] > 0) for s in sums for m in LOOP_MODS)
    assert net.history_[0]["energy"] != net.history_[1]["energy"]


def test_training_causes_restart_when_asked_or_when_the_sample_count_changes(caplog):
    import logging

    X = _loop_data()
    net = _loop_net()
    kw = {"batch_size": 3, "inference_steps": 3, "shuffle": False, "progress": False}
    net.fit(X, epochs=2, **kw)
    with caplog.at_level(logging.INFO, logger="multipred.pcn.model"):
        # same samples, continued: the causes carry on from where the last fit left them
        W0, Wz0 = _weights_of(net)
        C0 = {m: [c.copy() for c in cs] for m, cs in net._train.c.items()}
        Z0 = net._train.z.copy()
        assert not np.allclose(Z0, LOOP_INIT)
        net.fit(X, epochs=1, **kw)
        W, Wz, C, Z, _ = _loop_oracle(X, W0, Wz0, 1, 3, 3, C0, Z0)
        assert _close(net._train.z, Z)
        for m in LOOP_MODS:
            assert all(_close(a, b) for a, b in zip(net._train.c[m], C[m]))
        # asked to restart: every cause starts again at cause_init, the weights carry on
        W0, Wz0 = _weights_of(net)
        net.fit(X, epochs=1, reset_causes=True, **kw)
        W, Wz, C, Z, _ = _loop_oracle(X, W0, Wz0, 1, 3, 3)
        assert _close(net._train.z, Z)
        for m in LOOP_MODS:
            assert all(_close(a, b) for a, b in zip(net._train.c[m], C[m]))
            assert _close(net.latent_weights[m], Wz[m])
        assert not caplog.records  # a restart that was asked for is not reported
        # fewer samples: the causes restart at cause_init, and the log says why
        X5 = {m: a[:5] for m, a in X.items()}
        W0, Wz0 = _weights_of(net)
        net.fit(X5, epochs=1, **kw)
        W, Wz, C, Z, _ = _loop_oracle(X5, W0, Wz0, 1, 3, 3)
        assert net._train.z.shape == (5, 2) and _close(net._train.z, Z)
        for m in LOOP_MODS:
            assert all(_close(a, b) for a, b in zip(net.weights[m], W[m]))
    assert [r.getMessage() for r in caplog.records] == [
        "fit: 5 samples instead of 7; training causes restart at 0.23"]
    assert caplog.records[0].levelno == logging.INFO


def test_fit_defaults_are_the_documented_ones():
    """Minibatches of 10 with 20 inference steps, reshuffled every epoch, for 200 epochs: on 11
    samples each of the first three changes the result (10 + 1 rows, not 11; a fresh order)."""
    X = {m: a[:, :3] for m, a in _loop_data(n=11).items()}
    mods = {"visual": [2], "tactile": [2]}

    def net():
        return MultiPredNet(mods, latent=2, cause_lr=LOOP_C, weight_lr=LOOP_W, seed=2,
                            dtype="float64")

    by_default = net().fit(X, epochs=1)
    spelled = net().fit(X, epochs=1, batch_size=10, inference_steps=20, shuffle=True,
                        progress=False)
    assert by_default.history_ == spelled.history_
    assert np.array_equal(by_default._train.z, spelled._train.z)
    for m in mods:
        assert np.array_equal(by_default.latent_weights[m], spelled.latent_weights[m])
    assert len(net().fit({m: a[:1] for m, a in X.items()}).history_) == 200


def test_fit_refuses_bad_counts_and_incomplete_data_by_their_names():
    X = _loop_data(n=3)
    for kw in ("epochs", "batch_size", "inference_steps"):
        for bad in (0, 2.0):
            with pytest.raises(ValueError, match=f"^{kw} must be an integer >= 1, got {bad}"):
                _loop_net().fit(X, progress=False, **{kw: bad})
    fresh, fitted = _loop_net(), _loop_net().fit(X, epochs=1, progress=False)
    for net in (fresh, fitted):  # a new model refuses like a fitted one: by the argument
        with pytest.raises(ValueError, match=r"^data is missing modality\(ies\) \['tactile'\]"):
            net.fit({"visual": X["visual"]}, epochs=1, progress=False)
        with pytest.raises(ValueError, match=r"^data has unknown modality name\(s\) \['audio'\]"):
            net.fit({**X, "audio": X["visual"]}, epochs=1, progress=False)
    assert not fresh.is_initialized and len(fitted.history_) == 1


def test_fit_computes_in_the_models_dtype_whatever_the_datas():
    """float64 data for a float32 model trains exactly as the same data cast to float32, on a
    new model and when training continues."""
    X64 = _loop_data()
    X32 = {m: a.astype(np.float32) for m, a in X64.items()}
    runs = []
    for X in (X64, X32):
        net = _loop_net(dtype="float32")
        net.fit(X, epochs=1, batch_size=3, inference_steps=3, progress=False)
        first = _weights_of(net)
        net.fit(X, epochs=1, batch_size=3, inference_steps=3, progress=False)
        runs.append((first, _weights_of(net), net._train.z.copy()))
    (a_first, a_then, a_z), (b_first, b_then, b_z) = runs
    assert a_z.dtype == np.float32 and np.array_equal(a_z, b_z)
    for a, b in ((a_first, b_first), (a_then, b_then)):
        for m in LOOP_MODS:
            assert np.array_equal(a[1][m], b[1][m])
            assert all(np.array_equal(u, v) and u.dtype == np.float32
                       for u, v in zip(a[0][m], b[0][m]))


def test_the_progress_bar_names_the_fit_counts_epochs_and_shows_the_energy(monkeypatch,
                                                                           capsys):
    monkeypatch.delenv("MULTIPRED_NO_PROGRESS", raising=False)
    X = _loop_data(n=3)
    net = _loop_net().fit(X, epochs=2, inference_steps=2)  # progress by default
    err = capsys.readouterr().err
    assert err.count("MultiPredNet fit: ") >= 2 and "/2 [" in err
    assert "epoch/s" in err or "s/epoch" in err  # the rate, counted in epochs
    for h in net.history_:  # the postfix after every epoch
        assert f"energy={h['energy']:.4g}" in err
    _loop_net().fit(X, epochs=2, inference_steps=2, progress=False)
    assert capsys.readouterr().err == ""


def test_fit_runs_on_the_models_thread_count(monkeypatch):
    import numba

    from multipred.pcn.engine import Engine

    seen = []
    original = Engine.train_minibatch

    def counting(self, *args):
        seen.append(numba.get_num_threads())
        return original(self, *args)

    monkeypatch.setattr(Engine, "train_minibatch", counting)
    before = numba.get_num_threads()
    _loop_net(n_threads=1).fit(_loop_data(n=3), epochs=1, inference_steps=1, progress=False)
    # (without the JIT there are no threads to set; on one core 1 is also the default)
    assert seen == [before if numba.config.DISABLE_JIT else 1]
    assert numba.get_num_threads() == before
    if numba.config.NUMBA_NUM_THREADS > 1 and not numba.config.DISABLE_JIT:
        assert before > 1  # the machine's setting stays outside the fit


def test_diverging_training_raises_without_numpy_warnings():
    import warnings

    from multipred.pcn import TrainingDivergedError

    X = _loop_data(n=6)
    for backend in ("numba", "numpy"):  # the products overflow, then give inf - inf
        net = _loop_net(cause_lr=100.0, backend=backend)
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            with pytest.raises(TrainingDivergedError, match=r"^training diverged in epoch 1: "
                               r"the energy of modality 'visual' \(layer 0\)"):
                net.fit(X, epochs=2, batch_size=3, inference_steps=30, progress=False)
        assert net.history_ == []


def test_weights_that_overflow_in_an_epochs_last_update_undo_the_epoch():
    """One minibatch per epoch: its errors are finite, the weight update is not; the model
    goes back to its state before the epoch (weights, training causes, history)."""
    from multipred.pcn import TrainingDivergedError

    X = _loop_data()
    net = _loop_net(weight_lr={**LOOP_W, "visual": 1e308})
    net.initialize({m: a.shape[1] for m, a in X.items()})
    W0, Wz0 = _weights_of(net)
    with pytest.raises(TrainingDivergedError, match=r"^training diverged in epoch 1: the "
                       r"energy of modality 'visual' \(weights of layer 0\) became non-finite; "
                       r"lower cause_lr\['visual'\] \(now 0.02\) or weight_lr\['visual'\]"):
        net.fit(X, epochs=1, batch_size=7, inference_steps=2, progress=False)
    assert net.history_ == [] and np.all(net._train.z == LOOP_INIT)
    for m in LOOP_MODS:
        assert all(np.array_equal(a, b) for a, b in zip(net.weights[m], W0[m]))
        assert np.array_equal(net.latent_weights[m], Wz0[m])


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
