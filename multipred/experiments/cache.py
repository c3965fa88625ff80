"""Resumable stages: each stage's artefacts live in a folder keyed by a hash of its inputs.

A stage folder ``<root>/<name>-<key>/`` is complete only when its ``_done.json`` record exists;
the record is written last, atomically, so an interrupted stage is never trusted (a stage
works in ``.<name>-<key>.partial/`` and the folder is renamed into place when it is done; long
training stages keep atomic checkpoints there and resume from them). The record lists every
artefact with its size and SHA-256; before a finished stage is reused they are checked, and a
stage whose files do not match is computed again (one line says which file and why).

One stage instance is computed by one process at a time: whoever runs it holds an exclusive
lock on ``<root>/.<name>-<key>.lock`` (``flock``; the operating system releases it when the
holder dies), and a second worker asking for the same stage waits and then finds it finished.

Starting a run again with the same settings finds the record and skips the stage; changing a
setting changes the key of that stage and of every stage that depends on it (their keys include
the keys of the stages they read), so only what depends on the change is recomputed.
"""

from __future__ import annotations

import contextlib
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


def stage_key(name: str, settings: Mapping, upstream: Mapping[str, str]) -> str:
    """Key of a stage from its name, its settings and the keys of the stages it reads."""
    return stable_hash({"stage": name, "settings": settings, "upstream": dict(upstream)})


@dataclass
class StageResult:
    """What a stage left: its folder, key, whether it was reused, its wall time and summary.

    ``note`` says why a stage that had finished before was computed again (e.g. an artefact
    whose checksum no longer matches) or was reused without a check (a record without
    checksums), or is empty.
    """

    name: str
    key: str
    path: Path
    reused: bool
    seconds: float
    summary: dict = field(default_factory=dict)
    note: str = ""

    def line(self) -> str:
        """The one line a run prints for this stage."""
        if self.reused:
            text = f"{self.name}: reused {self.path.name} (computed in {self.seconds:.1f} s)"
        else:
            text = f"{self.name}: done in {self.seconds:.1f} s" + _brief(self.summary)
        return f"{self.name}: {self.note}\n{text}" if self.note else text


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    """SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        while block := fh.read(chunk):
            h.update(block)
    return h.hexdigest()


def artefact_records(folder: Path) -> dict:
    """``{relative path: {"size", "sha256"}}`` of every file below ``folder`` but the record."""
    folder = Path(folder)
    out = {}
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.name != MARKER:
            out[p.relative_to(folder).as_posix()] = {"size": p.stat().st_size,
                                                    "sha256": sha256_file(p)}
    return out


def verify_artefacts(folder: Path, records: Mapping) -> str:
    """Empty string if every recorded artefact is present with its size and SHA-256, else one
    sentence naming the first that is not."""
    folder = Path(folder)
    for rel, rec in records.items():
        p = folder / rel
        if not p.is_file():
            return f"artefact {rel} is missing"
        size = p.stat().st_size
        if size != rec["size"]:
            return f"artefact {rel} has {size} bytes, its record says {rec['size']}"
    for rel, rec in records.items():
        if sha256_file(folder / rel) != rec["sha256"]:
            return f"artefact {rel} does not match its recorded SHA-256"
    return ""


@contextlib.contextmanager
def stage_lock(root: Path, name: str, key: str):
    """Hold an exclusive lock on the stage instance ``name-key`` under ``root``."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: one process per run folder
        yield
        return
    lock = Path(root) / f".{name}-{key}.lock"
    with open(lock, "a+") as fh:
        fcntl.flock(fh.fileno(), fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh.fileno(), fcntl.LOCK_UN)


def _reusable(folder: Path, key: str) -> tuple[dict | None, str]:
    """The record of a finished stage folder that may be reused, or ``None`` and why not."""
    marker = folder / MARKER
    if not marker.exists():
        return None, ""
    try:
        info = json.loads(marker.read_text())
    except (OSError, json.JSONDecodeError):
        return None, "its record cannot be read; computing it again"
    if info.get("key") != key:
        return None, "its record belongs to another key; computing it again"
    records = info.get("artefacts")
    if records is None:  # written before checksums were recorded
        return info, "its record has no checksums (an older multipred wrote it); reused unverified"
    why = verify_artefacts(folder, records)
    if why:
        return None, f"{why}; computing the stage again"
    return info, ""


def run_stage(root, name: str, key: str, fn: Callable[[Path], dict | None], *,
              settings: Mapping | None = None,
              depends: Mapping[str, str] | None = None) -> StageResult:
    """Run ``fn(folder)`` as stage ``name-key`` under ``root`` unless it finished before.

    ``fn`` writes its artefacts into the folder it is given and returns a JSON-able summary
    (stored in the record and handed back on reuse). The whole check-compute-rename happens under
    the stage's lock.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    folder = root / f"{name}-{key}"
    with stage_lock(root, name, key):
        info, note = _reusable(folder, key)
        if info is not None:
            return StageResult(name, key, folder, True, float(info.get("seconds", 0.0)),
                               info.get("summary") or {}, note)
        if folder.exists():  # half-written, corrupted or foreign: start it afresh
            shutil.rmtree(folder)
        # the work folder of an interrupted attempt is kept: it belongs to the same key (same
        # settings, same inputs), so a stage may resume from checkpoints it wrote atomically
        # there; every other file in it is simply written again
        tmp = root / f".{name}-{key}.partial"
        tmp.mkdir(parents=True, exist_ok=True)
        for stale in tmp.rglob(".*.tmp"):  # temporary files of a write that was cut short
            stale.unlink()
        t0 = time.perf_counter()
        summary = fn(tmp) or {}
        seconds = time.perf_counter() - t0
        for leftover in tmp.glob("checkpoint.*"):  # finished: checkpoints are no longer needed
            leftover.unlink()
        info = {"name": name, "key": key, "settings": settings or {}, "seconds": seconds,
                "summary": summary, "depends": dict(depends or {}),
                "artefacts": artefact_records(tmp)}
        text = json.dumps(info, sort_keys=True, indent=1, default=str)
        atomic_write(tmp / MARKER, lambda p: Path(p).write_text(text))
        tmp.rename(folder)
    return StageResult(name, key, folder, False, seconds, summary, note)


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
        return stage_key(name, settings, {d: self.results[d].key for d in depends})

    def run(self, name: str, settings: Mapping, fn: Callable[[Path], dict | None],
            depends: tuple[str, ...] = ()) -> StageResult:
        """Run ``fn(folder)`` unless a finished, intact folder for the same key exists.

        ``fn`` writes its artefacts into the folder it is given and returns a JSON-able summary
        (stored in the record and handed back on reuse).
        """
        for d in depends:
            if d not in self.results:
                raise RuntimeError(f"stage {name!r} depends on {d!r}, which has not run")
        key = self.key(name, settings, depends)
        res = run_stage(self.root, name, key, fn, settings=settings,
                        depends={d: self.results[d].key for d in depends})
        self.results[name] = res
        if self.log:
            self.log(res.line())
        return res


def _brief(summary: Mapping) -> str:
    items = [f"{k}={v}" for k, v in summary.items() if isinstance(v, (int, float, str))][:6]
    return f" ({', '.join(items)})" if items else ""
