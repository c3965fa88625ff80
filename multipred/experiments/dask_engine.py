"""Run a stage graph on Dask: a ``LocalCluster`` of N processes, or an existing cluster.

Imported only for ``--workers`` / ``--scheduler``. Every stage becomes one task that depends on
the tasks of the stages it needs, so independent stages (seeds x models) run at the same time.
A task runs :func:`multipred.experiments.graph.execute_stage` on its worker: the stage's folder
lock, the checksum check before reuse and the atomic rename into place are the same as in a
serial run. When a worker dies mid-stage, Dask gives the task to another worker; the stage's
lock died with its holder and its half-done work folder is not trusted (only the atomic
checkpoints in it are read), so the stage is simply computed again, resuming from its last
checkpoint.

Workers of an existing cluster need multipred (with the extras the stages use) installed and the
run folder on a filesystem they all see at the same path.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Sequence

from multipred.experiments.cache import StageResult
from multipred.experiments.graph import (
    Stage,
    _prefixed,
    _upstream,
    execute_stage,
    stage_keys,
    topological,
)

MISSING = "--workers and --scheduler need Dask: pip install 'multipred[dask]'"


def _distributed():
    try:
        import distributed
    except ImportError:
        raise ImportError(MISSING) from None
    return distributed


def _task(stage: Stage, key: str, names: list, upstream_keys: dict, *upstream: StageResult):
    if str(stage.params.get("model", "")).startswith("jmvae"):
        # the mode is per thread; a worker runs tasks in its own executor thread, so switch it
        # on here rather than trust the thread to have inherited it (runner.prepare_threads)
        from multipred.baselines.jmvae import flush_subnormals

        flush_subnormals()
    return execute_stage(stage, key, {n: r.path for n, r in zip(names, upstream)}, upstream_keys)


def run_dask(graph: Sequence[Stage], *, workers: int | None = None, scheduler: str | None = None,
             log: Callable[[str], None] | None = None) -> dict[str, StageResult]:
    """Run every stage of ``graph`` on Dask; ``{stage id: StageResult}``.

    Parameters
    ----------
    graph : sequence of Stage
    workers : int, optional
        Start a ``LocalCluster`` of this many single-threaded worker processes.
    scheduler : str, optional
        Address of a running scheduler (``tcp://HOST:PORT``); used instead of ``workers``.
    log : callable, optional
        Receives each stage's line as the stage finishes.
    """
    if (workers is None) == (scheduler is None):
        raise ValueError("give exactly one of workers (a local cluster) or scheduler (an "
                         f"address), got workers={workers!r}, scheduler={scheduler!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise ValueError(f"workers must be a positive integer, got {workers!r}")
    dd = _distributed()
    keys = stage_keys(graph)
    by_id = {s.id: s for s in graph}
    with contextlib.ExitStack() as stack:
        if scheduler is not None:
            client = stack.enter_context(dd.Client(scheduler))
        else:
            # One thread per worker for every library: Dask's nanny already sets the BLAS and
            # OpenMP counts to 1; Numba's pool would otherwise start one thread per core in
            # each worker and oversubscribe the cores (docs/experiments.md, "Where stages run").
            cluster = stack.enter_context(dd.LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True, memory_limit=0,
                dashboard_address=None, env={"NUMBA_NUM_THREADS": "1"}))
            client = stack.enter_context(dd.Client(cluster))
        futures = {}
        for s in topological(graph):
            futures[s.id] = client.submit(
                _task, s, keys[s.id], [by_id[d].name for d in s.needs],
                _upstream(s, by_id, keys), *[futures[d] for d in s.needs],
                key=f"{s.id}-{keys[s.id]}", pure=False)
        ids = {f.key: sid for sid, f in futures.items()}
        results: dict[str, StageResult] = {}
        for fut in dd.as_completed(list(futures.values())):
            sid = ids[fut.key]
            results[sid] = fut.result()
            if log:
                log(_prefixed(by_id[sid], results[sid]))
    return {sid: results[sid] for sid in keys}
