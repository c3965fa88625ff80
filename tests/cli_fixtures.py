"""Tiny data folders and trained models for the command-line tests (seconds, not minutes)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from multipred.data import Dataset

N = 12
IMAGE = (4, 5, 3)


def tiny_set(seed: int, n: int = N, image=IMAGE, meta=None) -> Dataset:
    rng = np.random.default_rng(seed)
    return Dataset(rng.integers(0, 255, (n, *image), dtype=np.uint8),
                   rng.random((n, 72)).astype(np.float32),
                   np.column_stack([rng.random((n, 2)), rng.uniform(-3, 3, n)]),
                   meta=dict(meta or {"suite": "sim", "seed": 0, "scale": 0.01}))


def make_data(folder: Path, names=("train", "test1")) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for i, name in enumerate(names):  # small test sets: the Wilcoxon test is exact below 50
        tiny_set(i, n=N if name == "train" else 5).save(folder / f"{name}.npz")
    return folder


def tiny_profile(monkeypatch):
    """Make ``multipred train`` / ``evaluate --control`` use a profile of tiny layers."""
    from multipred.experiments import single
    from multipred.experiments.profiles import QUICK

    prof = replace(QUICK, modalities={"visual": [6, 3], "tactile": [6, 3]}, latent=3,
                   pcn={**QUICK.pcn, "epochs": 1, "max_iter": 10})
    monkeypatch.setattr(single, "get_profile", lambda name: prof)
    return prof


def snapshot(root: Path) -> dict:
    """Every file under ``root`` -> its bytes (to prove a refused command changed nothing)."""
    return {p.relative_to(root).as_posix(): p.read_bytes()
            for p in sorted(Path(root).rglob("*")) if p.is_file()}


def refused(main, capsys, args, needle):
    """Run ``multipred ARGS`` in-process: exit status 2, one line on stderr naming ``needle``."""
    code = main([str(a) for a in args])
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert needle in lines[0], lines[0]
    return lines[0]


def metric_numbers(x, skip=("stages", "total_seconds", "run")):
    """Every number of a metrics dict, without wall times and provenance."""
    if isinstance(x, dict):
        return {k: metric_numbers(v) for k, v in x.items() if k not in skip}
    if isinstance(x, list):
        return [metric_numbers(v) for v in x]
    return x
