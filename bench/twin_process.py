"""What the twin benchmarks share: the twin process's CPU and memory, waiting for it to come up."""

from __future__ import annotations

import os
import time
from typing import Any

from rclpy.executors import SingleThreadedExecutor


def proc_stats(pid: int) -> tuple[float, float]:
    """(user+system CPU seconds, RSS MB) of a process from /proc."""
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    rss = 0.0
    with open(f"/proc/{pid}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                rss = int(line.split()[1]) / 1024.0
    return cpu, rss


def wait_for_twin(ex: SingleThreadedExecutor, publishers: list[Any], timeout: float) -> bool:
    """Spin until every publisher has a subscriber (the twin is up), then 1 s more; False on timeout."""
    deadline = time.monotonic() + timeout
    while any(p.get_subscription_count() == 0 for p in publishers):
        ex.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            return False
    settle = time.monotonic() + 1.0  # let discovery finish on both sides before the clock starts
    while time.monotonic() < settle:
        ex.spin_once(timeout_sec=0.05)
    return True
