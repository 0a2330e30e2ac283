"""Tool, spindle and chip kinematics of drilling and milling (paper eqs 10-15).

SI units: m, s, rad, rad/s. Feed rates in m/s (0.4 mm/s = 4e-4 m/s).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from .errors import ModelError
from .validate import finite, non_negative, positive

Task = Literal["drilling", "milling"]
TASKS: tuple[Task, ...] = ("drilling", "milling")


def check_task(task: str) -> Task:
    """Return ``task`` if it is a known task name, else raise ModelError."""
    if task not in TASKS:
        raise ModelError(f"task must be one of {', '.join(TASKS)} (got {task!r})")
    return task


@dataclass(frozen=True)
class Cutter:
    """The cutting tool in the spindle.

    diameter [m], teeth (flutes / cutting edges), chip_radius [m] from the tool
    axis to the chip's mass centre (None: D/4 for drilling, the lip centroid;
    D/2 for milling, the periphery), tip_length [m] of a drill's point
    (added to the plate thickness for the task time).
    """

    diameter: float
    teeth: int
    chip_radius: float | None = None
    tip_length: float = 0.0

    def __post_init__(self) -> None:
        positive("tool diameter", self.diameter)
        if isinstance(self.teeth, bool) or not isinstance(self.teeth, int) or self.teeth < 1:
            raise ModelError(f"teeth must be an integer >= 1 (got {self.teeth!r})")
        if self.chip_radius is not None:
            positive("chip radius", self.chip_radius)
            if self.chip_radius > self.diameter / 2.0 + 1e-12:
                raise ModelError(f"chip radius {self.chip_radius:g} m exceeds the tool radius {self.diameter / 2:g} m")
        non_negative("drill tip length", self.tip_length)

    def chip_radius_for(self, task: Task) -> float:
        """Chip radius r_c [m]: the configured one, else D/4 (drilling) or D/2 (milling)."""
        if self.chip_radius is not None:
            return self.chip_radius
        return self.diameter / 4.0 if task == "drilling" else self.diameter / 2.0


@dataclass(frozen=True)
class Process:
    """A machining process: task, spindle speed [rpm], feed rate [m/s] and cutter."""

    task: Task
    rpm: float
    feed_rate: float
    cutter: Cutter

    def __post_init__(self) -> None:
        check_task(self.task)
        positive("rpm", self.rpm)
        non_negative("feed rate", self.feed_rate)

    @property
    def chip_radius(self) -> float:
        """r_c [m] for this task."""
        return self.cutter.chip_radius_for(self.task)

    def kinematics(self) -> ChipKinematics:
        """Chip kinematics of this process (eqs 10-15)."""
        return chip_kinematics(self.rpm, self.feed_rate, self.cutter.teeth, self.chip_radius)


def spindle_speed(rpm: float) -> float:
    """Spindle angular speed |omega| = 2 pi rpm / 60 [rad/s] (1200 rpm -> 125.66 rad/s)."""
    return 2.0 * math.pi * positive("rpm", rpm) / 60.0


def tooth_pitch(teeth: int) -> float:
    """Angle between two consecutive teeth theta_c = 2 pi / n [rad]."""
    if teeth < 1:
        raise ModelError(f"teeth must be >= 1 (got {teeth})")
    return 2.0 * math.pi / teeth


def chip_contact_time(rpm: float, teeth: int) -> float:
    """Chip contact time dt_c = theta_c / |omega| [s] (eq 15).

    1200 rpm, 2 teeth -> 25.0 ms; 370 rpm, 2 teeth -> 81.1 ms; 1200 rpm, 100 teeth -> 0.50 ms.
    """
    return tooth_pitch(teeth) / spindle_speed(rpm)


def lead(feed_rate: float, omega: float) -> float:
    """Lead l = v_f / |omega| [m per rad] (eq 13)."""
    return non_negative("feed rate", feed_rate) / positive("angular speed", omega)


def chip_width(chip_radius: float, lead_m: float, teeth: int) -> float:
    """Chip width d_I = 2 pi sqrt(r_c^2 + l^2) / n [m] (eq 12)."""
    return 2.0 * math.pi * math.hypot(chip_radius, lead_m) / teeth


def chip_speed(feed_rate: float, omega: float, chip_radius: float) -> float:
    """Chip speed |v_c| = |v_f n_f + omega x r_c| = sqrt(v_f^2 + (omega r_c)^2) [m/s] (eq 10)."""
    return math.hypot(feed_rate, omega * chip_radius)


def contact_time_from_width(width: float, speed: float) -> float:
    """Chip contact time dt_c = d_I / |v_c| [s] (eq 11); equals eq 15."""
    return width / positive("chip speed", speed)


@dataclass(frozen=True)
class ChipKinematics:
    """Everything eqs 10-15 give for one process point (SI units)."""

    angular_speed: float  # |omega| [rad/s]
    contact_time: float  # dt_c [s], eq 15
    chip_speed: float  # |v_c| [m/s], eq 10
    lead: float  # l [m/rad], eq 13
    chip_width: float  # d_I [m], eq 12
    chip_radius: float  # r_c [m]
    feed_rate: float  # v_f [m/s]


def chip_kinematics(rpm: float, feed_rate: float, teeth: int, chip_radius: float) -> ChipKinematics:
    """Chip kinematics at spindle speed ``rpm``, feed ``feed_rate`` [m/s], ``teeth``, r_c [m]."""
    omega = spindle_speed(rpm)
    v_f = non_negative("feed rate", feed_rate)
    r_c = positive("chip radius", chip_radius)
    finite("teeth", teeth)
    lead_m = lead(v_f, omega)
    return ChipKinematics(
        angular_speed=omega,
        contact_time=chip_contact_time(rpm, teeth),
        chip_speed=chip_speed(v_f, omega, r_c),
        lead=lead_m,
        chip_width=chip_width(r_c, lead_m, teeth),
        chip_radius=r_c,
        feed_rate=v_f,
    )
