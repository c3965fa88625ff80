import re

import numpy as np
import pytest

from multipred.experiments.claims import check_claims, claim_margins, mean_rho_p
from multipred.experiments.profiles import CONDITIONS, PAPER, QUICK, get_profile
from multipred.experiments.report import render_markdown


def _model(rho, frac, vis_mse=0.01, tac_mse=0.02, n=40, sets=("test1", "test2")):
    rsa = {c: {"pooled": {"mean_rho": rho[c], "fraction_significant": frac[c], "n": n * len(sets),
                          "p_mean_rho": 1e-6 if rho[c] > 0.1 else 0.5},
               "sets": {s: {"mean_rho": rho[c], "fraction_significant": frac[c], "n": n}
                        for s in sets}} for c in CONDITIONS}
    rec = {c: {"visual": {"mean_mse": vis_mse, "median_mse": vis_mse},
               "tactile": {"mean_mse": tac_mse, "median_mse": tac_mse}} for c in CONDITIONS}
    return {"rsa": rsa, "reconstruction": rec}


def _paperlike():
    same = lambda v: {c: v for c in CONDITIONS}
    return {
        "multipred": _model(same(0.3), same(0.7), vis_mse=0.01, tac_mse=0.05),
        "jmvae-zero": _model({"both": 0.14, "visual": 0.14, "tactile": 0.04},
                             {"both": 0.47, "visual": 0.46, "tactile": 0.07},
                             vis_mse=0.02, tac_mse=0.04),
        "jmvae-kl": _model(same(0.14), same(0.49), vis_mse=0.03, tac_mse=0.01),
        "random": {"rsa": _model(same(0.0), same(0.0))["rsa"], "reconstruction": {}},
    }


def test_paper_like_metrics_reproduce_every_physical_claim():
    claims = check_claims(_paperlike(), "physical", 0.001)
    tested = {k: v["reproduced"] for k, v in claims.items() if v["reproduced"] is not None}
    assert tested == {k: True for k in ("mpn_beats_jmvae_rsa", "all_models_significant_visual",
                                        "jmvae_zero_fails_tactile", "mpn_significant_tactile",
                                        "mpn_best_visual_reconstruction",
                                        "jmvae_kl_best_tactile_reconstruction",
                                        "random_control_null")}
    assert claims["sim_roc"]["reproduced"] is None


def test_claims_fail_when_the_numbers_say_so():
    m = _paperlike()
    m["jmvae-kl"]["rsa"]["tactile"]["pooled"]["mean_rho"] = 0.5
    m["multipred"]["reconstruction"]["both"]["visual"]["mean_mse"] = 1.0
    claims = check_claims(m, "physical", 0.001)
    assert claims["mpn_beats_jmvae_rsa"]["reproduced"] is False
    assert claims["mpn_best_visual_reconstruction"]["reproduced"] is False
    del m["jmvae-zero"]
    claims = check_claims(m, "physical", 0.001)
    assert claims["mpn_beats_jmvae_rsa"]["reproduced"] is None
    assert claims["jmvae_zero_fails_tactile"]["reproduced"] is None


def test_sim_claims():
    m = _paperlike()
    m["multipred"] = _model({c: 0.3 for c in CONDITIONS}, {c: 0.7 for c in CONDITIONS}, n=400)
    m["multipred"]["roc_2_3"] = {"auc": 0.8, "best_threshold": 0.3, "precision": 0.7,
                                 "recall": 0.9, "f1": 0.79, "pr_auc": 0.8,
                                 "recall_at_100_precision": 0.1, "confusion": [[1, 2], [3, 4]]}
    m["multipred"]["viewcells"] = {"threshold": 0.3, "n_cells": 10, "n_relocalisations": 5,
                                   "loop_closure_quality": 0.8,
                                   "closures": {"test3->test2": 3, "test6->test5": 1,
                                                "test5->test1": 2}}
    claims = check_claims(m, "sim", 0.001)
    assert claims["sim_roc"]["reproduced"] and claims["sim_loop_closures"]["reproduced"]
    assert claims["sim_all_sets_significant"]["reproduced"]
    m["multipred"]["viewcells"]["closures"].pop("test5->test1")
    assert check_claims(m, "sim", 0.001)["sim_loop_closures"]["reproduced"] is False


def test_mean_rho_p_matches_t_test():
    from scipy import stats

    rho, n = 0.3, 73
    t = rho * ((n - 2) / (1 - rho**2)) ** 0.5
    assert mean_rho_p(rho, n) == pytest.approx(2 * stats.t.sf(t, n - 2))


def test_every_number_in_the_report_is_in_the_metrics():
    models = _paperlike()
    m = {"run": {"suite": "physical", "profile": "quick", "seed": 0, "data": "simulated",
                 "command": "multipred reproduce", "multipred_version": "0", "commit": None},
         "settings": QUICK.to_dict(),
         "data": {"sizes": {"train": 10, "test1": 40, "test2": 40}},
         "test_sets": ["test1", "test2"], "models": models,
         "paper": {"physical_rsa": {}, "sim_roc": {}},
         "claims": check_claims(models, "physical", 0.001),
         "stages": {"data": {"seconds": 1.25, "reused": False},
                    "train-multipred": {"seconds": 30.5, "reused": False,
                                        "resumed_from_epoch": 100,
                                        "train_seconds_all_attempts": 61.75}}}
    from multipred.experiments.paper import PHYSICAL_RSA, SIM_ROC
    from multipred.experiments.report_rsa import paper_fit

    m["paper"] = {"physical_rsa": PHYSICAL_RSA, "sim_roc": SIM_ROC,
                  "rsa_reading_fit": paper_fit(0.001)}
    text = render_markdown(m, [])
    assert "`pooled_total_n` is the one" in text
    assert ("| train-multipred | 30.5 | no | resumed from epoch 100; training over all attempts "
            "61.8 s |") in text
    flat = repr(m)
    candidates = [float(x) for x in re.findall(r"-?\d+\.?\d*(?:e-?\d+)?", flat)]
    for num in re.findall(r"(?<![\w.])\d+\.\d+", text):
        value, tol = float(num), 0.5 * 10 ** -len(num.split(".")[1]) + 1e-9
        assert any(abs(c - value) <= tol or abs(100 * c - value) <= tol for c in candidates), num


def test_profiles():
    assert get_profile("paper") is PAPER and PAPER.pcn["epochs"] == 200
    assert PAPER.pcn["batch_size"] == 10 and PAPER.latent == 100
    p = QUICK.with_overrides(scale=0.02, epochs=2)
    assert p.scale == 0.02 and p.pcn["epochs"] == 2 and p.jmvae["epochs"] == 2
    assert QUICK.pcn["epochs"] != 2  # the original is untouched
    with pytest.raises(ValueError, match="unknown profile 'slow'"):
        get_profile("slow")


def test_history_columns_flattens_both_history_layouts():
    from multipred.experiments.models import history_columns

    pcn = [{"epoch": 1, "energy": 2.0, "mse": {"visual": [0.1, 0.2]}},
           {"epoch": 2, "energy": 1.5, "mse": {"visual": [0.05, 0.1]}}]
    assert history_columns(pcn) == {"energy": [2.0, 1.5], "mse/visual/0": [0.1, 0.05],
                                    "mse/visual/1": [0.2, 0.1]}
    assert history_columns({"loss": [3.0, 2.0]}) == {"loss": [3.0, 2.0]}


def test_stage_times_record_a_resumed_training_stage():
    from multipred.experiments.cache import StageResult
    from multipred.experiments.report import _stage_times

    fresh = StageResult("train-x", "k", None, False, 2.0, {"resumed_from_epoch": 0,
                                                           "train_seconds": 2.0})
    assert _stage_times(fresh) == {"seconds": 2.0, "reused": False}
    resumed = StageResult("train-x", "k", None, True, 2.0, {"resumed_from_epoch": 10,
                                                            "train_seconds": 5.5})
    assert _stage_times(resumed) == {"seconds": 2.0, "reused": True, "resumed_from_epoch": 10,
                                     "train_seconds_all_attempts": 5.5}
    unknown = StageResult("train-x", "k", None, False, 2.0, {"resumed_from_epoch": 10,
                                                             "train_seconds": None})
    assert "train_seconds_all_attempts" not in _stage_times(unknown)


# ---------------------------------------------------------------- every number a claim shows
def _distinct_run():
    """A simulated-suite run whose every number is different, so a number in the wrong place of
    a claim's evidence or rule cannot match by chance."""
    m = {
        "multipred": _model({"both": 0.31, "visual": 0.32, "tactile": 0.33},
                            {"both": 0.71, "visual": 0.72, "tactile": 0.73},
                            vis_mse=0.011, tac_mse=0.052, n=400, sets=("test1", "test2", "test3")),
        "jmvae-zero": _model({"both": 0.14, "visual": 0.15, "tactile": 0.04},
                             {"both": 0.47, "visual": 0.46, "tactile": 0.07},
                             vis_mse=0.021, tac_mse=0.041),
        "jmvae-kl": _model({"both": 0.16, "visual": 0.17, "tactile": 0.12},
                           {"both": 0.49, "visual": 0.48, "tactile": 0.44},
                           vis_mse=0.031, tac_mse=0.013),
        "random": {"rsa": _model({c: 0.02 for c in CONDITIONS},
                                 {c: 0.012 for c in CONDITIONS})["rsa"], "reconstruction": {}},
    }
    for name, p in (("multipred", 2.5e-7), ("jmvae-zero", 3.1e-5), ("jmvae-kl", 4.2e-4)):
        m[name]["rsa"]["visual"]["pooled"]["p_mean_rho"] = p
    for i, s in enumerate(("test1", "test2", "test3")):
        m["multipred"]["rsa"]["both"]["sets"][s]["mean_rho"] = 0.2 + 0.05 * i
    m["multipred"]["roc_2_3"] = {"auc": 0.8123, "best_threshold": 0.2871}
    m["multipred"]["viewcells"] = {"loop_closure_quality": 0.8125, "closures": {
        "test3->test2": 3, "test2->test3": 2, "test6->test5": 1, "test1->test5": 4}}
    return m


def _t_p(rho, n):
    from scipy import stats

    t = rho * np.sqrt((n - 2) / (1 - rho * rho))
    return 2 * stats.t.sf(abs(t), n - 2)


def test_every_claims_evidence_reads_its_own_numbers():
    from multipred.experiments.paper import CLAIMS

    claims = check_claims(_distinct_run(), "sim", 0.001)
    assert set(claims) == set(CLAIMS)
    assert all(v["text"] == CLAIMS[k] and v["reproduced"] is True for k, v in claims.items())
    rec = lambda a, b, c: "; ".join(f"{cond}: multipred {a}, jmvae-zero {b}, jmvae-kl {c}"
                                    for cond in CONDITIONS)
    p = [_t_p(0.2 + 0.05 * i, 400) for i in range(3)]
    assert {k: v["evidence"] for k, v in claims.items()} == {
        "mpn_beats_jmvae_rsa": "both: 0.310 vs 0.140 / 0.160; visual: 0.320 vs 0.150 / 0.170; "
                               "tactile: 0.330 vs 0.040 / 0.120",
        "all_models_significant_visual": "multipred p=2.5e-07, jmvae-zero p=3.1e-05, "
                                         "jmvae-kl p=0.00042",
        "jmvae_zero_fails_tactile": "7.0 % of samples significant (paper 6.51 %)",
        "mpn_significant_tactile": "73.0 % of samples significant (paper 69.52 %)",
        "mpn_best_visual_reconstruction": rec(0.011, 0.021, 0.031),
        "jmvae_kl_best_tactile_reconstruction": rec(0.052, 0.041, 0.013),
        "random_control_null": "1.2 % of samples significant; mean rho 0.020 (the shared zero "
                               "diagonal biases rowwise rho upwards at small n)",
        "sim_all_sets_significant": f"test1 0.200 (p={p[0]:.2g}), test2 0.250 (p={p[1]:.2g}), "
                                    f"test3 0.300 (p={p[2]:.2g})",
        "sim_loop_closures": "test2-test3: 5 events, test5-test6: 1 events, test1-test5: 4 "
                             "events; loop-closure quality 81.2 %",
        "sim_roc": "AUC 0.812 (paper 0.836), best threshold 0.287 (paper 0.29)",
    }
    m = _distinct_run()
    del m["multipred"]["viewcells"]["loop_closure_quality"]
    assert check_claims(m, "sim", 0.001)["sim_loop_closures"]["evidence"].endswith(
        "loop-closure quality n/a")


def test_claims_the_run_cannot_test_say_why():
    from multipred.experiments.paper import CLAIMS

    def why(models, suite="sim"):
        out = check_claims(models, suite, 0.001)
        assert set(out) == set(CLAIMS)
        return {k: v["evidence"] for k, v in out.items() if v["reproduced"] is None}

    m = _distinct_run()
    del m["jmvae-kl"]["rsa"]["tactile"]
    assert why(m) == {k: "the paper's claims are about its two senses; this run has no "
                         "condition tactile" for k in CLAIMS}
    only_mpn = {"multipred": _distinct_run()["multipred"]}
    three = "needs multipred, jmvae-zero and jmvae-kl"
    assert why(only_mpn) == {
        "mpn_beats_jmvae_rsa": three, "all_models_significant_visual": three,
        "jmvae_zero_fails_tactile": "needs jmvae-zero",
        "mpn_best_visual_reconstruction": three, "jmvae_kl_best_tactile_reconstruction": three,
        "random_control_null": "needs the random control"}
    no_mpn = {k: v for k, v in _distinct_run().items() if k != "multipred"}
    assert why(no_mpn) == {
        "mpn_beats_jmvae_rsa": three, "all_models_significant_visual": three,
        "mpn_significant_tactile": "needs multipred",
        "mpn_best_visual_reconstruction": three, "jmvae_kl_best_tactile_reconstruction": three,
        "sim_all_sets_significant": "needs multipred", "sim_loop_closures": "needs multipred",
        "sim_roc": "needs multipred"}
    sim = {k: "a claim about the simulated suite"
           for k in ("sim_all_sets_significant", "sim_loop_closures", "sim_roc")}
    assert why(_distinct_run(), "physical") == sim
    m = _distinct_run()
    del m["multipred"]["viewcells"], m["multipred"]["roc_2_3"]
    assert why(m) == {"sim_loop_closures": "no view-cell result", "sim_roc": "no ROC result"}


def test_claim_bounds_hold_strictly_as_the_paper_states_them():
    """At a bound exactly: "more than half", "fewer than half", "under 5 %", "p below alpha"
    and "higher" fail; "AUC within 0.1 of the paper's" holds."""
    def reproduced(edit):
        m = _distinct_run()
        edit(m)
        return {k: v["reproduced"] for k, v in check_claims(m, "sim", 0.001).items()}

    pooled = lambda m, name, c: m[name]["rsa"][c]["pooled"]
    assert not reproduced(lambda m: pooled(m, "jmvae-zero", "tactile").update(
        fraction_significant=0.5))["jmvae_zero_fails_tactile"]
    assert not reproduced(lambda m: pooled(m, "multipred", "tactile").update(
        fraction_significant=0.5))["mpn_significant_tactile"]
    assert not reproduced(lambda m: pooled(m, "random", "both").update(
        fraction_significant=0.05))["random_control_null"]
    assert not reproduced(lambda m: pooled(m, "jmvae-kl", "visual").update(
        p_mean_rho=0.001))["all_models_significant_visual"]
    assert not reproduced(lambda m: pooled(m, "jmvae-kl", "both").update(
        mean_rho=0.31))["mpn_beats_jmvae_rsa"]
    # one condition failing fails the claim, whichever it is
    assert not reproduced(lambda m: pooled(m, "jmvae-zero", "both").update(
        mean_rho=0.5))["mpn_beats_jmvae_rsa"]
    assert reproduced(lambda m: m["multipred"]["roc_2_3"].update(auc=0.736))["sim_roc"]
    assert not reproduced(lambda m: m["multipred"]["roc_2_3"].update(auc=0.7359))["sim_roc"]
    # a significant but negative set fails; so does a positive one that is not significant
    neg = reproduced(lambda m: m["multipred"]["rsa"]["both"]["sets"]["test2"].update(
        mean_rho=-0.3))
    assert neg["sim_all_sets_significant"] is False
    weak = reproduced(lambda m: m["multipred"]["rsa"]["both"]["sets"]["test2"].update(
        mean_rho=0.1))
    assert weak["sim_all_sets_significant"] is False
    # the loop-closure pairs count both directions
    one_way = reproduced(lambda m: m["multipred"]["viewcells"]["closures"].pop("test2->test3"))
    assert one_way["sim_loop_closures"] is True


def test_mean_rho_p_at_its_edges():
    assert np.isnan(mean_rho_p(0.5, 2))
    assert mean_rho_p(0.5, 3) == pytest.approx(_t_p(0.5, 3), rel=1e-12)
    for rho in (1.0, -1.0, 1.5):            # clipped to +-0.999999: finite, tiny p
        p = mean_rho_p(rho, 50)
        assert p == pytest.approx(_t_p(np.sign(rho) * 0.999999, 50), rel=1e-9) and p < 1e-100


def test_claim_margins_are_the_distances_of_each_rule_from_its_bound():
    from scipy import stats

    from multipred.experiments.claims import claim_margins

    t = stats.t.isf(0.001 / 2, 398)
    rho_c = t / np.sqrt(398 + t * t)
    got = claim_margins(_distinct_run(), "sim", 0.001)
    want = {
        "mpn_beats_jmvae_rsa": {"both": 0.31 - 0.16, "visual": 0.32 - 0.17,
                                "tactile": 0.33 - 0.12},
        "all_models_significant_visual": {"log10(alpha/p)": np.log10(0.001 / 4.2e-4)},
        "jmvae_zero_fails_tactile": {"0.5 - fraction": 0.5 - 0.07},
        "mpn_significant_tactile": {"fraction - 0.5": 0.73 - 0.5},
        "mpn_best_visual_reconstruction": {c: 0.021 - 0.011 for c in CONDITIONS},
        "jmvae_kl_best_tactile_reconstruction": {c: 0.041 - 0.013 for c in CONDITIONS},
        "random_control_null": {"0.05 - fraction": 0.05 - 0.012},
        "sim_all_sets_significant": {"min(mean rho - rho_critical)": 0.2 - rho_c},
        "sim_loop_closures": {"fewest events": 1.0},
        "sim_roc": {"AUC - bound": 0.8123 - (0.836 - 0.1)},
    }
    assert got.keys() == want.keys()
    for k, parts in want.items():
        assert got[k].keys() == parts.keys(), k
        for part, v in parts.items():
            assert got[k][part] == pytest.approx(v, rel=1e-9, abs=1e-12), (k, part)
    # what the run cannot test is left out
    m = _distinct_run()
    del m["multipred"]["viewcells"], m["multipred"]["roc_2_3"], m["random"]
    assert set(claim_margins(m, "sim", 0.001)) == set(want) - {
        "sim_loop_closures", "sim_roc", "random_control_null"}
    assert set(claim_margins(_distinct_run(), "physical", 0.001)) == set(want) - {
        "sim_all_sets_significant", "sim_loop_closures", "sim_roc"}
    only_zero = {"jmvae-zero": _distinct_run()["jmvae-zero"]}
    assert set(claim_margins(only_zero, "sim", 0.001)) == {"jmvae_zero_fails_tactile"}
    m = _distinct_run()
    del m["jmvae-kl"]["rsa"]["visual"]
    assert claim_margins(m, "sim", 0.001) == {}
    m = _distinct_run()
    m["multipred"]["rsa"]["both"]["sets"]["test3"]["mean_rho"] = 0.18   # the smallest set
    got = claim_margins(m, "sim", 0.001)["sim_all_sets_significant"]
    assert got["min(mean rho - rho_critical)"] == pytest.approx(0.18 - rho_c, rel=1e-9)


def test_claims_with_exactly_the_three_models_and_the_evidence_of_the_edge_cases():
    m = _distinct_run()
    del m["random"]                                   # the three models and nothing else
    claims = check_claims(m, "sim", 0.001)
    assert claims["mpn_beats_jmvae_rsa"]["reproduced"] is True
    assert claims["all_models_significant_visual"]["reproduced"] is True
    m = _distinct_run()
    for name in ("multipred", "jmvae-kl"):
        del m[name]["rsa"]["visual"], m[name]["rsa"]["tactile"]
    assert check_claims(m, "sim", 0.001)["sim_roc"]["evidence"].endswith(
        "this run has no condition visual, tactile")
    m = _distinct_run()
    m["random"]["rsa"]["both"]["pooled"]["fraction_significant"] = 0.3
    assert check_claims(m, "sim", 0.001)["random_control_null"]["evidence"].startswith(
        "30.0 % of samples significant; mean rho 0.020")


def test_claim_margins_use_the_runs_alpha_and_count_missing_directions_as_none():
    from scipy import stats

    m = _distinct_run()
    t = stats.t.isf(0.01 / 2, 398)
    got = claim_margins(m, "sim", 0.01)["sim_all_sets_significant"]
    assert got["min(mean rho - rho_critical)"] == pytest.approx(0.2 - t / np.sqrt(398 + t * t),
                                                                rel=1e-9)
    m["multipred"]["viewcells"]["closures"] = {"test3->test2": 3, "test6->test5": 2,
                                               "test1->test5": 1}
    assert claim_margins(m, "sim", 0.001)["sim_loop_closures"] == {"fewest events": 1.0}
