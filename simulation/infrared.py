"""The Robotino base's ring of infrared distance sensors (Sharp GP2Y0A41SK0F), ray-cast.

Nine sensors look outward from the rim of the base, 40 degrees apart (sensor 0 straight ahead,
then counter-clockwise), at ``height`` above the floor. Each sensor is simulated in three steps
(numbers and their sources: docs/simulator.md, "Infrared distance sensors"):

1. **Beam.** ``n_rays`` rays (one on the axis, the others evenly spaced on a cone of half-angle
   ``cone_half_angle``) are cast from the sensor face up to ``ray_length`` in one
   ``rayTestBatch`` for the whole ring.
2. **Output voltage.** Each ray that hits gives the voltage of the sensor's characteristic at
   its distance ``L``: ``V(L) = a / (L + b)`` for ``L >= peak_distance``; nearer than that, the
   triangulated spot leaves the detector and the output falls, modelled as a straight line to
   0 V at contact: ``V(L) = V(peak_distance) * L / peak_distance``. The sensor's voltage is the
   mean of its rays' voltages weighted by ``1 / L**2`` (the light each returns); a beam that
   hits nothing gives 0 V. Every sensor of the ring has its own characteristic: its output at
   30 cm and its output swing from 30 cm to 4 cm are drawn once per robot (``unit_seed``) from
   the data sheet's spread, and every reading adds Gaussian voltage noise ``noise_voltage``.
3. **Distance.** The robot converts the voltage back with the *typical* characteristic,
   ``L = a / V - b``, and clips the result to the measuring range ``[min_range, max_range]``:
   far objects (and none) read ``max_range``; an object nearer than the minimum folds back
   (its falling voltage reads as a larger distance, up to ``max_range`` at contact).

The typical ``a`` and ``b`` follow from the data sheet's typical output at 30 cm (0.4 V) and its
typical output difference between 30 cm and 4 cm (2.25 V).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from simulation._pb import pybullet
from simulation.robot import WORLD_MASK

N_SENSORS = 9

#: the data sheet's electro-optical characteristics (Vcc = 5 V, 25 C): output at 30 cm and
#: output difference between 30 cm and 4 cm, (minimum, typical, maximum) in volts
V_30CM = (0.25, 0.40, 0.55)
DELTA_V_30_4CM = (1.95, 2.25, 2.55)


def characteristic(v_far: float, delta_v: float, near: float = 0.04, far: float = 0.30):
    """``(a, b)`` of ``V(L) = a / (L + b)`` through ``V(far) = v_far``, ``V(near) = v_far + delta_v``.

    Distances in metres, voltages in volts.
    """
    v_near = v_far + delta_v
    b = (v_near * near - v_far * far) / (v_far - v_near)
    return v_far * (far + b), b


@dataclass(frozen=True)
class InfraredConfig:
    """Settings of the infrared ring (metres, radians, volts)."""

    n_sensors: int = N_SENSORS
    spacing: float = float(np.radians(40))
    height: float = 0.06
    min_range: float = 0.04
    max_range: float = 0.30
    ray_length: float = 0.50
    n_rays: int = 7
    cone_half_angle: float = float(np.radians(3.0))
    peak_distance: float = 0.03
    noise_voltage: float = 0.02
    unit_spread: bool = True
    unit_seed: int = 0

    def __post_init__(self):
        if self.n_sensors < 1 or self.n_rays < 1:
            raise ValueError(f"n_sensors and n_rays must be >= 1, got {self.n_sensors}, "
                             f"{self.n_rays}")
        if not 0 < self.peak_distance <= self.min_range < self.max_range < self.ray_length:
            raise ValueError("need 0 < peak_distance <= min_range < max_range < ray_length, got "
                             f"{self.peak_distance}, {self.min_range}, {self.max_range}, "
                             f"{self.ray_length}")
        if self.noise_voltage < 0 or not 0 <= self.cone_half_angle < np.pi / 2:
            raise ValueError("noise_voltage must be >= 0 and cone_half_angle in [0, pi/2), got "
                             f"{self.noise_voltage}, {self.cone_half_angle}")

    def to_dict(self) -> dict:
        return asdict(self)


def sensor_voltage(distance, a: float, b: float, peak_distance: float) -> np.ndarray:
    """Noise-free output voltage of one sensor for objects at ``distance`` (m)."""
    d = np.asarray(distance, dtype=np.float64)
    v_peak = a / (peak_distance + b)
    return np.where(d >= peak_distance, a / (np.maximum(d, peak_distance) + b),
                    v_peak * np.maximum(d, 0.0) / peak_distance)


def voltage_to_range(voltage, a: float, b: float, min_range: float, max_range: float):
    """Distance the robot reads from a voltage (typical characteristic), clipped to the range."""
    v = np.asarray(voltage, dtype=np.float64)
    far = a / (max_range + b)  # at or below this voltage the reading saturates
    safe = np.where(v > far, v, 1.0)
    return np.where(v > far, np.clip(a / safe - b, min_range, max_range), max_range)


class InfraredRing:
    """The ring of infrared distance sensors on the base.

    Parameters
    ----------
    client : int
        pybullet client holding the world.
    base_radius : float
        Radius of the base; the sensor faces sit on its rim.
    config : InfraredConfig, optional
    """

    def __init__(self, client: int, base_radius: float, config: InfraredConfig | None = None):
        self.client = client
        self.cfg = cfg = config or InfraredConfig()
        self.base_radius = float(base_radius)
        self.bearings = np.arange(cfg.n_sensors) * cfg.spacing
        self.a, self.b = characteristic(V_30CM[1], DELTA_V_30_4CM[1], cfg.min_range,
                                        cfg.max_range)
        if cfg.unit_spread:  # the data sheet's min..max taken as +-3 standard deviations
            units = np.random.default_rng(cfg.unit_seed)
            v30 = V_30CM[1] + (V_30CM[2] - V_30CM[1]) / 3 * units.standard_normal(cfg.n_sensors)
            dv = DELTA_V_30_4CM[1] + (DELTA_V_30_4CM[2] - DELTA_V_30_4CM[1]) / 3 \
                * units.standard_normal(cfg.n_sensors)
            v30 = np.clip(v30, V_30CM[0], V_30CM[2])
            dv = np.clip(dv, DELTA_V_30_4CM[0], DELTA_V_30_4CM[2])
        else:
            v30 = np.full(cfg.n_sensors, V_30CM[1])
            dv = np.full(cfg.n_sensors, DELTA_V_30_4CM[1])
        ab = [characteristic(v, d, cfg.min_range, cfg.max_range) for v, d in zip(v30, dv)]
        self.unit_a, self.unit_b = np.array([x[0] for x in ab]), np.array([x[1] for x in ab])
        # beam directions in the sensor frame (x along the axis, y left, z up)
        k = cfg.n_rays - 1
        ring = np.arange(k) * (2 * np.pi / k) if k else np.zeros(0)
        c, s = np.cos(cfg.cone_half_angle), np.sin(cfg.cone_half_angle)
        self._beam = np.vstack([[1.0, 0.0, 0.0]] +
                               [[c, s * np.cos(r), s * np.sin(r)] for r in ring])

    def rays(self, base_pose):
        """World starts and ends (n_sensors * n_rays, 3) of every ray for a base pose."""
        cfg = self.cfg
        x, y, theta = (float(v) for v in base_pose)
        ang = theta + self.bearings
        ca, sa = np.cos(ang), np.sin(ang)
        face = np.column_stack([x + self.base_radius * ca, y + self.base_radius * sa,
                                np.full(cfg.n_sensors, cfg.height)])
        bx, by, bz = self._beam[:, 0], self._beam[:, 1], self._beam[:, 2]
        dirs = np.stack([ca[:, None] * bx - sa[:, None] * by,
                         sa[:, None] * bx + ca[:, None] * by,
                         np.broadcast_to(bz, (cfg.n_sensors, len(bz)))], axis=-1)
        starts = np.repeat(face, len(bz), axis=0)
        return starts, starts + cfg.ray_length * dirs.reshape(-1, 3)

    def distances(self, base_pose) -> np.ndarray:
        """True distance (m) along every ray, ``inf`` for a miss: shape (n_sensors, n_rays)."""
        starts, ends = self.rays(base_pose)
        res = pybullet().rayTestBatch(starts, ends, collisionFilterMask=WORLD_MASK,
                                      numThreads=1, physicsClientId=self.client)
        frac = np.array([r[2] if r[0] >= 0 else np.inf for r in res])
        return (frac * self.cfg.ray_length).reshape(self.cfg.n_sensors, -1)

    def voltages(self, distances) -> np.ndarray:
        """Noise-free output (V) of every sensor for per-ray distances (n_sensors, n_rays)."""
        d = np.asarray(distances, dtype=np.float64)
        hit = np.isfinite(d)
        dd = np.where(hit, d, 1.0)
        v = sensor_voltage(dd, self.unit_a[:, None], self.unit_b[:, None],
                           self.cfg.peak_distance)
        w = np.where(hit, 1.0 / np.maximum(dd, 1e-3) ** 2, 0.0)
        total = w.sum(axis=1)
        return np.where(total > 0, (w * v).sum(axis=1) / np.where(total > 0, total, 1.0), 0.0)

    def reading(self, base_pose, rng: np.random.Generator | None = None) -> np.ndarray:
        """The ``n_sensors`` distances (m, float32) the robot reads at ``base_pose``.

        ``rng`` draws the voltage noise (``None``: no noise).
        """
        cfg = self.cfg
        v = self.voltages(self.distances(base_pose))
        if rng is not None and cfg.noise_voltage:
            v = v + rng.normal(0.0, cfg.noise_voltage, cfg.n_sensors)
        return voltage_to_range(v, self.a, self.b, cfg.min_range, cfg.max_range).astype(
            np.float32)
