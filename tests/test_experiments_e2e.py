"""The quick profile end to end (reduced scale), resumption, and the CLI around it."""

import json
import re
import subprocess
import sys

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("torch")

from multipred.experiments import RunResults, reproduce

SCALE, EPOCHS = 0.05, 4


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("quick")
    res = reproduce("sim", "quick", out, scale=SCALE, epochs=EPOCHS, quiet=True)
    assert all(not s["reused"] for s in res.stages.values())
    return out


@pytest.mark.slow
def test_every_artefact_exists(run_dir):
    report = (run_dir / "report.md").read_text()
    metrics = json.loads((run_dir / "metrics.json").read_text())
    assert set(metrics["models"]) == {"multipred", "jmvae-zero", "jmvae-kl", "random", "templates"}
    for name, m in metrics["models"].items():
        assert set(m["rsa"]) == {"both", "visual", "tactile"}, name
        assert len(m["rsa"]["both"]["sets"]) == 6, name
        for cond in m["rsa"].values():  # the three readings of RSA over all test sets
            for reading in ("pooled", "all_sets", "pooled_total_n"):
                assert cond[reading]["n"] == 120 and -1 <= cond[reading]["mean_rho"] <= 1
    for name in ("multipred", "jmvae-zero", "jmvae-kl"):
        assert metrics["models"][name]["reconstruction"]["visual"]["tactile"]["mean_mse"] >= 0
    assert "roc_2_3" in metrics["models"]["multipred"]
    assert "viewcells" in metrics["models"]["multipred"]
    figures = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report)
    assert len(figures) >= 8
    for f in figures:
        assert (run_dir / f).stat().st_size > 1000, f
    assert set(metrics["stages"]) >= {"data", "preprocess", "train-multipred", "eval-multipred",
                                      "figures"}
    assert len(metrics["claims"]) >= 8 and "## Stage wall times" in report
    data = metrics["data"]  # what each set's senses hold, before any model
    assert set(data["sizes"]) == {"train"} | {f"test{i}" for i in range(1, 7)}
    for name, d in data["diagnostics"].items():
        assert {"n", "contact_share", "whiskers_per_contact", "rsa", "above_random"} <= set(d)
        # the simulated robot's infrared ring is the third sense (a set whose ranges never
        # change has no range RSA)
        assert {"tactile", "visual", "random"} <= set(d["rsa"]) <= {
            "tactile", "visual", "range", "random"}, name
        assert ("range" in d["rsa"]) == ("range" in d["above_random"]), name
    assert "range" in data["diagnostics"]["train"]["rsa"]
    assert "## The data: what each sense holds before any model" in report
    assert "range alone" in report


@pytest.mark.slow
def test_report_numbers_come_from_metrics(run_dir):
    report = (run_dir / "report.md").read_text()
    metrics = json.loads((run_dir / "metrics.json").read_text())
    pooled = metrics["models"]["multipred"]["rsa"]["both"]["pooled"]
    assert f"{pooled['mean_rho']:.3f}" in report
    roc = metrics["models"]["multipred"]["roc_2_3"]
    if roc is None:  # short paths that never meet: the report says why
        assert metrics["models"]["multipred"]["roc_2_3_skipped"] in report
    else:
        assert f"{roc['auc']:.3f}" in report


@pytest.mark.slow
def test_multipred_beats_the_random_control(run_dir):
    m = RunResults(run_dir).metrics["models"]
    mpn = m["multipred"]["rsa"]["both"]["pooled"]["mean_rho"]
    rnd = m["random"]["rsa"]["both"]["pooled"]["mean_rho"]
    assert mpn > rnd + 0.1, (mpn, rnd)


@pytest.mark.slow
def test_second_run_resumes_without_recomputing(run_dir):
    p = subprocess.run([sys.executable, "-m", "multipred.cli", "reproduce", "--suite", "sim",
                        "--profile", "quick", "--scale", str(SCALE), "--epochs", str(EPOCHS),
                        "--out", str(run_dir)], check=False, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    lines = [ln for ln in p.stdout.splitlines() if ln.split(":")[0] in
             {"data", "preprocess", "figures"} or ln.startswith(("train-", "eval-"))]
    assert lines and all(": reused " in ln for ln in lines), p.stdout


@pytest.mark.slow
def test_changed_setting_reruns_only_dependants(run_dir, tmp_path):
    import shutil

    copy = tmp_path / "copy"
    shutil.copytree(run_dir, copy)
    res = reproduce("sim", "quick", copy, scale=SCALE, epochs=EPOCHS, quiet=True,
                    models=["multipred", "random"])
    assert all(s["reused"] for k, s in res.stages.items() if k != "figures")
    res = reproduce("sim", "quick", copy, scale=SCALE, epochs=EPOCHS + 1, quiet=True,
                    models=["multipred", "random"])
    st = res.stages
    assert st["data"]["reused"] and st["preprocess"]["reused"] and st["eval-random"]["reused"]
    assert not st["train-multipred"]["reused"] and not st["eval-multipred"]["reused"]


@pytest.mark.slow
def test_train_and_evaluate_commands(run_dir, tmp_path):
    data = next((run_dir / "stages").glob("data-*"))
    model_dir = tmp_path / "mpn"
    p = subprocess.run([sys.executable, "-m", "multipred.cli", "train", "--model", "multipred",
                        "--data", str(data), "--out", str(model_dir), "--epochs", "1"],
                       check=False, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    out_json = tmp_path / "m.json"
    p = subprocess.run([sys.executable, "-m", "multipred.cli", "evaluate", "--model-dir",
                        str(model_dir), "--data", str(data), "--out", str(out_json)],
                       check=False, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    assert "mean rho" in p.stdout
    got = json.loads(out_json.read_text())
    # train's default: every sense the simulated sets hold, so 7 drop-out conditions
    assert got["modalities"] == ["visual", "tactile", "range"]
    assert tuple(got["rsa"]) == ("visual+tactile+range", "visual+tactile", "visual+range",
                                 "tactile+range", "visual", "tactile", "range")
    # a data set of another image size is refused with a clear message, not a traceback
    from multipred.data import Dataset

    ds = Dataset.load(data / "test1.npz")
    bad = tmp_path / "bad"
    bad.mkdir()
    fields = {k: getattr(ds, k) for k in ("tactile", "poses", "range")}
    small = Dataset(visual=ds.visual[:, ::2, ::2], **fields, meta=dict(ds.meta))
    small.save(bad / "test1.npz")
    p = subprocess.run([sys.executable, "-m", "multipred.cli", "evaluate", "--model-dir",
                        str(model_dir), "--data", str(bad / "test1.npz")],
                       check=False, capture_output=True, text=True, timeout=600)
    assert p.returncode == 2
    assert "the preprocessor was fitted on (45, 80, 3)" in p.stderr
    assert "Traceback" not in p.stderr
