import warnings

import numpy as np
import pytest
from scipy import stats

from multipred.analysis import (
    _common,
    pose_rdm,
    random_control,
    representation_rdm,
    rho_critical,
    rsa,
    spearman_p,
)
from multipred.analysis.ranks import rank_rows
from multipred.data.synthetic import make_synthetic


@pytest.fixture(scope="module")
def rdms():
    data, poses = make_synthetic(60, seed=2)
    D = representation_rdm(data["visual"])
    poses = np.round(poses, 1)  # coarse poses: many tied pose distances
    P = pose_rdm(poses)
    return D, P


def test_rank_rows_matches_scipy_with_ties():
    X = np.random.default_rng(0).integers(0, 6, (40, 17)).astype(np.float32)
    X[3] = 2.0  # a fully tied row
    np.testing.assert_array_equal(rank_rows(X), stats.rankdata(X, axis=1))


def test_hand_computed_case():
    D = np.array([[0, 1, 2], [1, 0, 3], [2, 3, 0]], dtype=float)
    P = np.array([[0, 2, 1], [2, 0, 3], [1, 3, 0]], dtype=float)
    res = rsa(D, P, n_boot=0)
    # row 0: ranks (1,2,3) vs (1,3,2): rho = 1 - 6*2/(3*8) = 0.5; rows 1, 2 agree exactly
    np.testing.assert_allclose(res.rho, [0.5, 1.0, 1.0])
    # t = 0.5 sqrt(1/0.75) = 1/sqrt(3), 1 dof (Cauchy): p = 1 - (2/pi) atan(1/sqrt(3)) = 2/3
    np.testing.assert_allclose(res.p, [2 / 3, 0.0, 0.0], atol=1e-12)
    assert res.mean_rho == pytest.approx(2.5 / 3)
    assert res.fraction_significant == pytest.approx(2 / 3)


def test_rowwise_matches_scipy_per_row(rdms):
    D, P = rdms
    res = rsa(D, P)
    for i in range(D.shape[0]):
        r, p = stats.spearmanr(D[i], P[i])
        assert res.rho[i] == pytest.approx(r, abs=1e-12)
        assert res.p[i] == pytest.approx(p, rel=1e-9, abs=1e-300)
    assert res.n_pairs == D.shape[0]
    sig = (res.p < 0.001) & (res.rho > 0)
    assert res.fraction_significant == pytest.approx(sig.mean())


def test_rowwise_excluding_diagonal(rdms):
    D, P = rdms
    res = rsa(D, P, include_diagonal=False, n_boot=0)
    for i in (0, 17, 59):
        keep = np.arange(D.shape[0]) != i
        r, p = stats.spearmanr(D[i, keep], P[i, keep])
        assert res.rho[i] == pytest.approx(r, abs=1e-12)
        assert res.p[i] == pytest.approx(p, rel=1e-9, abs=1e-300)
    assert res.n_pairs == D.shape[0] - 1


def test_rowwise_blocks_do_not_change_result(rdms, monkeypatch):
    D, P = rdms
    full = rsa(D, P, n_boot=0).rho
    full_nd = rsa(D, P, n_boot=0, include_diagonal=False).rho
    monkeypatch.setattr(_common, "BLOCK_ELEMENTS", 130)  # one row a block
    np.testing.assert_array_equal(rsa(D, P, n_boot=0).rho, full)
    np.testing.assert_array_equal(rsa(D, P, n_boot=0, include_diagonal=False).rho, full_nd)


def test_matrix_method_matches_scipy_upper_triangle(rdms):
    D, P = rdms
    res = rsa(D, P, method="matrix")
    iu = np.triu_indices(D.shape[0], k=1)
    r, p = stats.spearmanr(D[iu], P[iu])
    assert res.rho == pytest.approx(r, abs=1e-12)
    assert res.p == pytest.approx(p, rel=1e-6, abs=1e-300)
    assert res.mean_rho == res.rho
    assert np.isnan(res.fraction_significant) and np.isnan(res.ci_low)
    assert res.n_pairs == iu[0].size


def test_rho_critical_is_where_p_equals_alpha():
    for m, alpha in ((73, 0.001), (292, 0.001), (400, 0.01)):
        rc = rho_critical(m, alpha)
        assert spearman_p(rc, m) == pytest.approx(alpha, rel=1e-9)
        assert spearman_p(rc + 1e-3, m) < alpha < spearman_p(rc - 1e-3, m)


def test_negative_significant_rows_not_counted():
    rng = np.random.default_rng(5)
    x = rng.random((30, 2))
    D = representation_rdm(x, metric="euclidean")
    res = rsa(D, -D + D.max(), n_boot=0)  # perfectly anti-correlated off the diagonal
    assert np.all(res.rho < 0)
    assert res.fraction_significant == 0.0
    assert res.fraction_significant_two_sided > 0.9


def test_bootstrap_interval(rdms):
    D, P = rdms
    a = rsa(D, P, n_boot=500, seed=1)
    b = rsa(D, P, n_boot=500, seed=1)
    assert a.ci_low < a.mean_rho < a.ci_high
    assert (a.ci_low, a.ci_high) == (b.ci_low, b.ci_high)
    lo90, hi90 = a.bootstrap_ci(0.5, 500, seed=1)
    assert a.ci_low < lo90 < hi90 < a.ci_high
    # rough check against the normal approximation of the mean's standard error
    se = a.rho.std(ddof=1) / np.sqrt(a.rho.size)
    assert (a.ci_high - a.ci_low) == pytest.approx(2 * 1.96 * se, rel=0.25)


def test_random_control_is_at_chance():
    R = random_control(200, 100, seed=3)
    assert R.shape == (200, 100) and R.dtype == np.float32
    assert R.min() >= 0 and R.max() < 1
    np.testing.assert_array_equal(R, random_control(200, 100, seed=3))
    poses = np.random.default_rng(0).uniform(-1, 1, (200, 3))
    res = rsa(representation_rdm(R), pose_rdm(poses))
    assert abs(res.mean_rho) < 0.03
    assert res.fraction_significant < 0.02


@pytest.mark.parametrize("D, P, match", [
    (np.zeros((4, 4)), np.zeros((5, 5)), "same samples"),
    (np.zeros((4, 3)), np.zeros((4, 3)), "square"),
    (np.zeros((2, 2)), np.zeros((2, 2)), "at least 3"),
    (np.full((4, 4), np.nan), np.ones((4, 4)), "NaN"),
    (np.zeros(4), np.zeros(4), "2-D"),
])
def test_bad_input_refused(D, P, match):
    with pytest.raises(ValueError, match=match):
        rsa(D, P)


def test_constant_rows_refused():
    rng = np.random.default_rng(0)
    D = rng.random((5, 5))
    P = rng.random((5, 5))
    D[2] = 0.5
    with pytest.raises(ValueError, match="D has 1 constant row.*index 2"):
        rsa(D, P)
    with pytest.raises(ValueError, match="constant off the diagonal"):
        rsa(np.ones((4, 4)), np.ones((4, 4)) + np.eye(4), method="matrix")


def test_other_refusals(rdms):
    D, P = rdms
    with pytest.raises(ValueError, match="method must be one of"):
        rsa(D, P, method="kendall")
    with pytest.raises(ValueError, match="alpha"):
        rsa(D, P, alpha=1.5)
    A = np.random.default_rng(0).random((5, 5))
    with pytest.raises(ValueError, match="symmetric"):
        rsa(A, A.T @ A, method="matrix")


def _rowwise_result(n=8, seed=4):
    rng = np.random.default_rng(seed)
    D = squareform_rand(rng, n)
    P = squareform_rand(rng, n)
    return rsa(D, P, n_boot=0)


def squareform_rand(rng, n):
    X = rng.random((n, n))
    return X + X.T


def test_rho_critical_default_alpha_and_refusals_name_the_argument():
    t = stats.t.isf(0.001 / 2, 8)
    assert rho_critical(10) == pytest.approx(t / np.sqrt(8 + t * t), rel=1e-12)
    for kwargs, match in (({"m": 2}, r"^m must be an integer >= 3"),
                          ({"m": 10, "alpha": 0.0}, r"^alpha must be a finite number > 0")):
        with pytest.raises(ValueError, match=match):
            rho_critical(**kwargs)


def test_spearman_p_clips_rho_and_computes_in_float64():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # |rho| = 1 divides by zero: no warning reaches the user
        p = spearman_p(np.array([1.0 + 1e-9, -1.0 - 1e-9, 1.0, -1.0]), 10)
    np.testing.assert_array_equal(p, [0.0, 0.0, 0.0, 0.0])
    r32 = np.array([0.3, -0.55, 0.7], dtype=np.float32)
    r = r32.astype(np.float64)
    ref = 2 * stats.t.sf(np.abs(r * np.sqrt(7 / (1 - r * r))), 7)
    np.testing.assert_allclose(spearman_p(r32, 9), ref, rtol=1e-12)


def _bootstrap_oracle(rho, level, n_boot, seed):
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, rho.size, size=(n_boot, rho.size))
    return tuple(np.quantile(rho[idx].mean(axis=1), [(1 - level) / 2, (1 + level) / 2]))


def test_bootstrap_ci_defaults_and_settings_against_oracle():
    res = _rowwise_result()
    assert res.bootstrap_ci() == pytest.approx(_bootstrap_oracle(res.rho, 0.95, 1000, 0),
                                               abs=1e-15)
    assert res.bootstrap_ci(0.8, 37, 5) == pytest.approx(_bootstrap_oracle(res.rho, 0.8, 37, 5),
                                                         abs=1e-15)
    # an interval with a different default would differ from the oracle above
    assert res.bootstrap_ci(0.95, 1000, 1) != res.bootstrap_ci()
    assert res.bootstrap_ci(0.95, 1001, 0) != res.bootstrap_ci()


@pytest.mark.parametrize("kwargs, match", [
    ({"level": 0.0}, r"^level must be a finite number > 0"),
    ({"level": 1.0}, r"^level must be in \(0, 1\), got 1.0"),
    ({"level": 1.5}, r"^level must be in \(0, 1\), got 1.5"),
    ({"n_boot": 0}, r"^n_boot must be an integer >= 1"),
])
def test_bootstrap_ci_refusals_name_the_argument(kwargs, match):
    with pytest.raises(ValueError, match=match):
        _rowwise_result().bootstrap_ci(**kwargs)


def test_matrix_method_result_against_scipy():
    rng = np.random.default_rng(6)
    D, P = squareform_rand(rng, 7), squareform_rand(rng, 7)
    iu = np.triu_indices(7, k=1)
    ref = stats.spearmanr(D[iu], P[iu])
    res = rsa(D, P, method="matrix", alpha=0.01, ci_level=0.9)
    assert res.method == "matrix" and res.n_pairs == 21
    assert res.rho == pytest.approx(ref.statistic, abs=1e-12)
    assert res.p == pytest.approx(ref.pvalue, rel=1e-9)
    s = res.summary()
    assert (s["method"], s["alpha"], s["n_pairs"], s["ci_level"]) == ("matrix", 0.01, 21, 0.9)
    assert s["rho_critical"] == pytest.approx(rho_critical(21, 0.01), rel=1e-12)
    assert np.isnan(s["fraction_significant"]) and np.isnan(s["ci_low"])


@pytest.mark.parametrize("D, P, kwargs, match", [
    (np.ones((3, 4)), np.ones((3, 3)), {}, r"^D must be a square"),
    (np.eye(3), np.ones((3, 4)), {}, r"^P must be a square"),
    (np.eye(3), np.eye(3), {"include_diagonal": False}, r"^D must have at least 4 samples"),
    (np.eye(3), np.eye(3), {"alpha": 1.0}, r"^alpha must be in \(0, 1\)"),
    (np.eye(3), np.eye(3), {"alpha": 0.0}, r"^alpha must be a finite number > 0"),
    (np.triu(np.ones((4, 4))), np.ones((4, 4)), {"method": "matrix"}, r"^D must be symmetric"),
    (np.ones((4, 4)) + np.eye(4), np.triu(np.ones((4, 4))), {"method": "matrix"},
     r"^P must be symmetric"),
    (np.ones((4, 4)), np.arange(16.0).reshape(4, 4) + np.arange(16.0).reshape(4, 4).T,
     {"method": "matrix"}, r"^D is constant off the diagonal"),
    (np.arange(16.0).reshape(4, 4) + np.arange(16.0).reshape(4, 4).T, np.ones((4, 4)),
     {"method": "matrix"}, r"^P is constant off the diagonal"),
])
def test_rsa_refusals_name_the_argument(D, P, kwargs, match):
    with pytest.raises(ValueError, match=match):
        rsa(D, P, n_boot=0, **kwargs)


def test_rowwise_without_diagonal_accepts_four_samples_and_matrix_three():
    rng = np.random.default_rng(8)
    D, P = squareform_rand(rng, 4), squareform_rand(rng, 4)
    res = rsa(D, P, include_diagonal=False, n_boot=0)
    assert res.n_pairs == 3 and res.rho.shape == (4,)
    D3, P3 = squareform_rand(rng, 3), squareform_rand(rng, 3)
    assert rsa(D3, P3, method="matrix", include_diagonal=False).n_pairs == 3


def test_rsa_default_interval_against_oracle():
    rng = np.random.default_rng(9)
    res = rsa(squareform_rand(rng, 6), squareform_rand(rng, 6))
    assert res.n_boot == 1000 and res.ci_level == 0.95
    assert (res.ci_low, res.ci_high) == pytest.approx(
        _bootstrap_oracle(res.rho, 0.95, 1000, 0), abs=1e-15)


def test_bootstrap_in_two_blocks_against_oracle():
    """8 rhos: a block holds 2**22 // 8 = 524288 resamples; 524293 take two blocks."""
    res = _rowwise_result()
    assert res.bootstrap_ci(0.9, 524293, 3) == pytest.approx(
        _bootstrap_oracle(res.rho, 0.9, 524293, 3), abs=1e-15)


def test_rowwise_result_settings_and_strict_significance():
    rng = np.random.default_rng(10)
    D, P = squareform_rand(rng, 9), squareform_rand(rng, 9)
    first = rsa(D, P, n_boot=0)
    np.testing.assert_allclose(first.rho, [stats.spearmanr(D[i], P[i]).statistic
                                           for i in range(9)], atol=1e-12)
    rho, p = first.rho, first.p
    a = float(np.sort(p[rho > 0])[1])  # alpha equal to a positive row's own p
    res = rsa(D, P, alpha=a, n_boot=37, ci_level=0.9, seed=5)
    assert res.n_boot == 37 and res.ci_level == 0.9
    assert res.rho_critical == pytest.approx(rho_critical(9, a), rel=1e-12)
    assert (res.ci_low, res.ci_high) == pytest.approx(_bootstrap_oracle(res.rho, 0.9, 37, 5),
                                                      abs=1e-15)
    np.testing.assert_array_equal(res.significant, (p < a) & (rho > 0))
    assert res.significant.sum() == 1  # p < alpha is strict
    with pytest.raises(ValueError, match=r"^n_boot must be an integer >= 0"):
        rsa(D, P, n_boot=-1)


def test_rowwise_summary_carries_every_headline_number():
    rng = np.random.default_rng(7)
    D, P = squareform_rand(rng, 8), squareform_rand(rng, 8)
    res = rsa(D, P, alpha=0.2, n_boot=50, ci_level=0.8, seed=3)
    s = res.summary()
    assert list(s) == ["method", "mean_rho", "fraction_significant", "alpha", "n_pairs",
                       "rho_critical", "ci_low", "ci_high", "ci_level"]
    assert all(s[k] == getattr(res, k) for k in s)
    assert s["ci_low"] < s["mean_rho"] < s["ci_high"]
