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
