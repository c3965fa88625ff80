"""Resumable stages: each stage's artefacts live in a folder keyed by a hash of its inputs.

A stage folder ``<root>/<name>-<key>/`` is complete only when its ``_done.json`` marker exists;
the marker is written last, atomically, so an interrupted stage is never trusted (a stage
works in ``.<name>-<key>.partial/`` and the folder is renamed into place when it is done; long
training stages keep atomic checkpoints there and resume from them). Starting a run
again with the same settings finds the marker and skips the stage; changing a setting changes
the key of that stage and of every stage that depends on it (their keys include the keys of the
stages they read), so only what depends on the change is recomputed.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

from multipred._io import atomic_write

MARKER = "_done.json"


def stable_hash(obj, length: int = 12) -> str:
    """Hex digest of a JSON-able object, independent of dict order."""
    text = json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:length]


@dataclass
class StageResult:
    """What a stage left: its folder, key, whether it was reused, its wall time and summary."""

    name: str
    key: str
    path: Path
    reused: bool
    seconds: float
    summary: dict = field(default_factory=dict)


class StageCache:
    """Runs named stages into hash-keyed folders under ``root`` and skips finished ones.

    Parameters
    ----------
    root : path
        Folder that holds one sub-folder per stage instance.
    log : callable, optional
        Receives one line per stage (``"data: done in 3.2 s (...)"``); ``None`` is silent.
    """

    def __init__(self, root, log: Callable[[str], None] | None = print):
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.log = log
        self.results: dict[str, StageResult] = {}

    def key(self, name: str, settings: Mapping, depends: tuple[str, ...] = ()) -> str:
        """Key of a stage from its settings and the keys of the stages it depends on."""
        upstream = {d: self.results[d].key for d in depends}
        return stable_hash({"stage": name, "settings": settings, "upstream": upstream})

    def run(self, name: str, settings: Mapping, fn: Callable[[Path], dict | None],
            depends: tuple[str, ...] = ()) -> StageResult:
        """Run ``fn(folder)`` unless a finished folder for the same key exists.

        ``fn`` writes its artefacts into the folder it is given and returns a JSON-able summary
        (stored in the marker and handed back on reuse).
        """
        for d in depends:
            if d not in self.results:
                raise RuntimeError(f"stage {name!r} depends on {d!r}, which has not run")
        key = self.key(name, settings, depends)
        folder = self.root / f"{name}-{key}"
        marker = folder / MARKER
        if marker.exists():
            try:
                info = json.loads(marker.read_text())
            except (OSError, json.JSONDecodeError):
                info = None
            if info is not None and info.get("key") == key:
                res = StageResult(name, key, folder, True, float(info.get("seconds", 0.0)),
                                  info.get("summary") or {})
                self.results[name] = res
                if self.log:
                    self.log(f"{name}: reused {folder.name} (computed in {res.seconds:.1f} s)")
                return res
        if folder.exists():  # half-written by an interrupted run: start it afresh
            shutil.rmtree(folder)
        # the work folder of an interrupted attempt is kept: it belongs to the same key (same
        # settings, same inputs), so a stage may resume from checkpoints it wrote atomically
        # there; every other file in it is simply written again
        tmp = self.root / f".{name}-{key}.partial"
        tmp.mkdir(parents=True, exist_ok=True)
        t0 = time.perf_counter()
        summary = fn(tmp) or {}
        seconds = time.perf_counter() - t0
        info = {"name": name, "key": key, "settings": settings, "seconds": seconds,
                "summary": summary, "depends": {d: self.results[d].key for d in depends}}
        text = json.dumps(info, sort_keys=True, indent=1, default=str)
        atomic_write(tmp / MARKER, lambda p: Path(p).write_text(text))
        for leftover in tmp.glob("checkpoint.*"):  # finished: checkpoints are no longer needed
            leftover.unlink()
        tmp.rename(folder)
        res = StageResult(name, key, folder, False, seconds, summary)
        self.results[name] = res
        if self.log:
            self.log(f"{name}: done in {seconds:.1f} s" + _brief(summary))
        return res


def _brief(summary: Mapping) -> str:
    items = [f"{k}={v}" for k, v in summary.items() if isinstance(v, (int, float, str))][:6]
    return f" ({', '.join(items)})" if items else ""
