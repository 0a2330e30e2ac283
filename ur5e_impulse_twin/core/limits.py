"""The eq-25 limits while cutting: force, torque and joint torques, and the feed that respects them.

The twin checks the cutting load it measures (and the one it predicts) against the
configured force and torque limits and the joints' effort limits at the live pose.
When a limit is exceeded the feed must come down at once. The chip load, and with it
the cutting force and torque, grows with the feed (eqs 10-15: the chip thickness is
the feed per tooth), so a load over its limit by a factor 1/s calls for the feed
times s; a safety factor covers the part of the force that does not scale (the edge
force), and a check that still fails lowers the feed again.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .optimize import JointTorqueLimit

SAFETY = 0.9  # the lowered feed is this fraction of the feed that would just meet the limit


@dataclass(frozen=True)
class LimitCheck:
    """One check of the cutting load (SI: N, N m) against the limits."""

    force: float
    torque: float
    load_scale: float  # largest factor on (force, torque) that meets every limit (inf: unbounded)
    joint_margin: float | None  # min_i (effort_max_i - |tau_i|) [N m] at the pose, None without a pose
    limiting_joint: str | None
    exceeded: tuple[str, ...]  # what is over its limit, readable; empty: within limits

    @property
    def ok(self) -> bool:
        """True when every limit holds."""
        return not self.exceeded


def check_limits(
    force: float,
    torque: float,
    force_max: float,
    torque_max: float,
    joint_limit: JointTorqueLimit | None = None,
    *,
    saturated: bool = False,
) -> LimitCheck:
    """Check a cutting force [N] and torque [N m] (magnitudes opposing feed and spindle) against the limits.

    ``saturated``: the FT sensor read at its range, so the true load is at least what it
    shows: a breach even when the numbers are within the limits (load scale at most 1).
    """
    f, t = max(float(force), 0.0), max(float(torque), 0.0)
    if not (math.isfinite(f) and math.isfinite(t)):
        raise ValueError(f"cutting load must be finite (force {force!r} N, torque {torque!r} N m)")
    scale, exceeded = math.inf, []
    if f > 0.0:
        scale = min(scale, force_max / f)
        if f > force_max:
            exceeded.append(f"force {f:.4g} N > limit {force_max:.4g} N")
    if t > 0.0:
        scale = min(scale, torque_max / t)
        if t > torque_max:
            exceeded.append(f"torque {t:.4g} N m > limit {torque_max:.4g} N m")
    margin, joint = None, None
    if joint_limit is not None:
        margin, joint = joint_limit.margin(f, t)
        scale = min(scale, joint_limit.load_scale(f, t))
        if margin < 0.0:
            exceeded.append(f"joint torque over the limit at {joint} by {-margin:.4g} N m")
    if saturated and not exceeded:
        scale = min(scale, 1.0)
        exceeded.append("FT sensor saturated (the load is at least the sensor range)")
    return LimitCheck(f, t, float(scale), margin, joint, tuple(exceeded))


def lowered_feed(feed: float, check: LimitCheck, safety: float = SAFETY) -> float:
    """The feed [m/s] to cut at instead of ``feed`` after ``check`` (0 when no load meets the limits)."""
    if not math.isfinite(check.load_scale):
        return feed
    return max(feed * min(check.load_scale, 1.0) * safety, 0.0)
