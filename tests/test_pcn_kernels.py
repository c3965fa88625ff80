"""Every Numba kernel against its plain-NumPy twin (also run under NUMBA_DISABLE_JIT=1)."""

import numpy as np
import pytest

from multipred.pcn import _kernels, _numpy_ops

SHAPES = [(1, 1, 1), (1, 7, 3), (3, 5, 4), (5, 9, 2), (7, 33, 9), (10, 2100, 6), (12, 40, 31),
          (15, 50, 7), (16, 1030, 4), (23, 64, 3)]


def tol(dtype):
    return 2e-5 if dtype == np.float32 else 1e-12


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("accumulate", [False, True])
@pytest.mark.parametrize("wide", [True, False])
def test_rowdot(dtype, shape, accumulate, wide):
    B, J, K = shape
    rng = np.random.default_rng(B * 100 + J + K)
    A = rng.standard_normal((B, J)).astype(dtype)
    M = rng.standard_normal((K, J)).astype(dtype)
    start = rng.standard_normal((B, K)).astype(dtype)
    o1, o2 = start.copy(), start.copy()
    o3 = start.copy()
    _kernels.rowdot(A, M, o1, accumulate, 3, wide)
    _kernels.rowdot_serial(A, M, o3, accumulate, not wide)
    _numpy_ops.rowdot(A, M, o2, accumulate)
    assert o1.dtype == dtype
    # threads split rows of M, and the two tiles sum in the same order: the same bits
    assert np.array_equal(o1, o3)
    scale = np.abs(A).sum(axis=1)[:, None] * np.abs(M).max() + np.abs(start)
    assert np.all(np.abs(o1 - o2) <= tol(dtype) * scale)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("leak", [0.2, 0.0])
def test_act_error(dtype, leak):
    rng = np.random.default_rng(1)
    a = rng.standard_normal((6, 17)).astype(dtype)
    a[0, :3] = 0.0  # the kink: f'(0) is the leak, as in TensorFlow's leaky_relu
    t = rng.uniform(0, 1, (6, 17)).astype(dtype)
    outs = []
    for fn in (_kernels.act_error, _numpy_ops.act_error):
        e, dd, sse = np.empty_like(a), np.empty_like(a), np.empty(6)
        fn(a, t, dtype(leak), e, dd, sse)
        outs.append((e, dd, sse))
    for x, y in zip(*outs):
        assert np.allclose(x, y, rtol=tol(dtype), atol=tol(dtype))
    e, dd, sse = outs[1]
    p = np.where(a > 0, a, leak * a)
    assert np.allclose(e, t - p, atol=tol(dtype))
    assert np.allclose(dd[0, :3], leak * e[0, :3], atol=tol(dtype))
    assert np.allclose(sse, ((t - p) ** 2).sum(axis=1), rtol=1e-5)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_act_error_variants_and_dispatch(dtype):
    """The no-``e`` variant equals the full kernel exactly; the ops-level call with and without
    ``e`` equals the NumPy twin."""
    from multipred.pcn import _ops

    rng = np.random.default_rng(3)
    a = rng.standard_normal((13, 211)).astype(dtype)
    a[2, :5] = 0.0
    t = rng.uniform(0, 1, a.shape).astype(dtype)
    leak = dtype(0.2)
    e0, dd0, sse0 = np.empty_like(a), np.empty_like(a), np.empty(13)
    _kernels.act_error(a, t, leak, e0, dd0, sse0)
    dd2, sse2 = np.full_like(a, np.nan), np.full(13, np.nan)
    _kernels.act_delta(a, t, leak, dd2, sse2)
    assert np.array_equal(dd0, dd2) and np.array_equal(sse0, sse2)
    ops, twin = _ops.get_ops("numba"), _ops.get_ops("numpy")
    for shape in ((13, 211), (3, 1030)):
        a = rng.standard_normal(shape).astype(dtype)
        t = rng.uniform(0, 1, shape).astype(dtype)
        res = []
        for o in (ops, twin):
            for keep_e in (True, False):
                e = np.empty_like(a) if keep_e else None
                dd, sse = np.empty_like(a), np.empty(shape[0])
                o.act_error(a, t, leak, e, dd, sse)
                res.append((dd, sse) if e is None else (dd, sse, e))
        for r in res[1:]:
            for x, y in zip(res[0], r):
                assert np.allclose(x, y, rtol=tol(dtype), atol=tol(dtype))


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_cause_and_latent_updates(dtype):
    rng = np.random.default_rng(2)
    c = rng.standard_normal((4, 9)).astype(dtype)
    back = rng.standard_normal((4, 9)).astype(dtype)
    above = rng.standard_normal((4, 9)).astype(dtype)
    c1, c2 = c.copy(), c.copy()
    _kernels.update_causes(c1, dtype(0.03), back, above)
    _numpy_ops.update_causes(c2, dtype(0.03), back, above)
    assert np.allclose(c1, c2, rtol=tol(dtype), atol=tol(dtype))
    assert np.allclose(c2, c - 0.03 * (-2 * back + 2 * above), atol=1e-6)
    z1, z2 = c.copy(), c.copy()
    _kernels.update_latent(z1, dtype(0.05), back)
    _numpy_ops.update_latent(z2, dtype(0.05), back)
    assert np.allclose(z1, z2, rtol=tol(dtype), atol=tol(dtype))
    assert np.allclose(z2, c + 0.1 * back, atol=1e-6)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_weight_step_blas_matches_twin(dtype):
    from multipred.pcn._ops import NumbaOps, NumpyOps
    rng = np.random.default_rng(3)
    W = rng.standard_normal((6, 11)).astype(dtype)
    c = rng.standard_normal((4, 6)).astype(dtype)
    dd = rng.standard_normal((4, 11)).astype(dtype)
    W1, W2 = W.copy(), W.copy()
    WT = np.ascontiguousarray(W.T)
    NumbaOps().weight_step(W1, dtype(0.01), c, dd, WT)
    NumpyOps().weight_step(W2, dtype(0.01), c, dd)
    assert np.allclose(W1, W2, rtol=tol(dtype), atol=tol(dtype))
    assert np.allclose(WT, W1.T, rtol=tol(dtype), atol=tol(dtype))
    assert np.allclose(W2, W + 0.02 * c.T @ dd, atol=1e-5)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("B", [1, 4, 5, 7, 10, 12])
def test_rank_update(dtype, B):
    rng = np.random.default_rng(B)
    W = rng.standard_normal((70, 130)).astype(dtype)
    c = rng.standard_normal((B, 70)).astype(dtype)
    dd = rng.standard_normal((B, 130)).astype(dtype)
    W1, W2 = W.copy(), W.copy()
    _kernels.rank_update(W1, dtype(0.3), c, dd)
    _numpy_ops.rank_update(W2, dtype(0.3), c, dd)
    assert np.allclose(W1, W2, rtol=tol(dtype), atol=10 * tol(dtype))
    assert not np.allclose(W1, W)


def test_models_on_both_backends_agree_in_float32():
    from multipred import MultiPredNet
    from multipred.data import make_synthetic
    data, _ = make_synthetic(40, dims={"visual": 30, "tactile": 10}, seed=1)
    Z = []
    for backend in ("numba", "numpy"):
        net = MultiPredNet({"visual": [12, 6], "tactile": [8, 4]}, latent=5, cause_lr=0.01,
                           weight_lr=0.002, backend=backend, seed=4)
        net.fit(data, epochs=3, progress=False)
        Z.append(net.transform(data, max_iter=50, tol=0, batch_size=7))
        assert Z[-1].dtype == np.float32
    assert np.allclose(Z[0], Z[1], rtol=1e-3, atol=1e-4)


FUSED_SHAPES = [(1, 1, 1), (3, 7, 5), (5, 8, 513), (10, 37, 1030), (12, 33, 64), (7, 3, 9)]


def _fused_inputs(dtype, shape, seed):
    B, K, J = shape
    rng = np.random.default_rng(seed)
    return (rng.standard_normal((K, J)).astype(dtype), rng.standard_normal((B, J)).astype(dtype),
            rng.standard_normal((B, K)).astype(dtype), rng.standard_normal((B, K)).astype(dtype))


@pytest.mark.parametrize("samples", [5, 2])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape", FUSED_SHAPES)
def test_cause_pass(dtype, shape, samples):
    from multipred.pcn import _fused_kernels
    B, K, J = shape
    W, dd, c, e_above = _fused_inputs(dtype, shape, B + K + J)
    outs = []
    for fn in (_fused_kernels.cause_pass, _numpy_ops.cause_pass):
        cc, back, a = c.copy(), np.empty((B, K), dtype), np.empty((B, J), dtype)
        args = (W, dd, cc, dtype(0.05), e_above, back, a, np.empty((4, B, J), dtype))
        fn(*args, samples) if fn is _fused_kernels.cause_pass else fn(*args)
        outs.append((cc, back, a))
    (c1, b1, a1), (c2, b2, a2) = outs
    assert b1.dtype == c1.dtype == a1.dtype == dtype
    scale = np.abs(dd).sum(axis=1)[:, None] * np.abs(W).max()
    assert np.all(np.abs(b1 - b2) <= tol(dtype) * scale)
    assert np.allclose(c1, c2, rtol=tol(dtype), atol=tol(dtype) * scale.max())
    assert np.allclose(c2, c - 0.05 * (2 * e_above - 2 * (dd @ W.T)), atol=1e-4)
    assert np.allclose(a1, a2, rtol=tol(dtype), atol=tol(dtype) * np.abs(c2).sum() * np.abs(W).max())
    assert np.allclose(a2, c2 @ W, atol=1e-4)


@pytest.mark.parametrize("samples", [5, 2])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("shape", FUSED_SHAPES)
def test_rank_forward_and_forward_rows(dtype, shape, samples):
    from multipred.pcn import _fused_kernels
    B, K, J = shape
    W, dd, c, c_next = _fused_inputs(dtype, shape, 7 * B + K + J)
    c_next = c_next[: max(1, B - 1)]  # the next minibatch may be smaller
    W1, W2 = W.copy(), W.copy()
    a1 = np.empty((c_next.shape[0], J), dtype)
    a2 = np.empty_like(a1)
    parts = np.empty((4, c_next.shape[0], J), dtype)
    _fused_kernels.rank_forward(W1, dtype(0.3), c, dd, c_next, a1, parts, samples)
    _numpy_ops.rank_forward(W2, dtype(0.3), c, dd, c_next, a2)
    assert np.allclose(W1, W2, rtol=tol(dtype), atol=10 * tol(dtype) * max(1, B))
    assert np.allclose(W2, W + 0.3 * c.T @ dd, atol=1e-4)
    big = tol(dtype) * (np.abs(c_next).sum(axis=1)[:, None] * np.abs(W2).max() + 1)
    assert np.all(np.abs(a1 - a2) <= 10 * big)
    assert np.allclose(a2, c_next @ W2, atol=1e-3)
    f1, f2 = np.empty_like(a1), np.empty_like(a1)
    _fused_kernels.forward_rows(c_next, W2, f1, parts, samples)
    _numpy_ops.forward_rows(c_next, W2, f2)
    assert np.all(np.abs(f1 - f2) <= 10 * big)


def test_fused_tiles_agree_and_bad_tile_is_refused():
    """Both register tiles give the same bits (the same summation order per element), and
    a tile height the kernels do not have is refused instead of computing garbage."""
    from multipred.pcn import _fused_kernels
    W, dd, c, e_above = _fused_inputs(np.float32, (10, 41, 700), 3)
    res = []
    for samples in (5, 2):
        cc, back, a = c.copy(), np.empty((10, 41), np.float32), np.empty((10, 700), np.float32)
        _fused_kernels.cause_pass(W, dd, cc, np.float32(0.1), e_above, back, a,
                                  np.empty((4, 10, 700), np.float32), samples)
        res.append((cc, back, a))
    for x, y in zip(*res):
        assert np.array_equal(x, y)
    parts = np.empty((4, 10, 700), np.float32)
    with pytest.raises(ValueError, match="must be 5 or 2"):
        _fused_kernels.forward_rows(c, W, np.empty((10, 700), np.float32), parts, 3)
    assert _fused_kernels.SAMPLES in (5, 2)


def test_vector_registers_from_features():
    from multipred._cpu import vector_registers
    assert vector_registers({"avx2", "fma", "avx512f", "avx512vl"}) == 32
    assert vector_registers({"avx2", "fma"}) == 16
    assert vector_registers(set()) == 16


def test_fused_results_do_not_depend_on_threads():
    from multipred.pcn import _fused_kernels
    from multipred.pcn._ops import numba_threads
    W, dd, c, e_above = _fused_inputs(np.float32, (10, 41, 700), 0)
    res = []
    for th in (1, 2):
        with numba_threads(th):
            cc, back, a = c.copy(), np.empty((10, 41), np.float32), np.empty((10, 700), np.float32)
            _fused_kernels.cause_pass(W, dd, cc, np.float32(0.1), e_above, back, a,
                                      np.empty((4, 10, 700), np.float32))
            res.append((cc, back, a))
    for x, y in zip(*res):
        assert np.array_equal(x, y)
