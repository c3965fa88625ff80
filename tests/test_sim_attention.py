"""Attention that brings the whiskers to bear: stand-off, dwell, no overlap, contact targets."""

import numpy as np
import pytest

from simulation.arenas import WHITE, Arena, physical_arena, wall
from simulation.attention import AttentionConfig, TactileAttention
from simulation.whiskers import WhiskerConfig, peak_reach, whisker_layout

WALL_X = 1.0  # the face of a lone wall (toward -x)


def wall_arena():
    return Arena("test", "wall", ("rect", -3, 5, -3, 3), [wall(WALL_X + 0.025, -3, WALL_X + 0.025,
                                                              3, WHITE)])


def test_standoff_is_derived_from_the_whisker_geometry():
    cfg = WhiskerConfig()
    lay = whisker_layout(cfg)
    # independent oracle: the front column's tips at peak protraction (45 - 60 = -15 deg)
    front = lay["column"] == 0
    tip = lay["base"][front, 0] + lay["length"][front] * np.cos(np.radians(-15))
    assert peak_reach(cfg)[0] == pytest.approx(tip.min())
    att = TactileAttention(wall_arena(), np.random.default_rng(0), nose=0.18,
                           whisker_reach=peak_reach(cfg))
    gap = tip.min() - 0.18
    assert att.standoff == pytest.approx(0.5 * gap)
    assert att.standoffs[0] < gap < att.standoffs[-1] < peak_reach(cfg)[3] - 0.18
    fixed = TactileAttention(wall_arena(), np.random.default_rng(0),
                             AttentionConfig(standoff=0.05))
    assert fixed.standoffs == (0.05,)
    with pytest.raises(ValueError, match="standoff_fraction"):
        AttentionConfig(standoff_fraction=0.0)
    with pytest.raises(ValueError, match="ior_explore_rate"):
        AttentionConfig(ior_explore_rate=-1.0)


def test_dwell_on_a_touched_place_ends_by_inhibition_of_return():
    """Touching the same place over and over: attention dwells, then inhibition moves it on."""
    arena = wall_arena()
    att = TactileAttention(arena, np.random.default_rng(0), fits=None)
    att._robot_reach = 0.239
    head = np.array([WALL_X - 0.2, 0.0, 0.0])
    att._base = (head[0] - 0.239, 0.0, 0.0)
    points = np.column_stack([np.full(6, WALL_X), np.linspace(-0.08, 0.08, 6), np.zeros(6)])
    dwell, t = [], 0.0
    for _ in range(200):  # 20 s of touching the same place, the head held still
        t += 0.1
        att.observe(t, head, points, np.ones(len(points)))
        if att.mode == "orient" and t - att.t_mode >= 1.0:  # each orient takes a whisk
            att._arrive(t)
        dwell.append(att.dwelling)
    dwell = np.array(dwell)
    assert dwell[:5].all()                      # the first touches hold attention
    assert not dwell[-1] and att.counts["dwells"] >= 1
    first_end = int(np.argmin(dwell)) * 0.1
    assert 1.0 < first_end < att.cfg.dwell_timeout  # a few whisks, not the safety net
    assert att.counts["dwell_timeouts"] == 0
    # it ended although the place is still touched: contact salience is still above threshold
    cells = points[:1, :2]
    assert att.cfg.contact_gain * att.contacts.sample(cells)[0] > att.cfg.threshold
    assert (att.cfg.contact_gain * att.contacts.sample(cells)[0]
            - att.ior.sample(cells)[0]) < att.cfg.threshold


pybullet = pytest.importorskip("pybullet")
from simulation import WhiskEyeSim
from simulation.suites import SUITES, batch_seed


def test_orient_onto_a_wall_brings_the_short_whiskers_to_bear():
    arena = wall_arena()
    with WhiskEyeSim(arena, seed=0) as sim:
        robot, wh = sim.robot, sim.whiskers
        robot.reset(WALL_X - 0.9, 0.1, 0.4)
        att = TactileAttention(arena, sim.rng, base_radius=robot.geom.base_radius,
                               nose=robot.geom.nose, whisker_reach=peak_reach(wh.cfg),
                               fits=lambda x, y, th: not robot.collides(x, y, th, 0.0))
        dt = sim.dt
        att.command(0.0, dt, robot)
        att.contacts.deposit(np.array([[WALL_X, 0.2]]), [1.0])  # a touch on the wall
        att._decide(0.0, robot.head_pose())
        assert att.mode == "orient" and att.exploring
        t = 0.0
        for _ in range(800):
            t += dt
            robot.move(*att.command(t, dt, robot))
            att.after_move(t, robot)
            if att.mode != "orient":
                break
        assert att.mode == "idle" and att.counts["stalls"] == 0
        pos, rot = robot.head_transform()
        nose = pos + rot @ np.array([robot.geom.nose, 0.0, 0.0])
        heading = np.arctan2(rot[1, 0], rot[0, 0])
        gap = (WALL_X - nose[0]) / np.cos(heading)  # along the nose direction
        assert gap == pytest.approx(att.standoff, abs=0.02)
        # a whisk from full retraction: at peak protraction the front column touches the wall
        wh.theta[:] = -wh.cfg.amplitude
        wh.contact[:] = False
        for k in range(1, sim.ticks_per_whisk // 2 + 1):
            wh.step(k * dt, pos, rot)
        front = whisker_layout(wh.cfg)["column"] == 0
        assert wh.contact[front].sum() >= 4
        assert wh.contact.sum() >= 12


def test_long_run_never_overlaps_geometry_and_touches_often():
    arena = physical_arena("train")
    with WhiskEyeSim(arena, seed=4) as sim:
        ds = sim.record(300, start_pose=(-2.0, -0.1, 0.0))
        radius, nose = sim.robot.geom.base_radius, sim.robot.geom.nose
        counts = dict(sim.behaviour.counts)
    assert np.all(arena.distance(ds.base_poses[:, :2]) >= radius)
    h = ds.poses
    u = np.column_stack([np.cos(h[:, 2]), np.sin(h[:, 2])])
    side = np.column_stack([-u[:, 1], u[:, 0]])
    for lateral in (-0.04, 0.0, 0.04):  # the snout's front edge
        tip = h[:, :2] + nose * u + lateral * side
        assert np.all(arena.distance(tip) > 0.0) and np.all(arena.inside(tip))
    assert ds.contacts.any(axis=1).mean() >= 0.6
    assert counts["stalls"] <= 0.035 * len(ds) and counts["dwells"] >= 5


@pytest.mark.parametrize("name", ["test1", "test2", "test3", "test4"])
def test_physical_test_sets_meet_the_contact_targets(name):
    specs = SUITES["physical"]
    index = [s.name for s in specs].index(name)
    spec = specs[index]
    b = spec.batches[0]
    with WhiskEyeSim(physical_arena(spec.layout), seed=batch_seed(0, index, 0)) as sim:
        ds = sim.record(b.n, b.start)
    touching = ds.contacts.any(axis=1)
    assert touching.mean() >= 0.6
    assert ds.contacts.sum(axis=1)[touching].mean() >= 6


def test_same_seed_same_bytes_with_dwells():
    runs = []
    for _ in range(2):
        with WhiskEyeSim(wall_arena(), seed=7) as sim:
            runs.append(sim.record(15, start_pose=(WALL_X - 0.7, 0.0, 0.0)))
            counts = sim.behaviour.counts
    assert counts["dwells"] >= 1 and runs[0].contacts.any()
    for key, arr in runs[0].arrays().items():
        assert arr.tobytes() == getattr(runs[1], key).tobytes(), key
