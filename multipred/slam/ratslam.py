"""``RatSLAM``: view cells, pose cells and an experience map over representations and odometry."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipred._validation import check_array, check_positive_float, check_positive_int
from multipred.analysis.viewcells import ViewCellMemory
from multipred.slam.experience import ExperienceMap
from multipred.slam.posecells import PoseCells
from multipred.slam.se2 import between, compose, wrap


@dataclass
class SLAMStep:
    """What one :meth:`RatSLAM.step` gives.

    Attributes
    ----------
    pose : ndarray, shape (3,)
        The online map-frame estimate (x, y in m, theta in rad): the current experience's pose
        plus the odometry since the robot entered it.
    is_loop_closure : bool
        This step moved the robot from its experience to an existing one (linking the two
        unless already linked).
    experience : int
        Id of the current experience (node of the map).
    view_cell : int
        Id of this step's view cell (new or matched).
    new_view_cell : bool
        The view cell was made at this step.
    pose_cell : ndarray, shape (3,)
        Decoded pose-cell peak (cells).
    injected : float
        Energy the view cell injected into the pose cells (0 when none).
    relative_heading : float
        Heading (rad) of this view relative to the matched view cell's, as given to
        :meth:`RatSLAM.step` (0 when none was given or no cell matched).
    """

    pose: np.ndarray
    is_loop_closure: bool
    experience: int
    view_cell: int
    new_view_cell: bool
    pose_cell: np.ndarray
    injected: float
    relative_heading: float = 0.0


class RatSLAM:
    """A RatSLAM back-end (Milford et al. 2004; OpenRatSLAM, Ball et al. 2013) over any views.

    Every setting is a keyword; defaults follow OpenRatSLAM's code except the cell size, which
    suits arenas of a few metres (see ``docs/slam.md``).

    Parameters
    ----------
    view_threshold : float
        View-cell novelty threshold on the distance ``view_metric`` (a representation closer
        than this to a stored view re-activates it; 0: every step makes a new view cell).
    view_metric : {"correlation", "cosine", "euclidean", "precomputed"}
        Distance between representations (:class:`~multipred.analysis.ViewCellMemory`); with
        ``"precomputed"`` each ``z`` is the row of distances from this step's view to every
        earlier step's (e.g. template matching).
    shape : (int, int, int)
        Pose cells in x, y, theta (21, 21, 36).
    cell_size : float
        Metres per pose cell in x and y (0.25 m: 21 cells span 5.25 m).
    excitation_width, excitation_variance, inhibition_width, inhibition_variance : int, float
        Attractor kernels in cells (7 wide, variance 1; 5 wide, variance 2).
    global_inhibition : float
        Subtracted from every cell after local inhibition (0.00002).
    decode_radius : int
        Window half-width (cells) of the population-vector decoding (3).
    inject_energy : float
        View-cell injection strength (0.15); the energy is
        ``inject_energy * (30 - exp(1.2 * decay)) / 30``.
    active_decay : float
        Added to a view cell's decay each time it is active again (1.0); also the floor.
    decay_restore : float
        Every view cell's decay falls by this per step (0.05).
    inject_skip_newest : int
        The newest view cells that do not inject (10).
    experience_threshold : float
        Pose-cell distance (cells, wrapped Euclidean over x, y, theta) beyond which a new
        experience is made or an existing one matched (2.0).
    correction : float
        Relaxation correction per loop (0.5).
    relax_loops : int
        Relaxation loops per step once the map holds a closure (20).
    backend : {"auto", "numpy", "numba"}
        Pose-cell update: Numba kernels or the NumPy twin (``"auto"``: Numba when usable).

    Examples
    --------
    >>> slam = RatSLAM(view_threshold=0.1)                       # doctest: +SKIP
    >>> for z, odo in zip(representations, dataset.odometry):    # doctest: +SKIP
    ...     r = slam.step(z, odo)
    >>> slam.trajectory()                                        # doctest: +SKIP
    """

    def __init__(self, view_threshold=0.1, *, view_metric="correlation", shape=(21, 21, 36),
                 cell_size=0.25, excitation_width=7, excitation_variance=1.0,
                 inhibition_width=5, inhibition_variance=2.0, global_inhibition=0.00002,
                 decode_radius=3, inject_energy=0.15, active_decay=1.0, decay_restore=0.05,
                 inject_skip_newest=10, experience_threshold=2.0, correction=0.5,
                 relax_loops=20, backend="auto"):
        self.views = ViewCellMemory(threshold=view_threshold, metric=view_metric)
        self.view_threshold = self.views.threshold
        self.view_metric = view_metric
        self.pose_cells = PoseCells(shape, cell_size, excitation_width=excitation_width,
                                    excitation_variance=excitation_variance,
                                    inhibition_width=inhibition_width,
                                    inhibition_variance=inhibition_variance,
                                    global_inhibition=global_inhibition,
                                    decode_radius=decode_radius, backend=backend)
        self.inject_energy = check_positive_float(inject_energy, "inject_energy",
                                                  allow_zero=True)
        self.active_decay = check_positive_float(active_decay, "active_decay")
        self.decay_restore = check_positive_float(decay_restore, "decay_restore",
                                                  allow_zero=True)
        self.inject_skip_newest = check_positive_int(inject_skip_newest, "inject_skip_newest",
                                                     minimum=0)
        self.experience_threshold = check_positive_float(experience_threshold,
                                                         "experience_threshold")
        self.map = ExperienceMap(correction=correction,
                                 loops=check_positive_int(relax_loops, "relax_loops", minimum=0))
        self.reset()

    @property
    def backend(self) -> str:
        return self.pose_cells.backend

    def settings(self) -> dict:
        """Every setting as a JSON-able dict (the keywords of :class:`RatSLAM`)."""
        pc = self.pose_cells
        return {"view_threshold": self.view_threshold, "view_metric": self.view_metric,
                "shape": list(pc.shape), "cell_size": pc.cell_size,
                "excitation_width": pc.excitation_width,
                "excitation_variance": pc.excitation_variance,
                "inhibition_width": pc.inhibition_width,
                "inhibition_variance": pc.inhibition_variance,
                "global_inhibition": pc.global_inhibition, "decode_radius": pc.decode_radius,
                "inject_energy": self.inject_energy, "active_decay": self.active_decay,
                "decay_restore": self.decay_restore,
                "inject_skip_newest": self.inject_skip_newest,
                "experience_threshold": self.experience_threshold,
                "correction": self.map.correction, "relax_loops": self.map.loops}

    # ------------------------------------------------------------------ state
    def reset(self):
        """Forget everything: view cells, pose-cell activity, the map and the trajectory."""
        self.views.reset()
        self.pose_cells.reset()
        self.map.reset()
        self._decay = np.zeros(0)
        self._odo = None           # the last odometry pose
        self._entry = None         # odometry pose when the current experience was entered
        self._offset = np.zeros(3)  # the robot's pose in the current experience's frame then
        self._current = -1
        self._node_step_entry = 0
        self._node_of_step: list[int] = []
        self._motion_of_step: list[np.ndarray] = []
        self._closures: list[bool] = []
        self.n_steps = 0
        return self

    # ------------------------------------------------------------------ one step
    def _check_odometry(self, odometry):
        if odometry is None:
            raise ValueError(f"odometry is required at every step (step {self.n_steps}): the "
                             "robot's cumulative odometry pose (x, y, theta)")
        return check_array(odometry, f"odometry (step {self.n_steps})", ndim=1,
                           dtype=np.float64, n_features=3)

    def _check_relative_heading(self, relative_heading):
        if relative_heading is None:
            return None
        t = self.n_steps
        r = np.asarray(relative_heading, dtype=np.float64)
        if r.ndim != 1 or r.shape[0] < t:
            raise ValueError(f"relative_heading (step {t}) must be a 1-D row holding the "
                             f"heading relative to each of the {t} earlier steps' views, got "
                             f"shape {r.shape}")
        if not np.all(np.isfinite(r[:t])):
            raise ValueError(f"relative_heading (step {t}) contains NaN or infinite values")
        return r[:t]

    def step(self, z, odometry, relative_heading=None) -> SLAMStep:
        """Process one sample.

        Parameters
        ----------
        z : array_like, shape (d,)
            The sample's representation (the same d at every step).
        odometry : array_like, shape (3,)
            The robot's cumulative odometry pose (x, y in m, theta in rad), as
            ``Dataset.odometry``.
        relative_heading : array_like, shape (>= t,), optional
            For front ends that measure it (RatSLAM's image templates by their best
            horizontal shift; an oracle by the true headings): entry ``j`` is this view's
            heading minus step ``j``'s view's heading (rad). When a view cell is re-activated,
            the entry of the step that made it (OpenRatSLAM's ``vt_rad``) turns the energy's
            injection to that many theta layers further, and a loop closure places the robot
            at the matched experience's pose turned by it. Without it (representations that
            carry no heading, as MultiPredNet's) the robot takes the experience's heading.

        Returns
        -------
        SLAMStep
        """
        odo = self._check_odometry(odometry)
        rel_row = self._check_relative_heading(relative_heading)
        t = self.n_steps
        pc = self.pose_cells
        move = np.zeros(3) if self._odo is None else between(self._odo, odo)
        ev = self.views.observe(z, odo, pose_cell=pc.peak)
        vc = ev.cell
        energy = 0.0
        rel = 0.0
        if ev.is_relocalisation:
            if rel_row is not None:
                rel = float(wrap(rel_row[self.views._cell_samples[vc]]))
            self._decay[vc] += self.active_decay
            if vc < self.views.n_cells - self.inject_skip_newest:
                energy = self.inject_energy * (30.0 - np.exp(1.2 * self._decay[vc])) / 30.0
                if energy > 0:
                    at = ev.cell_pose_cell.copy()
                    at[2] += rel / pc.layer_size
                    pc.inject(at, energy)
                else:
                    energy = 0.0
        else:
            self._decay = np.append(self._decay, self.active_decay)
        self._decay = np.maximum(self._decay - self.decay_restore, self.active_decay)
        peak = pc.step(move[0], move[1], move[2]).copy()
        closure = self._experience(t, odo, vc, peak, rel)
        if self.map.n_closures:
            self.map.relax()
        self._odo = odo
        motion = compose(self._offset, between(self._entry, odo))
        self._node_of_step.append(self._current)
        self._motion_of_step.append(motion)
        self._closures.append(closure)
        self.n_steps += 1
        return SLAMStep(pose=self.map.pose_at(self._current, motion), is_loop_closure=closure,
                        experience=self._current, view_cell=int(vc),
                        new_view_cell=not ev.is_relocalisation, pose_cell=peak,
                        injected=float(energy), relative_heading=rel)

    def _experience(self, t, odo, vc, peak, rel) -> bool:
        """New experience, closure to an existing one, or stay; returns the closure flag."""
        m = self.map
        if self._current < 0:          # the first step: the map frame is the odometry's
            self._switch(m.add_node(odo, vc, peak, t), odo, t)
            return False
        cur = self._current
        if vc == m._view[cur] and \
                self.pose_cells.distance(peak, m._pc[cur]) <= self.experience_threshold:
            return False
        motion = compose(self._offset, between(self._entry, odo))   # robot in cur's frame
        steps = t - int(self._node_step_entry)
        same = np.flatnonzero(m._view[:m.n_nodes] == vc)
        if same.size:
            d = self.pose_cells.distance(peak, m._pc[same])
            j = int(np.argmin(d))
            if d[j] <= self.experience_threshold and same[j] != cur:
                target = int(same[j])
                # the robot stands at the target turned by rel: the link lands on the target
                offset = np.array([0.0, 0.0, rel])
                m.add_link(cur, target, compose(motion, between(offset, np.zeros(3))), steps,
                           closure=True)
                self._switch(target, odo, t, offset)
                return True
        new = m.add_node(compose(m._poses[cur], motion), vc, peak, t)
        m.add_link(cur, new, motion, steps)
        self._switch(new, odo, t)
        return False

    def _switch(self, node, odo, t, offset=None):
        self._current = node
        self._entry = odo
        self._offset = np.zeros(3) if offset is None else offset
        self._node_step_entry = t

    # ------------------------------------------------------------------ results
    def trajectory(self) -> np.ndarray:
        """``(n_steps, 3)``: every step's pose in the map as it stands now (its experience's
        relaxed pose plus the odometry since the robot entered it)."""
        if not self._node_of_step:
            return np.empty((0, 3))
        nodes = np.asarray(self._node_of_step, dtype=np.int64)
        return compose(self.map._poses[nodes], np.asarray(self._motion_of_step))

    @property
    def loop_closures(self) -> np.ndarray:
        """``(n_steps,)`` bool: the steps that closed a loop."""
        return np.asarray(self._closures, dtype=bool)

    @property
    def experiences(self) -> np.ndarray:
        """``(n_steps,)`` the experience of each step."""
        return np.asarray(self._node_of_step, dtype=np.int64)
