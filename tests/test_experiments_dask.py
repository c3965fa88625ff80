"""Several seeds, serially and on a 2-worker Dask LocalCluster with a worker killed mid-run.

A tiny profile (small layers, 2 epochs, 10 inference iterations) keeps this to about a minute.
"""

import json
import os
import signal
from dataclasses import replace

import pytest

pytest.importorskip("pybullet")
pytest.importorskip("distributed")

from multipred.experiments import reproduce
from multipred.experiments import stages as stages_mod
from multipred.experiments.profiles import QUICK
from tests.cli_fixtures import metric_numbers

TINY = replace(QUICK, scale=0.05, modalities={"visual": [16, 8], "tactile": [8, 4]}, latent=6,
               pcn={**QUICK.pcn, "epochs": 2, "max_iter": 10}, models=("multipred", "random"))
SEEDS = [0, 1]


@pytest.fixture(scope="module")
def serial(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    res = reproduce("sim", TINY, out, seeds=SEEDS, quiet=True)
    return out, res


@pytest.mark.slow
def test_seeds_layout_and_summary(serial):
    out, _ = serial
    m = json.loads((out / "metrics.json").read_text())
    assert m["seeds"] == SEEDS and set(m["per_seed"]) == {"0", "1"}
    for s in SEEDS:
        assert (out / f"seed-{s}" / "report.md").exists()
        seed_m = json.loads((out / f"seed-{s}" / "metrics.json").read_text())
        assert seed_m["run"]["seed"] == s and metric_numbers(seed_m) == metric_numbers(m["per_seed"][str(s)])
    a = m["across_seeds"]["models"]["multipred"]["rsa/both/all_sets/mean_rho"]
    vals = [m["per_seed"][str(s)]["models"]["multipred"]["rsa"]["both"]["all_sets"]["mean_rho"]
            for s in SEEDS]
    assert a["values"] == vals and a["mean"] == pytest.approx(sum(vals) / 2)
    assert vals[0] != vals[1]  # the data and model seeds follow the seed
    c = m["across_seeds"]["claims"]["random_control_null"]
    held = [m["per_seed"][str(s)]["claims"]["random_control_null"]["reproduced"] for s in SEEDS]
    assert (c["held_in"], c["of"]) == (sum(held), 2)
    report = (out / "report.md").read_text()
    assert "held in" in report and "seed-1/report.md" in report
    assert (out / "figures" / "claims_over_seeds.png").stat().st_size > 1000
    from multipred.experiments import RunResults

    r = RunResults(out)
    assert r.seeds == SEEDS and r.models == ["multipred", "random"]
    assert r.seed(1).metrics["run"]["seed"] == 1
    with pytest.raises(ValueError, match="not one of"):
        r.seed(7)


@pytest.mark.slow
def test_one_seed_is_the_plain_run(serial, tmp_path):
    out, _ = serial
    single = reproduce("sim", TINY, tmp_path, seeds=[1], quiet=True)
    assert (tmp_path / "stages").is_dir() and not (tmp_path / "seed-1").exists()
    many = json.loads((out / "metrics.json").read_text())["per_seed"]["1"]
    assert metric_numbers(single.metrics) == metric_numbers(many)


@pytest.mark.slow
def test_dask_with_a_killed_worker_gives_the_serialmetric_numbers(serial, tmp_path, monkeypatch):
    out, _ = serial
    flag = tmp_path / "killed"
    real = stages_mod.make_train

    def train_then_die_once(folder, paths, **kw):
        # the first attempt at seed 1's training kills its own worker process
        if kw["seed"] == 1 and not flag.exists():
            flag.write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
        return real(folder, paths, **kw)

    monkeypatch.setattr(stages_mod, "make_train", train_then_die_once)
    dist = tmp_path / "dask"
    res = reproduce("sim", TINY, dist, seeds=SEEDS, quiet=True, workers=2)
    assert flag.exists() and int(flag.read_text()) != os.getpid()  # a worker died
    assert not res.stages["seed-1/train-multipred"]["reused"]
    ref = json.loads((out / "metrics.json").read_text())
    got = json.loads((dist / "metrics.json").read_text())
    assert metric_numbers(got["per_seed"]) == metric_numbers(ref["per_seed"])
    assert metric_numbers(got["across_seeds"]) == metric_numbers(ref["across_seeds"])
    # nothing half-done is left behind: every stage folder has its record
    assert not list((dist / "seed-1" / "stages").glob(".*.partial"))


@pytest.mark.slow
def test_runs_made_separately_combine_into_the_report_over_seeds(serial, tmp_path):
    from multipred.cli import main
    from multipred.experiments.combine import combine_runs

    out, _ = serial
    ref = json.loads((out / "metrics.json").read_text())
    # the two seed folders as if computed on two machines: copied, without their stage caches
    two = tmp_path / "two"
    m = combine_runs(two, [out / "seed-1", out / "seed-0"], command="test")
    assert m["seeds"] == SEEDS
    assert metric_numbers(m["across_seeds"]) == metric_numbers(ref["across_seeds"])
    assert metric_numbers(m["per_seed"]) == metric_numbers(ref["per_seed"])
    assert (two / "seed-1" / "report.md").read_text() == (out / "seed-1" / "report.md").read_text()
    assert (two / "seed-1" / "figures").is_dir() and not (two / "seed-1" / "stages").exists()
    claims = [ln for ln in (out / "report.md").read_text().splitlines() if ln.startswith("| ")]
    assert claims == [ln for ln in (two / "report.md").read_text().splitlines()
                      if ln.startswith("| ")]
    assert (two / "figures" / "claims_over_seeds.png").stat().st_size > 1000
    # a third seed computed later joins the run over seeds, linked rather than copied
    single = reproduce("sim", TINY, tmp_path / "s2", seeds=[2], quiet=True)
    three = tmp_path / "three"
    assert main(["combine", str(out), str(tmp_path / "s2"), "--out", str(three), "--link"]) == 0
    got = json.loads((three / "metrics.json").read_text())
    assert got["seeds"] == [0, 1, 2] and (three / "seed-2").is_symlink()
    assert (three / "seed-2" / "stages").is_dir()  # the link reaches the run itself
    assert metric_numbers(got["per_seed"]["2"]) == metric_numbers(single.metrics)
    vals = got["across_seeds"]["models"]["multipred"]["rsa/both/all_sets/mean_rho"]["values"]
    assert vals[:2] == ref["across_seeds"]["models"]["multipred"]["rsa/both/all_sets/mean_rho"][
        "values"] and len(vals) == 3
    assert got["run"]["command"].startswith("multipred combine ")
