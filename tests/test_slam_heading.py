"""RatSLAM with a front end that measures the relative heading of a re-activated view."""

import numpy as np
import pytest

from multipred.analysis import ate_rmse
from multipred.slam import RatSLAM
from multipred.slam.se2 import between, compose, wrap

SMALL = (15, 15, 36)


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
