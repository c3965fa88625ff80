"""Data diagnostics: contact statistics and raw-feature RSA against float64 oracles."""

import numpy as np
import pytest
from scipy import stats

from multipred.analysis.diagnostics import (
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
