"""Effective mass and effective inertia of the environment (paper eqs 9, 14, 16-17).

The chip is accelerated from rest to the tool's velocity over the contact time
dt_c, so M* = |F_c| dt_c / |v_c| and I* = |T_c| dt_c / |omega| (scalars along
n_v and about n_omega; e = e_m = 0). Units: kg, kg m^2, N, N m, s.
"""

from __future__ import annotations

from .validate import non_negative, positive


def effective_mass(force: float, contact_time: float, chip_speed: float) -> float:
    """M* = |F_c| dt_c / |v_c| [kg] (eq 9) from the mean cutting force |F_c| [N]."""
    return (
        non_negative("force", abs(force)) * positive("contact time", contact_time) / positive("chip speed", chip_speed)
    )


def effective_inertia(torque: float, contact_time: float, omega: float) -> float:
    """I* = |T_c| dt_c / |omega| [kg m^2] (eq 14) from the mean cutting torque |T_c| [N m]."""
    return (
        non_negative("torque", abs(torque)) * positive("contact time", contact_time) / positive("angular speed", omega)
    )


def cutting_force(effective_mass_kg: float, contact_time: float, chip_speed: float) -> float:
    """|F_c| = M* |v_c| / dt_c [N]: the force that forms a chip (eq 9 solved for F_c)."""
    return (
        positive("effective mass", effective_mass_kg)
        * non_negative("chip speed", chip_speed)
        / positive("contact time", contact_time)
    )


def cutting_torque(effective_inertia_kgm2: float, contact_time: float, omega: float) -> float:
    """|T_c| = I* |omega| / dt_c [N m] (eq 14 solved for T_c)."""
    return (
        positive("effective inertia", effective_inertia_kgm2)
        * non_negative("angular speed", omega)
        / positive("contact time", contact_time)
    )


def chip_velocity_increment(impulse: float, effective_mass_kg: float) -> float:
    """dv_c = F_hat / M* [m/s] (eq 16)."""
    return impulse / positive("effective mass", effective_mass_kg)


def chip_angular_velocity_increment(angular_impulse: float, effective_inertia_kgm2: float) -> float:
    """domega_c = T_hat / I* [rad/s] (eq 17)."""
    return angular_impulse / positive("effective inertia", effective_inertia_kgm2)
