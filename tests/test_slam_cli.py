"""``multipred slam`` on a small synthetic run: files, metrics, refusals; the trial rows' maths."""

import json

import numpy as np
import pytest

from multipred.analysis import ate_rmse, read_tum
from multipred.cli import main
from multipred.data import Dataset
from multipred.experiments.slam import calibrate_threshold
from multipred.slam.se2 import between, compose, wrap


def _run_set(n=160, seed=0):
    """Two laps of a 1.2 m circle with drifting odometry, tiny images and tactile vectors."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 4 * np.pi, n)
    truth = np.column_stack([1.2 * np.cos(t), 1.2 * np.sin(t), wrap(t + np.pi / 2)])
    odo = [truth[0]]
    for i in range(1, n):
        odo.append(compose(odo[-1], between(truth[i - 1], truth[i]) + [0.0, 0.0, 0.01]))
    return Dataset(rng.integers(0, 255, (n, 4, 6, 3), dtype=np.uint8),
                   rng.random((n, 72)).astype(np.float32), truth, odometry=np.array(odo),
                   base_poses=truth, times=np.arange(n) * 1.0)


@pytest.fixture
def data_dir(tmp_path):
    _run_set().save(tmp_path / "data" / "run.npz")
    return tmp_path / "data"


@pytest.mark.parametrize("views", ["odometry", "oracle"])
def test_slam_command_writes_tum_files_metrics_and_figures(tmp_path, data_dir, views, capsys):
    out = tmp_path / "out"
    assert main(["slam", "--data", str(data_dir), "--views", views, "--out", str(out),
                 "--no-progress"]) == 0
    assert "ATE: SLAM" in capsys.readouterr().out
    ds = _run_set()
    for name, ref in (("truth", ds.base_poses), ("odometry", ds.odometry)):
        t, P = read_tum(out / f"{name}.tum")
        np.testing.assert_allclose(P[:, :2], ref[:, :2], atol=1e-12)
        np.testing.assert_array_equal(t, ds.times)
    _t, slam = read_tum(out / "slam.tum")
    m = json.loads((out / "metrics.json").read_text())
    assert m["slam"]["ate_rmse"] == pytest.approx(ate_rmse(slam, ds.base_poses))
    assert m["odometry"]["ate_rmse"] == pytest.approx(ate_rmse(ds.odometry, ds.base_poses))
    for key in ("precision", "recall", "n"):
        assert key in m["loop_closures"]
    assert set(m["latency_ms"]) >= {"median", "p95"} and "rpe" in m["slam"]
    if views == "odometry":                     # no views: dead reckoning, no closures
        assert m["slam"]["ate_rmse"] == pytest.approx(m["odometry"]["ate_rmse"], abs=1e-9)
        assert m["loop_closures"]["n"] == 0
    else:                                       # true places: closures, all of them right
        assert m["loop_closures"]["n"] > 0 and m["loop_closures"]["precision"] == 1.0
    for fig in ("trajectories.png", "experience_map.png", "ate.png"):
        assert (out / fig).stat().st_size > 1000


def test_slam_command_refusals(tmp_path, data_dir, capsys):
    assert main(["slam", "--data", str(data_dir), "--out", str(tmp_path / "o")]) == 2
    assert "--views model needs --model" in capsys.readouterr().err
    assert main(["slam", "--data", str(data_dir), "--views", "oracle", "--run", "nope",
                 "--out", str(tmp_path / "o")]) == 2
    assert "--run 'nope'" in capsys.readouterr().err


def test_threshold_rule_takes_the_quantile_of_far_pairs():
    poses = np.array([[0.0, 0, 0], [0.5, 0, 0], [3.0, 0, 0], [6.0, 0, 0]])
    D = np.array([[0, 1, 2, 3], [1, 0, 4, 5], [2, 4, 0, 6], [3, 5, 6, 0]], float)
    # pairs > 1 m apart: (0,2)=2, (0,3)=3, (1,2)=4, (1,3)=5, (2,3)=6; the pair 0.5 m apart is out
    assert calibrate_threshold(D, poses, rate=0.0) == 2.0
    assert calibrate_threshold(D, poses, rate=0.5) == 4.0
    with pytest.raises(ValueError, match="more than"):
        calibrate_threshold(D, poses, far=10.0)


def test_trial_report_over_seeds_gives_intervals_and_target_verdicts(tmp_path):
    from multipred.experiments.profiles import get_profile
    from multipred.experiments.trial import trial_graph, write_trial_report

    def row(ate, odo=1.0):
        return {"slam": {"ate_rmse": ate, "rpe": {"translation_rmse": 0.1, "delta": 10}},
                "odometry": {"ate_rmse": odo},
                "loop_closures": {"precision": 0.9, "recall": 0.5, "n": 7, "distance_tol": 0.5,
                                  "heading_tol": 1.57, "min_gap": 50},
                "latency_ms": {"median": 1.0, "p95": 2.0}, "n_steps": 100,
                "view_threshold": 0.2}
    per_seed = {0: {"odometry": row(1.0), "multipred-both": row(0.4),
                    "multipred-tactile": row(0.9)},
                1: {"odometry": row(1.0), "multipred-both": row(0.6),
                    "multipred-tactile": row(0.8)},
                2: {"odometry": row(1.0), "multipred-both": row(0.45),
                    "multipred-tactile": row(1.1)}}
    per_seed[0]["multipred-visual"] = row(0.1)   # spread: the t interval would reach below 0
    per_seed[1]["multipred-visual"] = row(3.0)
    per_seed[2]["multipred-visual"] = row(0.2)
    m = write_trial_report(tmp_path, per_seed, profile=get_profile("quick"))
    vis = m["rows"]["multipred-visual"]["ate_rmse"]
    assert vis["ci95"][0] == 0.0 and vis["ci95"][1] > vis["mean"]   # an ATE is never negative
    both = m["rows"]["multipred-both"]["ate_rmse"]
    assert both["mean"] == pytest.approx(np.mean([0.4, 0.6, 0.45]))
    lo, hi = both["ci95"]
    half = 4.302652729911275 * np.std([0.4, 0.6, 0.45], ddof=1) / np.sqrt(3)
    assert (lo, hi) == pytest.approx((both["mean"] - half, both["mean"] + half))
    text = (tmp_path / "report.md").read_text()
    assert "multipred-both: ATE / odometry 0.48" in text and "met in 2 of 3 seeds" in text
    per_seed[1]["multipred-both"] = row(0.3)
    write_trial_report(tmp_path, per_seed, profile=get_profile("quick"))
    assert "met in every seed (target <= 0.5)" in (tmp_path / "report.md").read_text()
    # the graph: one cached stage per row, rows of absent models left out
    g = trial_graph(profile=get_profile("quick"), seed=0, models=["multipred"],
                    root=tmp_path / "stages")
    names = [s.name for s in g]
    assert names[:3] == ["data", "preprocess", "train-multipred"]
    assert "slam-multipred-tactile" in names and "slam-oracle" in names
    assert "slam-jmvae-zero" not in names and "train-jmvae-zero" not in names


def test_online_views_are_the_online_localisers_stream_and_leave_the_model_alone():
    import copy

    from multipred import MultiPredNet
    from multipred.data import Preprocessor
    from multipred.experiments import slam as S
    from multipred.online import OnlineLocaliser, replay

    train, run = _run_set(60, seed=1), _run_set(40, seed=2)
    pre = Preprocessor().fit(train)
    x = pre.transform(train)
    net = MultiPredNet({"visual": [6], "tactile": [5]}, latent=4, seed=0, cause_lr=0.05)
    net.fit(x, epochs=1, batch_size=10, inference_steps=5)
    online = {"amortise_samples": 20, "warm_start": True, "amortised": True, "max_iter": 3}
    v = S.online_views(net, pre, train, run, "tactile", calibration_samples=30, online=online)
    assert net.amortiser_ is None                      # fitted on a copy
    ref = copy.deepcopy(net)
    fit = S._subsample(len(train), 20)
    ref.fit_amortiser({m: x[m][fit] for m in ref.modalities}, subsets=[["tactile"]])
    loc = OnlineLocaliser(ref, warm_start=True, amortised=True, max_iter=3)
    want = np.stack([r.z for r in replay(loc, {"tactile": pre.transform(run)["tactile"]})])
    np.testing.assert_array_equal(v["views"], want.astype(np.float64))
    idx = S._subsample(len(train), 30)
    loc = OnlineLocaliser(ref, warm_start=True, amortised=True, max_iter=3)
    zt = np.stack([r.z for r in replay(loc, {"tactile": x["tactile"][idx]})])
    assert v["threshold"] == S.calibrate_threshold(S.correlation_matrix(zt), train.poses[idx])
    both = S.online_views(net, pre, train, run, "both", calibration_samples=30, online=online)
    assert not np.allclose(both["views"], v["views"])


def test_slam_over_a_trained_multipred_is_its_online_stream(tmp_path, monkeypatch, capsys):
    """A trained folder and its exported file both map the run with online inference."""
    from multipred.experiments import slam as S
    from multipred.experiments.single import load_trained
    from tests.cli_fixtures import tiny_profile

    tiny_profile(monkeypatch)
    data = tmp_path / "data"
    _run_set(60, seed=1).save(data / "train.npz")
    _run_set(50, seed=2).save(data / "run.npz")
    assert main(["train", "--model", "multipred", "--data", str(data), "--out",
                 str(tmp_path / "m"), "--amortise-samples", "20", "--no-resume"]) == 0
    assert main(["slam", "--model", str(tmp_path / "m"), "--data", str(data), "--out",
                 str(tmp_path / "s"), "--max-iter", "2", "--no-figures", "--no-progress"]) == 0
    entry, pre = load_trained(tmp_path / "m")
    sets = {n: Dataset.load(data / f"{n}.npz") for n in ("train", "run")}
    v = S.online_views(entry.model, pre, sets["train"], sets["run"], "both",
                       online={**S.ONLINE, "max_iter": 2})
    want = S.run_slam(v["views"], sets["run"].odometry, threshold=v["threshold"])
    got = read_tum(tmp_path / "s" / "slam.tum")[1]
    np.testing.assert_allclose(got[:, :2], want["trajectory"][:, :2], atol=1e-6)
    m = json.loads((tmp_path / "s" / "metrics.json").read_text())
    assert m["view_threshold"] == pytest.approx(v["threshold"])
    assert main(["export", str(tmp_path / "m"), "--out", str(tmp_path / "w.npz")]) == 0
    assert main(["slam", "--model", str(tmp_path / "w.npz"), "--data", str(data), "--out",
                 str(tmp_path / "s2"), "--no-figures", "--no-progress"]) == 0
    m2 = json.loads((tmp_path / "s2" / "metrics.json").read_text())
    assert m2["latency_ms"]["of"].startswith("online step") and m2["n_steps"] == 50
    capsys.readouterr()
