"""Data diagnostics: contact statistics and raw-feature RSA against float64 oracles."""

import warnings

import numpy as np
import pytest
from scipy import stats

from multipred.analysis.controls import random_control
from multipred.analysis.diagnostics import (
    _constant_rows,
    contact_statistics,
    data_diagnostics,
    format_diagnostics,
    set_diagnostics,
)


def _poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-1, 1, n), rng.uniform(-3, 3, n)])


def _place_code(poses, seed=1):
    """Features that code place: Gaussian bumps of position and heading, plus a little noise."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform([-2, -1], [2, 1], (30, 2))
    d2 = ((poses[:, None, :2] - centres[None]) ** 2).sum(-1)
    f = np.exp(-d2 / 0.5)
    return np.hstack([f, np.cos(poses[:, 2:]), np.sin(poses[:, 2:])]) + 0.01 * rng.normal(
        size=(len(poses), 32))


def test_contact_statistics_by_hand():
    c = np.zeros((5, 24), bool)
    c[0, :3] = True
    c[2, :9] = True
    out = contact_statistics(c)
    assert out["contact_share"] == pytest.approx(2 / 5)
    assert out["whiskers_per_contact"] == pytest.approx(6.0)
    assert np.isnan(contact_statistics(np.zeros((3, 24), bool))["whiskers_per_contact"])
    assert contact_statistics(c.astype(int)) == out
    with pytest.raises(ValueError, match="contacts must be boolean"):
        contact_statistics(np.full((2, 24), 0.5))


def _oracle_rowwise_rho(x, poses):
    """Independent float64 oracle: 1 - Pearson RDM, pose RDM, scipy Spearman per row."""
    D = 1.0 - np.corrcoef(x.astype(np.float64))
    dxy = np.hypot(poses[:, None, 0] - poses[None, :, 0], poses[:, None, 1] - poses[None, :, 1])
    dth = np.abs((poses[:, None, 2] - poses[None, :, 2] + np.pi) % (2 * np.pi) - np.pi)
    P = dxy + 0.3 * dth
    return np.array([stats.spearmanr(D[i], P[i])[0] for i in range(len(x))])


def test_rsa_matches_an_independent_oracle_and_place_code_beats_random():
    poses = _poses(40)
    feats = {"tactile": _place_code(poses), "visual": np.random.default_rng(5).random((40, 50))}
    contacts = np.random.default_rng(2).random((40, 24)) < 0.3
    summary, rho = set_diagnostics(feats, poses, contacts, seed=3)
    oracle = _oracle_rowwise_rho(feats["tactile"], poses)
    np.testing.assert_allclose(rho["tactile"], oracle, atol=1e-5)
    assert summary["rsa"]["tactile"]["mean_rho"] == pytest.approx(oracle.mean(), abs=1e-5)
    # a place code is far above the random control; noise features are not
    assert summary["rsa"]["tactile"]["mean_rho"] > 0.3
    assert summary["above_random"]["tactile"] < 1e-3
    p_noise = stats.wilcoxon(rho["visual"], rho["random"], alternative="greater").pvalue
    assert summary["above_random"]["visual"] == pytest.approx(p_noise)
    assert summary["above_random"]["visual"] > 1e-3
    assert summary["n"] == 40 and summary["contact_share"] == contact_statistics(contacts)[
        "contact_share"]
    assert set(summary["rsa"]) == {"tactile", "visual", "random"}


def test_constant_rows_are_left_out_of_the_rsa_and_counted():
    poses = _poses(20, seed=6)
    feats = {"tactile": _place_code(poses), "visual": np.random.default_rng(7).random((20, 30))}
    feats["visual"][[3, 11]] = 0.5  # two frames filled by one uniform wall
    contacts = np.zeros((20, 24), bool)
    contacts[:5, 0] = True
    summary, rho = set_diagnostics(feats, poses, contacts)
    assert summary["n"] == 18 and summary["n_constant"] == 2 and len(rho["tactile"]) == 18
    assert summary["contact_share"] == 0.25  # contact statistics over every sample
    keep = np.setdiff1d(np.arange(20), [3, 11])
    np.testing.assert_allclose(rho["tactile"], _oracle_rowwise_rho(feats["tactile"][keep],
                                                                   poses[keep]), atol=1e-5)
    feats["visual"][:] = 1.0
    with pytest.raises(ValueError, match="non-constant features"):
        set_diagnostics(feats, poses)


def test_suite_level_and_text():
    poses = _poses(12, seed=4)
    sets = {"test1": {"features": {"tactile": _place_code(poses)}, "poses": poses,
                      "contacts": np.ones((12, 24), bool)},
            "test2": {"features": {"tactile": _place_code(poses, 2)}, "poses": poses}}
    diag = data_diagnostics(sets)
    assert list(diag) == ["test1", "test2"]
    assert diag["test1"]["whiskers_per_contact"] == 24.0 and "contact_share" not in diag["test2"]
    lines = format_diagnostics(diag)
    assert len(lines) == 3 and lines[1].startswith("test1")
    # the same seed gives the same random control, hence the same numbers
    assert data_diagnostics(sets) == diag


def test_bad_input_refused():
    poses = _poses(10)
    good = np.ones((10, 4)) + np.arange(4)
    with pytest.raises(ValueError, match=r"features\['tactile'\] has 9 rows"):
        set_diagnostics({"tactile": good[:9]}, poses)
    with pytest.raises(ValueError, match="contacts must have shape"):
        set_diagnostics({"tactile": good}, poses, np.zeros((10,), bool))
    with pytest.raises(ValueError, match="'random'"):
        set_diagnostics({"random": good}, poses)
    with pytest.raises(ValueError, match="features must be a non-empty dict"):
        set_diagnostics({}, poses)
    with pytest.raises(ValueError, match="poses"):
        set_diagnostics({"tactile": good}, poses[:, :2])
    with pytest.raises(ValueError, match=r"sets\['a'\] must be a dict"):
        data_diagnostics({"a": {"poses": poses}})
    with pytest.raises(ValueError, match="NaN|finite"):
        set_diagnostics({"tactile": np.full((10, 4), np.nan)}, poses)


def test_metrics_per_modality_and_constant_rows():
    poses = _poses(12)
    feats = {"tactile": _place_code(poses), "range": np.full((12, 9), 0.3)}
    feats["range"][6:] = np.random.default_rng(2).uniform(0.04, 0.3, (6, 9))
    summary, rho = set_diagnostics(feats, poses, metrics={"range": "euclidean"})
    assert summary["n"] == 12 and summary["n_constant"] == 0  # constant rows kept for euclidean
    assert set(rho) == {"tactile", "range", "random"}
    lines = format_diagnostics({"s": summary})
    assert "range > random (p)" in lines[0] and "touch > random (p)" in lines[0]
    assert len(lines[1]) == len(lines[0])
    # with the default correlation metric the constant rows leave the RSA
    summary, _ = set_diagnostics(feats, poses)
    assert summary["n_constant"] == 6
    with pytest.raises(ValueError, match=r"metrics\['range'\] must be one of"):
        set_diagnostics(feats, poses, metrics={"range": "manhattan"})
    with pytest.raises(ValueError, match="metrics names 'sonar'"):
        set_diagnostics(feats, poses, metrics={"sonar": "euclidean"})


# ---- value-level checks of every setting and refusal (each one changes what a user reads) ----

def _oracle_rho_p(x, poses, metric="correlation", rot_scale=0.3, trans_scale=1.0):
    """Float64 oracle of the rowwise RSA: the RDM by its definition, scipy Spearman per row."""
    x = np.asarray(x, dtype=np.float64)
    if metric == "correlation":
        D = 1.0 - np.corrcoef(x)
    elif metric == "cosine":
        u = x / np.linalg.norm(x, axis=1, keepdims=True)
        D = 1.0 - u @ u.T
    else:
        D = np.sqrt(((x[:, None, :] - x[None, :, :]) ** 2).sum(-1))
    dxy = np.hypot(poses[:, None, 0] - poses[None, :, 0], poses[:, None, 1] - poses[None, :, 1])
    dth = np.abs((poses[:, None, 2] - poses[None, :, 2] + np.pi) % (2 * np.pi) - np.pi)
    P = trans_scale * dxy + rot_scale * dth
    res = [stats.spearmanr(D[i], P[i]) for i in range(len(x))]
    return np.array([r[0] for r in res]), np.array([r[1] for r in res])


def _fraction_significant(rho, p, alpha):
    return float(np.mean((p < alpha) & (rho > 0)))


def test_contact_statistics_names_contacts_and_warns_of_nothing_without_contact():
    with pytest.raises(ValueError, match=r"^contacts must be 2-D"):
        contact_statistics(np.zeros(5, bool))
    c = np.zeros((4, 6))
    c[1, :4] = 1.0  # 0/1 floats count as flags
    assert contact_statistics(c) == {"contact_share": 0.25, "whiskers_per_contact": 4.0}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no "mean of empty slice" on a set without contact
        out = contact_statistics(np.zeros((3, 6), int))
    assert out["contact_share"] == 0.0 and np.isnan(out["whiskers_per_contact"])


def test_random_control_is_the_seeded_uniform_draw_and_names_its_arguments():
    r = random_control(5)
    assert r.dtype == np.float32 and r.shape == (5, 100)
    np.testing.assert_array_equal(r, np.random.default_rng(0).random((5, 100)).astype(np.float32))
    np.testing.assert_array_equal(random_control(4, 2, 9, dtype=np.float64),
                                  np.random.default_rng(9).random((4, 2)))
    with pytest.raises(ValueError, match=r"^n must be an integer >= 1, got 0"):
        random_control(0)
    with pytest.raises(ValueError, match=r"^dim must be an integer >= 2, got 1"):
        random_control(4, 1)


def test_set_diagnostics_defaults_are_the_papers():
    poses = _poses(16, seed=8)
    feats = {"tactile": _place_code(poses, seed=4)}
    summary, rho = set_diagnostics(feats, poses)
    rand = np.random.default_rng(0).random((16, 100)).astype(np.float32)  # dim 100, seed 0
    np.testing.assert_allclose(rho["random"], _oracle_rho_p(rand, poses)[0], atol=1e-5)
    r, p = _oracle_rho_p(feats["tactile"], poses)
    assert summary["rsa"]["tactile"]["fraction_significant"] == _fraction_significant(r, p, 1e-3)


def test_set_diagnostics_reads_alpha_random_dim_and_seed():
    poses = _poses(14, seed=9)
    feats = {"tactile": _place_code(poses, seed=3)[:, :6]}
    summary, rho = set_diagnostics(feats, poses, alpha=0.2, random_dim=3, seed=11)
    rand = np.random.default_rng(11).random((14, 3)).astype(np.float32)
    np.testing.assert_allclose(rho["random"], _oracle_rho_p(rand, poses)[0], atol=1e-5)
    r, p = _oracle_rho_p(feats["tactile"], poses)
    frac = _fraction_significant(r, p, 0.2)
    assert frac != _fraction_significant(r, p, 1e-3)  # alpha changes the number here
    assert summary["rsa"]["tactile"]["fraction_significant"] == frac
    # the smallest random control a correlation distance can compare: two values per sample
    _, rho2 = set_diagnostics(feats, poses, random_dim=2, seed=11)
    rand2 = np.random.default_rng(11).random((14, 2)).astype(np.float32)
    np.testing.assert_allclose(rho2["random"], _oracle_rho_p(rand2, poses)[0], atol=1e-5)


def test_set_diagnostics_refusals_name_the_argument():
    poses = _poses(10)
    good = {"tactile": np.ones((10, 4)) + np.arange(4)}
    with pytest.raises(ValueError, match=r"^alpha must be a finite number > 0"):
        set_diagnostics(good, poses, alpha=0.0)
    with pytest.raises(ValueError, match=r"^random_dim must be an integer >= 2, got 1"):
        set_diagnostics(good, poses, random_dim=1)
    with pytest.raises(ValueError, match=r"^features\['tactile'\] must be 2-D"):
        set_diagnostics({"tactile": np.ones((10, 4, 2))}, poses)
    with pytest.raises(ValueError, match=r"^poses must have 3 features"):
        set_diagnostics(good, poses[:, :2])


def test_constant_rows_of_every_modality_and_metric_leave_the_rsa():
    poses = _poses(12, seed=5)
    rng = np.random.default_rng(12)
    tactile = _place_code(poses, seed=6)
    tactile[4] = 0.7  # constant: undefined 1 - Pearson distance
    visual = rng.random((12, 30)).astype(np.float32)
    visual[2] = 0.1  # constant in float32, whose own mean of the row is not exactly 0.1
    cos = rng.random((12, 5))
    cos[7] = 0.0  # zero: undefined cosine distance
    cos[9] = 0.5  # constant but not zero: a defined cosine distance, kept
    rng_ = rng.random((12, 5))
    rng_[5] = 0.0  # zero: a defined euclidean distance, kept
    feats = {"tactile": tactile, "visual": visual, "cos": cos, "range": rng_}
    metrics = {"cos": "cosine", "range": "euclidean"}
    summary, rho = set_diagnostics(feats, poses, metrics=metrics)
    keep = np.setdiff1d(np.arange(12), [2, 4, 7])
    assert summary["n"] == 9 and summary["n_constant"] == 3
    for name, x in feats.items():
        oracle = _oracle_rho_p(x[keep], poses[keep], metrics.get(name, "correlation"))[0]
        np.testing.assert_allclose(rho[name], oracle, atol=1e-5, err_msg=name)


def test_three_samples_with_non_constant_features_are_enough():
    poses = _poses(4, seed=2)
    x = np.random.default_rng(3).random((4, 6))
    x[1] = 2.0
    summary, rho = set_diagnostics({"tactile": x}, poses)
    assert summary["n"] == 3 and summary["n_constant"] == 1
    np.testing.assert_allclose(rho["tactile"], _oracle_rho_p(x[[0, 2, 3]], poses[[0, 2, 3]])[0],
                               atol=1e-5)


def test_a_sense_equal_to_the_random_control_is_not_above_it():
    poses = _poses(10, seed=1)
    same = random_control(10, 100, 4)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # every pair ties: p = 1 without asking scipy
        summary, rho = set_diagnostics({"visual": same}, poses, seed=4)
    np.testing.assert_array_equal(rho["visual"], rho["random"])
    assert summary["above_random"]["visual"] == 1.0


def test_constant_rows_tolerance_is_relative_to_the_largest_magnitude():
    # 1e-12 of the largest magnitude, and no less than 1e-12: the norm at the bound counts
    assert _constant_rows(np.array([[1e4, 1e4, 1e4 + 2e-9]]))[0]
    assert not _constant_rows(np.array([[1.5e-12, 0.0, 0.0]]), about_mean=False)[0]
    assert _constant_rows(np.array([[1e-12, 0.0, 0.0]]), about_mean=False)[0]


def test_data_diagnostics_passes_every_setting_and_each_sets_metrics():
    poses = _poses(51, seed=7)  # above 50 pairs, scipy's Wilcoxon p needs no permutations
    rng = np.random.default_rng(8)
    range_ = rng.uniform(0.05, 0.3, (51, 5))
    range_[3] = 0.3  # the all-clear reading: constant, kept by the euclidean metric
    feats = {"tactile": _place_code(poses, seed=9)[:, :6], "range": range_}
    sets = {"a": {"features": feats, "poses": poses, "metrics": {"range": "euclidean"}}}
    paper = set_diagnostics(feats, poses, alpha=1e-3, random_dim=100, seed=0,
                            metrics={"range": "euclidean"})[0]
    assert data_diagnostics(sets) == {"a": paper}
    assert paper["n_constant"] == 0
    other = set_diagnostics(feats, poses, alpha=0.2, random_dim=3, seed=5,
                            metrics={"range": "euclidean"})[0]
    assert data_diagnostics(sets, alpha=0.2, random_dim=3, seed=5) == {"a": other}
    for key in ("alpha", "random_dim", "seed"):  # each setting alone changes the summary
        one = {"alpha": 1e-3, "random_dim": 100, "seed": 0, key: {"alpha": 0.2, "random_dim": 3,
                                                                   "seed": 5}[key]}
        assert set_diagnostics(feats, poses, metrics={"range": "euclidean"}, **one)[0] != paper


def test_format_diagnostics_every_cell_by_hand():
    diag = {
        "s1": {"n": 12, "contact_share": 0.25, "whiskers_per_contact": 3.0,
               "rsa": {"tactile": {"mean_rho": 0.5, "fraction_significant": 0.75},
                       "range": {"mean_rho": 0.125, "fraction_significant": 0.125},
                       "random": {"mean_rho": -0.012, "fraction_significant": 0.0}},
               "above_random": {"tactile": 0.01, "range": 0.04}},
        "s2": {"n": 9,
               "rsa": {"tactile": {"mean_rho": 0.25, "fraction_significant": 0.5},
                       "random": {"mean_rho": 0.03, "fraction_significant": 0.25}},
               "above_random": {"tactile": 0.05}},
    }
    head = ("set     " "     n" "  contact" " whiskers"
            "     tactile rho/sig" "       range rho/sig" "      random rho/sig"
            "  touch > random (p)" "  range > random (p)")
    s1 = ("s1      " "    12" "      25%" "      3.0"
          "       0.500 / 75.0%" "       0.125 / 12.5%" "      -0.012 /  0.0%"
          "         1.0e-02 yes" "         4.0e-02 yes")
    s2 = ("s2      " "     9" "      n/a" "      n/a"
          "       0.250 / 50.0%" "                 n/a" "       0.030 / 25.0%"
          "          5.0e-02 NO" "                   -")  # p equal to alpha is not below it
    assert format_diagnostics(diag, alpha=0.05) == [head, s1, s2]
    # the default alpha is the paper's 0.001
    assert format_diagnostics(diag)[1].endswith("          1.0e-02 NO          4.0e-02 NO")
    assert format_diagnostics({}) == [("set     " "     n" "  contact" " whiskers")]
