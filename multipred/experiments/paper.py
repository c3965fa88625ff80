"""The paper's reported numbers (Pearson et al. 2021; docs/protocol.md), for side-by-side
tables in the report. Fractions are given as fractions (0.6917), not percentages."""

#: physical data, all 4 test sets together (N = 292): (mean rho, fraction with p < 0.001)
PHYSICAL_RSA = {
    "both": {"multipred": (0.289, 0.6917), "jmvae-zero": (0.141, 0.4726),
             "jmvae-kl": (0.140, 0.4931)},
    "visual": {"multipred": (0.294, 0.7295), "jmvae-zero": (0.138, 0.4623),
               "jmvae-kl": (0.131, 0.4897)},
    "tactile": {"multipred": (0.279, 0.6952), "jmvae-zero": (0.036, 0.0651),
                "jmvae-kl": (0.126, 0.4418)},
}

#: simulated test sets 2 against 3, MultiPredNet representations (figure 13)
SIM_ROC = {"auc": 0.836, "best_threshold": 0.29, "precision": 0.707, "recall": 0.914,
           "f1": 0.797}

#: simulated suite: loop closures the paper reports in the view-cell memory (figure 12)
SIM_LOOP_CLOSURES = [("test2", "test3"), ("test5", "test6"), ("test5", "test1")]

#: the paper's qualitative claims, checked one by one by the report
CLAIMS = {
    "mpn_beats_jmvae_rsa": "MultiPredNet has a higher mean rho than JMVAE-zero and JMVAE-kl in all "
                           "three sensory conditions",
    "all_models_significant_visual": "every model keeps a significantly positive mean rho with "
                                     "vision only (one-sided Wilcoxon over all test samples)",
    "jmvae_zero_fails_tactile": "JMVAE-zero loses significance for most samples with touch only",
    "mpn_significant_tactile": "MultiPredNet stays significant for most samples with touch only",
    "mpn_best_visual_reconstruction": "MultiPredNet has the lowest visual reconstruction error",
    "jmvae_kl_best_tactile_reconstruction": "JMVAE-kl has the lowest tactile reconstruction error",
    "random_control_null": "random representations give (almost) no significant samples",
    "sim_all_sets_significant": "MultiPredNet's mean rho clears the per-sample significance line "
                                "(p < alpha at the set's n) in every simulated test set",
    "sim_loop_closures": "the view-cell memory finds loop closures between sets 2-3, 5-6 and 5-1",
    "sim_roc": "test sets 2 vs 3 give an ROC AUC near 0.84",
}
