import numpy as np
import pytest

from multipred.analysis import ViewCellMemory, place_recognition_roc, pose_rdm, rsa
from multipred.baselines._templates_kernels import shifted_mad_kernel, shifted_mad_numpy
from multipred.baselines.templates import (
    TemplateMatcher,
    grey_templates,
    template_distance_matrix,
    template_distances,
)


def test_grey_templates_area_average_hand_case():
    img = np.zeros((1, 4, 4, 3))
    img[0, :2, :2] = 1.0          # top-left quadrant white
    img[0, 2:, 2:, 0] = 1.0       # bottom-right quadrant pure red
    T = grey_templates(img, (2, 2), image_shape=(4, 4, 3))
    np.testing.assert_allclose(T[0], [[1.0, 0.0], [0.0, 0.299]], atol=1e-6)
    # non-integer factor: 3 -> 2 averages with fractional weights
    g = np.array([[[0.0, 0.3, 0.9]]])  # (1, 1, 3) grey
    T = grey_templates(g, (1, 2))
    np.testing.assert_allclose(T[0, 0], [(0.0 + 0.5 * 0.3) / 1.5, (0.5 * 0.3 + 0.9) / 1.5],
                               atol=1e-6)


def test_uint8_float_and_flat_inputs_agree():
    rng = np.random.default_rng(0)
    u8 = rng.integers(0, 256, (3, 45, 80, 3), dtype=np.uint8)
    f = u8 / 255.0
    a = grey_templates(u8)
    np.testing.assert_allclose(a, grey_templates(f), atol=1e-6)
    np.testing.assert_allclose(a, grey_templates(f.reshape(3, -1)), atol=1e-6)
    assert a.shape == (3, 22, 40) and a.dtype == np.float32


def test_shifted_mad_hand_case():
    a = np.array([[[0.0, 1.0, 0.0]]], dtype=np.float32)
    b = np.array([[[1.0, 0.0, 0.0]]], dtype=np.float32)
    # shift 0: mean(|0-1|, |1-0|, 0) = 2/3; s=+1: a[1:] vs b[:2] = 0; s=-1: a[:2] vs b[1:] = 0.5
    assert template_distance_matrix(a, b, shift=0)[0, 0] == pytest.approx(2 / 3)
    assert template_distance_matrix(a, b, shift=1)[0, 0] == pytest.approx(0.0)
    assert template_distance_matrix(b, a, shift=1)[0, 0] == pytest.approx(0.0)


def test_shift_recovers_a_panned_view():
    rng = np.random.default_rng(1)
    A = rng.random((1, 6, 30)).astype(np.float32)
    B = rng.random((1, 6, 30)).astype(np.float32)
    B[0, :, :27] = A[0, :, 3:]   # the camera turned: B is A moved 3 px to the left
    assert template_distance_matrix(A, B, shift=3)[0, 0] == pytest.approx(0.0, abs=1e-7)
    assert template_distance_matrix(A, B, shift=2)[0, 0] > 0.1


@pytest.mark.parametrize("shift", [0, 2, 5])
def test_kernel_matches_numpy_twin(shift):
    rng = np.random.default_rng(shift)
    Q = rng.random((7, 5, 12)).astype(np.float32)
    R = rng.random((9, 5, 12)).astype(np.float32)
    np.testing.assert_allclose(shifted_mad_kernel(Q, R, shift, False, np.empty((7, 9))),
                               shifted_mad_numpy(Q, R, shift), atol=1e-12)
    W = template_distance_matrix(Q, shift=shift)
    np.testing.assert_allclose(W, template_distance_matrix(Q, shift=shift, use_numba=False),
                               atol=1e-7)
    assert np.array_equal(W, W.T) and np.all(np.diag(W) == 0)


def _plain_loop(Q, R, shift):
    """The distance as written: float64 terms summed row by row, column by column."""
    out = np.empty((len(Q), len(R)))
    h, w = Q.shape[1:]
    for i in range(len(Q)):
        for j in range(len(R)):
            best = np.inf
            for s in range(-shift, shift + 1):
                a0, b0, width = max(s, 0), max(-s, 0), w - abs(s)
                acc = 0.0
                for y in range(h):
                    for x in range(width):
                        acc += abs(float(Q[i, y, a0 + x]) - float(R[j, y, b0 + x]))
                best = min(best, acc / (h * width))
            out[i, j] = best
    return out


@pytest.mark.parametrize("symmetric", [False, True])
def test_kernel_equals_the_plain_loop_across_blocks(symmetric):
    # more references than one block of the kernel, and a last block that is only partly full
    from multipred.baselines._templates_kernels import BLOCK

    rng = np.random.default_rng(7)
    R = rng.random((BLOCK + 9, 3, 8)).astype(np.float32)
    Q = R if symmetric else rng.random((5, 3, 8)).astype(np.float32)
    got = shifted_mad_kernel(Q, R, 2, symmetric, np.full((len(Q), len(R)), -1.0))
    # same terms in the same order in float64: equal, not merely close
    np.testing.assert_array_equal(got, _plain_loop(Q, R, 2))


def test_tactile_combination_vita_slam_style():
    rng = np.random.default_rng(2)
    imgs = rng.random((4, 45, 80, 3))
    tact = rng.random((4, 72))
    vis = template_distances(imgs)
    m = TemplateMatcher(visual_scale=0.25, tactile_weight=2.0)
    D = m.distances({"visual": imgs, "tactile": tact})
    tac = np.abs(tact[:, None] - tact[None]).mean(axis=2)
    np.testing.assert_allclose(D, vis / 0.25 + 2.0 * tac, rtol=1e-5, atol=1e-6)
    cross = m.distances({"visual": imgs[:2], "tactile": tact[:2]},
                        {"visual": imgs[2:], "tactile": tact[2:]})
    np.testing.assert_allclose(cross, D[:2, 2:], rtol=1e-5)
    only_t = TemplateMatcher(tactile_weight=1.0).distances({"tactile": tact})
    np.testing.assert_allclose(only_t, tac, atol=1e-6)
    assert "shift=5" in repr(m)


def test_distances_go_through_the_analysis():
    rng = np.random.default_rng(3)
    n = 30
    poses = np.column_stack([np.linspace(0, 3, n), np.zeros(n), np.zeros(n)])
    # a smooth panorama: the view is a window that slides 8 px per step with x, so nearby
    # poses look alike and far ones do not
    x = np.arange(400)
    prof = 0.5 + 0.5 * np.sin(x[:, None] * rng.uniform(0.005, 0.03, 4)
                              + rng.uniform(0, 6, 4)).mean(axis=1)
    pano = np.broadcast_to(prof[None, :, None] * np.linspace(0.5, 1, 45)[:, None, None],
                           (45, 400, 3))
    imgs = np.stack([pano[:, 8 * i:8 * i + 80] for i in range(n)])
    m = TemplateMatcher(shift=5)
    D = m.distances(imgs)
    assert D.shape == (n, n)
    assert rsa(D, pose_rdm(poses)).mean_rho > 0.5
    out = ViewCellMemory(threshold=0.06, metric="precomputed").run(D, poses)
    assert out.cell.shape == (n,)
    q, r = np.arange(0, n, 2), np.arange(1, n // 2, 2)  # half the queries have no match
    roc = place_recognition_roc(m.distances(imgs[q], imgs[r]), poses[q], None, poses[r],
                                metric="precomputed", pose_threshold=0.15)
    assert roc.auc > 0.7


def test_refusals():
    imgs = np.random.default_rng(0).random((3, 45, 80, 3))
    with pytest.raises(ValueError, match=r"uint8 or float in \[0, 1\]"):
        grey_templates(imgs * 255.0)
    with pytest.raises(ValueError, match="flattened images"):
        grey_templates(np.zeros((3, 100)))
    with pytest.raises(ValueError, match="must not exceed"):
        grey_templates(imgs, (50, 40))
    with pytest.raises(ValueError, match="size must be"):
        TemplateMatcher(size=5)
    with pytest.raises(ValueError, match="shift must be smaller"):
        TemplateMatcher(shift=40).distances(imgs)
    with pytest.raises(ValueError, match="NaN"):
        grey_templates(np.full((2, 45, 80, 3), np.nan))
    with pytest.raises(ValueError, match="tactile_weight > 0 needs"):
        TemplateMatcher(tactile_weight=1.0).distances(imgs, imgs)
    with pytest.raises(ValueError, match="needs images"):
        TemplateMatcher().distances({"tactile": np.zeros((3, 72))})
    with pytest.raises(ValueError, match="may hold 'visual' and 'tactile'"):
        TemplateMatcher().distances({"audio": imgs})
    with pytest.raises(ValueError, match="must match the images"):
        template_distances(imgs, tactile_query=np.zeros((2, 72)), tactile_weight=1.0)


def test_entry_matches_a_set_against_itself_once_with_the_full_products_values(monkeypatch):
    import multipred.baselines.templates as T
    from multipred.experiments.models import make_entry
    from multipred.experiments.profiles import get_profile

    rng = np.random.default_rng(3)
    shape = (45, 80, 3)  # the simulated eyes' images: templates of the default 22 x 40
    views = {"visual": rng.random((11, 45 * 80 * 3)).astype(np.float32),
             "tactile": rng.random((11, 6)).astype(np.float32)}
    entry = make_entry("templates", get_profile("quick"), 0, shape)
    copy = {k: v.copy() for k, v in views.items()}
    kernel, modes = T.template_distance_matrix, []
    monkeypatch.setattr(T, "template_distance_matrix",
                        lambda Q, R=None, **kw: modes.append(R is None) or kernel(Q, R, **kw))
    for cond in (views, {"visual": views["visual"]}, {"tactile": views["tactile"]}):
        other = {k: copy[k] for k in cond}
        within = entry.distances(cond, cond)   # the same object: the within-set mode
        full = entry.distances(cond, other)    # equal arrays, another object: every pair
        np.testing.assert_array_equal(within, full)
        assert np.array_equal(within, within.T) and np.all(np.diag(within) == 0)
    assert modes == [True, False, True, False]  # the two conditions with images
