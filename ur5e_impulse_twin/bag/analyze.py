"""Offline analysis of machining bags: per run M*, I*; across runs trends, optimum feed, validation.

Per run (:func:`analyze_run`): engagement phases, chip windows, measured impulses and
the robot-compensated M*, I* with uncertainty (``core.estimator``), and the error
against the ground truth a synthetic bag carries. Across runs (:func:`analyze`):
runs grouped by task, material, tool and spindle speed; M*, I* against feed (the
paper's Figs. 12-13) from the group's calibration (rigid) runs, or all its runs if
it has none; the eq-24 optimum for several beta (Figs. 14-15), also from the
ground truth when every run has one; and for free-robot runs of a calibrated
group, the eq-23 prediction per chip window with the live robot term against the
measurement (Figs. 17-19).
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..core.errors import ModelError, TwinError
from ..core.estimator import EstimationError, RunEstimate, RunFacts, estimate_run
from ..core.impulse import generalized_impulse, robot_term
from ..core.optimize import FeedOptimization, FeedTrial, LinearTrend, TimeModel, fit_linear, optimize_feed
from ..core.robot import UR5eModel
from ..core.tool import load_tool_setup
from .load import facts_problem, load_run

Array = NDArray[np.float64]
BETAS: tuple[float, ...] = (0.5, 1.0, 2.0)


@dataclass(frozen=True)
class RunResult:
    """One bag's analysis (``estimate`` None with ``error`` set when it could not be estimated)."""

    path: str
    name: str
    facts: dict[str, Any]
    duration: float
    messages: int
    estimate: RunEstimate | None
    error: str | None = None
    problems: tuple[str, ...] = ()
    skipped_joint_states: int = 0
    joint_time: Array | None = field(default=None, repr=False)
    position: Array | None = field(default=None, repr=False)

    @property
    def truth(self) -> Mapping[str, float] | None:
        """Ground truth of a synthetic run."""
        gt = self.facts.get("ground_truth")
        return gt if isinstance(gt, Mapping) else None

    def errors(self) -> dict[str, float] | None:
        """Relative error of M*, I* against the ground truth (None without one)."""
        gt, est = self.truth, self.estimate
        if gt is None or est is None:
            return None
        return {
            "effective_mass": est.effective_mass / gt["effective_mass"] - 1.0,
            "effective_inertia": est.effective_inertia / gt["effective_inertia"] - 1.0,
        }

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able summary (SI units)."""
        est = self.estimate
        out: dict[str, Any] = {
            "bag": self.path,
            "name": self.name,
            "task": self.facts.get("task"),
            "rpm": self.facts.get("rpm"),
            "robot": self.facts.get("robot"),
            "material": self.facts.get("material"),
            "duration": self.duration,
            "messages": self.messages,
            "error": self.error,
            "problems": list(self.problems),
            "skipped_joint_states": self.skipped_joint_states,
        }
        if est is None:
            return out
        out.update(
            {
                "feed": est.feed_rate,
                "feed_source": est.feed_rate_source,
                "commanded_feed": self.facts.get("feed_rate"),
                "phases": {k: list(v) for k, v in est.phases.items()},
                "chip_windows": est.chip_windows,
                "chips_per_window": est.windows.chips,
                "contact_time": est.contact_time,
                "chip_speed": est.chip_speed,
                "angular_speed": est.angular_speed,
                "linear_impulse": est.linear_impulse,
                "linear_impulse_std": est.linear_impulse_std,
                "angular_impulse": est.angular_impulse,
                "angular_impulse_std": est.angular_impulse_std,
                "mean_force": est.mean_force,
                "mean_torque": est.mean_torque,
                "effective_mass": est.effective_mass,
                "effective_mass_std": est.effective_mass_std,
                "effective_inertia": est.effective_inertia,
                "effective_inertia_std": est.effective_inertia_std,
                "mass_conditioning": est.mass_conditioning,
                "manipulability": est.manipulability,
                "robot_term": est.robot_term.tolist(),
                "saturated_samples": est.saturated_samples,
                "notes": list(est.notes),
            }
        )
        if self.truth is not None:
            out["ground_truth"] = {
                "effective_mass": self.truth["effective_mass"],
                "effective_inertia": self.truth["effective_inertia"],
            }
            out["error_vs_truth"] = self.errors()
        return out


def _name(path: str) -> str:
    return Path(path).name or str(path)


def analyze_run(path: str | os.PathLike[str], overrides: Mapping[str, Any] | None = None) -> RunResult:
    """Load and estimate one bag; an estimation failure is recorded, a bag error raised."""
    loaded = load_run(path)
    facts = dict(loaded.facts)
    if overrides:
        facts.update({k: v for k, v in overrides.items() if v is not None})
    info = loaded.info
    problems = list(loaded.problems)
    if "tool_mass" not in facts and facts.get("task") in ("drilling", "milling"):
        setup = load_tool_setup(str(facts["task"]))
        facts.update(
            tool_mass=setup.payload.mass,
            tool_com=list(setup.payload.com),
            tool_inertia=list(setup.payload.inertia),
            tcp=list(setup.payload.tcp),
        )
        problems.append(f"no tool payload given: using the default {setup.name} (config)")
    base: dict[str, Any] = {
        "path": str(path),
        "name": _name(str(path)),
        "facts": facts,
        "duration": info.duration_s,
        "messages": info.message_count,
        "problems": tuple(problems),
        "skipped_joint_states": loaded.skipped_joint_states,
    }
    try:
        run_facts = RunFacts.from_dict(facts, where=f"bag '{path}'")
        problem = facts_problem(facts)  # the bag's facts are checked on loading, these include the overrides
        if problem:
            raise EstimationError(problem)
        est = estimate_run(loaded.signals, run_facts)
    except (EstimationError, ModelError) as exc:
        text = str(exc)
        return RunResult(estimate=None, error=text if str(path) in text else f"bag '{path}': {text}", **base)
    return RunResult(
        estimate=est,
        joint_time=loaded.signals.joint_time,
        position=loaded.signals.position,
        **base,
    )


@dataclass(frozen=True)
class Validation:
    """eq-23 prediction per chip window against the measurement of one free-robot run."""

    run: str
    feed: float
    time: Array  # window centres, s from the run's start
    measured_linear: Array
    measured_angular: Array
    predicted_linear: Array  # NaN outside full engagement
    predicted_angular: Array
    effective_mass: float  # from the calibration trend at this feed
    effective_inertia: float

    def _err(self, pred: Array, meas: Array) -> dict[str, float]:
        ok = np.isfinite(pred)
        d = pred[ok] - meas[ok]
        return {
            "mean_abs_error": float(np.mean(np.abs(d))),
            "rms_error": float(np.sqrt(np.mean(d * d))),
            "mean_predicted": float(np.mean(pred[ok])),
            "mean_measured": float(np.mean(meas[ok])),
            "error_of_means": float(np.mean(pred[ok]) - np.mean(meas[ok])),
        }

    def to_dict(self) -> dict[str, Any]:
        """Errors in N s (linear) and N m s (angular)."""
        return {
            "run": self.run,
            "feed": self.feed,
            "effective_mass": self.effective_mass,
            "effective_inertia": self.effective_inertia,
            "windows": int(np.isfinite(self.predicted_linear).sum()),
            "linear": self._err(self.predicted_linear, self.measured_linear),
            "angular": self._err(self.predicted_angular, self.measured_angular),
        }


@dataclass(frozen=True)
class Group:
    """Runs of one task, material, tool and spindle speed."""

    key: tuple[str, str, float, int, float]  # task, material, rpm, teeth, diameter
    runs: tuple[RunResult, ...]
    calibration: tuple[RunResult, ...]  # the runs the trends are fitted to
    mass_trend: LinearTrend | None
    inertia_trend: LinearTrend | None
    optimizations: dict[float, FeedOptimization]
    truth_optimizations: dict[float, FeedOptimization]
    validations: tuple[Validation, ...]
    notes: tuple[str, ...]

    @property
    def label(self) -> str:
        """e.g. 'drilling ABS 1200 rpm'."""
        task, material, rpm, _, _ = self.key
        return f"{task} {material} {rpm:g} rpm"

    @property
    def recommended_feed(self) -> float | None:
        """eq-24 optimum at beta = 1 [m/s]."""
        opt = self.optimizations.get(1.0)
        return opt.optimal_feed if opt else None

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able summary."""
        task, material, rpm, teeth, diameter = self.key
        truth = self.truth_optimizations.get(1.0)
        rec = self.recommended_feed
        return {
            "task": task,
            "material": material,
            "rpm": rpm,
            "teeth": teeth,
            "diameter": diameter,
            "runs": [r.name for r in self.runs],
            "calibration_runs": [r.name for r in self.calibration],
            "mass_trend": None if self.mass_trend is None else self.mass_trend.to_dict(),
            "inertia_trend": None if self.inertia_trend is None else self.inertia_trend.to_dict(),
            "recommended_feed": rec,
            "recommended_feed_truth": None if truth is None else truth.optimal_feed,
            "recommended_feed_error": None if truth is None or rec is None else rec / truth.optimal_feed - 1.0,
            "optimizations": {str(b): o.to_dict() for b, o in self.optimizations.items()},
            "validations": [v.to_dict() for v in self.validations],
            "notes": list(self.notes),
        }


def _group_key(r: RunResult) -> tuple[str, str, float, int, float]:
    f = r.facts
    return (
        str(f.get("task")),
        str(f.get("material", "unknown")),
        float(f.get("rpm", 0.0)),
        int(f.get("teeth", 0)),
        float(f.get("diameter", 0.0)),
    )


def _task_length(facts: Mapping[str, Any]) -> float | None:
    if facts.get("task_length") is not None:
        return float(facts["task_length"])
    if facts.get("thickness") is None:
        return None
    if facts.get("task") == "drilling":
        return float(facts["thickness"]) + float(facts.get("tip_length", 0.0) or 0.0)
    return float(facts.get("cut_length") or facts["thickness"])


def _optimize(
    trials: list[FeedTrial], length: float, facts: Mapping[str, Any], betas: Sequence[float]
) -> dict[float, FeedOptimization]:
    tm = TimeModel.from_length(length)
    force_max = float(facts.get("force_range", math.inf))
    torque_max = float(facts.get("torque_range", math.inf))
    return {b: optimize_feed(trials, beta=b, time_model=tm, force_max=force_max, torque_max=torque_max) for b in betas}


def _validate(run: RunResult, mass: LinearTrend, inertia: LinearTrend) -> Validation:
    est = run.estimate
    assert est is not None and run.joint_time is not None and run.position is not None
    facts = RunFacts.from_dict(run.facts)
    model = UR5eModel(facts.payload)
    kin = facts.process(est.feed_rate).kinematics()
    m_star, i_star = float(mass(est.feed_rate)), float(inertia(est.feed_rate))
    win = est.windows
    mid = 0.5 * (win.start + win.end)
    pred_l = np.full(mid.size, np.nan)
    pred_a = np.full(mid.size, np.nan)
    full_idx = np.flatnonzero(win.full)
    # The live robot term per window (every k-th window; eq 23 changes slowly along a cut).
    step = max(1, full_idx.size // 400)
    for j in full_idx[::step]:
        q = np.array([np.interp(mid[j], run.joint_time, run.position[:, i]) for i in range(6)])
        d_r = robot_term(model.mobility(q), est.n_v, est.n_omega)
        sol = generalized_impulse(d_r, kin.chip_speed, kin.angular_speed, m_star, i_star)
        pred_l[j], pred_a[j] = sol.linear_impulse, sol.angular_impulse
    if step > 1:
        known = np.flatnonzero(np.isfinite(pred_l))
        pred_l[full_idx] = np.interp(full_idx, known, pred_l[known])
        pred_a[full_idx] = np.interp(full_idx, known, pred_a[known])
    t0 = est.phases["approach"][0]
    return Validation(
        run=run.name,
        feed=est.feed_rate,
        time=mid - t0,
        measured_linear=win.linear_impulse,
        measured_angular=win.angular_impulse,
        predicted_linear=pred_l,
        predicted_angular=pred_a,
        effective_mass=m_star,
        effective_inertia=i_star,
    )


def build_group(
    key: tuple[str, str, float, int, float],
    runs: Sequence[RunResult],
    betas: Sequence[float],
    task_length: float | None,
) -> Group:
    """Trends, optimum and validations of one group of estimated runs."""
    notes: list[str] = []
    good = [r for r in runs if r.estimate is not None]
    rigid = [r for r in good if r.facts.get("robot") == "rigid"]
    calibration = rigid if len({r.estimate.feed_rate for r in rigid if r.estimate}) >= 2 else good
    if calibration is not rigid and rigid:
        notes.append("fewer than two rigid-robot feeds: trends fitted to every run of the group")
    feeds = [r.estimate.feed_rate for r in calibration if r.estimate]
    mass_trend = inertia_trend = None
    optimizations: dict[float, FeedOptimization] = {}
    truth_opts: dict[float, FeedOptimization] = {}
    validations: list[Validation] = []
    if len(set(feeds)) >= 2:
        mass_trend = fit_linear(feeds, [r.estimate.effective_mass for r in calibration if r.estimate], "M* vs feed")
        inertia_trend = fit_linear(
            feeds, [r.estimate.effective_inertia for r in calibration if r.estimate], "I* vs feed"
        )
        length = task_length if task_length is not None else _task_length(calibration[0].facts)
        if length is None:
            notes.append("no task length (thickness / cut length) known: give --thickness to optimise the feed")
        else:
            trials = [
                FeedTrial(
                    r.estimate.feed_rate,
                    r.estimate.effective_mass,
                    r.estimate.effective_inertia,
                    force=max(r.estimate.mean_force, 0.0),
                    torque=max(r.estimate.mean_torque, 0.0),
                )
                for r in calibration
                if r.estimate
            ]
            try:
                optimizations = _optimize(trials, length, calibration[0].facts, betas)
            except ModelError as exc:
                notes.append(f"feed optimisation failed: {exc}")
            if all(r.truth is not None for r in calibration):
                truth_trials = [
                    FeedTrial(
                        float(r.facts["feed_rate"]),
                        float(r.truth["effective_mass"]),  # type: ignore[index]
                        float(r.truth["effective_inertia"]),  # type: ignore[index]
                        force=float(r.truth["force"]),  # type: ignore[index]
                        torque=float(r.truth["torque"]),  # type: ignore[index]
                    )
                    for r in calibration
                ]
                try:
                    truth_opts = _optimize(truth_trials, length, calibration[0].facts, betas)
                except ModelError as exc:
                    notes.append(f"feed optimisation of the ground truth failed: {exc}")
        if calibration is rigid:
            for r in good:
                if r.facts.get("robot") == "free":
                    validations.append(_validate(r, mass_trend, inertia_trend))
    else:
        notes.append("fewer than two distinct feeds: no trend, no optimum")
    return Group(
        key=key,
        runs=tuple(runs),
        calibration=tuple(calibration),
        mass_trend=mass_trend,
        inertia_trend=inertia_trend,
        optimizations=optimizations,
        truth_optimizations=truth_opts,
        validations=tuple(validations),
        notes=tuple(notes),
    )


@dataclass(frozen=True)
class Analysis:
    """The analysis of a set of bags."""

    runs: tuple[RunResult, ...]
    groups: tuple[Group, ...]
    wall_time: float

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-able result."""
        messages = sum(r.messages for r in self.runs)
        duration = sum(r.duration for r in self.runs)
        return {
            "runs": [r.to_dict() for r in self.runs],
            "groups": [g.to_dict() for g in self.groups],
            "recommended_feed": {g.label: g.recommended_feed for g in self.groups},
            "messages": messages,
            "duration": duration,
            "wall_time": self.wall_time,
            "messages_per_second": messages / self.wall_time if self.wall_time > 0 else None,
            "real_time_factor": duration / self.wall_time if self.wall_time > 0 else None,
        }


def _analyze_one(args: tuple[str, Mapping[str, Any] | None]) -> RunResult | TwinError:
    try:
        return analyze_run(args[0], args[1])
    except TwinError as exc:  # returned, so a worker process hands it back intact
        return exc


def analyze(
    paths: Sequence[str | os.PathLike[str]],
    *,
    overrides: Mapping[str, Any] | None = None,
    betas: Sequence[float] = BETAS,
    task_length: float | None = None,
    jobs: int | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> Analysis:
    """Analyse ``paths`` (in parallel over ``jobs`` processes for several bags)."""
    import time

    t0 = time.monotonic()
    if not paths:
        raise TwinError("no bags to analyse")
    betas = tuple(sorted({float(b) for b in (*betas, 1.0)}))
    work = [(str(p), overrides) for p in paths]
    n_jobs = max(1, min(jobs if jobs else (os.cpu_count() or 1), len(work)))
    results: list[RunResult] = []
    if n_jobs == 1:
        outcomes = map(_analyze_one, work)
        for k, out in enumerate(outcomes):
            if isinstance(out, TwinError):
                raise out
            results.append(out)
            if progress:
                progress(k + 1, len(work), out.name)
    else:
        with ProcessPoolExecutor(max_workers=n_jobs) as pool:
            for k, out in enumerate(pool.map(_analyze_one, work)):
                if isinstance(out, TwinError):
                    raise out
                results.append(out)
                if progress:
                    progress(k + 1, len(work), out.name)
    groups: dict[tuple[str, str, float, int, float], list[RunResult]] = {}
    for r in results:
        if r.estimate is not None:  # a run that failed may carry malformed facts: it is listed, not grouped
            groups.setdefault(_group_key(r), []).append(r)
    built = tuple(
        build_group(k, sorted(v, key=lambda r: r.facts.get("feed_rate") or 0.0), betas, task_length)
        for k, v in sorted(groups.items())
    )
    return Analysis(runs=tuple(results), groups=built, wall_time=time.monotonic() - t0)
