import numpy as np
import pytest
from scipy.spatial.distance import cdist, pdist, squareform

from multipred.analysis import (
    _common,
    paired_pose_distance,
    pose_distance,
    pose_rdm,
    representation_distance,
    representation_rdm,
    wrap_angle,
)


@pytest.fixture
def Z():
    return np.random.default_rng(0).normal(size=(37, 9))


@pytest.mark.parametrize("metric", ["correlation", "cosine", "euclidean"])
def test_rdm_matches_scipy(Z, metric):
    D = representation_rdm(Z, metric=metric, dtype=np.float64)
    ref = squareform(pdist(Z, metric))
    np.testing.assert_allclose(D, ref, atol=1e-12)
    assert np.array_equal(D, D.T) and np.all(np.diag(D) == 0)


@pytest.mark.parametrize("metric", ["correlation", "cosine", "euclidean"])
def test_cross_distance_matches_scipy(Z, metric):
    A, B = Z[:11], Z[11:] * 2.0 + 1.0
    np.testing.assert_allclose(representation_distance(A, B, metric=metric, dtype=np.float64),
                               cdist(A, B, metric), atol=1e-12)


def test_rdm_float32_default_and_blocks(Z, monkeypatch):
    full = representation_rdm(Z)
    assert full.dtype == np.float32
    monkeypatch.setattr(_common, "BLOCK_ELEMENTS", 40)  # one or two rows a block
    blocked = representation_rdm(Z)
    np.testing.assert_allclose(blocked, full, atol=1e-6)
    assert np.array_equal(blocked, blocked.T)


def test_correlation_hand_case():
    Z = np.array([[1.0, 2.0, 3.0], [3.0, 2.0, 1.0], [2.0, 4.0, 6.0]])
    D = representation_rdm(Z, dtype=np.float64)
    np.testing.assert_allclose(D, [[0, 2, 0], [2, 0, 2], [0, 2, 0]], atol=1e-12)


def test_constant_row_refused():
    Z = np.random.default_rng(1).random((5, 4))
    Z[3] = 0.7
    with pytest.raises(ValueError, match="constant row.*index 3"):
        representation_rdm(Z)
    Z[3] = 0.0
    with pytest.raises(ValueError, match="all-zero row"):
        representation_rdm(Z, metric="cosine")


@pytest.mark.parametrize("bad, match", [
    (np.ones(4), "must be 2-D"),
    (np.array([[1.0, np.nan], [2.0, 3.0]]), "NaN"),
    (np.ones((1, 3)), "at least 2 row"),
])
def test_rdm_bad_input(bad, match):
    with pytest.raises(ValueError, match=match):
        representation_rdm(bad)


def test_rdm_bad_metric_and_width(Z):
    with pytest.raises(ValueError, match="metric must be one of"):
        representation_rdm(Z, metric="manhattan")
    with pytest.raises(ValueError, match="same number of features"):
        representation_distance(Z, Z[:, :3])


def test_angle_wrapping_359_vs_1_degree():
    a = np.array([[0.0, 0.0, 359.0]])
    b = np.array([[0.0, 0.0, 1.0]])
    d = pose_distance(a, b, rot_scale=1.0, degrees=True, dtype=np.float64)
    assert d[0, 0] == pytest.approx(2.0)
    rad = pose_distance(np.deg2rad(a), np.deg2rad(b), rot_scale=1.0, dtype=np.float64)
    assert rad[0, 0] == pytest.approx(np.deg2rad(2.0))
    assert wrap_angle(np.pi) == pytest.approx(-np.pi)
    assert wrap_angle(3 * np.pi + 0.1) == pytest.approx(-np.pi + 0.1)


def test_pose_distance_hand_case():
    a = np.array([[0.0, 0.0, 0.0], [1.0, 1.0, np.pi / 2]])
    b = np.array([[3.0, 4.0, np.pi], [1.0, 1.0, -np.pi / 2]])
    d = pose_distance(a, b, dtype=np.float64)  # 0.3 |dtheta| + 1.0 |dxy|
    expected = [[0.3 * np.pi + 5.0, 0.3 * np.pi / 2 + np.sqrt(2)],
                [0.3 * np.pi / 2 + np.hypot(2, 3), 0.3 * np.pi]]
    np.testing.assert_allclose(d, expected, atol=1e-12)
    np.testing.assert_allclose(paired_pose_distance(a, b), np.diag(expected), atol=1e-12)


def test_pose_distance_against_naive_loop():
    rng = np.random.default_rng(3)
    a = rng.uniform(-5, 5, (13, 3))
    b = rng.uniform(-5, 5, (7, 3))
    a[:, 2] *= 3  # angles well outside [-pi, pi)
    d = pose_distance(a, b, rot_scale=0.7, trans_scale=2.0, dtype=np.float64)
    for i in range(13):
        for j in range(7):
            dth = abs(np.arctan2(np.sin(a[i, 2] - b[j, 2]), np.cos(a[i, 2] - b[j, 2])))
            ref = 0.7 * dth + 2.0 * np.linalg.norm(a[i, :2] - b[j, :2])
            assert d[i, j] == pytest.approx(ref, abs=1e-10)


def test_pose_rdm_normalised():
    poses = np.random.default_rng(4).uniform(-1, 1, (20, 3))
    P = pose_rdm(poses)
    raw = pose_distance(poses, dtype=np.float64)
    assert P.max() == pytest.approx(1.0)
    np.testing.assert_allclose(P, raw / raw.max(), atol=1e-6)
    assert np.all(np.diag(P) == 0)
    np.testing.assert_allclose(pose_rdm(poses, normalise=False), raw, atol=1e-6)


def test_pose_rdm_refusals():
    with pytest.raises(ValueError, match="all identical"):
        pose_rdm(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="must have 3 features"):
        pose_rdm(np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN"):
        pose_rdm(np.array([[0, 0, 0], [1, np.nan, 0]]))
    with pytest.raises(ValueError, match="rot_scale"):
        pose_rdm(np.ones((3, 3)), rot_scale=-1)
    with pytest.raises(ValueError, match="same shape"):
        paired_pose_distance(np.zeros((3, 3)), np.zeros((2, 3)))


def _pose_eq9(pa, pb, rot_scale, trans_scale, full):
    """Eq. 9 one pair at a time in float64 (``full``: 2 pi, or 360 for degrees)."""
    out = np.empty((len(pa), len(pb)))
    for i, a in enumerate(pa):
        for j, b in enumerate(pb):
            r = abs(a[2] - b[2]) % full
            out[i, j] = (trans_scale * np.hypot(a[0] - b[0], a[1] - b[1])
                         + rot_scale * min(r, full - r))
    return out


_POSES_DEG = np.array([[0.0, 0.0, 359.0], [1.0, 2.0, 1.0], [-3.0, 0.5, 180.0],
                       [2.0, -1.0, 90.0]])


def test_wrap_angle_degrees_and_float64_against_hand_values():
    np.testing.assert_array_equal(wrap_angle([190, -190, 540, 180, -180], degrees=True),
                                  [-170, 170, -180, -180, -180])
    a = np.array([4.0, -4.0, 10.0], dtype=np.float32)
    w = wrap_angle(a)
    assert w.dtype == np.float64  # computed in float64 whatever the input precision
    np.testing.assert_allclose(w, np.float64(a) - 2 * np.pi * np.array([1, -1, 2]),
                               rtol=0, atol=1e-14)


def test_pose_distance_and_rdm_settings_against_oracle():
    """Non-default scales, degrees and dtype, each against the float64 oracle."""
    pa, pb = _POSES_DEG, _POSES_DEG[[3, 0, 1]] + [0.5, 0.0, 20.0]
    ref = _pose_eq9(pa, pb, 0.05, 2.0, 360.0)
    D = pose_distance(pa, pb, rot_scale=0.05, trans_scale=2.0, degrees=True, dtype=np.float64)
    assert D.dtype == np.float64
    np.testing.assert_allclose(D, ref, rtol=1e-13)
    assert pose_distance(pa, pb).dtype == np.float32  # the documented default
    np.testing.assert_allclose(pose_distance(pa, pb), _pose_eq9(pa, pb, 0.3, 1.0, 2 * np.pi),
                               rtol=1e-6)
    # a zero weight is allowed (>= 0): translation only, rotation only
    np.testing.assert_allclose(pose_distance(pa, pb, rot_scale=0.0, dtype=np.float64),
                               _pose_eq9(pa, pb, 0.0, 1.0, 2 * np.pi), rtol=1e-13)
    np.testing.assert_allclose(pose_distance(pa, pb, trans_scale=0.0, dtype=np.float64),
                               _pose_eq9(pa, pb, 0.3, 0.0, 2 * np.pi), rtol=1e-13)
    P = pose_rdm(pa, rot_scale=0.05, trans_scale=2.0, degrees=True, dtype=np.float64)
    assert P.dtype == np.float64 and pose_rdm(pa).dtype == np.float32
    own = _pose_eq9(pa, pa, 0.05, 2.0, 360.0)
    np.testing.assert_allclose(P, own / own.max(), rtol=1e-13)
    # a set whose largest distance is below 1 is normalised, too
    small = np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.2, 0.0]])
    np.testing.assert_allclose(pose_rdm(small, dtype=np.float64),
                               _pose_eq9(small, small, 0.3, 1.0, 2 * np.pi) / np.hypot(0.1, 0.2),
                               rtol=1e-13)


def test_paired_pose_distance_settings_against_oracle():
    pa, pb = _POSES_DEG, _POSES_DEG[[3, 0, 1, 2]] + [0.5, 0.0, 20.0]
    d = paired_pose_distance(pa, pb, rot_scale=0.05, trans_scale=2.0, degrees=True)
    np.testing.assert_allclose(d, np.diag(_pose_eq9(pa, pb, 0.05, 2.0, 360.0)), rtol=1e-13)
    rad = np.array([[0.0, 0.0, 3.0], [1.0, 1.0, -3.0]])
    rb = np.array([[0.0, 1.0, -3.0], [1.0, 1.0, 3.0]])
    np.testing.assert_allclose(paired_pose_distance(rad, rb),  # radians by default
                               np.diag(_pose_eq9(rad, rb, 0.3, 1.0, 2 * np.pi)), rtol=1e-13)
    np.testing.assert_allclose(paired_pose_distance(rad, rb, rot_scale=0.0, trans_scale=0.0),
                               [0.0, 0.0])


@pytest.mark.parametrize("call, match", [
    (lambda p, q: pose_distance(p[:, :2]), r"^poses must have 3 features"),
    (lambda p, q: pose_distance(p[:, :2], q), r"^poses_a must have 3 features"),
    (lambda p, q: pose_distance(p, q[:, :2]), r"^poses_b must have 3 features"),
    (lambda p, q: pose_distance(p, q, rot_scale=-1.0), r"^rot_scale must be a finite number >= 0"),
    (lambda p, q: pose_distance(p, q, trans_scale=-1.0),
     r"^trans_scale must be a finite number >= 0"),
    (lambda p, q: paired_pose_distance(p[:, :2], q), r"^poses_a must have 3 features"),
    (lambda p, q: paired_pose_distance(p, q[:, :2]), r"^poses_b must have 3 features"),
    (lambda p, q: paired_pose_distance(p, q, rot_scale=-1.0),
     r"^rot_scale must be a finite number >= 0"),
    (lambda p, q: paired_pose_distance(p, q, trans_scale=-1.0),
     r"^trans_scale must be a finite number >= 0"),
    (lambda p, q: pose_rdm(p[:, :2]), r"^poses must have 3 features"),
    (lambda p, q: pose_rdm(p[:1]), r"^poses must have at least 2 row"),
])
def test_pose_refusals_name_the_argument(call, match):
    with pytest.raises(ValueError, match=match):
        call(_POSES_DEG, _POSES_DEG + 1.0)


def test_representation_refusals_name_the_argument():
    Z = np.random.default_rng(1).normal(size=(5, 4))
    flat = Z.copy()
    flat[2] = 0.25
    for call, match in (
            (lambda: representation_distance(Z[:, 0], Z), r"^Z_a must be 2-D"),
            (lambda: representation_distance(Z, Z[:, 0]), r"^Z_b must be 2-D"),
            (lambda: representation_distance(flat, Z), r"^Z_a has 1 constant row"),
            (lambda: representation_distance(Z, flat), r"^Z_b has 1 constant row"),
            (lambda: representation_distance(flat), r"^Z has 1 constant row"),
            (lambda: representation_rdm(Z[:, 0]), r"^Z must be 2-D"),
            (lambda: representation_rdm(flat), r"^Z has 1 constant row")):
        with pytest.raises(ValueError, match=match):
            call()


def test_constant_row_of_large_values_is_refused_and_tiny_row_is_not():
    """The zero-norm tolerance scales with the largest |value|: a constant row of 123456.7
    keeps ~4e-11 of rounding after its mean is removed, and is still refused; a row of norm
    1.5e-12 among values of order 1 is a direction and is kept (cosine)."""
    Z = np.random.default_rng(2).normal(size=(4, 7))
    Z[1] = 123456.7
    with pytest.raises(ValueError, match=r"^Z has 1 constant row"):
        representation_distance(Z)
    Y = np.array([[1.5e-12, 0.0], [0.6, 0.8], [0.0, 1.0]])
    np.testing.assert_allclose(representation_distance(Y, metric="cosine", dtype=np.float64),
                               cdist(Y, Y, "cosine"), atol=1e-15)


def test_integer_and_float32_representations_are_computed_in_float64():
    rng = np.random.default_rng(3)
    Zi = rng.integers(-5, 6, size=(6, 5))
    np.testing.assert_allclose(representation_distance(Zi, metric="euclidean",
                                                       dtype=np.float64),
                               cdist(Zi, Zi), rtol=1e-12, atol=1e-12)
    Zf = rng.normal(size=(6, 5)).astype(np.float32)
    Z64 = Zf.astype(np.float64)
    np.testing.assert_allclose(representation_distance(Zf, dtype=np.float64),
                               cdist(Z64, Z64, "correlation"), rtol=0, atol=1e-13)
    R = representation_rdm(Zf, dtype=np.float64)
    assert R.dtype == np.float64
    np.testing.assert_allclose(R, squareform(pdist(Z64, "correlation")), rtol=0, atol=1e-13)


def test_correlation_distance_stays_within_0_and_2():
    """Unit rows whose dot products round past -1 and +1 (seed 2, 50 features: 1 - G reaches
    2 + 4e-16 and -4e-16 unclipped) still give distances in [0, 2]."""
    Z = np.random.default_rng(2).normal(size=(8, 50))
    both = np.concatenate([Z, -Z])
    D = representation_distance(Z, both, dtype=np.float64)
    assert D.min() >= 0.0 and D.max() <= 2.0
    np.testing.assert_allclose(D, cdist(Z, both, "correlation"), atol=1e-15)


def test_row_blocks_cover_the_rows_in_steps_of_elements_over_columns():
    def blocks(*args, **kw):
        return [(s.start, s.stop) for s in _common.row_blocks(*args, **kw)]

    assert blocks(10, 3, elements=7) == [(0, 2), (2, 4), (4, 6), (6, 8), (8, 10)]
    assert blocks(4, 1, elements=3) == [(0, 3), (3, 4)]
    assert blocks(3, 5, elements=2) == [(0, 1), (1, 2), (2, 3)]  # at least one row a block
    assert blocks(3, 0, elements=2) == [(0, 2), (2, 3)]  # no columns counts as one


def test_matrix_checks_default_names_sizes_and_float_conversion():
    with pytest.raises(ValueError, match="^dtype must be float32"):
        _common.check_dtype(np.int32)
    with pytest.raises(ValueError, match="^poses must be 2-D"):
        _common.check_poses(np.zeros((2, 2, 3)))
    with pytest.raises(ValueError, match="^poses must be 2-D"):
        _common.check_poses(np.zeros(3))
    assert _common.check_poses(np.zeros((2, 3), np.float32)).dtype == np.float64
    assert _common.check_square(np.eye(3), "D").shape == (3, 3)  # three samples are enough
    for check in (_common.check_square, _common.check_matrix):
        with pytest.raises(ValueError, match="^D contains 1 NaN"):
            check(np.diag([1.0, np.nan, 1.0]), "D")
        assert check(np.eye(3, dtype=np.int64), "D").dtype == np.float64
        assert check(np.eye(3, dtype=np.float32), "D").dtype == np.float32
    with pytest.raises(ValueError, match="^S must be 2-D"):
        _common.check_matrix(np.zeros(3), "S")


def test_symmetry_tolerance_is_relative_to_the_largest_magnitude_and_strict():
    A = np.zeros((3, 3))
    A[0, 1] = 1.5e-5  # below 1 the scale is 1: off by 1.5 rtol
    with pytest.raises(ValueError, match=r"^A must be symmetric.*A\[0, 1\] != A\[1, 0\]"):
        _common.check_symmetric(A, "A")
    B = np.full((3, 3), 100.0)
    B[0, 1] += 5e-4  # 0.5 rtol of the largest magnitude
    _common.check_symmetric(B, "B")
    C = np.zeros((3, 3))
    C[0, 1] = 0.5
    _common.check_symmetric(C, "C", rtol=0.5)  # a difference equal to the tolerance passes


def test_a_row_whose_norm_is_the_tolerance_itself_is_refused():
    Z = np.array([[1.0, 0.0], [1e-12, 0.0], [0.0, 1.0]])  # the norm 1e-12 is 1e-12 * max|Z|
    with pytest.raises(ValueError, match=r"has 1 all-zero row\(s\) \(first at index 1\)"):
        representation_distance(Z, metric="cosine")
