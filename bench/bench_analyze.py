"""Benchmark: `analyze` throughput on the bundled bags next to plain rosbags reading + deserialising.

Prints messages/s and x real time for (a) rosbags' Reader + typestore.deserialize_cdr over
every message, the floor of any rosbags-based tool, and (b) ur5e_impulse_twin's analyze
(read, map joints, compensate, estimate, trends, optimum, validation) with one process and
with all cores — all measured side by side in this run. Not a test; never gates CI.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore

from ur5e_impulse_twin.bag.analyze import analyze

BAGS = Path(__file__).resolve().parents[1] / "bags"


def plain_rosbags(paths: list[Path]) -> tuple[int, float]:
    store = get_typestore(Stores.ROS2_JAZZY)
    n = 0
    t0 = time.perf_counter()
    for p in paths:
        with Reader(p) as reader:
            for conn, _, raw in reader.messages():
                store.deserialize_cdr(raw, conn.msgtype)
                n += 1
    return n, time.perf_counter() - t0


def main() -> int:
    paths = sorted(p for p in BAGS.iterdir() if (p / "metadata.yaml").is_file())
    if not paths:
        print(f"no bags in {BAGS}: run `make bags` first", file=sys.stderr)
        return 1
    analyze(paths[:1], jobs=1)  # warm caches and imports
    n_plain, t_plain = plain_rosbags(paths)
    one = analyze(paths, jobs=1)
    many = analyze(paths)
    duration = sum(r.duration for r in many.runs)
    messages = sum(r.messages for r in many.runs)
    assert messages == n_plain, (messages, n_plain)
    rows = [
        ("rosbags Reader + deserialize_cdr (1 process)", t_plain),
        ("ur5e-twin analyze, 1 process", one.wall_time),
        ("ur5e-twin analyze, all cores", many.wall_time),
    ]
    print(f"{len(paths)} bundled bags, {messages} messages, {duration:.1f} s of recorded data")
    print(f"{'':48s} {'wall [s]':>9s} {'messages/s':>11s} {'x real time':>12s} {'vs rosbags':>11s}")
    for name, wall in rows:
        print(f"{name:48s} {wall:9.2f} {messages / wall:11.0f} {duration / wall:12.1f} {t_plain / wall:10.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
