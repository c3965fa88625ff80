"""Tactile attention: the behaviour that drives the robot (after Mitchinson & Prescott 2013).

Every ``decision_period`` seconds a head-centred salience map (a polar grid around the head,
``map_radii`` x ``map_bearings``) is evaluated:

``S = contact_gain * C + (t - t_last_orient) / ramp_time * U - ior_gain * I``

* ``C``: whisker contacts, deposited at their contact points into a world-frame memory that
  fades with a half-life of ``contact_half_life`` (so contacts raise salience where they are);
* ``U``: fresh uniform noise per cell, the endogenous salience, growing with the time since the
  last orient;
* ``I``: inhibition of return, a world-frame memory of orient targets, of the places the head
  has been (marked every ``visit_spacing`` metres of head travel) and of the places being
  touched (``ior_explore_rate`` per second of touching), fading with a half-life of
  ``ior_half_life``.

When the peak of ``S`` crosses ``threshold`` the robot orients: it brings its nose onto that
point, stopping ``standoff`` short of it, a gap derived from the whisker geometry so that the
short front whiskers reach the surface at peak protraction (neck yaw first, the base turning and
translating after it). If a wall or object lies on the straight line to the point (the point is
behind or inside it), the orient aims at the surface where that line meets it: the robot goes
toward the point until its whiskers meet what is in the way. Only the base keeps a wide
clearance in the goal check; the head and snout may come as close as the robot's collision
clearance. A point whose approach does not fit (the robot's full collision check) is skipped and
inhibited.

**Dwell.** While a touched place is salient above threshold in the contact-only map (no noise)
the robot dwells: it makes small exploratory orients to the most salient touched points (each
inhibiting its target by ``ior_contact_target``), and touching inhibits the touched places, so
inhibition of return ends the dwell after a few whisks and the endogenous salience takes over
again. An orient's full inhibition (``ior_target``) is laid on its target only if nothing was
touched within ``arrival_window`` of arriving: an empty place is explored at a glance.

While an orient is under way only a new contact can interrupt it (a contact-only map, after
``interrupt_after`` seconds). An orient that a touched surface stops (no progress while a whisker
touched within the last whisk) ends there, counted as ``blocked_orients``. Stalls (no progress
for ``stall_window`` seconds, an orient lasting over ``orient_timeout``, or no orient for
``idle_timeout``) are detected and recovered from by backing off along the freest direction
found by ray probes, turning on the spot, or retracing the path.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import asdict, dataclass

import numpy as np

from multipred.data.dataset import wrap_angle
from simulation._memory_kernels import deposit


def _wrap(a: float) -> float:
    """Scalar angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else min(v, hi)


@dataclass(frozen=True)
class AttentionConfig:
    """Behaviour settings (seconds, metres, radians).

    The settings that bring the whiskers to bear (``contact_gain``, ``contact_half_life``,
    ``ior_target`` with ``arrival_window``, ``standoff``, ``standoff_fraction``,
    ``arrive_tolerance``, ``nose_margin``, ``ior_contact_target``, ``ior_explore_rate``,
    ``dwell_timeout``, ``attend_beyond_walls``, ``region_margin``) are derived from the robot's
    geometry and the behaviour the paper describes; the reason for each default is given beside
    it.
    """

    decision_period: float = 0.1
    map_radii: tuple = (0.25, 1.6, 10)        # from, to, count
    map_bearings: tuple = (-2.6, 2.6, 21)     # from, to, count (radians off the nose)
    threshold: float = 1.0
    #: 2.0: a firm contact (strength 1) must stay above ``threshold`` against the inhibition the
    #: approach to it leaves (its own target, 0.25, and the last visit marks, about 0.25), or no
    #: orient could end in a dwell
    contact_gain: float = 2.0
    contact_half_life: float = 1.0
    contact_sigma: float = 0.1
    ramp_time: float = 5.0
    ior_gain: float = 1.0
    interrupt_after: float = 0.5
    ior_half_life: float = 25.0
    ior_sigma: float = 0.3
    #: inhibition an orient leaves at its target: ``ior_contact_target`` when it starts, the
    #: rest ``arrival_window`` after the robot got there if no whisker touched meanwhile (an
    #: empty place is explored at a glance; a touched one by the dwell, ``ior_explore_rate``)
    ior_target: float = 1.0
    #: one whisk at the paper's 1 Hz: the whiskers have swept the reached place once
    arrival_window: float = 1.0
    ior_visit: float = 0.25
    visit_spacing: float = 0.25
    #: gap (m) the orient leaves between the nose and the attended point. ``None`` derives it
    #: from the whisker geometry: ``standoff_fraction`` times the gap within which the shortest
    #: (front) column still reaches a surface square ahead of the nose at peak protraction
    #: (about 3.8 cm with the paper's whiskers), so that every column touches after an orient.
    standoff: float | None = None
    #: 0.5: midway between the nose touching and the short whiskers losing the surface, the
    #: same margin either side for surfaces met at an angle and for the orient's tolerance
    standoff_fraction: float = 0.5
    #: an orient has arrived when its goal error (metres of base position plus 0.3 x radians
    #: of heading and of neck yaw) falls below this: 1 cm, well inside the stand-off's margin,
    #: so that the robot does not stop short of where the short whiskers reach
    arrive_tolerance: float = 0.01
    #: clearance (m) an orient goal must leave between the nose and every surface in the 2-D
    #: check; the robot's own collision clearance (1 cm) guards the rest, so the head and snout
    #: may come close to a surface while the base keeps ``base_radius`` + 4 cm
    nose_margin: float = 0.005
    #: inhibition a contact-driven (exploratory) orient leaves at its target: a quarter of the
    #: margin by which a firm contact's salience (``contact_gain``) exceeds ``threshold``, so
    #: that a dwell explores a few neighbouring points of what it touches before moving on
    ior_contact_target: float = 0.25
    #: inhibition of return per second of touching, laid where the touches are: the places
    #: being explored lose salience. A firm contact exceeds ``threshold`` by
    #: ``contact_gain - threshold`` = 1.0, of which the approach itself (the target and the
    #: last visit marks) takes about 0.5; the rest lasts 0.5 / 0.125 = 4 s, "a few whisks" at
    #: 1 Hz, even on a place no exploratory orient moves on from
    ior_explore_rate: float = 0.125
    #: longest dwell (s) before it is ended regardless (a safety net; inhibition of return
    #: normally ends a dwell well before): 30 whisks
    dwell_timeout: float = 30.0
    #: the map covers the space around the head whatever lies there: points beyond the
    #: arena's walls take part too (the robot does not know where the boundary is), and an
    #: orient toward one stops where the whiskers meet the wall in the way
    attend_beyond_walls: bool = True
    #: how far (m) an orient's approach point and base goal may lie outside a set's exploration
    #: region (the map itself covers everything; a point behind the region's wall draws the
    #: robot to that wall, a point beyond an opening is skipped)
    region_margin: float = 0.35
    max_speed: float = 0.25
    max_turn: float = 1.2
    neck_rate: float = 2.5
    neck_limit: float = 1.4
    grid_resolution: float = 0.1
    stall_window: float = 1.5
    stall_progress: float = 0.03
    orient_timeout: float = 6.0
    idle_timeout: float = 12.0
    retrace_distance: float = 0.8

    def __post_init__(self):
        if self.standoff is not None and not 0.0 <= self.standoff < 1.0:
            raise ValueError(f"standoff must be None or in [0, 1) m, got {self.standoff!r}")
        if not 0.0 < self.standoff_fraction <= 1.0:
            raise ValueError(f"standoff_fraction must be in (0, 1], got {self.standoff_fraction!r}")
        for name in ("nose_margin", "ior_contact_target", "ior_explore_rate"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)!r}")
        if self.dwell_timeout <= 0:
            raise ValueError(f"dwell_timeout must be > 0, got {self.dwell_timeout!r}")

    def to_dict(self) -> dict:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(self).items()}


class WorldMemory:
    """A decaying scalar field on a world-frame grid (contacts or inhibition of return)."""

    def __init__(self, bounds, resolution, sigma, half_life, cap=None, mode="add"):
        xmin, xmax, ymin, ymax = bounds
        pad = 1.0
        self.x0, self.y0, self.res = xmin - pad, ymin - pad, resolution
        nx = int(np.ceil((xmax - xmin + 2 * pad) / resolution)) + 1
        ny = int(np.ceil((ymax - ymin + 2 * pad) / resolution)) + 1
        self.grid = np.zeros((nx, ny))
        r = max(1, int(np.ceil(2.5 * sigma / resolution)))
        k = np.arange(-r, r + 1) * resolution
        self.kernel = np.exp(-(k[:, None] ** 2 + k[None, :] ** 2) / (2 * sigma ** 2))
        self.r, self.half_life, self.cap, self.mode = r, half_life, cap, mode

    def decay(self, dt):
        self.grid *= 0.5 ** (dt / self.half_life)

    def deposit(self, points, weights):
        """Lay the kernel, scaled by each weight, at each point (x, y) in turn.

        A compiled loop (:func:`simulation._memory_kernels.deposit`); :meth:`deposit_numpy`
        is its twin and gives the same bits.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        w = np.atleast_1d(np.asarray(weights, dtype=np.float64))
        m = min(len(pts), len(w))  # as zip() pairs them
        deposit(self.grid, self.kernel, self.x0, self.y0, self.res, self.r, pts[:m, 0].copy(),
                pts[:m, 1].copy(), w[:m].copy(), self.mode == "max",
                np.inf if self.cap is None else float(self.cap))

    def deposit_numpy(self, points, weights):
        """:meth:`deposit` in NumPy, point by point."""
        nx, ny = self.grid.shape
        for (px, py), w in zip(np.atleast_2d(points), np.atleast_1d(weights)):
            i = round((px - self.x0) / self.res)
            j = round((py - self.y0) / self.res)
            i0, i1, j0, j1 = i - self.r, i + self.r + 1, j - self.r, j + self.r + 1
            if i1 <= 0 or j1 <= 0 or i0 >= nx or j0 >= ny:
                continue
            ki0, kj0 = max(0, -i0), max(0, -j0)
            ki1 = self.kernel.shape[0] - max(0, i1 - nx)
            kj1 = self.kernel.shape[1] - max(0, j1 - ny)
            view = self.grid[max(i0, 0):min(i1, nx), max(j0, 0):min(j1, ny)]
            blob = w * self.kernel[ki0:ki1, kj0:kj1]
            if self.mode == "max":
                np.maximum(view, blob, out=view)
            else:
                view += blob
                if self.cap is not None:
                    np.minimum(view, self.cap, out=view)

    def nodes(self, points) -> np.ndarray:
        """Flat grid index of the node nearest each point (clipped to the grid)."""
        nx, ny = self.grid.shape
        i = np.rint((points[:, 0] - self.x0) / self.res).astype(np.intp)
        j = np.rint((points[:, 1] - self.y0) / self.res).astype(np.intp)
        return np.minimum(np.maximum(i, 0), nx - 1) * ny + np.minimum(np.maximum(j, 0), ny - 1)

    def same_grid(self, other) -> bool:
        """True if ``other`` has the same nodes (so :meth:`nodes` serves both)."""
        return (self.grid.shape == other.grid.shape and self.x0 == other.x0
                and self.y0 == other.y0 and self.res == other.res)

    def sample(self, points, nodes=None) -> np.ndarray:
        """Values at the nodes nearest ``points`` (or at the flat indices ``nodes``)."""
        return self.grid.ravel()[self.nodes(points) if nodes is None else nodes]


class TactileAttention:
    """Salience map, orienting controller and stall recovery.

    Parameters
    ----------
    arena : simulation.arenas.Arena
    rng : numpy.random.Generator
    config : AttentionConfig, optional
    base_radius : float
        Radius of the robot's base (m), used to place the stand-off pose.
    nose : float
        Distance from the yaw joint to the nose (m), used to place the stand-off pose.
    region : (xmin, xmax, ymin, ymax), optional
        Exploration region: orient targets outside it are ignored.
    probe : callable, optional
        ``probe(origin (2,), directions (k, 2), length) -> free distances (k,)``, ray probes
        used by stall recovery.
    fits : callable, optional
        ``fits(x, y, theta) -> bool``: whether the robot fits at a base pose (neck straight);
        orient goals that do not fit are skipped.
    whisker_reach : array_like, optional
        Forward reach (m ahead of the yaw joint) of each whisker column at peak protraction,
        front column first (:func:`simulation.whiskers.peak_reach`); default: the paper's
        whiskers.
    """

    def __init__(self, arena, rng, config=None, *, base_radius=0.23, nose=0.18, region=None,
                 probe=None, fits=None, whisker_reach=None):
        self.arena, self.rng = arena, rng
        self.fits = fits
        self.cfg = cfg = config or AttentionConfig()
        self.base_radius, self.nose = base_radius, nose
        if whisker_reach is None:
            from simulation.whiskers import WhiskerConfig, peak_reach

            whisker_reach = peak_reach(WhiskerConfig())
        reach = np.asarray(whisker_reach, dtype=np.float64)
        gap_short = max(0.0, float(reach.min()) - nose)
        gap_long = max(0.0, float(reach.max()) - nose)
        #: nose-to-target gaps an orient tries in turn: the short columns' stand-off, then (if
        #: that pose does not fit) the long column's, then the long column just reaching
        self.standoff = (cfg.standoff_fraction * gap_short if cfg.standoff is None
                         else float(cfg.standoff))
        self.standoffs = tuple(dict.fromkeys(
            [self.standoff] + ([] if cfg.standoff is not None else
                               [cfg.standoff_fraction * gap_long, max(gap_long - 0.01, 0.0)])))
        self.region = None if region is None else tuple(float(v) for v in region)
        #: waypoints (x, y) the base visits in order before exploring again (a transit)
        self.route: list[tuple[float, float]] = []
        self.probe = probe
        r0, r1, nr = cfg.map_radii
        b0, b1, nb = cfg.map_bearings
        rr, bb = np.meshgrid(np.linspace(r0, r1, int(nr)), np.linspace(b0, b1, int(nb)))
        self.cells = np.stack([rr.ravel() * np.cos(bb.ravel()), rr.ravel() * np.sin(bb.ravel())], 1)
        self.contacts = WorldMemory(arena.bounds, cfg.grid_resolution, cfg.contact_sigma,
                                    cfg.contact_half_life, mode="max")
        self.ior = WorldMemory(arena.bounds, cfg.grid_resolution, cfg.ior_sigma,
                               cfg.ior_half_life, cap=2.0)
        self.mode = "idle"
        self.goal = None           # (base x, base y, head heading)
        self.target = None
        self.t_last_orient = 0.0
        self.t_mode = 0.0
        self.t_next_decision = 0.0
        self.last_visit = None
        self.window = None         # (t, error) at the start of the current progress window
        self.counts = {"orients": 0, "contact_orients": 0, "stalls": 0, "recoveries": 0,
                       "skipped_targets": 0, "retraces": 0, "dwells": 0, "dwell_seconds": 0.0,
                       "dwell_timeouts": 0, "blocked_orients": 0}
        self.exploring = False     # the current orient explores a touched surface
        self.t_touch = -np.inf     # when a whisker last touched
        self.dwelling = False      # a dwell: contacts above threshold hold attention
        self.t_dwell = 0.0
        self.pending = None        # (target, inhibition) left for an orient's arrival
        self.t_arrive = None
        self.last_map = None
        self.history = deque(maxlen=200)  # base poses 0.1 m apart along the path
        self.last_stall, self.stall_streak = None, 0

    # -- salience ------------------------------------------------------------------------------
    def salience(self, t, head_pose, noise=True) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(cells in world (k, 2), salience (k,), contact part (k,)) for the current head pose.

        ``noise=False`` leaves out the endogenous part (used while an orient is under way, when
        only a new contact can interrupt it).
        """
        cfg = self.cfg
        c, s = np.cos(head_pose[2]), np.sin(head_pose[2])
        world = head_pose[:2] + self.cells @ np.array([[c, s], [-s, c]])
        nodes = self.contacts.nodes(world)
        contact = cfg.contact_gain * self.contacts.sample(world, nodes)
        ramp = (t - self.t_last_orient) / cfg.ramp_time
        sal = contact - cfg.ior_gain * self.ior.sample(
            world, nodes if self.contacts.same_grid(self.ior) else None)
        if noise:
            sal = sal + ramp * self.rng.random(len(world))
        ok = np.ones(len(world), bool) if cfg.attend_beyond_walls else self.arena.inside(world)
        if self.region is not None and not cfg.attend_beyond_walls:
            x0, x1, y0, y1 = self.region
            m = cfg.region_margin
            ok &= ((world[:, 0] > x0 - m) & (world[:, 0] < x1 + m) & (world[:, 1] > y0 - m)
                   & (world[:, 1] < y1 + m))
        sal = np.where(ok, sal, -np.inf)
        return world, sal, contact

    def _goal_for(self, target, head_pose, reach, standoff):
        heading = float(np.arctan2(target[1] - head_pose[1], target[0] - head_pose[0]))
        back = standoff + self.nose + reach
        base = target - back * np.array([np.cos(heading), np.sin(heading)])
        return base, heading

    def _approaches(self, target, head_pose):
        """(point, stand-off) pairs to try for an orient to ``target``, best first.

        If a surface lies on the straight line from the head to the target (the target is
        behind or inside a wall or object), the point where that line meets the surface: the
        robot heads for the target and stops where its whiskers meet what is in the way.
        Otherwise the target itself. Each at every stand-off of :attr:`standoffs` in turn.
        """
        point = target
        head = np.asarray(head_pose[:2], dtype=np.float64)
        span = float(np.hypot(*(target - head)))
        if span > self.nose:
            u = (target - head) / span
            s = np.append(np.arange(self.nose, span, 0.01), span)
            hit = np.flatnonzero(self.arena.distance(head + s[:, None] * u) <= 0.005)
            if hit.size:
                point = head + s[hit[0]] * u
        if self.region is not None:  # the set explores its region: go nowhere outside it
            x0, x1, y0, y1 = self.region
            m = self.cfg.region_margin
            if not (x0 - m < point[0] < x1 + m and y0 - m < point[1] < y1 + m):
                return
        for standoff in self.standoffs:
            yield point, standoff

    def _goal_ok(self, base, heading, reach):
        head = base + reach * np.array([np.cos(heading), np.sin(heading)])
        nose = base + (reach + self.nose) * np.array([np.cos(heading), np.sin(heading)])
        pts = np.stack([base, head, nose])
        margins = np.array([self.base_radius + 0.04, 0.14, self.cfg.nose_margin])
        free = self.arena.inside(pts) & (self.arena.distance(pts) >= margins)
        if not np.all(free):
            return False
        if self.region is not None:
            x0, x1, y0, y1 = self.region
            m = self.cfg.region_margin
            if not (x0 - m < base[0] < x1 + m and y0 - m < base[1] < y1 + m):
                return False
        return self.fits is None or bool(self.fits(base[0], base[1], heading))

    # -- the behaviour loop ----------------------------------------------------------------------
    def observe(self, t, head_pose, contact_points, strengths):
        """Called every tick: store contacts, decay memories and decide at decision times."""
        if len(contact_points):
            self.t_touch = t
        if t + 1e-9 < self.t_next_decision:
            return
        cfg = self.cfg
        self.t_next_decision = t + cfg.decision_period
        self.contacts.decay(cfg.decision_period)
        self.ior.decay(cfg.decision_period)
        if len(contact_points):
            self.contacts.deposit(contact_points[:, :2], strengths)
            if cfg.ior_explore_rate > 0:  # the places being explored lose salience
                self.ior.deposit(contact_points[:, :2].mean(axis=0)[None],
                                 [cfg.ior_explore_rate * cfg.decision_period])
        if self.pending is not None and self.t_arrive is not None:
            if len(contact_points):
                self.pending = None  # touched: the dwell's exploration inhibits it instead
            elif t - self.t_arrive >= cfg.arrival_window:
                self.ior.deposit(np.asarray(self.pending[0])[None], [self.pending[1]])
                self.pending = None
        if self.last_visit is None or np.hypot(*(head_pose[:2] - self.last_visit)) >= cfg.visit_spacing:
            self.last_visit = head_pose[:2].copy()
            self.ior.deposit(head_pose[None, :2], [cfg.ior_visit])
        if self.mode == "idle":
            self._decide(t, head_pose)
        elif (self.mode == "orient" and len(contact_points)
              and t - self.t_mode > cfg.interrupt_after):
            self._interrupt(t, head_pose)

    def _follow_route(self, t) -> bool:
        """Orient to the next waypoint of :attr:`route` (dropping those reached); True if so."""
        bx, by = self._base[0], self._base[1]
        while self.route and math.hypot(self.route[0][0] - bx, self.route[0][1] - by) < 0.3:
            self.route.pop(0)
        if not self.route:
            return False
        wx, wy = self.route[0]
        self._start("orient", t, (wx, wy, math.atan2(wy - by, wx - bx)), np.array([wx, wy]))
        self.pending, self.t_arrive, self.exploring = None, None, False
        return True

    def _decide(self, t, head_pose):
        """An idle decision: follow the route if there is one; else dwell on salient contacts
        if there are any, else orient freely."""
        if self.route and self._follow_route(t):
            return
        cfg = self.cfg
        world, sal, contact = self.salience(t, head_pose, noise=False)
        peak = float(sal.max()) if len(sal) else -np.inf
        if peak > cfg.threshold and not (self.dwelling and t - self.t_dwell > cfg.dwell_timeout):
            if not self.dwelling:
                self.dwelling, self.t_dwell = True, t
                self.counts["dwells"] += 1
            self.last_map = (world, sal)
            if self._orient(t, head_pose, world, sal, contact, cfg.ior_contact_target):
                return
        else:
            if self.dwelling:
                if peak > cfg.threshold:  # the safety net: inhibit the whole touched place
                    self.counts["dwell_timeouts"] += 1
                    self.ior.deposit(head_pose[None, :2], [2 * cfg.ior_target])
                self._end_dwell(t)
            world, sal, contact = self.salience(t, head_pose, noise=True)
            self.last_map = (world, sal)
            if self._orient(t, head_pose, world, sal, contact, cfg.ior_target):
                return
        if t - self.t_mode > cfg.idle_timeout:
            self._recover(t)

    def _interrupt(self, t, head_pose):
        """A new contact during an orient: orient to it instead (a contact-only map)."""
        world, sal, contact = self.salience(t, head_pose, noise=False)
        self.last_map = (world, sal)
        if self._orient(t, head_pose, world, sal, contact, self.cfg.ior_contact_target) \
                and not self.dwelling:
            self.dwelling, self.t_dwell = True, t
            self.counts["dwells"] += 1

    def _end_dwell(self, t):
        self.dwelling = False
        self.counts["dwell_seconds"] = round(self.counts["dwell_seconds"] + t - self.t_dwell, 6)

    def _orient(self, t, head_pose, world, sal, contact, ior) -> bool:
        """Orient to the most salient cell above threshold whose goal fits; True if started."""
        cfg = self.cfg
        order = np.argsort(-sal, kind="stable")[:8]
        reach = self._reach
        for k in order:
            if not sal[k] > cfg.threshold:
                break
            for point, standoff in self._approaches(world[k], head_pose):
                base, heading = self._goal_for(point, head_pose, reach, standoff)
                if self._goal_ok(base, heading, reach):
                    self._start("orient", t, (base[0], base[1], heading), world[k])
                    first = min(ior, cfg.ior_contact_target)
                    self.ior.deposit(world[k][None], [first])
                    self.pending = (world[k].copy(), ior - first) if ior > first else None
                    self.t_arrive = None
                    self.exploring = ior <= cfg.ior_contact_target
                    self.counts["orients"] += 1
                    if contact[k] > cfg.threshold * 0.5:
                        self.counts["contact_orients"] += 1
                    return True
            self.counts["skipped_targets"] += 1
            self.ior.deposit(world[k][None], [0.5 * cfg.ior_target])
        return False

    def _start(self, mode, t, goal=None, target=None):
        self.mode, self.goal, self.target = mode, goal, target
        self.t_mode = t
        self.window = None
        if mode == "orient":
            self.t_last_orient = t

    def _recover(self, t):
        """Start a recovery move: retrace, back off along the freest probed direction, or turn.

        A stall close to the previous one (a pocket the robot cannot turn in) sends the robot
        back to where it was at least ``retrace_distance`` metres away along its own path (twice
        as far on the next stall there, and so on).
        """
        self.counts["recoveries"] += 1
        if self.dwelling:
            self._end_dwell(t)
        x, y, th = self._base
        cfg = self.cfg
        here = np.array([x, y])
        if self.last_stall is not None and np.hypot(*(here - self.last_stall)) < 0.4:
            self.stall_streak += 1
        else:
            self.stall_streak = 1
        self.last_stall = here
        if self.stall_streak >= 2:
            # each further stall here retraces further back along the path (a retrace that
            # stalled too must not be tried again), keeping the heading (no turn near surfaces)
            back = cfg.retrace_distance * (self.stall_streak - 1)
            for hx, hy, _hth in reversed(self.history):
                if math.hypot(hx - x, hy - y) >= back:
                    self.counts["retraces"] += 1
                    self._start("recover", t, (hx, hy, th))
                    return
        if self.probe is not None and self.rng.random() < 0.8:
            dirs = th + np.pi + np.linspace(-np.pi, np.pi, 16, endpoint=False)
            vec = np.stack([np.cos(dirs), np.sin(dirs)], 1)
            free = self.probe(np.array([x, y]), vec, 1.2)
            free = free + 0.05 * self.rng.random(len(free))
            k = int(np.argmax(free))
            dist = float(np.clip(free[k] - self.base_radius - 0.1, 0.05, 0.5))
            heading = float(dirs[k])
            gx, gy = x + dist * np.cos(heading), y + dist * np.sin(heading)
            # back off without turning: near a surface a turn swings the head into it
            self._start("recover", t, (gx, gy, th))
        else:
            turn = self.rng.choice([-1.0, 1.0]) * self.rng.uniform(np.pi / 2, np.pi)
            self._start("recover", t, (x, y, float(wrap_angle(th + turn))))

    @property
    def _reach(self):
        return self._robot_reach

    def command(self, t, dt, robot):
        """The configuration (x, y, theta, neck yaw) the robot should try to reach this tick."""
        cfg = self.cfg
        self._base = (robot.x, robot.y, robot.theta)
        self._robot_reach = robot.neck_reach
        x, y, th, yaw = robot.x, robot.y, robot.theta, robot.yaw
        if self.mode == "idle":  # re-centre the neck, keeping the head's heading
            lim = min(cfg.neck_rate, cfg.max_turn) * dt
            step = _clip(-yaw, -lim, lim)
            return x, y, _wrap(th - step), yaw + step
        gx, gy, gh = self.goal
        turn = cfg.max_turn * dt
        th_new = _wrap(th + _clip(_wrap(gh - th), -turn, turn))
        yaw_des = _clip(_wrap(gh - th_new), -cfg.neck_limit, cfg.neck_limit)
        rate = cfg.neck_rate * dt
        yaw_new = yaw + _clip(yaw_des - yaw, -rate, rate)
        dx, dy = gx - x, gy - y
        dist = math.hypot(dx, dy)
        speed = min(cfg.max_speed, dist / 0.4)
        if dist > 1e-9:
            step = min(dist, speed * dt)
            x, y = x + step * dx / dist, y + step * dy / dist
        return x, y, th_new, yaw_new

    def _arrive(self, t):
        if self.mode == "orient":
            self.t_arrive = t
        self._start("idle", t)

    def _head_error(self, robot):
        """Distance of the head from where the orient's goal puts it, plus its heading error."""
        gx, gy, gh = self.goal
        reach = robot.neck_reach
        hx, hy, hth = robot.head_pose()
        return (math.hypot(gx + reach * math.cos(gh) - hx, gy + reach * math.sin(gh) - hy)
                + 0.3 * abs(_wrap(gh - hth)))

    def _error(self, robot):
        gx, gy, gh = self.goal
        return (math.hypot(gx - robot.x, gy - robot.y) + 0.3 * abs(_wrap(gh - robot.theta))
                + 0.3 * abs(robot.yaw))

    def after_move(self, t, robot):
        """Update the orient / recovery state after the robot moved (or failed to)."""
        cfg = self.cfg
        if not self.history or math.hypot(robot.x - self.history[-1][0],
                                          robot.y - self.history[-1][1]) >= 0.1:
            self.history.append((robot.x, robot.y, robot.theta))
        if self.mode == "idle":
            return
        err = self._error(robot)
        if err < cfg.arrive_tolerance:
            self._arrive(t)
            return
        if self.window is None:
            self.window = (t, err)
        elif t - self.window[0] >= cfg.stall_window:
            stalled = self.window[1] - err < cfg.stall_progress
            self.window = (t, err)
            if stalled or t - self.t_mode > cfg.orient_timeout:
                if err < 0.15:  # close enough: the goal is in contact (or the way out taken)
                    self._arrive(t)
                    return
                if self.mode == "orient" and self._head_error(robot) < 0.05:
                    self._arrive(t)  # the head is in place; only the base's final turn is left
                    return
                if self.mode == "orient" and (self.exploring or t - self.t_touch < 1.0):
                    # an orient that a surface the whiskers touch has stopped (within the last
                    # whisk): the robot is not stuck; the orient ends there, its target inhibited
                    self.counts["blocked_orients"] += 1
                    amount = cfg.ior_contact_target if self.exploring else cfg.ior_target
                    self.ior.deposit(np.asarray(self.target)[None], [2 * amount])
                    self._arrive(t)
                    return
                self.counts["stalls"] += 1
                if self.target is not None:
                    self.ior.deposit(np.asarray(self.target)[None], [2 * cfg.ior_target])
                self.ior.deposit(np.array([[robot.x, robot.y]]), [cfg.ior_target])
                self._recover(t)
