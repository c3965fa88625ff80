"""RatSLAM's experience map: a graph of experiences linked by odometry, relaxed after closures."""

from __future__ import annotations

import numpy as np

from multipred._validation import check_positive_float, check_positive_int
from multipred.slam.se2 import compose, wrap


class ExperienceMap:
    """Nodes (map pose, view cell, pose-cell position, creating step) and odometry links.

    Parameters
    ----------
    correction : float
        Fraction of a link's disagreement removed per relaxation loop (OpenRatSLAM: 0.5).
    loops : int
        Relaxation loops per step once the map holds a loop closure (OpenRatSLAM's code 10,
        its shipped configurations 20 to 100).

    Notes
    -----
    A link from node ``f`` to ``t`` stores the odometry between them as OpenRatSLAM does:
    distance ``d``, heading of the displacement relative to ``f``'s facing, and relative
    facing. One relaxation loop computes, for every link at once, the predicted pose of ``t``
    (``f + d (cos, sin)(theta_f + heading)``, ``theta_f + facing``) and its disagreement with
    ``t``; ``f`` moves by ``+correction`` and ``t`` by ``-correction`` times the disagreement
    (angles likewise, wrapped). Where OpenRatSLAM walks the links one after another, here every
    link's correction is computed from the same poses and a node's corrections are averaged
    over its links (a damped Jacobi sweep: a node with many links does not overshoot, and the
    loop is a few vector operations, affordable in NumPy at thousands of links).
    """

    def __init__(self, correction=0.5, loops=20):
        self.correction = check_positive_float(correction, "correction")
        if self.correction > 1.0:
            raise ValueError(f"correction must be in (0, 1], got {correction!r}")
        self.loops = check_positive_int(loops, "loops", minimum=0)
        self.reset()

    def reset(self):
        """Forget every node and link."""
        self._poses = np.empty((16, 3))
        self._pc = np.empty((16, 3))
        self._view = np.empty(16, np.int64)
        self._step = np.empty(16, np.int64)
        self.n_nodes = 0
        self._links: list[tuple] = []
        self._link_closure: list[bool] = []
        self._link_set: set[tuple[int, int]] = set()
        self._arrays = None
        self.n_closures = 0
        return self

    # ------------------------------------------------------------------ views of the state
    @property
    def poses(self) -> np.ndarray:
        """``(n_nodes, 3)`` map poses (x, y in m, theta in rad) as they stand now."""
        return self._poses[:self.n_nodes].copy()

    @property
    def view_cells(self) -> np.ndarray:
        return self._view[:self.n_nodes].copy()

    @property
    def pose_cells(self) -> np.ndarray:
        """``(n_nodes, 3)`` pose-cell position (cells) of each node."""
        return self._pc[:self.n_nodes].copy()

    @property
    def steps(self) -> np.ndarray:
        """``(n_nodes,)`` the step that created each node."""
        return self._step[:self.n_nodes].copy()

    @property
    def links(self) -> np.ndarray:
        """``(n_links, 6)``: from, to, distance (m), heading, facing (rad), steps between."""
        return np.array(self._links, dtype=np.float64).reshape(-1, 6)

    @property
    def link_closures(self) -> np.ndarray:
        """``(n_links,)`` bool: the links made by a loop closure."""
        return np.asarray(self._link_closure, dtype=bool)

    # ------------------------------------------------------------------ growth
    def add_node(self, pose, view_cell, pose_cell, step) -> int:
        """Append a node; returns its id."""
        if self.n_nodes == self._poses.shape[0]:
            grow = 2 * self._poses.shape[0]
            for name in ("_poses", "_pc", "_view", "_step"):
                old = getattr(self, name)
                new = np.empty((grow,) + old.shape[1:], old.dtype)
                new[:self.n_nodes] = old[:self.n_nodes]
                setattr(self, name, new)
        i = self.n_nodes
        self._poses[i] = pose
        self._pc[i] = pose_cell
        self._view[i] = view_cell
        self._step[i] = step
        self.n_nodes += 1
        return i

    def add_link(self, f, t, motion, steps, closure=False) -> bool:
        """Link ``f -> t`` with the odometry ``motion`` (x, y, theta in ``f``'s frame).

        Returns False (and adds nothing) when the two nodes are already linked.
        """
        if (f, t) in self._link_set or (t, f) in self._link_set:
            return False
        d = float(np.hypot(motion[0], motion[1]))
        heading = float(np.arctan2(motion[1], motion[0])) if d > 0 else 0.0
        self._links.append((f, t, d, heading, float(motion[2]), steps))
        self._link_closure.append(bool(closure))
        self._link_set.add((f, t))
        self._arrays = None
        if closure:
            self.n_closures += 1
        return True

    # ------------------------------------------------------------------ relaxation
    def _link_arrays(self):
        if self._arrays is None:
            L = self.links
            f, t = L[:, 0].astype(np.int64), L[:, 1].astype(np.int64)
            deg = np.bincount(np.concatenate([f, t]), minlength=self.n_nodes).astype(np.float64)
            self._arrays = (f, t, L[:, 2], L[:, 3], L[:, 4], np.maximum(deg, 1.0))
        return self._arrays

    def relax(self, loops=None) -> float:
        """Run ``loops`` relaxation loops (default :attr:`loops`); returns the last mean
        position disagreement (m) over the links, before its correction."""
        loops = self.loops if loops is None else check_positive_int(loops, "loops", minimum=0)
        if not self._links or loops == 0:
            return 0.0
        f, t, d, heading, facing, deg = self._link_arrays()
        n = self.n_nodes
        P = self._poses[:n]
        ends = np.concatenate([f, t])
        scale = self.correction / deg
        resid = 0.0
        for _ in range(loops):
            pf, pt = P[f], P[t]
            ang = pf[:, 2] + heading
            ex = pt[:, 0] - (pf[:, 0] + d * np.cos(ang))
            ey = pt[:, 1] - (pf[:, 1] + d * np.sin(ang))
            eth = wrap(pf[:, 2] + facing - pt[:, 2])
            resid = float(np.mean(np.hypot(ex, ey)))
            P[:, 0] += np.bincount(ends, np.concatenate([ex, -ex]), n) * scale
            P[:, 1] += np.bincount(ends, np.concatenate([ey, -ey]), n) * scale
            P[:, 2] = wrap(P[:, 2] + np.bincount(ends, np.concatenate([-eth, eth]), n) * scale)
        return resid

    def pose_at(self, node, motion) -> np.ndarray:
        """The map pose ``motion`` (in ``node``'s frame) away from ``node``."""
        return compose(self._poses[node], motion)
