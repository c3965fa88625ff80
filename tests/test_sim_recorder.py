import numpy as np
import pytest

pytest.importorskip("pybullet")

from simulation import WhiskEyeSim, physical_arena, sim_arena


@pytest.fixture(scope="module")
def long_run():
    arena = sim_arena()
    with WhiskEyeSim(arena, seed=3) as sim:
        ds = sim.record(240, start_pose=(-2.2, -2.4, 0.4))
        radius = sim.robot.geom.base_radius
    return arena, ds, radius


def test_never_intersects_geometry_and_stays_inside(long_run):
    arena, ds, radius = long_run
    base = ds.base_poses
    # independent 2-D oracle: the base footprint never overlaps a wall or object
    assert np.all(arena.distance(base[:, :2]) >= radius)
    assert np.all(arena.inside(base[:, :2])) and np.all(arena.inside(ds.poses[:, :2]))
    assert np.all(arena.distance(ds.poses[:, :2]) > 0.05)  # head centre never in a piece


def test_explores_and_touches(long_run):
    _arena, ds, _ = long_run
    steps = np.hypot(*np.diff(ds.base_poses[:, :2], axis=0).T)
    assert steps.sum() > 10.0  # it wanders
    assert steps.max() < 0.26 + 1e-6  # at most max_speed x 1 s between samples
    # never stuck: over any 30 s window the head moves or turns
    for i in range(0, len(ds) - 30, 10):
        seg = ds.poses[i:i + 30]
        moved = np.ptp(seg[:, 0]) + np.ptp(seg[:, 1]) + np.ptp(np.unwrap(seg[:, 2]))
        assert moved > 0.2, f"stuck around sample {i}"
    assert ds.contacts.any(axis=1).mean() > 0.1  # whiskers touch walls and objects
    touching = ds.contacts[:, :]
    assert np.abs(ds.tactile[:, 24:48][touching]).mean() > 3 * np.abs(
        ds.tactile[:, 24:48][~touching]).mean()
    b = ds.meta["behaviour"]
    assert b["orients"] > 20 and b["contact_orients"] > 0
    np.testing.assert_allclose(np.diff(ds.times), 1.0)
    # odometry drifts away from the truth but follows it
    err = np.hypot(*(ds.odometry[:, :2] - ds.base_poses[:, :2]).T)
    assert err[0] < 0.01 and 0 < err[-1] < 0.35 * steps.sum()


def test_same_seed_same_bytes_different_seed_differs():
    arena = physical_arena("test2")
    runs = []
    for seed in (5, 5, 6):
        with WhiskEyeSim(arena, seed=seed) as sim:
            runs.append(sim.record(12, start_pose=(1.9, 0.2, np.pi)))
    a, b, c = runs
    for key, arr in a.arrays().items():
        assert arr.tobytes() == getattr(b, key).tobytes(), key
    assert a == b
    assert a.tactile.tobytes() != c.tactile.tobytes()
    assert not np.array_equal(a.poses, c.poses)


def test_meta_describes_the_run():
    with WhiskEyeSim(physical_arena("train"), seed=1) as sim:
        ds = sim.record(2, start_pose=(1.8, 0.0, np.pi), meta={"set": "x"})
    m = ds.meta
    assert m["set"] == "x" and m["seed"] == 1 and m["arena"]["layout"] == "train"
    assert m["settings"]["whiskers"]["frequency"] == 1.0 and m["settings"]["cameras"]["width"] == 80
    assert m["version"] and m["start_pose"] == [1.8, 0.0, np.pi]
    assert ds.visual.shape == ds.visual_right.shape == (2, 45, 80, 3)
    assert ds.tactile.shape == (2, 72) and ds.contacts.shape == (2, 24)


def test_bad_arguments_refused():
    arena = physical_arena("train")
    with pytest.raises(ValueError, match="seed"):
        WhiskEyeSim(arena, seed=-1)
    with pytest.raises(ValueError, match="ticks_per_whisk must be even"):
        WhiskEyeSim(arena, ticks_per_whisk=41)
    with WhiskEyeSim(arena, seed=0) as sim:
        with pytest.raises(ValueError, match="n_samples"):
            sim.record(0)
        with pytest.raises(ValueError, match="outside the arena"):
            sim.record(3, start_pose=(2.6, 0.0, 0.0))
        with pytest.raises(ValueError, match="inside or against"):
            sim.record(3, start_pose=(-1.3, 0.3, 0.0))  # inside the training box
        with pytest.raises(ValueError, match=r"start_pose must be \(x, y, theta\)"):
            sim.record(3, start_pose=(0.0, 1.0))
        with pytest.raises(ValueError, match="region"):
            sim.record(3, start_pose=(1.8, 0.0, 0.0), region=(1, 0, 0, 1))
    with pytest.raises(ValueError, match="closed"):
        sim.record(1)


def test_range_is_recorded_and_follows_the_geometry(long_run):
    arena, ds, radius = long_run
    r = ds.range
    assert r.shape == (len(ds), 9) and r.dtype == np.float32
    assert np.all((r >= 0.04) & (r <= 0.30))
    clear = arena.distance(ds.base_poses[:, :2]) - radius  # rim to the nearest piece (2-D)
    far = clear > 0.36
    assert far.any() and np.all(r[far] == np.float32(0.30))  # nothing in reach: saturated
    near = r.min(axis=1)
    seen = (near > 0.05) & (near < 0.15)
    assert seen.sum() > 5
    # a sensor cannot see a surface nearer than the nearest one (up to noise and unit spread)
    assert np.all(clear[seen] <= near[seen] + 0.04)
    assert ds.meta["settings"]["infrared"]["n_sensors"] == 9
