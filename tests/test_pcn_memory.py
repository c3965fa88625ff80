"""Cache-line aligned buffers: where the model allocates, and that the address never changes
a result (the kernels must give the same bits on misaligned arrays)."""

import numpy as np
import pytest

from multipred import MultiPredNet
from multipred.pcn import _fused_kernels, _kernels, _memory
from multipred.pcn.engine import Engine


def at_offset(a, offset):
    """A copy of ``a`` whose data start ``offset`` bytes past a 64-byte boundary."""
    nbytes = a.nbytes
    buf = np.empty(nbytes + 128, np.uint8)
    start = (-buf.ctypes.data) % 64 + offset
    out = buf[start:start + nbytes].view(a.dtype).reshape(a.shape)
    out[...] = a
    assert out.ctypes.data % 64 == offset
    return out


@pytest.mark.parametrize("shape", [(0,), 7, (3, 5), (2, 3, 17), (1000, 81)])
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64, bool])
def test_allocators_align_and_keep_shape_dtype(shape, dtype):
    a = _memory.empty(shape, dtype)
    want = (shape,) if isinstance(shape, int) else shape
    assert a.shape == want and a.dtype == np.dtype(dtype) and a.flags.c_contiguous
    assert a.flags.writeable and _memory.is_aligned(a)
    f = _memory.full(shape, 1, dtype)
    assert _memory.is_aligned(f) and np.all(f == 1)
    src = np.arange(int(np.prod(want))).reshape(want).astype(dtype)
    c = _memory.copy(src[...], np.float32)
    assert _memory.is_aligned(c) and c.dtype == np.float32 and np.array_equal(c, src)


def test_take_rows_equals_fancy_indexing():
    a = np.arange(60, dtype=np.float32).reshape(12, 5)
    for rows in (np.array([3, 0, 11]), np.arange(12) % 3 == 0, np.array([], np.int64)):
        got = _memory.take_rows(a, rows)
        assert np.array_equal(got, a[rows]) and _memory.is_aligned(got)
    with pytest.raises(IndexError):
        _memory.take_rows(a, np.array([12]))
    with pytest.raises(IndexError, match="does not match the 12 rows"):
        _memory.take_rows(a, np.ones(11, bool))


def test_model_weights_workspace_and_state_are_aligned(tmp_path):
    net = MultiPredNet({"visual": [12, 5], "tactile": [4]}, latent=3, seed=0)
    net.initialize({"visual": 48, "tactile": 6})
    arrays = [W for ws in net.weights.values() for W in ws] + list(net.latent_weights.values())
    assert all(_memory.is_aligned(W) for W in arrays)
    rng = np.random.default_rng(0)
    data = {"visual": rng.random((13, 48), dtype=np.float32),
            "tactile": rng.random((13, 6), dtype=np.float32)}
    net.fit(data, epochs=1, batch_size=5, inference_steps=2, progress=False)
    path = tmp_path / "m.npz"
    net.save(path)
    back = MultiPredNet.load(path)
    assert all(_memory.is_aligned(W) for ws in back.weights.values() for W in ws)
    assert all(_memory.is_aligned(c) for cs in back._train.c.values() for c in cs)
    eng = Engine(back)
    ws = eng.workspace(7)
    bufs = [b for d in (ws.a, ws.dd, ws.back) for v in d.values() for b in v]
    bufs += [b for v in ws.e.values() for b in v if b is not None]
    bufs += list(ws.az.values()) + list(ws.backz.values()) + [ws.scratch(48)]
    assert all(_memory.is_aligned(b) for b in bufs)
    st = eng.new_state(7)
    part = st.take(np.array([6, 1, 2]))
    assert all(_memory.is_aligned(c) for cs in part.c.values() for c in cs)


def test_a_replaced_unaligned_weight_is_used_in_place():
    net = MultiPredNet({"visual": [12]}, latent=3, seed=0).initialize({"visual": 48})
    W = at_offset(net.weights["visual"][0], 16)
    net.weights["visual"][0] = W
    net.fit({"visual": np.random.default_rng(1).random((6, 48), dtype=np.float32)},
            epochs=1, batch_size=3, inference_steps=2, progress=False)
    assert net.weights["visual"][0] is W  # updated where the user put it, as documented


@pytest.mark.parametrize("offset", [4, 16, 32])
@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_fused_kernels_give_the_same_bits_at_any_address(offset, dtype):
    rng = np.random.default_rng(offset)
    B, K, J = 10, 19, 700
    W = rng.standard_normal((K, J)).astype(dtype)
    dd = rng.standard_normal((B, J)).astype(dtype)
    c = rng.standard_normal((B, K)).astype(dtype)
    e_above = rng.standard_normal((B, K)).astype(dtype)
    c_next = rng.standard_normal((B - 3, K)).astype(dtype)
    lr, alpha = dtype(0.05), dtype(0.3)

    def run(move):
        w, d, cc, ea, cn = (move(x) for x in (W, dd, c, e_above, c_next))
        back, a = move(np.zeros((B, K), dtype)), move(np.zeros((B, J), dtype))
        parts = move(np.zeros((_fused_kernels.CHUNKS, B, J), dtype))
        _fused_kernels.cause_pass(w, d, cc, lr, ea, back, a, parts)
        f = move(np.zeros((B - 3, J), dtype))
        small = (_fused_kernels.CHUNKS, B - 3, J)
        _fused_kernels.forward_rows(cn, w, f, move(np.zeros(small, dtype)))
        r = move(np.zeros((B, K), dtype))
        _kernels.rowdot(d, w, r)
        a2 = move(np.zeros((B - 3, J), dtype))
        _fused_kernels.rank_forward(w, alpha, cc, d, cn, a2, move(np.zeros(small, dtype)))
        return cc, back, a, f, r, a2, w

    aligned = run(_memory.copy)
    shifted = run(lambda x: at_offset(x, offset))
    for x, y in zip(aligned, shifted):
        assert np.array_equal(x, y)
