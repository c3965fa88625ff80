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
