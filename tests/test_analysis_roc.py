import warnings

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


def _wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


def _pose_oracle(pq, pr, rot_scale, trans_scale):
    """Eq. 9 unnormalised, in float64, one pair at a time."""
    out = np.empty((len(pq), len(pr)))
    for i, a in enumerate(pq):
        for j, b in enumerate(pr):
            out[i, j] = (trans_scale * np.hypot(a[0] - b[0], a[1] - b[1])
                         + rot_scale * abs(_wrap(a[2] - b[2])))
    return out


def _rect_case():
    """3 queries x 5 references; angles across the wrap, positions off the grid."""
    rng = np.random.default_rng(11)
    Zq, Zr = rng.normal(size=(3, 4)), rng.normal(size=(5, 4))
    pq = np.array([[0.3, 0.1, 3.0], [10.2, -0.4, -3.0], [20.1, 1.1, 0.2]])
    pr = np.array([[0.0, 0.0, -3.1], [10.0, 0.0, 3.1], [20.0, 1.0, 0.0], [30.0, 0.0, 1.0],
                   [40.0, 0.0, -1.0]])
    return Zq, Zr, pq, pr


def test_cross_distances_metric_and_pose_scales_against_float64_oracle():
    Zq, Zr, pq, pr = _rect_case()
    D, PD = cross_distances(Zq, pq, Zr, pr, metric="euclidean", rot_scale=0.7, trans_scale=2.5)
    D_ref = np.sqrt(((Zq[:, None, :] - Zr[None, :, :]) ** 2).sum(-1))
    np.testing.assert_allclose(D, D_ref, rtol=1e-6)
    assert PD.dtype == np.float64  # as documented; float32 would lose the 1e-12 below
    np.testing.assert_allclose(PD, _pose_oracle(pq, pr, 0.7, 2.5), rtol=1e-12)


def test_rectangular_roc_candidates_and_scales_against_oracle():
    _, _, pq, pr = _rect_case()
    D = np.array([[0.5, 0.1, 0.9, 0.9, 0.9],
                  [0.9, 0.2, 0.9, 0.9, 0.3],
                  [0.9, 0.9, 0.05, 0.9, 0.9]])
    PD = _pose_oracle(pq, pr, 0.7, 2.5)
    # with the default scales query 1's candidate (ref 1, 0.18 rad across the wrap and 0.45
    # away) is within 1.0, with these it is not (2.5 * 0.447 + 0.7 * 0.183 = 1.25)
    roc = place_recognition_roc(D, pq, None, pr, metric="precomputed", pose_threshold=1.0,
                                rot_scale=0.7, trans_scale=2.5, thresholds=[0.15, 0.25])
    np.testing.assert_array_equal(roc.candidate, [1, 1, 2])
    np.testing.assert_array_equal(roc.candidate_distance, [0.1, 0.2, 0.05])
    np.testing.assert_allclose(roc.candidate_pose_distance, PD[[0, 1, 2], [1, 1, 2]],
                               rtol=1e-12)
    true = PD[[0, 1, 2], [1, 1, 2]] < 1.0
    np.testing.assert_array_equal(roc.candidate_is_true, true)
    assert list(true) == [False, False, True]  # the case is what the comment says
    np.testing.assert_array_equal(roc.tp, [1, 1])
    np.testing.assert_array_equal(roc.fp, [1, 2])


def _summary_case():
    """5 queries, candidates the diagonal at 0.1..0.5; candidates 0, 1 and 4 are True (pose 0.1
    away), 2 and 3 False; query 3 has a true match (ref 4) that is not its candidate."""
    D = np.full((5, 5), 0.9)
    D[np.arange(5), np.arange(5)] = [0.1, 0.2, 0.3, 0.4, 0.5]
    ref = np.array([[10.0 * i, 0, 0] for i in range(5)])
    qry = np.array([[0.1, 0, 0], [10.1, 0, 0], [25, 0, 0], [39.9, 0, 0], [40.1, 0, 0]])
    return D, qry, ref


def test_summary_every_headline_number_by_hand():
    D, qry, ref = _summary_case()
    roc = place_recognition_roc(D, qry, None, ref, metric="precomputed", pose_threshold=0.5,
                                thresholds=[0.15, 0.25, 0.35, 0.45, 0.55])
    np.testing.assert_array_equal(roc.tp, [1, 2, 2, 2, 3])
    np.testing.assert_array_equal(roc.fp, [0, 0, 1, 2, 2])
    for counts in (roc.tp, roc.fp, roc.fn, roc.tn):
        assert counts.dtype.kind == "i"  # documented "ndarray of int"
    np.testing.assert_array_equal(roc.has_match, [True, True, False, True, True])
    # best: 0.25 (gmean sqrt(2/3)); (FPR, TPR) (0,1/3) (0,2/3) (.5,2/3) (1,2/3) (1,1);
    # VPR recall TP/4 = .25 .5 .5 .5 .75 against precision 1 1 2/3 .5 .6
    expected = {"auc": 2 / 3, "best_threshold": 0.25, "precision": 1.0, "recall": 2 / 3,
                "f1": 0.8, "pr_auc": 0.25 + 0.25 * (0.5 + 0.6) / 2,
                "recall_at_100_precision": 0.5, "tp": 2, "fn": 1, "fp": 0, "tn": 2,
                "pose_threshold": 0.5, "n_queries": 5}
    s = roc.summary()
    assert sorted(s) == sorted(expected)
    for key, value in expected.items():
        assert s[key] == pytest.approx(value, abs=1e-12), key


def test_undefined_precision_is_nan_without_a_warning():
    D, qry, ref = _summary_case()
    roc = place_recognition_roc(D, qry, None, ref, metric="precomputed", pose_threshold=0.5,
                                thresholds=[0.05, 0.15])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        p = roc.precision_curve
        f1 = roc.f1_curve
    assert np.isnan(p[0]) and p[1] == 1.0
    assert f1[0] == 0.0 and f1[1] == pytest.approx(2 / (2 + 2))


def test_pose_threshold_is_strict_for_candidates_and_matches():
    """Pose distances of exactly the threshold (0.25, exact in binary) are not True."""
    ref = np.array([[0.0, 0, 0], [10, 0, 0], [20, 0, 0]])
    qry = np.array([[0.25, 0, 0], [10.1, 0, 0], [19.0, 0, 0]])
    D = np.array([[0.1, 0.9, 0.9], [0.9, 0.2, 0.9], [0.9, 0.9, 0.3]])
    # query 2's candidate is 1.0 away; reference 0 is 0.25 from query 0 only
    roc = place_recognition_roc(D, qry, None, ref, metric="precomputed", pose_threshold=0.25,
                                thresholds=[0.15, 0.25, 0.35])
    np.testing.assert_array_equal(roc.candidate_is_true, [False, True, False])
    np.testing.assert_array_equal(roc.has_match, [False, True, False])
    np.testing.assert_array_equal(roc.tp, [0, 1, 1])
    np.testing.assert_array_equal(roc.fp, [1, 1, 2])
    r = recall_at_n(D, qry, None, ref, n=(1, 3), pose_threshold=0.25, metric="precomputed")
    assert r == {1: 1.0, 3: 1.0}  # only query 1 is matchable
    D2 = D.copy()
    D2[1] = [0.1, 0.2, 0.3]
    r = recall_at_n(D2, qry, None, ref, n=(1, 2), pose_threshold=0.25, metric="precomputed")
    assert r == {1: 0.0, 2: 1.0}


def _default_case():
    """6 queries near 24 references. Each query is posed near reference ``near``, 0.15 away
    (translation), 0.5 rad away (0.15 at rot_scale 0.3) or 0.5 away (translation), so that each
    paper default (0.2, 0.3, 1.0) decides some pair; the representations of queries 0-3 are noisy
    copies of their own reference's, those of 4 and 5 of the next reference's (3 away)."""
    rng = np.random.default_rng(5)
    Zr = rng.normal(size=(24, 6))
    near = np.array([0, 3, 7, 12, 18, 22])
    Zq = Zr[near + np.array([0, 0, 0, 0, 1, 1])] + 0.05 * rng.normal(size=(6, 6))
    pr = np.column_stack([3.0 * np.arange(24), np.zeros(24), np.zeros(24)])
    pq = pr[near].copy()
    pq[[0, 3], 0] += 0.15
    pq[[1, 4], 2] += 0.5
    pq[[2, 5], 0] += 0.5
    return Zq, pq, Zr, pr


def _recall_oracle(D, PD, pose_threshold, ns):
    """Rank of the first true match in a stable float64 sort of each row."""
    ranks = []
    for d, pd in zip(D, PD):
        good = pd < pose_threshold
        if good.any():
            order = np.argsort(d, kind="stable")
            ranks.append(int(np.flatnonzero(good[order])[0]))
    ranks = np.array(ranks)
    return {v: float(np.mean(ranks < v)) for v in ns}


def test_defaults_are_the_paper_settings():
    Zq, pq, Zr, pr = _default_case()
    paper = {"pose_threshold": 0.2, "metric": "correlation", "rot_scale": 0.3,
             "trans_scale": 1.0}
    a = place_recognition_roc(Zq, pq, Zr, pr).summary()
    assert a == place_recognition_roc(Zq, pq, Zr, pr, **paper).summary()
    r = recall_at_n(Zq, pq, Zr, pr)
    assert list(r) == [1, 5, 10, 20]
    assert r == recall_at_n(Zq, pq, Zr, pr, n=(1, 5, 10, 20), **paper)
    D = 1.0 - np.corrcoef(Zq, Zr)[:6, 6:]
    assert r == _recall_oracle(D, _pose_oracle(pq, pr, 0.3, 1.0), 0.2, (1, 5, 10, 20))
    assert r[1] == pytest.approx(3 / 4)  # matchable: 0, 1, 3, 4; 4's nearest is 3 away
    # each default decides the result here (else the comparisons above could not fail)
    for key, other in (("pose_threshold", 1.2), ("rot_scale", 1.3), ("trans_scale", 2.0)):
        assert place_recognition_roc(Zq, pq, Zr, pr, **{key: other}).summary() != a, key
        assert recall_at_n(Zq, pq, Zr, pr, **{key: other}) != r, key


def test_recall_at_n_pose_scales_against_oracle():
    Zq, pq, Zr, pr = _default_case()
    D = np.sqrt(((Zq[:, None, :] - Zr[None, :, :]) ** 2).sum(-1))
    ns = (1, 2, 24)
    r = recall_at_n(Zq, pq, Zr, pr, n=ns, metric="euclidean", pose_threshold=0.3,
                    rot_scale=0.9, trans_scale=0.5)
    assert r == _recall_oracle(D, _pose_oracle(pq, pr, 0.9, 0.5), 0.3, ns)
    # matchable: 0, 3 (0.075), 2, 5 (0.25), not 1, 4 (0.45); 5's nearest is 3 away
    assert r[1] == pytest.approx(3 / 4)


def test_recall_at_n_ties_rank_by_reference_index_for_any_n():
    """Distances with many ties: every N, asked alone or with others, as a stable sort."""
    rng = np.random.default_rng(0)
    n_ref = 30
    ref = np.column_stack([10.0 * np.arange(n_ref), np.zeros(n_ref), np.zeros(n_ref)])
    qry = ref[rng.integers(0, n_ref, 8)]
    D = rng.integers(0, 4, size=(8, n_ref)) / 4.0
    PD = _pose_oracle(qry, ref, 0.3, 1.0)
    full = _recall_oracle(D, PD, 0.2, range(1, n_ref + 1))
    assert len(set(full.values())) > 3  # the ranks spread over several N
    for ns in ((1, 2, 3), (3,), (1, 2, 3, n_ref), (n_ref - 1,), (n_ref,), (7, 2)):
        assert recall_at_n(D, qry, None, ref, n=ns, metric="precomputed") == \
            {v: full[v] for v in ns}


@pytest.mark.parametrize("call, kwargs, match", [
    ("roc", {"poses_query": np.zeros((4, 2))}, r"^poses_query must have 3 features"),
    ("roc", {"poses_ref": np.zeros((4, 2))}, r"^poses_ref must have 3 features"),
    ("roc", {"Z_query": np.zeros((4, 3))}, r"^distances \(Z_query\) must have shape \(4, 4\)"),
    ("roc", {"thresholds": [[0.1, 0.2], [0.3, 0.4]]}, r"^thresholds must be 1-D"),
    ("roc", {"thresholds": [0.5]}, r"^thresholds must have at least 2 row"),
    ("roc", {"thresholds": [0.1, 0.1, 0.2]}, r"^thresholds must be strictly increasing"),
    ("roc", {"thresholds": np.array([2, 1], dtype=np.uint8)},
     r"^thresholds must be strictly increasing"),
    ("roc", {"pose_threshold": 0.0}, r"^pose_threshold must be a finite number > 0"),
    ("recall", {"pose_threshold": -1.0}, r"^pose_threshold must be a finite number > 0"),
    ("recall", {"n": (1, 0)}, r"^n must be an integer >= 1, got 0"),
])
def test_refusals_name_the_argument(call, kwargs, match):
    D, qry, ref = _constructed()
    arrays = {"Z_query": D, "poses_query": qry, "poses_ref": ref}
    settings = {k: v for k, v in kwargs.items() if k not in arrays}
    arrays.update({k: v for k, v in kwargs.items() if k in arrays})
    if call == "recall":
        settings.setdefault("n", (1,))
    fn = place_recognition_roc if call == "roc" else recall_at_n
    with pytest.raises(ValueError, match=match):
        fn(arrays["Z_query"], arrays["poses_query"], None, arrays["poses_ref"],
           metric="precomputed", **settings)


@pytest.mark.parametrize("which, match", [
    ("Zq_1d", r"^Z_query must be 2-D"),
    ("Zr_1d", r"^Z_ref must be 2-D"),
    ("Zq_len", r"^Z_query and poses_query must have the same number of samples"),
    ("Zr_len", r"^Z_ref and poses_ref must have the same number of samples"),
])
def test_representation_refusals_name_the_argument(which, match):
    Zq, Zr, pq, pr = _rect_case()
    Zq = {"Zq_1d": Zq[:, 0], "Zq_len": Zq[:2]}.get(which, Zq)
    Zr = {"Zr_1d": Zr[:, 0], "Zr_len": Zr[:4]}.get(which, Zr)
    with pytest.raises(ValueError, match=match):
        cross_distances(Zq, pq, Zr, pr)
