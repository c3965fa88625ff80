"""The paper's data suites, defined in code: layouts, start poses, regions, counts and seeds.

``physical``: the elliptical arena; a training set of 1270 samples gathered in 5 batches of 254
from different starts (training layout), and 4 test sets of 73, each in its own object layout
and from its own start.

``sim``: the four-quadrant arena; 2400 training samples in 4 batches of 600 (one per quadrant)
and 6 test sets of 400, each exploring its own region: sets 2 and 3 share the north-east
quadrant (loop closures between them), sets 5 and 6 share the north-west quadrant, set 5 also
reaches into the northern half of the south-west quadrant explored by set 1, and set 4 keeps to
the south-east quadrant alone.

``trial``: a field trial to map. The ``sim`` arena's training set (as in ``sim``) and ``run``,
one continuous recording of 3000 whisks that laps the arena through its four doorways,
twice anticlockwise (SW, SE, NE, NW) and then once clockwise, so that places are revisited
from other headings, with the wheel odometry of :data:`ROBOTINO_ODOMETRY`. It is the input of
``multipred slam`` and of ``multipred reproduce --suite trial``.

Every batch gets its own simulator seeded from ``(seed, set index, batch index)``, so a suite
regenerates bit-identically on one machine (not across CPUs: docs/simulator.md), and a single
set can be regenerated without the others.
``scale`` multiplies every count (at least one sample per batch).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from multipred._progress import progress as progress_bar
from multipred._validation import check_positive_float
from multipred.data.dataset import Dataset, concatenate
from simulation.arenas import QUADRANTS, get_arena
from simulation.recorder import OdometryConfig, WhiskEyeSim


@dataclass(frozen=True)
class Batch:
    """One recording: ``n`` samples from ``start`` (x, y, theta), optionally in ``region``.

    ``legs``: ``((n_1, region_1, waypoints_1), ...)`` for one continuous recording that, leg
    after leg, drives through the waypoints (none: ``()``) and explores the region (then
    ``n`` is their sum).
    """

    n: int
    start: tuple
    region: tuple | None = None
    legs: tuple | None = None


@dataclass(frozen=True)
class SetSpec:
    """A data set: its arena (name, layout), the batches concatenated into it, and optionally
    the odometry errors of its recordings (:class:`~simulation.recorder.OdometryConfig`)."""

    name: str
    arena: str
    layout: str | None
    batches: tuple
    odometry: OdometryConfig | None = None


#: Wheel odometry of a Robotino-like omnidirectional base (three omni-wheels), per tick.
#: Wheel odometry errors split into systematic ones (wheel radius and wheel-base calibration:
#: the same relative error on every metre and every radian) and random ones (slip, encoder
#: quantisation), the split of Borenstein and Feng's UMBmark (1996); systematic errors
#: dominate on a flat indoor floor. The values are those typical of an uncalibrated
#: indoor base, not a measured Robotino calibration: 2 % over-read distance, 3 % under-read
#: rotation (omni-wheel rollers slip most when the base turns), 2 % random error per tick on
#: both, and a constant heading drift of 0.0005 rad/s standard deviation (about 1.7 degrees per
#: minute, a small gyro-free bias). ``docs/slam.md`` states what the trial's odometry-only ATE
#: comes to with them.
ROBOTINO_ODOMETRY = OdometryConfig(translation_noise=0.02, rotation_noise=0.02,
                                   drift_rate=0.0005, translation_scale=0.02,
                                   rotation_scale=-0.03)

#: the trial run's legs: explore a quadrant's open middle, then drive through the doorway to
#: the next one (waypoints about 0.5 m either side of the doorway's centre, where the robot fits
#: at every heading) and explore there
_TRIAL_STOPS = {"SW": (-4.5, -0.5, -2.8, -0.2), "SE": (0.5, 4.5, -2.8, -0.2),
                "NE": (0.5, 4.5, 0.2, 2.8), "NW": (-4.5, -0.5, 0.2, 2.8)}
_TRIAL_DOORS = {("SW", "SE"): ((-0.6, -1.55), (0.6, -1.55)),
                ("SE", "NE"): ((2.55, -0.6), (2.55, 0.6)),
                ("NE", "NW"): ((0.6, 1.55), (-0.6, 1.55)),
                ("NW", "SW"): ((-2.55, 0.6), (-2.4, -0.5))}


def _trial_legs(n_explore=180, n_transit=70):
    """Two anticlockwise laps then one clockwise: 12 explorations and 12 transits."""
    route = ["SW", "SE", "NE", "NW"] * 2 + ["SW", "NW", "NE", "SE"]
    legs = []
    for i, q in enumerate(route):
        nxt = route[i + 1] if i + 1 < len(route) else "SW"
        door = _TRIAL_DOORS.get((q, nxt)) or _TRIAL_DOORS[(nxt, q)][::-1]
        legs += [(n_explore, _TRIAL_STOPS[q], ()), (n_transit, _TRIAL_STOPS[nxt], door)]
    return tuple(legs)


_TRIAL_LEGS = _trial_legs()


_Q = QUADRANTS
SUITES: dict[str, tuple[SetSpec, ...]] = {
    "physical": (
        SetSpec("train", "physical", "train", (
            Batch(254, (-2.0, -0.1, 0.0)), Batch(254, (1.8, 0.0, np.pi)),
            Batch(254, (-0.2, -1.05, np.pi / 2)), Batch(254, (-0.8, 0.95, -np.pi / 2)),
            Batch(254, (0.4, 0.25, -2.5)))),
        SetSpec("test1", "physical", "test1", (Batch(73, (-1.9, 0.4, 0.0)),)),
        SetSpec("test2", "physical", "test2", (Batch(73, (1.9, 0.2, np.pi)),)),
        SetSpec("test3", "physical", "test3", (Batch(73, (0.2, -0.9, 1.2)),)),
        SetSpec("test4", "physical", "test4", (Batch(73, (-0.3, 1.0, -1.2)),)),
    ),
    "sim": (
        SetSpec("train", "sim", None, (
            Batch(600, (-2.2, -2.4, 0.4), _Q["SW"]), Batch(600, (2.4, -2.4, 2.4), _Q["SE"]),
            Batch(600, (-3.0, 2.5, -0.4), _Q["NW"]), Batch(600, (2.8, 0.5, 1.2), _Q["NE"]))),
        SetSpec("test1", "sim", None, (Batch(400, (-3.0, -2.5, 0.3), _Q["SW"]),)),
        SetSpec("test2", "sim", None, (Batch(400, (0.7, 0.7, 0.5), _Q["NE"]),)),
        SetSpec("test3", "sim", None, (Batch(400, (4.2, 2.4, -2.6), _Q["NE"]),)),
        SetSpec("test4", "sim", None, (Batch(400, (4.3, -1.5, 2.8), _Q["SE"]),)),
        SetSpec("test5", "sim", None, (Batch(400, (-2.0, -0.6, 2.0), (-5.0, 0.0, -1.5, 3.0)),)),
        SetSpec("test6", "sim", None, (Batch(400, (-0.8, 2.5, 3.0), _Q["NW"]),)),
    ),
}
SUITES["trial"] = (
    SUITES["sim"][0],
    SetSpec("run", "sim", None, (Batch(sum(leg[0] for leg in _TRIAL_LEGS), (-2.2, -2.4, 0.4),
                                       legs=_TRIAL_LEGS),), odometry=ROBOTINO_ODOMETRY),
)


def suite_names() -> list[str]:
    return sorted(SUITES)


def batch_seed(seed: int, set_index: int, batch_index: int) -> int:
    """The simulator seed of one batch, derived from the suite seed."""
    state = np.random.SeedSequence([int(seed), int(set_index), int(batch_index)]).generate_state(1)
    return int(state[0] & 0x7FFFFFFF)


def scaled(n: int, scale: float) -> int:
    return max(1, round(n * scale))


def _batch_size(b: Batch, scale: float) -> int:
    if b.legs is None:
        return scaled(b.n, scale)
    return sum(scaled(leg[0], scale) for leg in b.legs)


def suite_sizes(suite: str, scale: float = 1.0) -> dict[str, int]:
    """``{set name: number of samples}`` for ``suite`` at ``scale``."""
    return {s.name: sum(_batch_size(b, scale) for b in s.batches) for s in _specs(suite)}


def _specs(suite):
    if suite not in SUITES:
        raise ValueError(f"suite must be one of {suite_names()}, got {suite!r}")
    return SUITES[suite]


def generate_set(suite: str, name: str, *, seed: int = 0, scale: float = 1.0,
                 progress=False, **sim_kwargs) -> Dataset:
    """Generate one set of a suite (``generate_set("sim", "test2")``)."""
    specs = _specs(suite)
    names = [s.name for s in specs]
    if name not in names:
        raise ValueError(f"suite {suite!r} has sets {names}, got {name!r}")
    index = names.index(name)
    spec = specs[index]
    arena = get_arena(spec.arena, spec.layout)
    parts = []
    if spec.odometry is not None:
        sim_kwargs = {"odometry": spec.odometry} | dict(sim_kwargs)
    for b, batch in enumerate(spec.batches):
        bseed = batch_seed(seed, index, b)
        schedule = None
        if batch.legs is not None:
            firsts = np.cumsum([0] + [scaled(leg[0], scale) for leg in batch.legs])[:-1]
            schedule = [(int(f), leg[1], leg[2]) for f, leg in zip(firsts, batch.legs)]
        with WhiskEyeSim(arena, seed=bseed, **sim_kwargs) as sim:
            parts.append(sim.record(_batch_size(batch, scale), batch.start, region=batch.region,
                                    progress=progress, region_schedule=schedule,
                                    meta={"suite": suite, "set": name, "seed": bseed}))
    first = parts[0].meta
    meta = {k: v for k, v in first.items() if k not in ("start_pose", "region", "behaviour",
                                                         "n_samples", "seed")}
    meta.update(suite=suite, set=name, seed=int(seed), scale=float(scale),
                n_samples=sum(len(p) for p in parts),
                batches=[{k: p.meta[k] for k in ("seed", "start_pose", "region", "n_samples",
                                                 "behaviour")} for p in parts])
    return concatenate(parts, meta=meta)


def odometry_ate(ds: Dataset) -> dict:
    """Odometry-only trajectory error of one continuous recording against its base poses.

    Returns ``{"ate_rmse": m (after a rigid SE(2) alignment), "final_error": m (as recorded,
    no alignment), "path_length": m}``.
    """
    from multipred.analysis.trajectory import ate_errors, ate_rmse

    if ds.odometry is None or ds.base_poses is None:
        raise ValueError("the Dataset holds no odometry or base poses")
    steps = np.diff(ds.base_poses[:, :2], axis=0)
    return {"ate_rmse": ate_rmse(ds.odometry, ds.base_poses),
            "final_error": float(ate_errors(ds.odometry, ds.base_poses, align=False)[-1]),
            "path_length": float(np.hypot(steps[:, 0], steps[:, 1]).sum())}


def generate_suite(suite: str = "sim", seed: int = 0, scale: float = 1.0, progress=True, *,
                   sets=None, **sim_kwargs) -> dict[str, Dataset]:
    """Generate a whole data suite: ``{"train": Dataset, "test1": Dataset, ...}``.

    Parameters
    ----------
    suite : {"sim", "physical", "trial"}
    seed : int
        Suite seed; the same seed regenerates the same bytes.
    scale : float
        Multiplies every sample count (e.g. 0.05 for a quick run).
    progress : bool
        Show one progress bar over all samples.
    sets : list of str, optional
        Generate only these sets.
    **sim_kwargs
        Passed to :class:`~simulation.recorder.WhiskEyeSim` (e.g. ``cameras=``).
    """
    specs = _specs(suite)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    scale = check_positive_float(scale, "scale")
    wanted = [s.name for s in specs] if sets is None else list(sets)
    sizes = suite_sizes(suite, scale)
    unknown = [n for n in wanted if n not in sizes]
    if unknown:
        raise ValueError(f"suite {suite!r} has sets {list(sizes)}, got unknown {unknown}")
    bar = progress_bar(total=sum(sizes[n] for n in wanted), enable=bool(progress),
                       desc=f"simulate {suite}", unit="sample")
    try:
        return {name: generate_set(suite, name, seed=seed, scale=scale, progress=bar,
                                   **sim_kwargs) for name in wanted}
    finally:
        bar.close()
