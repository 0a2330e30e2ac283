"""Workspace scan of the impulse the UR5e delivers (paper section IV.B, Figs. 9-10).

The tool points straight down (TCP z = -world z), its x axis along world x; the
TCP visits a grid over the annulus radius 0.400-0.825 m of the xy-plane at
heights z 0.080-0.380 m. Each point: IK (the closed-form branch nearest the
reference configuration, elbow up / wrist down), manipulability w = |det J|,
and the linear impulse along the feed (drilling: the tool axis, z; milling:
world -y) and the angular impulse about the spindle axis from eq 23, by default
with the environment fixed (1/M* = 1/I* = 0), as the paper's simulations.
Near-singular points (w below the threshold) are excluded.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ModelError
from .impulse import generalized_impulse, impulse_directions, robot_term
from .process import Process
from .robot import UR5eModel
from .validate import positive

Array = NDArray[np.float64]

# Tool pointing down: TCP z along -world z, TCP x along world x.
TOOL_DOWN = np.diag([1.0, -1.0, -1.0])
# Elbow up, wrist down, shoulder towards +x: the usual machining posture of a UR5e.
REFERENCE_Q = np.array([0.0, -1.7, 1.9, -1.77, -math.pi / 2.0, 0.0])


@dataclass(frozen=True)
class WorkspaceGrid:
    """The scanned region [m]: an annulus in xy (radius) times heights z."""

    radius_min: float = 0.400
    radius_max: float = 0.825
    z_min: float = 0.080
    z_max: float = 0.380
    z_step: float = 0.050
    xy_step: float = 0.050

    def __post_init__(self) -> None:
        for name in ("radius_min", "radius_max", "z_step", "xy_step"):
            positive(name.replace("_", " "), getattr(self, name))
        if self.radius_min >= self.radius_max:
            raise ModelError(f"radius min {self.radius_min:g} m must be < radius max {self.radius_max:g} m")
        if self.z_min > self.z_max:
            raise ModelError(f"z min {self.z_min:g} m must be <= z max {self.z_max:g} m")

    def levels(self) -> Array:
        """Heights z [m] scanned."""
        n = math.floor((self.z_max - self.z_min) / self.z_step + 1e-9) + 1
        return np.round(self.z_min + self.z_step * np.arange(n), 9)

    def points_xy(self) -> tuple[Array, Array]:
        """x, y [m] of the grid points inside the annulus."""
        axis = np.arange(-self.radius_max, self.radius_max + 1e-9, self.xy_step)
        xx, yy = np.meshgrid(axis, axis, indexing="xy")
        r = np.hypot(xx, yy)
        inside = (r >= self.radius_min - 1e-9) & (r <= self.radius_max + 1e-9)
        return xx[inside], yy[inside]


@dataclass(frozen=True)
class WorkspaceMap:
    """Result of a scan: one entry per grid point (NaN where unreachable or singular)."""

    task: str
    rpm: float
    feed_rate: float
    effective_mass: float
    effective_inertia: float
    grid: WorkspaceGrid
    x: Array
    y: Array
    z: Array
    reachable: NDArray[np.bool_]
    singular: NDArray[np.bool_]
    manipulability: Array
    linear_impulse: Array
    angular_impulse: Array
    branches: dict[str, int]
    tolerance: float
    recommended: NDArray[np.bool_] = field(repr=False)

    @property
    def valid(self) -> NDArray[np.bool_]:
        """Reachable and not near-singular."""
        return self.reachable & ~self.singular

    def summary(self) -> dict[str, Any]:
        """Range, recommended region and per-level statistics as plain JSON-able values."""
        v = self.valid
        rec = self.recommended
        radius = np.hypot(self.x, self.y)
        levels = []
        for z in self.grid.levels():
            at = np.isclose(self.z, z)
            ok = at & v
            levels.append(
                {
                    "z": float(z),
                    "points": int(at.sum()),
                    "valid": int(ok.sum()),
                    "linear_impulse_min": _opt(np.min, self.linear_impulse[ok]),
                    "linear_impulse_max": _opt(np.max, self.linear_impulse[ok]),
                    "angular_impulse_min": _opt(np.min, self.angular_impulse[ok]),
                    "angular_impulse_max": _opt(np.max, self.angular_impulse[ok]),
                    "recommended_fraction": float(rec[at].sum() / max(int(ok.sum()), 1)),
                }
            )
        return {
            "points": int(self.x.size),
            "reachable": int(self.reachable.sum()),
            "singular": int((self.reachable & self.singular).sum()),
            "linear_impulse_range": [_opt(np.min, self.linear_impulse[v]), _opt(np.max, self.linear_impulse[v])],
            "angular_impulse_range": [_opt(np.min, self.angular_impulse[v]), _opt(np.max, self.angular_impulse[v])],
            "manipulability_range": [_opt(np.min, self.manipulability[v]), _opt(np.max, self.manipulability[v])],
            "recommended_region": {
                "rule": f"linear impulse >= (1 - {self.tolerance:g}) x maximum, not near-singular",
                "points": int(rec.sum()),
                "fraction": float(rec.sum() / max(int(v.sum()), 1)),
                "z_range": [_opt(np.min, self.z[rec]), _opt(np.max, self.z[rec])],
                "radius_range": [_opt(np.min, radius[rec]), _opt(np.max, radius[rec])],
            },
            "levels": levels,
            "ik_branches": dict(self.branches),
        }


def _opt(fn: Callable[[Array], Any], values: Array) -> float | None:
    return float(fn(values)) if values.size else None


def scan_workspace(
    model: UR5eModel,
    process: Process,
    *,
    grid: WorkspaceGrid | None = None,
    effective_mass: float = math.inf,
    effective_inertia: float = math.inf,
    feed_direction: ArrayLike | None = None,
    tolerance: float = 0.10,
    reference: Array | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> WorkspaceMap:
    """Scan ``grid`` with ``process`` and return the impulse and manipulability maps."""
    grid = grid or WorkspaceGrid()
    if not 0.0 < tolerance < 1.0:
        raise ModelError(f"tolerance must lie in (0, 1) (got {tolerance:g})")
    ref = REFERENCE_Q if reference is None else model.check_q(reference, "reference configuration")
    kin = process.kinematics()
    xs, ys = grid.points_xy()
    levels = grid.levels()
    n = xs.size * levels.size
    x = np.tile(xs, levels.size)
    y = np.tile(ys, levels.size)
    z = np.repeat(levels, xs.size)
    reachable = np.zeros(n, dtype=bool)
    singular = np.zeros(n, dtype=bool)
    w = np.full(n, np.nan)
    lin = np.full(n, np.nan)
    ang = np.full(n, np.nan)
    branches: dict[str, int] = {}
    for k in range(n):
        try:
            sol = model.ik_nearest(TOOL_DOWN, (x[k], y[k], z[k]), ref)
        except ModelError:
            continue
        reachable[k] = True
        branches[sol.branch] = branches.get(sol.branch, 0) + 1
        st = model.state(sol.q)
        w[k] = st.manipulability
        if st.near_singular:
            singular[k] = True
        else:
            n_v, n_w = impulse_directions(process.task, st.tool_axis, feed_direction)
            try:
                imp = generalized_impulse(
                    robot_term(st.mobility, n_v, n_w),
                    kin.chip_speed,
                    kin.angular_speed,
                    effective_mass,
                    effective_inertia,
                )
            except ModelError:
                singular[k] = True
            else:
                lin[k] = imp.linear_impulse
                ang[k] = imp.angular_impulse
        if progress is not None and (k + 1) % 200 == 0:
            progress(k + 1, n)
    if progress is not None:
        progress(n, n)
    valid = reachable & ~singular
    rec = np.zeros(n, dtype=bool)
    if valid.any():
        rec = valid & (lin >= (1.0 - tolerance) * np.nanmax(lin[valid]))
    return WorkspaceMap(
        task=process.task,
        rpm=process.rpm,
        feed_rate=process.feed_rate,
        effective_mass=effective_mass,
        effective_inertia=effective_inertia,
        grid=grid,
        x=x,
        y=y,
        z=z,
        reachable=reachable,
        singular=singular,
        manipulability=w,
        linear_impulse=lin,
        angular_impulse=ang,
        branches=branches,
        tolerance=tolerance,
        recommended=rec,
    )
