"""``multipred train`` (``train_model``) keeps checkpoints keyed by what training depends on:
an interrupted run continues exactly, a changed setting starts afresh."""

from dataclasses import replace

import numpy as np
import pytest

from multipred.data import Dataset
from multipred.experiments import models as models_mod
from multipred.experiments import single
from multipred.experiments.profiles import QUICK
from multipred.pcn import MultiPredNet


@pytest.fixture
def setup(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    n = 24
    ds = Dataset(rng.integers(0, 255, (n, 4, 5, 3), dtype=np.uint8),
                 rng.random((n, 72)).astype(np.float32),
                 np.column_stack([rng.random((n, 2)), rng.uniform(-3, 3, n)]))
    path = tmp_path / "train.npz"
    ds.save(path)
    prof = replace(QUICK, modalities={"visual": [12, 6], "tactile": [6, 3]}, latent=4,
                   pcn={**QUICK.pcn, "epochs": 4, "max_iter": 20})
    monkeypatch.setattr(single, "get_profile", lambda name: prof)
    monkeypatch.setattr(models_mod, "CHECKPOINT_EVERY", 1)
    return path


def _weights(folder):
    net = MultiPredNet.load(folder / "model.npz")
    return [w for m in sorted(net.weights) for w in net.weights[m]]


def _interrupted(monkeypatch, at_call):
    real_fit, calls = MultiPredNet.fit, []

    def flaky_fit(self, *a, **k):
        calls.append(1)
        if len(calls) == at_call:
            raise KeyboardInterrupt("stopped")
        return real_fit(self, *a, **k)

    monkeypatch.setattr(MultiPredNet, "fit", flaky_fit)
    return real_fit


def test_interrupted_train_resumes_exactly(setup, tmp_path, monkeypatch):
    ref = single.train_model("multipred", setup, tmp_path / "ref", resume=False)
    assert not (ref / "checkpoints").exists()

    real_fit = _interrupted(monkeypatch, 3)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        single.train_model("multipred", setup, out)
    (_ckpt,) = (out / "checkpoints").glob("*/checkpoint.npz")
    monkeypatch.setattr(MultiPredNet, "fit", real_fit)
    calls = []
    monkeypatch.setattr(MultiPredNet, "fit",
                        lambda self, *a, **k: calls.append(1) or real_fit(self, *a, **k))
    single.train_model("multipred", setup, out)
    assert len(calls) == 2  # epochs 3 and 4 only: epochs 1-2 came from the checkpoint
    assert not (out / "checkpoints").exists()
    for a, b in zip(_weights(ref), _weights(out)):
        np.testing.assert_array_equal(a, b)


def test_changed_seed_does_not_resume_a_stale_checkpoint(setup, tmp_path, monkeypatch):
    real_fit = _interrupted(monkeypatch, 3)
    out = tmp_path / "out"
    with pytest.raises(KeyboardInterrupt):
        single.train_model("multipred", setup, out, seed=0)
    monkeypatch.setattr(MultiPredNet, "fit", real_fit)
    single.train_model("multipred", setup, out, seed=1)
    fresh = single.train_model("multipred", setup, tmp_path / "fresh", seed=1, resume=False)
    for a, b in zip(_weights(fresh), _weights(out)):
        np.testing.assert_array_equal(a, b)
