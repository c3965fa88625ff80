import numpy as np
import pytest
from scipy import stats

from multipred.analysis import cross_distances, place_recognition_roc, recall_at_n
from multipred.data.synthetic import make_synthetic


def _constructed():
    """4 queries whose candidates are the diagonal, at distances 0.1..0.4; 0 and 2 are True."""
    D = np.full((4, 4), 0.9)
    D[np.arange(4), np.arange(4)] = [0.1, 0.2, 0.3, 0.4]
    ref = np.array([[0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0]], dtype=float)
    qry = np.array([[0.01, 0, 0], [15, 0, 0], [20.1, 0, 0], [35, 0, 0]], dtype=float)
    return D, qry, ref


def test_constructed_case_known_answer():
    D, qry, ref = _constructed()
    roc = place_recognition_roc(D, qry, None, ref, metric="precomputed",
                                thresholds=[0.15, 0.25, 0.35, 0.45])
    np.testing.assert_array_equal(roc.candidate, [0, 1, 2, 3])
    np.testing.assert_array_equal(roc.candidate_is_true, [True, False, True, False])
    np.testing.assert_array_equal(roc.tp, [1, 1, 2, 2])
    np.testing.assert_array_equal(roc.fp, [0, 1, 1, 2])
    np.testing.assert_array_equal(roc.fn, [1, 1, 0, 0])
    np.testing.assert_array_equal(roc.tn, [2, 1, 1, 0])
    np.testing.assert_allclose(roc.tpr, [0.5, 0.5, 1, 1])
    np.testing.assert_allclose(roc.fpr, [0, 0.5, 0.5, 1])
    np.testing.assert_allclose(roc.gmean, [np.sqrt(0.5), 0.5, np.sqrt(0.5), 0])
    assert roc.best_index == 0 and roc.best_threshold == 0.15  # first of the tied maxima
    np.testing.assert_array_equal(roc.confusion, [[1, 1], [0, 2]])
    assert roc.precision == 1.0 and roc.recall == 0.5 and roc.f1 == pytest.approx(2 / 3)
    # (0,0) (0,.5) (.5,.5) (.5,1) (1,1): area .25 + .5
    assert roc.auc == pytest.approx(0.75)
    # VPR-Bench: 2 matchable queries (0 and 2); recall = TP / 2
    np.testing.assert_array_equal(roc.has_match, [True, False, True, False])
    np.testing.assert_allclose(roc.vpr_recall_curve, [0.5, 0.5, 1, 1])
    np.testing.assert_allclose(roc.precision_curve, [1, 0.5, 2 / 3, 0.5])
    assert roc.pr_auc == pytest.approx(0.5 * (0.5 + 2 / 3) / 2)
    assert roc.recall_at_100_precision == 0.5
    s = roc.summary()
    assert (s["tp"], s["fn"], s["fp"], s["tn"]) == (1, 1, 0, 2)


def test_threshold_is_strict_and_undefined_precision_is_nan():
    D, qry, ref = _constructed()
    roc = place_recognition_roc(D, qry, None, ref, metric="precomputed",
                                thresholds=[0.05, 0.1, 0.2000001])
    np.testing.assert_array_equal(roc.tp + roc.fp, [0, 0, 2])  # 0.1 is not below 0.1
    assert np.isnan(roc.precision_curve[0])


def test_auc_equals_mann_whitney_when_sweep_covers_all():
    data, poses = make_synthetic(240, seed=7)
    Z = data["visual"]
    roc = place_recognition_roc(Z[:120], poses[:120], Z[120:], poses[120:], pose_threshold=0.5,
                                thresholds=np.linspace(0.0, 2.0, 20001))
    d, t = roc.candidate_distance, roc.candidate_is_true
    assert 0 < t.sum() < t.size
    # AUC = P(a True candidate has a lower distance than a False one)
    u = stats.mannwhitneyu(-d[t], -d[~t]).statistic / (t.sum() * (~t).sum())
    assert roc.auc == pytest.approx(u, abs=2e-3)


def test_representations_and_precomputed_agree():
    data, poses = make_synthetic(200, seed=3)
    Z = data["tactile"]
    a = place_recognition_roc(Z[:100], poses[:100], Z[100:], poses[100:], pose_threshold=0.5)
    D, PD = cross_distances(Z[:100], poses[:100], Z[100:], poses[100:])
    b = place_recognition_roc(D, poses[:100], None, poses[100:], pose_threshold=0.5,
                              metric="precomputed")
    np.testing.assert_array_equal(a.tp, b.tp)
    np.testing.assert_array_equal(a.fp, b.fp)
    np.testing.assert_array_equal(a.candidate, np.argmin(D, axis=1))
    np.testing.assert_allclose(a.candidate_pose_distance, PD[np.arange(100), a.candidate])
    assert a.thresholds.size == 1000 and a.thresholds[0] == 0.001 and a.thresholds[-1] == 1.0
    # a brute-force sweep, one threshold at a time
    for k in (0, 123, 500, 999):
        pos = a.candidate_distance < a.thresholds[k]
        assert a.tp[k] == np.sum(pos & a.candidate_is_true)
        assert a.fp[k] == np.sum(pos & ~a.candidate_is_true)
        assert a.fn[k] == np.sum(~pos & a.candidate_is_true)
        assert a.tn[k] == np.sum(~pos & ~a.candidate_is_true)


def test_recall_at_n_hand_case():
    ref = np.array([[0, 0, 0], [10, 0, 0], [20, 0, 0], [30, 0, 0]], dtype=float)
    qry = np.array([[0, 0, 0], [20, 0, 0], [50, 0, 0]], dtype=float)  # query 2 matches nothing
    D = np.array([[0.1, 0.2, 0.3, 0.4],    # true match (ref 0) ranked 1st
                  [0.2, 0.1, 0.3, 0.05],   # true match (ref 2) ranked 4th
                  [0.1, 0.2, 0.3, 0.4]])
    r = recall_at_n(D, qry, None, ref, n=(1, 2, 3, 4), metric="precomputed")
    assert r == {1: 0.5, 2: 0.5, 3: 0.5, 4: 1.0}
    assert recall_at_n(D, qry, None, ref, n=1, metric="precomputed") == {1: 0.5}


@pytest.mark.parametrize("kwargs, match", [
    ({"thresholds": [0.5, 0.4]}, "strictly increasing"),
    ({"thresholds": [0.1, np.nan]}, "NaN"),
    ({"pose_threshold": 0.0}, "pose_threshold"),
    ({"pose_threshold": 1e-9}, "no query's candidate"),
    ({"pose_threshold": 1e9}, "every query's candidate"),
])
def test_roc_refusals(kwargs, match):
    D, qry, ref = _constructed()
    with pytest.raises(ValueError, match=match):
        place_recognition_roc(D, qry, None, ref, metric="precomputed", **kwargs)


def test_shape_refusals():
    D, qry, ref = _constructed()
    with pytest.raises(ValueError, match=r"must have shape \(4, 3\)"):
        place_recognition_roc(D, qry, None, ref[:3], metric="precomputed")
    with pytest.raises(ValueError, match="Z_ref must be None"):
        place_recognition_roc(D, qry, D, ref, metric="precomputed")
    with pytest.raises(ValueError, match="Z_ref is required"):
        place_recognition_roc(D, qry, None, ref)
    with pytest.raises(ValueError, match="poses_ref is required"):
        place_recognition_roc(D, qry)
    with pytest.raises(ValueError, match="same number of samples"):
        place_recognition_roc(np.random.rand(5, 3), qry, np.random.rand(4, 3), ref)
    with pytest.raises(ValueError, match="at most the number of references"):
        recall_at_n(D, qry, None, ref, n=(1, 5), metric="precomputed")
    with pytest.raises(ValueError, match="metric must be one of"):
        recall_at_n(D, qry, None, ref, metric="l1")
