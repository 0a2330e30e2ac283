"""Shared test set-up: DDS stays on this machine and each test session gets its own domain."""

from __future__ import annotations

import os

# Loopback only, and a domain of our own so parallel runs (CI, a developer's) don't hear each other.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 90))
os.environ.setdefault("MPLBACKEND", "Agg")
