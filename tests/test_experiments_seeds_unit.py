"""Summaries over seeds, verdicts, claim margins, the stage graph and the Dask options."""

import builtins
import copy
import sys

import numpy as np
import pytest
from scipy import stats

from multipred.experiments.claims import check_claims, claim_margins
from multipred.experiments.graph import Stage, run_serial, stage_keys, topological
from multipred.experiments.seeds import across, across_seeds, value_range
from tests.test_experiments_claims import _paperlike


def test_across_matches_a_t_interval():
    vals = [0.2, 0.25, 0.31, None]
    a = across(vals)
    x = np.array(vals[:3])
    half = stats.t.ppf(0.975, 2) * x.std(ddof=1) / np.sqrt(3)
    assert a["n"] == 3 and a["values"] == vals
    assert a["mean"] == pytest.approx(x.mean()) and a["sd"] == pytest.approx(x.std(ddof=1))
    assert a["ci95"] == pytest.approx([x.mean() - half, x.mean() + half])
    one = across([0.4])
    assert one["mean"] == 0.4 and one["sd"] is None and one["ci95"] is None


def test_across_clips_the_interval_to_the_numbers_range():
    shares = [0.0, 0.02, 0.9]
    free, clipped = across(shares), across(shares, value_range("rsa/both/pooled/fraction_significant"))
    assert free["ci95"][0] < 0 and free["ci95"][1] > 1  # t = 4.3 with three seeds
    assert clipped["ci95"] == [0.0, 1.0]
    assert clipped["mean"] == free["mean"] and clipped["sd"] == free["sd"]
    assert value_range("rsa/touch/all_sets/mean_rho") == (-1.0, 1.0)
    assert value_range("reconstruction/both/visual/mean_mse") == (0.0, np.inf)
    assert value_range("roc_2_3/auc") == (0.0, 1.0)
    assert value_range("viewcells/loop_closure_quality") == (0.0, 1.0)
    assert value_range("something/else") is None
    mse = across([0.01, 0.011, 0.3], value_range("x/mean_mse"))
    assert mse["ci95"][0] == 0.0 and mse["ci95"][1] > 0.3


def _seed_metrics(models, suite="physical"):
    return {"run": {"suite": suite}, "settings": {"rsa_alpha": 0.001}, "models": models,
            "claims": check_claims(models, suite, 0.001)}


def test_margins_agree_with_the_claims_rules():
    rng = np.random.default_rng(0)
    for _ in range(30):
        m = _paperlike()
        for name in ("multipred", "jmvae-zero", "jmvae-kl"):
            for c in m[name]["rsa"].values():
                c["pooled"]["mean_rho"] = float(rng.uniform(0, 0.4))
                c["pooled"]["fraction_significant"] = float(rng.uniform(0, 1))
                c["pooled"]["p_mean_rho"] = float(10 ** rng.uniform(-6, 0))
            for r in m[name]["reconstruction"].values():
                for v in r.values():
                    v["mean_mse"] = float(rng.uniform(0, 0.1))
        m["random"]["rsa"]["both"]["pooled"]["fraction_significant"] = float(rng.uniform(0, 0.1))
        claims, margins = check_claims(m, "physical", 0.001), claim_margins(m, "physical", 0.001)
        for key, parts in margins.items():
            assert claims[key]["reproduced"] == all(v > 0 for v in parts.values()), key
        assert set(margins) == {k for k, c in claims.items() if c["reproduced"] is not None}


def test_verdicts_over_seeds():
    good = _paperlike()
    bad = copy.deepcopy(good)
    bad["multipred"]["rsa"]["tactile"]["pooled"]["mean_rho"] = 0.0  # below both JMVAEs
    out = across_seeds({0: _seed_metrics(good), 1: _seed_metrics(bad), 2: _seed_metrics(good)})
    c = out["claims"]["mpn_beats_jmvae_rsa"]
    assert (c["held_in"], c["of"], c["verdict"]) == (2, 3, "mixed")
    assert c["per_seed"] == {"0": True, "1": False, "2": True}
    # the comparison is the paired per-seed difference MultiPredNet - best JMVAE
    assert c["margins"]["tactile"]["values"] == pytest.approx([0.3 - 0.14, 0.0 - 0.14, 0.16])
    assert out["claims"]["mpn_best_visual_reconstruction"]["verdict"] == "reproduced"
    assert out["claims"]["sim_roc"]["verdict"] == "not tested"
    allbad = across_seeds({0: _seed_metrics(bad), 1: _seed_metrics(bad)})
    assert allbad["claims"]["mpn_beats_jmvae_rsa"]["verdict"] == "not reproduced"
    rho = out["models"]["multipred"]["rsa/tactile/pooled/mean_rho"]
    assert rho["values"] == [0.3, 0.0, 0.3]


def _writer(tag, calls):
    def fn(folder, paths):
        calls.append(tag)
        got = {k: (p / "v.txt").read_text() for k, p in sorted(paths.items())}
        (folder / "v.txt").write_text(tag + str(got))
        return {}
    return fn


def test_graph_keys_order_and_reuse(tmp_path):
    calls = []
    root = str(tmp_path)
    g = [Stage("b", "b", root, ("a",), {"y": 1}, _writer("b", calls)),
         Stage("a", "a", root, (), {"x": 1}, _writer("a", calls)),
         Stage("c", "c", root, ("b",), {}, _writer("c", calls), reads=("a",))]
    assert [s.id for s in topological(g)] == ["a", "b", "c"]
    res = run_serial(g)
    assert calls == ["a", "b", "c"]
    # c reads the folders of its input b and of the ancestor a it declares
    assert (res["c"].path / "v.txt").read_text().startswith("c{'a': 'a{}', 'b': ")
    assert all(r.reused for r in run_serial(g).values()) and calls == ["a", "b", "c"]
    # a changed setting changes its key and its dependants' keys, not the others'
    k1 = stage_keys(g)
    g2 = [Stage("a", "a", root, (), {"x": 2}, _writer("a", calls))] + g[:1] + g[2:]
    k2 = stage_keys(g2)
    assert all(k1[s] != k2[s] for s in "abc")
    g3 = g[:2] + [Stage("c", "c", root, ("b",), {"z": 0}, _writer("c", calls), reads=("a",))]
    k3 = stage_keys(g3)
    assert k3["a"] == k1["a"] and k3["b"] == k1["b"] and k3["c"] != k1["c"]


def test_bad_graphs_are_refused(tmp_path):
    a = Stage("a", "a", str(tmp_path), ("b",))
    with pytest.raises(ValueError, match="needs 'b', which is not in the graph"):
        topological([a])
    with pytest.raises(ValueError, match="cycle"):
        topological([a, Stage("b", "b", str(tmp_path), ("a",))])
    with pytest.raises(ValueError, match="two stages have the id 'a'"):
        topological([a, a])


def test_bad_seeds_and_engines_are_refused(tmp_path):
    from multipred.experiments import reproduce

    for seeds, msg in (([], "at least one"), ([1, 1], "distinct"), ([-1], "non-negative")):
        with pytest.raises(ValueError, match=msg):
            reproduce("sim", "quick", tmp_path, seeds=seeds)
    with pytest.raises(ValueError, match="not both"):
        reproduce("sim", "quick", tmp_path, workers=2, scheduler="tcp://x:1")


def test_missing_dask_is_one_line_naming_the_extra(monkeypatch, capsys):
    from multipred.cli import main

    real_import = builtins.__import__

    def no_dask(name, *a, **k):
        if name == "distributed" or name.startswith("distributed."):
            raise ImportError("No module named 'distributed'")
        return real_import(name, *a, **k)

    monkeypatch.delitem(sys.modules, "distributed", raising=False)
    monkeypatch.setattr(builtins, "__import__", no_dask)
    assert main(["reproduce", "--workers", "2", "--out", "/nonexistent/never", "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "pip install 'multipred[dask]'" in err


def test_cli_passes_seeds_and_workers(monkeypatch, tmp_path):
    pytest.importorskip("distributed")
    from multipred.cli import main
    from multipred.experiments import runner

    seen = {}
    monkeypatch.setattr(runner, "reproduce", lambda *a, **k: seen.update(k))
    assert main(["reproduce", "--seeds", "0", "1", "2", "--workers", "2", "--out",
                 str(tmp_path), "--quiet"]) == 0
    assert seen["seeds"] == [0, 1, 2] and seen["workers"] == 2 and seen["scheduler"] is None
    assert main(["reproduce", "--workers", "0", "--out", str(tmp_path), "--quiet"]) == 2


def test_over_seeds_figures_name_each_seeds_marker():
    pytest.importorskip("matplotlib")
    from multipred.experiments.seeds_figures import SEED_MARKERS, claims_figure, rsa_figure

    good = _paperlike()
    seeds = [3, 5, 8]
    m = {"seeds": seeds,
         "across_seeds": across_seeds({s: _seed_metrics(good) for s in seeds})}
    for make in (claims_figure, rsa_figure):
        fig, caption = make(m)
        (legend,) = fig.legends
        assert [t.get_text() for t in legend.get_texts()] == ["seed 3", "seed 5", "seed 8"]
        assert [h.get_marker() for h in legend.legend_handles] == list(SEED_MARKERS[:3])
        assert "as in the legend" in caption
