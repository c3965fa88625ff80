import re

import pytest

from multipred.experiments.claims import check_claims, mean_rho_p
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
