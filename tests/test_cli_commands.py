"""Every ``multipred`` command run once on a tiny simulated suite, its printed and written numbers
checked against the library called directly.

``simulate`` writes the sim suite at scale 0.01 (24 training samples, 6 test sets of 4). A
small suite written here (30 training samples, 3 test sets of 8, images of 6 x 16 pixels, so the
quick profile's layers stay cheap) serves ``train`` (each model, one epoch), ``evaluate`` (the
trained models and both controls), ``export`` and ``localise``. ``reproduce --suite physical``
runs at scale 0.1 (the smallest whose test sets of 7 samples leave their first pose) with the
random and template controls (MultiPredNet's run end to end is test_experiments_e2e.py's); on a ``dask scheduler`` with one ``dask worker`` started
here on 127.0.0.1, ``reproduce --scheduler`` reads that run's data and must give the same numbers
for the random control. ``demo`` and ``combine`` have their own tests (test_pcn_demo.py,
test_experiments_dask.py).
"""

import contextlib
import io
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pybullet")
pytest.importorskip("torch")

from multipred.analysis import pose_rdm, representation_rdm, rsa
from multipred.cli import main
from multipred.data import Dataset, Preprocessor, read_sets
from multipred.experiments.profiles import CONDITIONS
from tests.cli_fixtures import metric_numbers

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.slow  # end to end: in the default suite, not in the no-JIT one
SCALE = "0.01"


def _cli(*args):
    """Run ``multipred ARGS`` in this process; return its exit code and standard output."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main([str(a) for a in args])
    return code, buf.getvalue()


@pytest.fixture(scope="module")
def simulated(tmp_path_factory):
    out = tmp_path_factory.mktemp("suite")
    code, text = _cli("simulate", "--suite", "sim", "--scale", "0.01", "--seed", "2", "--out",
                      out, "--no-progress", "--no-diagnostics")
    assert code == 0
    return out, text


def test_simulate_prints_what_it_wrote(simulated):
    out, text = simulated
    sets = read_sets(out)
    assert list(sets) == ["train"] + [f"test{i}" for i in range(1, 7)]
    total = sum(len(d) for d in sets.values())
    assert f"{total} samples in" in text
    for name, ds in sets.items():
        row = next(line for line in text.splitlines() if line.startswith(f"{name} "))
        cells = row.split()
        lo, hi = ds.poses.min(0), ds.poses.max(0)
        assert int(cells[1]) == len(ds) == (24 if name == "train" else 4)
        assert cells[2] == f"{ds.contacts.any(axis=1).mean():.0%}"
        assert cells[3] == f"{lo[0]:.2f}..{hi[0]:.2f}" and cells[4] == f"{lo[1]:.2f}..{hi[1]:.2f}"
        assert cells[-1] == f"{name}.npz"


SHAPE = (6, 16, 3)  # small images keep the quick profile's layers cheap
N_TEST = 8


def _set(poses, rng, look):
    """Images and whisker values that follow the pose (the same ``look`` in every set)."""
    h = np.c_[poses[:, :2], np.cos(poses[:, 2]), np.sin(poses[:, 2])]
    img = np.clip(128 + 60 * np.tanh(h @ look[0]) + rng.normal(0, 8, (len(h), look[0].shape[1])),
                  0, 255).astype(np.uint8).reshape(len(h), *SHAPE)
    tac = np.tanh(h @ look[1]) + 0.05 * rng.normal(size=(len(h), 72))
    return Dataset(img, tac, poses)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """A small suite written by hand: a training walk and three test sets on one loop, set 3
    retracing set 2 (so the ROC between them and re-localisations exist)."""
    out = tmp_path_factory.mktemp("data")
    rng = np.random.default_rng(7)
    look = (rng.normal(size=(4, int(np.prod(SHAPE)))), rng.normal(size=(4, 72)))
    t = np.linspace(0, 2 * np.pi, N_TEST, endpoint=False)
    loop = np.c_[np.cos(t), np.sin(t), t + np.pi / 2]
    _set(np.c_[rng.uniform(-1.2, 1.2, (30, 2)), rng.uniform(-3, 3, 30)], rng, look).save(
        out / "train.npz")
    _set(loop + [1.5, 0, 0], rng, look).save(out / "test1.npz")
    _set(loop, rng, look).save(out / "test2.npz")
    _set(loop + np.c_[rng.normal(0, 0.03, (N_TEST, 2)), np.zeros(N_TEST)], rng, look).save(
        out / "test3.npz")
    return out


def _printed_table(text):
    """``condition -> (mean rho, % significant)`` from ``evaluate``'s table."""
    rows = {}
    for line in text.splitlines():
        cells = line.split()
        if cells and cells[0] in CONDITIONS:
            rows[cells[0]] = (float(cells[1]), float(cells[2].rstrip("%")))
    return rows


def _check_evaluation(text, got, want):
    """The JSON equals the library's result; the table shows the JSON's numbers; the pooled
    reading is the sample-weighted mean of the per-set means; the file says what wrote it."""
    from multipred.cli._output import JSON_MARK

    got = dict(got)
    assert got.pop(JSON_MARK) == "multipred evaluate"
    assert json.dumps(got, sort_keys=True) == json.dumps(want, sort_keys=True)
    table = _printed_table(text)
    assert set(table) == set(CONDITIONS)
    for c in CONDITIONS:
        pooled = got["rsa"][c]["pooled"]
        assert table[c] == (round(pooled["mean_rho"], 3),
                            round(100 * pooled["fraction_significant"], 1))
        sets = got["rsa"][c]["sets"]
        n = sum(s["n"] for s in sets.values())
        assert pooled["n"] == n == 3 * N_TEST
        assert pooled["mean_rho"] == pytest.approx(
            sum(s["mean_rho"] * s["n"] for s in sets.values()) / n, abs=1e-9)


@pytest.fixture(scope="module")
def trained(data, tmp_path_factory):
    out = data
    folders = {}
    for model in ("multipred", "jmvae-zero", "jmvae-kl"):
        folder = tmp_path_factory.mktemp(model)
        code, text = _cli("train", "--model", model, "--data", out, "--out", folder,
                          "--epochs", "1", "--seed", "3", "--no-resume")
        assert code == 0 and text.strip() == f"trained {model}; saved in {folder}"
        folders[model] = folder
    return folders


@pytest.mark.parametrize("model", ["multipred", "jmvae-zero", "jmvae-kl"])
def test_train_saves_the_model_the_library_trains(data, trained, model, tmp_path):
    from multipred.experiments.single import load_trained, train_model

    out = data
    lib = train_model(model, out, tmp_path / "lib", seed=3, epochs=1, resume=False)
    cli_entry, cli_pre = load_trained(trained[model])
    lib_entry, lib_pre = load_trained(lib)
    assert cli_pre.to_dict() == lib_pre.to_dict()
    info = json.loads((trained[model] / "entry.json").read_text())
    assert info["model"] == model and info["seed"] == 3 and info["n_train"] == 30
    assert info["profile"]["pcn" if model == "multipred" else "jmvae"]["epochs"] == 1
    x = cli_pre.transform(Dataset.load(out / "test2.npz"))
    for sub in (x, {"tactile": x["tactile"]}):
        np.testing.assert_array_equal(cli_entry.represent(sub), lib_entry.represent(sub))


@pytest.mark.parametrize("model", ["multipred", "jmvae-zero", "jmvae-kl"])
def test_evaluate_a_trained_model(data, trained, model, tmp_path):
    from multipred.experiments.single import evaluate_folder

    out = data
    js = tmp_path / "m.json"
    code, text = _cli("evaluate", "--model-dir", trained[model], "--data", out, "--out", js)
    assert code == 0 and text.startswith(f"{model} on test1 (8), test2 (8), test3 (8)")
    got = json.loads(js.read_text())
    _check_evaluation(text, got, evaluate_folder(trained[model], out))
    assert set(got["reconstruction"]) == set(CONDITIONS)


@pytest.mark.parametrize("control", ["random", "templates"])
def test_evaluate_a_control(data, control, tmp_path):
    from multipred.experiments.single import evaluate_folder

    out = data
    if control == "templates":  # template matching needs images of at least 22 x 40 pixels
        out = tmp_path / "big"
        for name, ds in read_sets(data).items():
            big = np.repeat(np.repeat(ds.visual, 4, axis=1), 4, axis=2)
            Dataset(big, ds.tactile, ds.poses).save(out / f"{name}.npz")
    js = tmp_path / "m.json"
    code, text = _cli("evaluate", "--control", control, "--data", out, "--out", js,
                      "--seed", "5")
    assert code == 0 and text.startswith(f"{control} on test1 (8)")
    got = json.loads(js.read_text())
    _check_evaluation(text, got, evaluate_folder(None, out, model=control, seed=5))
    assert got["reconstruction"] == {}
    if control == "random":  # the seed reaches the control: another seed, other numbers
        other = evaluate_folder(None, out, model=control, seed=6)
        assert other["rsa"]["both"]["pooled"]["mean_rho"] != got["rsa"]["both"]["pooled"][
            "mean_rho"]


def test_export_and_localise_match_the_runtime(data, trained, tmp_path):
    from multipred.online import replay
    from multipred.pcn import MultiPredNet
    from multipred.runtime import load, read_spec

    out = data
    f = tmp_path / "robot.npz"
    code, text = _cli("export", trained["multipred"], "--out", f, "--dtype", "float32")
    assert code == 0 and f"-> {f}" in text and "float32" in text
    net = MultiPredNet.load(trained["multipred"] / "model.npz")
    spec = read_spec(f)
    assert spec["cause_lr"] == pytest.approx(net.get_params()["cause_lr"])
    assert spec["slope"] == pytest.approx(net._slope)
    for m in net.modalities:
        np.testing.assert_array_equal(spec["latent_weights"][m], net.latent_weights[m])
    pre = Preprocessor.from_dict(json.loads((trained["multipred"] / "preprocessor.json")
                                            .read_text()))
    np.testing.assert_allclose(spec["preprocessing"]["tactile_min"], pre.tactile_min_)

    code, text = _cli("localise", "--model", f, "--data", out, "--threshold", "0.3",
                      "--max-iter", "15", "--no-amortised", "--no-progress")
    assert code == 0
    sets = read_sets(out)
    names = ["test1", "test2", "test3"]
    loc = load(f, threshold=0.3, max_iter=15, amortised=False)
    x = {m: np.concatenate([pre.transform(sets[s])[m] for s in names]) for m in net.modalities}
    steps = replay(loc, x, np.concatenate([sets[s].poses for s in names]))
    res = loc.result()
    assert f"{3 * N_TEST} samples from {', '.join(names)}" in text
    assert f"updates per sample median {np.median([r.n_iter for r in steps]):.0f}, max " \
           f"{max(r.n_iter for r in steps)}" in text
    assert f"view cells: {res.n_cells}; re-localisations: {res.relocalisations.size}" in text
    for t in res.relocalisations[:20]:
        assert f"-> cell {res.matched_cell[t]} " in text and f"distance {res.distance[t]:.3f}" \
            in text


# ---------------------------------------------------------------------- reproduce
REPRODUCE = ("reproduce", "--suite", "physical", "--profile", "quick", "--scale", "0.1",
             "--epochs", "1", "--quiet", "--seed", "4")


@pytest.fixture(scope="module")
def physical(tmp_path_factory):
    out = tmp_path_factory.mktemp("physical")
    code, _ = _cli(*REPRODUCE, "--models", "random", "templates", "--out", out)
    assert code == 0
    return out


def test_reproduce_physical_numbers_are_the_analysis_of_its_arrays(physical):
    from multipred.experiments import RunResults

    run = RunResults(physical)
    m = json.loads((physical / "metrics.json").read_text())
    assert m["run"]["suite"] == "physical" and m["test_sets"] == [f"test{i}" for i in range(1, 5)]
    assert m["settings"]["scale"] == 0.1 and m["settings"]["pcn"]["epochs"] == 1
    assert m["data"]["sizes"] == {n: len(ds) for n, ds in run.sets.items()}
    assert all(m["data"]["sizes"][s] == 7 for s in m["test_sets"])
    for name in ("random", "templates"):
        arrays = run.arrays(name)
        mm = m["models"][name]
        assert "roc_2_3" not in mm and "viewcells" not in mm
        for c in CONDITIONS:
            for s in m["test_sets"]:
                d = representation_rdm(arrays[f"z/{s}/{c}"]) if name == "random" \
                    else arrays[f"rdm/{s}/{c}"]  # the template matcher gives distances only
                res = rsa(d, pose_rdm(run.sets[s].poses), alpha=m["settings"]["rsa_alpha"],
                          n_boot=0)
                assert mm["rsa"][c]["sets"][s]["mean_rho"] == pytest.approx(res.mean_rho,
                                                                             abs=1e-6)
    report = (physical / "report.md").read_text()
    for name, label in (("random", "Random"), ("templates", "Templates")):
        rho = m["models"][name]["rsa"]["tactile"]["pooled"]["mean_rho"]
        row = next(line for line in report.splitlines()
                   if line.startswith(f"| touch only | {label} |"))
        assert row.split("|")[3].strip() == f"{rho:.3f}"


@pytest.fixture
def cluster(tmp_path):
    """A ``dask scheduler`` and one ``dask worker`` on 127.0.0.1, stopped afterwards."""
    pytest.importorskip("distributed")
    sched_file = tmp_path / "scheduler.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH",
                                                                                   "")])}
    dask = [sys.executable, "-m", "dask"]
    procs = [subprocess.Popen([*dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(sched_file)],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() or not sched_file.read_text().strip():
            assert time.monotonic() < deadline, "dask scheduler did not start in 60 s"
            assert procs[0].poll() is None, "dask scheduler exited"
            time.sleep(0.2)
        time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen([*dask, "worker", "--scheduler-file", str(sched_file),
                                       "--host", "127.0.0.1", "--nworkers", "1", "--nthreads",
                                       "1", "--no-dashboard", "--no-nanny"],
                                      env=env, stdout=subprocess.DEVNULL,
                                      stderr=subprocess.DEVNULL))
        from distributed import Client

        with Client(address, timeout=60) as client:
            client.wait_for_workers(1, timeout=60)
        yield address
    finally:
        for p in reversed(procs):
            p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait(timeout=10)


def test_reproduce_on_a_scheduler_gives_the_in_process_numbers(physical, cluster, tmp_path):
    data = next((physical / "stages").glob("data-*"))
    out = tmp_path / "on-cluster"
    code, _ = _cli(*REPRODUCE, "--models", "random", "--data", data, "--out", out,
                   "--scheduler", cluster)
    assert code == 0
    got = json.loads((out / "metrics.json").read_text())
    ref = json.loads((physical / "metrics.json").read_text())
    assert got["data"]["sizes"] == ref["data"]["sizes"]
    assert metric_numbers(got["models"]["random"]) == metric_numbers(ref["models"]["random"])
    assert got["stages"]["eval-random"]["reused"] is False
    assert re.search(r"--scheduler tcp://127\.0\.0\.1:\d+", got["run"]["command"])
