"""OnlineLocaliser (the package's engine, one sample at a time) and the amortised first guess."""

import json

import numpy as np
import pytest

from multipred import MultiPredNet
from multipred.analysis import ViewCellMemory
from multipred.online import OnlineLocaliser, replay
from multipred.pcn.amortiser import _pca_basis, _ridge_gcv

SIZES = {"visual": [10, 6], "tactile": [5, 3]}


def _structured(n, seed=0):
    """Inputs driven by a 3-d hidden place variable (so the causes depend on it smoothly)."""
    rng = np.random.default_rng(seed)
    h = rng.random((n, 3))
    Av, At = rng.random((3, 24)), rng.random((3, 8))
    v = np.clip(h @ Av / 3 + 0.05 * rng.random((n, 24)), 0, 1)
    t = np.clip(h @ At / 3 + 0.05 * rng.random((n, 8)), 0, 1)
    return {"visual": v.astype(np.float32), "tactile": t.astype(np.float32)}


@pytest.fixture(scope="module")
def trained():
    X = _structured(60)
    net = MultiPredNet(SIZES, latent=4, seed=0, cause_lr=5e-3, weight_lr=2e-3)
    net.fit(X, epochs=8, batch_size=10, progress=False)
    net.fit_amortiser(X, n_components=6, max_iter=200)
    return net, X


@pytest.mark.parametrize("present", [("visual", "tactile"), ("visual",), ("tactile",)])
def test_streaming_equals_batch_inference(trained, present):
    net, X = trained
    data = {m: X[m][:12] for m in present}
    Zb, info = net.transform(data, max_iter=60, return_info=True)
    loc = OnlineLocaliser(net, warm_start=False, amortised=False, max_iter=60)
    res = replay(loc, data)
    np.testing.assert_allclose(np.stack([r.z for r in res]), Zb, rtol=1e-5, atol=1e-6)
    assert [r.n_iter for r in res] == info["n_iter"].tolist()
    assert [r.converged for r in res] == info["converged"].tolist()
    assert all(r.start == "cause_init" for r in res)


def test_warm_start_and_amortised_start_are_the_engines_init(trained):
    net, X = trained
    one = {m: X[m][3:4] for m in X}
    am = net.amortiser_.predict(one)
    loc = OnlineLocaliser(net, warm_start=False, amortised=True, max_iter=7, tol=0)
    r = loc.step({m: a[0] for m, a in one.items()})
    assert r.start == "amortised" and r.n_iter == 7
    np.testing.assert_allclose(r.z, net.transform(one, max_iter=7, tol=0, init=am)[0],
                               rtol=1e-5, atol=1e-6)
    warm = OnlineLocaliser(net, warm_start=True, amortised=False, max_iter=7, tol=0)
    warm.step({m: X[m][2] for m in X})
    prev = {"latent": warm._prev["latent"].copy(),
            "causes": {m: [a.copy() for a in cs] for m, cs in warm._prev["causes"].items()}}
    r = warm.step({m: a[0] for m, a in one.items()})
    assert r.start == "warm"
    np.testing.assert_allclose(r.z, net.transform(one, max_iter=7, tol=0, init=prev)[0],
                               rtol=1e-5, atol=1e-6)


def test_both_starts_pick_the_lower_energy(trained):
    net, X = trained
    loc = OnlineLocaliser(net, warm_start=True, amortised=True, max_iter=3)
    loc.step({m: X[m][0] for m in X})
    x = {m: X[m][40:41] for m in X}
    cands = [net.amortiser_.predict(x), loc._prev]
    e = loc.energies(x, list(X), cands)
    # the energy oracle: the model's own total energy of those causes (every modality present)
    np.testing.assert_allclose(e, [net.energy(x, c) for c in cands], rtol=1e-4)
    r = loc.step({m: a[0] for m, a in x.items()})
    assert r.start == ("amortised", "warm")[int(np.argmin(e))]


def test_view_cells_match_the_analysis_memory(trained):
    net, X = trained
    Z = net.transform(X, max_iter=40)
    mem = ViewCellMemory(threshold=0.05).run(Z, np.zeros((len(Z), 3)))
    loc = OnlineLocaliser(net, threshold=0.05, warm_start=False, amortised=False, max_iter=40)
    res = replay(loc, X)
    assert [r.cell for r in res] == mem.cell.tolist()
    assert [r.is_relocalisation for r in res] == mem.is_relocalisation.tolist()
    assert mem.is_relocalisation.any() and not mem.is_relocalisation.all()


def test_amortised_guess_is_closer_than_the_constant_start(trained):
    """On held-out inputs the amortised guess explains most of the converged causes' variance."""
    net, _ = trained
    X = _structured(40, seed=7)
    ref = net.infer(X, max_iter=200)
    guess = net.amortiser_.predict(X)
    for got, want in [(guess["latent"], ref["latent"])] + \
            [(g, w) for m in SIZES for g, w in zip(guess["causes"][m], ref["causes"][m])]:
        resid = ((got - want) ** 2).sum()
        const = ((net.cause_init - want) ** 2).sum()
        assert resid < 0.5 * const


def test_ridge_matches_a_direct_solve_and_pca_whitens():
    rng = np.random.default_rng(0)
    F = rng.normal(size=(50, 6))
    Y = F @ rng.normal(size=(6, 5)) + 0.3 * rng.normal(size=(50, 5)) + 2.0
    y0, B, alphas = _ridge_gcv(F, Y, [(0, 2), (2, 5)])
    Fc, Yc = F - F.mean(0), Y - Y.mean(0)
    for (a, b), alpha in zip([(0, 2), (2, 5)], alphas):
        direct = np.linalg.solve(Fc.T @ Fc + alpha * np.eye(6), Fc.T @ Yc[:, a:b])
        np.testing.assert_allclose(B[:, a:b], direct, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(y0 + F @ B, Y.mean(0) + Fc @ B, rtol=1e-10)
    X = rng.normal(size=(30, 8)) @ rng.normal(size=(8, 8))
    for data in (X, X.T[:, :6].copy()):  # n > d and n < d
        mu, P = _pca_basis(data, 4)
        S = (data - mu) @ P
        np.testing.assert_allclose(np.cov(S.T), np.eye(S.shape[1]), atol=1e-8)


def test_model_file_keeps_the_amortiser_and_reads_version_1(tmp_path, trained):
    net, X = trained
    back = MultiPredNet.load(net.save(tmp_path / "m.npz"))
    assert back.amortiser_.subsets == net.amortiser_.subsets
    a, b = net.amortiser_.predict(X), back.amortiser_.predict(X)
    np.testing.assert_array_equal(a["latent"], b["latent"])
    bare = MultiPredNet(SIZES, latent=4, seed=0)
    bare.fit(X, epochs=1, progress=False)
    src = bare.save(tmp_path / "v2.npz")
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays.pop("__header__")[()]))
    header["format_version"] = 1
    header.pop("amortiser")
    arrays["__header__"] = np.array(json.dumps(header))
    np.savez(tmp_path / "v1.npz", **arrays)
    old = MultiPredNet.load(tmp_path / "v1.npz")
    assert old.amortiser_ is None
    np.testing.assert_array_equal(old.weights["visual"][0], bare.weights["visual"][0])


def test_bad_use_refused(trained):
    net, X = trained
    bare = MultiPredNet(SIZES, latent=4, seed=0).initialize({"visual": 24, "tactile": 8})
    with pytest.raises(ValueError, match="fit_amortiser"):
        OnlineLocaliser(bare)
    with pytest.raises(ValueError, match="net must be a MultiPredNet"):
        OnlineLocaliser("model.npz")
    with pytest.raises(ValueError, match="tol"):
        OnlineLocaliser(net, tol="tight")
    with pytest.raises(ValueError, match="no map for the modality subset"):
        net.amortiser_.__class__(net.modalities, 4, net.amortiser_.means, net.amortiser_.bases,
                                 {}).predict({"visual": X["visual"][:1]})
    with pytest.raises(ValueError, match="missing modality"):
        net.fit_amortiser({"visual": X["visual"]})
    with pytest.raises(ValueError, match="n_components"):
        net.fit_amortiser(X, n_components=0)
    with pytest.raises(ValueError, match="subsets"):
        net.fit_amortiser(X, subsets=[["smell"]])


def test_slam_back_end_after_inference_equals_slam_on_the_representations(trained):
    from multipred.slam import RatSLAM

    net, X = trained
    data = {m: X[m][:15] for m in X}
    odo = np.cumsum(np.full((15, 3), [0.02, 0.01, 0.05]), axis=0)
    kw = {"view_threshold": 0.05, "shape": (11, 11, 36), "cell_size": 0.1}
    loc = OnlineLocaliser(net, warm_start=False, amortised=False, max_iter=30,
                          slam=RatSLAM(**kw))
    res = replay(loc, data, odometry=odo)
    ref = RatSLAM(**kw)
    for r, o in zip(res, odo):
        s = ref.step(r.z.astype(np.float64), o)
        np.testing.assert_allclose(r.map_pose, s.pose, atol=1e-12)
        assert r.is_loop_closure == s.is_loop_closure
    with pytest.raises(ValueError, match="odometry is required"):
        loc.step({m: X[m][0] for m in X})


def test_the_default_inference_is_transforms(trained):
    """Without a start of its own the localiser infers as many updates as ``transform`` (500)."""
    net, X = trained
    one = {m: X[m][5:6] for m in X}
    r = OnlineLocaliser(net, warm_start=False, amortised=False, tol=0).step(
        {m: a[0] for m, a in one.items()})
    _z, info = net.transform(one, tol=0, return_info=True)
    assert r.n_iter == info["n_iter"][0] == 500 and not r.converged
    np.testing.assert_allclose(r.z, _z[0], rtol=1e-5, atol=1e-6)


def test_raw_steps_use_the_preprocessors_fitted_states(trained):
    from multipred.data import Preprocessor

    net, X = trained
    frame = np.random.default_rng(3).integers(0, 256, (2, 4, 3), dtype=np.uint8)
    touch = X["tactile"][0]
    plain = OnlineLocaliser(net, warm_start=False, amortised=False, max_iter=20)
    with pytest.raises(ValueError, match="^raw=True needs the preprocessing"):
        plain.step({"visual": frame, "tactile": touch}, raw=True)
    pre = Preprocessor.from_dict({"format": "multipred.Preprocessor", "format_version": 2,
                                  "fitted": True,
                                  "modalities": {"visual": {"kind": "image", "shape": [2, 4, 3]}}})
    loc = OnlineLocaliser(net, warm_start=False, amortised=False, max_iter=20, preprocessor=pre)
    got = loc.step({"visual": frame, "tactile": touch}, raw=True)  # touch has no stored state
    want = plain.step({"visual": frame.reshape(-1).astype(np.float64) / 255, "tactile": touch})
    np.testing.assert_array_equal(got.z, want.z)


def test_replay_shows_a_bar_only_when_asked(trained, monkeypatch, capsys):
    import re

    net, X = trained
    data = {m: a[:3] for m, a in X.items()}
    monkeypatch.delenv("MULTIPRED_NO_PROGRESS", raising=False)
    loc = OnlineLocaliser(net, threshold=0.05, warm_start=False, amortised=False, max_iter=5)
    poses = [[0.1 * i, -0.2 * i, 0.3] for i in range(3)]  # a list: any array_like
    res = replay(loc, data, poses=poses)
    assert capsys.readouterr().err == ""
    cells = sorted({r.cell for r in res})
    first = [next(i for i, r in enumerate(res) if r.cell == c) for c in cells]
    np.testing.assert_array_equal(loc.result().cell_poses, np.asarray(poses)[first])
    replay(loc.reset(), data, progress=True)
    err = capsys.readouterr().err
    assert err.startswith("\rlocalise:") and re.search(r"\d/3 \[[^]]*[\d?]sample/s\]", err), err
    replay(loc.reset(), data, progress=True, desc="walk")
    err = capsys.readouterr().err
    assert err.startswith("\rwalk:") and "localise" not in err, err
