"""RatSLAM back-end: pose-cell dynamics, injection, relaxation, dead reckoning, checks, bytes."""

import json

import numpy as np
import pytest

from multipred.analysis import ate_rmse
from multipred.slam import ExperienceMap, PoseCells, RatSLAM
from multipred.slam import _numpy_ops as N
from multipred.slam.posecells import numba_usable
from multipred.slam.se2 import between, compose, wrap

SMALL = (15, 15, 36)  # 10-degree layers as OpenRatSLAM: coarser layers slow the packet down


def _circ_diff(a, b, n):
    d = (a - b) % n
    return np.minimum(d, n - d)


def test_kernels_sum_to_one_and_convolution_matches_direct_sum():
    k = N.gaussian_kernel(5, 2.0)
    assert k.sum() == pytest.approx(1.0) and k[0] == pytest.approx(k[-1])
    rng = np.random.default_rng(0)
    P = rng.random((5, 6, 7))
    out = N.wrap_convolve(P, k)
    i, j, t = 4, 0, 6                     # an edge cell: every tap wraps somewhere
    direct = sum(k[a] * k[b] * k[c] * P[(i + a - 2) % 5, (j + b - 2) % 6, (t + c - 2) % 7]
                 for a in range(5) for b in range(5) for c in range(5))
    assert out[i, j, t] == pytest.approx(direct, rel=1e-12)


@pytest.mark.parametrize("layer,forward,left,axis,sign", [
    (0, 0.1, 0.0, 0, +1),    # heading 0: forward is +x
    (9, 0.1, 0.0, 1, +1),    # heading pi/2 (36 layers): forward is +y
    (0, 0.0, 0.1, 1, +1),    # holonomic: left at heading 0 is +y
    (18, 0.0, 0.1, 1, -1),   # left at heading pi is -y
])
def test_path_integration_moves_the_packet_by_the_displacement_across_the_wrap(
        layer, forward, left, axis, sign):
    pc = PoseCells(SMALL, 0.1, backend="numpy")
    start = np.array([7.0, 7.0, float(layer)])
    pc.reset(start)
    for _ in range(3):                    # let the packet settle
        pc.step(0.0, 0.0, 0.0)
    before = pc.peak.copy()
    n = 24                                # 24 cells: more than one full wrap of 15
    for _ in range(n):
        pc.step(forward, left, 0.0)
    moved = (pc.peak[axis] - before[axis]) * sign % SMALL[axis]
    # the packet spans neighbouring layers, whose headings differ by +-10 degrees: it moves
    # about 1.5 % slower than commanded (0.36 of 24 cells)
    assert _circ_diff(moved, n % SMALL[axis], SMALL[axis]) < 0.5
    other = 1 - axis
    assert _circ_diff(pc.peak[other], before[other], SMALL[other]) < 0.3
    assert _circ_diff(pc.peak[2], before[2], SMALL[2]) < 0.3


def test_path_integration_rotates_across_the_theta_wrap_with_sub_layer_steps():
    pc = PoseCells(SMALL, 0.1, backend="numpy")
    pc.reset((7, 7, 30))
    for _ in range(3):
        pc.step(0.0, 0.0, 0.0)
    before = pc.peak[2]
    step = 0.4 * pc.layer_size            # 0.4 layers a step
    for _ in range(30):                   # 12 layers: from 30 across 36 -> 6
        pc.step(0.0, 0.0, step)
    assert _circ_diff(pc.peak[2], (before + 12.0) % 36, 36) < 0.3
    assert pc.activity.sum() == pytest.approx(1.0)


def test_injection_pulls_the_peak_to_the_injected_cell():
    pc = PoseCells(SMALL, 0.1, backend="numpy")
    pc.reset((4, 4, 3))
    pc.step(0.0, 0.0, 0.0)
    target = np.array([8.0, 5.0, 9.0])
    for _ in range(10):
        pc.inject(target, 0.15)
        pc.step(0.0, 0.0, 0.0)
    assert np.all(_circ_diff(pc.peak, target, np.array(SMALL)) < 0.5)
    pc2 = PoseCells(SMALL, 0.1, backend="numpy").reset((4, 4, 3))
    pc2.step(0.0, 0.0, 0.0)
    pc2.inject(target, 0.0)               # no energy, no pull
    pc2.step(0.0, 0.0, 0.0)
    assert np.all(_circ_diff(pc2.peak, [4, 4, 3], np.array(SMALL)) < 0.5)


@pytest.mark.skipif(not numba_usable(), reason="Numba JIT disabled or missing")
def test_numpy_twin_agrees_with_numba_kernel():
    from multipred.slam import _kernels as K

    rng = np.random.default_rng(3)
    P = rng.random(SMALL) ** 8
    P /= P.sum()
    ke, ki = N.gaussian_kernel(7, 1.0), N.gaussian_kernel(5, 2.0)
    for fwd, left, rot in [(0.3, -1.7, 0.4), (-2.2, 0.05, -3.6), (0.0, 0.0, 0.0)]:
        a = N.update(P, ke, ki, 2e-5, fwd, left, rot)
        b = K.update(P, ke, ki, 2e-5, fwd, left, rot)
        np.testing.assert_allclose(b, a, rtol=1e-10, atol=1e-15)
        P = a


def _walk(n=400, seed=0, drift=0.004):
    """Laps of a 1.6 m square room; odometry with a heading drift; truth and odometry poses."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 3 * 2 * np.pi, n)            # three laps of a circle of radius 0.8 m
    truth = np.column_stack([0.8 * np.cos(t), 0.8 * np.sin(t), wrap(t + np.pi / 2)])
    odo = [truth[0]]
    for i in range(1, n):
        m = between(truth[i - 1], truth[i])
        m = m * (1 + rng.normal(0, 0.02, 3)) + [0.0, 0.0, drift]
        odo.append(compose(odo[-1], m))
    return truth, np.array(odo)


def _place_views(truth, bins=8):
    """Oracle views: a one-hot code of the angular sector of the true position."""
    sector = (np.floor((np.arctan2(truth[:, 1], truth[:, 0]) + np.pi) / (2 * np.pi) * bins)
              .astype(int) % bins)
    Z = np.full((truth.shape[0], bins), 0.0)
    Z[np.arange(truth.shape[0]), sector] = 1.0
    return Z


def test_view_threshold_zero_reproduces_dead_reckoning():
    _truth, odo = _walk(120)
    slam = RatSLAM(view_threshold=0.0, shape=SMALL, cell_size=0.1, backend="numpy")
    rng = np.random.default_rng(1)
    for o in odo:
        r = slam.step(rng.normal(size=6), o)
        assert not r.is_loop_closure
    traj = slam.trajectory()
    np.testing.assert_allclose(traj[:, :2], odo[:, :2], atol=1e-9)
    np.testing.assert_allclose(wrap(traj[:, 2] - odo[:, 2]), 0.0, atol=1e-9)
    np.testing.assert_allclose(r.pose, traj[-1], atol=1e-12)


def test_views_that_recognise_revisits_correct_the_drift():
    truth, odo = _walk(400)
    Z = _place_views(truth)
    slam = RatSLAM(view_threshold=0.5, view_metric="euclidean", shape=SMALL, cell_size=0.1,
                   inject_skip_newest=0, backend="numpy")
    for z, o in zip(Z, odo):
        slam.step(z, o)
    assert slam.loop_closures.sum() > 0
    assert ate_rmse(slam.trajectory(), truth) < 0.5 * ate_rmse(odo, truth)


def test_relaxation_of_a_synthetic_loop_with_one_closure_reduces_its_error():
    rng = np.random.default_rng(2)
    n = 12
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    truth = np.column_stack([np.cos(ang), np.sin(ang), wrap(ang + np.pi / 2)])
    m = ExperienceMap(correction=0.5, loops=50)
    pose = truth[0].copy()
    m.add_node(pose, 0, np.zeros(3), 0)
    for i in range(1, n):
        # odometry that drifts: a heading bias and a little noise
        motion = between(truth[i - 1], truth[i]) + [0.0, 0.0, 0.04] + rng.normal(0, 0.01, 3)
        pose = compose(pose, motion)
        m.add_node(pose, i, np.zeros(3), i)
        m.add_link(i - 1, i, motion, 1)
    before = ate_rmse(m.poses, truth)
    m.add_link(n - 1, 0, between(truth[n - 1], truth[0]), 1, closure=True)
    for _ in range(10):
        m.relax()
    after = ate_rmse(m.poses, truth)
    assert after < 0.5 * before


def test_relaxation_leaves_a_consistent_chain_alone():
    m = ExperienceMap()
    m.add_node([0.0, 0.0, 0.0], 0, np.zeros(3), 0)
    m.add_node([1.0, 0.0, 0.5], 1, np.zeros(3), 1)
    m.add_link(0, 1, [1.0, 0.0, 0.5], 1)
    before = m.poses
    m.relax()
    np.testing.assert_allclose(m.poses, before, atol=1e-14)


@pytest.mark.skipif(not numba_usable(), reason="Numba JIT disabled or missing")
def test_numpy_and_numba_backends_give_the_same_run():
    truth, odo = _walk(150, seed=4)
    Z = _place_views(truth)
    runs = []
    for backend in ("numpy", "numba"):
        s = RatSLAM(view_threshold=0.5, view_metric="euclidean", shape=SMALL, cell_size=0.1,
                    inject_skip_newest=2, backend=backend)
        steps = [s.step(z, o) for z, o in zip(Z, odo)]
        runs.append((s.trajectory(), [r.experience for r in steps], s.loop_closures))
    np.testing.assert_allclose(runs[1][0], runs[0][0], atol=1e-9)
    assert runs[1][1] == runs[0][1]
    assert np.array_equal(runs[1][2], runs[0][2])


def test_same_inputs_same_bytes_and_reset_restarts():
    truth, odo = _walk(80, seed=5)
    Z = _place_views(truth)
    s = RatSLAM(view_threshold=0.5, view_metric="euclidean", shape=SMALL, cell_size=0.1)
    for z, o in zip(Z, odo):
        s.step(z, o)
    a = s.trajectory().tobytes()
    s.reset()
    assert s.trajectory().shape == (0, 3)
    for z, o in zip(Z, odo):
        s.step(z, o)
    assert s.trajectory().tobytes() == a


def test_bad_input_is_refused_by_name():
    s = RatSLAM(shape=SMALL)
    with pytest.raises(ValueError, match="odometry is required"):
        s.step(np.arange(4.0), None)
    with pytest.raises(ValueError, match="odometry"):
        s.step(np.arange(4.0), [0.0, np.nan, 0.0])
    with pytest.raises(ValueError, match="odometry"):
        s.step(np.arange(4.0), [0.0, 1.0])
    assert s.n_steps == 0
    s.step(np.arange(4.0), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="4-d representations"):
        s.step(np.arange(5.0), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="NaN"):
        s.step(np.array([0.0, 1.0, np.nan, 2.0]), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="cell_size"):
        RatSLAM(cell_size=-1.0)
    with pytest.raises(ValueError, match="excitation_width"):
        RatSLAM(excitation_width=4)
    with pytest.raises(ValueError, match="view_threshold|threshold"):
        RatSLAM(view_threshold=-0.1)
    with pytest.raises(ValueError, match="backend"):
        RatSLAM(backend="cuda")
    with pytest.raises(ValueError, match="shape"):
        RatSLAM(shape=(21, 21))


def test_view_cells_store_the_pose_cell_position_where_they_were_made():
    s = RatSLAM(view_threshold=0.5, view_metric="euclidean", shape=SMALL, backend="numpy")
    s.step(np.array([1.0, 0.0]), [0.0, 0.0, 0.0])
    s.step(np.array([0.0, 1.0]), [0.1, 0.0, 0.0])
    pcs = s.views.cell_pose_cells
    assert pcs.shape == (2, 3) and np.all(np.isfinite(pcs))
    np.testing.assert_allclose(pcs[0], [7, 7, 18])


def test_the_cropped_attractor_equals_the_full_computation():
    rng = np.random.default_rng(8)
    ke, ki = N.gaussian_kernel(7, 1.0), N.gaussian_kernel(5, 2.0)
    for centres in ([(1, 14, 35)], [(3, 3, 3), (11, 12, 20)]):   # across the wrap; two packets
        P = np.zeros((21, 21, 36))
        for c in centres:
            for _ in range(40):
                off = rng.integers(-2, 3, 3)
                P[tuple((np.array(c) + off) % P.shape)] += rng.random()
        P /= P.sum()
        E = N.wrap_convolve(P, ke)
        A = E - N.wrap_convolve(E, ki)
        A = np.where(A >= 2e-5, A - 2e-5, 0.0)
        np.testing.assert_allclose(N.attractor(P, ke, ki, 2e-5), A / A.sum(), rtol=1e-13,
                                   atol=1e-17)


def test_injection_adds_energy_to_the_nearest_wrapped_cell_only():
    pc = PoseCells(SMALL, 0.1, backend="numpy")
    rng = np.random.default_rng(0)
    pc.activity = rng.random(SMALL)
    before = pc.activity.copy()
    pc.inject((15.4, -0.6, 36.2), 0.25)   # rounds to (15, -1, 36), wraps to (0, 14, 0)
    expected = before.copy()
    expected[0, 14, 0] += 0.25
    np.testing.assert_array_equal(pc.activity, expected)
    for energy in (0.0, -0.5):            # no energy, or a negative one: nothing changes
        pc.inject((3, 3, 3), energy)
    np.testing.assert_array_equal(pc.activity, expected)


def test_settings_record_every_keyword_and_rebuild_the_same_back_end():
    given = {"view_threshold": 0.07, "view_metric": "cosine", "shape": [9, 11, 12],
             "cell_size": 0.3, "excitation_width": 5, "excitation_variance": 1.5,
             "inhibition_width": 3, "inhibition_variance": 2.5, "global_inhibition": 0.0003,
             "decode_radius": 2, "inject_energy": 0.2, "active_decay": 1.4,
             "decay_restore": 0.07, "inject_skip_newest": 4, "experience_threshold": 1.5,
             "correction": 0.4, "relax_loops": 7}
    slam = RatSLAM(**given, backend="numpy")
    assert slam.settings() == given
    json.dumps(slam.settings(), allow_nan=False)
    assert RatSLAM(**slam.settings(), backend="numpy").settings() == given


# ---------------------------------------------------------------- relative heading of a view
def _two_headings_walk(n=360, seed=0):
    """Two laps of a 0.8 m circle, the second facing 90 degrees left of the first (the base is
    holonomic); odometry with 2 % noise. Returns truth, odometry."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 2 * 2 * np.pi, n)
    face = wrap(t + np.pi / 2 + np.where(t >= 2 * np.pi, np.pi / 2, 0.0))
    truth = np.column_stack([0.8 * np.cos(t), 0.8 * np.sin(t), face])
    odo = [truth[0]]
    for i in range(1, n):
        odo.append(compose(odo[-1], between(truth[i - 1], truth[i]) * (1 + rng.normal(0, 0.02, 3))))
    return truth, np.array(odo)


def _sectors(truth, bins=12):
    """Position-only views: a one-hot code of the angular sector of the true position."""
    s = (np.floor((np.arctan2(truth[:, 1], truth[:, 0]) + np.pi) / (2 * np.pi) * bins)
         .astype(int) % bins)
    return np.eye(bins)[s]


def _run(truth, odo, rel):
    slam = RatSLAM(view_threshold=0.5, view_metric="euclidean", shape=SMALL, cell_size=0.1,
                   inject_skip_newest=0, experience_threshold=40.0, backend="numpy")
    steps = []
    H = truth[:, 2]
    for i, (z, o) in enumerate(zip(_sectors(truth), odo)):
        steps.append(slam.step(z, o, wrap(H[i] - H[:i]) if rel else None))
    return slam, steps


def test_a_zero_relative_heading_changes_no_byte():
    truth, odo = _two_headings_walk(120)
    a, _ = _run(truth, odo, rel=False)
    b = RatSLAM(view_threshold=0.5, view_metric="euclidean", shape=SMALL, cell_size=0.1,
                inject_skip_newest=0, experience_threshold=40.0, backend="numpy")
    for i, (z, o) in enumerate(zip(_sectors(truth), odo)):
        b.step(z, o, np.zeros(i))
    assert a.trajectory().tobytes() == b.trajectory().tobytes()
    assert a.map.poses.tobytes() == b.map.poses.tobytes()


def test_closures_place_the_robot_at_the_experience_turned_by_the_view():
    truth, odo = _two_headings_walk()
    with_rel, steps = _run(truth, odo, rel=True)
    without, _ = _run(truth, odo, rel=False)
    closing = [s for s in steps if s.is_loop_closure]
    assert len(closing) >= 5
    # second-lap closures to first-lap experiences: the view says 90 degrees to the left
    late = [s for s in closing if abs(s.relative_heading - np.pi / 2) < 0.1]
    assert late, [round(s.relative_heading, 2) for s in closing]
    # the robot keeps its true heading through the closures; without the heading it takes the
    # first lap's and the second lap's path turns away from the circle
    err_rel = np.abs(wrap(with_rel.trajectory()[:, 2] - truth[:, 2]))
    err_none = np.abs(wrap(without.trajectory()[:, 2] - truth[:, 2]))
    assert np.median(err_rel[180:]) < 0.1
    assert np.median(err_none[180:]) > 0.5
    assert ate_rmse(with_rel.trajectory(), truth) < 0.5 * ate_rmse(without.trajectory(), truth)


def test_the_injection_turns_by_the_relative_heading():
    truth, odo = _two_headings_walk()
    slam = RatSLAM(view_threshold=0.5, view_metric="euclidean", shape=SMALL, cell_size=0.1,
                   inject_skip_newest=0, experience_threshold=40.0, backend="numpy")
    seen = []
    inject = slam.pose_cells.inject
    slam.pose_cells.inject = lambda at, e: (seen.append(np.array(at, float)), inject(at, e))
    H = truth[:, 2]
    for i, (z, o) in enumerate(zip(_sectors(truth), odo)):
        n_before = len(seen)
        r = slam.step(z, o, wrap(H[i] - H[:i]))
        if len(seen) > n_before:
            stored = slam.views.cell_pose_cells[r.view_cell]
            want = stored[2] + r.relative_heading / slam.pose_cells.layer_size
            assert seen[-1][2] == pytest.approx(want)
            np.testing.assert_array_equal(seen[-1][:2], stored[:2])
    assert len(seen) > 0


def test_a_bad_relative_heading_is_refused_by_name():
    s = RatSLAM(shape=SMALL, backend="numpy")
    s.step(np.arange(4.0), [0.0, 0.0, 0.0])
    s.step(np.arange(4.0) + 1, [0.1, 0.0, 0.0], [0.0])
    with pytest.raises(ValueError, match=r"relative_heading \(step 2\).*2 earlier steps"):
        s.step(np.arange(4.0), [0.2, 0.0, 0.0], [0.0])
    with pytest.raises(ValueError, match=r"relative_heading \(step 2\).*NaN"):
        s.step(np.arange(4.0), [0.2, 0.0, 0.0], [0.0, np.nan])
    assert s.n_steps == 2


# ---------------------------------------------------------------- numbers of every part
def _roll_convolve(P, k, axes_wrap=(True, True, True)):
    """Separable convolution by shifted copies (np.roll; zeros where an axis does not wrap)."""
    h = k.shape[0] // 2
    out = P
    for axis in range(3):
        acc = np.zeros_like(out)
        n = out.shape[axis]
        for j in range(k.shape[0]):             # acc[i] += k[j] out[i + j - h]
            shifted = np.roll(out, h - j, axis=axis)
            if not axes_wrap[axis]:
                idx = np.arange(n) + j - h
                shape = [1, 1, 1]
                shape[axis] = n
                shifted = shifted * ((idx >= 0) & (idx < n)).reshape(shape)
            acc += k[j] * shifted
        out = acc
    return out


def _full_attractor(P, ke, ki, inhibition=2e-5):
    """The attractor step on the whole grid, by shifted copies (no cropping)."""
    E = _roll_convolve(P, ke)
    A = E - _roll_convolve(E, ki)
    A = np.where(A >= inhibition, A - inhibition, 0.0)
    return A / A.sum()


def test_convolution_without_wrap_reads_zeros_beyond_the_ends():
    rng = np.random.default_rng(11)
    P = rng.random((6, 7, 8))
    k = N.gaussian_kernel(5, 1.5)
    for wrap_axes in [(False, True, True), (True, False, True), (True, True, False),
                      (False, False, False)]:
        np.testing.assert_allclose(N.wrap_convolve(P, k, wrap_axes),
                                   _roll_convolve(P, k, wrap_axes), rtol=1e-12, atol=1e-15)


def test_the_attractor_on_arcs_of_every_length_equals_the_full_computation():
    """Activity confined to an arc of 1 .. n cells on one axis, anywhere on the ring (the
    cropped computation's window, its wrap and the full-axis fallback), against the whole
    grid convolved by shifted copies."""
    rng = np.random.default_rng(12)
    shape = (21, 17, 24)
    ke, ki = N.gaussian_kernel(7, 1.0), N.gaussian_kernel(5, 2.0)
    for axis in range(3):
        n = shape[axis]
        for length in range(1, n + 1):
            P = np.zeros(shape)
            start = int(rng.integers(n))
            cells = (start + np.arange(length)) % n
            # a packet in the other two axes, the arc along this one (its ends always active)
            others = [a for a in range(3) if a != axis]
            for c in cells:
                for _ in range(3):
                    pos = [0, 0, 0]
                    pos[axis] = c
                    for a in others:
                        pos[a] = (5 + int(rng.integers(-1, 2))) % shape[a]
                    P[tuple(pos)] += rng.random() + 0.1
            P /= P.sum()
            np.testing.assert_allclose(N.attractor(P, ke, ki, 2e-5), _full_attractor(P, ke, ki),
                                       rtol=1e-11, atol=1e-16, err_msg=f"{axis} {length}")


def test_the_attractor_on_sparse_arcs_equals_the_full_computation():
    """Active cells with gaps wider than the kernels' reach on one axis: the cropped window must
    start at the cell after the widest gap, wherever that gap lies on the ring."""
    shape = (21, 17, 24)
    ke, ki = N.gaussian_kernel(7, 1.0), N.gaussian_kernel(5, 2.0)
    for axis in range(3):
        n = shape[axis]
        for cells in ([0, 4, 5, 6], [3, 4, 9], [n - 2, 2, 3, 4], [1, 7]):
            P = np.zeros(shape)
            for i, c in enumerate(cells):
                pos = [6, 6, 6]
                pos[axis] = c % n
                P[tuple(pos)] = 1.0 + i
            P /= P.sum()
            np.testing.assert_allclose(N.attractor(P, ke, ki, 2e-5), _full_attractor(P, ke, ki),
                                       rtol=1e-11, atol=1e-16, err_msg=f"{axis} {cells}")


def test_the_attractor_leaves_activity_that_nothing_survives_unchanged():
    ke, ki = N.gaussian_kernel(7, 1.0), N.gaussian_kernel(5, 2.0)
    P = np.zeros(SMALL)
    assert not N.attractor(P, ke, ki, 2e-5).any()          # no activity at all
    P[3, 4, 5] = 1.0
    out = N.attractor(P, ke, ki, 1.0)                      # inhibition above every cell
    np.testing.assert_array_equal(out, P)
    assert out is not P


def test_pose_cell_distance_wraps_every_axis():
    pc = PoseCells((21, 21, 36), backend="numpy")
    a = np.array([[0.5, 20.5, 35.0], [3.0, 4.0, 0.0], [10.25, 0.0, 18.0]])
    b = np.array([[20.5, 0.5, 1.0], [3.0, 4.0, 0.0], [0.0, 13.0, 0.0]])
    # per axis the shorter way round: (1, 1, 2); (0, 0, 0); (10.25, 8, 18)
    want = np.sqrt([1 + 1 + 4, 0.0, 10.25 ** 2 + 8 ** 2 + 18 ** 2])
    np.testing.assert_allclose(pc.distance(a, b), want, rtol=1e-14)
    np.testing.assert_allclose(pc.distance(b, a), want, rtol=1e-14)
    assert pc.distance([1, 2, 3], [1, 2, 3]) == 0.0


def test_numba_usable_follows_the_disable_switch(monkeypatch):
    import importlib.util

    monkeypatch.setenv("NUMBA_DISABLE_JIT", "1")
    assert numba_usable() is False
    installed = importlib.util.find_spec("numba") is not None
    for off in ("0", ""):
        monkeypatch.setenv("NUMBA_DISABLE_JIT", off)
        assert numba_usable() is installed
    monkeypatch.delenv("NUMBA_DISABLE_JIT")
    assert numba_usable() is installed

    def broken(name):
        raise ValueError("numba.__spec__ is None")

    monkeypatch.setattr(importlib.util, "find_spec", broken)
    assert numba_usable() is False


def _relax_oracle(poses, links, correction):
    """One relaxation loop written link by link: every link's disagreement from the same
    poses, each node's corrections summed and divided by its number of links."""
    P = np.array(poses, dtype=np.float64)
    delta = np.zeros_like(P)
    deg = np.zeros(len(P))
    errs = []
    for f, t, d, heading, facing in links:
        ang = P[f, 2] + heading
        ex = P[t, 0] - (P[f, 0] + d * np.cos(ang))
        ey = P[t, 1] - (P[f, 1] + d * np.sin(ang))
        eth = float(wrap(P[f, 2] + facing - P[t, 2]))
        errs.append(np.hypot(ex, ey))
        delta[f] += [ex, ey, -eth]
        delta[t] -= [ex, ey, -eth]
        deg[f] += 1
        deg[t] += 1
    out = P + correction * delta / np.maximum(deg, 1.0)[:, None]
    out[:, 2] = wrap(out[:, 2])
    return out, float(np.mean(errs))


def test_one_relaxation_loop_against_a_link_by_link_evaluation():
    rng = np.random.default_rng(13)
    m = ExperienceMap(correction=0.3, loops=4)
    poses = rng.normal(0, 1, (5, 3))
    poses[:, 2] = wrap(poses[:, 2])
    for i, p in enumerate(poses):
        m.add_node(p, i, np.zeros(3), i)
    # node 1 has three links, nodes 0 and 3 one each, node 4 none (it must not move)
    motions = {(0, 1): [1.0, 0.2, 0.3], (1, 2): [0.5, -0.4, -2.9], (2, 1): [9, 9, 9],
               (1, 3): [-0.7, 0.1, 3.0], (2, 3): [0.2, 0.2, 0.2]}
    added = [m.add_link(f, t, mo, 1) for (f, t), mo in motions.items()]
    assert added == [True, True, False, True, True]        # 2 -> 1 repeats 1 -> 2
    assert m.relax(loops=0) == 0.0
    np.testing.assert_array_equal(m.poses, poses)
    with pytest.raises(ValueError, match="^loops must"):
        m.relax(loops=-1)
    links = [(int(f), int(t), d, h, fa) for f, t, d, h, fa, _ in m.links]
    want, resid = _relax_oracle(poses, links, 0.3)
    assert m.relax(loops=1) == pytest.approx(resid, rel=1e-12)
    np.testing.assert_allclose(m.poses, want, rtol=1e-12, atol=1e-14)
    np.testing.assert_array_equal(m.poses[4], poses[4])
    for _ in range(4):                                     # relax() runs `loops` loops
        want, resid = _relax_oracle(want, links, 0.3)
    assert m.relax() == pytest.approx(resid, rel=1e-12)
    np.testing.assert_allclose(m.poses, want, rtol=1e-11, atol=1e-13)
    assert ExperienceMap().relax() == 0.0                  # no links: nothing to relax
    lone = ExperienceMap()
    lone.add_node([1.0, 2.0, 0.5], 0, np.zeros(3), 0)
    assert lone.relax() == 0.0 and np.array_equal(lone.poses, [[1.0, 2.0, 0.5]])


def test_the_defaults_are_openratslams():
    s = RatSLAM(backend="numpy")
    assert s.settings() == {
        "view_threshold": 0.1, "view_metric": "correlation", "shape": [21, 21, 36],
        "cell_size": 0.25, "excitation_width": 7, "excitation_variance": 1.0,
        "inhibition_width": 5, "inhibition_variance": 2.0, "global_inhibition": 0.00002,
        "decode_radius": 3, "inject_energy": 0.15, "active_decay": 1.0, "decay_restore": 0.05,
        "inject_skip_newest": 10, "experience_threshold": 2.0, "correction": 0.5,
        "relax_loops": 20}
    pc = PoseCells(backend="numpy")
    assert (pc.shape, pc.cell_size, pc.excitation_width, pc.excitation_variance,
            pc.inhibition_width, pc.inhibition_variance, pc.global_inhibition,
            pc.decode_radius) == ((21, 21, 36), 0.25, 7, 1.0, 5, 2.0, 0.00002, 3)
    m = ExperienceMap()
    assert (m.correction, m.loops) == (0.5, 20)


def test_each_setting_is_checked_under_its_own_name():
    for bad in ({"inject_energy": -0.1}, {"active_decay": 0.0}, {"decay_restore": -1.0},
                {"inject_skip_newest": -1}, {"experience_threshold": 0.0},
                {"correction": 1.5}, {"relax_loops": -1}, {"decode_radius": -1},
                {"global_inhibition": -1e-3}, {"excitation_variance": 0.0},
                {"inhibition_variance": -2.0}, {"inhibition_width": 2}):
        (name,) = bad
        with pytest.raises(ValueError, match=rf"^{name} must"):
            RatSLAM(**bad, backend="numpy")
    # zero is allowed where it switches a mechanism off
    s = RatSLAM(inject_energy=0.0, decay_restore=0.0, inject_skip_newest=0,
                global_inhibition=0.0, relax_loops=0, backend="numpy")
    assert (s.inject_energy, s.decay_restore, s.inject_skip_newest) == (0.0, 0.0, 0)
    with pytest.raises(ValueError, match="odometry"):
        RatSLAM(backend="numpy").step(np.arange(3.0), [[0.0, 0.0, 0.0]])


def test_experiences_closures_and_links_follow_the_pose_cells_and_views():
    """Scripted pose-cell peaks and one-hot views: which steps stay, make an experience or
    close a loop, and what the links and the returned steps hold."""
    p0 = np.array([10.0, 10.0, 18.0])
    script = [  # (view, pose-cell peak)
        (0, p0),                                   # 0: experience 0
        (0, p0 + [2.0, 0.0, 0.0]),                 # 1: exactly the threshold away: stays
        (1, p0 + [3.0, 0.0, 0.0]),                 # 2: new view: experience 1
        (1, p0 + [3.0, 0.0, 1.0]),                 # 3: stays
        (0, p0 + [0.0, 2.0, 0.0]),                 # 4: view 0, threshold from exp. 0: closure
        (1, p0 + [10.0, 0.0, 0.0]),                # 5: view 1 far from exp. 1: experience 2
        (2, p0 + [-6.0, -6.0, 0.0]),               # 6: experience 3
        (1, p0 + [9.0, 0.5, 0.0]),                 # 7: view 1 nearest exp. 2: closure to 2
        (0, p0 + [2.5, 0.0, 0.0]),                 # 8: view 0 beyond the threshold: exp. 4
        (1, p0 + [3.0, 0.5, 0.0]),                 # 9: closure to exp. 1, a new link
    ]
    slam = RatSLAM(view_threshold=0.5, view_metric="euclidean", inject_energy=0.0,
                   backend="numpy")
    pc = slam.pose_cells
    moves = []

    def scripted_step(forward, left, rotation):
        moves.append((forward, left, rotation))
        pc.peak = np.array(script[len(moves) - 1][1], dtype=np.float64)
        return pc.peak

    pc.step = scripted_step
    # a holonomic base: forward, sideways and turning at once
    odo = [np.zeros(3)]
    rng = np.random.default_rng(14)
    for _ in range(len(script) - 1):
        odo.append(compose(odo[-1], [rng.uniform(0.1, 0.3), rng.uniform(-0.2, 0.2),
                                     rng.uniform(-0.5, 0.5)]))
    steps = [slam.step(np.eye(3)[v], o) for (v, _), o in zip(script, odo)]
    assert [s.experience for s in steps] == [0, 0, 1, 1, 0, 2, 3, 2, 4, 1]
    assert [s.is_loop_closure for s in steps] == [0, 0, 0, 0, 1, 0, 0, 1, 0, 1]
    assert [s.view_cell for s in steps] == [0, 0, 1, 1, 0, 1, 2, 1, 0, 1]
    assert [s.new_view_cell for s in steps] == [1, 0, 1, 0, 0, 0, 1, 0, 0, 0]
    for s, (_, peak) in zip(steps, script):
        np.testing.assert_array_equal(s.pose_cell, peak)
        assert s.injected == 0.0 and s.relative_heading == 0.0
    np.testing.assert_array_equal(slam.experiences, [s.experience for s in steps])
    np.testing.assert_array_equal(slam.loop_closures, [s.is_loop_closure for s in steps])
    # the pose cells moved by each step's odometry in the robot's frame
    np.testing.assert_allclose(moves[0], 0.0)
    for i in range(1, len(odo)):
        np.testing.assert_allclose(moves[i], between(odo[i - 1], odo[i]), atol=1e-12)
    # nodes: where their pose cells were; links: from, to, steps between, closure (the
    # closures 1 -> 0 and 3 -> 2 repeat links 0 -> 1 and 2 -> 3, so they add none)
    np.testing.assert_array_equal(slam.map.pose_cells, [script[i][1] for i in (0, 2, 5, 6, 8)])
    np.testing.assert_array_equal(slam.map.steps, [0, 2, 5, 6, 8])
    L = slam.map.links
    np.testing.assert_array_equal(L[:, [0, 1, 5]], [[0, 1, 2], [0, 2, 1], [2, 3, 1],
                                                    [2, 4, 1], [4, 1, 1]])
    np.testing.assert_array_equal(slam.map.link_closures, [0, 0, 0, 0, 1])
    assert slam.map.n_closures == 1


def test_the_injected_energy_follows_each_view_cells_decay():
    """OpenRatSLAM's injection, step by step against a float64 statement of the rule: a
    re-activated cell's decay grows by ``active_decay``, it injects ``inject_energy (30 -
    exp(1.2 decay)) / 30`` (none when that is <= 0 or the cell is one of the newest), and
    every decay relaxes by ``decay_restore`` towards ``active_decay``."""
    ie, act, rest, skip = 0.21, 1.3, 0.11, 1
    slam = RatSLAM(view_threshold=0.5, view_metric="euclidean", inject_energy=ie,
                   active_decay=act, decay_restore=rest, inject_skip_newest=skip,
                   shape=SMALL, cell_size=0.1, backend="numpy")
    views = [0, 1, 2, 3, 0, 0, 0, 0, 1, 2, 3, 3, 1, 1]
    decay, n_cells, seen = [], 0, []
    inject = slam.pose_cells.inject
    slam.pose_cells.inject = lambda at, e: (seen.append(e), inject(at, e))
    odo = np.zeros(3)
    for t, v in enumerate(views):
        before = len(seen)
        r = slam.step(np.eye(4)[v], odo)
        want = 0.0
        if v < n_cells:                                     # re-activated
            decay[v] += act
            if v < n_cells - skip:
                want = max(ie * (30.0 - np.exp(1.2 * decay[v])) / 30.0, 0.0)
        else:
            decay.append(act)
            n_cells += 1
        decay = [max(d - rest, act) for d in decay]
        assert r.injected == pytest.approx(want, rel=1e-13, abs=0.0), t
        assert len(seen) - before == (want > 0)
        if want > 0:
            assert seen[-1] == r.injected
    assert any(e > 0 for e in seen) and n_cells == 4


def test_pose_cell_settings_are_checked_by_name_and_bounds_are_inclusive(monkeypatch):
    for bad in ({"cell_size": 0.0}, {"excitation_width": 0}, {"excitation_width": 4},
                {"inhibition_width": 6}, {"excitation_variance": -1.0},
                {"inhibition_variance": 0.0}, {"global_inhibition": -1.0},
                {"decode_radius": -1}, {"decode_radius": 1.5}):
        (name,) = bad
        with pytest.raises(ValueError, match=rf"^{name} must"):
            PoseCells(**bad, backend="numpy")
    with pytest.raises(ValueError, match="shape"):
        PoseCells((21, 2, 36), backend="numpy")
    # the smallest grid, a window as wide as the smallest axis, no window, no inhibition
    assert PoseCells((3, 3, 3), decode_radius=1, backend="numpy").shape == (3, 3, 3)
    assert PoseCells((7, 9, 7), decode_radius=3, backend="numpy").decode_radius == 3
    with pytest.raises(ValueError, match="decode_radius"):
        PoseCells((7, 9, 7), decode_radius=4, backend="numpy")
    assert PoseCells(decode_radius=0, global_inhibition=0.0, backend="numpy").decode_radius == 0
    for bad in ({"correction": 0.0}, {"correction": 1.01}, {"loops": -1}, {"loops": 2.0}):
        (name,) = bad
        with pytest.raises(ValueError, match=rf"^{name} must"):
            ExperienceMap(**bad)
    assert ExperienceMap(correction=1.0, loops=0).correction == 1.0
    # the backend: what was asked for, and the module that runs it
    assert PoseCells().backend == ("numba" if numba_usable() else "numpy")
    pc = PoseCells(backend="numpy")
    assert pc.backend == "numpy" and pc._ops is N
    if numba_usable():
        from multipred.slam import _kernels

        pc = PoseCells(backend="numba")
        assert pc.backend == "numba" and pc._ops is _kernels
        assert pc.set_backend("numpy")._ops is N and pc.backend == "numpy"
    monkeypatch.setenv("NUMBA_DISABLE_JIT", "1")
    assert PoseCells(backend="auto").backend == "numpy"
    assert PoseCells(backend="numpy").backend == "numpy"
    with pytest.raises(ValueError, match="backend='numba' needs Numba"):
        PoseCells(backend="numba")


def test_reset_puts_one_unit_of_activity_in_one_cell():
    pc = PoseCells(SMALL, backend="numpy")
    pc.reset((3.4, 20.0, -1.0))                 # rounds to (3, 20, -1): wraps to (3, 5, 35)
    assert pc.activity.sum() == 1.0 and pc.activity[3, 5, 35] == 1.0
    assert pc.peak.dtype == np.float64
    np.testing.assert_array_equal(pc.peak, [3.0, 5.0, 35.0])
    pc.reset()
    assert pc.activity[7, 7, 18] == 1.0 and np.count_nonzero(pc.activity) == 1


def test_gaussian_kernel_and_decoding_against_direct_evaluations():
    k = N.gaussian_kernel(7, 2.5)
    o = np.arange(-3, 4)
    np.testing.assert_allclose(k, np.exp(-o ** 2 / 5.0) / np.exp(-o ** 2 / 5.0).sum(),
                               rtol=1e-14)
    rng = np.random.default_rng(15)
    shape = (11, 13, 16)
    P = np.zeros(shape)
    peak = (10, 0, 8)                             # the window wraps on the first two axes
    P[peak] = 1.0
    for _ in range(60):                           # a lopsided cloud of activity near the peak
        off = rng.integers(-2, 3, 3) + [1, 0, -1]
        P[tuple((np.array(peak) + off) % shape)] += rng.random() * 0.3
    P[2, 6, 0] = 0.5                              # outside the window: must not count
    r = 2
    want = []
    for d in range(3):
        cells = [(peak[d] + i) % shape[d] for i in range(-r, r + 1)]
        others = [[(peak[a] + i) % shape[a] for i in range(-r, r + 1)] for a in range(3)]
        w = []
        for c in cells:
            sl = [others[0], others[1], others[2]]
            sl[d] = [c]
            w.append(P[np.ix_(*sl)].sum())
        ang = 2 * np.pi * np.array(cells) / shape[d]
        mean = np.arctan2(np.dot(w, np.sin(ang)), np.dot(w, np.cos(ang)))
        want.append((mean * shape[d] / (2 * np.pi)) % shape[d])
    np.testing.assert_allclose(N.decode(P, r), want, rtol=1e-12)


def test_links_store_distance_heading_and_facing_and_count_closures():
    m = ExperienceMap()
    for i in range(4):
        m.add_node([float(i), 0.0, 0.0], i, np.zeros(3), i)
    assert m.add_link(0, 1, [0.3, 0.4, 1.2], 3) is True           # short: 0.5 m
    assert m.add_link(1, 2, [0.0, 0.0, -0.7], 2) is True          # a turn on the spot
    assert m.add_link(2, 3, [-2.0, -2.0, 0.1], 1, closure=True) is True
    assert m.add_link(3, 0, [1.0, 0.0, 0.0], 1, closure=True) is True
    assert m.add_link(1, 0, [1.0, 0.0, 0.0], 1, closure=True) is False   # 0 -> 1 exists
    np.testing.assert_allclose(m.links, [
        [0, 1, 0.5, np.arctan2(0.4, 0.3), 1.2, 3],
        [1, 2, 0.0, 0.0, -0.7, 2],
        [2, 3, np.sqrt(8.0), np.arctan2(-2.0, -2.0), 0.1, 1],
        [3, 0, 1.0, 0.0, 0.0, 1]], rtol=1e-14)
    np.testing.assert_array_equal(m.link_closures, [False, False, True, True])
    assert m.n_closures == 2 and ExperienceMap().n_closures == 0
    assert m.view_cells.dtype.kind == "i" and m.steps.dtype.kind == "i"


def test_motions_compose_and_relate_row_by_row():
    rng = np.random.default_rng(16)
    a = rng.uniform(-3, 3, (5, 3))
    b = rng.uniform(-3, 3, (5, 3))
    ab = between(a, b)
    assert ab.shape == (5, 3) and compose(a, b).shape == (5, 3)
    for i in range(5):
        np.testing.assert_allclose(ab[i], between(a[i], b[i]), rtol=1e-13)
        np.testing.assert_allclose(compose(a[i], ab[i]), np.r_[b[i, :2], wrap(b[i, 2])],
                                   atol=1e-12)
        c, s = np.cos(a[i, 2]), np.sin(a[i, 2])
        np.testing.assert_allclose(compose(a[i], b[i]),
                                   [a[i, 0] + c * b[i, 0] - s * b[i, 1],
                                    a[i, 1] + s * b[i, 0] + c * b[i, 1],
                                    wrap(a[i, 2] + b[i, 2])], rtol=1e-13)
    np.testing.assert_allclose(wrap([np.pi, -np.pi, 3 * np.pi + 0.5, -0.25]),
                               [-np.pi, -np.pi, -np.pi + 0.5, -0.25], atol=1e-12)


def test_motions_are_computed_in_float64_whatever_the_inputs():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(5, 3)).astype(np.float32), rng.normal(size=(5, 3)).astype(np.float32)
    a64, b64 = a.astype(np.float64), b.astype(np.float64)
    for f in (compose, between):
        for x, y in ((a, b64), (a64, b), (a, b)):
            got = f(x, y)
            assert got.dtype == np.float64 and np.array_equal(got, f(a64, b64))
    assert wrap(a[:, 2] * 4).dtype == np.float64
    assert np.array_equal(wrap(a[:, 2] * 4), wrap(a64[:, 2] * 4))
