"""The infrared ring against plane geometry and the data sheet's numbers (tiny pybullet worlds)."""

import numpy as np
import pytest

pytest.importorskip("pybullet")

from simulation import _pb
from simulation.arenas import WHITE, Arena, wall
from simulation.infrared import (
    DELTA_V_30_4CM,
    V_30CM,
    InfraredConfig,
    InfraredRing,
    characteristic,
    sensor_voltage,
)

R = 0.23  # base radius: the sensor faces sit on the rim


@pytest.fixture
def wall_world():
    """A lone wall whose face is the plane x = 1.0 (facing -x), in its own client."""
    cid = _pb.connect()
    arena = Arena("t", "wall", ("rect", -3, 3, -3, 3), [wall(1.025, -3, 1.025, 3, WHITE)])
    arena.build(cid)
    yield cid
    _pb.disconnect(cid)


def ring(cid, **kw):
    kw.setdefault("unit_spread", False)
    return InfraredRing(cid, R, InfraredConfig(**kw))


def test_characteristic_meets_the_data_sheet_points():
    a, b = characteristic(V_30CM[1], DELTA_V_30_4CM[1])
    assert a / (0.30 + b) == pytest.approx(0.40, abs=1e-12)
    assert a / (0.04 + b) == pytest.approx(2.65, abs=1e-12)


def test_rays_hit_the_wall_where_plane_geometry_says(wall_world):
    ir = ring(wall_world, n_rays=7, cone_half_angle=np.radians(5))
    gap = 0.12
    pose = (1.0 - R - gap, 0.4, 0.3)  # base turned 0.3 rad: sensor 0 meets the wall obliquely
    starts, ends = ir.rays(pose)
    d = ir.distances(pose).ravel()
    u = (ends - starts) / np.linalg.norm(ends - starts, axis=1)[:, None]
    along = (1.0 - starts[:, 0]) / u[:, 0]  # distance along each ray to the plane x = 1
    expect = np.where((u[:, 0] > 0) & (along <= ir.cfg.ray_length), along, np.inf)
    assert np.isfinite(expect).sum() >= 7  # sensor 0 and some of its neighbours see the wall
    np.testing.assert_allclose(d[np.isfinite(expect)], expect[np.isfinite(expect)], atol=1e-4)
    assert np.all(np.isinf(d[~np.isfinite(expect)]))


@pytest.mark.parametrize("gap", [0.05, 0.12, 0.25])
def test_one_ray_noise_free_reading_is_the_distance_along_the_axis(wall_world, gap):
    ir = ring(wall_world, n_rays=1, noise_voltage=0.0)
    theta = 0.35
    pose = (1.0 - R * np.cos(theta) - gap * np.cos(theta), 0.0, theta)
    reading = ir.reading(pose)
    assert reading[0] == pytest.approx(gap, abs=1e-5)
    # sensor 1 looks 40 degrees further round: its axis meets the plane farther away
    face_x = pose[0] + R * np.cos(theta + ir.cfg.spacing)
    along = (1.0 - face_x) / np.cos(theta + ir.cfg.spacing)
    assert reading[1] == pytest.approx(min(along, 0.30), abs=1e-5)
    assert np.all(reading[3:7] == np.float32(0.30))  # facing away: nothing, saturated


def test_saturates_at_the_maximum_beyond_30_cm(wall_world):
    ir = ring(wall_world, noise_voltage=0.0)
    for gap in (0.31, 0.40, 1.5):
        assert ir.reading((1.0 - R - gap, 0.0, 0.0))[0] == np.float32(0.30)
    noisy = ring(wall_world)
    rng = np.random.default_rng(0)
    far = np.array([noisy.reading((-1.0, 0.0, 0.0), rng) for _ in range(50)])
    assert np.all(far == np.float32(0.30))  # noise never lifts an empty beam off saturation


def test_below_the_minimum_the_reading_folds_back(wall_world):
    ir = ring(wall_world, n_rays=1, noise_voltage=0.0)
    cfg = ir.cfg
    a, b = characteristic(V_30CM[1], DELTA_V_30_4CM[1])
    readings = {}
    for gap in (0.036, 0.02, 0.01, 0.004):
        readings[gap] = float(ir.reading((1.0 - R - gap, 0.0, 0.0))[0])
    # between the output's peak (3 cm) and 4 cm the voltage exceeds V(4 cm): clipped to 4 cm
    assert readings[0.036] == pytest.approx(cfg.min_range, abs=1e-6)
    # nearer than the peak: a straight fall to 0 V at contact, read back with the typical curve
    for gap in (0.02, 0.01, 0.004):
        v = a / (cfg.peak_distance + b) * gap / cfg.peak_distance
        expect = min(a / v - b, cfg.max_range) if v > a / (cfg.max_range + b) else cfg.max_range
        assert readings[gap] == pytest.approx(expect, abs=1e-5)
    assert readings[0.02] > cfg.min_range
    assert readings[0.02] < readings[0.01] < readings[0.004]  # nearer reads farther


def test_voltage_noise_spreads_readings_as_the_slope_predicts(wall_world):
    ir = ring(wall_world, n_rays=1, noise_voltage=0.02)
    gap = 0.15
    rng = np.random.default_rng(1)
    reads = np.array([ir.reading((1.0 - R - gap, 0.0, 0.0), rng)[0] for _ in range(400)])
    a, b = ir.a, ir.b
    slope = (gap + b) ** 2 / a  # |dL / dV| of L = a / V - b at V(gap)
    assert reads.mean() == pytest.approx(gap, abs=0.003)
    assert reads.std() == pytest.approx(0.02 * slope, rel=0.2)


def test_unit_spread_stays_within_the_data_sheet_and_is_fixed_per_robot(wall_world):
    a = ring(wall_world, unit_spread=True)
    again = ring(wall_world, unit_spread=True)
    other = ring(wall_world, unit_spread=True, unit_seed=5)
    v30 = sensor_voltage(0.30, a.unit_a, a.unit_b, a.cfg.peak_distance)
    v4 = sensor_voltage(0.04, a.unit_a, a.unit_b, a.cfg.peak_distance)
    assert np.all((v30 >= V_30CM[0] - 1e-12) & (v30 <= V_30CM[2] + 1e-12))
    assert np.all((v4 - v30 >= DELTA_V_30_4CM[0] - 1e-12) & (v4 - v30 <= DELTA_V_30_4CM[2] + 1e-12))
    assert np.ptp(v30) > 0
    np.testing.assert_array_equal(a.unit_a, again.unit_a)
    assert not np.array_equal(a.unit_a, other.unit_a)


def test_bad_settings_refused():
    with pytest.raises(ValueError, match="peak_distance <= min_range"):
        InfraredConfig(min_range=0.5)
    with pytest.raises(ValueError, match="n_rays"):
        InfraredConfig(n_rays=0)
    with pytest.raises(ValueError, match="noise_voltage"):
        InfraredConfig(noise_voltage=-1.0)
