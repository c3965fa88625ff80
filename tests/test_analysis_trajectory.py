"""Trajectory metrics: ATE after rigid alignment, RPE, loop-closure scores, TUM files."""

import numpy as np
import pytest

from multipred.analysis import (
    align_rigid,
    ate_errors,
    ate_rmse,
    loop_closure_scores,
    read_tum,
    revisits,
    rpe,
    write_tum,
)
from multipred.analysis.trajectory import aligned


def _moved(P, angle, t):
    c, s = np.cos(angle), np.sin(angle)
    out = P.copy()
    out[:, 0] = c * P[:, 0] - s * P[:, 1] + t[0]
    out[:, 1] = s * P[:, 0] + c * P[:, 1] + t[1]
    out[:, 2] = P[:, 2] + angle
    return out


@pytest.fixture
def ref():
    rng = np.random.default_rng(0)
    return np.column_stack([np.cumsum(rng.normal(0, 0.1, (50, 2)), axis=0),
                            rng.uniform(-np.pi, np.pi, 50)])


def test_ate_of_a_rigidly_moved_copy_is_zero_and_alignment_recovers_the_motion(ref):
    est = _moved(ref, 0.7, (3.0, -2.0))
    assert ate_rmse(est, ref) == pytest.approx(0.0, abs=1e-12)
    R, _t = align_rigid(est, ref)
    assert np.arctan2(R[1, 0], R[0, 0]) == pytest.approx(-0.7)
    assert ate_rmse(est, ref, align=False) > 1.0


def test_alignment_is_the_least_squares_rigid_motion(ref):
    rng = np.random.default_rng(1)
    est = _moved(ref, -1.1, (0.5, 0.2))
    est[:, :2] += rng.normal(0, 0.05, (50, 2))
    best = ate_rmse(est, ref)
    R, t = align_rigid(est, ref)
    a0 = np.arctan2(R[1, 0], R[0, 0])
    for _ in range(50):                   # any other rigid motion does worse (an oracle)
        da, dt = rng.normal(0, 0.02), rng.normal(0, 0.02, 2)
        other = _moved(est, a0 + da, t + dt)
        e = np.hypot(other[:, 0] - ref[:, 0], other[:, 1] - ref[:, 1])
        assert np.sqrt(np.mean(e * e)) >= best - 1e-12
    e = ate_errors(est, ref)
    assert e.shape == (50,) and np.sqrt(np.mean(e ** 2)) == pytest.approx(best)


def test_rpe_sees_one_jump_and_ignores_a_global_motion(ref):
    est = _moved(ref, 0.3, (1.0, 1.0))
    assert rpe(est, ref)["translation_rmse"] == pytest.approx(0.0, abs=1e-12)
    jump = ref.copy()
    jump[25:, 0] += 0.4                   # a 0.4 m jump between steps 24 and 25, in x
    r = rpe(jump, ref, delta=1)
    # only the pair (24, 25) is wrong, by 0.4 m: RMSE over 49 pairs
    assert r["translation_rmse"] == pytest.approx(0.4 / np.sqrt(49))
    assert r["rotation_rmse"] == pytest.approx(0.0, abs=1e-12) and r["n"] == 49
    with pytest.raises(ValueError, match="delta"):
        rpe(est, ref, delta=50)


def test_loop_closure_scores_on_a_hand_made_run():
    # an out-and-back corridor: steps 0-9 go out along x, 10-19 come back facing the same way
    x = np.concatenate([np.arange(10), np.arange(9, -1, -1)]) * 0.2
    ref = np.column_stack([x, np.zeros(20), np.zeros(20)])
    rev = revisits(ref, distance_tol=0.1, heading_tol=0.5, min_gap=5)
    assert rev.tolist() == [False] * 12 + [True] * 8
    place = np.arange(20)
    closure = np.zeros(20, bool)
    place[15], closure[15] = 4, True      # correct: step 15 is at x = 0.8 = step 4
    place[17], closure[17] = 9, True      # wrong: step 17 is at 0.4, step 9 at 1.8
    s = loop_closure_scores(ref, closure, place, distance_tol=0.1, heading_tol=0.5, min_gap=5)
    assert s["precision"] == 0.5 and s["n"] == 2
    assert s["recall"] == pytest.approx(1 / 8) and s["n_revisits"] == 8
    with pytest.raises(ValueError, match="place_step"):
        loop_closure_scores(ref, closure, place[:-1])


def test_tum_round_trip_and_bad_lines(tmp_path, ref):
    t = np.arange(50) * 0.5
    p = write_tum(tmp_path / "a.tum", t, ref)
    line = p.read_text().splitlines()[0].split()
    assert len(line) == 8 and float(line[3]) == 0.0
    t2, P2 = read_tum(p)
    np.testing.assert_array_equal(t2, t)
    np.testing.assert_allclose(P2[:, :2], ref[:, :2], atol=0)
    np.testing.assert_allclose(np.angle(np.exp(1j * (P2[:, 2] - ref[:, 2]))), 0.0, atol=1e-12)
    (tmp_path / "b.tum").write_text("# header\n0 1 2 0 0 0 0 1\n1 2 3\n")
    with pytest.raises(ValueError, match="8 numbers"):
        read_tum(tmp_path / "b.tum")
    with pytest.raises(ValueError, match="times"):
        write_tum(tmp_path / "c.tum", t[::-1], ref)
    with pytest.raises(ValueError, match="poses"):
        write_tum(tmp_path / "c.tum", t, ref[:, :2])


def test_bad_trajectories_are_refused_by_name(ref):
    with pytest.raises(ValueError, match="estimate"):
        ate_rmse(ref[:, :2], ref)
    with pytest.raises(ValueError, match="same number"):
        ate_rmse(ref[:10], ref)
    bad = ref.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="reference"):
        ate_rmse(ref, bad)


def test_rpe_rotation_error_against_a_direct_evaluation(ref):
    rng = np.random.default_rng(3)
    est = ref.copy()
    est[:, 2] += np.cumsum(rng.normal(0, 0.05, 50))       # heading errors of either sign
    for delta in (1, 3):
        # the positions agree, so the error motion's rotation is the heading error's change
        d_err = (est[delta:, 2] - est[:-delta, 2]) - (ref[delta:, 2] - ref[:-delta, 2])
        d_err = np.mod(d_err + np.pi, 2 * np.pi) - np.pi
        r = rpe(est, ref, delta=delta)
        assert r["rotation_rmse"] == pytest.approx(np.sqrt(np.mean(d_err ** 2)), rel=1e-10)
        assert (r["delta"], r["n"]) == (delta, 50 - delta)
    assert rpe(est, ref)["delta"] == 1                      # one step by default
    for bad in (0, -2, 1.5):
        with pytest.raises(ValueError, match="^delta must"):
            rpe(est, ref, delta=bad)


def test_revisits_at_their_bounds():
    def walk(second, n_between=6):
        """A first pose, ``n_between`` steps far away, then ``second``."""
        far = np.tile([50.0, 50.0, 0.0], (n_between, 1))
        return np.vstack([[1.0, 2.0, 1.0], far, second])

    near = [1.5, 2.0, 1.0]                      # 0.5 m away exactly, same heading
    assert not revisits(walk(near), distance_tol=0.5, min_gap=1)[-1]
    assert revisits(walk(near), distance_tol=0.51, min_gap=1)[-1]
    # headings: 1.0 and 1.0 agree; 1.0 and 1.0 + pi/2 are exactly the default bound apart
    assert revisits(walk([1.0, 2.0, 1.0]), heading_tol=0.5, min_gap=1)[-1]
    assert not revisits(walk([1.0, 2.0, 1.0 + np.pi / 2]), min_gap=1)[-1]
    assert revisits(walk([1.0, 2.0, 1.0 + np.pi / 2 - 1e-9]), min_gap=1)[-1]
    # the first visit must be at least min_gap steps earlier: here it is 7 steps earlier
    assert revisits(walk([1.0, 2.0, 1.0]), min_gap=7)[-1]
    assert not revisits(walk([1.0, 2.0, 1.0]), min_gap=8)[-1]
    # the defaults: 0.5 m, pi/2 rad, 50 steps
    r = np.vstack([[0.0, 0.0, 0.0], np.tile([9.0, 9.0, 0.0], (48, 1)), [[0.4, 0.0, 1.5]] * 2])
    assert revisits(r).tolist() == [False] * 49 + [False, True]
    r[-1] = [0.6, 0.0, 0.0]
    assert not revisits(r)[-1]
    for kw, name in (({"distance_tol": 0.0}, "distance_tol"), ({"heading_tol": -1.0},
                     "heading_tol"), ({"min_gap": 0}, "min_gap")):
        with pytest.raises(ValueError, match=f"^{name} must"):
            revisits(r, **kw)
    with pytest.raises(ValueError, match="^reference must"):
        revisits(r[:, :2])


def test_loop_closure_scores_pass_their_tolerances_on_and_check_their_inputs():
    # out and back along x, coming back turned by 1 rad: a revisit only if 1 rad is tolerated
    x = np.concatenate([np.arange(10), np.arange(9, -1, -1)]) * 0.2
    ref = np.column_stack([x, np.zeros(20), np.r_[np.zeros(10), np.ones(10)]])
    place = np.arange(20)
    closure = np.zeros(20, bool)
    place[15], closure[15] = 4, True
    narrow = loop_closure_scores(ref, closure, place, distance_tol=0.1, heading_tol=0.5,
                                 min_gap=5)
    wide = loop_closure_scores(ref, closure, place, distance_tol=0.1, heading_tol=1.5,
                               min_gap=5)
    assert (narrow["n_revisits"], narrow["precision"]) == (0, 0.0) and np.isnan(narrow["recall"])
    assert (wide["n_revisits"], wide["precision"], wide["recall"]) == (8, 1.0, 1 / 8)
    d = loop_closure_scores(ref, closure, place)
    assert (d["distance_tol"], d["heading_tol"], d["min_gap"]) == (0.5, np.pi / 2, 50)
    assert wide["heading_tol"] == 1.5 and wide["min_gap"] == 5
    # 0/1 integers are read as flags, not as indices
    two, wrong = closure.copy(), place.copy()
    wrong[17], two[17] = 9, True                # step 17 is at x = 0.4, step 9 at 1.8
    flags = loop_closure_scores(ref, two, wrong, distance_tol=0.1, heading_tol=1.5, min_gap=5)
    assert flags["precision"] == 0.5 and flags["n"] == 2
    assert loop_closure_scores(ref, two.astype(int), wrong, distance_tol=0.1,
                               heading_tol=1.5, min_gap=5) == flags
    bad_place = place.copy()
    bad_place[3] = -1
    with pytest.raises(ValueError, match="earlier"):
        loop_closure_scores(ref, closure, bad_place)
    bad_place[3] = 4                            # a later step
    with pytest.raises(ValueError, match="earlier"):
        loop_closure_scores(ref, closure, bad_place)
    for c, p in ((closure[:, None], place), (closure, place.astype(float)),
                 (closure, place[:, None])):
        with pytest.raises(ValueError, match="is_closure and place_step"):
            loop_closure_scores(ref, c, p)
    with pytest.raises(ValueError, match="^reference must"):
        loop_closure_scores(ref[:, :2], closure, place)


def test_alignment_turns_the_headings_and_never_reflects(ref):
    est = _moved(ref, -2.5, (0.3, -4.0))
    out = aligned(est, ref)
    np.testing.assert_allclose(out[:, :2], ref[:, :2], atol=1e-10)
    np.testing.assert_allclose(np.angle(np.exp(1j * (out[:, 2] - ref[:, 2]))), 0.0, atol=1e-10)
    # a mirror image is best matched by a reflection; the alignment must stay a rotation
    mirror = ref.copy()
    mirror[:, 1] *= -1
    R, _t = align_rigid(mirror, ref)
    assert np.linalg.det(R) == pytest.approx(1.0) and np.allclose(R.T @ R, np.eye(2))
    # among rotations, the best one: no rotation by a small angle does better
    def sse(angle):
        c, s = np.cos(angle), np.sin(angle)
        Q = np.array([[c, -s], [s, c]])
        a = mirror[:, :2] @ Q.T
        a += ref[:, :2].mean(0) - a.mean(0)
        return np.sum((a - ref[:, :2]) ** 2)
    best = np.arctan2(R[1, 0], R[0, 0])
    assert all(sse(best) <= sse(best + d) + 1e-12 for d in (-1e-3, 1e-3, 0.1, -0.1, np.pi))
    assert ate_rmse(mirror, ref) == pytest.approx(np.sqrt(sse(best) / 50), rel=1e-9)


def test_tum_files_read_comments_line_numbers_and_full_quaternions(tmp_path):
    # roll 0.3, pitch -0.2, yaw 0.7 (ZYX): the yaw comes back from every component
    r, pch, y = 0.3, -0.2, 0.7
    cr, sr, cp, sp, cy, sy = (np.cos(r / 2), np.sin(r / 2), np.cos(pch / 2), np.sin(pch / 2),
                              np.cos(y / 2), np.sin(y / 2))
    q = (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
         cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)
    f = tmp_path / "q.tum"
    f.write_text("# t x y z qx qy qz qw\n\n0.5 1 2 0 " + " ".join(repr(float(v)) for v in q) + "\n"
                 "  # an indented comment\n1.5 3 4 0 0 0 0 1\n")
    t, P = read_tum(f)
    np.testing.assert_array_equal(t, [0.5, 1.5])
    np.testing.assert_allclose(P, [[1, 2, y], [3, 4, 0]], atol=1e-12)
    f.write_text("# header\n0 1 2 0 0 0 0 1\n\n1 2 3 0 0 0 0 x\n")
    with pytest.raises(ValueError, match=r"q\.tum:4: not a number"):
        read_tum(f)
    empty = tmp_path / "e.tum"
    empty.write_text("# nothing\n")
    t, P = read_tum(empty)
    assert t.shape == (0,) and P.shape == (0, 3)


def test_write_tum_refuses_each_bad_times_by_name(tmp_path, ref):
    t = np.arange(50) * 0.5
    for bad in (t[:-1], t[:, None], np.r_[t[:-1], np.inf], np.r_[t[:10], t[9], t[11:]]):
        with pytest.raises(ValueError, match="^times must be 50 finite, strictly increasing"):
            write_tum(tmp_path / "c.tum", bad, ref)
    with pytest.raises(ValueError, match="^poses must"):
        write_tum(tmp_path / "c.tum", t, ref[:, :2])
    assert not (tmp_path / "c.tum").exists()


def test_loop_closure_scores_at_their_bounds():
    # steps 0-9 out along x (0.2 m apart), 10-19 back; every closure names step 0's place
    x = np.concatenate([np.arange(10), np.arange(9, -1, -1)]) * 0.2
    ref = np.column_stack([x, np.zeros(20), np.zeros(20)])
    ref[19] = [0.1, 0.0, 0.5]                  # 0.1 m and 0.5 rad from step 0
    place = np.arange(20)
    closure = np.zeros(20, bool)
    place[19], closure[19] = 0, True
    kw = {"distance_tol": 0.1 + 1e-9, "heading_tol": 0.5 + 1e-9, "min_gap": 19}
    assert loop_closure_scores(ref, closure, place, **kw)["precision"] == 1.0
    assert loop_closure_scores(ref, closure, place, **{**kw, "distance_tol": 0.1})["precision"] \
        == 0.0
    assert loop_closure_scores(ref, closure, place, **{**kw, "heading_tol": 0.5})["precision"] \
        == 0.0
    # a place made exactly min_gap steps earlier counts for the recall
    s = loop_closure_scores(ref, closure, place, **kw)
    assert (s["n_revisits"], s["recall"]) == (1, 1.0)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")          # no "mean of empty slice"
        line = np.column_stack([np.arange(20.0), np.zeros(20), np.zeros(20)])   # no revisit
        none = loop_closure_scores(line, np.zeros(20, bool), np.arange(20), min_gap=5)
    assert np.isnan(none["precision"]) and np.isnan(none["recall"]) and none["n"] == 0


def test_trajectory_pairs_are_refused_by_the_arguments_names():
    good, short = np.zeros((4, 3)), np.zeros((3, 3))
    for call in (align_rigid, ate_errors, rpe):
        with pytest.raises(ValueError, match="^estimate must have 3 features"):
            call(np.zeros((4, 2)), good)
        with pytest.raises(ValueError, match="^reference must have 3 features"):
            call(good, np.zeros((4, 2)))
        with pytest.raises(ValueError, match="^estimate and reference must have the same number"):
            call(good, short)
