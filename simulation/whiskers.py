"""The 24 whiskers: layout, whisking drive, ray-cast shafts, contact inhibition and deflection.

Layout (head frame at the yaw joint: x nose, y left, z up). Whisker ``w = column * 6 + row``
(the authors' order, see :mod:`multipred.data.matlab`): columns 0..3 front to back with lengths
50 / 70 / 100 / 160 mm and bases 18 mm apart from x = 0.170 to 0.116; rows 0..2 (rows 1-3) on the
right, 3..5 (rows 4-6) on the left; rows 1/6 low (z = -0.070), 2/5 mid (z = -0.004 .. -0.020),
3/4 upper and medial (z = 0.017 .. 0.053, 25 .. 41 mm from the midline). Each whisker sweeps in
a plane through its base (rolled about the head's x axis: low rows tilt down-outward, upper rows
up-outward, by ``row_tilt``); its angle off the forward axis is ``splay - theta`` (45 deg at rest,
``theta`` > 0 protracts toward the nose).

Drive: ``theta_drive = A cos(2 pi f t + pi) + bias`` (peak protraction at t = (k + 1/2) / f),
limited to the joint range. Every tick, the shafts (straight, ``n_segments`` ray segments each,
all whiskers in ONE ``rayTestBatch``) are cast against the world at their proposed angles;
segments that the arena's 2-D geometry proves clear of everything are left out of the batch
(and the whole cast when the head is out of reach), which changes no result.
Contact: the penetration depth is how far the tip of the straight shaft lies beyond the touched
surface's tangent plane; a protracting whisker is stopped where the depth reaches
``contact_depth`` (found by bisection on the plane of the hit, between the previous and the
proposed angle); retraction is never inhibited, and a held whisker pushed further by the robot's
motion bends passively (its depth and deflection grow, up to ``max_depth`` where the shaft
yields and the reading saturates). Deflection (the model's formula):
``(x, y) = gain * depth / (s + 0.1) * (n . e_x, n . e_y)``, with ``n`` the surface normal at
the contact, ``s`` the contact's distance along the shaft, ``e_x`` the in-plane retraction
direction and ``e_y`` the sweep plane's normal (pointing up). Readings get Gaussian noise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from simulation._bisect import bisect_contact
from simulation._kernels import tick_contacts, tick_rays
from simulation._pb import pybullet
from simulation.arenas import GRID_STEP
from simulation.robot import WORLD_MASK

N_WHISKERS, N_COLUMNS, N_ROWS = 24, 4, 6
#: metres added to the reach before rays are skipped (covers Bullet's collision margins)
RAY_MARGIN = 0.01
#: what :meth:`simulation.arenas.Arena.clearance_bound` takes off a grid node's distance
GRID_SLACK = GRID_STEP * 0.7072


@dataclass(frozen=True)
class WhiskerConfig:
    """Whisker array settings (angles in radians, lengths in metres, frequency in Hz)."""

    amplitude: float = float(np.radians(60))
    bias: float = 0.0
    frequency: float = 1.0
    joint_limit: float = float(np.radians(60))
    splay: float = float(np.radians(45))
    lengths: tuple = (0.050, 0.070, 0.100, 0.160)
    row_tilt: tuple = (-0.25, 0.0, 0.25, 0.25, 0.0, -0.25)
    n_segments: int = 3
    contact_depth: float = 0.005
    max_depth: float = 0.015
    gain: float = 10.0
    noise_theta: float = 0.01
    noise_xy: float = 0.02
    probe_step: float = 0.05

    def __post_init__(self):
        if len(self.lengths) != N_COLUMNS or min(self.lengths) <= 0:
            raise ValueError(f"lengths must be {N_COLUMNS} positive values, got {self.lengths}")
        if len(self.row_tilt) != N_ROWS:
            raise ValueError(f"row_tilt must have {N_ROWS} values, got {self.row_tilt}")
        if self.frequency <= 0 or self.amplitude < 0 or self.n_segments < 1:
            raise ValueError("frequency must be > 0, amplitude >= 0 and n_segments >= 1, got "
                             f"{self.frequency}, {self.amplitude}, {self.n_segments}")
        if self.noise_theta < 0 or self.noise_xy < 0 or self.contact_depth <= 0:
            raise ValueError("noise levels must be >= 0 and contact_depth > 0")

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


def whisker_layout(cfg: WhiskerConfig):
    """Per-whisker geometry in the head frame.

    Returns a dict of arrays (24 rows, index ``column * 6 + row``): ``base`` (24, 3), ``length``,
    ``forward`` / ``lateral`` (in-plane unit vectors: rest direction is
    ``cos(splay) forward + sin(splay) lateral``), ``normal`` (sweep-plane normal, up-ish),
    ``side`` (+1 left, -1 right), ``column``, ``row``.
    """
    base, fwd, lat, nrm, side, length, col_i, row_i = [], [], [], [], [], [], [], []
    for c in range(N_COLUMNS):
        for r in range(N_ROWS):
            s = -1.0 if r < 3 else 1.0
            kind = min(r, 5 - r)  # 0 low (rows 1/6), 1 mid (2/5), 2 upper (3/4)
            x = 0.170 - 0.018 * c
            if kind == 0:
                y, z = 0.030 + 0.006 * c, -0.070
            elif kind == 1:
                y, z = 0.035 + 0.006 * c, -0.004 - 0.016 * c / 3
            else:
                y, z = 0.025 + 0.016 * c / 3, 0.017 + 0.012 * c
            tilt = s * cfg.row_tilt[r]
            ct, st = np.cos(tilt), np.sin(tilt)
            rx = np.array([[1, 0, 0], [0, ct, -st], [0, st, ct]])
            base.append([x, s * y, z])
            fwd.append(rx @ [1.0, 0.0, 0.0])
            lat.append(rx @ [0.0, s, 0.0])
            nrm.append(rx @ [0.0, 0.0, 1.0])
            side.append(s)
            length.append(cfg.lengths[c])
            col_i.append(c)
            row_i.append(r)
    return {"base": np.array(base), "forward": np.array(fwd), "lateral": np.array(lat),
            "normal": np.array(nrm), "side": np.array(side), "length": np.array(length),
            "column": np.array(col_i), "row": np.array(row_i)}


def peak_reach(cfg: WhiskerConfig) -> np.ndarray:
    """Forward reach (m ahead of the yaw joint) of each column's tips at peak protraction.

    At peak protraction every whisker stands at ``splay - theta_peak`` off the forward axis
    (``theta_peak = min(A + bias, joint_limit)``); the reach of a column is the smallest
    ``base_x + length * cos(angle)`` over its six whiskers (the sweep planes' roll about the
    head's x axis does not change it). Returns an array of shape (4,), front column first.
    """
    lay = whisker_layout(cfg)
    peak = min(cfg.amplitude + cfg.bias, cfg.joint_limit)
    tip = lay["base"][:, 0] + lay["length"] * np.cos(cfg.splay - peak)
    return np.array([tip[lay["column"] == c].min() for c in range(N_COLUMNS)])


def drive_angle(cfg: WhiskerConfig, t):
    """Commanded protraction at time ``t`` (s): ``A cos(2 pi f t + pi) + bias``, joint-limited."""
    raw = cfg.amplitude * np.cos(2 * np.pi * cfg.frequency * np.asarray(t) + np.pi) + cfg.bias
    return np.clip(raw, -cfg.joint_limit, cfg.joint_limit)


def _drive_at(cfg: WhiskerConfig, t: float) -> float:
    """:func:`drive_angle` of one time with Python floats (the same operations, same bits)."""
    raw = cfg.amplitude * math.cos(2 * np.pi * cfg.frequency * float(t) + np.pi) + cfg.bias
    return min(max(raw, -cfg.joint_limit), cfg.joint_limit)


def deflection(depth, s, n_x, n_y, gain: float = 10.0):
    """The model's deflection signal: ``gain * depth / (s + 0.1) * (n_x, n_y)``."""
    k = gain * np.maximum(depth, 0.0) / (np.asarray(s) + 0.1)
    return np.stack([k * n_x, k * n_y], axis=-1)


class WhiskerArray:
    """State and per-tick update of the 24 whiskers.

    Parameters
    ----------
    client : int
        pybullet client holding the world.
    config : WhiskerConfig, optional
    arena : simulation.arenas.Arena, optional
        The world's pieces: ray segments and ticks it proves clear are not cast.
    """

    #: halvings of the contact bisection
    N_BISECT = 18

    def __init__(self, client: int, config: WhiskerConfig | None = None, *, arena=None):
        self.client = client
        self.cfg = config or WhiskerConfig()
        self.layout = whisker_layout(self.cfg)
        self.arena = arena
        lay = self.layout
        # no shaft point lies farther than this from the head frame's origin (plus the margin)
        self._reach = float(np.max(np.linalg.norm(lay["base"], axis=1) + lay["length"])) \
            + RAY_MARGIN
        # per ray of the batch (whisker-major): half the segment's length plus the margin
        self._half_segment = np.repeat(lay["length"] / (2 * self.cfg.n_segments),
                                       self.cfg.n_segments) + RAY_MARGIN
        self.theta = np.full(N_WHISKERS, float(drive_angle(self.cfg, 0.0)))
        self.depth = np.zeros(N_WHISKERS)
        self.defl = np.zeros((N_WHISKERS, 2))
        self.contact = np.zeros(N_WHISKERS, dtype=bool)
        self.contact_point = np.zeros((N_WHISKERS, 3))
        k = self.cfg.n_segments
        self._seg = np.arange(k + 1) / k  # fractions of the shaft at the segment ends
        self._stack = np.concatenate([lay["base"], lay["forward"], lay["lateral"], lay["normal"]])
        # ray segments to cast (starts, stops, ray numbers), filled by the kernel every tick
        n_rays = N_WHISKERS * k
        self._buffers = (np.empty((n_rays, 3)), np.empty((n_rays, 3)), np.empty(n_rays, np.intp))
        self._no_hits = (np.empty(0, np.intp), np.empty(0), np.empty((0, 3)), np.empty((0, 3)))
        self._world_key = self._world_value = None

    # -- geometry in the world ---------------------------------------------------------------
    def _world(self, head_pos, head_rot):
        """Bases and in-plane / normal unit vectors of every whisker in the world frame.

        The last result is kept for the same read-only ``head_pos`` / ``head_rot`` objects
        (the robot hands out the same ones while the head stands still).
        """
        key = self._world_key
        if key is not None and key[0] is head_pos and key[1] is head_rot:
            return self._world_value
        w = self._stack @ head_rot.T
        n = N_WHISKERS
        value = head_pos + w[:n], w[n:2 * n], w[2 * n:3 * n], w[3 * n:]
        if not (head_pos.flags.writeable or head_rot.flags.writeable):
            self._world_key, self._world_value = (head_pos, head_rot), value
        return value

    def _direction(self, theta, fwd, lat):
        phi = self.cfg.splay - theta
        c, s = np.cos(phi)[:, None], np.sin(phi)[:, None]
        return c * fwd + s * lat, c * lat - s * fwd

    def cast(self, base, d):
        """Cast every shaft (world bases and unit directions) in one ray batch; first hits.

        With an ``arena``, a segment that provably touches nothing (its midpoint farther from
        every piece and from the floor than half its length plus ``RAY_MARGIN``) is left out
        of the batch: each ray's result is independent of the others, so this changes nothing.

        Returns ``(hit, s, point, normal)``: bool (24,), distance along the shaft (24,),
        hit points (24, 3) and surface normals (24, 3).
        """
        p = pybullet()
        length = self.layout["length"]
        ends = base[:, None, :] + (length[:, None, None] * self._seg[None, :, None]) * d[:, None]
        k = self.cfg.n_segments
        starts, stops = ends[:, :-1].reshape(-1, 3), ends[:, 1:].reshape(-1, 3)
        hit = np.zeros(N_WHISKERS, dtype=bool)
        s = np.full(N_WHISKERS, np.inf)
        point = np.zeros((N_WHISKERS, 3))
        normal = np.zeros((N_WHISKERS, 3))
        rays = None
        if self.arena is not None:
            mid = 0.5 * (starts + stops)
            reach = self._half_segment
            rays = np.flatnonzero((mid[:, 2] <= reach)
                                  | (self.arena.clearance_bound(mid) <= reach))
            if not rays.size:
                return hit, s, point, normal
            starts, stops = starts[rays], stops[rays]
        results = p.rayTestBatch(starts, stops, collisionFilterMask=WORLD_MASK, numThreads=1,
                                 physicsClientId=self.client)
        for j in [j for j, res in enumerate(results) if res[0] >= 0]:
            i = j if rays is None else int(rays[j])
            w, seg = divmod(i, k)
            if hit[w]:
                continue
            res = results[j]
            hit[w] = True
            s[w] = (seg + res[2]) * length[w] / k
            point[w] = res[3]
            normal[w] = res[4]
        return hit, s, point, normal

    def out_of_reach(self, head_pos) -> bool:
        """True when no shaft can touch anything: the world is provably out of reach.

        Needs the ``arena`` (its pieces are the whole world besides the floor): the head is
        farther than the longest reach (plus ``RAY_MARGIN``) from every piece and from the
        floor. Casting the rays then finds nothing, so skipping them changes no result.
        """
        if self.arena is None or head_pos[2] <= self._reach:
            return False
        return self.arena.clearance_bound_at(head_pos[0], head_pos[1]) > self._reach

    # -- the tick -----------------------------------------------------------------------------
    def _release(self, cand):
        """Every whisker free at the angles ``cand``: no contact, depth, deflection or point."""
        self.theta, self.contact = cand, np.zeros(N_WHISKERS, dtype=bool)
        self.depth = np.zeros(N_WHISKERS)
        self.defl = np.zeros((N_WHISKERS, 2))
        self.contact_point = np.zeros((N_WHISKERS, 3))

    def step(self, t: float, head_pos, head_rot) -> None:
        """Advance the whiskers to time ``t`` with the head at ``head_pos`` / ``head_rot``.

        With an ``arena``, runs the compiled kernels of :mod:`simulation._kernels`
        around one ``rayTestBatch``; without one (or when a shaft reaches off the arena's
        clearance grid) its twin :meth:`step_numpy`. Both give the same bits.
        """
        if self.arena is None:
            self.step_numpy(t, head_pos, head_rot)
            return
        cfg, lay = self.cfg, self.layout
        drive = _drive_at(cfg, t)
        prev, held = self.theta, self.contact
        if self.out_of_reach(head_pos):  # nothing touched: free whiskers follow the drive
            cand = np.full(N_WHISKERS, drive)
            if held.any():
                held = (cand > prev) & held
                cand[held] = np.minimum(drive, prev[held] + cfg.probe_step)
            self._release(cand)
            return
        base, fwd, lat, nrm = self._world(head_pos, head_rot)
        x0, y0, grid = self.arena.clearance_grid()
        buf = self._buffers
        cand, protract, d, ex = (np.empty(N_WHISKERS), np.empty(N_WHISKERS, dtype=bool),
                                 np.empty((N_WHISKERS, 3)), np.empty((N_WHISKERS, 3)))
        boxes, _, cylinders, _ = self.arena.piece_table()
        n_rays = tick_rays(drive, prev, held, cfg.probe_step, cfg.splay, base, fwd, lat,
                           lay["length"], self._seg, self._half_segment, x0, y0, grid,
                           GRID_STEP, GRID_SLACK, float(head_pos[0]), float(head_pos[1]),
                           self._reach, boxes, cylinders, RAY_MARGIN, cand, protract, d, ex,
                           buf[0], buf[1], buf[2])
        if n_rays < 0:  # a shaft off the clearance grid: the exact distance decides
            self.step_numpy(t, head_pos, head_rot)
            return
        hit_ray, frac, points, normals = self._no_hits
        if n_rays:
            results = pybullet().rayTestBatch(buf[0][:n_rays], buf[1][:n_rays],
                                              collisionFilterMask=WORLD_MASK, numThreads=1,
                                              physicsClientId=self.client)
            hits = [res for res in results if res[0] >= 0]
            if hits:
                rays = buf[2]
                hit_ray = np.array([rays[j] for j, res in enumerate(results) if res[0] >= 0])
                frac = np.array([res[2] for res in hits])
                points = np.array([res[3] for res in hits])
                normals = np.array([res[4] for res in hits])
        theta, depth, contact = np.empty(N_WHISKERS), np.empty(N_WHISKERS), \
            np.empty(N_WHISKERS, dtype=bool)
        defl, contact_point = np.empty((N_WHISKERS, 2)), np.empty((N_WHISKERS, 3))
        tick_contacts(hit_ray, frac, points, normals, cfg.n_segments, cand, prev, protract, base,
                      fwd, lat, nrm, d, ex, lay["length"], cfg.splay, cfg.contact_depth,
                      cfg.max_depth, cfg.gain, self.N_BISECT, theta, depth, contact, defl,
                      contact_point)
        self.theta, self.depth, self.contact = theta, depth, contact
        self.defl, self.contact_point = defl, contact_point

    def step_numpy(self, t: float, head_pos, head_rot) -> None:
        """:meth:`step` in NumPy (the kernels' twin; used without an ``arena``)."""
        cfg, lay = self.cfg, self.layout
        drive = np.full(N_WHISKERS, _drive_at(cfg, t))
        prev = self.theta
        protract = drive > prev
        cand = drive.copy()
        held = protract & self.contact
        if held.any():
            cand[held] = np.minimum(drive[held], prev[held] + cfg.probe_step)
        if self.out_of_reach(head_pos):  # nothing touched: free whiskers follow the drive
            self._release(cand)
            return
        base, fwd, lat, nrm = self._world(head_pos, head_rot)
        d, ex = self._direction(cand, fwd, lat)
        hit, s, point, normal = self.cast(base, d)
        if not hit.any():  # nothing touched: free whiskers follow the drive
            self.theta, self.contact = cand, hit
            self.depth = np.zeros(N_WHISKERS)
            self.defl = np.zeros((N_WHISKERS, 2))
            self.contact_point = np.zeros((N_WHISKERS, 3))
            return
        length = lay["length"]
        cosn = -(d * normal).sum(1)
        depth = np.where(hit, (length - np.where(hit, s, 0.0)) * cosn, 0.0)
        theta = cand.copy()
        stop = protract & hit & (depth > cfg.contact_depth)
        if stop.any():
            idx = np.flatnonzero(stop)
            theta[idx] = self._bisect(idx, prev, cand, point, normal, base, fwd, lat)
            # final geometry at the chosen angles, on the plane of the hit
            d, ex = self._direction(theta, fwd, lat)
            h_b = ((base - point) * normal).sum(1)
            cosn = -(d * normal).sum(1)
            safe = np.where(cosn > 1e-9, cosn, 1.0)
            s_plane = np.where(cosn > 1e-9, h_b / safe, np.inf)
            s = np.where(stop, s_plane, s)
            depth = np.where(stop, length * cosn - h_b, depth)
        contact = hit & (depth > 0) & (s <= length)
        depth = np.where(contact, np.minimum(depth, cfg.max_depth), 0.0)
        s0 = np.where(contact, s, 0.0)
        nx = (normal * ex).sum(1)
        ny = (normal * nrm).sum(1)
        self.defl = np.where(contact[:, None], deflection(depth, s0, nx, ny, cfg.gain), 0.0)
        self.theta, self.depth, self.contact = theta, depth, contact
        self.contact_point = np.where(contact[:, None], base + s0[:, None] * d, 0.0)

    def _bisect(self, idx, lo_theta, hi_theta, point, normal, base, fwd, lat, n_iter=None):
        """Angles in [lo, hi] where the tip depth beyond the hit plane equals contact_depth."""
        n_iter = self.N_BISECT if n_iter is None else n_iter
        p, n = point[idx], normal[idx]
        h_b = ((base[idx] - p) * n).sum(1)
        fn, ln = (fwd[idx] * n).sum(1), (lat[idx] * n).sum(1)
        return bisect_contact(lo_theta[idx], hi_theta[idx], self.layout["length"][idx], fn, ln,
                              h_b, float(self.cfg.splay), float(self.cfg.contact_depth), n_iter)

    # -- readout ----------------------------------------------------------------------------------
    def reading(self, rng: np.random.Generator) -> np.ndarray:
        """The 72-value tactile vector (angles, x, y in the authors' order) with sensor noise."""
        cfg = self.cfg
        theta = self.theta + rng.normal(0.0, cfg.noise_theta, N_WHISKERS) if cfg.noise_theta \
            else self.theta.copy()
        xy = self.defl + rng.normal(0.0, cfg.noise_xy, (N_WHISKERS, 2)) if cfg.noise_xy \
            else self.defl.copy()
        return np.concatenate([theta, xy[:, 0], xy[:, 1]]).astype(np.float32)
