"""The simulator's compiled loops against their NumPy twins and independent geometry oracles."""

import numpy as np
import pytest

from simulation._kernels import segment_box_distance, segment_clear

pytest.importorskip("pybullet")

from simulation import WhiskEyeSim, sim_arena
from simulation.arenas import Arena, box, cylinder
from simulation.attention import WorldMemory
from simulation.whiskers import RAY_MARGIN, WhiskerArray


def _oracle_segment_distance(arena, a, b, n=4001):
    """Distance of the 2-D segment a-b to the arena's pieces, densely sampled (and its error)."""
    f = np.linspace(0.0, 1.0, n)[:, None]
    pts = a[None] + f * (b - a)[None]
    return float(arena.distance(pts).min()), float(np.hypot(*(b - a))) / (n - 1) / 2


def test_segment_box_distance_matches_dense_sampling():
    rng = np.random.default_rng(3)
    for _ in range(300):
        hx, hy = rng.uniform(0.02, 0.6, 2)
        yaw = rng.uniform(-np.pi, np.pi)
        arena = Arena("t", "-", ("rect", -3, 3, -3, 3),
                      [box(0.0, 0.0, 2 * hx, 2 * hy, (1, 1, 1, 1), yaw=yaw)])
        a = rng.uniform(-1.0, 1.0, 2)
        b = a + rng.normal(0.0, 0.3, 2)
        exact, err = _oracle_segment_distance(arena, a, b)
        c, s = np.cos(yaw), np.sin(yaw)
        la = (a[0] * c + a[1] * s, -a[0] * s + a[1] * c)
        lb = (b[0] * c + b[1] * s, -b[0] * s + b[1] * c)
        got = segment_box_distance(la[0], la[1], lb[0], lb[1], hx, hy)
        # the sampled distance is exact at a sample and at most half a step above the truth
        assert max(exact, 0.0) - err - 1e-12 <= got <= max(exact, 0.0) + 1e-12


def test_segment_clear_agrees_with_the_sampled_distance_to_every_piece():
    rng = np.random.default_rng(5)
    pieces = [box(0.3, -0.2, 0.4, 0.05, (1, 1, 1, 1), yaw=0.4), cylinder(-0.4, 0.3, 0.12, (1, 1, 1, 1)),
              box(-0.1, 0.6, 0.1, 0.3, (1, 1, 1, 1), yaw=-1.1)]
    arena = Arena("t", "-", ("rect", -3, 3, -3, 3), pieces)
    boxes, _, cylinders, _ = arena.piece_table()
    every_b, every_c = np.arange(len(boxes)), np.arange(len(cylinders))
    outcomes = set()
    for _ in range(400):
        a = rng.uniform(-0.8, 0.8, 2)
        b = a + rng.normal(0.0, 0.05, 2)
        exact, err = _oracle_segment_distance(arena, a, b)
        clear = segment_clear(a[0], a[1], b[0], b[1], RAY_MARGIN, every_b, every_c, boxes,
                              cylinders)
        if abs(exact - RAY_MARGIN) > err + 1e-9:  # away from the boundary the answer is sure
            assert clear == (exact > RAY_MARGIN)
            outcomes.add(clear)
    assert outcomes == {True, False}


def _record(monkeypatch=None, step=None, n=12):
    if step is not None:
        monkeypatch.setattr(WhiskerArray, "step", step)
    with WhiskEyeSim(sim_arena(), seed=2) as sim:
        return sim.record(n, start_pose=(-2.2, -2.4, 0.4))


def test_whisker_kernels_give_the_bytes_of_their_numpy_twin(monkeypatch):
    """A recording that touches things: the compiled tick against WhiskerArray.step_numpy."""
    fast = _record()
    twin = _record(monkeypatch, WhiskerArray.step_numpy)
    for key, arr in twin.arrays().items():
        assert arr.tobytes() == getattr(fast, key).tobytes(), key
    assert fast.contacts.sum() > 20


def test_memory_deposit_matches_its_numpy_twin():
    rng = np.random.default_rng(7)
    for mode, cap in (("max", None), ("add", 2.0), ("add", None)):
        mems = [WorldMemory((-2, 2, -1, 1), 0.1, 0.3, 10.0, cap=cap, mode=mode) for _ in "ab"]
        for _ in range(30):
            k = int(rng.integers(0, 6))
            pts = rng.uniform(-4.0, 4.0, (k, 2))  # some off the grid, some across its edge
            w = rng.uniform(0.0, 1.5, k)
            mems[0].deposit(pts, w)
            mems[1].deposit_numpy(pts, w)
            mems[0].deposit(pts[:1], [0.7])  # a list of weights, as the behaviour passes them
            mems[1].deposit_numpy(pts[:1], [0.7])
        assert mems[0].grid.tobytes() == mems[1].grid.tobytes(), mode
        assert mems[0].grid.max() > 0


def test_scalar_odometry_matches_its_numpy_twin():
    rng = np.random.default_rng(11)
    with WhiskEyeSim(sim_arena(), seed=0) as sim:
        for _ in range(200):
            odo, prev = rng.normal(0, 2, 3), rng.normal(0, 2, 3)
            now = prev + rng.normal(0, 0.01, 3)
            drift = rng.normal(0.0, 0.001)
            state = sim.rng.bit_generator.state
            got = sim._odometry(odo, prev, now, drift)
            sim.rng.bit_generator.state = state
            want = sim._odometry_numpy(odo, prev, now, drift)
            assert np.array(got).tobytes() == want.tobytes()


def test_bodies_follow_the_robot_after_sync():
    """Placing is deferred where the arena proves a configuration clear; sync() catches up."""
    from simulation._pb import pybullet

    p = pybullet()
    with WhiskEyeSim(sim_arena(), seed=0) as sim:
        robot = sim.robot
        robot.reset(-2.2, -2.4, 0.4)
        assert robot.move(-2.19, -2.4, 0.41, 0.1)
        assert robot.arena.clearance_bound_at(0.5, -0.5) > robot._free_base
        assert not robot.collides(0.5, -0.5, 1.0, 0.0)  # proved clear: not placed yet
        robot.sync()  # where a collision check leaves the bodies, as before: at that pose
        pos, _ = p.getBasePositionAndOrientation(robot.head_body, physicsClientId=sim.client)
        np.testing.assert_allclose(pos, robot.head_transform(0.5, -0.5, 1.0, 0.0)[0],
                                   atol=1e-9)
        robot.move(robot.x, robot.y, robot.theta, robot.yaw)  # standing still
        robot.sync()
        for body, want in ((robot.head_body, robot.head_transform()[0]),
                           (robot.base_body, [robot.x, robot.y])):
            pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=sim.client)
            np.testing.assert_allclose(pos[:len(want)], want, atol=1e-9)


def test_collision_checks_of_nearby_pieces_answer_as_the_whole_world():
    """Robot.collides with the arena (near pieces only) against the query of every piece."""
    rng = np.random.default_rng(13)
    with WhiskEyeSim(sim_arena(), seed=0) as sim:
        robot, arena = sim.robot, sim.arena
        answers = []
        for _ in range(150):
            # poses near the pieces, where the answer is not decided by the grid alone
            piece = arena.pieces[int(rng.integers(len(arena.pieces)))]
            cfg = (piece.x + rng.normal(0, 0.35), piece.y + rng.normal(0, 0.35),
                   rng.uniform(-np.pi, np.pi), rng.uniform(-1.5, 1.5))
            robot.arena = arena
            near = robot.collides(*cfg)
            robot.arena = None
            answers.append((near, robot.collides(*cfg)))
        robot.arena = arena
    got, want = np.array(answers).T
    np.testing.assert_array_equal(got, want)
    assert 10 < got.sum() < len(got) - 10  # both answers occur


def test_a_shaft_off_the_clearance_grid_falls_back_to_the_twin(monkeypatch):
    """Whiskers reaching past the grid's edge (half a metre beyond the boundary) are decided
    by the NumPy twin, which gives what the twin alone gives."""
    arena = Arena("t", "-", ("rect", -1, 1, -1, 1), [cylinder(-1.5, 0.1, 0.04, (1, 1, 1, 1))])
    twin_calls = []
    real_twin = WhiskerArray.step_numpy

    def counting_twin(self, *args):
        twin_calls.append(1)
        real_twin(self, *args)

    runs = []
    for name, method in (("step_numpy", counting_twin), ("step", real_twin)):
        monkeypatch.setattr(WhiskerArray, name, method)
        with WhiskEyeSim(arena, seed=0) as sim:
            sim.robot.reset(-1.1, 0.0, np.pi)  # past the boundary: the grid ends 0.5 m out
            pos, rot = sim.robot.head_transform()
            wh, ticks = sim.whiskers, []
            for k in range(1, 41):
                wh.step(k / 40, pos, rot)
                ticks.append(np.concatenate([wh.theta, wh.depth, wh.defl.ravel(),
                                             wh.contact_point.ravel(), wh.contact]))
        runs.append((np.array(ticks), len(twin_calls)))
    (fast, fallbacks), (twin, _) = runs
    assert fallbacks > 0  # the compiled tick handed those ticks to the twin
    assert fast.tobytes() == twin.tobytes()
    assert fast[:, 24:48].max() > 0  # the whiskers touched the cylinder
