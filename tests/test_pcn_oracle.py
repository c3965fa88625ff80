"""MultiPredNet against an independent float64 implementation written from docs/protocol.md.

The oracle below shares no code with the package: it is the procedure of the authors written
out as plainly as possible (one equation per line, loops over samples, layers and steps).
"""

import numpy as np
import pytest

from multipred import MultiPredNet
from multipred.pcn.engine import Engine
from multipred.pcn.engine import State as _State

LEAK = 0.2


def f(a, leak=LEAK):
    return np.where(a > 0, a, leak * a)


def fprime(a, leak=LEAK):
    return np.where(a > 0, 1.0, leak)


def oracle_cause_gradients(x, c, z, W, Wz, present, leak=LEAK):
    """g_l = -2((t - f(cW)) f'(cW)) W.T + 2(c - p_above); g_z = sum over present modalities."""
    g = {}
    for m in W:
        g[m] = []
        L = len(W[m])
        for l in range(L):
            t = x[m] if l == 0 else c[m][l - 1]
            a = c[m][l] @ W[m][l]
            bottom_up = -2.0 * ((t - f(a, leak)) * fprime(a, leak)) @ W[m][l].T
            if l + 1 < L:
                p_above = f(c[m][l + 1] @ W[m][l + 1], leak)
            else:
                p_above = f(z @ Wz[m], leak)
            g[m].append(bottom_up + 2.0 * (c[m][l] - p_above))
    gz = np.zeros_like(z)
    for m in present:
        a = z @ Wz[m]
        gz += -2.0 * ((c[m][-1] - f(a, leak)) * fprime(a, leak)) @ Wz[m].T
    return g, gz


def oracle_fit(X, W, Wz, lr_c, lr_w, epochs, batch, steps, orders, init=0.1, leak=LEAK):
    """The authors' training loop; returns weights, latent weights and training causes."""
    W = {m: [w.copy() for w in ws] for m, ws in W.items()}
    Wz = {m: w.copy() for m, w in Wz.items()}
    n = next(iter(X.values())).shape[0]
    C = {m: [np.full((n, w.shape[0]), init) for w in ws] for m, ws in W.items()}
    Z = np.full((n, next(iter(Wz.values())).shape[0]), init)
    for epoch in range(epochs):
        order = orders[epoch]
        for start in range(0, n, batch):
            idx = order[start:start + batch]
            x = {m: X[m][idx] for m in X}
            c = {m: [C[m][l][idx].copy() for l in range(len(W[m]))] for m in W}
            z = Z[idx].copy()
            for _ in range(steps):
                g, gz = oracle_cause_gradients(x, c, z, W, Wz, list(W), leak)
                for m in W:  # every layer moves at once, after all gradients
                    for l in range(len(W[m])):
                        c[m][l] = c[m][l] - lr_c[m] * g[m][l]
                z = z - lr_c["latent"] * gz
            new_W = {}
            for m in W:
                new_W[m] = []
                for l in range(len(W[m])):
                    t = x[m] if l == 0 else c[m][l - 1]
                    a = c[m][l] @ W[m][l]
                    G = -2.0 * c[m][l].T @ ((t - f(a, leak)) * fprime(a, leak))
                    new_W[m].append(W[m][l] - lr_w[m] * G)
                a = z @ Wz[m]
                Gz = -2.0 * z.T @ ((c[m][-1] - f(a, leak)) * fprime(a, leak))
                Wz[m] = Wz[m] - lr_w["latent"] * Gz
            W = new_W
            for m in W:
                for l in range(len(W[m])):
                    C[m][l][idx] = c[m][l]
            Z[idx] = z
    return W, Wz, C, Z


def oracle_infer(X, W, Wz, lr_c, crit, max_iter, present, init=0.1, leak=LEAK):
    """Sample by sample, as the authors' script: errors checked before each update."""
    n = next(iter(X.values())).shape[0]
    Zs, iters = [], []
    for j in range(n):
        x = {m: (X[m][j:j + 1] if m in present else np.zeros((1, W[m][0].shape[1])))
             for m in W}
        c = {m: [np.full((1, w.shape[0]), init) for w in W[m]] for m in W}
        z = np.full((1, next(iter(Wz.values())).shape[0]), init)
        it = 1
        while True:
            mse = []  # the authors' order: module layers of every modality, then latent
            for m in W:
                for l in range(len(W[m])):
                    t = x[m] if l == 0 else c[m][l - 1]
                    e = np.mean((t - f(c[m][l] @ W[m][l], leak)) ** 2)
                    mse.append(e if m in present else -np.inf)
            for m in W:
                mse.append(np.mean((c[m][-1] - f(z @ Wz[m], leak)) ** 2))
            g, gz = oracle_cause_gradients(x, c, z, W, Wz, present, leak)
            for m in W:
                for l in range(len(W[m])):
                    c[m][l] = c[m][l] - lr_c[m] * g[m][l]
            z = z - lr_c["latent"] * gz
            if np.all(np.array(mse) < crit) or it >= max_iter:
                break
            it += 1
        Zs.append(z[0])
        iters.append(it)
    return np.array(Zs), np.array(iters)


def small_problem(seed=0, n=23, wide=False):
    """Tiny shapes; ``wide``: a visual layer large enough (37 x 150) for the Numba backend's
    fused small-batch kernels (several row blocks, an odd leftover row)."""
    rng = np.random.default_rng(seed)
    dv = 150 if wide else 12
    X = {"visual": rng.uniform(0, 1, (n, dv)), "tactile": rng.uniform(0, 1, (n, 7))}
    mods = {"visual": [37 if wide else 9, 5], "tactile": [6, 4]}
    return X, mods


RATES_C = {"visual": 0.01, "tactile": 0.03, "latent": 0.02}
RATES_W = {"visual": 0.004, "tactile": 0.01, "latent": 0.005}


def rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-300)


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("shuffle", [False, True])
@pytest.mark.parametrize("wide", [False, True])
def test_training_matches_oracle_float64(backend, shuffle, wide):
    X, mods = small_problem(wide=wide)
    net = MultiPredNet(mods, latent=3, cause_lr=RATES_C, weight_lr=RATES_W, dtype="float64",
                       seed=5, backend=backend)
    net.initialize({m: a.shape[1] for m, a in X.items()})
    if wide and backend == "numba":
        from multipred.pcn.engine import Engine
        assert Engine(net).fused(5, "visual", 0) and Engine(net).fused(3, "visual", 0)
    W0 = {m: [w.copy() for w in ws] for m, ws in net.weights.items()}
    Wz0 = {m: w.copy() for m, w in net.latent_weights.items()}
    epochs, n = 3, 23
    if shuffle:  # the model draws one permutation per epoch from its generator
        rng = np.random.default_rng()
        rng.bit_generator.state = net._rng.bit_generator.state
        orders = [rng.permutation(n) for _ in range(epochs)]
    else:
        orders = [np.arange(n)] * epochs
    net.fit(X, epochs=epochs, batch_size=5, inference_steps=4, shuffle=shuffle, progress=False)
    W, Wz, C, Z = oracle_fit(X, W0, Wz0, RATES_C, RATES_W, epochs, 5, 4, orders)
    for m in mods:
        for l in range(2):
            assert rel(net.weights[m][l], W[m][l]) < 1e-9
            assert rel(net._train.c[m][l], C[m][l]) < 1e-9
        assert rel(net.latent_weights[m], Wz[m]) < 1e-9
    assert rel(net._train.z, Z) < 1e-9
    # the weights really moved (the comparison is not trivially between initial values)
    assert rel(net.weights["visual"][0], W0["visual"][0]) > 1e-3


@pytest.mark.parametrize("backend", ["numba", "numpy"])
@pytest.mark.parametrize("present", [("visual", "tactile"), ("visual",), ("tactile",)])
@pytest.mark.parametrize("wide", [False, True])
def test_inference_matches_oracle_with_reference_criteria(backend, present, wide):
    X, mods = small_problem(1, n=9, wide=wide)
    net = MultiPredNet(mods, latent=3, cause_lr=RATES_C, weight_lr=RATES_W, dtype="float64",
                       seed=2, backend=backend)
    net.fit(X, epochs=4, batch_size=3, inference_steps=5, progress=False)
    # order: visual l0, l1, tactile l0, l1, latent->visual, latent->tactile (met mid-way)
    crit = [0.2 if wide else 0.4, 0.06 if wide else 0.12, 0.2, 0.08, 0.08, 0.08]
    tol = {"visual": crit[0:2] + [crit[4]], "tactile": crit[2:4] + [crit[5]]}
    data = {m: X[m] for m in present}
    Z, info = net.transform(data, max_iter=60, tol=tol, return_info=True, batch_size=4)
    Zo, it = oracle_infer(X, net.weights, net.latent_weights, RATES_C, crit, 60, present)
    assert np.array_equal(info["n_iter"], it)
    assert rel(Z, Zo) < 1e-9
    # the criteria were really exercised: samples stop at different iterations, early
    assert it.min() < 60 and len(set(it.tolist())) > 1


def test_tol_semantics():
    X, mods = small_problem(2, n=6)
    net = MultiPredNet(mods, latent=3, cause_lr=RATES_C, weight_lr=RATES_W, dtype="float64")
    net.fit(X, epochs=2, batch_size=3, inference_steps=3, progress=False)
    # tol=0 never stops early
    _, info = net.transform(X, max_iter=17, tol=0, return_info=True)
    assert np.all(info["n_iter"] == 17) and not info["converged"].any()
    # a huge criterion is met by the very first errors: one update, then stop (authors' loop)
    Z1, info = net.transform(X, max_iter=17, tol=1e9, return_info=True)
    assert np.all(info["n_iter"] == 1) and info["converged"].all()
    Zstep = net.transform(X, max_iter=1, tol=0)
    assert rel(Z1, Zstep) < 1e-12
    # one float criterion applies to every layer, matching the oracle
    Z, info = net.transform(X, max_iter=80, tol=0.2, return_info=True)
    Zo, it = oracle_infer(X, net.weights, net.latent_weights, RATES_C, [0.2] * 6, 80,
                          ("visual", "tactile"))
    assert np.array_equal(info["n_iter"], it) and rel(Z, Zo) < 1e-9
    assert 1 < it.min() and it.max() < 80
    # "reference" is the authors' table (visual 1e-3 1e-3, tactile 1e-4 2e-3, latent 1e-3 3e-3)
    _, info = net.transform(X, max_iter=40, tol="reference", return_info=True)
    Zo, it = oracle_infer(X, net.weights, net.latent_weights, RATES_C,
                          [1e-3, 1e-3, 1e-4, 2e-3, 1e-3, 3e-3], 40, ("visual", "tactile"))
    assert np.array_equal(info["n_iter"], it)
    assert np.array_equal(net.n_iter_, it)


def test_batched_inference_equals_sample_by_sample():
    X, mods = small_problem(3, n=11)
    net = MultiPredNet(mods, latent=3, cause_lr=RATES_C, weight_lr=RATES_W, dtype="float64")
    net.fit(X, epochs=2, batch_size=4, inference_steps=3, progress=False)
    Zb = net.transform(X, max_iter=50, tol=0.02)
    Zs = np.vstack([net.transform({m: a[i:i + 1] for m, a in X.items()}, max_iter=50, tol=0.02)
                    for i in range(11)])
    assert rel(Zb, Zs) < 1e-12


def _random_state(net, B, rng):
    c = {m: [rng.uniform(-0.5, 1.0, (B, s)) for s in sizes] for m, sizes in net.modalities.items()}
    return _State(c, rng.uniform(-0.5, 1.0, (B, net.latent)))


@pytest.mark.parametrize("activation", ["leaky_relu", "relu"])
def test_cause_gradients_match_finite_differences(activation):
    X, mods = small_problem(4, n=3)
    net = MultiPredNet(mods, latent=3, cause_lr=1.0, dtype="float64", activation=activation)
    net.initialize({"visual": 12, "tactile": 7})
    rng = np.random.default_rng(0)
    st = _random_state(net, 3, rng)
    before = _State({m: [c.copy() for c in cs] for m, cs in st.c.items()}, st.z.copy())
    engine = Engine(net, backend="numba")
    ws = engine.workspace(3)
    engine.step(st, X, ws, list(mods))  # lr = 1: c_new = c - g

    def energy(s):
        return net.energy(X, {"causes": s.c, "latent": s.z})

    eps = 1e-6
    checked = 0
    for m in mods:
        for l in range(2):
            g = before.c[m][l] - st.c[m][l]
            for (b, k) in [(0, 0), (1, 2), (2, 1)]:
                plus = _State({q: [c.copy() for c in cs] for q, cs in before.c.items()},
                              before.z.copy())
                minus = _State({q: [c.copy() for c in cs] for q, cs in before.c.items()},
                               before.z.copy())
                plus.c[m][l][b, k] += eps
                minus.c[m][l][b, k] -= eps
                fd = (energy(plus) - energy(minus)) / (2 * eps)
                assert abs(fd - g[b, k]) < 1e-5 * max(1.0, abs(fd))
                checked += 1
    gz = before.z - st.z
    for (b, k) in [(0, 0), (2, 2)]:
        plus = _State(before.c, before.z.copy())
        minus = _State(before.c, before.z.copy())
        plus.z[b, k] += eps
        minus.z[b, k] -= eps
        fd = (energy(plus) - energy(minus)) / (2 * eps)
        assert abs(fd - gz[b, k]) < 1e-5 * max(1.0, abs(fd))
        checked += 1
    assert checked == 14


def test_weight_gradients_match_finite_differences():
    X, mods = small_problem(5, n=4)
    net = MultiPredNet(mods, latent=3, weight_lr=1.0, dtype="float64")
    net.initialize({"visual": 12, "tactile": 7})
    rng = np.random.default_rng(1)
    st = _random_state(net, 4, rng)
    causes = {"causes": st.c, "latent": st.z}
    engine = Engine(net, backend="numpy")
    ws = engine.workspace(4)
    W_before = {m: [w.copy() for w in ws_] for m, ws_ in net.weights.items()}
    Wz_before = {m: w.copy() for m, w in net.latent_weights.items()}
    engine.errors(st, X, ws, False)
    engine.weight_update(st, ws)  # lr = 1: W_new = W - G
    G = {m: [W_before[m][l] - net.weights[m][l] for l in range(2)] for m in mods}
    Gz = {m: Wz_before[m] - net.latent_weights[m] for m in mods}
    eps = 1e-6

    def energy_with(m, l, idx, delta):
        for q in mods:
            for i in range(2):
                net.weights[q][i] = W_before[q][i].copy()
            net.latent_weights[q] = Wz_before[q].copy()
        target = net.weights[m][l] if l is not None else net.latent_weights[m]
        target[idx] += delta
        return net.energy(X, causes)

    for m in mods:
        for l in (0, 1, None):
            for idx in [(0, 0), (2, 3)]:
                fd = (energy_with(m, l, idx, eps) - energy_with(m, l, idx, -eps)) / (2 * eps)
                an = (G[m][l] if l is not None else Gz[m])[idx]
                assert abs(fd - an) < 1e-5 * max(1.0, abs(fd))


def test_glorot_initialisation():
    net = MultiPredNet({"visual": [300, 40]}, latent=20, seed=3, dtype="float64")
    net.initialize({"visual": 500})
    W = net.weights["visual"][0]
    r = np.sqrt(6 / (300 + 500))
    assert W.shape == (300, 500) and np.abs(W).max() <= r and np.abs(W).max() > 0.99 * r
    assert abs(W.std() - r / np.sqrt(3)) < 0.02 * r
    assert net.latent_weights["visual"].shape == (20, 40)
    other = MultiPredNet({"visual": [300, 40]}, latent=20, seed=3, dtype="float32")
    other.initialize({"visual": 500})
    assert np.allclose(other.weights["visual"][0], W, atol=1e-7)


def test_infer_many_follows_the_oracle_for_each_dict_and_its_drop_out():
    X, mods = small_problem(4, n=9)
    net = MultiPredNet(mods, latent=3, cause_lr=RATES_C, weight_lr=RATES_W, dtype="float64",
                       seed=3)
    net.fit(X, epochs=3, batch_size=3, inference_steps=4, progress=False)
    assert repr(net) == "MultiPredNet({visual: [9, 5], tactile: [6, 4]}, latent=3, dtype=float64)"
    crit = [0.4, 0.12, 0.2, 0.08, 0.08, 0.08]
    tol = {"visual": crit[0:2] + [crit[4]], "tactile": crit[2:4] + [crit[5]]}
    sets = [(("visual", "tactile"), slice(0, 5)), (("visual",), slice(2, 9)),
            (("tactile",), slice(0, 4))]
    datasets = [{m: X[m][rows] for m in present} for present, rows in sets]
    out = net.infer_many(datasets, max_iter=50, tol=tol, batch_size=4)  # rows of 3 dicts mixed
    assert len(out) == len(sets)
    iters = []
    for (present, rows), data, r in zip(sets, datasets, out):
        Zo, it = oracle_infer({m: X[m][rows] for m in mods}, net.weights, net.latent_weights,
                              RATES_C, crit, 50, present)
        assert rel(r["latent"], Zo) < 1e-9 and np.array_equal(r["n_iter"], it)
        assert r["converged"][it < 50].all()
        alone = net.infer(data, max_iter=50, tol=tol, batch_size=4)
        assert np.array_equal(r["converged"], alone["converged"])
        for m in mods:
            for got, ref in zip(r["causes"][m], alone["causes"][m], strict=True):
                assert got.shape == ref.shape and rel(got, ref) < 1e-9
        iters.append(it)
    assert len(set(np.concatenate(iters).tolist())) > 1  # the criteria stopped rows apart
    net.infer_many(datasets, max_iter=50, tol=tol, batch_size=4)
    assert np.array_equal(net.n_iter_, np.concatenate(iters))
    by_default, alone = net.infer_many(datasets[:1])[0], net.infer(datasets[0])  # 500, reference
    assert np.array_equal(by_default["n_iter"], alone["n_iter"])
    assert rel(by_default["latent"], alone["latent"]) < 1e-9
    for bad in ({"visual": X["visual"]}, []):
        with pytest.raises(ValueError, match="^datasets must be a non-empty list"):
            net.infer_many(bad)
    with pytest.raises(ValueError, match=r"datasets\[1\]"):
        net.infer_many([datasets[0], {"visual": X["visual"][:, :3]}])
    for kw in ("max_iter", "batch_size"):
        with pytest.raises(ValueError, match=f"^{kw}"):
            net.infer_many(datasets, **{kw: 0})
    wild = MultiPredNet(mods, latent=3, cause_lr=1e3, dtype="float64", seed=3)
    wild.initialize({m: a.shape[1] for m, a in X.items()})
    with pytest.raises(ValueError, match="^inference diverged"):
        wild.infer_many(datasets, max_iter=200, tol=0)


def test_construction_checks_each_setting_by_name_and_starts_unfitted():
    mods = {"visual": [9, 5], "tactile": [6, 4]}
    net = MultiPredNet(mods, latent=3, leak=0.0, n_threads=2, dtype="float64")
    assert net.leak == 0.0 and net.n_threads == 2  # a leak of 0 is allowed (a plain ReLU)
    assert net.weights is None and net.latent_weights is None and net.input_dims_ is None
    assert net.n_iter_ is None and net.history_ == []
    for kw, match in (({"leak": 1.0}, r"^leak must be in \[0, 1\)"), ({"leak": -0.1}, "^leak"),
                      ({"n_threads": 0}, "^n_threads"), ({"seed": -1}, "^seed")):
        with pytest.raises(ValueError, match=match):
            MultiPredNet(mods, latent=3, **kw)
    dims = {"visual": 12, "tactile": 7}
    MultiPredNet(mods, latent=3, seed=None).initialize(dims)
    # a Generator is drawn from as it is: two in the same state give the same weights
    a, b = (MultiPredNet(mods, latent=3, seed=np.random.default_rng(4)).initialize(dims)
            for _ in range(2))
    assert np.array_equal(a.latent_weights["visual"], b.latent_weights["visual"])
    for bad, match in (({3: [4]}, "^modality names must be non-empty strings"),
                       ({"": [4]}, "^modality names must be non-empty strings"),
                       ({"visual": 5}, r"^modalities\['visual'\] must be a non-empty list"),
                       ({"visual": "ab"}, r"^modalities\['visual'\] must be a non-empty list")):
        with pytest.raises(ValueError, match=match):
            MultiPredNet(bad, latent=3)


def test_replaced_weights_are_checked_by_name_and_converted_only_when_needed():
    X, _ = small_problem(5, n=4)
    mods = {"visual": [9, 5, 4], "tactile": [6, 4]}  # three layers: every one is checked

    def model():
        return MultiPredNet(mods, latent=3, dtype="float64", seed=1, backend="numpy").initialize(
            {m: a.shape[1] for m, a in X.items()})

    for layer in (1, 2):
        net = model()
        net.weights["visual"][layer] = net.weights["visual"][layer][:, :-1]
        with pytest.raises(ValueError, match=rf"^weights\['visual'\]\[{layer}\] must have shape"):
            net.transform(X, max_iter=1)
    net = model()
    net.weights["visual"][0] = net.weights["visual"][0][0]
    with pytest.raises(ValueError, match=r"^weights\['visual'\]\[0\] must be 2-D"):
        net.transform(X, max_iter=1)
    net = model()
    net.latent_weights["tactile"] = net.latent_weights["tactile"][:, :-1]
    with pytest.raises(ValueError, match=r"^latent_weights\['tactile'\] must have shape"):
        net.transform(X, max_iter=1)
    for weights in (lambda w: list(w.values()), lambda w: {**w, "visual": w["visual"][:2]}):
        net = model()
        net.weights = weights(net.weights)
        with pytest.raises(ValueError, match=r"^weights\['visual'\] must be a list of 3 arrays"):
            net.transform(X, max_iter=1)
    net = model()
    ref = net.transform(X, max_iter=3, tol=0)
    kept = net.weights["visual"][0]
    frozen = net.weights["visual"][1].copy()
    frozen.flags.writeable = False
    net.weights["visual"][1] = frozen
    net.weights["visual"][2] = np.asfortranarray(net.weights["visual"][2])
    net.weights["tactile"][0] = net.weights["tactile"][0].astype(np.float32).astype(np.float64)
    net.weights["tactile"][1] = net.weights["tactile"][1].astype(np.float32)
    z = net.transform(X, max_iter=3, tol=0)
    assert net.weights["visual"][0] is kept  # a conforming array is used as it is
    for w in net.weights["visual"] + net.weights["tactile"]:
        assert w.dtype == np.float64 and w.flags.c_contiguous and w.flags.writeable
    np.testing.assert_allclose(z, ref, rtol=1e-6)


# --- mutation survivors: the generative and inference path (decode, reconstruct, energy, infer, transform, _prepare, fit_amortiser)
LEAK_B, INIT_B = 0.35, 0.23  # neither the default slope nor the default cause_init


def _net_b(dtype="float64", backend="auto", wide=False, n=9, seed=6):
    """An initialised (untrained) model with non-default rates, slope and start, and its data."""
    X, mods = small_problem(seed, n=n, wide=wide)
    net = MultiPredNet(mods, latent=3, cause_lr=RATES_C, weight_lr=RATES_W, dtype=dtype,
                       leak=LEAK_B, cause_init=INIT_B, seed=seed, backend=backend)
    net.initialize({m: a.shape[1] for m, a in X.items()})
    return net, X


def _decode64(net, Z, linear=False):
    """``f(...f(f(Z Wz) W_{L-1})... W_0)`` in float64, layer by layer (no f when linear)."""
    act = (lambda a: a) if linear else (lambda a: f(a, LEAK_B))
    out = {}
    for m in net.modalities:
        h = act(np.asarray(Z, np.float64) @ np.asarray(net.latent_weights[m], np.float64))
        for W in reversed(net.weights[m]):
            h = act(h @ np.asarray(W, np.float64))
        out[m] = h
    return out


def _energy64(net, X, causes):
    """Sum of every squared prediction error (module layers and latent -> top), float64."""
    total = 0.0
    z = np.asarray(causes["latent"], np.float64)
    for m in net.modalities:
        c = [np.asarray(a, np.float64) for a in causes["causes"][m]]
        for i, W in enumerate(net.weights[m]):
            t = np.asarray(X[m], np.float64) if i == 0 else c[i - 1]
            total += float(np.sum((t - f(c[i] @ np.asarray(W, np.float64), LEAK_B)) ** 2))
        Wz = np.asarray(net.latent_weights[m], np.float64)
        total += float(np.sum((c[-1] - f(z @ Wz, LEAK_B)) ** 2))
    return total


def test_decode_infer_and_fit_amortiser_refuse_bad_input_by_its_name():
    net, X = _net_b()
    with pytest.raises(ValueError, match=r"^data\['visual'\] must have 12 features"):
        net.transform({"visual": X["visual"][:, :3]})
    with pytest.raises(ValueError, match=r"^data\['tactile'\] must have 7 features"):
        net.energy({"tactile": X["tactile"][:, :2]})
    for kw in ("max_iter", "batch_size"):
        with pytest.raises(ValueError, match=f"^{kw} must be an integer >= 1, got 0"):
            net.infer(X, **{kw: 0})
    with pytest.raises(ValueError, match="^batch_size must be an integer >= 1, got 0"):
        net.reconstruct(X, max_iter=2, batch_size=0)
    with pytest.raises(ValueError, match=r"^Z must be 2-D, got an array of shape \(3,\)"):
        net.decode(np.ones(3))
    with pytest.raises(ValueError, match=r"^Z must have 3 features \(columns\), got 4"):
        net.decode(np.ones((2, 4)))
    with pytest.raises(ValueError, match="^n_components must be an integer >= 1, got 0"):
        net.fit_amortiser(X, n_components=0)
    with pytest.raises(ValueError, match="^batch_size must be an integer >= 1, got 0"):
        net.fit_amortiser(X, n_components=2, max_iter=2, batch_size=0)


def test_decode_computes_in_the_models_dtype():
    for backend in ("numpy", "numba"):
        net = _net_b("float32", backend=backend, n=5)[0]
        Z = np.random.default_rng(2).normal(size=(4, 3))  # float64, not float32-exact
        got = net.decode(Z)
        same = net.decode(Z.astype(np.float32))
        want = _decode64(net, Z.astype(np.float32))
        for m in net.modalities:
            assert got[m].dtype == np.float32 and np.array_equal(got[m], same[m])
            np.testing.assert_allclose(got[m], want[m], rtol=1e-4, atol=1e-5)


def test_reconstruct_and_infer_pass_every_setting_on():
    net, X = _net_b()
    present = ("visual",)
    rec = net.reconstruct({"visual": X["visual"]}, tol=1e9, max_iter=9, batch_size=2)
    assert np.all(net.n_iter_ == 1)  # the huge criterion, not "reference", stopped each row
    Zo, it = oracle_infer(X, net.weights, net.latent_weights, RATES_C, [1e9] * 6, 9, present,
                          init=INIT_B, leak=LEAK_B)
    assert np.all(it == 1)
    want = _decode64(net, Zo)
    for m in net.modalities:
        assert rel(rec[m], want[m]) < 1e-9
    lin = net.reconstruct({"visual": X["visual"]}, linear=True, max_iter=4, tol=0)
    Zo, _ = oracle_infer(X, net.weights, net.latent_weights, RATES_C, [0.0] * 6, 4, present,
                         init=INIT_B, leak=LEAK_B)
    want, bent = _decode64(net, Zo, linear=True), _decode64(net, Zo)
    for m in net.modalities:
        assert rel(lin[m], want[m]) < 1e-9
        assert rel(bent[m], want[m]) > 1e-3  # the activations change these numbers
    net.reconstruct(X, tol=0)
    assert np.all(net.n_iter_ == 500)
    assert np.all(net.infer(X, tol=0)["n_iter"] == 500)


def test_energy_takes_causes_in_the_models_dtype_and_is_the_same_on_every_backend():
    nets = {b: _net_b("float32", backend=b, wide=True, n=6)[0] for b in ("numba", "numpy")}
    X = small_problem(6, n=6, wide=True)[0]
    res = nets["numba"].infer(X, max_iter=8, tol=0)
    rng = np.random.default_rng(4)  # float64 causes that float32 does not hold
    c64 = {"causes": {m: [c + rng.uniform(0, 1e-3, c.shape) for c in cs]
                      for m, cs in res["causes"].items()},
           "latent": res["latent"] + rng.uniform(0, 1e-3, res["latent"].shape)}
    c32 = {"causes": {m: [c.astype(np.float32) for c in cs] for m, cs in c64["causes"].items()},
           "latent": c64["latent"].astype(np.float32)}
    e = nets["numba"].energy(X, c64)
    assert e == nets["numba"].energy(X, c32) == nets["numpy"].energy(X, c64)
    assert e == pytest.approx(_energy64(nets["numba"], X, c32), rel=1e-5)
    X32 = {m: a.astype(np.float32) for m, a in X.items()}
    assert e == nets["numba"].energy(X32, c32)


def test_fit_amortiser_passes_every_setting_on():
    net, X = _net_b("float32", wide=True, n=70)  # 150 visual inputs, 70 samples: 64 < 69
    both = [["visual", "tactile"]]
    net.fit_amortiser(X, subsets=both, max_iter=1)
    assert net.amortiser_.bases["visual"].shape == (150, 64)
    assert net.amortiser_.bases["tactile"].shape == (7, 7)
    net, X = _net_b("float32")
    net.fit_amortiser(X, subsets=both, n_components=2, tol=0)
    assert np.all(net.n_iter_ == 500)
    net.fit_amortiser(X, subsets=both, n_components=2, max_iter=3, tol=1e9)
    assert np.all(net.n_iter_ == 1)
    assert net.amortiser_.bases["visual"].shape == (12, 2)
    first = net.amortiser_
    X32 = {m: a.astype(np.float32) for m, a in X.items()}
    net.fit_amortiser(X32, subsets=both, n_components=2, max_iter=3, tol=1e9)
    for m in net.modalities:
        assert np.array_equal(first.means[m], net.amortiser_.means[m])
        assert np.array_equal(first.bases[m], net.amortiser_.bases[m])
    for a, b in zip(first.maps["visual+tactile"], net.amortiser_.maps["visual+tactile"]):
        assert np.array_equal(a, b)


def test_the_default_batch_is_256_rows():
    net, X = _net_b("float32", backend="numpy", n=257)  # 257 rows: one batch of 257 or two of 129
    kw = {"max_iter": 60, "tol": 0}
    Z = net.transform(X, batch_size=256, **kw)
    assert np.array_equal(net.transform(X, **kw), Z)
    assert np.array_equal(net.infer(X, **kw)["latent"], Z)
    want = net.reconstruct(X, batch_size=256, **kw)
    got = net.reconstruct(X, **kw)
    for m in net.modalities:
        assert np.array_equal(got[m], want[m])
    amort = {"subsets": [["visual", "tactile"]], "n_components": 3, **kw}
    first = net.fit_amortiser(X, batch_size=256, **amort).amortiser_
    net.fit_amortiser(X, **amort)
    for a, b in zip(first.maps["visual+tactile"], net.amortiser_.maps["visual+tactile"]):
        assert np.array_equal(a, b)
