"""Bag import: messages per second, and peak memory against the recording's length.

Writes two ROS 2 bags with rosbags' own writer (whiskers at 100 Hz, raw 90 x 160 camera frames
at 25 Hz, odometry and pose; 2 whisks a second), one ``--factor`` times longer than the other,
imports both and prints the throughput and the ratio of the imports' peak traced memory
(``tracemalloc``, which sees NumPy's buffers). Streaming means the ratio stays near 1 while the
bags' sizes differ by ``--factor``; only the kept samples (45 x 80 frames) grow.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from multipred.data.bags import import_bags, read_topics
from tests import _bags


def _size(path: Path) -> int:
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=20.0, help="length of the short recording")
    p.add_argument("--factor", type=int, default=4, help="the long one is this many times longer")
    p.add_argument("--quick", action="store_true", help="5 s and 20 s")
    args, _ = p.parse_known_args(argv)
    short = 5.0 if args.quick else args.seconds
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        topics_path = tmp / "topics.toml"
        topics_path.write_text(_bags.TOPICS_TOML.format(subsamples=1))
        topics = read_topics(topics_path)
        rows = []
        for seconds in (short, short * args.factor):
            bag = tmp / f"rec{int(seconds)}"
            _bags.write_recording(bag, seconds=seconds, image="rgb8")
        import_bags([tmp / f"rec{int(short)}"], topics)  # warm-up: lazy imports, type stores
        for seconds in (short, short * args.factor):
            bag = tmp / f"rec{int(seconds)}"
            tracemalloc.start()
            t0 = time.perf_counter()
            ds = import_bags([bag], topics)
            elapsed = time.perf_counter() - t0
            _, peak = tracemalloc.get_traced_memory()
            tracemalloc.stop()
            rep = ds.meta["import"]
            rows.append((seconds, _size(bag), rep["messages"], len(ds), elapsed, peak))
    print(f"{'recording':>10}{'bag MB':>9}{'messages':>10}{'samples':>9}{'msg/s':>9}"
          f"{'peak MB':>9}")
    for s, size, n, k, el, peak in rows:
        print(f"{s:>9.0f}s{size / 1e6:>9.1f}{n:>10}{k:>9}{n / el:>9.0f}{peak / 1e6:>9.2f}")
    (_, s0, _, k0, _, p0), (_, s1, _, k1, _, p1) = rows
    print(f"bag size ratio {s1 / s0:.2f}, kept samples ratio {k1 / k0:.2f}, "
          f"peak memory ratio {p1 / p0:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
