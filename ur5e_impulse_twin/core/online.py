"""The streaming twin: samples in, chip-window impulses and finished-run estimates out.

Feed joint states and wrench samples in time order (header stamps). While out of
contact the estimator tracks the sensor bias (tare) and noise with the tool weight
compensated for the live orientation; when the force opposing the feed rises
clearly above the noise a run starts: from then on every chip window (k dt_c) gives
a measured linear/angular impulse, and with the current M*, I* guess the eq-23
prediction from the live pose. When contact ends the buffered run (with a second of
contact-free samples before it) goes through the batch estimator
(:func:`core.estimator.estimate_run`), which gives the run's M*, I*.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from .errors import ModelError
from .estimator import EstimationError, RunEstimate, RunFacts, Signals, chips_per_window, estimate_run
from .impulse import generalized_impulse, impulse_directions, robot_term
from .robot import UR5eModel
from .synth import GRAVITY

Array = NDArray[np.float64]
Phase = Literal["idle", "engaged"]
SETTLE = 0.2  # s of contact-free data to learn the bias from, after a start or a time jump
BIAS_TIME = 2.0  # s, time constant of the bias (sensor drift) tracking out of contact
REBIAS_TIME = 1.0  # s of a force *pulling* along the feed while idle: the bias was learnt in contact
FEED_TIME = 0.1  # s, time constant of the measured-feed average (encoder velocity noise)
REORDER = 0.05  # s: a stamp this much older than the last one is dropped (out of order); older: a time jump
SATURATION = 0.98  # a reading at this fraction of the sensor range (any axis) is saturated


@dataclass(frozen=True)
class WindowImpulse:
    """One chip window during contact (SI; impulses per chip, the magnitudes along n_v / about n_omega)."""

    start: float
    end: float
    linear_impulse: float
    angular_impulse: float
    predicted_linear: float | None  # None: withheld (no environment guess yet, singular pose)
    predicted_angular: float | None
    n_v: Array  # world
    n_omega: Array
    manipulability: float
    feed_rate: float  # measured along n_v [m/s] (0 for a rigid robot)
    saturated: bool = False  # a sample in the window was at the sensor range: the measurement is clipped


@dataclass(frozen=True)
class FinishedRun:
    """A run that ended: its estimate, or why there is none."""

    start: float
    end: float
    estimate: RunEstimate | None
    error: str | None
    facts: RunFacts
    wrench_samples: int
    saturated_samples: int = 0


EnvironmentGuess = Callable[[float], "tuple[float, float] | None"]


class OnlineEstimator:
    """Streaming chip windows and run estimates for one tool set-up (``facts``).

    ``environment(feed)`` gives the M*, I* to predict with (e.g. the store's trend
    at that feed); None withholds predictions. Not thread-safe: one caller.
    """

    def __init__(
        self,
        facts: RunFacts,
        model: UR5eModel | None = None,
        *,
        environment: EnvironmentGuess | None = None,
        contact_force: float = 1.0,
        pre_contact: float = 1.0,
        max_run: float = 900.0,
        max_gap: float = 3.0,
        max_dropout: float = 0.25,
        near_singular: float | None = None,
    ) -> None:
        self.contact_force = contact_force
        self.pre_contact = pre_contact
        self.max_run = max_run
        self.max_gap = max_gap
        self.max_dropout = max_dropout
        self.environment = environment
        self._near_singular = near_singular
        self.set_facts(facts, model)
        self.reset()

    # ------------------------------------------------------------ set-up

    def set_facts(self, facts: RunFacts, model: UR5eModel | None = None) -> None:
        """Use ``facts`` (and its payload's model) from now on; a run in progress is discarded."""
        self.facts = facts
        self.model = model if model is not None else UR5eModel(facts.payload)
        if self._near_singular is not None:
            self.model.near_singular_manipulability = self._near_singular
        kin = facts.process(facts.feed_rate or 1e-4).kinematics()
        self.contact_time = kin.contact_time
        self._rot: Array | None = None
        self._approach_feed: float | None = None
        self._q: Array | None = None
        self._dq: Array | None = None
        self._dq_sum: Array = np.zeros(6)
        self._dq_n = 0
        self.feed: float | None = None  # measured feed along n_v [m/s], averaged (free robot)
        self._last_fk = -math.inf
        if getattr(self, "phase", "idle") == "engaged":
            self._abort("tool set-up changed during the run")

    def reset(self) -> None:
        """Forget everything: bias, buffers, the run in progress."""
        self.phase: Phase = "idle"
        self.bias: Array | None = None
        self.noise = 0.0
        self.smoothed = 0.0
        self.peak = 0.0
        self.force = 0.0  # latest opposing force along the feed [N]
        self.torque = 0.0
        self.smoothed_torque = 0.0
        self.last_wrench_time: float | None = None
        self.last_joint_time: float | None = None
        self.aborted: deque[str] = deque(maxlen=20)  # why the latest runs were discarded
        self.aborted_runs = 0
        self.time_jumps = 0
        self.out_of_order = 0  # samples dropped: stamp not after the previous one
        self.saturated_samples = 0
        self._run_saturated = 0
        self._win_saturated = False
        self.rebiased = 0
        self._negative_since: float | None = None
        self._pre_w: deque[tuple[float, Array]] = deque()
        self._pre_j: deque[tuple[float, Array, Array]] = deque()
        self._run_w: list[tuple[float, Array]] = []
        self._run_j: list[tuple[float, Array, Array]] = []
        self._above_since: float | None = None
        self._below_since: float | None = None
        self._run_start = 0.0
        self._win_start = 0.0
        self._acc_f = 0.0
        self._acc_t = 0.0
        self._prev: tuple[float, float, float] | None = None
        self._frame = "tool0_controller"
        self._k = 1
        self._settle_until: float | None = None

    def tare(self) -> bool:
        """Re-bias from the latest contact-free samples; False while in contact."""
        if self.phase != "idle" or not self._pre_w:
            return False
        self.bias = np.mean([self._compensate(w) for _, w in list(self._pre_w)[-200:]], axis=0)
        return True

    # ------------------------------------------------------------ inputs

    def _check_time(self, t: float, last: float | None) -> Literal["ok", "old", "jump"]:
        """Classify a stamp against the stream's previous one.

        "old": not after it (a repeat, or reordered by up to REORDER s): the sample is
        dropped, so no window ever integrates over a zero or negative dt. "jump": back
        by more than REORDER or forward by more than ``max_gap`` (a looping bag, a clock
        step, a long outage): the buffers are cleared, a run in progress is discarded,
        and the bias is learnt again.
        """
        if last is None or last < t <= last + self.max_gap:
            return "ok"
        if last - REORDER <= t <= last:
            self.out_of_order += 1
            return "old"
        self.time_jumps += 1
        if self.phase == "engaged":
            self._abort(f"timestamps jumped from {last:.6f} s to {t:.6f} s during the run")
        self._pre_w.clear()
        self._pre_j.clear()
        self.last_wrench_time = self.last_joint_time = None
        # Another recording, a clock step, a long outage: the sensor's bias may have moved
        # more than a contact force, so learn it again before looking for contact.
        self._relearn_bias()
        self.noise = 0.0
        return "jump"

    def _relearn_bias(self) -> None:
        """Forget the bias and the smoothed load: the next SETTLE s of samples tare the sensor again."""
        self.bias, self.smoothed, self.smoothed_torque, self._settle_until = None, 0.0, 0.0, None

    def add_joints(self, t: float, q: Array, dq: Array) -> None:
        """A joint state (chain order) at time ``t`` [s]; finite values only (the caller drops NaN/Inf)."""
        check = self._check_time(t, self.last_joint_time)
        if check == "old":
            return
        if check == "jump":
            self._last_fk = -math.inf
            self.feed, self._dq_sum, self._dq_n = None, np.zeros(6), 0
        self.last_joint_time = t
        self._q, self._dq = q, dq
        self._dq_sum = self._dq_sum + dq
        self._dq_n += 1
        if t - self._last_fk > 0.02 or self._rot is None:
            self._rot = np.asarray(self.model.frame_pose(q, "tool0").rotation, dtype=float)
            dt_fk = t - self._last_fk
            self._last_fk = t
            self._update_frame()
            if self.facts.robot == "free":
                # The feed along n_v from the joint velocities averaged since the last FK, then
                # over FEED_TIME: one encoder sample's velocity noise is ~0.1 mm/s at the TCP.
                mean_dq = self._dq_sum / max(self._dq_n, 1)
                v = float(self._n_v @ (self.model.jacobian(q) @ mean_dq)[:3])
                a = min(1.0, dt_fk / FEED_TIME) if self.feed is not None and math.isfinite(dt_fk) else 1.0
                self.feed = v if self.feed is None else self.feed + a * (v - self.feed)
                if self.phase == "idle":
                    self._approach_feed = self.feed if self.feed > 1e-6 else self._approach_feed
            self._dq_sum, self._dq_n = np.zeros(6), 0
        if self.phase == "engaged":
            self._run_j.append((t, q, dq))
        else:
            self._pre_j.append((t, q, dq))
            while self._pre_j and self._pre_j[0][0] < t - self._keep():
                self._pre_j.popleft()

    def _update_frame(self) -> None:
        assert self._rot is not None
        rot = self._rot
        tool_axis = rot[:, 2]
        try:
            n_v, n_w = impulse_directions(self.facts.task, tool_axis, self.facts.feed_direction)
        except ModelError:
            n_v, n_w = tool_axis, tool_axis
        self._n_v, self._n_w = n_v, n_w
        self._n_v_s, self._n_w_s = rot.T @ n_v, rot.T @ n_w
        p = self.facts.payload
        self._weight = np.zeros(6)
        if self.facts.sensor_gravity and p.mass > 0.0:
            g = rot.T @ np.array([0.0, 0.0, -p.mass * GRAVITY])
            arm = np.asarray(p.com) - np.asarray(p.tcp)
            self._weight = np.concatenate([g, np.cross(arm, g)])
        self._tcp = np.asarray(p.tcp, dtype=float)

    def _keep(self) -> float:
        """Seconds of contact-free history to keep: ``pre_contact`` plus the entry ramp at the feed.

        A drill's tip (a cutter's entry) engages over its length at the feed: at
        0.2 mm/s a 1.65 mm tip takes 8 s, and the run must reach back past it to a
        clean tare.
        """
        ramp = self.facts.tip_length if self.facts.task == "drilling" else 0.25 * self.facts.diameter
        feeds = [f for f in (self.facts.feed_rate, self._approach_feed) if f is not None and f > 1e-6]
        feed = min(feeds) if feeds else 1e-4
        return min(self.pre_contact + ramp / feed, 60.0)

    def _compensate(self, w: Array, frame: str = "tool0_controller") -> Array:
        out = w - self._weight
        if frame == "tool0":
            out[3:] = out[3:] - np.cross(self._tcp, out[:3])
        return out

    def add_wrench(self, t: float, w: Array, frame: str = "tool0_controller") -> list[WindowImpulse | FinishedRun]:
        """A wrench sample (environment on the tool, sensor frame) at ``t`` [s]; returns what it completed."""
        events: list[WindowImpulse | FinishedRun] = []
        if self._rot is None:
            return events  # no orientation yet: nothing can be compensated
        if self._check_time(t, self.last_wrench_time) == "old":
            return events
        prev_t = self.last_wrench_time
        if self.phase == "engaged" and prev_t is not None and t - prev_t > self.max_dropout:
            self._abort(f"no wrench for {t - prev_t:.3g} s during the run (dropout)")
            prev_t = None
        elif (
            self.phase == "engaged" and self.last_joint_time is not None and t - self.last_joint_time > self.max_dropout
        ):
            self._abort(f"no joint states for {t - self.last_joint_time:.3g} s during the run")
        self.last_wrench_time = t
        self._frame = frame
        saturated = bool(
            np.any(np.abs(w[:3]) >= SATURATION * self.facts.force_range)
            or np.any(np.abs(w[3:]) >= SATURATION * self.facts.torque_range)
        )
        if saturated:
            self.saturated_samples += 1
        c = self._compensate(w, frame)
        if self.phase == "idle":
            self._pre_w.append((t, w))
            while self._pre_w and self._pre_w[0][0] < t - self._keep():
                self._pre_w.popleft()
        else:
            self._run_w.append((t, w))
        dt = 0.0 if prev_t is None else t - prev_t
        if self.bias is None:
            self.bias = c.copy()
        if self._settle_until is None:
            self._settle_until = t + SETTLE
        # The bias (and the noise) are learnt only while clearly out of contact: a slow
        # entry (a drill tip at 0.2 mm/s engages over 8 s) must not be absorbed as drift.
        quiet = self.phase == "idle" and (
            t < (self._settle_until or t) or abs(self.smoothed) < 0.5 * self.contact_force
        )
        if quiet:
            alpha = min(1.0, dt / BIAS_TIME) if dt > 0 else 0.0
            self.bias = self.bias + alpha * (c - self.bias)
        tared = c - self.bias
        f_v = -float(tared[:3] @ self._n_v_s)
        t_w = -float(tared[3:] @ self._n_w_s)
        self.force, self.torque = f_v, t_w
        tau = max(3.0 * self.contact_time, 0.05)
        a = min(1.0, dt / tau) if dt > 0 else 1.0
        self.smoothed += a * (f_v - self.smoothed)
        self.smoothed_torque += a * (t_w - self.smoothed_torque)
        if quiet:
            self.noise = math.sqrt(max(self.noise**2 + a * ((f_v - self.smoothed) ** 2 - self.noise**2), 0.0))
        if self.phase == "idle":
            threshold = max(self.contact_force, 6.0 * self.noise * math.sqrt(a))
            joints_live = self.last_joint_time is not None and t - self.last_joint_time <= self.max_dropout
            if self.smoothed > threshold and t >= self._settle_until and joints_live:
                self._above_since = t if self._above_since is None else self._above_since
                if t - self._above_since >= 2.0 * self.contact_time:
                    self._begin(self._above_since - tau)
            else:
                self._above_since = None
            # A force pulling the tool along the feed for a second cannot be cutting: the bias was
            # learnt while in contact (started, or a time jump, mid-run). Learn it again.
            if self.smoothed < -threshold:
                self._negative_since = t if self._negative_since is None else self._negative_since
                if t - self._negative_since >= REBIAS_TIME:
                    self.rebiased += 1
                    self._relearn_bias()
                    self._negative_since = None
            else:
                self._negative_since = None
            return events
        # engaged: integrate chip windows (trapezoid, split exactly at the window boundaries)
        if saturated:
            self._run_saturated += 1
            self._win_saturated = True
        length = self._k * self.contact_time
        if self._prev is not None:
            tp, fp, tq = self._prev
            while t >= self._win_start + length > tp:
                edge = self._win_start + length
                u = (edge - tp) / (t - tp)
                fe, te = fp + u * (f_v - fp), tq + u * (t_w - tq)
                self._acc_f += 0.5 * (fp + fe) * (edge - tp)
                self._acc_t += 0.5 * (tq + te) * (edge - tp)
                events.append(self._window(self._win_start, edge))
                self._win_start, self._acc_f, self._acc_t = edge, 0.0, 0.0
                self._win_saturated = saturated
                tp, fp, tq = edge, fe, te
            h = t - tp
            if h > 0:
                self._acc_f += 0.5 * (fp + f_v) * h
                self._acc_t += 0.5 * (tq + t_w) * h
        self._prev = (t, f_v, t_w)
        self.peak = max(self.peak, self.smoothed)
        # The run ends once the force is back near zero (not merely low: the exit ramp of a
        # slow feed takes seconds), so the batch estimate has contact-free samples on both sides.
        if self.smoothed < max(0.03 * self.peak, 0.5 * self.contact_force, 4.0 * self.noise * math.sqrt(a)):
            self._below_since = t if self._below_since is None else self._below_since
            if t - self._below_since >= max(0.3, 10.0 * self.contact_time):
                events.append(self._finish(t))
        else:
            self._below_since = None
        if self.phase == "engaged" and t - self._run_start > self.max_run:
            self._abort(f"run longer than {self.max_run:g} s")
        return events

    # ------------------------------------------------------------ run life cycle

    def _chips_for(self, samples: deque[tuple[float, Array]] | list[tuple[float, Array]]) -> int:
        """Chips per window so that a window spans >= 4 samples at the observed rate."""
        times = np.array([t for t, _ in samples])
        rate = 500.0
        if times.size > 10:
            dt = float(np.median(np.diff(times)))
            rate = 1.0 / dt if dt > 0 else rate
        return chips_per_window(rate, self.contact_time)

    def _begin(self, start: float) -> None:
        # The bias tracked up to now has drifted with the first rising force: re-tare from
        # the samples clearly before contact.
        clear = [self._compensate(w, self._frame) for t, w in self._pre_w if t < start - 0.05]
        if len(clear) >= 10:
            self.bias = np.mean(clear, axis=0)
        self._k = self._chips_for(self._pre_w)
        self.phase = "engaged"
        self.peak = self.smoothed
        self._run_start = start
        self._win_start = self.last_wrench_time if self.last_wrench_time is not None else start
        self._acc_f = self._acc_t = 0.0
        self._prev = None
        self._run_w = list(self._pre_w)
        self._run_j = list(self._pre_j)
        self._below_since = None
        self._run_saturated = 0
        self._win_saturated = False

    def _measured_feed(self) -> float:
        if self.facts.robot == "rigid":
            return self.facts.feed_rate or 0.0
        return self.feed if self.feed is not None else 0.0

    def _window(self, start: float, end: float) -> WindowImpulse:
        k = self._k
        lin, ang = self._acc_f / k, self._acc_t / k
        pred_l = pred_a = None
        w = math.nan
        feed = self._measured_feed()
        if self._q is not None:
            st = self.model.state(self._q)
            w = st.manipulability
            guess = self.environment(feed) if self.environment is not None and feed > 0 else None
            if guess is not None and not st.near_singular:
                kin = self.facts.process(feed).kinematics()
                d_r = robot_term(st.mobility if self.facts.robot == "free" else None, self._n_v, self._n_w)
                try:
                    sol = generalized_impulse(d_r, kin.chip_speed, kin.angular_speed, guess[0], guess[1])
                    pred_l, pred_a = sol.linear_impulse, sol.angular_impulse
                except ModelError:
                    pred_l = pred_a = None
        return WindowImpulse(start, end, lin, ang, pred_l, pred_a, self._n_v, self._n_w, w, feed, self._win_saturated)

    def _signals(self) -> Signals:
        wt = np.array([t for t, _ in self._run_w])
        wr = np.array([w for _, w in self._run_w])
        jt = np.array([t for t, _, _ in self._run_j])
        q = np.array([q for _, q, _ in self._run_j])
        dq = np.array([d for _, _, d in self._run_j])
        return Signals(jt, q, dq, wt, wr, self._frame)

    def _finish(self, t: float) -> FinishedRun:
        n = len(self._run_w)
        estimate, error = None, None
        try:
            estimate = estimate_run(self._signals(), self.facts, self.model)
        except (EstimationError, ModelError) as exc:
            error = str(exc)
        run = FinishedRun(self._run_start, t, estimate, error, self.facts, n, self._run_saturated)
        self._to_idle()
        return run

    def _abort(self, why: str) -> None:
        self.aborted.append(why)
        self.aborted_runs += 1
        self._to_idle()

    def _to_idle(self) -> None:
        self.phase = "idle"
        self.peak = 0.0
        self._run_w, self._run_j = [], []
        self._pre_w.clear()
        self._pre_j.clear()
        self._above_since = self._below_since = None
