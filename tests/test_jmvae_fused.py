"""The fused gradient + Adam kernel of the JMVAE baselines: against its NumPy twin, against
torch's Adam through ``fit``, with checkpoints, snapshots and the precomputed next product."""

import numpy as np
import pytest

torch = pytest.importorskip("torch")

from multipred.baselines import JMVAE
from multipred.baselines import _jmvae_nets as nets
from multipred.baselines._adam_kernels import adam_rows, adam_rows_numpy
from multipred.data import make_synthetic

LAYERS = {"visual": [48, 24], "tactile": [16, 8]}
SMALL = {"modalities": LAYERS, "latent": 8, "lr": 2e-3, "warmup_epochs": 2, "gaussian_var": 0.05,
         "n_threads": 2, "seed": 0}


@pytest.fixture(scope="module")
def data():
    d, _ = make_synthetic(60, seed=1)
    return d


def _kernel_case(dtype, K, Kn, n_out=13, n_in=600, seed=0):
    rng = np.random.default_rng(seed)
    W = rng.normal(0, 0.1, (n_out, n_in)).astype(dtype)
    m = rng.normal(0, 1e-3, (n_out, n_in)).astype(dtype)
    v = rng.uniform(0, 1e-4, (n_out, n_in)).astype(dtype)
    g = rng.normal(0, 1, (K, n_out)).astype(dtype)
    x = rng.uniform(0, 1, (K, n_in)).astype(dtype)
    nx = rng.uniform(0, 1, (Kn, n_in)).astype(dtype)
    return W, m, v, g, x, nx


@pytest.mark.parametrize("dtype, rtol", [(np.float64, 1e-12), (np.float32, 2e-5)])
@pytest.mark.parametrize("need_gx, Kn", [(False, 0), (True, 0), (False, 6), (True, 11)])
@pytest.mark.parametrize("parts", [1, 2, 5])
@pytest.mark.parametrize("K", [1, 7, 10])
@pytest.mark.parametrize("n_in, block", [(600, 0), (1100, 0), (1100, 256), (20000, 0)])
def test_kernel_matches_numpy_twin(dtype, rtol, need_gx, Kn, parts, K, n_in, block):
    """600 and 1100 columns: whole rows (the default up to WHOLE_ROW); 1100 in blocks of 256:
    four and a partial one; 20000 (> WHOLE_ROW) in the default blocks of BLOCK. 13 rows: groups
    of 8 and 5, tiles of four rows and leftovers; K = 7 and 10 exercise the five-sample tiles
    and the edges."""
    W, m, v, g, x, nx = _kernel_case(dtype, K, Kn, n_in=n_in)
    t = 3.0
    lr, b1, b2, eps = 1e-3, 0.9, 0.999, 1e-8
    step_size, bc2 = lr / (1 - b1 ** t), np.sqrt(1 - b2 ** t)
    ref = [a.astype(np.float64) for a in (W, m, v)]
    gx_ref, pre_ref = adam_rows_numpy(*ref, g.astype(np.float64), x.astype(np.float64),
                                      step_size, b1, b2, eps, bc2, need_gx,
                                      nx.astype(np.float64))
    d = np.dtype(dtype).type
    gx_parts = np.full((parts if need_gx else 0, K, W.shape[1]), np.nan, dtype)
    preT = np.full((W.shape[0], Kn), np.nan, dtype)
    adam_rows(W, m, v, g, x, d(step_size), d(b1), d(1 - b1), d(b2), d(1 - b2), d(eps),
              d(1 / bc2), gx_parts, nx, preT, parts, block)
    for got, want in zip((W, m, v), ref):
        np.testing.assert_allclose(got, want, rtol=rtol, atol=rtol * np.abs(want).max())
    if need_gx:
        np.testing.assert_allclose(gx_parts.sum(0), gx_ref, rtol=rtol,
                                   atol=rtol * np.abs(gx_ref).max())
    if Kn:
        np.testing.assert_allclose(preT, pre_ref, rtol=rtol, atol=rtol * np.abs(pre_ref).max())


def test_kernel_flushes_subnormal_moments():
    W, m, v, g, x, nx = _kernel_case(np.float64, 3, 0, n_out=4, n_in=40)
    x[:, :20] = 0.0  # these columns get a zero gradient
    m[:, :20] = 1e-309  # subnormal: b1 * m stays subnormal unless flushed
    v[:, :20] = 2.226e-308  # normal now (tiny is 2.2251e-308), subnormal after the decay
    W0 = W.copy()
    adam_rows(W, m, v, g, x, 1e-3, 0.9, 0.1, 0.999, 1e-3, 1e-8, 1.0, np.empty((0, 3, 40)), nx,
              np.empty((4, 0)), 2)
    assert np.all(m[:, :20] == 0.0) and np.all(v[:, :20] == 0.0)
    np.testing.assert_array_equal(W[:, :20], W0[:, :20])
    assert np.all(m[:, 20:] != 0.0) and np.all(W[:, 20:] != W0[:, 20:])


def _count_kernel_calls(monkeypatch):
    calls = []
    real = nets.adam_rows

    def counting(*args):
        calls.append(args[0].shape)
        return real(*args)

    monkeypatch.setattr(nets, "adam_rows", counting)
    return calls


def _state(model):
    net, opt = model._net, model._opt
    out = {}
    for name, p in net.named_parameters():
        out[name] = p.detach().clone()
        for k, t in opt.state[p].items():
            out[f"{name}.{k}"] = t.detach().clone()
    return out


@pytest.mark.parametrize("kind", ["zero", "kl"])
def test_fused_fit_equals_torch_adam_in_float64(kind, data, monkeypatch):
    calls = _count_kernel_calls(monkeypatch)
    plain = JMVAE(kind=kind, dtype="float64", **SMALL)
    plain.fused_update_min = None
    plain.fit(data, epochs=3, progress=False)
    assert calls == []
    fused = JMVAE(kind=kind, dtype="float64", **SMALL)
    fused.fused_update_min = 1  # every weight, at these small sizes
    fused.fit(data, epochs=3, progress=False)
    n_weights = sum(1 for n, _ in fused._net.named_parameters() if n.endswith("weight"))
    assert len(calls) == 3 * 6 * n_weights  # 60 samples, batch 10: six steps an epoch
    a, b = _state(plain), _state(fused)
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_allclose(b[k].numpy(), a[k].numpy(), rtol=1e-9, atol=1e-12,
                                   err_msg=k)
    np.testing.assert_allclose(fused.history_["loss"], plain.history_["loss"], rtol=1e-12)
    np.testing.assert_allclose(fused.transform(data), plain.transform(data), rtol=1e-9,
                               atol=1e-12)


def test_fused_float32_stays_close_to_torch_adam(data):
    runs = []
    for on in (None, 1):
        m = JMVAE(kind="kl", **SMALL)
        m.fused_update_min = on
        runs.append(m.fit(data, epochs=2, progress=False))
    h0, h1 = (np.array(r.history_["loss"]) for r in runs)
    np.testing.assert_allclose(h1, h0, rtol=1e-4)
    z0, z1 = (r.transform(data) for r in runs)
    assert np.abs(z1 - z0).max() < 0.05 * np.abs(z0).max()


def test_fused_checkpoint_continues_exactly(data, tmp_path):
    def make():
        m = JMVAE(kind="kl", **SMALL)
        m.fused_update_min = 1
        return m

    whole = make().fit(data, epochs=3, progress=False)
    part = make().fit(data, epochs=2, progress=False)
    part.save(tmp_path / "ck.pt", training_state=True)
    back = JMVAE.load(tmp_path / "ck.pt")
    back.fused_update_min = 1
    back.fit(data, epochs=1, progress=False)
    for k, t in _state(whole).items():
        assert torch.equal(_state(back)[k], t), k
    # a checkpoint written on torch's path trains on with the fused kernel (same state layout)
    plain = JMVAE(kind="kl", dtype="float64", **SMALL)
    plain.fused_update_min = None
    plain.fit(data, epochs=2, progress=False)
    plain.save(tmp_path / "plain.pt", training_state=True)
    mixed = JMVAE.load(tmp_path / "plain.pt")
    mixed.fused_update_min = 1
    mixed.fit(data, epochs=1, progress=False)
    plain.fit(data, epochs=1, progress=False)
    for k, t in _state(plain).items():
        np.testing.assert_allclose(_state(mixed)[k].numpy(), t.numpy(), rtol=1e-9, atol=1e-12,
                                   err_msg=k)


def test_fused_divergence_restores_weights_and_adam_state(data):
    def make():
        m = JMVAE(kind="kl", **SMALL)
        m.fused_update_min = 1
        return m.fit(data, epochs=2, progress=False)

    m, twin = make(), make()
    m.lr = 1e30
    with pytest.raises(FloatingPointError, match="lower lr"):
        m.fit(data, epochs=2, progress=False)
    a, b = _state(m), _state(twin)
    for k in b:
        assert torch.equal(a[k], b[k]), k


def _fused_net(dtype=torch.float64):
    torch.manual_seed(0)
    net = nets.JMVAENet("zero", {"a": 30, "b": 5}, {"a": [12], "b": [4]}, 3, "relu",
                        dtype=dtype)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2, fused=True)
    net.train()
    net.set_direct(True)
    fused = net.set_fused_adam(opt, 1)
    return net, opt, fused


def _one_step(net, opt, xs, nxt=None):
    net.begin_step()
    mu, logvar = net.joint(xs)
    pre = net.decode(mu)
    loss = sum(((pre[m] - x) ** 2).sum() for m, x in zip(net.names, xs)) + logvar.sum()
    if nxt is not None:
        net.expect_inputs(dict(zip(net.names, nxt)))
    loss.backward()
    net.check_step()
    opt.step()


def test_precomputed_next_product_is_used_only_while_it_holds():
    net, opt, fused = _fused_net()
    assert len(fused) == len(net.linears())
    rng = np.random.default_rng(0)
    batch = [[torch.from_numpy(rng.uniform(0, 1, (6, d))) for d in (30, 5)] for _ in range(3)]
    first = net.joint.branches["a"].layers[0]
    _one_step(net, opt, batch[0], nxt=batch[1])
    assert first.fused._pre is not None
    with torch.no_grad():  # the precomputed product equals the plain one with the new weights
        y = first(batch[1][0])  # direct mode off under no_grad: the plain product
    ref = torch.nn.functional.linear(batch[1][0], first.weight, first.bias)
    torch.testing.assert_close(y, ref, rtol=1e-12, atol=1e-12)
    with torch.enable_grad():
        got = nets._DirectLinearFn.apply(batch[1][0], first.weight, first.bias, first)
    torch.testing.assert_close(got, ref, rtol=1e-12, atol=1e-12)
    assert first.fused._pre is None  # used once
    # announced, then the weights change: the stale product must not be used
    _one_step(net, opt, batch[1], nxt=batch[2])
    with torch.no_grad():
        first.weight.add_(1.0)
    with torch.enable_grad():
        got = nets._DirectLinearFn.apply(batch[2][0], first.weight, first.bias, first)
    ref = torch.nn.functional.linear(batch[2][0], first.weight, first.bias)
    torch.testing.assert_close(got, ref, rtol=1e-12, atol=1e-12)
    # announced, but another tensor comes: computed afresh
    _one_step(net, opt, batch[0], nxt=batch[1])
    other = batch[1][0].clone()
    with torch.enable_grad():
        got = nets._DirectLinearFn.apply(other, first.weight, first.bias, first)
    ref = torch.nn.functional.linear(other, first.weight, first.bias)
    torch.testing.assert_close(got, ref, rtol=1e-12, atol=1e-12)


def test_fused_layer_used_twice_in_a_step_is_refused():
    net, _opt, _ = _fused_net()
    layer = net.decoders["b"].layers[-1]
    x = torch.rand(4, 4, dtype=torch.float64)
    net.begin_step()
    loss = layer(x).sum() + layer(2 * x).sum()
    with pytest.raises(RuntimeError, match="twice"):
        loss.backward()


def test_fused_mode_needs_plain_adam():
    torch.manual_seed(0)
    net = nets.JMVAENet("zero", {"a": 30}, {"a": [12]}, 3, "relu")
    net.set_direct(True)
    decayed = torch.optim.Adam(net.parameters(), lr=1e-2, weight_decay=1e-4)
    assert net.set_fused_adam(decayed, 1) == []
    assert all(layer.weight.grad is not None for layer in net.linears())
    sgd = torch.optim.SGD(net.parameters(), lr=1e-2)
    assert net.set_fused_adam(sgd, 1) == []
    plain = torch.optim.Adam(net.parameters(), lr=1e-2)
    assert len(net.set_fused_adam(plain, 1)) == len(net.linears())
    assert net.set_fused_adam(plain, None) == []
    net.set_direct(False)
    assert all(layer.fused is None for layer in net.linears())


def test_fused_kernel_uses_the_models_thread_count(data, monkeypatch):
    import numba

    parts = []
    real = nets.adam_rows

    def recording(*args):
        parts.append((args[-1], numba.get_num_threads()))
        return real(*args)

    monkeypatch.setattr(nets, "adam_rows", recording)
    before = numba.get_num_threads()
    one = JMVAE(kind="zero", dtype="float64", **{**SMALL, "n_threads": 1})
    one.fused_update_min = 1
    one.fit(data, epochs=1, progress=False)
    assert parts and all(p == (1, 1) for p in parts)
    assert numba.get_num_threads() == before
    two = JMVAE(kind="zero", dtype="float64", **SMALL)
    two.fused_update_min = 1
    two.fit(data, epochs=1, progress=False)
    np.testing.assert_allclose(two.transform(data), one.transform(data), rtol=1e-9, atol=1e-12)


def test_fused_kernel_only_for_small_minibatches(data, monkeypatch):
    calls = _count_kernel_calls(monkeypatch)
    m = JMVAE(kind="zero", **SMALL)
    m.fused_update_min = 1
    m.fit(data, epochs=1, batch_size=m.fused_max_batch + 1, progress=False)
    assert calls == []  # above the limit: torch's Adam for everything
    assert all(layer.fused is None for layer in m._net.linears())
    m.fit(data, epochs=1, batch_size=m.fused_max_batch, progress=False)
    assert calls
