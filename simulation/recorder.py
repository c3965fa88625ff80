"""``WhiskEyeSim``: one simulated robot in one arena, recording Datasets.

Each tick (``1 / (frequency * ticks_per_whisk)`` seconds, 25 ms by default) runs, in order:
behaviour (attention picks the configuration to try), physics (kinematic collision-checked move
of base and neck), rays (the 24 whisker shafts in one ``rayTestBatch``, contact inhibition and
deflection; the cast is skipped when the world is provably out of the whiskers' reach),
behaviour again (contacts into the salience map, orient decisions). At each whisk's peak
protraction a sample is taken: both eyes are rendered, the base's infrared ring is read
(:mod:`simulation.infrared`), and the tactile vector, the nine ranges, head pose, base pose,
odometry, contact flags and time are stored. Wall-clock time spent in each part is
accumulated in :attr:`WhiskEyeSim.timings` (never in the data, so files stay bit-identical).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from multipred._progress import progress as progress_bar
from multipred._validation import check_positive_int
from multipred.data.dataset import Dataset, wrap_angle
from simulation import _pb
from simulation.attention import AttentionConfig, TactileAttention
from simulation.cameras import CameraConfig, Eyes
from simulation.infrared import InfraredConfig, InfraredRing
from simulation.robot import WORLD_MASK, Robot, RobotGeometry
from simulation.whiskers import WhiskerArray, WhiskerConfig, peak_reach


@dataclass(frozen=True)
class OdometryConfig:
    """Odometry errors per simulation tick, in the robot's frame.

    ``translation_noise`` / ``rotation_noise``: relative random error of each tick's motion
    (standard deviation); ``translation_scale`` / ``rotation_scale``: relative systematic error
    (a wheel radius or wheel-base calibration error: the distance or turn read is
    ``1 + scale`` times the true one); ``drift_rate``: standard deviation (rad/s) of a constant
    heading drift drawn once per recording.
    """

    translation_noise: float = 0.02
    rotation_noise: float = 0.02
    drift_rate: float = 0.001
    translation_scale: float = 0.0
    rotation_scale: float = 0.0


class WhiskEyeSim:
    """A simulated WhiskEye in ``arena`` with its own pybullet DIRECT client.

    Parameters
    ----------
    arena : simulation.arenas.Arena
    seed : int
        Seeds every random choice (behaviour noise, sensor noise, odometry), so that the same
        calls give the same bytes.
    whiskers, cameras, attention, odometry, infrared : config dataclasses, optional
    ticks_per_whisk : int
        Simulation ticks per whisk cycle (even; default 40, i.e. 25 ms at 1 Hz).
    clearance : float
        Minimum gap (m) kept between the robot and the world.

    Examples
    --------
    >>> from simulation import WhiskEyeSim, sim_arena            # doctest: +SKIP
    >>> with WhiskEyeSim(sim_arena(), seed=0) as sim:             # doctest: +SKIP
    ...     ds = sim.record(100, start_pose=(-2.5, -1.5, 0.0))
    """

    def __init__(self, arena, seed: int = 0, *, whiskers: WhiskerConfig | None = None,
                 cameras: CameraConfig | None = None, attention: AttentionConfig | None = None,
                 odometry: OdometryConfig | None = None, ticks_per_whisk: int = 40,
                 clearance: float = 0.01, infrared: InfraredConfig | None = None):
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
        tpw = check_positive_int(ticks_per_whisk, "ticks_per_whisk", minimum=4)
        if tpw % 2:
            raise ValueError(f"ticks_per_whisk must be even (a sample at mid-cycle), got {tpw}")
        self.arena, self.seed, self.ticks_per_whisk = arena, int(seed), tpw
        self.whisker_cfg = whiskers or WhiskerConfig()
        self.camera_cfg = cameras or CameraConfig()
        self.attention_cfg = attention or AttentionConfig()
        self.odometry_cfg = odometry or OdometryConfig()
        self.infrared_cfg = infrared or InfraredConfig()
        self.dt = 1.0 / (self.whisker_cfg.frequency * tpw)
        self.client = _pb.connect()
        try:
            self.world, self.floor = arena.build(self.client)
            self.robot = Robot(self.client, self.world, RobotGeometry(), clearance=clearance,
                               arena=arena)
            self.whiskers = WhiskerArray(self.client, self.whisker_cfg, arena=arena)
            self.eyes = Eyes(self.client, self.camera_cfg)
            self.infrared = InfraredRing(self.client, self.robot.geom.base_radius,
                                         self.infrared_cfg)
        except BaseException:
            _pb.disconnect(self.client)
            raise
        self.rng = np.random.default_rng(self.seed)
        # the infrared noise has its own stream, so the other senses keep their bytes
        self.range_rng = np.random.default_rng([self.seed, 1])
        self.timings = {"physics": 0.0, "rays": 0.0, "rendering": 0.0, "behaviour": 0.0,
                        "range": 0.0}
        self.n_recorded = 0
        self.behaviour = None

    # -- lifetime -------------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect the physics client (idempotent)."""
        if getattr(self, "client", None) is not None:
            _pb.disconnect(self.client)
            self.client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()

    # -- helpers ---------------------------------------------------------------------------------
    def _probe(self, origin, directions, length):
        """Free distance along each direction from ``origin`` at bumper height (ray probes)."""
        p = _pb.pybullet()
        start = np.column_stack([np.repeat(origin[None], len(directions), 0),
                                 np.full(len(directions), 0.2)])
        stop = start.copy()
        stop[:, :2] += length * directions
        res = p.rayTestBatch(start, stop, collisionFilterMask=WORLD_MASK, numThreads=1,
                             physicsClientId=self.client)
        return np.array([length if r[0] < 0 else r[2] * length for r in res])

    def settings(self) -> dict:
        """JSON-able description of every setting (stored in each Dataset's meta)."""
        return {"whiskers": self.whisker_cfg.to_dict(), "cameras": self.camera_cfg.to_dict(),
                "attention": self.attention_cfg.to_dict(),
                "odometry": dict(vars(self.odometry_cfg)),
                "infrared": self.infrared_cfg.to_dict(),
                "robot": self.robot.geom.to_dict(), "ticks_per_whisk": self.ticks_per_whisk,
                "clearance": self.robot.clearance, "renderer": "ER_TINY_RENDERER"}

    # -- recording ---------------------------------------------------------------------------------
    def record(self, n_samples: int, start_pose=(0.0, 0.0, 0.0), *, region=None,
               progress: bool = False, meta: dict | None = None,
               region_schedule=None) -> Dataset:
        """Let the robot explore from ``start_pose`` and return ``n_samples`` samples.

        Parameters
        ----------
        n_samples : int
            Number of samples (one per whisk, at peak protraction).
        start_pose : (x, y, theta)
            Base pose at the start (m, m, rad); must be collision-free and inside the arena.
        region : (xmin, xmax, ymin, ymax), optional
            Restrict orient targets to this rectangle (the robot explores that region).
        progress : bool or progress bar
            Show a progress bar (or advance the given tqdm-like bar, one step per sample).
        meta : dict, optional
            Extra entries for the Dataset's meta (e.g. suite and set names).
        region_schedule : sequence of (int, region) or (int, region, waypoints), optional
            In increasing sample order: from that sample on, the robot explores that region
            (one continuous run through several regions; replaces ``region`` from the first
            entry's sample on), after first driving through the waypoints ``((x, y), ...)``
            if given (a transit, e.g. through a doorway).
        """
        n = check_positive_int(n_samples, "n_samples")
        if self.client is None:
            raise ValueError("this simulator is closed")
        try:
            x0, y0, th0 = (float(v) for v in start_pose)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"start_pose must be (x, y, theta), got {start_pose!r}") from exc
        if not np.all(np.isfinite([x0, y0, th0])):
            raise ValueError(f"start_pose must be finite, got {start_pose!r}")
        if not self.arena.inside([[x0, y0]])[0]:
            raise ValueError(f"start_pose ({x0}, {y0}) lies outside the arena "
                             f"{self.arena.name!r} (bounds {self.arena.bounds})")
        if region is not None:
            region = tuple(float(v) for v in region)
            if len(region) != 4 or region[0] >= region[1] or region[2] >= region[3]:
                raise ValueError(f"region must be (xmin, xmax, ymin, ymax), got {region!r}")
        schedule = []
        for entry in (region_schedule or ()):
            first, reg = entry[0], tuple(float(v) for v in entry[1])
            route = [(float(x), float(y)) for x, y in (entry[2] if len(entry) > 2 else ())]
            if len(reg) != 4 or reg[0] >= reg[1] or reg[2] >= reg[3] or \
                    (schedule and int(first) <= schedule[-1][0]):
                raise ValueError(f"region_schedule must hold (first sample, (xmin, xmax, ymin, "
                                 f"ymax)[, waypoints]) in increasing sample order, got "
                                 f"{region_schedule!r}")
            schedule.append((int(first), reg, route))
        robot, wh, T = self.robot, self.whiskers, self.timings
        robot.reset(x0, y0, th0)
        wh.theta[:] = wh.cfg.amplitude * -1.0 + wh.cfg.bias
        wh.theta[:] = np.clip(wh.theta, -wh.cfg.joint_limit, wh.cfg.joint_limit)
        wh.contact[:] = False
        att = TactileAttention(self.arena, self.rng, self.attention_cfg,
                               base_radius=robot.geom.base_radius, nose=robot.geom.nose,
                               region=region, probe=self._probe,
                               fits=lambda x, y, th: not robot.collides(x, y, th, 0.0),
                               whisker_reach=peak_reach(wh.cfg))
        self.behaviour = att
        h, w = self.camera_cfg.height, self.camera_cfg.width
        out = {"visual": np.zeros((n, h, w, 3), np.uint8),
               "visual_right": np.zeros((n, h, w, 3), np.uint8),
               "tactile": np.zeros((n, 72), np.float32),
               "range": np.zeros((n, self.infrared_cfg.n_sensors), np.float32),
               "poses": np.zeros((n, 3)),
               "base_poses": np.zeros((n, 3)), "odometry": np.zeros((n, 3)),
               "contacts": np.zeros((n, 24), bool), "times": np.zeros(n)}
        odo = np.array([x0, y0, th0])
        oc = self.odometry_cfg
        drift = self.rng.normal(0.0, oc.drift_rate)
        half = self.ticks_per_whisk // 2
        own_bar = not hasattr(progress, "update")
        bar = progress_bar(total=n, enable=bool(progress), desc=meta.get("set", "record")
                           if meta else "record", unit="sample") if own_bar else progress
        k, taken, clock = 0, 0, time.perf_counter
        no_points, no_strengths = np.zeros((0, 3)), np.zeros(0)  # what untouched whiskers give
        try:
            while taken < n:
                while schedule and schedule[0][0] <= taken:
                    _first, att.region, att.route = schedule.pop(0)
                    att.route = list(att.route)
                k += 1
                t = k * self.dt
                c0 = clock()
                cmd = att.command(t, self.dt, robot)
                c1 = clock()
                prev = (robot.x, robot.y, robot.theta)
                robot.move(*cmd)
                head_pos, head_rot = robot.head_transform()
                c2 = clock()
                att.after_move(t, robot)
                c3 = clock()
                wh.step(t, head_pos, head_rot)
                c4 = clock()
                head_pose = robot.head_pose()
                touching = wh.contact
                if touching.any():
                    att.observe(t, head_pose, wh.contact_point[touching], 0.5 + 0.5 * np.minimum(
                        1.0, wh.depth[touching] / wh.cfg.contact_depth))
                else:
                    att.observe(t, head_pose, no_points, no_strengths)
                odo = self._odometry(odo, prev, (robot.x, robot.y, robot.theta), drift)
                c5 = clock()
                T["behaviour"] += (c1 - c0) + (c3 - c2) + (c5 - c4)
                T["physics"] += c2 - c1
                T["rays"] += c4 - c3
                if k % self.ticks_per_whisk == half:
                    robot.sync()
                    left, right = self.eyes.render(head_pos, head_rot)
                    c6 = clock()
                    T["rendering"] += c6 - c5
                    i = taken
                    out["range"][i] = self.infrared.reading(robot.base_pose(), self.range_rng)
                    T["range"] += clock() - c6
                    out["visual"][i], out["visual_right"][i] = left, right
                    out["tactile"][i] = wh.reading(self.rng)
                    out["poses"][i] = head_pose
                    out["base_poses"][i] = robot.base_pose()
                    out["odometry"][i] = odo
                    out["contacts"][i] = touching
                    out["times"][i] = t
                    taken += 1
                    bar.update(1)
        finally:
            if own_bar:
                bar.close()
        self.n_recorded += n
        out["base_poses"][:, 2] = wrap_angle(out["base_poses"][:, 2])
        out["odometry"][:, 2] = wrap_angle(out["odometry"][:, 2])
        from multipred import __version__

        info = {"suite": None, "set": "recording", "seed": self.seed,
                "arena": self.arena.to_dict(), "start_pose": [x0, y0, th0],
                "region": list(region) if region else None, "n_samples": n,
                "behaviour": dict(att.counts), "settings": self.settings(),
                "version": __version__, "generator": "simulation.WhiskEyeSim"}
        info.update(meta or {})
        return Dataset(meta=info, **out)

    def _odometry(self, odo, prev, now, drift):
        """Integrate the base's motion in its own frame with multiplicative noise and drift.

        ``odo``, ``prev``, ``now``: (x, y, heading); returns the new odometry pose as a tuple.
        Scalar arithmetic, in the order of :meth:`_odometry_numpy` (the same bits).
        """
        oc = self.odometry_cfg
        px, py, pth = float(prev[0]), float(prev[1]), float(prev[2])
        d0, d1 = float(now[0]) - px, float(now[1]) - py
        dth = (float(now[2]) - pth + math.pi) % (2 * math.pi) - math.pi
        c, s = math.cos(pth), math.sin(pth)
        e0, e1, e2 = self.rng.normal(0.0, 1.0, 3).tolist()
        grow = 1.0 + oc.translation_scale
        l0 = (c * d0 + s * d1) * (grow + oc.translation_noise * e0)
        l1 = (-s * d0 + c * d1) * (grow + oc.translation_noise * e1)
        dth = dth * (1.0 + oc.rotation_scale + oc.rotation_noise * e2) + float(drift) * self.dt
        ox, oy, oth = float(odo[0]), float(odo[1]), float(odo[2])
        co, so = math.cos(oth), math.sin(oth)
        return ox + co * l0 - so * l1, oy + so * l0 + co * l1, oth + dth

    def _odometry_numpy(self, odo, prev, now, drift):
        """:meth:`_odometry` with NumPy arrays (its twin)."""
        oc = self.odometry_cfg
        d = now[:2] - prev[:2]
        dth = (now[2] - prev[2] + np.pi) % (2 * np.pi) - np.pi
        c, s = np.cos(prev[2]), np.sin(prev[2])
        local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1]])
        e = self.rng.normal(0.0, 1.0, 3)
        local = local * (1.0 + oc.translation_scale + oc.translation_noise * e[:2])
        dth = dth * (1.0 + oc.rotation_scale + oc.rotation_noise * e[2]) + drift * self.dt
        co, so = np.cos(odo[2]), np.sin(odo[2])
        return np.array([odo[0] + co * local[0] - so * local[1],
                         odo[1] + so * local[0] + co * local[1], odo[2] + dth])
