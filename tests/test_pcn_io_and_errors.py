"""Save/load round trips, damaged files, and every bad input MultiPredNet must refuse."""

import json
import zipfile

import numpy as np
import pytest

from multipred import MultiPredNet
from multipred._io import FileFormatError
from multipred.data import make_synthetic
from multipred.pcn import TrainingDivergedError

MODS = {"visual": [10, 5], "tactile": [6, 3]}


@pytest.fixture(scope="module")
def data():
    return make_synthetic(24, dims={"visual": 20, "tactile": 8}, seed=2)[0]


@pytest.fixture
def net(data):
    return MultiPredNet(MODS, latent=4, cause_lr=0.01, weight_lr=0.002, seed=3).fit(
        data, epochs=2, batch_size=5, progress=False)


@pytest.mark.parametrize("dtype", ["float32", "float64"])
def test_round_trip_identical(tmp_path, data, dtype):
    net = MultiPredNet(MODS, latent=4, cause_lr=0.01, weight_lr=0.002, seed=3, dtype=dtype)
    net.fit(data, epochs=2, batch_size=5, progress=False)
    path = net.save(tmp_path / "model.npz")
    back = MultiPredNet.load(path)
    assert back.get_params() == net.get_params()
    assert back.input_dims_ == net.input_dims_ and back.history_ == net.history_
    assert np.array_equal(back.transform(data, max_iter=30), net.transform(data, max_iter=30))
    for m in MODS:
        assert back.weights[m][0].dtype == np.dtype(dtype)
    # continuing training from the file is identical to continuing in memory
    net.fit(data, epochs=1, batch_size=5, progress=False)
    back.fit(data, epochs=1, batch_size=5, progress=False)
    assert np.array_equal(back.latent_weights["visual"], net.latent_weights["visual"])
    lean = MultiPredNet.load(net.save(tmp_path / "lean", include_training_state=False))
    assert lean._train is None and (tmp_path / "lean.npz").exists()


def _rewrite(src, dst, edit):
    with np.load(src, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    header = json.loads(str(arrays.pop("__header__")[()]))
    edit(header, arrays)
    arrays["__header__"] = np.array(json.dumps(header))
    np.savez(dst, **arrays)


@pytest.mark.parametrize("edit, match", [
    (lambda h, a: h.update(format_version=99), "format_version"),
    (lambda h, a: h.update(format="multipred.Other"), "expected"),
    (lambda h, a: a.update(W_0_0=a["W_0_0"][:, :-1]), "shape"),
    (lambda h, a: a.update(W_0_1=a["W_0_1"].astype(np.float64)), "dtype"),
    (lambda h, a: a.pop("Wz_1"), "missing"),
    (lambda h, a: a.update(extra=np.zeros(2)), "unexpected"),
    (lambda h, a: a.update(Wz_0=np.full_like(a["Wz_0"], np.nan)), "NaN"),
    (lambda h, a: h["config"].update(latent=-1), "configuration"),
    (lambda h, a: h.pop("input_dims"), "header"),
])
def test_damaged_files_are_refused(tmp_path, net, edit, match):
    src = net.save(tmp_path / "ok.npz")
    bad = tmp_path / "bad.npz"
    _rewrite(src, bad, edit)
    with pytest.raises(FileFormatError, match=match):
        MultiPredNet.load(bad)


def test_truncated_and_missing_files(tmp_path, net):
    src = net.save(tmp_path / "ok.npz")
    raw = src.read_bytes()
    (tmp_path / "cut.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FileFormatError, match="truncated"):
        MultiPredNet.load(tmp_path / "cut.npz")
    with pytest.raises(FileNotFoundError):
        MultiPredNet.load(tmp_path / "nope.npz")
    assert zipfile.is_zipfile(src)


@pytest.mark.parametrize("kwargs, match", [
    ({"modalities": {}}, "modalities"),
    ({"modalities": {"visual": []}}, "non-empty list"),
    ({"modalities": {"visual": [10, 0]}}, r"modalities\['visual'\]\[1\]"),
    ({"modalities": {"latent": [3]}}, "reserved"),
    ({"latent": 0}, "latent"),
    ({"cause_lr": -1.0}, "cause_lr"),
    ({"weight_lr": 0}, "weight_lr"),
    ({"cause_lr": {"visual": 1e-3}}, "missing"),
    ({"weight_lr": {"visual": 1e-3, "tactile": 1e-3, "latent": 1e-3, "x": 1}}, "unknown"),
    ({"cause_lr": {"visual": 1e-3, "tactile": float("nan"), "latent": 1e-3}}, "tactile"),
    ({"activation": "tanh"}, "activation"),
    ({"leak": 1.5}, "leak"),
    ({"dtype": "int32"}, "dtype"),
    ({"cause_init": float("inf")}, "cause_init"),
    ({"backend": "gpu"}, "backend"),
    ({"seed": -3}, "seed"),
])
def test_bad_configuration_refused(kwargs, match):
    full = {"modalities": MODS, "latent": 4}
    full.update(kwargs)
    with pytest.raises(ValueError, match=match):
        MultiPredNet(**full)


def test_bad_data_refused(net, data):
    fresh = MultiPredNet(MODS, latent=4)
    with pytest.raises(ValueError, match="not fitted"):
        fresh.transform(data)
    with pytest.raises(ValueError, match="not fitted"):
        fresh.reconstruct(data)
    cases = [
        ({"visual": data["visual"], "smell": data["tactile"]}, "unknown"),
        ({"visual": data["visual"][:, :5], "tactile": data["tactile"]}, "20 features"),
        ({"visual": data["visual"][0], "tactile": data["tactile"]}, "2-D"),
        ({"visual": data["visual"][:0], "tactile": data["tactile"][:0]}, "at least 1"),
        ({"visual": data["visual"][:5], "tactile": data["tactile"]}, "different numbers"),
        ({"visual": np.where(data["visual"] > 0.9, np.nan, data["visual"]),
          "tactile": data["tactile"]}, "NaN"),
        ({"visual": np.full_like(data["visual"], np.inf), "tactile": data["tactile"]}, "NaN"),
        ({}, "empty"),
    ]
    for bad, match in cases:
        with pytest.raises(ValueError, match=match):
            net.transform(bad)
    with pytest.raises(ValueError, match="missing"):
        net.fit({"visual": data["visual"]}, epochs=1, progress=False)
    for kw, match in [({"epochs": 0}, "epochs"), ({"batch_size": -1}, "batch_size"),
                      ({"inference_steps": 1.5}, "inference_steps")]:
        with pytest.raises(ValueError, match=match):
            net.fit(data, progress=False, **kw)
    for kw, match in [({"max_iter": 0}, "max_iter"), ({"tol": -1.0}, "tol"),
                      ({"tol": "fast"}, "tol"), ({"batch_size": 0}, "batch_size"),
                      ({"tol": {"visual": [1, 1, 1]}}, "missing")]:
        with pytest.raises(ValueError, match=match):
            net.transform(data, **kw)
    with pytest.raises(ValueError, match="exactly the modalities"):
        MultiPredNet(MODS, latent=4).initialize({"visual": 3})
    with pytest.raises(ValueError, match="input_dims"):
        MultiPredNet(MODS, latent=4).initialize({"visual": 3, "tactile": 0})


def test_replaced_weights_are_used_and_checked(net, data):
    W = net.weights["tactile"][0].copy()
    net.weights["tactile"][0] = W * 0  # replace (same shape) before transform
    R = net.reconstruct({"visual": data["visual"]}, max_iter=5)
    assert np.allclose(R["tactile"], 0)
    net.weights["tactile"][0] = W[:, :-1]
    with pytest.raises(ValueError, match=r"weights\['tactile'\]\[0\] must have shape"):
        net.transform(data)
    net.weights["tactile"][0] = np.full_like(W, np.nan)
    with pytest.raises(ValueError, match="NaN"):
        net.transform(data)


def test_divergence_names_the_rate_and_restores_the_model(data):
    net = MultiPredNet(MODS, latent=4, cause_lr=0.01, weight_lr=0.002, seed=3)
    net.fit(data, epochs=1, batch_size=5, progress=False)
    before = [w.copy() for w in net.weights["visual"]]
    train_z = net._train.z.copy()
    net._weight_lr["visual"] = 1e4  # far too large: the visual energy blows up
    with pytest.raises(TrainingDivergedError, match=r"weight_lr\['visual'\]") as info:
        net.fit(data, epochs=3, batch_size=5, progress=False)
    assert "restored" in str(info.value) and isinstance(info.value, ValueError)
    assert all(np.array_equal(a, b) for a, b in zip(before, net.weights["visual"]))
    assert np.array_equal(train_z, net._train.z) and len(net.history_) == 1
    net._weight_lr["visual"] = 0.002  # the restored model trains on normally
    net.fit(data, epochs=1, batch_size=5, progress=False)
    assert len(net.history_) == 2


# ---------------------------------------------------------------------- export for the runtime
def _exported(path):
    from multipred._io import load_npz
    from multipred.runtime import FORMAT, FORMAT_VERSION

    return load_npz(path, expected_format=FORMAT, max_version=FORMAT_VERSION)


def _preprocessor(modalities=("visual", "tactile"), eye="right"):
    """A fitted preprocessing written by hand: a 2 x 4 camera and 72 tactile ranges."""
    from multipred.data import Preprocessor

    states = {"visual": {"kind": "image", "shape": [2, 4, 3]},
              "tactile": {"kind": "bounded", "min": [0.5 * i for i in range(72)],
                          "max": [0.5 * i + 2.0 for i in range(72)]}}
    return Preprocessor.from_dict({"format": "multipred.Preprocessor", "format_version": 2,
                                   "eye": eye, "fitted": True,
                                   "modalities": {m: states[m] for m in modalities}})


def test_export_of_some_modalities_keeps_the_models_order_and_their_weights(tmp_path, net):
    from multipred.export import export_model

    for asked in (["tactile"], ["tactile", "visual"]):
        header, arrays = _exported(export_model(net, tmp_path / "m.npz", dtype="float32",
                                                modalities=asked))
        names = [m for m in MODS if m in asked]  # in the model's order
        assert header["modality_order"] == names and sorted(header["modalities"]) == sorted(names)
        assert sorted(arrays) == sorted([f"W_{i}_{l}" for i, m in enumerate(names)
                                         for l in range(len(MODS[m]))]
                                        + [f"Wz_{i}" for i in range(len(names))])
        for i, m in enumerate(names):
            np.testing.assert_array_equal(arrays[f"Wz_{i}"], net.latent_weights[m])
            for l, W in enumerate(net.weights[m]):
                np.testing.assert_array_equal(arrays[f"W_{i}_{l}"], W)


def test_export_refuses_a_modality_the_model_lacks_by_the_argument_name(tmp_path, net):
    from multipred.export import export_model

    with pytest.raises(ValueError, match=r"^modalities: the model has no range \(it has "
                                         r"visual, tactile\)$"):
        export_model(net, tmp_path / "m.npz", modalities=["tactile", "range"])
    assert not (tmp_path / "m.npz").exists()


def test_float16_export_refuses_by_name_what_float16_cannot_hold(tmp_path, data, net):
    from multipred.export import _cast, export_model

    biggest = np.float32(np.finfo(np.float16).max)  # 65504: float16 holds it exactly
    net.weights["tactile"][1][0, 0] = biggest
    _, arrays = _exported(export_model(net, tmp_path / "ok.npz"))
    assert arrays["W_1_1"].dtype == np.float16 and arrays["W_1_1"][0, 0] == 65504.0
    net.weights["tactile"][1][0, 0] = np.nextafter(biggest, np.float32(np.inf))
    with pytest.raises(ValueError, match=r"^weights\['tactile'\]\[1\] holds values up to 65504"):
        export_model(net, tmp_path / "m.npz")
    net.weights["tactile"][1][0, 0] = 0.0
    net.latent_weights["visual"][2, 1] = -7e4
    with pytest.raises(ValueError, match=r"^latent_weights\['visual'\] holds values up to 70000"):
        export_model(net, tmp_path / "m.npz")
    assert export_model(net, tmp_path / "f32.npz", dtype="float32").exists()
    net.latent_weights["visual"][2, 1] = 0.0
    net.fit_amortiser(data, n_components=3, max_iter=5)
    net.amortiser_.means["visual"][0] = 1e5
    with pytest.raises(ValueError, match=r"^amortiser array A_mu_0 holds values up to 100000"):
        export_model(net, tmp_path / "m.npz")
    empty = _cast(np.zeros((3, 0), np.float32), np.dtype(np.float16), "an empty basis")
    assert empty.shape == (3, 0) and empty.dtype == np.float16


def test_export_refuses_an_unfitted_or_incomplete_preprocessor(tmp_path, net):
    from multipred.data import Preprocessor
    from multipred.export import export_model

    with pytest.raises(ValueError, match="not fitted yet"):
        export_model(net, tmp_path / "m.npz", preprocessor=Preprocessor())
    with pytest.raises(ValueError, match=r"^preprocessor holds no preprocessing of tactile, "
                                         r"which the model takes \(it has visual\)$"):
        export_model(net, tmp_path / "m.npz", preprocessor=_preprocessor(("visual",)))
    assert not (tmp_path / "m.npz").exists()


def test_export_header_records_the_preprocessing_the_source_and_the_models_dtype(tmp_path):
    from multipred.export import export_model

    net = MultiPredNet(MODS, latent=4, seed=3, dtype="float64").initialize(
        {"visual": 24, "tactile": 72})
    src = tmp_path / "trained"
    header, _ = _exported(export_model(net, tmp_path / "m.npz", preprocessor=_preprocessor(),
                                       source=src))
    lo, hi = [0.5 * i for i in range(72)], [0.5 * i + 2.0 for i in range(72)]
    assert header["preprocessing"] == {
        "tactile_min": lo, "tactile_max": hi, "image_shape": [2, 4, 3], "eye": "right",
        "modalities": {"visual": {"kind": "image", "shape": [2, 4, 3]},
                       "tactile": {"kind": "bounded", "min": lo, "max": hi}}}
    assert header["source"] == str(src) and header["model_dtype"] == "float64"
    header, _ = _exported(export_model(net, tmp_path / "n.npz", modalities=["visual"],
                                       preprocessor=_preprocessor(eye="left")))
    assert header["source"] is None and header["preprocessing"]["eye"] == "left"
    assert header["preprocessing"]["modalities"] == {"visual": {"kind": "image",
                                                                "shape": [2, 4, 3]}}


def test_load_for_export_refuses_a_trained_folder_of_another_model(tmp_path, net):
    from multipred.export import load_for_export

    folder = tmp_path / "trained"
    folder.mkdir()
    net.save(folder / "model.npz")
    (folder / "preprocessor.json").write_text(json.dumps(_preprocessor().to_dict()))
    (folder / "entry.json").write_text(json.dumps({"model": "jmvae"}))
    with pytest.raises(FileFormatError, match="holds a 'jmvae' model, not 'multipred'"):
        load_for_export(folder)
