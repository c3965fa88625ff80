"""Export round trip: the NumPy runtime on an exported file against the package on the same model.

Needs the full package (skipped in ``tox -e runtime``, where NumPy alone is installed).
"""

import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("numba")
pytest.importorskip("scipy")

from multipred import MultiPredNet
from multipred.data import Dataset, Preprocessor
from multipred.export import export_model
from multipred.online import OnlineLocaliser
from multipred.runtime import load

SHAPE = (3, 4, 3)  # tiny images: 36 visual inputs


def _suite(n, seed):
    rng = np.random.default_rng(seed)
    h = rng.random((n, 2))
    img = np.clip(h @ rng.random((2, 36)) * 120 + rng.integers(0, 30, (n, 36)), 0, 255)
    tac = h @ rng.normal(size=(2, 72)) + 0.1 * rng.normal(size=(n, 72))
    poses = np.c_[h * 2, rng.uniform(-3, 3, n)]
    return Dataset(img.astype(np.uint8).reshape(n, *SHAPE), tac, poses)


@pytest.fixture(scope="module")
def model():
    train = _suite(50, 0)
    pre = Preprocessor().fit(train)
    X = pre.transform(train)
    net = MultiPredNet({"visual": [9, 5], "tactile": [6, 3]}, latent=4, seed=1, cause_lr=5e-3,
                       weight_lr=2e-3)
    net.fit(X, epochs=5, batch_size=10, progress=False)
    net.fit_amortiser(X, n_components=5, max_iter=100)
    return net, pre


def _sequence(pre, n=24):
    X = pre.transform(_suite(n, 3))
    samples = []
    for i in range(n):
        s = {m: a[i] for m, a in X.items()}
        if i % 5 == 3:
            s.pop("tactile")
        elif i % 7 == 4:
            s.pop("visual")
        samples.append(s)
    return samples


@pytest.mark.parametrize("warm, amortised", [(False, False), (True, False), (False, True),
                                             (True, True)])
def test_runtime_matches_the_package_on_the_same_file(tmp_path, model, warm, amortised):
    net, pre = model
    path = export_model(net, tmp_path / "m.npz", preprocessor=pre, dtype="float32")
    kw = {"threshold": 0.2, "warm_start": warm, "amortised": amortised, "max_iter": 30}
    rt, on = load(path, **kw), OnlineLocaliser(net, **kw)
    for s in _sequence(pre):
        a, b = rt.step(s), on.step(s)
        np.testing.assert_allclose(a.z, b.z, rtol=1e-4, atol=1e-5)
        assert (a.n_iter, a.start, a.cell, a.is_relocalisation) == \
            (b.n_iter, b.start, b.cell, b.is_relocalisation)


def test_float16_file_is_the_float16_rounded_model(tmp_path, model):
    net, pre = model
    path = export_model(net, tmp_path / "h.npz", preprocessor=pre, dtype="float16")
    rounded = MultiPredNet.load(net.save(tmp_path / "copy.npz"))
    for m in rounded.modalities:
        rounded.weights[m] = [W.astype(np.float16).astype(np.float32) for W in rounded.weights[m]]
        rounded.latent_weights[m] = rounded.latent_weights[m].astype(np.float16).astype(
            np.float32)
    rounded.amortiser_ = rounded.amortiser_.astype(np.float16).astype(np.float32)
    rt, on = load(path, max_iter=20), OnlineLocaliser(rounded, max_iter=20)
    for s in _sequence(pre, 10):
        np.testing.assert_allclose(rt.step(s).z, on.step(s).z, rtol=1e-4, atol=1e-5)
    assert path.stat().st_size < export_model(net, tmp_path / "f.npz", preprocessor=pre,
                                              dtype="float32").stat().st_size


def test_raw_steps_match_the_preprocessor(tmp_path, model):
    net, pre = model
    rt = load(export_model(net, tmp_path / "m.npz", preprocessor=pre), amortised=False,
              max_iter=10)
    ds = _suite(3, 9)
    X = pre.transform(ds)
    for i in range(3):
        got = rt.preprocess({"visual": ds.visual[i], "tactile": ds.tactile[i]})
        np.testing.assert_allclose(got["visual"], X["visual"][i], rtol=1e-6)
        np.testing.assert_allclose(got["tactile"], X["tactile"][i], rtol=1e-5, atol=1e-6)


def test_export_refuses_bad_arguments(tmp_path, model):
    net, _ = model
    with pytest.raises(ValueError, match="dtype"):
        export_model(net, tmp_path / "x.npz", dtype="int8")
    with pytest.raises(ValueError, match="net must be a MultiPredNet"):
        export_model({"W": 1}, tmp_path / "x.npz")
    big = MultiPredNet.load(net.save(tmp_path / "big.npz"))
    big.latent_weights["visual"][0, 0] = 1e6
    with pytest.raises(ValueError, match="float16"):
        export_model(big, tmp_path / "x.npz", dtype="float16")


def _cli(*args):
    p = subprocess.run([sys.executable, "-m", "multipred.cli", *args], check=False,
                       capture_output=True,
                       text=True, timeout=300)
    return p.returncode, p.stdout, p.stderr


def test_export_and_localise_commands(tmp_path, model):
    import json

    net, pre = model
    data = tmp_path / "data"
    _suite(50, 0).save(data / "train.npz")
    _suite(12, 4).save(data / "test1.npz")
    _suite(12, 4).save(data / "test2.npz")  # the same place again: re-localisations
    folder = tmp_path / "model"
    folder.mkdir()
    bare = MultiPredNet.load(net.save(folder / "model.npz"))
    bare.amortiser_ = None
    bare.save(folder / "model.npz")
    (folder / "preprocessor.json").write_text(json.dumps(pre.to_dict()))
    out = tmp_path / "robot.npz"
    code, so, se = _cli("export", str(folder), "--out", str(out), "--amortise", str(data),
                        "--amortise-samples", "30")
    assert code == 0, se
    assert "float16" in so and out.exists()
    code, so, se = _cli("localise", "--model", str(out), "--data", str(data), "--threshold",
                        "0.05", "--max-iter", "20", "--no-progress")
    assert code == 0, se
    assert "24 samples from test1, test2" in so and "latency median" in so
    assert "test2->test1: 12" in so
    code, _, se = _cli("localise", "--model", str(tmp_path / "none.npz"), "--data", str(data))
    assert code == 2 and "no such file" in se and "Traceback" not in se
