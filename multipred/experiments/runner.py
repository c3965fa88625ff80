"""``multipred reproduce``: the paper's experiments as a graph of resumable, hash-keyed stages.

:func:`reproduce` is a short walk: build the graph (:mod:`multipred.experiments.stages`, one
complete run per seed), run it (in this process, or on Dask with ``workers`` / ``scheduler``),
then write each seed's report and, for several seeds, the report over all of them
(:mod:`multipred.experiments.seeds`). Stage artefacts live in ``<run>/stages/<stage>-<key>/``;
see :mod:`multipred.experiments.cache` for how keys, locks and checksums make a run resumable.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from dataclasses import dataclass
from pathlib import Path

from multipred.experiments.graph import run_serial
from multipred.experiments.models import MODEL_NAMES
from multipred.experiments.profiles import SUITES, Profile, get_profile
from multipred.experiments.stages import (
    files_digest,  # noqa: F401  (re-exported: the runner's helpers before the graph existed)
    load_sets,
    model_metrics,
    seed_graph,
    test_names_of,
)

log = logging.getLogger(__name__)


@dataclass
class RunResult:
    """Where a reproduction wrote its report, its metrics and how long each stage took.

    For several seeds ``metrics`` is the report over all of them (``"per_seed"`` holds each
    seed's metrics) and ``stages`` maps ``"seed-<S>/<stage>"`` to the stage times.
    """

    out: Path
    report: Path
    metrics: dict
    stages: dict


def _check_seeds(seed, seeds) -> list:
    if seeds is None:
        seeds = [seed]
    seeds = list(seeds)
    if not seeds:
        raise ValueError("seeds must name at least one seed, got none")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise ValueError(f"seeds must be non-negative integers, got {s!r}")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be distinct, got {seeds}")
    return seeds


def prepare_threads(models) -> None:
    """Set the process-wide floating-point mode the run's models need, before any thread pool.

    With a JMVAE in the run, flush-to-zero is switched on now
    (:func:`multipred.baselines.jmvae.flush_subnormals`), so that the thread pools started later
    (Numba's, which torch shares, and torch's own) all inherit it; set only when the first JMVAE
    stage ran, after a MultiPredNet stage had started the shared pool, it reached the main
    thread alone. Values below 1.2e-38 then count as zero for every stage of the process.
    """
    if any(m.startswith("jmvae") for m in models):
        from multipred.baselines.jmvae import flush_subnormals

        flush_subnormals()


def reproduce(suite: str = "sim", profile: str | Profile = "quick", out="runs/quick", *,
              seed: int = 0, seeds=None, data: str | Path | None = None, models=None,
              scale: float | None = None, epochs: int | None = None,
              quiet: bool = False, command: str | None = None, workers: int | None = None,
              scheduler: str | None = None, rows=None, modalities=None) -> RunResult:
    """Run the paper's experiments end to end and write ``out/report.md``.

    Parameters
    ----------
    suite : {"sim", "physical", "trial"}
        Which data suite to generate (ignored when ``data`` is given, except for the
        suite-specific analyses: view cells and ROC need the ``sim`` suite's six test sets).
        ``"trial"`` runs the SLAM comparison instead (:mod:`multipred.experiments.trial`).
    profile : {"quick", "paper"} or Profile
    out : path
        Output folder; stage artefacts go to ``out/stages`` (one seed) or
        ``out/seed-<S>/stages`` (several seeds, each ``out/seed-<S>`` a complete run).
    seed : int
        Seed of data generation and of every model (when ``seeds`` is not given).
    seeds : sequence of int, optional
        Several complete runs, one per seed; ``out/report.md`` and ``out/metrics.json`` then
        summarise them (mean, sd and 95 % interval over seeds; each claim judged in every seed).
        One seed is the same run as ``seed=``.
    data : path, optional
        Folder of existing data sets (``train.npz``, ``test1.npz``, ... or the authors' .mat
        layout) to use instead of simulating (every seed then shares the data; model seeds
        still follow the seed).
    models : list of str, optional
        Subset of the models to run (default: all of the profile's).
    scale, epochs : optional
        Override the profile's data scale and the training epochs of every model.
    quiet : bool
        No progress bars and no per-stage lines.
    command : str, optional
        The command line that started the run, recorded in the report (``multipred
        reproduce`` passes its own).
    workers : int, optional
        Run the stages on a Dask ``LocalCluster`` of this many processes (needs the ``dask``
        extra); independent stages (seeds x models) run at the same time.
    rows : list of str, optional
        With ``suite="trial"``: only these comparison rows (default: all).
    scheduler : str, optional
        Address of an existing Dask scheduler (``tcp://HOST:PORT``) to run the stages on; its
        workers need multipred installed and ``out`` on a shared filesystem.
    modalities : sequence of str, optional
        The senses the models use (:mod:`multipred.data.modalities`), with the registry's layer
        sizes; by default the profile's, the paper's ``visual`` and ``tactile``.
    """
    if suite not in SUITES:
        raise ValueError(f"unknown suite {suite!r}; choose one of {list(SUITES)}")
    if workers is not None and scheduler is not None:
        raise ValueError("give workers or scheduler, not both")
    seeds = _check_seeds(seed, seeds)
    prof = get_profile(profile) if isinstance(profile, str) else profile
    prof = prof.with_overrides(scale=scale, epochs=epochs)
    if modalities is not None:
        from dataclasses import replace

        from multipred.data.modalities import check_modalities, layer_sizes

        prof = replace(prof, modalities=layer_sizes(check_modalities(modalities), prof.modalities))
    models = list(prof.models if models is None else models)
    for m in models:
        if m not in MODEL_NAMES:
            raise ValueError(f"unknown model {m!r}; choose from {list(MODEL_NAMES)}")
    if data is not None:
        data = Path(data)
        if not data.is_dir():
            raise FileNotFoundError(f"--data {data}: no such folder")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    from multipred._version import code_commit
    code_commit()  # read now: the report names the code this process imported, not a later one
    say = (lambda s: None) if quiet else (lambda s: print(s, flush=True))
    t_start = time.perf_counter()
    single = len(seeds) == 1
    folders = {s: out if single else out / f"seed-{s}" for s in seeds}

    if suite == "trial":
        from multipred.experiments.trial import reproduce_trial

        return reproduce_trial(out, prof, seeds, models, data=data, quiet=quiet,
                               command=command, workers=workers, scheduler=scheduler,
                               t_start=t_start, rows=rows)
    graph = []
    for s in seeds:
        # absolute paths: a worker of an existing cluster may start in another folder
        graph += seed_graph(suite=suite, profile=prof, seed=s, models=models,
                            root=(folders[s] / "stages").resolve(),
                            data_dir=None if data is None else data.resolve(),
                            prefix="" if single else f"seed-{s}/", progress=not quiet)
    if workers is None and scheduler is None:
        prepare_threads(models)
        results = run_serial(graph, log=say)
    else:
        from multipred.experiments.dask_engine import run_dask

        results = run_dask(graph, workers=workers, scheduler=scheduler, log=say)

    per_seed = {}
    for s in seeds:
        prefix = "" if single else f"seed-{s}/"
        mine = {sid[len(prefix):]: r for sid, r in results.items() if sid.startswith(prefix)}
        per_seed[s] = _write_seed_report(folders[s], mine, suite=suite, profile=prof, seed=s,
                                         models=models, data=data, command=command,
                                         t_start=t_start)
        say(f"report: {folders[s] / 'report.md'} (total {per_seed[s]['total_seconds']:.1f} s)")
    if single:
        m = per_seed[seeds[0]]
        return RunResult(out=out, report=out / "report.md", metrics=m, stages=m["stages"])

    from multipred.experiments.seeds import write_seeds_report

    metrics = write_seeds_report(out, per_seed, command=command,
                                 total_seconds=round(time.perf_counter() - t_start, 3))
    say(f"report over seeds {seeds}: {out / 'report.md'}")
    stages = {f"seed-{s}/{k}": v for s, m in per_seed.items() for k, v in m["stages"].items()}
    return RunResult(out=out, report=out / "report.md", metrics=metrics, stages=stages)


def _write_seed_report(folder: Path, results: dict, *, suite, profile, seed, models, data,
                       command, t_start) -> dict:
    """One seed's ``report.md``, ``metrics.json`` and ``figures/`` from its stage results."""
    from multipred.experiments.report import build_metrics, write_report

    sets = load_sets(results["data"].path)
    paths = {name: r.path for name, r in results.items()}
    fig = results["figures"].path
    dest = folder / "figures"
    shutil.rmtree(dest, ignore_errors=True)
    shutil.copytree(fig / "figures", dest)
    metrics = build_metrics(suite=suite, profile=profile, sets=sets, test_names=test_names_of(sets),
                            metrics=model_metrics(paths, models), stages=results, seed=seed,
                            data=data, command=command,
                            data_diagnostics=json.loads((paths["diagnostics"] / "diagnostics.json")
                                                        .read_text()))
    metrics["total_seconds"] = round(time.perf_counter() - t_start, 3)
    write_report(folder, metrics, fig / "figures.json")
    return json.loads((folder / "metrics.json").read_text())
