"""Compute time of each stage of a `multipred reproduce` run that was stopped now and then.

Long paper runs on the shared 2-core machines are stopped with ``SIGSTOP`` while a benchmark or
CI needs the cores, and every stop is logged, one line each, in a pauses file::

    2026-12-17T02:12:44 STOP 5678 CI (.ci/run from a fresh clone)
    2026-12-17T02:24:19 CONT 5678

(UTC; other lines, such as ``RESUME`` or ``KILLED``, are ignored). A stage's wall time is in
its ``_done.json`` (``seconds``) and it ended when that file was written, so it ran from
``mtime - seconds`` to ``mtime``. This script subtracts the stopped windows that fall inside
that interval and prints a Markdown table: wall, stopped and compute seconds per stage, and the
total. Stages reused from a cache count once, with the times of the run that computed them.

Usage: ``python benchmarks/stage_times.py RUN_FOLDER PAUSES_FILE`` (the seed folder that holds
``stages/``, e.g. ``/root/multipred-runs/sim-paper-e2e6``).
"""

from __future__ import annotations

import argparse
import json
import sys
from datetime import datetime, timezone
from pathlib import Path


def stops(path: Path) -> list[tuple[float, float]]:
    """``(start, end)`` epoch seconds of every STOP ... CONT window in the pauses file."""
    windows, since = [], None
    for n, line in enumerate(path.read_text().splitlines(), 1):
        parts = line.split()
        if len(parts) < 2 or parts[1] not in ("STOP", "CONT"):
            continue
        try:
            t = datetime.fromisoformat(parts[0].rstrip("Z")).replace(
                tzinfo=timezone.utc).timestamp()
        except ValueError:
            raise SystemExit(f"stage_times: {path}:{n}: not an ISO time: {parts[0]!r}") from None
        if parts[1] == "STOP":
            since = t
        elif since is not None:
            windows.append((since, t))
            since = None
    return windows


def stage_rows(run: Path, windows) -> list[dict]:
    """One row per finished stage, in the order they ended."""
    rows = []
    for done in sorted((run / "stages").glob("*/_done.json")):
        info = json.loads(done.read_text())
        end = done.stat().st_mtime
        wall = float(info["seconds"])
        start = end - wall
        stopped = sum(max(0.0, min(end, b) - max(start, a)) for a, b in windows)
        rows.append({"stage": info["name"], "end": end, "wall": wall, "stopped": stopped,
                     "compute": wall - stopped})
    return sorted(rows, key=lambda r: r["end"])


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("run", type=Path, help="the seed folder with stages/")
    p.add_argument("pauses", type=Path, help="the pauses file (STOP / CONT lines)")
    args = p.parse_args(argv)
    if not (args.run / "stages").is_dir():
        raise SystemExit(f"stage_times: no stages/ folder in {args.run}")
    rows = stage_rows(args.run, stops(args.pauses))
    print("| stage | ended (UTC) | wall s | stopped s | compute s | compute min |")
    print("|---|---|---|---|---|---|")
    for r in rows:
        end = datetime.fromtimestamp(r["end"], timezone.utc).strftime("%m-%d %H:%M")
        print(f"| {r['stage']} | {end} | {r['wall']:.1f} | {r['stopped']:.0f} | "
              f"{r['compute']:.1f} | {r['compute'] / 60:.1f} |")
    total = sum(r["compute"] for r in rows)
    print(f"| **all** | | {sum(r['wall'] for r in rows):.1f} | "
          f"{sum(r['stopped'] for r in rows):.0f} | {total:.1f} | **{total / 60:.1f}** |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
