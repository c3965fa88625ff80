"""The three readings of RSA over several test sets against a scipy-only float64 oracle."""

import numpy as np
import pytest
from scipy import stats

from multipred.analysis import pose_rdm, representation_rdm
from multipred.analysis.rsa_readings import rsa_readings


def _oracle_rows(D, P, m):
    """Per-row scipy Spearman rho, and its two-sided t-test p at ``m`` pairs."""
    rho = np.array([stats.spearmanr(D[i], P[i]).statistic for i in range(len(D))])
    t = rho * np.sqrt((m - 2) / (1 - rho**2))
    return rho, 2 * stats.t.sf(np.abs(t), m - 2)


@pytest.fixture
def sets():
    rng = np.random.default_rng(3)
    out = []
    for n in (9, 12, 7):
        poses = rng.uniform(-1, 1, (n, 3))
        z = np.hstack([poses, 0.7 * rng.standard_normal((n, 5))])  # pose-related vectors
        out.append((z, poses))
    return out


def test_three_readings_match_the_oracle(sets):
    alpha = 0.05
    per_set = [(representation_rdm(z, dtype=np.float64), pose_rdm(p, dtype=np.float64))
               for z, p in sets]
    z_all = np.concatenate([z for z, _ in sets])
    p_all = np.concatenate([p for _, p in sets])
    joint = (representation_rdm(z_all, dtype=np.float64), pose_rdm(p_all, dtype=np.float64))
    got = rsa_readings(per_set, joint, alpha=alpha)
    assert list(got) == ["pooled", "all_sets", "pooled_total_n"]

    total = len(z_all)
    rows = [_oracle_rows(D, P, len(D)) for D, P in per_set]
    rho = np.concatenate([r for r, _ in rows])
    p_set = np.concatenate([p for _, p in rows])
    t = rho * np.sqrt((total - 2) / (1 - rho**2))
    p_total = 2 * stats.t.sf(np.abs(t), total - 2)
    rho_j, p_j = _oracle_rows(*joint, total)
    # the joint pose RDM is normalised by its own maximum, not per set
    assert not np.allclose(joint[1][:9, :9], per_set[0][1])

    for key, r, p in (("pooled", rho, p_set), ("pooled_total_n", rho, p_total),
                      ("all_sets", rho_j, p_j)):
        g = got[key]
        assert g["n"] == total
        assert g["mean_rho"] == pytest.approx(r.mean(), abs=1e-12), key
        assert g["fraction_significant"] == pytest.approx(np.mean((p < alpha) & (r > 0))), key
        w = stats.wilcoxon(r, alternative="greater").pvalue
        assert g["p_mean_rho"] == pytest.approx(w), key
    assert got["pooled"]["n_test"] == [9, 12, 7] and got["pooled_total_n"]["n_test"] == total
    assert got["all_sets"]["n_test"] == total
    # a larger n makes the same rhos more significant
    assert got["pooled_total_n"]["fraction_significant"] > got["pooled"]["fraction_significant"]


def test_bad_input_is_refused(sets):
    z, p = sets[0]
    pair = (representation_rdm(z), pose_rdm(p))
    with pytest.raises(ValueError, match="per_set"):
        rsa_readings([])
    with pytest.raises(ValueError, match=r"per_set\[1\]"):
        rsa_readings([pair, (pair[0], pair[1][:5, :5])])
    with pytest.raises(ValueError, match="joint"):
        rsa_readings([pair, pair], joint=pair)
    n2 = 2 * len(z)
    for joint in ((np.eye(n2), pair[1]), (pair[0], np.eye(n2))):  # one of the two is wrong
        with pytest.raises(ValueError, match=rf"^joint must be two \({n2}, {n2}\) matrices"):
            rsa_readings([pair, pair], joint=joint)
    with pytest.raises(ValueError, match="alpha"):
        rsa_readings([pair], alpha=1.5)
    assert "all_sets" not in rsa_readings([pair])


def test_wilcoxon_positive_sizes_and_degenerate_inputs():
    from multipred.analysis.rsa_readings import wilcoxon_positive
    # fewer than 3 finite values, or all zero: no evidence, p = 1
    assert wilcoxon_positive([0.1, 0.2]) == 1.0
    assert wilcoxon_positive([0.1, np.nan, 0.2, np.inf]) == 1.0
    assert wilcoxon_positive([0.0, 0.0, 0.0, 0.0]) == 1.0
    assert wilcoxon_positive(np.zeros(30)) == 1.0  # scipy's normal approximation gives NaN
    # 3 values are enough; all equal to 1 is not degenerate
    for x in ([0.1, 0.2, 0.3], [1.0, 1.0, 1.0], [0.5, -0.1, 0.3, 0.2]):
        ref = stats.wilcoxon(x, alternative="greater").pvalue
        assert ref < 1.0
        assert wilcoxon_positive(x) == pytest.approx(ref, rel=1e-12)


def _rand_pair(rng, n):
    X, Y = rng.random((n, n)), rng.random((n, n))
    return X + X.T, Y + Y.T


@pytest.mark.parametrize("per_set, kwargs, match", [
    ([(np.ones((3, 4)), np.ones((3, 4)))], {}, r"^per_set\[0\] must be two square"),
    ([(np.eye(2), np.eye(2))], {}, r"^per_set\[0\] must be two square"),
    ([(np.eye(3), np.eye(3))], {"alpha": 0.0}, r"^alpha must be a finite number > 0"),
    ([(np.eye(3), np.eye(3))], {"alpha": 1.0}, r"^alpha must be in \(0, 1\)"),
])
def test_rsa_readings_refusals_name_the_argument(per_set, kwargs, match):
    with pytest.raises(ValueError, match=match):
        rsa_readings(per_set, **kwargs)


def test_three_samples_are_accepted_and_significance_is_strict():
    rng = np.random.default_rng(12)
    pairs = [_rand_pair(rng, 3), _rand_pair(rng, 5)]
    out = rsa_readings(pairs, alpha=0.5)
    assert out["pooled"]["n"] == 8 and out["pooled"]["n_test"] == [3, 5]
    # alpha set to one row's own p (the smallest among the positive rhos): that row is not
    # counted, p < alpha is strict
    from multipred.analysis.rsa import rowwise_spearman, spearman_p
    rho = np.concatenate([rowwise_spearman(*pr) for pr in pairs])
    p = np.concatenate([spearman_p(rowwise_spearman(*pr), pr[0].shape[0]) for pr in pairs])
    pos = rho > 0
    assert pos.sum() >= 2
    a = float(np.sort(p[pos])[1])
    got = rsa_readings(pairs, alpha=a)["pooled"]["fraction_significant"]
    assert got == pytest.approx(np.mean((p < a) & pos)) and got == pytest.approx(1 / 8)
