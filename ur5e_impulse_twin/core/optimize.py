"""Feed-rate optimisation of a drilling/milling task (paper eqs 24-25).

For candidate feeds f in [f_min, f_max] (m/s; 0.4 mm/s = 4e-4 m/s) the objective is

    O(f) = (1/s) sum_{i=1..s} ( t(f)/t_max + beta E_i(f)/E_i,max ),   s = 2,

with the task time t(f) = offset + length/f [s], E_1 = M*(f) [kg] and
E_2 = I*(f) [kg m^2] from linear trends fitted to tested feeds (the paper
observes M*, I* linear in f at a fixed spindle speed), and t_max, E_i,max the
maxima over the candidate range. It is minimised subject to eq 25: the cutting
force Fc(f) <= F_max [N], the cutting torque Tc(f) <= T_max [N m] and,
optionally, every joint torque within its effort limit at the current pose.

The optimum is continuous: a dense grid locates the best feasible point, the
feasible interval around it is found by bisection on the constraints, and
golden-section search (polished by bisection on the sign of the analytic
derivative dO/df) gives the optimum to ~1e-12 relative. A constraint that
cannot be checked (no force/torque data) is reported in the result, never
silently dropped. numpy only; no ROS imports.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, overload

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import ModelError
from .robot import JOINT_NAMES
from .validate import finite, floats, non_negative, positive, positive_or_inf, vector

__all__ = [
    "FeedOptimization",
    "FeedTrial",
    "JointTorqueLimit",
    "LinearTrend",
    "TimeModel",
    "fit_linear",
    "fit_time_model",
    "objective_curves",
    "optimize_feed",
]


_S = 2  # number of environment factors (M*, I*), eq 24
_GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0
_RTOL = 1e-12  # relative tolerance of the continuous optimum and of the feasible boundaries
_MAX_ITER = 400


# --------------------------------------------------------------------------- values


@dataclass(frozen=True)
class FeedTrial:
    """One tested feed: what calibration at that feed measured.

    feed_rate [m/s] (> 0), effective_mass M* [kg] (> 0), effective_inertia I*
    [kg m^2] (> 0), task_time [s] (optional, > 0), force [N] and torque [N m]
    (optional, >= 0): magnitudes of the mean cutting force along the feed and
    of the mean cutting torque about the spindle axis at that feed.
    """

    feed_rate: float
    effective_mass: float
    effective_inertia: float
    task_time: float | None = None
    force: float | None = None
    torque: float | None = None

    def __post_init__(self) -> None:
        positive("feed_rate [m/s]", self.feed_rate)
        positive("effective_mass [kg]", self.effective_mass)
        positive("effective_inertia [kg m^2]", self.effective_inertia)
        if self.task_time is not None:
            positive("task_time [s]", self.task_time)
        if self.force is not None:
            non_negative("force [N] (a magnitude)", self.force)
        if self.torque is not None:
            non_negative("torque [N m] (a magnitude)", self.torque)


@dataclass(frozen=True)
class LinearTrend:
    """y(f) = intercept + slope * f, with the residual standard deviation of its fit.

    Units follow the fitted quantity (e.g. kg and kg/(m/s) for M* against feed in m/s).
    """

    intercept: float
    slope: float
    residual_std: float = 0.0

    def __post_init__(self) -> None:
        finite("trend intercept", self.intercept)
        finite("trend slope", self.slope)
        non_negative("trend residual_std", self.residual_std)

    @classmethod
    def constant(cls, value: float) -> LinearTrend:
        """A trend that does not depend on f."""
        return cls(intercept=finite("constant trend value", value), slope=0.0)

    @overload
    def __call__(self, f: float) -> float: ...

    @overload
    def __call__(self, f: NDArray[np.float64]) -> NDArray[np.float64]: ...

    def __call__(self, f: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """Value at f (a float or an array of feeds)."""
        if isinstance(f, np.ndarray):
            return self.intercept + self.slope * np.asarray(f, dtype=float)
        return float(self.intercept + self.slope * float(f))

    def to_dict(self) -> dict[str, float]:
        """Plain-Python form."""
        return {
            "intercept": float(self.intercept),
            "slope": float(self.slope),
            "residual_std": float(self.residual_std),
        }


def fit_linear(x: ArrayLike, y: ArrayLike, name: str = "trend") -> LinearTrend:
    """Least-squares line y = a + b x through the points.

    One point gives the constant trend y (slope 0, residual_std 0). Two or more
    points whose x are all identical (spread <= 1e-12 of |x|) give the constant
    mean of y, with residual_std the sample standard deviation of y. Otherwise
    residual_std = sqrt(SSR/(n-2)) (0 for two points). ModelError on empty,
    non-finite or mismatched inputs; ``name`` appears in the message.
    """
    xs = floats(f"{name}: x", x)  # type: ignore[arg-type]
    ys = floats(f"{name}: y", y)  # type: ignore[arg-type]
    if xs.size != ys.size:
        raise ModelError(f"{name}: x and y have different lengths ({xs.size} vs {ys.size})")
    n = xs.size
    if n == 1:
        return LinearTrend(intercept=float(ys[0]), slope=0.0, residual_std=0.0)
    x_mean = float(np.mean(xs))
    y_mean = float(np.mean(ys))
    dx = xs - x_mean
    sxx = float(np.dot(dx, dx))
    scale = float(np.max(np.abs(xs)))
    if float(np.ptp(xs)) <= 1e-12 * scale or sxx == 0.0:
        std = float(np.std(ys, ddof=1))
        return LinearTrend(intercept=y_mean, slope=0.0, residual_std=std)
    slope = float(np.dot(dx, ys - y_mean)) / sxx
    intercept = y_mean - slope * x_mean
    resid = ys - (intercept + slope * xs)
    std = math.sqrt(float(np.dot(resid, resid)) / (n - 2)) if n > 2 else 0.0
    if not (math.isfinite(slope) and math.isfinite(intercept)):
        raise ModelError(f"{name}: the least-squares fit is not finite (slope {slope}, intercept {intercept})")
    return LinearTrend(intercept=intercept, slope=slope, residual_std=std)


@dataclass(frozen=True)
class TimeModel:
    """Task time t(f) = offset + length / f [s] at feed f [m/s].

    length [m] (> 0): drilling the plate thickness plus the drill-tip length
    (the caller adds the tip), milling the cut length; offset [s] (finite):
    approach/retract time that does not scale with the feed (0 by default).
    """

    offset: float
    length: float
    residual_std: float = 0.0

    def __post_init__(self) -> None:
        finite("time offset [s]", self.offset)
        positive("cut length [m]", self.length)
        non_negative("time residual_std [s]", self.residual_std)

    @classmethod
    def from_length(cls, length: float, offset: float = 0.0) -> TimeModel:
        """t(f) = offset + length/f from the cut length [m] (drilling: thickness + tip length)."""
        return cls(offset=finite("time offset [s]", offset), length=positive("cut length [m]", length))

    @overload
    def __call__(self, f: float) -> float: ...

    @overload
    def __call__(self, f: NDArray[np.float64]) -> NDArray[np.float64]: ...

    def __call__(self, f: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
        """Task time [s] at feed f [m/s] (float or array)."""
        if isinstance(f, np.ndarray):
            return self.offset + self.length / np.asarray(f, dtype=float)
        return float(self.offset + self.length / float(f))

    def derivative(self, f: float) -> float:
        """dt/df = -length / f^2 [s^2/m]."""
        return -self.length / (float(f) * float(f))

    def to_dict(self) -> dict[str, float]:
        """Plain-Python form."""
        return {"offset": float(self.offset), "length": float(self.length), "residual_std": float(self.residual_std)}


def fit_time_model(feeds: ArrayLike, times: ArrayLike) -> TimeModel:
    """Least-squares fit of t = a + b/f to measured task times [s] at feeds [m/s].

    Needs at least two distinct feeds; b (the cut length [m]) must come out
    > 0, else ModelError ("task times do not decrease with feed").
    """
    f = floats("time-model feeds", feeds)  # type: ignore[arg-type]
    t = floats("time-model task times", times)  # type: ignore[arg-type]
    if f.size != t.size:
        raise ModelError(f"time-model feeds and task times have different lengths ({f.size} vs {t.size})")
    for fi in f:
        positive("time-model feed [m/s]", float(fi))
    for ti in t:
        positive("time-model task time [s]", float(ti))
    if float(np.ptp(f)) <= 1e-12 * float(np.max(f)):
        raise ModelError(f"fit_time_model needs at least two distinct feeds (got {f.tolist()})")
    trend = fit_linear(1.0 / f, t, "task time against 1/feed")
    if trend.slope <= 0.0:
        raise ModelError(
            f"task times do not decrease with feed: t = a + b/f fits b = {trend.slope:g} m (must be > 0) "
            f"for feeds {f.tolist()} m/s and times {t.tolist()} s"
        )
    return TimeModel(offset=trend.intercept, length=trend.slope, residual_std=trend.residual_std)


@dataclass(frozen=True, eq=False)
class JointTorqueLimit:
    """Joint torques while cutting at one pose, against the joints' effort limits.

    With the cutting force F [N] (magnitude, opposing the feed n_v) and cutting
    torque T [N m] (magnitude, opposing the spindle about n_omega), the motors
    hold tau = gravity + F * force_column + T * torque_column [N m], where
    gravity = g(q) (6,), force_column = J^T [n_v; 0] and torque_column =
    J^T [0; n_omega] (J the 6x6 world-frame Jacobian [v; omega] of the TCP).
    effort_max (6,) > 0 [N m]; joint_names a tuple of 6 names.
    """

    gravity: NDArray[np.float64]
    force_column: NDArray[np.float64]
    torque_column: NDArray[np.float64]
    effort_max: NDArray[np.float64]
    joint_names: tuple[str, ...] = JOINT_NAMES

    def __post_init__(self) -> None:
        for name in ("gravity", "force_column", "torque_column", "effort_max"):
            arr = vector(f"joint limit {name}", getattr(self, name), 6).copy()
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if np.any(self.effort_max <= 0.0):
            raise ModelError(f"joint limit effort_max must be > 0 [N m] (got {self.effort_max.tolist()})")
        names = tuple(self.joint_names)
        if len(names) != 6 or not all(isinstance(n, str) and n for n in names) or len(set(names)) != 6:
            raise ModelError(f"joint limit joint_names must be 6 distinct non-empty strings (got {names!r})")
        object.__setattr__(self, "joint_names", names)

    @classmethod
    def from_jacobian(
        cls,
        jacobian: ArrayLike,
        feed_direction: ArrayLike,
        tool_axis: ArrayLike,
        gravity: ArrayLike,
        effort_max: ArrayLike,
        joint_names: Sequence[str] = JOINT_NAMES,
    ) -> JointTorqueLimit:
        """Columns from the 6x6 world-frame TCP Jacobian J ([v; omega] = J qdot) and unit n_v, n_omega."""
        try:
            jac = np.asarray(jacobian, dtype=float)
        except (TypeError, ValueError):
            raise ModelError(f"jacobian must be a 6x6 array of numbers (got {jacobian!r})") from None
        if jac.shape != (6, 6) or not np.all(np.isfinite(jac)):
            raise ModelError(f"jacobian must be a finite 6x6 array (got shape {jac.shape})")
        n_v = vector("feed direction", feed_direction, 3)
        n_w = vector("tool axis", tool_axis, 3)
        for label, v in (("feed direction", n_v), ("tool axis", n_w)):
            norm = float(np.linalg.norm(v))
            if abs(norm - 1.0) > 1e-6:
                raise ModelError(f"{label} must be a unit vector (|n| = {norm:g})")
        zero = np.zeros(3)
        return cls(
            gravity=np.asarray(gravity, dtype=float),
            force_column=jac.T @ np.concatenate([n_v, zero]),
            torque_column=jac.T @ np.concatenate([zero, n_w]),
            effort_max=np.asarray(effort_max, dtype=float),
            joint_names=tuple(joint_names),
        )

    def torques(self, force: float, torque: float) -> NDArray[np.float64]:
        """tau = gravity + F force_column + T torque_column [N m] (6,)."""
        return self.gravity + float(force) * self.force_column + float(torque) * self.torque_column

    def margin(self, force: float, torque: float) -> tuple[float, str]:
        """min_i (effort_max_i - |tau_i|) [N m] and the name of that joint (negative: over the limit)."""
        m = self.effort_max - np.abs(self.torques(force, torque))
        i = int(np.argmin(m))
        return float(m[i]), self.joint_names[i]

    def load_scale(self, force: float, torque: float) -> float:
        """The largest s >= 0 with every |tau_i(s F, s T)| <= effort_max_i (inf if the load moves no joint).

        0 when gravity alone is over a limit. s < 1: the load (F, T) must shrink by s.
        """
        load = float(force) * self.force_column + float(torque) * self.torque_column
        scale = math.inf
        for g, b, m in zip(self.gravity, load, self.effort_max, strict=True):
            if abs(g) > m:
                return 0.0
            if b > 0.0:
                scale = min(scale, (m - g) / b)
            elif b < 0.0:
                scale = min(scale, (-m - g) / b)
        return float(scale)

    def to_dict(self) -> dict[str, Any]:
        """Plain-Python form."""
        return {
            "gravity": [float(v) for v in self.gravity],
            "force_column": [float(v) for v in self.force_column],
            "torque_column": [float(v) for v in self.torque_column],
            "effort_max": [float(v) for v in self.effort_max],
            "joint_names": list(self.joint_names),
        }


def _json_float(x: float | None) -> float | None:
    """float(x), or None for None / inf / nan (JSON has neither)."""
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


@dataclass(frozen=True)
class FeedOptimization:
    """Result of :func:`optimize_feed`. Feeds in m/s, objective dimensionless.

    optimal_feed / optimal_objective: the continuous constrained optimum.
    best_tested_feed: the tested feed with the lowest O evaluated from that
    trial's measured M*, I* and task time (time model if the trial has none),
    normalised with the same maxima; among the tested feeds inside the range
    that meet the constraints when there is one (best_tested_feasible True),
    else among all tested feeds (best_tested_feasible False).
    feeds, objective, feasible: the grid curve. active_constraint: "force",
    "torque", "joint_torque:<joint>" or None; at_bound: "f_min", "f_max" or
    None. constraints_checked / constraints_unchecked: names of the eq-25
    constraints that were / could not be enforced; notes: why, and other caveats.
    """

    optimal_feed: float
    optimal_objective: float
    best_tested_feed: float
    best_tested_objective: float
    best_tested_feasible: bool
    tested_feeds: tuple[float, ...]
    tested_objective: tuple[float, ...]
    feeds: tuple[float, ...]
    objective: tuple[float, ...]
    feasible: tuple[bool, ...]
    beta: float
    f_min: float
    f_max: float
    active_constraint: str | None
    at_bound: str | None
    feasible_min_feed: float
    feasible_max_feed: float
    constraints_checked: tuple[str, ...]
    constraints_unchecked: tuple[str, ...]
    mass_trend: LinearTrend
    inertia_trend: LinearTrend
    time_model: TimeModel
    t_max: float
    mass_max: float
    inertia_max: float
    force_max: float
    torque_max: float
    force_trend: LinearTrend | None = None
    torque_trend: LinearTrend | None = None
    force_at_optimum: float | None = None
    torque_at_optimum: float | None = None
    joint_margin_at_optimum: float | None = None
    limiting_joint: str | None = None
    notes: tuple[str, ...] = field(default_factory=tuple)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able Python: floats, bools, lists, str, None (inf/nan -> None)."""
        return {
            "optimal_feed": float(self.optimal_feed),
            "optimal_objective": float(self.optimal_objective),
            "best_tested_feed": float(self.best_tested_feed),
            "best_tested_objective": float(self.best_tested_objective),
            "best_tested_feasible": bool(self.best_tested_feasible),
            "tested_feeds": [float(v) for v in self.tested_feeds],
            "tested_objective": [float(v) for v in self.tested_objective],
            "feeds": [float(v) for v in self.feeds],
            "objective": [float(v) for v in self.objective],
            "feasible": [bool(v) for v in self.feasible],
            "beta": float(self.beta),
            "f_min": float(self.f_min),
            "f_max": float(self.f_max),
            "active_constraint": self.active_constraint,
            "at_bound": self.at_bound,
            "feasible_min_feed": float(self.feasible_min_feed),
            "feasible_max_feed": float(self.feasible_max_feed),
            "constraints_checked": list(self.constraints_checked),
            "constraints_unchecked": list(self.constraints_unchecked),
            "mass_trend": self.mass_trend.to_dict(),
            "inertia_trend": self.inertia_trend.to_dict(),
            "time_model": self.time_model.to_dict(),
            "t_max": float(self.t_max),
            "mass_max": float(self.mass_max),
            "inertia_max": float(self.inertia_max),
            "force_max": _json_float(self.force_max),
            "torque_max": _json_float(self.torque_max),
            "force_trend": None if self.force_trend is None else self.force_trend.to_dict(),
            "torque_trend": None if self.torque_trend is None else self.torque_trend.to_dict(),
            "force_at_optimum": _json_float(self.force_at_optimum),
            "torque_at_optimum": _json_float(self.torque_at_optimum),
            "joint_margin_at_optimum": _json_float(self.joint_margin_at_optimum),
            "limiting_joint": self.limiting_joint,
            "notes": list(self.notes),
        }


# --------------------------------------------------------------------------- internals


@dataclass(frozen=True)
class _Objective:
    """O(f) of eq 24 with fixed normalisation maxima."""

    beta: float
    time_model: TimeModel
    mass_trend: LinearTrend
    inertia_trend: LinearTrend
    t_max: float
    mass_max: float
    inertia_max: float

    def terms(self, t: float, mass: float, inertia: float) -> float:
        """O from a task time [s], M* [kg] and I* [kg m^2]."""
        e = ((mass, self.mass_max), (inertia, self.inertia_max))
        return sum(t / self.t_max + self.beta * ei / emax for ei, emax in e) / _S

    def __call__(self, f: float) -> float:
        """O(f) at feed f [m/s]."""
        return self.terms(self.time_model(f), max(self.mass_trend(f), 0.0), max(self.inertia_trend(f), 0.0))

    def curve(self, f: NDArray[np.float64]) -> NDArray[np.float64]:
        """O over an array of feeds."""
        t = self.time_model(f) / self.t_max
        m = np.maximum(self.mass_trend(f), 0.0) / self.mass_max
        i = np.maximum(self.inertia_trend(f), 0.0) / self.inertia_max
        return ((t + self.beta * m) + (t + self.beta * i)) / _S

    def derivative(self, f: float) -> float:
        """dO/df (M*, I* clipped at 0 contribute nothing where clipped)."""
        dm = self.mass_trend.slope if self.mass_trend(f) > 0.0 else 0.0
        di = self.inertia_trend.slope if self.inertia_trend(f) > 0.0 else 0.0
        dt = self.time_model.derivative(f) / self.t_max
        return ((dt + self.beta * dm / self.mass_max) + (dt + self.beta * di / self.inertia_max)) / _S


@dataclass(frozen=True)
class _Constraints:
    """The eq-25 constraints that can be checked."""

    force_trend: LinearTrend | None
    torque_trend: LinearTrend | None
    force_max: float
    torque_max: float
    joint_limit: JointTorqueLimit | None
    check_force: bool
    check_torque: bool
    check_joint: bool

    def force(self, f: float) -> float | None:
        """Predicted cutting force magnitude [N] at f (None: unknown)."""
        return None if self.force_trend is None else max(self.force_trend(f), 0.0)

    def torque(self, f: float) -> float | None:
        """Predicted cutting torque magnitude [N m] at f (None: unknown)."""
        return None if self.torque_trend is None else max(self.torque_trend(f), 0.0)

    def violated(self, f: float, force: float | None = None, torque: float | None = None) -> list[str]:
        """Names of the violated constraints at f (measured force/torque override the trends)."""
        fc = self.force(f) if force is None else force
        tc = self.torque(f) if torque is None else torque
        out: list[str] = []
        if self.check_force and fc is not None and fc > self.force_max:
            out.append("force")
        if self.check_torque and tc is not None and tc > self.torque_max:
            out.append("torque")
        if self.check_joint and self.joint_limit is not None and fc is not None and tc is not None:
            m, joint = self.joint_limit.margin(fc, tc)
            if m < 0.0:
                out.append(f"joint_torque:{joint}")
        return out

    def ok(self, f: float) -> bool:
        """True if f meets every checked constraint."""
        return not self.violated(f)


def _bisect_boundary(ok: Callable[[float], bool], good: float, bad: float) -> tuple[float, float]:
    """Shrink [good, bad] (ok(good), not ok(bad)) to ~_RTOL; return (feasible end, infeasible end)."""
    for _ in range(_MAX_ITER):
        if abs(bad - good) <= _RTOL * max(abs(good), abs(bad)) * 1e-3:
            break
        mid = 0.5 * (good + bad)
        if mid in (good, bad):
            break
        if ok(mid):
            good = mid
        else:
            bad = mid
    return good, bad


def _golden_section(fun: Callable[[float], float], a: float, b: float) -> float:
    """Minimiser of a unimodal ``fun`` on [a, b] by golden-section search to ~_RTOL relative."""
    if b <= a:
        return a
    c = b - _GOLDEN * (b - a)
    d = a + _GOLDEN * (b - a)
    fc, fd = fun(c), fun(d)
    for _ in range(_MAX_ITER):
        if (b - a) <= _RTOL * max(abs(a), abs(b)):
            break
        if fc <= fd:
            b, d, fd = d, c, fc
            c = b - _GOLDEN * (b - a)
            fc = fun(c)
        else:
            a, c, fc = c, d, fd
            d = a + _GOLDEN * (b - a)
            fd = fun(d)
    return c if fc <= fd else d


def _polish(obj: _Objective, x: float, lo: float, hi: float) -> float:
    """Bisection on the sign of dO/df around x (O is flat at the minimum, so values alone stop at ~1e-8)."""
    width = max(1e-6 * abs(x), 4.0 * _RTOL * abs(x))
    a, b = max(lo, x - width), min(hi, x + width)
    if b == hi and obj.derivative(hi) <= 0.0:
        return hi  # O still falling at the upper end (O is convex in f)
    if a == lo and obj.derivative(lo) >= 0.0:
        return lo
    if not (a < b and obj.derivative(a) < 0.0 < obj.derivative(b)):
        return x
    for _ in range(_MAX_ITER):
        mid = 0.5 * (a + b)
        if mid in (a, b) or (b - a) <= 1e-3 * _RTOL * abs(mid):
            break
        if obj.derivative(mid) < 0.0:
            a = mid
        else:
            b = mid
    return 0.5 * (a + b)


def _segment(ok_grid: NDArray[np.bool_], k: int) -> tuple[int, int]:
    """First and last index of the run of feasible grid points containing k."""
    i = k
    while i > 0 and ok_grid[i - 1]:
        i -= 1
    j = k
    while j < ok_grid.size - 1 and ok_grid[j + 1]:
        j += 1
    return i, j


def _infeasible_message(cons: _Constraints, grid: NDArray[np.float64], f_min: float, f_max: float) -> str:
    """Why no feed in the range is feasible: each constraint's best value against its limit."""
    parts: list[str] = []
    if cons.check_force and cons.force_trend is not None:
        fs = np.maximum(cons.force_trend(grid), 0.0)
        k = int(np.argmin(fs))
        parts.append(
            f"force: the smallest predicted cutting force in the range is {fs[k]:.6g} N at {grid[k]:.6g} m/s "
            f"({'>' if fs[k] > cons.force_max else '<='} force_max {cons.force_max:.6g} N)"
        )
    if cons.check_torque and cons.torque_trend is not None:
        ts = np.maximum(cons.torque_trend(grid), 0.0)
        k = int(np.argmin(ts))
        parts.append(
            f"torque: the smallest predicted cutting torque in the range is {ts[k]:.6g} N m at {grid[k]:.6g} m/s "
            f"({'>' if ts[k] > cons.torque_max else '<='} torque_max {cons.torque_max:.6g} N m)"
        )
    if cons.check_joint and cons.joint_limit is not None:
        best = (-math.inf, "", 0.0)
        for f in grid:
            fc, tc = cons.force(float(f)), cons.torque(float(f))
            if fc is None or tc is None:
                continue
            m, joint = cons.joint_limit.margin(fc, tc)
            if m > best[0]:
                best = (m, joint, float(f))
        parts.append(
            f"joint_torque: the largest joint-torque margin in the range is {best[0]:.6g} N m "
            f"({best[1]} at {best[2]:.6g} m/s; must be >= 0)"
        )
    return f"no feed in [{f_min:.6g}, {f_max:.6g}] m/s meets the constraints (eq 25): " + "; ".join(parts)


def _check_samples(samples: int) -> int:
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not 3 <= int(samples) <= 10_000_000:
        raise ModelError(f"samples must be an integer in [3, 1e7] (got {samples!r})")
    return int(samples)


# --------------------------------------------------------------------------- optimisation


def optimize_feed(
    trials: Sequence[FeedTrial],
    *,
    beta: float = 1.0,
    f_min: float | None = None,
    f_max: float | None = None,
    time_model: TimeModel,
    force_max: float = math.inf,
    torque_max: float = math.inf,
    force_trend: LinearTrend | None = None,
    torque_trend: LinearTrend | None = None,
    joint_limit: JointTorqueLimit | None = None,
    samples: int = 401,
) -> FeedOptimization:
    """Optimal feed [m/s] of eq 24 subject to eq 25 over [f_min, f_max].

    trials: tested feeds with their M*, I* (and optionally task time, force,
    torque); M*(f) and I*(f) are least-squares lines through them (constant
    with a single tested feed). beta >= 0 weighs the environment against the
    task time (larger beta -> lower feed). f_min/f_max [m/s] default to the
    smallest/largest tested feed. time_model gives t(f) [s]. force_max [N] and
    torque_max [N m] (inf: no limit) bound the cutting force/torque predicted
    by force_trend/torque_trend, which default to lines fitted to the trials'
    force/torque when every trial has them; joint_limit additionally requires
    every joint torque within its effort limit. A constraint without the data
    to check it is listed in ``constraints_unchecked``. ``samples`` grid points.

    Raises ModelError on invalid input or when no feed in the range is feasible.
    """
    trial_list = list(trials)
    if not trial_list:
        raise ModelError("optimize_feed needs at least one FeedTrial (got none)")
    for i, tr in enumerate(trial_list):
        if not isinstance(tr, FeedTrial):
            raise ModelError(f"trials[{i}] must be a FeedTrial (got {type(tr).__name__})")
    if not isinstance(time_model, TimeModel):
        raise ModelError(f"time_model must be a TimeModel (got {type(time_model).__name__})")
    beta_v = non_negative("beta", beta)
    n_grid = _check_samples(samples)
    fmax_force = positive_or_inf("force_max [N]", force_max)
    tmax_torque = positive_or_inf("torque_max [N m]", torque_max)
    for label, tr_ in (("force_trend", force_trend), ("torque_trend", torque_trend)):
        if tr_ is not None and not isinstance(tr_, LinearTrend):
            raise ModelError(f"{label} must be a LinearTrend or None (got {type(tr_).__name__})")
    if joint_limit is not None and not isinstance(joint_limit, JointTorqueLimit):
        raise ModelError(f"joint_limit must be a JointTorqueLimit or None (got {type(joint_limit).__name__})")

    tested = np.array([tr.feed_rate for tr in trial_list], dtype=float)
    lo_f = float(np.min(tested)) if f_min is None else positive("f_min [m/s]", f_min)
    hi_f = float(np.max(tested)) if f_max is None else positive("f_max [m/s]", f_max)
    if not lo_f < hi_f:
        hint = " (a single tested feed: give f_min and f_max)" if float(np.ptp(tested)) == 0.0 else ""
        raise ModelError(f"f_min must be < f_max (got f_min {lo_f:.6g} m/s, f_max {hi_f:.6g} m/s){hint}")

    notes: list[str] = []
    distinct = float(np.ptp(tested)) > 1e-12 * float(np.max(tested))
    if not distinct:
        notes.append("a single tested feed: M*, I* (and force/torque trends) are taken as constant")
    if lo_f < float(np.min(tested)) * (1 - 1e-12) or hi_f > float(np.max(tested)) * (1 + 1e-12):
        notes.append(
            f"the range [{lo_f:.6g}, {hi_f:.6g}] m/s extrapolates the trends beyond the tested feeds "
            f"[{float(np.min(tested)):.6g}, {float(np.max(tested)):.6g}] m/s"
        )

    mass_trend = fit_linear(tested, [tr.effective_mass for tr in trial_list], "effective mass against feed")
    inertia_trend = fit_linear(tested, [tr.effective_inertia for tr in trial_list], "effective inertia against feed")
    if force_trend is None and all(tr.force is not None for tr in trial_list):
        forces = [tr.force for tr in trial_list if tr.force is not None]
        force_trend = fit_linear(tested, forces, "cutting force against feed")
    if torque_trend is None and all(tr.torque is not None for tr in trial_list):
        torques = [tr.torque for tr in trial_list if tr.torque is not None]
        torque_trend = fit_linear(tested, torques, "cutting torque against feed")

    # --- normalisation maxima over the candidate range (linear / monotone: at the ends)
    ends = np.array([lo_f, hi_f])
    t_ends = time_model(ends)
    if float(np.min(t_ends)) <= 0.0:
        raise ModelError(
            f"time_model gives a non-positive task time in the range (t({lo_f:.6g}) = {t_ends[0]:.6g} s, "
            f"t({hi_f:.6g}) = {t_ends[1]:.6g} s)"
        )
    t_max = float(np.max(t_ends))
    mass_max = float(np.max(np.maximum(mass_trend(ends), 0.0)))
    inertia_max = float(np.max(np.maximum(inertia_trend(ends), 0.0)))
    for label, emax in (("effective mass", mass_max), ("effective inertia", inertia_max)):
        if emax <= 0.0:
            raise ModelError(f"the {label} trend is <= 0 over the whole range [{lo_f:.6g}, {hi_f:.6g}] m/s")
    for label, trend in (("effective mass", mass_trend), ("effective inertia", inertia_trend)):
        if float(np.min(trend(ends))) < 0.0:
            notes.append(f"the {label} trend goes below 0 in the range; it is clipped at 0")

    # --- which eq-25 constraints can be checked
    checked: list[str] = []
    unchecked: list[str] = []
    check_force = check_torque = check_joint = False
    if math.isfinite(fmax_force):
        if force_trend is None:
            unchecked.append("force")
            notes.append("force limit not checked: no force_trend given and not every trial has a force")
        else:
            check_force = True
            checked.append("force")
    if math.isfinite(tmax_torque):
        if torque_trend is None:
            unchecked.append("torque")
            notes.append("torque limit not checked: no torque_trend given and not every trial has a torque")
        else:
            check_torque = True
            checked.append("torque")
    if joint_limit is not None:
        if force_trend is None or torque_trend is None:
            unchecked.append("joint_torque")
            notes.append("joint-torque limit not checked: it needs both the force and the torque trend")
        else:
            check_joint = True
            checked.append("joint_torque")
    cons = _Constraints(
        force_trend=force_trend,
        torque_trend=torque_trend,
        force_max=fmax_force,
        torque_max=tmax_torque,
        joint_limit=joint_limit,
        check_force=check_force,
        check_torque=check_torque,
        check_joint=check_joint,
    )
    obj = _Objective(
        beta=beta_v,
        time_model=time_model,
        mass_trend=mass_trend,
        inertia_trend=inertia_trend,
        t_max=t_max,
        mass_max=mass_max,
        inertia_max=inertia_max,
    )

    # --- grid, feasible interval, continuous optimum
    grid = np.linspace(lo_f, hi_f, n_grid)
    grid[0], grid[-1] = lo_f, hi_f
    curve = obj.curve(grid)
    ok_grid = np.array([cons.ok(float(f)) for f in grid], dtype=bool)
    if not bool(np.any(ok_grid)):
        raise ModelError(_infeasible_message(cons, grid, lo_f, hi_f))

    feas_idx = np.flatnonzero(ok_grid)
    k = int(feas_idx[np.argmin(curve[feas_idx])])
    i0, i1 = _segment(ok_grid, k)
    seg_lo, below = (lo_f, None) if i0 == 0 else _bisect_boundary(cons.ok, float(grid[i0]), float(grid[i0 - 1]))
    seg_hi, above = (
        (hi_f, None) if i1 == n_grid - 1 else _bisect_boundary(cons.ok, float(grid[i1]), float(grid[i1 + 1]))
    )
    a = seg_lo if k == i0 else float(grid[k - 1])
    b = seg_hi if k == i1 else float(grid[k + 1])
    x = _polish(obj, _golden_section(obj, a, b), seg_lo, seg_hi)
    x = min(max(x, seg_lo), seg_hi)
    o_x = obj(x)
    # an optimum at the end of the feasible interval is reported exactly there
    tol = 4.0 * np.finfo(float).eps * max(abs(o_x), 1.0)
    for end in (seg_lo, seg_hi):
        o_end = obj(end)
        if o_end <= o_x + tol and (o_end < o_x or abs(x - end) <= 1e-9 * abs(end)):
            x, o_x = end, o_end

    active: str | None = None
    at_bound: str | None = None
    if x == lo_f:
        at_bound = "f_min"
    elif x == hi_f:
        at_bound = "f_max"
    if x == seg_hi and above is not None:
        active = next(iter(cons.violated(above)), None)
    elif x == seg_lo and below is not None:
        active = next(iter(cons.violated(below)), None)

    last_ok = int(feas_idx[-1])
    first_ok = int(feas_idx[0])
    feasible_max = (
        hi_f if last_ok == n_grid - 1 else _bisect_boundary(cons.ok, float(grid[last_ok]), float(grid[last_ok + 1]))[0]
    )
    feasible_min = (
        lo_f if first_ok == 0 else _bisect_boundary(cons.ok, float(grid[first_ok]), float(grid[first_ok - 1]))[0]
    )
    if feas_idx.size != (feas_idx[-1] - feas_idx[0] + 1):
        notes.append("the feasible feeds form more than one interval; the optimum is in the best one")

    # --- tested feeds: O from the measured M*, I*, time (time model when a trial has none)
    tested_obj: list[float] = []
    admissible: list[bool] = []
    for tr in trial_list:
        t_tr = tr.task_time if tr.task_time is not None else time_model(tr.feed_rate)
        tested_obj.append(obj.terms(t_tr, tr.effective_mass, tr.effective_inertia))
        inside = lo_f * (1 - 1e-12) <= tr.feed_rate <= hi_f * (1 + 1e-12)
        admissible.append(inside and not cons.violated(tr.feed_rate, tr.force, tr.torque))
    pool = [i for i, ok in enumerate(admissible) if ok] or list(range(len(trial_list)))
    best_i = min(pool, key=lambda i: tested_obj[i])
    if not any(admissible):
        notes.append("no tested feed inside the range meets the constraints; best_tested_feed is over all of them")

    f_opt = cons.force(x)
    t_opt = cons.torque(x)
    margin: float | None = None
    joint: str | None = None
    if joint_limit is not None and f_opt is not None and t_opt is not None:
        margin, joint = joint_limit.margin(f_opt, t_opt)

    return FeedOptimization(
        optimal_feed=float(x),
        optimal_objective=float(o_x),
        best_tested_feed=float(trial_list[best_i].feed_rate),
        best_tested_objective=float(tested_obj[best_i]),
        best_tested_feasible=bool(admissible[best_i]),
        tested_feeds=tuple(float(v) for v in tested),
        tested_objective=tuple(float(v) for v in tested_obj),
        feeds=tuple(float(v) for v in grid),
        objective=tuple(float(v) for v in curve),
        feasible=tuple(bool(v) for v in ok_grid),
        beta=beta_v,
        f_min=lo_f,
        f_max=hi_f,
        active_constraint=active,
        at_bound=at_bound,
        feasible_min_feed=float(feasible_min),
        feasible_max_feed=float(feasible_max),
        constraints_checked=tuple(checked),
        constraints_unchecked=tuple(unchecked),
        mass_trend=mass_trend,
        inertia_trend=inertia_trend,
        time_model=time_model,
        t_max=t_max,
        mass_max=mass_max,
        inertia_max=inertia_max,
        force_max=fmax_force,
        torque_max=tmax_torque,
        force_trend=force_trend,
        torque_trend=torque_trend,
        force_at_optimum=f_opt,
        torque_at_optimum=t_opt,
        joint_margin_at_optimum=margin,
        limiting_joint=joint,
        notes=tuple(notes),
    )


def objective_curves(
    trials: Sequence[FeedTrial],
    betas: Iterable[float],
    *,
    f_min: float | None = None,
    f_max: float | None = None,
    time_model: TimeModel,
    force_max: float = math.inf,
    torque_max: float = math.inf,
    force_trend: LinearTrend | None = None,
    torque_trend: LinearTrend | None = None,
    joint_limit: JointTorqueLimit | None = None,
    samples: int = 401,
) -> dict[float, FeedOptimization]:
    """:func:`optimize_feed` for each beta (same range and constraints): {beta: result}, for plots like Fig. 14."""
    out: dict[float, FeedOptimization] = {}
    for beta in betas:
        b = non_negative("beta", beta)
        out[b] = optimize_feed(
            trials,
            beta=b,
            f_min=f_min,
            f_max=f_max,
            time_model=time_model,
            force_max=force_max,
            torque_max=torque_max,
            force_trend=force_trend,
            torque_trend=torque_trend,
            joint_limit=joint_limit,
            samples=samples,
        )
    if not out:
        raise ModelError("objective_curves needs at least one beta (got none)")
    return out
