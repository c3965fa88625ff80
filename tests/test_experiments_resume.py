"""An interrupted training stage resumes from its checkpoint and ends where an uninterrupted
one does (MultiPredNet saves its training causes and RNG state, so resumption is exact)."""

import json
from dataclasses import replace

import numpy as np
import pytest

from multipred.data import make_synthetic
from multipred.experiments import models as models_mod
from multipred.experiments.cache import StageCache
from multipred.experiments.models import make_entry
from multipred.experiments.profiles import QUICK


@pytest.fixture
def small():
    prof = replace(QUICK, modalities={"visual": [12, 6], "tactile": [6, 3]}, latent=4,
                   pcn={**QUICK.pcn, "epochs": 4, "max_iter": 20})
    data, _ = make_synthetic(30, {"visual": 20, "tactile": 8}, seed=1)
    return prof, {k: v.astype(np.float32) for k, v in data.items()}


def _interrupt_then_resume(tmp_path, monkeypatch, model_cls, name, prof, data):
    """Train ``name`` as a cached stage with a checkpoint every epoch; the first attempt is
    interrupted at the third ``fit`` chunk, the second must resume. Returns the stage result."""
    monkeypatch.setattr(models_mod, "CHECKPOINT_EVERY", 1)
    real_fit, calls = model_cls.fit, []

    def flaky_fit(self, *a, **k):
        calls.append(1)
        if len(calls) == 3:
            raise KeyboardInterrupt("stopped mid-run")
        return real_fit(self, *a, **k)

    def stage(folder):
        entry = make_entry(name, prof, 0, (1, 1, 1))
        summary = entry.fit(data, scratch=folder)
        entry.save(folder)
        return {"resumed_from_epoch": summary["resumed_from_epoch"],
                "epochs": summary["epochs"], "train_seconds": summary["train_seconds"]}

    monkeypatch.setattr(model_cls, "fit", flaky_fit)
    with pytest.raises(KeyboardInterrupt):
        StageCache(tmp_path, log=None).run("train", {"a": 1}, stage)
    # the interrupted attempt left its checkpoint and the seconds spent on its two epochs
    (record,) = tmp_path.glob(".train-*.partial/checkpoint.*.json")
    first = json.loads(record.read_text())
    assert first["epochs"] == 2 and first["seconds"] > 0
    monkeypatch.setattr(model_cls, "fit", real_fit)
    res = StageCache(tmp_path, log=None).run("train", {"a": 1}, stage)
    assert res.summary.pop("train_seconds") > first["seconds"]  # both attempts counted
    return res


def test_interrupted_training_resumes_exactly(tmp_path, small, monkeypatch):
    from multipred.pcn import MultiPredNet

    prof, data = small
    monkeypatch.setattr(models_mod, "CHECKPOINT_EVERY", 1)
    reference = make_entry("multipred", prof, 0, (1, 1, 1))
    reference.fit(data)

    res = _interrupt_then_resume(tmp_path, monkeypatch, MultiPredNet, "multipred", prof, data)
    assert res.summary == {"resumed_from_epoch": 2, "epochs": 4}
    assert not list(res.path.glob("checkpoint.*"))
    resumed = make_entry("multipred", prof, 0, (1, 1, 1))
    resumed.load(res.path)
    for m in data:
        for w_a, w_b in zip(reference.model.weights[m], resumed.model.weights[m]):
            np.testing.assert_array_equal(w_a, w_b)
    np.testing.assert_array_equal(reference.represent(data), resumed.represent(data))


def test_interrupted_jmvae_training_resumes_exactly(tmp_path, small, monkeypatch):
    pytest.importorskip("torch")
    from multipred.baselines import JMVAE

    prof, data = small
    prof = replace(prof, jmvae={"epochs": 3, "batch_size": 10, "alpha": 0.1,
                                "warmup_epochs": 1})
    monkeypatch.setattr(models_mod, "CHECKPOINT_EVERY", 1)
    reference = make_entry("jmvae-kl", prof, 0, (1, 1, 1))
    reference.fit(data)

    res = _interrupt_then_resume(tmp_path, monkeypatch, JMVAE, "jmvae-kl", prof, data)
    assert res.summary == {"resumed_from_epoch": 2, "epochs": 3}
    resumed = make_entry("jmvae-kl", prof, 0, (1, 1, 1))
    resumed.load(res.path)
    assert resumed.model.n_epochs_ == 3
    a, b = reference.model._net.state_dict(), resumed.model._net.state_dict()
    assert list(a) == list(b)
    for k in a:
        np.testing.assert_array_equal(a[k].numpy(), b[k].numpy(), err_msg=k)
    # the exported model file carries no optimiser state; the checkpoint did
    import torch

    assert "training" not in torch.load(res.path / "model.pt", weights_only=True)


def test_jmvae_checkpoint_keeps_adam_state(tmp_path, small):
    pytest.importorskip("torch")
    from multipred.baselines import JMVAE

    _, data = small
    kw = {"kind": "zero", "modalities": {"visual": [12, 6], "tactile": [6, 3]}, "latent": 4,
          "seed": 3}
    whole = JMVAE(**kw).fit(data, epochs=3, batch_size=10, progress=False)
    part = JMVAE(**kw).fit(data, epochs=2, batch_size=10, progress=False)
    part.save(tmp_path / "ck.pt", training_state=True)
    part.save(tmp_path / "plain.pt")
    cont = JMVAE.load(tmp_path / "ck.pt").fit(data, epochs=1, batch_size=10, progress=False)
    fresh = JMVAE.load(tmp_path / "plain.pt").fit(data, epochs=1, batch_size=10, progress=False)
    w = {k: v.numpy() for k, v in whole._net.state_dict().items()}
    for k, v in cont._net.state_dict().items():
        np.testing.assert_array_equal(w[k], v.numpy(), err_msg=k)
    # without the training state Adam restarts: the weights differ
    assert any(not np.array_equal(w[k], v.numpy()) for k, v in fresh._net.state_dict().items())
    assert cont.history_["loss"] == pytest.approx(whole.history_["loss"], rel=0, abs=0)
