"""Estimating M* and I* from a run's joint states and FT wrench (eq 23 inverted, DESIGN §2).

Pipeline (arrays in, numbers out; no ROS, no bag types):

1. tool-gravity compensation with the known payload and the live orientation, and
   a tare (bias) from the samples out of contact;
2. the opposing force along the feed F_v = -F.n_v and torque about the spindle
   axis T_w = -T.n_omega in the sensor frame;
3. engagement phases (approach, entry, full, exit, retract) from F_v smoothed over
   whole tooth periods;
4. chip windows of k dt_c (k chips, so each window holds several samples) tiling
   full engagement; impulse per chip = the window's integral / k;
5. the feed speed measured from the joint states, n_v^T (J q_dot) (free robot), or
   the feed mechanism's (rigid robot, from the facts);
6. eq 23 inverted with the live robot term at the engagement pose, with the
   uncertainty propagated from the spread of the chip windows.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .errors import ModelError
from .impulse import impulse_directions, invert_impulse, robot_term
from .predict import check_robot_mode
from .process import Cutter, Process, check_task
from .robot import Payload, UR5eModel
from .synth import GRAVITY

Array = NDArray[np.float64]

#: Facts an analysis cannot do without, and what they mean.
REQUIRED_FACTS: dict[str, str] = {
    "task": "drilling or milling",
    "rpm": "spindle speed [rpm]",
    "teeth": "teeth / flutes of the tool",
    "diameter": "tool diameter [m]",
}


class EstimationError(ModelError):
    """A run cannot be estimated (no engagement found, missing facts, a bad inversion)."""


@dataclass(frozen=True)
class RunFacts:
    """What is known about a run besides its signals (SI units)."""

    task: str
    rpm: float
    teeth: int
    diameter: float
    chip_radius: float | None = None
    tip_length: float = 0.0
    robot: str = "free"
    feed_rate: float | None = None  # commanded / feed-mechanism feed [m/s]
    feed_direction: tuple[float, float, float] | None = None  # world (milling)
    payload: Payload = field(default_factory=Payload)
    material: str = "unknown"
    thickness: float | None = None  # m
    task_length: float | None = None  # m, feed distance that finishes the task
    sensor_gravity: bool = True  # the sensor sees the tool's weight
    force_range: float = 300.0  # N
    torque_range: float = 10.0  # N m
    ground_truth: Mapping[str, float] | None = None

    def __post_init__(self) -> None:
        check_task(self.task)
        check_robot_mode(self.robot)
        if self.robot == "rigid" and self.feed_rate is None:
            raise EstimationError(
                "robot is rigid (a feed mechanism moves the part) but its feed rate is not known: "
                "give it (analyze --feed, the facts' feed_rate, the twin's feed_rate parameter)"
            )

    @property
    def cutter(self) -> Cutter:
        """The tool."""
        return Cutter(self.diameter, int(self.teeth), self.chip_radius, self.tip_length)

    def process(self, feed_rate: float) -> Process:
        """The process at ``feed_rate`` [m/s]."""
        return Process(self.task, self.rpm, feed_rate, self.cutter)  # type: ignore[arg-type]

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "run facts") -> RunFacts:
        """Build from a facts mapping (bag custom_data, a YAML file, CLI flags); say what is missing."""
        missing = [f"{k} ({v})" for k, v in REQUIRED_FACTS.items() if data.get(k) is None]
        if missing:
            raise EstimationError(f"{where}: missing facts: {', '.join(missing)}")

        def num(key: str, default: Any = None, kind: Any = float) -> Any:
            value = data.get(key, default)
            if value is None:
                return None
            try:
                return kind(value)
            except (TypeError, ValueError):
                raise EstimationError(f"fact {key!r} must be a number (got {value!r})") from None

        def triple(key: str) -> tuple[float, float, float]:
            value = data.get(key, (0.0, 0.0, 0.0))
            try:
                out = tuple(float(x) for x in value)
            except (TypeError, ValueError):
                raise EstimationError(f"fact {key!r} must be three numbers (got {value!r})") from None
            if len(out) != 3:
                raise EstimationError(f"fact {key!r} must be three numbers (got {len(out)})")
            return out

        try:
            payload = Payload(
                mass=num("tool_mass", 0.0), com=triple("tool_com"), inertia=triple("tool_inertia"), tcp=triple("tcp")
            )
            fd = data.get("feed_direction")
            return cls(
                task=str(data["task"]),
                rpm=num("rpm"),
                teeth=num("teeth", kind=int),
                diameter=num("diameter"),
                chip_radius=num("chip_radius"),
                tip_length=num("tip_length", 0.0) or 0.0,
                robot=str(data.get("robot", "free")),
                feed_rate=num("feed_rate"),
                feed_direction=None if fd is None else triple("feed_direction"),
                payload=payload,
                material=str(data.get("material", "unknown")),
                thickness=num("thickness"),
                task_length=num("task_length"),
                sensor_gravity=bool(data.get("sensor_gravity", True)),
                force_range=num("force_range", 300.0),
                torque_range=num("torque_range", 10.0),
                ground_truth=data.get("ground_truth"),
            )
        except ModelError as exc:  # EstimationError included
            raise EstimationError(f"{where}: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise EstimationError(f"{where}: malformed facts: {exc}") from None


@dataclass(frozen=True)
class Signals:
    """A run's signals, time in s. Joints in chain order; the wrench in the sensor frame."""

    joint_time: Array  # (N,)
    position: Array  # (N, 6) rad
    velocity: Array  # (N, 6) rad/s
    wrench_time: Array  # (M,)
    wrench: Array  # (M, 6) [F; T], environment on the tool
    frame: str = "tool0_controller"  # torque origin: the TCP ("tool0_controller") or tool0 ("tool0")

    def __post_init__(self) -> None:
        if self.wrench_time.size < 10 or self.joint_time.size < 2:
            raise EstimationError(
                f"too few samples to analyse ({self.wrench_time.size} wrench, {self.joint_time.size} joint states)"
            )
        if self.frame not in ("tool0_controller", "tool0"):
            raise EstimationError(f"wrench frame must be tool0_controller or tool0 (got {self.frame!r})")


@dataclass(frozen=True)
class ChipWindows:
    """Impulse per chip over consecutive windows (each of ``chips`` tooth passings)."""

    start: Array  # s
    end: Array  # s
    linear_impulse: Array  # N s per chip
    angular_impulse: Array  # N m s per chip
    full: NDArray[np.bool_]  # inside full engagement
    chips: int  # chips per window


@dataclass(frozen=True)
class RunEstimate:
    """Everything the analysis of one run found (SI units)."""

    phases: dict[str, tuple[float, float]]
    windows: ChipWindows
    contact_time: float
    angular_speed: float
    chip_speed: float
    feed_rate: float
    feed_rate_source: str  # "joint states" or "facts"
    n_v: Array
    n_omega: Array
    robot_term: Array  # D_r 2x2
    q_engaged: Array
    manipulability: float
    linear_impulse: float  # mean per chip [N s]
    angular_impulse: float  # [N m s]
    linear_impulse_std: float  # standard error of the mean
    angular_impulse_std: float
    mean_force: float  # opposing force along the feed in full engagement [N]
    mean_torque: float  # [N m]
    effective_mass: float
    effective_inertia: float
    effective_mass_std: float
    effective_inertia_std: float
    mass_conditioning: float
    inertia_conditioning: float
    bias: Array  # tare (6,)
    saturated_samples: int
    notes: tuple[str, ...]

    @property
    def chip_windows(self) -> int:
        """Number of chip windows used (full engagement)."""
        return int(self.windows.full.sum())


def chips_per_window(rate: float, contact_time: float) -> int:
    """Chips per window so that a window of k dt_c spans >= 4 samples at ``rate`` [Hz].

    Milling's 0.5 ms chips at 1 kHz: 8 chips; drilling's 25 ms chips at 500 Hz: 1.
    """
    return max(1, math.ceil(4.0 / (rate * contact_time) - 1e-9))


def _moving_average(x: Array, n: int) -> Array:
    n = max(1, min(int(n), x.size))
    c = np.cumsum(np.concatenate([[0.0], x]))
    out = (c[n:] - c[:-n]) / n
    pad_l = (n - 1) // 2
    pad_r = x.size - out.size - pad_l
    return np.concatenate([np.full(pad_l, out[0]), out, np.full(pad_r, out[-1])])


def _longest_run(mask: NDArray[np.bool_]) -> tuple[int, int] | None:
    if not mask.any():
        return None
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, ends = np.flatnonzero(d == 1), np.flatnonzero(d == -1)
    k = int(np.argmax(ends - starts))
    return int(starts[k]), int(ends[k]) - 1


def _cumulative(t: Array, x: Array) -> Array:
    return np.concatenate([[0.0], np.cumsum(0.5 * (x[1:] + x[:-1]) * np.diff(t))])


def estimate_run(signals: Signals, facts: RunFacts, model: UR5eModel | None = None) -> RunEstimate:
    """Estimate M*, I* of one run (see the module docstring)."""
    model = model if model is not None else UR5eModel(facts.payload)
    notes: list[str] = []
    jt, q, dq = signals.joint_time, signals.position, signals.velocity
    wt, w = signals.wrench_time, signals.wrench
    order = np.argsort(wt, kind="stable")
    wt, w = wt[order], w[order]
    if np.any(np.diff(jt) < 0):
        jorder = np.argsort(jt, kind="stable")
        jt, q, dq = jt[jorder], q[jorder], dq[jorder]
    probe = facts.process(facts.feed_rate if facts.feed_rate is not None else 1e-4)
    kin0 = probe.kinematics()
    dt_c = kin0.contact_time

    # --- orientation of tool0 at the wrench samples (FK on <= 256 joint samples)
    picks = np.unique(np.linspace(0, jt.size - 1, min(jt.size, 256)).round().astype(int))
    rots = np.stack([model.frame_pose(q[i], "tool0").rotation for i in picks])
    nearest = np.searchsorted(jt[picks], wt).clip(0, picks.size - 1)
    rot = rots[nearest]

    # --- tool-gravity compensation, torque about the TCP
    comp = w.copy()
    tcp = np.asarray(facts.payload.tcp, dtype=float)
    if signals.frame == "tool0":
        comp[:, 3:] = comp[:, 3:] - np.cross(tcp, comp[:, :3])
    if facts.sensor_gravity and facts.payload.mass > 0.0:
        g = np.array([0.0, 0.0, -facts.payload.mass * GRAVITY])
        weight = np.einsum("kji,j->ki", rot, g)
        arm = np.asarray(facts.payload.com, dtype=float) - tcp
        comp[:, :3] -= weight
        comp[:, 3:] -= np.cross(arm, weight)

    # --- saturation
    sat = (np.abs(w[:, :3]) >= 0.98 * facts.force_range).any(axis=1) | (
        np.abs(w[:, 3:]) >= 0.98 * facts.torque_range
    ).any(axis=1)
    if sat.any():
        notes.append(f"{int(sat.sum())} wrench samples at the sensor range: their windows are excluded")

    # --- directions (world), then in the sensor frame per sample
    q_mid_all = q[q.shape[0] // 2]
    tool_axis_world = model.state(q_mid_all).tool_axis
    n_v_w, n_w_w = _directions(facts, model, jt, q, dq, tool_axis_world)
    n_v_s = np.einsum("kji,j->ki", rot, n_v_w)
    n_w_s = np.einsum("kji,j->ki", rot, n_w_w)

    # --- provisional tare from the start, phases, final tare out of contact
    # The sample rate from the median interval: a dropout (a stalled sensor, dropped NaN
    # samples) must not make the tooth-period smoothing below miss whole teeth.
    steps = np.diff(wt)
    steps = steps[steps > 0]
    rate = 1.0 / float(np.median(steps)) if steps.size else (wt.size - 1) / max(wt[-1] - wt[0], 1e-9)
    head = max(10, int(0.2 * rate))
    bias = np.median(comp[:head], axis=0)
    f_v = -np.einsum("ki,ki->k", (comp - bias)[:, :3], n_v_s)
    # Smooth over whole tooth periods (>= 50 ms) so the ripple averages out.
    per_tooth = dt_c * rate
    if per_tooth >= 1.0:
        smooth_n = round(math.ceil(max(3.0 * dt_c, 0.05) / dt_c) * per_tooth)
    else:
        smooth_n = max(3, round(0.05 * rate))
    s = _moving_average(f_v, smooth_n)
    noise = float(np.std(f_v[:head])) if head < f_v.size else 0.0
    plateau = float(np.percentile(s, 95))
    if plateau < max(0.5, 10.0 * noise / math.sqrt(smooth_n)):
        raise EstimationError(
            f"no engagement found: the force along the feed never rises clearly above the noise "
            f"(95th percentile {plateau:.3g} N, noise {noise:.3g} N)"
        )
    run = _longest_run(s >= 0.95 * plateau)
    assert run is not None
    i0, i1 = run
    half = smooth_n / (2.0 * rate) + dt_c
    full = (float(wt[i0]) + half, float(wt[i1]) - half)
    if full[1] - full[0] < 4.0 * dt_c:
        raise EstimationError(
            f"full engagement too short to estimate ({max(full[1] - full[0], 0.0):.3g} s for a chip time "
            f"{dt_c * 1000:.3g} ms)"
        )
    low = s < 0.05 * plateau
    before = np.flatnonzero(low[:i0])
    after = np.flatnonzero(low[i1:])
    entry_start = float(wt[before[-1]]) if before.size else float(wt[0])
    exit_end = float(wt[i1 + after[0]]) if after.size else float(wt[-1])
    out_of_contact = (wt < entry_start - half) | (wt > exit_end + half)
    if out_of_contact.sum() >= 10:
        bias = np.median(comp[out_of_contact], axis=0)
    else:
        notes.append("too few contact-free samples for a tare: bias taken from the first 0.2 s")
    tared = comp - bias
    f_v = -np.einsum("ki,ki->k", tared[:, :3], n_v_s)
    t_w = -np.einsum("ki,ki->k", tared[:, 3:], n_w_s)
    phases = {
        "approach": (float(wt[0]), entry_start),
        "entry": (entry_start, full[0]),
        "full": full,
        "exit": (full[1], exit_end),
        "retract": (exit_end, float(wt[-1])),
    }

    # --- chip windows (k chips each, so a window always spans several samples)
    chips = chips_per_window(rate, dt_c)
    length = chips * dt_c
    n_eng = int((exit_end - entry_start) // length)
    starts = np.asarray(entry_start + length * np.arange(n_eng), dtype=float)
    ends = starts + length
    cf, ct = _cumulative(wt, f_v), _cumulative(wt, t_w)
    lin = (np.interp(ends, wt, cf) - np.interp(starts, wt, cf)) / chips
    ang = (np.interp(ends, wt, ct) - np.interp(starts, wt, ct)) / chips
    in_full = (starts >= full[0]) & (ends <= full[1])
    if sat.any():
        cs = np.concatenate([[0], np.cumsum(sat)])
        hits = cs[np.searchsorted(wt, ends)] - cs[np.searchsorted(wt, starts)]
        in_full &= hits == 0
    windows = ChipWindows(starts, ends, lin, ang, in_full, chips)
    n_full = int(in_full.sum())
    if n_full < 3:
        raise EstimationError(f"only {n_full} chip windows in full engagement (need >= 3)")
    f_m, t_m = float(lin[in_full].mean()), float(ang[in_full].mean())
    f_se = float(lin[in_full].std(ddof=1) / math.sqrt(n_full))
    t_se = float(ang[in_full].std(ddof=1) / math.sqrt(n_full))
    in_full_samples = (wt >= full[0]) & (wt <= full[1])
    mean_force = float(f_v[in_full_samples].mean())
    mean_torque = float(t_w[in_full_samples].mean())

    # --- feed speed and robot term at the engagement pose
    jsel = (jt >= full[0]) & (jt <= full[1])
    if jsel.sum() < 2:
        jsel = np.abs(jt - 0.5 * (full[0] + full[1])) == np.min(np.abs(jt - 0.5 * (full[0] + full[1])))
    q_eng = np.median(q[jsel], axis=0)
    st = model.state(q_eng)
    measured_feed = float(n_v_w @ (st.jacobian @ dq[jsel].mean(axis=0))[:3])
    if facts.robot == "rigid":
        assert facts.feed_rate is not None
        feed, source = facts.feed_rate, "facts (feed mechanism)"
    else:
        if measured_feed <= 1e-7:
            raise EstimationError(
                f"robot is free but the TCP does not advance along the feed during engagement (measured "
                f"{measured_feed:.3g} m/s); a calibration run on a feed mechanism needs robot rigid and its feed"
            )
        feed, source = measured_feed, "joint states (J q_dot)"
        if facts.feed_rate is not None and abs(measured_feed - facts.feed_rate) > 0.05 * facts.feed_rate:
            notes.append(
                f"measured feed {measured_feed * 1000:.4g} mm/s differs from the commanded "
                f"{facts.feed_rate * 1000:.4g} mm/s by more than 5 %"
            )
    if st.near_singular:
        notes.append(f"near-singular pose during engagement (manipulability {st.manipulability:.3g})")
    kin = facts.process(feed).kinematics()
    d_r = robot_term(st.mobility if facts.robot == "free" else None, n_v_w, n_w_w)
    try:
        est = invert_impulse(d_r, f_m, t_m, kin.chip_speed, kin.angular_speed)
    except ModelError as exc:
        raise EstimationError(f"cannot invert the measured impulse: {exc}") from None
    # Uncertainty: the chip windows' standard error through the inversion's partial derivatives.
    d_im_df = -(kin.chip_speed - d_r[0, 1] * t_m) / f_m**2
    d_im_dt = -d_r[0, 1] / f_m
    d_ii_dt = -(kin.angular_speed - d_r[1, 0] * f_m) / t_m**2
    d_ii_df = -d_r[1, 0] / t_m
    s_im = math.hypot(d_im_df * f_se, d_im_dt * t_se)
    s_ii = math.hypot(d_ii_dt * t_se, d_ii_df * f_se)
    if est.mass_conditioning > 5.0:
        notes.append(
            f"the robot term dominates 1/M* (noise gain {est.mass_conditioning:.3g}): M* is poorly conditioned"
        )
    return RunEstimate(
        phases=phases,
        windows=windows,
        contact_time=kin.contact_time,
        angular_speed=kin.angular_speed,
        chip_speed=kin.chip_speed,
        feed_rate=feed,
        feed_rate_source=source,
        n_v=n_v_w,
        n_omega=n_w_w,
        robot_term=d_r,
        q_engaged=q_eng,
        manipulability=st.manipulability,
        linear_impulse=f_m,
        angular_impulse=t_m,
        linear_impulse_std=f_se,
        angular_impulse_std=t_se,
        mean_force=mean_force,
        mean_torque=mean_torque,
        effective_mass=float(est.effective_mass),
        effective_inertia=float(est.effective_inertia),
        effective_mass_std=float(s_im * est.effective_mass**2),
        effective_inertia_std=float(s_ii * est.effective_inertia**2),
        mass_conditioning=est.mass_conditioning,
        inertia_conditioning=est.inertia_conditioning,
        bias=bias,
        saturated_samples=int(sat.sum()),
        notes=tuple(notes),
    )


def _directions(
    facts: RunFacts, model: UR5eModel, jt: Array, q: Array, dq: Array, tool_axis: Array
) -> tuple[Array, Array]:
    """n_v, n_omega in world axes: drilling the tool axis; milling the facts' feed or the TCP's motion."""
    if facts.task == "drilling" or facts.feed_direction is not None:
        return impulse_directions(facts.task, tool_axis, facts.feed_direction)
    mid = q.shape[0] // 2
    sel = slice(max(0, mid - 50), mid + 50)
    v = model.jacobian(q[mid]) @ dq[sel].mean(axis=0)
    if float(np.linalg.norm(v[:3])) < 1e-6:
        raise EstimationError("milling feed direction unknown: the facts give none and the TCP does not move")
    return impulse_directions("milling", tool_axis, v[:3])
