"""``multipred import-bag``: turn ROS 1 / ROS 2 bags into one Dataset file."""

from __future__ import annotations

import json
import re
import zipfile
from pathlib import Path

import numpy as np

HELP = "turn ROS 1 / ROS 2 bags (sqlite3 or MCAP) into a data set (one .npz file)"
DESCRIPTION = (
    "Read one recording from BAG (several bags of one set are joined in time order) with the "
    "topics named by --topics (a TOML file) or --preset, take one sample per whisk at peak "
    "protraction, and write DIR/NAME.npz in the Dataset format, which 'multipred train', "
    "'evaluate', 'export', 'localise' and 'slam' read like a simulated set. Prints what came "
    "in (samples kept and dropped, camera offsets, whisk rate, contact share). An existing "
    "DIR/NAME.npz is replaced only when an earlier import-bag wrote it. Needs the 'ros' extra.")

_SET_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


def add_arguments(p) -> None:
    from multipred.data.bags.topics import PRESETS

    p.add_argument("bags", nargs="+", metavar="BAG",
                   help="ROS 1 .bag file or ROS 2 bag folder (several: joined in time order)")
    how = p.add_mutually_exclusive_group(required=True)
    how.add_argument("--topics", metavar="TOPICS.toml", help="topics file (TOML)")
    how.add_argument("--preset", choices=sorted(PRESETS), help="a built-in topics file")
    p.add_argument("--out", required=True, metavar="DIR", help="folder to write NAME.npz into")
    p.add_argument("--set", required=True, metavar="NAME", dest="set_name",
                   help="the set's name, e.g. train or test1 (the file is DIR/NAME.npz)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")


def _previous_import(path: Path) -> bool:
    """Whether ``path`` is a Dataset file written by an earlier import-bag."""
    from multipred.data.bags.reader import GENERATOR

    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(str(z["__header__"][()]))
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return False
    return (header.get("format") == "multipred.Dataset"
            and (header.get("meta") or {}).get("generator") == GENERATOR)


def output_path(out, set_name: str) -> Path:
    """``DIR/NAME.npz``, checked before any bag is read; refuses what must not be replaced."""
    if not _SET_NAME.match(set_name):
        raise ValueError(f"--set must be a plain name (letters, digits, '_', '-', '.'), got "
                         f"{set_name!r}")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ValueError(f"--out {out} exists and is not a folder")
    path = out / f"{set_name}.npz"
    if path.is_dir() or (path.exists() and not _previous_import(path)):
        raise ValueError(f"--out: {path} exists and was not written by import-bag; choose "
                         "another --out or --set")
    return path


def run(args) -> int:
    from multipred.data.bags import format_report, import_bags, preset, read_topics

    path = output_path(args.out, args.set_name)
    topics = read_topics(args.topics) if args.topics else preset(args.preset)
    ds = import_bags(args.bags, topics, name=args.set_name, progress=not args.no_progress)
    replaced = path.exists()
    ds.save(path)
    print(f"{len(ds)} samples from {len(args.bags)} bag(s) -> {path}"
          + (" (replaced the previous import)" if replaced else ""))
    for line in format_report(ds.meta["import"]):
        print("  " + line)
    return 0
