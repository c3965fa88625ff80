"""Stream bookkeeping for a bag import: bounded time buffers, whisk-peak detection, poses.

Everything here keeps a bounded amount of data: a :class:`TimeBuffer` is pruned to a horizon
(the oldest instant a pending sample may still need), so an import's memory does not grow with
the bag's length.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from multipred.data.dataset import wrap_angle

NS = 1_000_000_000


class TimeBuffer:
    """Time-ordered ``(t_ns, value)`` items of one stream, pruned from the old end."""

    def __init__(self):
        self.items: deque = deque()

    def add(self, t: int, value) -> None:
        self.items.append((int(t), value))

    def prune(self, horizon: int) -> None:
        """Drop items older than ``horizon`` but keep the newest one before it (a bracket)."""
        items = self.items
        while len(items) >= 2 and items[1][0] < horizon:
            items.popleft()

    def nearest(self, t: int):
        """``(|offset| ns, value)`` of the item nearest to ``t`` (the later one on a tie), or
        ``None`` when the buffer is empty."""
        best = None
        for ti, v in self.items:
            d = abs(ti - t)
            if best is None or d <= best[0]:
                best = (d, v)
            elif ti > t:
                break
        return best

    def bracket(self, t: int):
        """``(before, after)``: the last item at or before ``t`` and the first at or after it
        (either may be ``None``)."""
        before = after = None
        for item in self.items:
            if item[0] <= t:
                before = item
            if item[0] >= t:
                after = item
                break
        return before, after


def interpolate_pose(t: int, before, after) -> np.ndarray:
    """Pose (x, y, theta) at ``t`` between two ``(t_ns, pose)`` items; theta on the circle."""
    (t0, p0), (t1, p1) = before, after
    if t1 == t0:
        return np.array(p1, dtype=np.float64)
    a = (t - t0) / (t1 - t0)
    xy = p0[:2] + a * (p1[:2] - p0[:2])
    th = p0[2] + a * float(wrap_angle(p1[2] - p0[2]))
    return np.array([xy[0], xy[1], float(wrap_angle(th))])


def yaw_from_quaternion(x: float, y: float, z: float, w: float) -> float:
    """Rotation about z (rad, counter-clockwise, REP 103) of a quaternion."""
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


class PeakDetector:
    """Whisk cycles from the mean protraction angle alone: one peak per cycle, with hysteresis.

    A cycle's peak is the maximum of the mean angle between a rise of ``min_sweep`` above the
    last trough and a fall of ``min_sweep`` below that maximum; it is reported when the fall
    happens (so a recording that stops before a whisk has retracted ends without that whisk).
    """

    def __init__(self, min_sweep: float):
        self.min_sweep = float(min_sweep)
        self.seeking_peak = False
        self.low = np.inf
        self.best = None  # (t, mean, vector)

    @property
    def candidate_time(self):
        """Instant of the running maximum while a peak is sought (buffers must reach it)."""
        return self.best[0] if self.seeking_peak else None

    def feed(self, t: int, vector: np.ndarray):
        """Add one time step's angles; return ``(t, vector)`` of a completed peak or ``None``."""
        m = float(np.mean(vector))
        if not self.seeking_peak:
            self.low = min(self.low, m)
            if m >= self.low + self.min_sweep:
                self.seeking_peak, self.best = True, (t, m, vector)
            return None
        if m > self.best[1]:
            self.best = (t, m, vector)
        elif m <= self.best[1] - self.min_sweep:
            peak = (self.best[0], self.best[2])
            self.seeking_peak, self.low, self.best = False, m, None
            return peak
        return None
