"""Whisker physics against analytic geometry (a flat wall at a known distance)."""

import numpy as np
import pytest

pytest.importorskip("pybullet")

from simulation import WhiskerConfig, WhiskEyeSim
from simulation.arenas import WHITE, Arena, wall
from simulation.whiskers import whisker_layout

W = 3 * 6 + 4  # column 4 (160 mm), row 5 (left, mid, horizontal sweep plane)


def wall_sim(wall_x, **cfg):
    """A lone wall x = wall_x (face toward -x) and the robot at the origin facing +x."""
    piece = wall(wall_x + 0.025, -3, wall_x + 0.025, 3, WHITE)
    arena = Arena("test", "wall", ("rect", -3, 5, -3, 3), [piece])
    sim = WhiskEyeSim(arena, seed=0, whiskers=WhiskerConfig(**cfg))
    sim.robot.reset(0.0, 0.0, 0.0)
    return sim


def base_x():
    sim = wall_sim(4.0)
    pos, rot = sim.robot.head_transform()
    b = pos + rot @ whisker_layout(sim.whisker_cfg)["base"][W]
    sim.close()
    return b


def run_cycle(sim, n=40):
    pos, rot = sim.robot.head_transform()
    dt = 1.0 / (sim.whisker_cfg.frequency * n)
    record = []
    for k in range(1, n + 1):
        sim.whiskers.step(k * dt, pos, rot)
        record.append((sim.whiskers.theta[W], sim.whiskers.defl[W].copy(),
                       sim.whiskers.contact[W], sim.whiskers.depth[W]))
    return record


@pytest.mark.parametrize("gap", [0.08, 0.11, 0.14])
def test_stops_at_the_analytic_angle(gap):
    b = base_x()
    assert abs(b[2] - base_x()[2]) < 1e-12
    sim = wall_sim(b[0] + gap)
    cfg = sim.whisker_cfg
    rec = run_cycle(sim)
    theta_peak, defl, touching, depth = rec[19]  # t = 0.5 s: peak of the drive
    # tip depth beyond the wall = x_b + L cos(phi) - x_wall == contact_depth
    phi = np.arccos((gap + cfg.contact_depth) / 0.160)
    expected = cfg.splay - phi
    assert touching
    assert theta_peak == pytest.approx(expected, abs=1e-4)
    assert theta_peak < cfg.amplitude - 0.1  # stopped well short of full protraction
    assert depth == pytest.approx(cfg.contact_depth, rel=1e-3)
    s = gap / np.cos(phi)  # contact distance along the shaft
    fx = cfg.gain * cfg.contact_depth / (s + 0.1) * np.sin(phi)
    np.testing.assert_allclose(defl, [fx, 0.0], atol=1e-3)
    # the whisker held its angle while the drive kept protracting, then retracted freely
    thetas = np.array([r[0] for r in rec])
    held = thetas[10:20]
    assert np.ptp(held[held > expected - 1e-3]) < 1e-3
    assert thetas[-1] == pytest.approx(-cfg.amplitude, abs=1e-9)
    sim.close()


def test_deflection_grows_with_penetration():
    """A whisker held still (no whisking) bends more as the wall comes closer."""
    b = base_x()
    sim = wall_sim(b[0] + 0.20, amplitude=0.0, bias=float(np.radians(15)))
    pos, rot = sim.robot.head_transform()
    phi = sim.whisker_cfg.splay - np.radians(15)
    tip = 0.160 * np.cos(phi)
    shifts = np.linspace(0.20 - tip - 0.004, 0.20 - tip + 0.012, 9)  # head moved toward the wall
    mags, depths = [], []
    for k, dx in enumerate(shifts):
        sim.whiskers.step(0.025 * (k + 1), pos + [dx, 0, 0], rot)
        mags.append(np.hypot(*sim.whiskers.defl[W]))
        depths.append(sim.whiskers.depth[W])
    expect = np.maximum(0, dx_tip := shifts - (0.20 - tip))
    np.testing.assert_allclose(depths, np.minimum(expect, sim.whisker_cfg.max_depth), atol=1e-6)
    mags = np.array(mags)
    assert np.all(mags[expect <= 0] == 0) and np.all(mags[expect > 0] > 0)
    assert np.all(np.diff(mags[expect > 0]) > 0) and (expect > 0).sum() >= 5
    assert dx_tip[-1] > 0
    sim.close()


def test_free_whisker_full_protraction_and_zero_deflection():
    sim = wall_sim(4.5)
    cfg = sim.whisker_cfg
    rec = run_cycle(sim)
    theta_peak, defl, touching, _ = rec[19]
    assert not touching and theta_peak == pytest.approx(cfg.amplitude)
    assert np.all(defl == 0) and not sim.whiskers.contact.any()
    readings = np.array([sim.whiskers.reading(sim.rng) for _ in range(400)])
    xy = readings[:, 24:]
    assert abs(xy.mean()) < 0.01 and xy.std() == pytest.approx(cfg.noise_xy, rel=0.1)
    assert readings[:, :24].mean() == pytest.approx(sim.whiskers.theta.mean(), abs=0.01)
    sim.close()


def test_arena_clearance_bound_never_exceeds_the_distance():
    from simulation.arenas import physical_arena, sim_arena

    rng = np.random.default_rng(0)
    for arena in (sim_arena(), physical_arena("test3")):
        xmin, xmax, ymin, ymax = arena.bounds
        pts = np.column_stack([rng.uniform(xmin - 1, xmax + 1, 20000),
                               rng.uniform(ymin - 1, ymax + 1, 20000)])
        lower, exact = arena.clearance_bound(pts), arena.distance(pts)
        assert np.all(lower <= exact)
        near = exact < 0.4  # below the grid's cap the bound is tight to half a cell diagonal
        assert np.all(exact[near] - lower[near] <= 0.02 * 1.42 + 1e-9)


def test_bisection_loop_matches_its_numpy_twin():
    from simulation._bisect import bisect_contact, bisect_contact_numpy

    rng = np.random.default_rng(4)
    m = 50
    lo = rng.uniform(-1.0, 0.0, m)
    hi = lo + rng.uniform(0.0, 1.0, m)
    args = (lo, hi, rng.uniform(0.05, 0.16, m), rng.uniform(-1, 0, m), rng.uniform(-1, 0, m),
            rng.uniform(0.0, 0.1, m), float(np.radians(45)), 0.005, 18)
    np.testing.assert_array_equal(bisect_contact(*args), bisect_contact_numpy(*args))


def test_leaving_clear_rays_out_changes_no_byte(monkeypatch):
    """The culled cast (rays the arena proves clear are not cast) against the full cast."""
    import simulation.whiskers as wmod
    from simulation import sim_arena

    real = wmod.pybullet()
    counted = []

    class Counting:
        def __getattr__(self, name):
            return getattr(real, name)

        def rayTestBatch(self, starts, *args, **kw):
            counted.append(len(starts))
            return real.rayTestBatch(starts, *args, **kw)

    monkeypatch.setattr(wmod, "pybullet", lambda: Counting())
    runs, rays = [], []
    for culled in (True, False):
        counted.clear()
        with WhiskEyeSim(sim_arena(), seed=2) as sim:
            if not culled:
                sim.whiskers.arena = None
            runs.append(sim.record(12, start_pose=(-2.2, -2.4, 0.4)))
        rays.append(sum(counted))
    culled, full = runs
    for key, arr in full.arrays().items():
        assert arr.tobytes() == getattr(culled, key).tobytes(), key
    assert culled.contacts.any()  # the run touched things, so rays were cast and hit
    assert rays[0] < 0.8 * rays[1]  # and many were left out
