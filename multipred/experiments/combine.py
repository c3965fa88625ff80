"""Combine runs of the same experiment made separately (other machines, other sessions, other
invocations) into one report over seeds, as ``reproduce(..., seeds=[...])`` would have written.

The report over seeds is a pure function of the seeds' ``metrics.json``
(:func:`multipred.experiments.seeds.write_seeds_report`), so nothing is recomputed: each run
folder contributes the seed (a one-seed run: ``RUN/metrics.json``) or seeds (a run over seeds:
``RUN/seed-<S>/``) it holds. The runs must be of the same experiment: the same suite, profile
and settings, data source, test sets and models; the first difference found is named and the
combination refused. Each seed then appears once in ``OUT/seed-<S>/`` (its report, metrics and
figures copied, or linked with ``link=True``; a seed's ``stages/`` cache is never copied).
"""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

#: keys of a seed's ``run`` that must agree between the runs combined
RUN_KEYS = ("suite", "profile", "data")


def _read_metrics(folder: Path) -> dict:
    path = folder / "metrics.json"
    if not path.is_file():
        raise FileNotFoundError(f"{folder}: no metrics.json (not a finished multipred run)")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None


def seeds_of(run: str | Path) -> dict:
    """``{seed: (seed folder, seed metrics)}`` of one finished run folder.

    A one-seed run holds its seed in ``run`` itself; a run over seeds (``metrics.json`` with
    ``per_seed``) holds each in ``run/seed-<S>/``.
    """
    run = Path(run)
    m = _read_metrics(run)
    if "per_seed" in m:
        out = {}
        for s in m["seeds"]:
            folder = run / f"seed-{s}"
            out[int(s)] = (folder, _read_metrics(folder))
        return out
    if "run" not in m or "seed" not in m.get("run", {}):
        raise ValueError(f"{run / 'metrics.json'}: not the metrics of a multipred reproduction "
                         "(no run.seed)")
    return {int(m["run"]["seed"]): (run, m)}


def _first_difference(a, b, path=()):
    """The keys leading to the first place where ``a`` and ``b`` differ (``None``: equal)."""
    if isinstance(a, dict) and isinstance(b, dict):
        for k in dict.fromkeys([*a, *b]):
            if k not in a or k not in b:
                return (*path, k)
            d = _first_difference(a[k], b[k], (*path, k))
            if d is not None:
                return d
        return None
    return None if a == b else path


def _get(d, keys):
    for k in keys:
        d = d.get(k, "(absent)") if isinstance(d, dict) else "(absent)"
    return d


def _signature(m: dict) -> dict:
    return {"run": {k: m["run"].get(k) for k in RUN_KEYS}, "settings": m.get("settings"),
            "test_sets": m.get("test_sets"), "models": sorted(m.get("models", {}))}


def check_compatible(seeds: dict) -> None:
    """Refuse seeds that are not runs of the same experiment, naming the first difference."""
    items = sorted(seeds.items())
    s0, (f0, m0) = items[0]
    ref = _signature(m0)
    for s, (f, m) in items[1:]:
        sig = _signature(m)
        diff = _first_difference(ref, sig)
        if diff is not None:
            raise ValueError(
                f"seed {s} ({f}) is not the same experiment as seed {s0} ({f0}): "
                f"{'.'.join(map(str, diff))} is {_get(sig, diff)!r} there and "
                f"{_get(ref, diff)!r} in seed {s0}")


def _check_place(src: Path, dest: Path) -> None:
    """Refuse to replace ``dest`` when it is a run of its own (it holds a stage cache)."""
    if dest.resolve() == src.resolve() or dest.is_symlink():
        return
    if (dest / "stages").exists():
        raise ValueError(f"{dest} is a run folder with its own stages; not overwriting it")


def _place(src: Path, dest: Path, link: bool) -> None:
    """Put seed folder ``src`` at ``dest`` (a copy without ``stages/``, or a relative link);
    :func:`_check_place` has passed for it."""
    if dest.resolve() == src.resolve():
        return
    if dest.is_symlink():
        dest.unlink()
    elif dest.exists():
        shutil.rmtree(dest)
    if link:
        dest.symlink_to(os.path.relpath(src.resolve(), dest.parent.resolve()),
                        target_is_directory=True)
        return
    dest.mkdir(parents=True)
    for item in src.iterdir():
        if item.name == "stages":
            continue
        if item.is_dir():
            shutil.copytree(item, dest / item.name)
        else:
            shutil.copy2(item, dest / item.name)


def combine_runs(out: str | Path, runs, *, link: bool = False,
                 command: str | None = None) -> dict:
    """Write ``out/report.md``, ``out/metrics.json`` and ``out/figures/`` over the seeds of
    ``runs`` and place each seed's run at ``out/seed-<S>/``; returns the metrics over seeds.

    Parameters
    ----------
    out : path
        Output folder (created). May be one of the runs' own folders of a run over seeds.
    runs : sequence of paths
        Finished run folders, one-seed runs or runs over seeds, of the same experiment.
    link : bool
        Link each seed folder (relative symbolic link) instead of copying its report,
        metrics and figures.
    command : str, optional
        The command line recorded in the report.
    """
    runs = [Path(r) for r in runs]
    if not runs:
        raise ValueError("runs: give at least one run folder")
    seeds: dict = {}
    for r in runs:
        for s, (folder, m) in seeds_of(r).items():
            if s in seeds:
                raise ValueError(f"seed {s} is in two of the runs ({seeds[s][0]} and {folder}); "
                                 "give each seed once")
            seeds[s] = (folder, m)
    if len(seeds) < 2:
        raise ValueError(f"runs hold {len(seeds)} seed; a report over seeds needs at least two")
    check_compatible(seeds)
    out = Path(out)
    for s, (folder, _) in seeds.items():
        _check_place(folder, out / f"seed-{s}")
    out.mkdir(parents=True, exist_ok=True)
    for s, (folder, _) in sorted(seeds.items()):
        _place(folder, out / f"seed-{s}", link)
    from multipred.experiments.seeds import write_seeds_report

    per_seed = {s: m for s, (_, m) in sorted(seeds.items())}
    return write_seeds_report(out, per_seed, command=command)
