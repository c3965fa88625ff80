"""Modalities by name: a three-sense data set (visual, tactile, range) through preprocess, train,
evaluate, export and the runtime; the two-sense files and conditions unchanged; every refusal of
``--modalities`` by name."""

import json

import numpy as np
import pytest

from multipred.cli import main
from multipred.data import Dataset, Preprocessor
from multipred.experiments.profiles import condition_members, conditions
from tests.cli_fixtures import N, make_data, refused, tiny_profile, tiny_set

THREE = ("visual+tactile+range", "visual+tactile", "visual+range", "tactile+range",
         "visual", "tactile", "range")


def three_set(seed, n=N, limits=None):
    base = tiny_set(seed, n=n)
    rng = np.random.default_rng(100 + seed)
    meta = dict(base.meta)
    if limits is not None:
        meta["settings"] = {"infrared": {"min_range": limits[0], "max_range": limits[1]}}
    return Dataset(base.visual, base.tactile, base.poses,
                   range=rng.uniform(0.0, 0.45, (n, 9)).astype(np.float32), meta=meta)


def make_three(folder):
    folder.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(("train", "test1")):
        three_set(i, n=N if name == "train" else 5).save(folder / f"{name}.npz")
    return folder


# -- conditions ---------------------------------------------------------------------------------
def test_two_senses_keep_the_papers_three_conditions():
    assert conditions(["visual", "tactile"]) == ("both", "visual", "tactile")
    assert condition_members("both", ["visual", "tactile"]) == ["visual", "tactile"]


def test_three_senses_give_every_non_empty_subset_named_by_members():
    got = conditions(["visual", "tactile", "range"])
    assert got == THREE and len(set(got)) == 2 ** 3 - 1
    assert conditions(["tactile", "visual"]) == ("tactile+visual", "tactile", "visual")
    assert condition_members("visual+range", ["visual", "tactile", "range"]) == ["visual", "range"]
    with pytest.raises(ValueError, match="names no subset"):
        condition_members("visual+sonar", ["visual", "tactile", "range"])


# -- preprocessing ----------------------------------------------------------------------------
def test_range_is_clipped_to_the_sensor_and_scaled_like_an_independent_formula():
    ds = three_set(0, limits=(0.05, 0.25))
    pre = Preprocessor().fit(ds)
    x = pre.transform(ds)
    assert list(x) == ["visual", "tactile", "range"]
    r = ds.range.astype(np.float64)
    want = (np.minimum(np.maximum(r, 0.05), 0.25) - 0.05) / 0.20
    np.testing.assert_allclose(x["range"], want, rtol=1e-6, atol=1e-7)
    assert x["range"].min() == 0.0 and x["range"].max() == 1.0  # readings beyond both ends
    # without simulator settings: the data sheet's 4 cm to 30 cm
    plain = Preprocessor().fit(three_set(0))
    assert plain.states_["range"]["min"] == 0.04 and plain.states_["range"]["max"] == 0.30


def test_two_sense_numbers_are_unchanged_and_a_version_1_description_loads():
    ds = tiny_set(3)
    x = Preprocessor().fit(ds).transform(ds)
    assert list(x) == ["visual", "tactile"]
    t = ds.tactile.astype(np.float64)
    lo, hi = t.min(0), t.max(0)
    np.testing.assert_array_equal(x["tactile"], ((t - lo) / (hi - lo)).astype(np.float32))
    np.testing.assert_array_equal(
        x["visual"], ds.visual.reshape(len(ds), -1).astype(np.float32) / np.float32(255))
    old = {"format": "multipred.Preprocessor", "format_version": 1, "dtype": "float32",
           "eye": "left", "fitted": True, "tactile_min": lo.tolist(),
           "tactile_max": hi.tolist(), "image_shape": list(ds.image_shape)}
    back = Preprocessor.from_dict(old)
    y = back.transform(ds)
    assert list(y) == ["visual", "tactile"]
    np.testing.assert_array_equal(y["tactile"], x["tactile"])
    np.testing.assert_array_equal(y["visual"], x["visual"])
    # an old two-sense preprocessor given a three-sense set returns its own two senses
    assert list(back.transform(three_set(1))) == ["visual", "tactile"]


def test_a_dataset_file_without_range_loads_and_names_its_modalities(tmp_path):
    ds = tiny_set(0)
    back = Dataset.load(ds.save(tmp_path / "two.npz"))
    assert back == ds and back.range is None and list(back.modalities()) == ["visual", "tactile"]
    three = Dataset.load(three_set(0).save(tmp_path / "three.npz"))
    assert list(three.modalities()) == ["visual", "tactile", "range"]


def test_the_preprocessor_refuses_a_modality_by_name():
    with pytest.raises(ValueError, match="unknown modality 'sonar'.*visual, tactile, range"):
        Preprocessor(modalities=["visual", "sonar"])
    with pytest.raises(ValueError, match="no 'range' modality"):
        Preprocessor(modalities=["visual", "range"]).fit(tiny_set(0))
    pre = Preprocessor().fit(three_set(0))
    assert list(pre.transform(tiny_set(1))) == ["visual", "tactile"]  # range only when present
    with pytest.raises(ValueError, match="no 'range' modality"):
        pre.transform(tiny_set(1), ["visual", "range"])
    with pytest.raises(ValueError, match="the preprocessor has no visual_right"):
        pre.transform(three_set(1), ["visual_right"])


# -- end to end through the command line ------------------------------------------------------
@pytest.fixture
def three_model(tmp_path, monkeypatch, capsys):
    tiny_profile(monkeypatch)
    data = make_three(tmp_path / "data")
    assert main(["train", "--model", "multipred", "--data", str(data), "--out",
                 str(tmp_path / "mpn"), "--epochs", "1", "--no-resume",
                 "--amortise-samples", "6"]) == 0
    capsys.readouterr()
    return tmp_path, data, tmp_path / "mpn"


def test_three_senses_train_evaluate_export_and_run(three_model, capsys):
    from multipred import runtime

    tmp, data, model = three_model
    entry = json.loads((model / "entry.json").read_text())
    assert list(entry["profile"]["modalities"]) == ["visual", "tactile", "range"]
    assert entry["profile"]["modalities"]["range"] == [20, 10]  # the registry's sizes
    pre = Preprocessor.from_dict(json.loads((model / "preprocessor.json").read_text()))
    assert pre.fitted_modalities() == ["visual", "tactile", "range"]

    assert main(["evaluate", "--model-dir", str(model), "--data", str(data),
                 "--out", str(tmp / "metrics.json")]) == 0
    res = json.loads((tmp / "metrics.json").read_text())
    assert tuple(res["conditions"]) == THREE and tuple(res["rsa"]) == THREE
    assert all(set(res["reconstruction"][c]) == {"visual", "tactile", "range"} for c in THREE)
    printed = capsys.readouterr().out
    assert "visual+tactile+range" in printed and "tactile+range" in printed

    assert main(["evaluate", "--model-dir", str(model), "--data", str(data), "--modalities",
                 "visual", "tactile", "--out", str(tmp / "two.json")]) == 0
    assert json.loads((tmp / "two.json").read_text())["conditions"] == ["both", "visual",
                                                                        "tactile"]

    assert main(["export", str(model), "--out", str(tmp / "rt.npz"), "--dtype", "float32"]) == 0
    spec = runtime.read_spec(tmp / "rt.npz")
    assert list(spec["modalities"]) == ["visual", "tactile", "range"]
    test1 = Dataset.load(data / "test1.npz")
    want = pre.transform(test1)
    loc = runtime.load(tmp / "rt.npz", max_iter=5)
    raw = {"visual": test1.visual[0], "tactile": test1.tactile[0], "range": test1.range[0]}
    x = loc.preprocess(raw)
    for m in raw:
        np.testing.assert_allclose(x[m], want[m][0], rtol=1e-6, atol=1e-7, err_msg=m)
    r_all = loc.step(raw, raw=True)
    assert r_all.z.shape == (3,) and np.all(np.isfinite(r_all.z))
    loc.reset()
    r_sub = loc.step({"visual": raw["visual"], "range": raw["range"]}, raw=True)
    assert np.all(np.isfinite(r_sub.z)) and not np.allclose(r_sub.z, r_all.z)

    # a file of two of the three senses: the others absent, no amortised guess
    assert main(["export", str(model), "--out", str(tmp / "vr.npz"),
                 "--modalities", "visual", "range"]) == 0
    sub = runtime.read_spec(tmp / "vr.npz")
    assert list(sub["modalities"]) == ["visual", "range"] and sub["amortiser"] is None
    assert set(sub["preprocessing"]["modalities"]) == {"visual", "range"}
    r = runtime.load(tmp / "vr.npz", amortised=False, max_iter=5).step(
        {"visual": raw["visual"], "range": raw["range"]}, raw=True)
    assert np.all(np.isfinite(r.z))
    assert main(["localise", "--model", str(tmp / "rt.npz"), "--data", str(data),
                 "--modalities", "tactile", "range", "--no-progress"]) == 0


def test_a_two_sense_model_keeps_the_papers_conditions(tmp_path, monkeypatch, capsys):
    tiny_profile(monkeypatch)
    data = make_data(tmp_path / "data")
    assert main(["train", "--model", "multipred", "--data", str(data), "--out",
                 str(tmp_path / "mpn"), "--no-resume", "--no-amortise"]) == 0
    assert main(["evaluate", "--model-dir", str(tmp_path / "mpn"), "--data", str(data),
                 "--out", str(tmp_path / "m.json")]) == 0
    res = json.loads((tmp_path / "m.json").read_text())
    assert res["conditions"] == ["both", "visual", "tactile"]
    assert list(res["rsa"]) == ["both", "visual", "tactile"]


# -- refusals by name -------------------------------------------------------------------------
def test_every_modalities_refusal_names_the_modality(three_model, capsys):
    tmp, data, model = three_model
    two = make_data(tmp / "two")
    train = ["train", "--model", "multipred", "--data"]
    refused(main, capsys, train + [data, "--out", tmp / "a", "--modalities", "visual", "sonar"],
            "unknown modality 'sonar'; the known modalities are visual, tactile, range")
    refused(main, capsys, train + [data, "--out", tmp / "b", "--modalities", "range", "range"],
            "--modalities names range more than once")
    refused(main, capsys, train + [two, "--out", tmp / "c", "--modalities", "visual", "range"],
            "has no range")
    # a two-sense model asked for a sense it was not trained on
    assert main([str(a) for a in train + [two, "--out", tmp / "mpn2", "--no-resume",
                                          "--no-amortise"]]) == 0
    refused(main, capsys, ["evaluate", "--model-dir", tmp / "mpn2", "--data", data,
                           "--modalities", "visual", "range"], "has no range")
    refused(main, capsys, ["export", tmp / "mpn2", "--out", tmp / "x.npz", "--modalities",
                           "range"], "has no range")
    # the three-sense model given data that lack one of its senses
    refused(main, capsys, ["evaluate", "--model-dir", model, "--data", two],
            "set 'test1' has no range")
    assert main(["export", str(tmp / "mpn2"), "--out", str(tmp / "two.npz")]) == 0
    refused(main, capsys, ["localise", "--model", tmp / "two.npz", "--data", data,
                           "--no-amortised", "--modalities", "range"], "has no range")
    assert main(["export", str(model), "--out", str(tmp / "three.npz")]) == 0
    refused(main, capsys, ["localise", "--model", tmp / "three.npz", "--data", two,
                           "--no-progress"], "has no range")
    refused(main, capsys, ["reproduce", "--out", tmp / "run", "--data", two, "--modalities",
                           "visual", "range"], "has no range")
    refused(main, capsys, ["reproduce", "--out", tmp / "run", "--modalities", "visual",
                           "visual"], "names visual more than once")
    refused(main, capsys, ["evaluate", "--control", "templates", "--data", data,
                           "--modalities", "visual", "range"], "compares visual and tactile")


def test_the_online_localiser_applies_every_senses_preprocessing():
    from multipred.online import OnlineLocaliser
    from multipred.pcn import MultiPredNet

    ds = three_set(0, limits=(0.05, 0.25))
    pre = Preprocessor().fit(ds)
    x = pre.transform(ds)
    net = MultiPredNet(modalities={"visual": [6, 3], "tactile": [6, 3], "range": [4, 2]},
                       latent=3, seed=0)
    net.fit(x, epochs=1, progress=False)
    loc = OnlineLocaliser(net, preprocessor=pre, amortised=False, max_iter=5)
    raw = {"visual": ds.visual[2], "tactile": ds.tactile[2], "range": ds.range[2]}
    got = loc.preprocess(raw)
    for m in raw:
        np.testing.assert_allclose(got[m], x[m][2], rtol=1e-6, atol=1e-7, err_msg=m)
    assert np.all(np.isfinite(loc.step({"range": raw["range"]}, raw=True).z))


def test_a_three_sense_run_writes_its_report_with_every_condition(tmp_path):
    from dataclasses import replace

    from multipred.experiments import reproduce
    from multipred.experiments.profiles import QUICK

    data = tmp_path / "data"
    data.mkdir()
    for i, name in enumerate(("train", "test1")):  # 5 test samples: an exact Wilcoxon is cheap
        three_set(i, n=N if name == "train" else 5).save(data / f"{name}.npz")
    prof = replace(QUICK, modalities={"visual": [6, 3], "tactile": [6, 3]}, latent=3,
                   pcn={**QUICK.pcn, "epochs": 1, "max_iter": 10}, n_thresholds=20)
    res = reproduce("physical", prof, tmp_path / "run", data=data, quiet=True,
                    models=["multipred", "random"],
                    modalities=["visual", "tactile", "range"])
    models = res.metrics["models"]
    assert tuple(models["multipred"]["rsa"]) == THREE == tuple(models["random"]["rsa"])
    report = res.report.read_text()
    assert "| visual + tactile + range | MultiPredNet |" in report
    assert "| tactile + range | MultiPredNet |" in report
    claims = res.metrics["claims"].values()
    assert all(c["reproduced"] is None for c in claims)  # the paper's claims: not tested
