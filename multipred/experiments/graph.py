"""A run as a declared graph of stages, read both by the stage keys and by the scheduler.

A :class:`Stage` names its inputs (the stages whose keys enter its own key), any further stages
whose folders it reads (ancestors of its inputs, so already covered by the key), its settings
(what else enters the key) and the function that computes it. :func:`stage_keys` derives every
key from the graph alone, so which stages must be recomputed is known before anything runs, and
:func:`run_serial` (in this process, one stage after another) or
:func:`multipred.experiments.dask_engine.run_dask` (on a Dask cluster, independent stages at the
same time) executes it. Either way a stage runs through :func:`execute_stage`: under its lock,
reused when its record and checksums match, computed into a work folder otherwise.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from multipred.experiments.cache import StageResult, run_stage, stage_key


@dataclass(frozen=True)
class Stage:
    """One node of a run's graph.

    Attributes
    ----------
    id : str
        Unique in the graph (e.g. ``"seed-1/train-multipred"``).
    name : str
        The stage's name inside its run folder (``"train-multipred"``); its folder is
        ``root/<name>-<key>``.
    root : str
        The folder of the run's stages.
    inputs : tuple of str
        Ids of the stages whose keys enter this stage's key.
    settings : dict
        JSON-able settings that enter the key.
    fn : callable
        ``fn(folder, paths, **params) -> summary``: writes the artefacts into ``folder``;
        ``paths`` maps the *names* of its inputs and ``reads`` to their finished folders.
    params : dict
        Arguments of ``fn`` that do not enter the key (e.g. whether to show progress bars).
    reads : tuple of str
        Ids of further stages whose folders ``fn`` reads; they must be ancestors of the inputs.
    """

    id: str
    name: str
    root: str
    inputs: tuple = ()
    settings: dict = field(default_factory=dict)
    fn: Callable | None = None
    params: dict = field(default_factory=dict)
    reads: tuple = ()

    @property
    def needs(self) -> tuple:
        """Every stage that must finish before this one (inputs, then reads)."""
        return tuple(dict.fromkeys(self.inputs + self.reads))


def topological(graph: Sequence[Stage]) -> list[Stage]:
    """The stages in an order where every stage comes after all it needs.

    Raises
    ------
    ValueError
        Duplicate ids, a stage needing one that is not in the graph, or a cycle.
    """
    by_id: dict[str, Stage] = {}
    for s in graph:
        if s.id in by_id:
            raise ValueError(f"graph: two stages have the id {s.id!r}")
        by_id[s.id] = s
    for s in graph:
        for d in s.needs:
            if d not in by_id:
                raise ValueError(f"graph: stage {s.id!r} needs {d!r}, which is not in the graph")
    done: dict[str, Stage] = {}
    visiting: set[str] = set()

    def visit(sid: str):
        if sid in done:
            return
        if sid in visiting:
            raise ValueError(f"graph: a cycle passes through stage {sid!r}")
        visiting.add(sid)
        for d in by_id[sid].needs:
            visit(d)
        visiting.discard(sid)
        done[sid] = by_id[sid]

    for s in graph:
        visit(s.id)
    return list(done.values())


def stage_keys(graph: Sequence[Stage]) -> dict[str, str]:
    """``{stage id: key}``: a key hashes the stage's name, settings and its inputs' keys."""
    keys: dict[str, str] = {}
    by_id = {s.id: s for s in graph}
    for s in topological(graph):
        keys[s.id] = stage_key(s.name, s.settings, {by_id[d].name: keys[d] for d in s.inputs})
    return keys


def execute_stage(stage: Stage, key: str, paths: Mapping[str, str | Path],
                  upstream_keys: Mapping[str, str]) -> StageResult:
    """Run one stage (or reuse it) wherever this is called: in the run's process or on a worker.

    ``paths`` maps the names of the stages it needs to their folders, ``upstream_keys`` the names
    of its inputs to their keys (recorded in the stage's record).
    """
    paths = {k: Path(v) for k, v in paths.items()}
    return run_stage(Path(stage.root), stage.name, key,
                     lambda folder: stage.fn(folder, paths, **stage.params),
                     settings=stage.settings, depends=upstream_keys)


def _upstream(stage: Stage, by_id: Mapping[str, Stage], keys: Mapping[str, str]):
    return {by_id[d].name: keys[d] for d in stage.inputs}


def run_serial(graph: Sequence[Stage], log: Callable[[str], None] | None = None
               ) -> dict[str, StageResult]:
    """Run every stage in this process, one after another; ``{stage id: StageResult}``."""
    keys = stage_keys(graph)
    by_id = {s.id: s for s in graph}
    results: dict[str, StageResult] = {}
    for s in topological(graph):
        paths = {by_id[d].name: results[d].path for d in s.needs}
        results[s.id] = execute_stage(s, keys[s.id], paths, _upstream(s, by_id, keys))
        if log:
            log(_prefixed(s, results[s.id]))
    return results


def _prefixed(stage: Stage, res: StageResult) -> str:
    """The stage's line, prefixed by the part of its id before the name (e.g. ``seed-1``)."""
    prefix = stage.id[: -len(stage.name)].rstrip("/") if stage.id.endswith(stage.name) else ""
    line = res.line()
    return "\n".join(f"{prefix}: {ln}" for ln in line.splitlines()) if prefix else line
