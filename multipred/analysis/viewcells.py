"""A RatSLAM-style view-cell memory that turns representations into re-localisation events.

Each incoming sample is compared with every stored view cell. If the smallest distance is below
``threshold`` a re-localisation event to that nearest cell is recorded and nothing is stored;
otherwise the view is novel and becomes a new cell (its representation, pose and, for a SLAM
back-end, the pose-cell position where it was made). The first sample always becomes cell 0.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipred._validation import check_array, check_positive_float
from multipred.analysis._common import check_poses, check_same_length
from multipred.analysis.rdm import paired_pose_distance

METRICS = ("correlation", "cosine", "euclidean", "precomputed")


@dataclass
class ViewCellEvent:
    """What happened to one observed sample.

    Attributes
    ----------
    sample : int
        Index of the sample in the order observed.
    cell : int
        The cell the sample is associated with: the new cell, or the matched cell.
    is_relocalisation : bool
        True when the sample matched a stored cell (distance below the threshold).
    matched_cell : int
        The matched cell, or -1 when a new cell was made.
    matched_pose : ndarray, shape (3,)
        Pose stored with the matched cell (NaN when a new cell was made).
    distance : float
        Distance to the nearest stored cell (inf for the first sample).
    pose : ndarray, shape (3,)
        The sample's own pose.
    cell_pose_cell : ndarray, shape (3,)
        Pose-cell position stored with :attr:`cell` (NaN when none was given).
    """

    sample: int
    cell: int
    is_relocalisation: bool
    matched_cell: int
    matched_pose: np.ndarray
    distance: float
    pose: np.ndarray
    cell_pose_cell: np.ndarray | None = None


@dataclass
class ViewCellResult:
    """Per-sample outcome of :meth:`ViewCellMemory.run` (or of everything observed so far).

    Attributes
    ----------
    cell, is_relocalisation, matched_cell, distance : ndarray, shape (n,)
        As in :class:`ViewCellEvent`, one entry per sample.
    matched_pose : ndarray, shape (n, 3)
        NaN rows where no re-localisation happened.
    poses : ndarray, shape (n, 3)
        The samples' own poses.
    cell_poses : ndarray, shape (n_cells, 3)
        Pose stored with each cell.
    cell_samples : ndarray, shape (n_cells,)
        Index of the sample that created each cell.
    pose_threshold : float
        Pose distance below which a re-localisation is correct; used by
        :meth:`loop_closure_quality` and :attr:`match_correct`.
    rot_scale : float
        Weight of the rotation term of the pose metric, as above.
    trans_scale : float
        Weight of the translation term of the pose metric, as above.
    """

    cell: np.ndarray
    is_relocalisation: np.ndarray
    matched_cell: np.ndarray
    matched_pose: np.ndarray
    distance: np.ndarray
    poses: np.ndarray
    cell_poses: np.ndarray
    cell_samples: np.ndarray
    pose_threshold: float = 0.2
    rot_scale: float = 0.3
    trans_scale: float = 1.0

    @property
    def n_cells(self) -> int:
        return int(self.cell_samples.shape[0])

    @property
    def relocalisations(self) -> np.ndarray:
        """Indices of the samples that triggered a re-localisation event."""
        return np.flatnonzero(self.is_relocalisation)

    @property
    def match_error(self) -> np.ndarray:
        """Pose distance (unnormalised Eq. 9) between each sample and its matched cell's pose.

        NaN where no re-localisation happened.
        """
        out = np.full(self.cell.shape[0], np.nan)
        idx = self.relocalisations
        if idx.size:
            out[idx] = paired_pose_distance(self.poses[idx], self.matched_pose[idx],
                                            rot_scale=self.rot_scale,
                                            trans_scale=self.trans_scale)
        return out

    def loop_closure_quality(self, pose_threshold: float | None = None) -> float:
        """Fraction of re-localisation events whose matched pose is within ``pose_threshold``.

        NaN when there was no re-localisation event.
        """
        thr = self.pose_threshold if pose_threshold is None else \
            check_positive_float(pose_threshold, "pose_threshold")
        err = self.match_error[self.is_relocalisation]
        return float(np.mean(err < thr)) if err.size else float("nan")

    def cross_set_relocalisations(self, set_starts) -> np.ndarray:
        """Count re-localisations by (set of the sample, set that created the matched cell).

        Parameters
        ----------
        set_starts : sequence of int
            Index of the first sample of each concatenated set (starting with 0).

        Returns
        -------
        ndarray of int, shape (n_sets, n_sets)
            ``C[a, b]`` = events during set a that matched a cell created during set b.
        """
        starts = np.asarray(set_starts)
        n = self.cell.shape[0]
        if not np.issubdtype(starts.dtype, np.integer) or starts.ndim != 1 or starts.size == 0 \
                or starts[0] != 0 or np.any(np.diff(starts) <= 0) or starts[-1] >= n:
            raise ValueError(f"set_starts must be increasing sample indices starting at 0 and "
                             f"below {n}, got {starts.tolist()}")
        idx = self.relocalisations
        src = np.searchsorted(starts, idx, side="right") - 1
        dst = np.searchsorted(starts, self.cell_samples[self.matched_cell[idx]], side="right") - 1
        C = np.zeros((starts.size, starts.size), dtype=np.int64)
        np.add.at(C, (src, dst), 1)
        return C


class ViewCellMemory:
    """RatSLAM-style view-cell memory over representations (or precomputed distances).

    Parameters
    ----------
    threshold : float
        A sample whose distance to its nearest stored cell is strictly below this re-localises
        to that cell; otherwise it becomes a new cell (0: every sample is a new cell).
    metric : {"correlation", "cosine", "euclidean", "precomputed"}
        Distance between a sample and a cell. ``"correlation"`` is the paper's 1 - Pearson.
        With ``"precomputed"`` each observed item is the row of distances from the sample to
        all previously observed samples (e.g. a row of a template matcher's within-set matrix).
    pose_threshold : float
        Pose distance (unnormalised Eq. 9) under which a re-localisation counts as correct, for
        :meth:`ViewCellResult.loop_closure_quality`.
    rot_scale : float
        Weight of the rotation term of the pose metric.
    trans_scale : float
        Weight of the translation term of the pose metric.

    Notes
    -----
    :meth:`observe` (streaming, one sample at a time, as on a robot) and :meth:`run` (a whole
    sequence) execute the same steps and give identical results. The memory holds at most one
    float64 vector per cell: ``O(n_cells d)``; a run over n samples costs ``O(n n_cells d)``.
    In ``"precomputed"`` mode the caller holds the ``O(n^2)`` matrix (float32: 400 MB for
    n = 10 000) and the memory only stores cell indices.
    """

    def __init__(self, threshold: float = 0.3, metric: str = "correlation", *,
                 pose_threshold: float = 0.2, rot_scale: float = 0.3, trans_scale: float = 1.0):
        self.threshold = check_positive_float(threshold, "threshold", allow_zero=True)
        if metric not in METRICS:
            raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
        self.metric = metric
        self.pose_threshold = check_positive_float(pose_threshold, "pose_threshold")
        self.rot_scale = check_positive_float(rot_scale, "rot_scale", allow_zero=True)
        self.trans_scale = check_positive_float(trans_scale, "trans_scale", allow_zero=True)
        self.reset()

    # -- state ---------------------------------------------------------------------------
    def reset(self) -> ViewCellMemory:
        """Forget every cell and every observation."""
        self._cells = np.empty((0, 0))
        self._n_cells = 0
        self._dim = None
        self._cell_poses: list[np.ndarray] = []
        self._cell_pose_cells: list[np.ndarray] = []
        self._cell_samples: list[int] = []
        self._events: list[ViewCellEvent] = []
        return self

    @property
    def n_cells(self) -> int:
        """Number of stored view cells."""
        return self._n_cells

    @property
    def n_observed(self) -> int:
        """Number of samples observed since the last reset."""
        return len(self._events)

    @property
    def cell_poses(self) -> np.ndarray:
        """``(n_cells, 3)`` pose stored with each cell."""
        return np.array(self._cell_poses, dtype=np.float64).reshape(-1, 3)

    @property
    def cell_pose_cells(self) -> np.ndarray:
        """``(n_cells, 3)`` pose-cell position stored with each cell (NaN rows: none given)."""
        return np.array(self._cell_pose_cells, dtype=np.float64).reshape(-1, 3)

    @property
    def cell_samples(self) -> np.ndarray:
        """``(n_cells,)`` index of the sample that created each cell."""
        return np.array(self._cell_samples, dtype=np.int64)

    # -- one step ------------------------------------------------------------------------
    def _prepare(self, x: np.ndarray, t: int) -> np.ndarray:
        if self.metric in ("euclidean", "precomputed"):
            return x
        v = x - x.mean() if self.metric == "correlation" else x
        norm = float(np.sqrt(v @ v))
        if norm <= 1e-12 * max(1.0, float(np.abs(x).max())):
            what = "constant" if self.metric == "correlation" else "all-zero"
            raise ValueError(f"sample {t} is {what}; its {self.metric} distance is undefined")
        return v / norm

    def _distances(self, v: np.ndarray) -> np.ndarray:
        k = self._n_cells
        if self.metric == "precomputed":
            return v[np.asarray(self._cell_samples, dtype=np.int64)]
        C = self._cells[:k]
        if self.metric == "euclidean":
            diff = C - v
            return np.sqrt(np.einsum("ij,ij->i", diff, diff))
        return 1.0 - C @ v

    def _store(self, v: np.ndarray) -> None:
        if self.metric == "precomputed":
            self._n_cells += 1
            return
        if self._n_cells == self._cells.shape[0]:  # grow by doubling
            grown = np.empty((max(16, 2 * self._cells.shape[0]), v.shape[0]))
            if self._n_cells:
                grown[:self._n_cells] = self._cells[:self._n_cells]
            self._cells = grown
        self._cells[self._n_cells] = v
        self._n_cells += 1

    def _check_item(self, x, pose) -> tuple[np.ndarray, np.ndarray]:
        t = len(self._events)
        pose = check_array(pose, f"pose (sample {t})", ndim=1, dtype=np.float64, n_features=3)
        if self.metric == "precomputed":
            x = np.asarray(x, dtype=np.float64)
            if x.ndim != 1 or x.shape[0] < t:
                raise ValueError(f"with metric='precomputed', x (sample {t}) must be a 1-D row "
                                 f"holding the distances to the {t} previously observed "
                                 f"samples, got shape {x.shape}")
            x = x[:t]
            if not np.all(np.isfinite(x)):
                raise ValueError(f"x (sample {t}) contains NaN or infinite distances")
            return x, pose
        x = check_array(x, f"x (sample {t})", ndim=1, dtype=np.float64)
        if self._dim is None:
            self._dim = x.shape[0]
        elif x.shape[0] != self._dim:
            raise ValueError(f"x (sample {t}) has {x.shape[0]} features, the memory holds "
                             f"{self._dim}-d representations")
        return x, pose

    def _observe(self, x: np.ndarray, pose: np.ndarray, pose_cell=None) -> ViewCellEvent:
        t = len(self._events)
        v = self._prepare(x, t)
        if self._n_cells:
            d = self._distances(v)
            j = int(np.argmin(d))
            dist = float(d[j])
        else:
            j, dist = -1, float("inf")
        if j >= 0 and dist < self.threshold:
            ev = ViewCellEvent(t, j, True, j, self._cell_poses[j].copy(), dist, pose.copy(),
                               self._cell_pose_cells[j].copy())
        else:
            self._store(v)
            self._cell_poses.append(pose.copy())
            pc = np.full(3, np.nan) if pose_cell is None else pose_cell.copy()
            self._cell_pose_cells.append(pc)
            self._cell_samples.append(t)
            ev = ViewCellEvent(t, self._n_cells - 1, False, -1, np.full(3, np.nan), dist,
                               pose.copy(), pc.copy())
        self._events.append(ev)
        return ev

    # -- public API ----------------------------------------------------------------------
    def observe(self, x, pose, pose_cell=None) -> ViewCellEvent:
        """Present one sample (streaming use).

        Parameters
        ----------
        x : array_like, shape (d,)
            The sample's representation; with ``metric="precomputed"`` its distances to every
            previously observed sample (length >= the number observed so far; entry j is the
            distance to sample j).
        pose : array_like, shape (3,)
            The sample's pose ``(x, y, theta)``, stored if the sample becomes a cell.
        pose_cell : array_like, shape (3,), optional
            A SLAM back-end's pose-cell position at this sample (cells), stored if the sample
            becomes a cell (:attr:`cell_pose_cells`).

        Returns
        -------
        ViewCellEvent
        """
        x, pose = self._check_item(x, pose)
        if pose_cell is not None:
            pose_cell = check_array(pose_cell, "pose_cell", ndim=1, dtype=np.float64,
                                    n_features=3)
        return self._observe(x, pose, pose_cell)

    def run(self, X, poses, *, reset: bool = True) -> ViewCellResult:
        """Present a whole sequence of samples in order.

        Parameters
        ----------
        X : array_like, shape (n, d) or (n, n)
            Representations in presentation order; with ``metric="precomputed"`` the within-set
            distance matrix (row i, entries j < i are used).
        poses : array_like, shape (n, 3)
        reset : bool
            Start from an empty memory (default); False continues from the current state.

        Returns
        -------
        ViewCellResult
            Covering every sample observed since the last reset.
        """
        X = check_array(X, "X", ndim=2, dtype=np.float64)
        poses = check_poses(poses, "poses")
        check_same_length(X, poses, "X", "poses")
        if reset:
            self.reset()
        if self.metric == "precomputed":
            t0 = len(self._events)
            if X.shape[1] < t0 + X.shape[0] - 1:
                raise ValueError(f"with metric='precomputed', X must have at least "
                                 f"{t0 + X.shape[0] - 1} columns (distances to every earlier "
                                 f"sample), got shape {X.shape}")
        elif self._dim is not None and X.shape[1] != self._dim:
            raise ValueError(f"X has {X.shape[1]} features, the memory holds {self._dim}-d "
                             f"representations")
        else:
            self._dim = X.shape[1]
        for i in range(X.shape[0]):
            self._observe(X[i], poses[i])  # same step as observe(), inputs already checked
        return self.result()

    def result(self) -> ViewCellResult:
        """Everything observed since the last reset, as a :class:`ViewCellResult`."""
        ev = self._events
        n = len(ev)
        return ViewCellResult(
            cell=np.array([e.cell for e in ev], dtype=np.int64),
            is_relocalisation=np.array([e.is_relocalisation for e in ev], dtype=bool),
            matched_cell=np.array([e.matched_cell for e in ev], dtype=np.int64),
            matched_pose=np.array([e.matched_pose for e in ev], dtype=np.float64).reshape(n, 3),
            distance=np.array([e.distance for e in ev], dtype=np.float64),
            poses=np.array([e.pose for e in ev], dtype=np.float64).reshape(n, 3),
            cell_poses=self.cell_poses, cell_samples=self.cell_samples,
            pose_threshold=self.pose_threshold, rot_scale=self.rot_scale,
            trans_scale=self.trans_scale)
