"""Numbers a user sees from a trained MultiPredNet, against independent float64 NumPy evaluations.

Every model here uses settings no default shares: a different cause learning rate for every
modality and for the latent layer, a non-default leak and a non-default ``cause_init``, so a
value read from the wrong place (one modality's rate for all, the default slope, 0.1 as the
start) gives a different number. Covered: the generative path of ``decode`` / ``reconstruct``
(nonlinear and linear), ``transform``, ``energy``, :class:`OnlineLocaliser`, the exported file's
header and :mod:`multipred.runtime` stepping that file.
"""

import numpy as np
import pytest

from multipred import MultiPredNet
from multipred.export import export_model
from multipred.online import OnlineLocaliser
from multipred.runtime import load, read_spec

SIZES = {"visual": [6, 4], "tactile": [5, 3]}
DIMS = {"visual": 9, "tactile": 7}
K = 3
CAUSE_LR = {"visual": 3e-3, "tactile": 9e-3, "latent": 6e-3}
LEAK = 0.35
INIT = 0.23
STEPS = 30


def _f(a, slope):
    return np.where(a > 0, a, slope * a)


def _df(a, slope):
    return np.where(a > 0, 1.0, slope)


def _inputs(n, seed):
    rng = np.random.default_rng(seed)
    return {m: rng.random((n, d)).astype(np.float32) for m, d in DIMS.items()}


def _model(activation="leaky_relu", dtype="float32", seed=3):
    net = MultiPredNet(SIZES, latent=K, cause_lr=CAUSE_LR, weight_lr=1e-3, cause_init=INIT,
                       activation=activation, leak=LEAK, dtype=dtype, seed=seed)
    net.initialize(DIMS)
    rng = np.random.default_rng(seed + 100)
    # weights with negative pre-activations somewhere in every layer (the slope matters)
    for m in SIZES:
        net.weights[m] = [rng.uniform(-0.6, 0.6, w.shape).astype(dtype) for w in net.weights[m]]
        net.latent_weights[m] = rng.uniform(-0.8, 0.8, net.latent_weights[m].shape).astype(dtype)
    return net


def _weights64(net):
    W = {m: [np.asarray(w, np.float64) for w in net.weights[m]] for m in SIZES}
    Wz = {m: np.asarray(net.latent_weights[m], np.float64) for m in SIZES}
    return W, Wz


def _oracle_decode(W, Wz, z, slope, linear=False):
    """``f(...f(f(z Wz) W_{L-1})... W_0)`` written out layer by layer (identity when linear)."""
    out = {}
    for m, sizes in SIZES.items():
        h = np.asarray(z, np.float64) @ Wz[m]
        h = h if linear else _f(h, slope)
        for i in range(len(sizes) - 1, -1, -1):
            h = h @ W[m][i]
            h = h if linear else _f(h, slope)
        out[m] = h
    return out


def _oracle_infer(W, Wz, x, present, steps, lr, slope, init):
    """``steps`` synchronous cause updates of one sample (REFERENCE section 1), float64."""
    c = {m: [np.full(s, init) for s in SIZES[m]] for m in SIZES}
    z = np.full(K, init)
    for _ in range(steps):
        gc = {m: [] for m in SIZES}
        gz = np.zeros(K)
        for m, sizes in SIZES.items():
            xm = np.asarray(x[m], np.float64) if m in present else np.zeros(DIMS[m])
            for i in range(len(sizes)):
                t = xm if i == 0 else c[m][i - 1]
                a = c[m][i] @ W[m][i]
                up = -2 * ((t - _f(a, slope)) * _df(a, slope)) @ W[m][i].T
                above = _f(c[m][i + 1] @ W[m][i + 1], slope) if i + 1 < len(sizes) \
                    else _f(z @ Wz[m], slope)
                gc[m].append(up + 2 * (c[m][i] - above))
            if m in present:
                a = z @ Wz[m]
                gz += -2 * ((c[m][-1] - _f(a, slope)) * _df(a, slope)) @ Wz[m].T
        c = {m: [c[m][i] - lr[m] * gc[m][i] for i in range(len(SIZES[m]))] for m in SIZES}
        z = z - lr["latent"] * gz
    return z, c


def _oracle_energy(W, Wz, x, c, z, slope, present=None):
    present = list(SIZES) if present is None else present
    total = 0.0
    for m in present:
        for i in range(len(SIZES[m])):
            t = np.asarray(x[m], np.float64) if i == 0 else c[m][i - 1]
            total += float(np.sum((t - _f(c[m][i] @ W[m][i], slope)) ** 2))
        total += float(np.sum((c[m][-1] - _f(z @ Wz[m], slope)) ** 2))
    return total


# ---------------------------------------------------------------------- decode / reconstruct
@pytest.mark.parametrize("activation, slope", [("leaky_relu", LEAK), ("relu", 0.0)])
@pytest.mark.parametrize("linear", [False, True])
def test_decode_is_the_generative_path(activation, slope, linear):
    net = _model(activation, dtype="float64")
    W, Wz = _weights64(net)
    Z = np.random.default_rng(5).normal(size=(6, K))
    got = net.decode(Z, linear=linear)
    want = _oracle_decode(W, Wz, Z, slope, linear=linear)
    for m in SIZES:
        np.testing.assert_allclose(got[m], want[m], rtol=1e-12, atol=1e-12)
    if not linear:  # the slope is visible: the same weights with a relu give other numbers
        other = _oracle_decode(W, Wz, Z, 0.2 if slope else LEAK)
        assert not np.allclose(got["visual"], other["visual"], atol=1e-6)


def test_reconstruct_decodes_the_inferred_latent():
    net = _model(dtype="float64")
    W, Wz = _weights64(net)
    x = _inputs(2, 1)
    for present in (("visual", "tactile"), ("tactile",)):
        sub = {m: x[m] for m in present}
        rec = net.reconstruct(sub, max_iter=STEPS, tol=0)
        for j in range(2):
            z, _ = _oracle_infer(W, Wz, {m: x[m][j] for m in SIZES}, present, STEPS, CAUSE_LR,
                                 LEAK, INIT)
            want = _oracle_decode(W, Wz, z[None], LEAK)
            for m in SIZES:
                np.testing.assert_allclose(rec[m][j], want[m][0], rtol=1e-9, atol=1e-11)


# ---------------------------------------------------------------------- inference and energy
@pytest.mark.parametrize("present", [("visual", "tactile"), ("visual",), ("tactile",)])
def test_transform_uses_every_rate_the_slope_and_the_start(present):
    net = _model(dtype="float64")
    W, Wz = _weights64(net)
    x = _inputs(3, 2)
    res = net.infer({m: x[m] for m in present}, max_iter=STEPS, tol=0)
    for j in range(3):
        z, c = _oracle_infer(W, Wz, {m: x[m][j] for m in SIZES}, present, STEPS, CAUSE_LR,
                             LEAK, INIT)
        np.testing.assert_allclose(res["latent"][j], z, rtol=1e-10, atol=1e-12)
        for m, sizes in SIZES.items():
            for i in range(len(sizes)):
                np.testing.assert_allclose(res["causes"][m][i][j], c[m][i], rtol=1e-10,
                                           atol=1e-12)


def test_energy_at_the_start_and_at_given_causes():
    net = _model(dtype="float64")
    W, Wz = _weights64(net)
    x = _inputs(2, 4)
    c0 = {m: [np.full((2, s), INIT) for s in SIZES[m]] for m in SIZES}
    z0 = np.full((2, K), INIT)
    want0 = sum(_oracle_energy(W, Wz, {m: x[m][j] for m in SIZES},
                               {m: [a[j] for a in c0[m]] for m in SIZES}, z0[j], LEAK)
                for j in range(2))
    assert net.energy(x) == pytest.approx(want0, rel=1e-10)
    res = net.infer(x, max_iter=7, tol=0)
    want = sum(_oracle_energy(W, Wz, {m: x[m][j] for m in SIZES},
                              {m: [a[j] for a in res["causes"][m]] for m in SIZES},
                              res["latent"][j], LEAK) for j in range(2))
    assert net.energy(x, causes=res) == pytest.approx(want, rel=1e-10)


# ---------------------------------------------------------------------- online and runtime
def _check_step(r, W, Wz, x, present, atol):
    z, _ = _oracle_infer(W, Wz, x, present, STEPS, CAUSE_LR, LEAK, INIT)
    assert r.n_iter == STEPS and r.start == "cause_init"
    np.testing.assert_allclose(r.z, z, rtol=1e-4, atol=atol)


@pytest.mark.parametrize("present", [("visual", "tactile"), ("visual",), ("tactile",)])
def test_online_localiser_steps_match_the_oracle(present):
    net = _model()
    W, Wz = _weights64(net)
    loc = OnlineLocaliser(net, warm_start=False, amortised=False, max_iter=STEPS, tol=0)
    x = {m: a[0] for m, a in _inputs(1, 6).items()}
    _check_step(loc.step({m: x[m] for m in present}), W, Wz, x, present, 2e-5)


def test_exported_header_holds_the_models_settings(tmp_path):
    net = _model()
    spec = read_spec(export_model(net, tmp_path / "m.npz", dtype="float32"))
    assert spec["cause_lr"] == pytest.approx(CAUSE_LR)
    assert spec["slope"] == pytest.approx(LEAK) and spec["cause_init"] == pytest.approx(INIT)
    assert spec["modalities"] == SIZES and spec["input_dims"] == DIMS and spec["latent"] == K
    assert spec["criteria"] == {"visual": [1e-3, 1e-3, 1e-3], "tactile": [1e-4, 2e-3, 3e-3]}
    for m in SIZES:
        np.testing.assert_array_equal(spec["latent_weights"][m], net.latent_weights[m])
        for a, b in zip(spec["weights"][m], net.weights[m]):
            np.testing.assert_array_equal(a, b)
    relu = MultiPredNet(SIZES, latent=K, activation="relu", leak=LEAK).initialize(DIMS)
    assert read_spec(export_model(relu, tmp_path / "r.npz"))["slope"] == 0.0


def test_load_for_export_reads_a_folder_or_a_file(tmp_path):
    import json

    from multipred.data import Preprocessor
    from multipred.export import load_for_export

    net = _model()
    pre = Preprocessor().fit(_raw_suite(10, 3))
    folder = tmp_path / "trained"
    folder.mkdir()
    with pytest.raises(FileNotFoundError, match="no model.npz in this folder"):
        load_for_export(folder)
    net.save(folder / "model.npz")
    got, none = load_for_export(folder)
    assert none is None and got.cause_init == INIT
    (folder / "preprocessor.json").write_text(json.dumps(pre.to_dict()))
    got, got_pre = load_for_export(folder)
    assert got_pre.to_dict() == pre.to_dict()
    np.testing.assert_array_equal(got.latent_weights["tactile"], net.latent_weights["tactile"])
    got, none = load_for_export(folder / "model.npz")
    assert none is None and got.get_params()["cause_lr"] == CAUSE_LR


@pytest.mark.parametrize("present", [("visual", "tactile"), ("visual",), ("tactile",)])
def test_runtime_steps_on_an_export_match_the_oracle(tmp_path, present):
    net = _model()
    W, Wz = _weights64(net)
    loc = load(export_model(net, tmp_path / "m.npz", dtype="float32"), warm_start=False,
               amortised=False, max_iter=STEPS, tol=0)
    x = {m: a[0] for m, a in _inputs(1, 6).items()}
    _check_step(loc.step({m: x[m] for m in present}), W, Wz, x, present, 2e-5)


def test_runtime_and_package_stop_on_the_same_criteria(tmp_path):
    net = _model()
    x = net.decode(np.full((1, K), 0.5, np.float32))  # inputs the model can explain
    ref = net.infer(x, max_iter=4000)  # tol="reference": the authors' per-layer criteria
    assert ref["converged"][0] and 100 < ref["n_iter"][0] < 4000
    loc = load(export_model(net, tmp_path / "m.npz", dtype="float32"), warm_start=False,
               amortised=False, max_iter=4000)
    r = loc.step({m: a[0] for m, a in x.items()})
    assert r.converged and abs(r.n_iter - int(ref["n_iter"][0])) <= 1
    np.testing.assert_allclose(r.z, ref["latent"][0], rtol=1e-4, atol=1e-5)
    online = OnlineLocaliser(net, warm_start=False, amortised=False, max_iter=4000)
    r = online.step({m: a[0] for m, a in x.items()})
    assert r.converged and r.n_iter == int(ref["n_iter"][0])
    short = OnlineLocaliser(net, warm_start=False, amortised=False, max_iter=50).step(
        {m: a[0] for m, a in x.items()})
    assert not short.converged and short.n_iter == 50


def _raw_suite(n, seed):
    from multipred.data import Dataset

    rng = np.random.default_rng(seed)
    img = rng.integers(0, 256, (n, 1, 3, 3)).astype(np.uint8)  # 9 visual inputs
    return Dataset(img, rng.normal(size=(n, 72)) * [1.0] * 71 + [0.0], rng.normal(size=(n, 3)))


@pytest.mark.parametrize("make", ["online", "runtime"])
def test_raw_steps_use_the_stored_preprocessing(tmp_path, make):
    from multipred.data import Preprocessor

    train, test = _raw_suite(20, 0), _raw_suite(3, 1)
    pre = Preprocessor().fit(train)
    net = MultiPredNet({"visual": [4], "tactile": [5]}, latent=K, cause_lr=CAUSE_LR,
                       cause_init=INIT, leak=LEAK).initialize({"visual": 9, "tactile": 72})
    kw = {"warm_start": False, "amortised": False, "max_iter": 10, "tol": 0}
    loc = OnlineLocaliser(net, preprocessor=pre, **kw) if make == "online" else load(
        export_model(net, tmp_path / "m.npz", preprocessor=pre, dtype="float32"), **kw)
    X = pre.transform(test)
    for i in range(3):
        raw = loc.step({"visual": test.visual[i], "tactile": test.tactile[i]}, raw=True)
        ready = loc.step({m: X[m][i] for m in X})
        np.testing.assert_allclose(raw.z, ready.z, rtol=1e-5, atol=1e-6)
    x = loc.preprocess({"tactile": test.tactile[0]})["tactile"]
    np.testing.assert_allclose(x, X["tactile"][0], rtol=1e-5, atol=1e-6)


def test_replay_keeps_the_poses_with_the_view_cells():
    from multipred.online import replay

    net = _model()
    X = _inputs(6, 11)
    poses = np.random.default_rng(12).normal(size=(6, 3))
    loc = OnlineLocaliser(net, threshold=1e-14, warm_start=False, amortised=False, max_iter=5,
                          tol=0)
    steps = replay(loc, X, poses)
    res = loc.result()
    assert len(steps) == 6 and res.n_cells >= 2
    np.testing.assert_array_equal(res.cell_poses, poses[res.cell_samples])
    np.testing.assert_array_equal(res.poses, poses)
    assert [r.cell for r in steps] == list(res.cell)


@pytest.mark.parametrize("make", ["online", "runtime"])
def test_start_energies_use_the_slope_and_the_present_modalities(tmp_path, make):
    net = _model()
    W, Wz = _weights64(net)
    loc = OnlineLocaliser(net, warm_start=True, amortised=False, max_iter=3, tol=0) \
        if make == "online" else load(export_model(net, tmp_path / "m.npz", dtype="float32"),
                                      amortised=False, max_iter=3, tol=0)
    rng = np.random.default_rng(9)
    x = {m: a for m, a in _inputs(1, 10).items()}
    cands = [{"latent": rng.normal(size=(1, K)).astype(np.float32),
              "causes": {m: [rng.normal(size=(1, s)).astype(np.float32) for s in SIZES[m]]
                         for m in SIZES}} for _ in range(2)]
    for present in (["visual", "tactile"], ["tactile"]):
        got = loc.energies(x, present, cands)
        want = [_oracle_energy(W, Wz, {m: x[m][0] for m in SIZES},
                               {m: [np.float64(a[0]) for a in c["causes"][m]] for m in SIZES},
                               np.float64(c["latent"][0]), LEAK, present) for c in cands]
        np.testing.assert_allclose(got, want, rtol=1e-5)


@pytest.mark.parametrize("make", ["online", "runtime"])
def test_the_start_is_the_lower_energy_candidate_and_max_iter_0_returns_it(tmp_path, make):
    net = _model()
    net.fit_amortiser(_inputs(40, 12), n_components=4, max_iter=60)
    W, Wz = _weights64(net)
    path = export_model(net, tmp_path / "m.npz", dtype="float32")

    def build(**kw):
        return OnlineLocaliser(net, **kw) if make == "online" else load(path, **kw)

    loc = build(warm_start=True, amortised=True, max_iter=6, tol=0)
    X = _inputs(4, 13)
    order = [0, 0, 1, 1, 1, 2, 3, 3, 0]  # repeats: refined warm causes beat a fresh guess
    kinds = []
    for j in order:
        x = {m: a[j] for m, a in X.items()}
        guess = loc.amortiser.predict({m: a[None] for m, a in x.items()})
        cands = {"amortised": guess} if loc._prev is None else {"amortised": guess,
                                                                 "warm": loc._prev}
        e = {k: _oracle_energy(W, Wz, x, {m: [np.float64(a[0]) for a in c["causes"][m]]
                                          for m in SIZES}, np.float64(c["latent"][0]), LEAK)
             for k, c in cands.items()}
        want = min(e, key=e.get)
        assert abs(e["amortised"] - e.get("warm", np.inf)) > 1e-6 * e[want]  # no near-tie
        kinds.append(loc.step(x).start)
        assert kinds[-1] == want
    assert set(kinds) == {"amortised", "warm"}
    zero = build(warm_start=False, amortised=True, max_iter=0)
    x = {m: a[2] for m, a in X.items()}
    r = zero.step(x)
    guess = zero.amortiser.predict({m: a[None] for m, a in x.items()})
    assert (r.n_iter, r.converged, r.start) == (0, False, "amortised")
    assert r.z.dtype == np.float32
    np.testing.assert_array_equal(r.z, guess["latent"][0])
