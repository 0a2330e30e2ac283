"""The twin node: joint states + FT wrench in; impulses, M*/I*, recommended feed and diagnostics out.

Interface (DESIGN §3; names relative so a namespace or remap moves them):

  in   joint_states_topic (/joint_states)                           sensor_msgs/JointState
  in   wrench_topic (/force_torque_sensor_broadcaster/wrench)       geometry_msgs/WrenchStamped
  out  ~/predicted_impulse, ~/measured_impulse                      geometry_msgs/WrenchStamped
       (base_link; force = -F_hat n_v [N s], torque = -T_hat n_omega [N m s]: what the robot feels per chip)
  out  ~/effective_inertia                                          geometry_msgs/InertiaStamped (m = M*, izz = I*)
  out  ~/recommended_feed_rate                                      std_msgs/Float64 [m/s], latched
  out  ~/run_result                                                 diagnostic_msgs/DiagnosticStatus, per run
  out  /diagnostics                                                 diagnostic_msgs/DiagnosticArray
  srv  ~/tare, ~/reset                                              std_srvs/Trigger

Callbacks convert messages to numpy, call the core (``core.online``, ``core.store``,
``core.recommend``, ``core.limits``) and convert back.

Under faults (README "Behaviour under faults") the node never stops: bad samples
are dropped, counted and warned about (throttled); a run spoilt by a time jump or
a dropout is discarded; saturated windows are withheld; a limit breach lowers the
recommended feed at once; a store that cannot be used leaves the file untouched and
the runs in memory until it can; an unexpected error in a callback is counted and
reported on /diagnostics. Nothing non-finite is ever published.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Sequence
from typing import Any

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import InertiaStamped, WrenchStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import ok, try_shutdown
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from std_srvs.srv import Trigger

from ..core.errors import ModelError, TwinError
from ..core.estimator import RunFacts
from ..core.impulse import generalized_impulse
from ..core.limits import LimitCheck, check_limits, lowered_feed
from ..core.online import FinishedRun, OnlineEstimator, WindowImpulse
from ..core.optimize import JointTorqueLimit, fit_linear
from ..core.recommend import Recommendation, RecommendConfig, recommend_feed
from ..core.robot import JOINT_NAMES, Payload
from ..core.store import CalibrationStore, GroupKey, StoredRun, StoreError, extra_json
from ..core.tool import load_tool_setup
from .convert import JointMapper, sec_to_stamp, stamp_to_sec, wrench_to_array

LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
RESULTS = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
STREAM = QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Sensor data (best effort, volatile) with room for ~1 s of a 1 kHz stream: a Python
# callback that stalls (GC pause, a busy machine, a fast replay) must not lose samples.
SENSOR_IN = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
DEFAULT_STORE = os.path.join("~", ".ros", "ur5e_impulse_twin", "calibration.sqlite")
OK, WARN, ERROR, STALE = (DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR, DiagnosticStatus.STALE)
WARN_PERIOD = 5.0  # s between repeats of one kind of input warning (throttled)
LIMIT_HOLD = 5.0  # s an exceeded limit stays ERROR on /diagnostics after the load is back within it
STORE_RETRY = 10.0  # s between attempts to reopen a calibration store that failed
MEMORY_RUNS = 10000  # runs kept in memory while the store cannot be written
WRENCH_FIELDS = ("force.x", "force.y", "force.z", "torque.x", "torque.y", "torque.z")


def _descriptor(
    text: str, *, lo: float | None = None, hi: float | None = None, read_only: bool = False, integer: bool = False
) -> ParameterDescriptor:
    d = ParameterDescriptor(description=text, read_only=read_only)
    if lo is not None and hi is not None:
        if integer:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return d


class TwinNode(Node):
    """The digital twin of a UR5e machining cell (see the module docstring)."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__("twin_node", **kwargs)
        drill = load_tool_setup("drilling")
        p = drill.payload
        params: list[tuple[str, Any, ParameterDescriptor]] = [
            ("joint_states_topic", "/joint_states", _descriptor("joint states input topic", read_only=True)),
            (
                "wrench_topic",
                "/force_torque_sensor_broadcaster/wrench",
                _descriptor("FT wrench input topic (frame tool0_controller or tool0)", read_only=True),
            ),
            (
                "store_path",
                DEFAULT_STORE,
                _descriptor("calibration store (SQLite); empty: none. '~' is the home directory", read_only=True),
            ),
            ("task", drill.task, _descriptor("drilling | milling")),
            ("material", drill.material, _descriptor("workpiece material (groups the calibration runs)")),
            ("spindle_rpm", drill.rpm, _descriptor("spindle speed [rpm]", lo=1.0, hi=100000.0)),
            ("tool_diameter", drill.cutter.diameter, _descriptor("tool diameter [m]", lo=1e-4, hi=0.5)),
            ("tool_teeth", drill.cutter.teeth, _descriptor("teeth / flutes", lo=1, hi=1000, integer=True)),
            ("chip_radius", 0.0, _descriptor("chip radius [m]; 0: D/4 drilling, D/2 milling", lo=0.0, hi=0.25)),
            ("tip_length", drill.cutter.tip_length, _descriptor("drill point length [m]", lo=0.0, hi=0.1)),
            ("tool_mass", p.mass, _descriptor("payload below the sensor [kg]", lo=0.0, hi=20.0)),
            ("tool_com", list(p.com), _descriptor("payload centre of mass in tool0 [m] (x, y, z)")),
            ("tool_inertia", list(p.inertia), _descriptor("payload principal inertia about its CoM [kg m^2]")),
            ("tcp_offset", list(p.tcp), _descriptor("TCP offset from tool0 [m] (x, y, z)")),
            ("feed_direction", [0.0, -1.0, 0.0], _descriptor("milling feed direction, world (x, y, z)")),
            ("robot_model", "free", _descriptor("free: the UR5e feeds | rigid: a feed mechanism (give feed_rate)")),
            (
                "feed_rate",
                drill.feed_rate,
                _descriptor("commanded feed [m/s] (rigid runs; first recommendation)", lo=1e-6, hi=0.1),
            ),
            ("feed_min", 2e-4, _descriptor("lowest feed to recommend [m/s]", lo=1e-6, hi=0.1)),
            ("feed_max", 8e-4, _descriptor("highest feed to recommend [m/s]", lo=1e-6, hi=0.1)),
            ("beta", 1.0, _descriptor("eq-24 priority of M*, I* over task time", lo=0.0, hi=1000.0)),
            ("thickness", drill.thickness, _descriptor("plate thickness of the job [m]", lo=1e-5, hi=1.0)),
            ("cut_length", 0.010, _descriptor("milling: cut length of the job [m]", lo=1e-5, hi=10.0)),
            (
                "sensor_force_range",
                drill.force_range,
                _descriptor("FT sensor force range per axis [N]; readings at 98 % are saturated", lo=0.1, hi=1e5),
            ),
            (
                "sensor_torque_range",
                drill.torque_range,
                _descriptor("FT sensor torque range per axis [N m]; readings at 98 % are saturated", lo=0.001, hi=1e4),
            ),
            ("force_limit", drill.force_range, _descriptor("eq-25 cutting force limit [N]", lo=0.1, hi=1e5)),
            ("torque_limit", drill.torque_range, _descriptor("eq-25 cutting torque limit [N m]", lo=0.001, hi=1e4)),
            ("sensor_gravity", True, _descriptor("the sensor sees the tool weight (external FT sensor)")),
            ("contact_force", 1.0, _descriptor("force along the feed that starts a run [N]", lo=0.01, hi=1000.0)),
            ("stale_timeout", 0.5, _descriptor("inputs older than this are STALE [s]", lo=0.01, hi=60.0)),
            (
                "store_retry_period",
                STORE_RETRY,
                _descriptor("seconds between attempts to reopen a store that failed", lo=0.1, hi=3600.0),
            ),
            ("diagnostics_period", 1.0, _descriptor("diagnostics period [s]", lo=0.05, hi=60.0, read_only=True)),
            ("manipulability_threshold", 1e-3, _descriptor("near-singular below this |det J|", lo=0.0, hi=1.0)),
        ]
        for name, value, desc in params:
            self.declare_parameter(name, value, desc)
        self._config = self._read_config({})
        self._facts = self._config_facts(self._config)
        self._group = self._config_group(self._config)
        self._recommendation: Recommendation | None = None
        self._mapper = JointMapper()
        self.counters = {
            "wrench_received": 0,
            "joint_states_received": 0,
            "nan_samples": 0,  # wrench + joint state messages with a NaN/Inf field, dropped
            "nan_wrench": 0,
            "nan_joint_states": 0,
            "ignored_joint_states": 0,  # a UR5e joint missing or lengths that disagree
            "unstamped": 0,  # header stamp 0: stamped with the node's clock on arrival
            "saturated_windows": 0,  # chip windows with a reading at the sensor range: not published
            "withheld_outputs": 0,  # outputs that were not finite: not published
            "runs": 0,
            "rejected_runs": 0,
            "windows": 0,
            "limit_events": 0,
            "internal_errors": 0,  # unexpected errors caught in a callback (a bug: please report)
        }
        self._internal_error = ""
        self._last_input: dict[str, float] = {}
        self._last_estimate: FinishedRun | None = None
        self._last_warning = ""
        self._warned: dict[str, float] = {}
        self._prev_counts: dict[str, int] | None = None
        self._limit_cap: float | None = None  # m/s: the feed lowered after a limit was exceeded
        self._limit_reason = ""
        self._limit_check: LimitCheck | None = None  # the latest check that failed
        self._limit_exceeded_at = -math.inf
        self._last_limit_diag = -math.inf
        self._joint_limit_cache: tuple[float, JointTorqueLimit | None] | None = None
        self.store: CalibrationStore | None = None
        self.store_error = ""
        self._store_retry_at = math.inf
        self._memory: list[StoredRun] = []
        self._runs_cache: list[StoredRun] | None = None
        self._open_store(self.get_parameter("store_path").value)
        self.online = OnlineEstimator(
            self._facts,
            environment=self._environment,
            contact_force=self._config["contact_force"],
            near_singular=self._config["manipulability_threshold"],
        )
        self.add_on_set_parameters_callback(self._on_parameters)

        self.pub_pred = self.create_publisher(WrenchStamped, "~/predicted_impulse", STREAM)
        self.pub_meas = self.create_publisher(WrenchStamped, "~/measured_impulse", STREAM)
        self.pub_inertia = self.create_publisher(InertiaStamped, "~/effective_inertia", LATCHED)
        self.pub_feed = self.create_publisher(Float64, "~/recommended_feed_rate", LATCHED)
        self.pub_result = self.create_publisher(DiagnosticStatus, "~/run_result", RESULTS)
        self.pub_diag = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(JointState, self.get_parameter("joint_states_topic").value, self._on_joints, SENSOR_IN)
        self.create_subscription(WrenchStamped, self.get_parameter("wrench_topic").value, self._on_wrench, SENSOR_IN)
        self.create_service(Trigger, "~/tare", self._on_tare)
        self.create_service(Trigger, "~/reset", self._on_reset)
        self.create_timer(float(self.get_parameter("diagnostics_period").value), self._on_diagnostics_timer)
        self._update_recommendation()
        self.get_logger().info(
            f"twin ready: {self._facts.task} {self._config['material']} at {self._facts.rpm:g} rpm, robot "
            f"{self._facts.robot}, store {self.store.path if self.store else 'none (' + self.store_error + ')'}"
        )

    # ------------------------------------------------------------ configuration

    def _read_config(self, changes: dict[str, Any]) -> dict[str, Any]:
        names = [
            "task",
            "material",
            "spindle_rpm",
            "tool_diameter",
            "tool_teeth",
            "chip_radius",
            "tip_length",
            "tool_mass",
            "tool_com",
            "tool_inertia",
            "tcp_offset",
            "feed_direction",
            "robot_model",
            "feed_rate",
            "feed_min",
            "feed_max",
            "beta",
            "thickness",
            "cut_length",
            "force_limit",
            "torque_limit",
            "sensor_force_range",
            "sensor_torque_range",
            "sensor_gravity",
            "contact_force",
            "stale_timeout",
            "manipulability_threshold",
        ]
        cfg = {n: self.get_parameter(n).value for n in names}
        cfg.update(changes)
        return cfg

    @staticmethod
    def _config_facts(cfg: dict[str, Any]) -> RunFacts:
        for key in ("tool_com", "tool_inertia", "tcp_offset", "feed_direction"):
            if len(cfg[key]) != 3:
                raise ModelError(f"{key} needs three values (got {len(cfg[key])})")
        payload = Payload(
            mass=float(cfg["tool_mass"]),
            com=tuple(float(x) for x in cfg["tool_com"]),  # type: ignore[arg-type]
            inertia=tuple(float(x) for x in cfg["tool_inertia"]),  # type: ignore[arg-type]
            tcp=tuple(float(x) for x in cfg["tcp_offset"]),  # type: ignore[arg-type]
        )
        task = str(cfg["task"])
        length = cfg["thickness"] + cfg["tip_length"] if task == "drilling" else cfg["cut_length"]
        facts = RunFacts(
            task=task,
            rpm=float(cfg["spindle_rpm"]),
            teeth=int(cfg["tool_teeth"]),
            diameter=float(cfg["tool_diameter"]),
            chip_radius=None if cfg["chip_radius"] <= 0.0 else float(cfg["chip_radius"]),
            tip_length=float(cfg["tip_length"]),
            robot=str(cfg["robot_model"]),
            feed_rate=float(cfg["feed_rate"]),
            feed_direction=tuple(float(x) for x in cfg["feed_direction"]) if task == "milling" else None,  # type: ignore[arg-type]
            payload=payload,
            material=str(cfg["material"]),
            thickness=float(cfg["thickness"]),
            task_length=float(length),
            sensor_gravity=bool(cfg["sensor_gravity"]),
            force_range=float(cfg["sensor_force_range"]),
            torque_range=float(cfg["sensor_torque_range"]),
        )
        _ = facts.cutter  # validates diameter / teeth / chip radius
        facts.process(facts.feed_rate or 1e-4)
        RecommendConfig(float(cfg["feed_min"]), float(cfg["feed_max"]), float(cfg["beta"]), float(length))
        return facts

    @staticmethod
    def _config_group(cfg: dict[str, Any]) -> GroupKey:
        return GroupKey(
            str(cfg["task"]),
            str(cfg["material"]),
            float(cfg["spindle_rpm"]),
            int(cfg["tool_teeth"]),
            float(cfg["tool_diameter"]),
        )

    def _on_parameters(self, params: Sequence[Parameter]) -> SetParametersResult:
        changes = {p.name: p.value for p in params}
        try:
            cfg = self._read_config(changes)
            facts = self._config_facts(cfg)
        except (TwinError, TypeError, ValueError) as exc:
            reason = f"refused: {exc}"
            self.get_logger().warning(f"parameter update {sorted(changes)} {reason}")
            return SetParametersResult(successful=False, reason=reason)
        limits_changed = any(cfg[k] != self._config[k] for k in ("force_limit", "torque_limit", "feed_min", "feed_max"))
        group = self._config_group(cfg)
        if limits_changed or group != self._group:
            self._limit_cap, self._limit_reason = None, ""  # new limits or another job: judged afresh
        self._config, self._facts, self._group = cfg, facts, group
        self._runs_cache = None
        self._joint_limit_cache = None
        self.online.contact_force = float(cfg["contact_force"])
        self.online._near_singular = float(cfg["manipulability_threshold"])
        self.online.set_facts(facts)
        self._update_recommendation()
        return SetParametersResult(successful=True)

    # ------------------------------------------------------------ store & recommendation

    def _open_store(self, path: str, timeout: float = 0.5) -> None:
        """Open the store; on failure run without persistence and retry every store_retry_period s."""
        if not path:
            self.store_error = "store_path is empty: runs are not persisted"
            return
        try:
            self.store = CalibrationStore(os.path.expanduser(path), timeout=timeout)
        except StoreError as exc:
            self.store, self.store_error = None, f"{exc}; running without persistence (retrying)"
            self._schedule_store_retry()
            self.get_logger().error(self.store_error)
            return
        self._store_retry_at = math.inf
        self.store_error = ""
        self._flush_memory()

    def _store_failed(self, exc: StoreError, *, reading: bool) -> None:
        """A read or write failed: runs stay in memory and are written later; the file is never rewritten.

        A store that cannot be read is closed and reopened later; one that can be read but
        not written (full, locked) stays open for reading and the writes are retried.
        """
        if reading and self.store is not None:
            self.store.close()
            self.store = None
        self.store_error = f"{exc}; runs kept in memory until the store can be written (retrying)"
        self._schedule_store_retry()
        self._runs_cache = None
        self.get_logger().error(self.store_error)

    def _schedule_store_retry(self) -> None:
        self._store_retry_at = time.monotonic() + float(self.get_parameter("store_retry_period").value)

    def _flush_memory(self) -> None:
        """Write the runs kept in memory while the store could not take them, oldest first."""
        while self._memory and self.store is not None:
            try:
                self.store.add(self._memory[0])
            except StoreError as exc:
                self._store_failed(exc, reading=False)
                return
            self._memory.pop(0)
            self._runs_cache = None
            self.store_error = ""
            self._store_retry_at = math.inf

    def _retry_store(self) -> None:
        if time.monotonic() < self._store_retry_at:
            return
        if self.store is None:
            self._open_store(self.get_parameter("store_path").value, timeout=0.05)  # never stall the inputs
            reopened: CalibrationStore | None = self.store
            if reopened is not None:
                self.get_logger().info(f"calibration store {reopened.path} open again; runs persisted")
                self._update_recommendation()
        elif self._memory:
            self._flush_memory()
            if not self._memory:
                self.get_logger().info(f"calibration store {self.store.path} written again; runs persisted")

    def _group_runs(self) -> list[StoredRun]:
        """The finished runs of the current group: the store's and those only in memory (cached)."""
        if self._runs_cache is not None:
            return self._runs_cache
        runs = [r for r in self._memory if r.group == self._group]
        if self.store is not None:
            try:
                runs = self.store.runs(self._group) + runs
            except StoreError as exc:
                self._store_failed(exc, reading=True)
        self._runs_cache = runs
        return runs

    def _environment(self, feed: float) -> tuple[float, float] | None:
        runs = self._group_runs()
        if not runs:
            return None
        feeds = [r.feed_rate for r in runs]
        if max(feeds) - min(feeds) < 1e-9 * max(feeds):
            return runs[-1].effective_mass, runs[-1].effective_inertia
        m = float(fit_linear(feeds, [r.effective_mass for r in runs])(feed))
        i = float(fit_linear(feeds, [r.effective_inertia for r in runs])(feed))
        return (m, i) if m > 0 and i > 0 else None

    def _joint_limit(self) -> JointTorqueLimit | None:
        """Joint torques per unit cutting load at the live pose (recomputed with the FK, every 20 ms)."""
        q = self.online._q
        if q is None:
            return None
        key = self.online._last_fk
        if self._joint_limit_cache is not None and self._joint_limit_cache[0] == key:
            return self._joint_limit_cache[1]
        st = self.online.model.state(q)
        try:
            jl: JointTorqueLimit | None = JointTorqueLimit.from_jacobian(
                st.jacobian,
                self.online._n_v,
                self.online._n_w,
                self.online.model.gravity_torque(q),
                self.online.model.effort_limit,
                JOINT_NAMES,
            )
        except ModelError:
            jl = None
        self._joint_limit_cache = (key, jl)
        return jl

    def _limits(self) -> tuple[float, float]:
        """F_max [N], T_max [N m] of eq 25: the configured limits, at most the sensor's range (DESIGN §2)."""
        cfg = self._config
        return (
            min(float(cfg["force_limit"]), float(cfg["sensor_force_range"])),
            min(float(cfg["torque_limit"]), float(cfg["sensor_torque_range"])),
        )

    def _update_recommendation(self) -> None:
        cfg = self._config
        force_max, torque_max = self._limits()
        rc = RecommendConfig(
            f_min=float(cfg["feed_min"]),
            f_max=float(cfg["feed_max"]),
            beta=float(cfg["beta"]),
            task_length=float(self._facts.task_length or 0.01),
            force_max=force_max,
            torque_max=torque_max,
            default_feed=float(cfg["feed_rate"]),
        )
        rec = recommend_feed(self._group_runs(), rc, self._joint_limit())
        cap = self._limit_cap
        if cap is not None and rec.feed_rate > cap:
            if cap >= rc.f_min:
                rec = Recommendation(cap, "limit", rec.runs, rec.optimization, "limit", self._limit_reason)
            else:
                note = f"no feed down to feed_min satisfies the limits ({self._limit_reason}): at feed_min"
                rec = Recommendation(rc.f_min, "infeasible", rec.runs, rec.optimization, "limit", note)
        if not math.isfinite(rec.feed_rate):
            self.counters["withheld_outputs"] += 1
            self.get_logger().error(f"recommended feed not finite ({rec.reason}): not published")
            return
        changed = self._recommendation is None or rec.feed_rate != self._recommendation.feed_rate
        self._recommendation = rec
        self.pub_feed.publish(Float64(data=float(rec.feed_rate)))
        if changed:
            self.get_logger().info(f"recommended feed {rec.feed_rate * 1000:.4g} mm/s ({rec.reason}; {rec.runs} runs)")

    # ------------------------------------------------------------ callbacks

    def _warn(self, kind: str, text: str) -> None:
        """A warning of one kind at most every WARN_PERIOD s (the counters keep the full tally)."""
        now = time.monotonic()
        if len(self._warned) > 256:  # kinds keyed by input values (frame ids) stay bounded
            self._warned.clear()
        if now - self._warned.get(kind, -math.inf) >= WARN_PERIOD:
            self._warned[kind] = now
            self._last_warning = text
            self.get_logger().warning(text)

    def _stamp(self, msg: JointState | WrenchStamped) -> float:
        t = stamp_to_sec(msg.header.stamp)
        if t > 0.0:
            return t
        self.counters["unstamped"] += 1
        self._warn("unstamped", "input with header stamp 0: stamped with the node's clock on arrival")
        return float(self.get_clock().now().nanoseconds) * 1e-9

    def _guard(self, where: str, exc: Exception) -> None:
        """Last line of defence: an unexpected error in a callback is logged and counted, never fatal."""
        self.counters["internal_errors"] += 1
        self._internal_error = f"{where}: {type(exc).__name__}: {exc}"
        self._warn(f"internal:{where}", f"internal error in {self._internal_error} (the twin goes on)")

    def _on_joints(self, msg: JointState) -> None:
        try:
            self._joints(msg)
        except Exception as exc:  # a bug must not take the cell's twin down
            self._guard("joint_states callback", exc)

    def _on_wrench(self, msg: WrenchStamped) -> None:
        try:
            self._wrench(msg)
        except Exception as exc:  # a bug must not take the cell's twin down
            self._guard("wrench callback", exc)

    def _joints(self, msg: JointState) -> None:
        self.counters["joint_states_received"] += 1
        self._last_input["joints"] = self.get_clock().now().nanoseconds * 1e-9
        got = self._mapper.convert(msg)
        if isinstance(got, str):
            self.counters["ignored_joint_states"] += 1
            # Throttled per problem (which joints are missing, or the lengths), so each one is named.
            kind = "joints:" + (",".join(self._mapper.missing) or "lengths")
            self._warn(kind, f"{got}: ignored ({self.counters['ignored_joint_states']} so far)")
            return
        q, dq = got
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(dq))):
            self.counters["nan_samples"] += 1
            self.counters["nan_joint_states"] += 1
            bad = [
                f"{field}[{name}]"
                for field, values in (("position", q), ("velocity", dq))
                for name, v in zip(JOINT_NAMES, values, strict=True)
                if not math.isfinite(float(v))
            ]
            self._warn(
                "nan_joints",
                f"joint_states with non-finite {', '.join(bad)}: dropped ({self.counters['nan_joint_states']} so far)",
            )
            return
        self.online.add_joints(self._stamp(msg), q, dq)

    def _wrench(self, msg: WrenchStamped) -> None:
        self.counters["wrench_received"] += 1
        self._last_input["wrench"] = self.get_clock().now().nanoseconds * 1e-9
        w = wrench_to_array(msg)
        if not np.all(np.isfinite(w)):
            self.counters["nan_samples"] += 1
            self.counters["nan_wrench"] += 1
            bad = [f for f, v in zip(WRENCH_FIELDS, w, strict=True) if not math.isfinite(float(v))]
            self._warn(
                "nan_wrench",
                f"wrench with non-finite {', '.join(bad)}: dropped ({self.counters['nan_wrench']} so far)",
            )
            return
        frame = msg.header.frame_id
        if frame not in ("tool0", "tool0_controller"):
            self._warn(f"frame:{frame}"[:80], f"wrench in frame {frame!r}: read as tool0_controller (the TCP)")
            frame = "tool0_controller"
        for event in self.online.add_wrench(self._stamp(msg), w, frame):
            if isinstance(event, WindowImpulse):
                self._publish_window(event)
            else:
                self._finish_run(event)

    def _impulse_msg(self, t: float, lin: float, ang: float, n_v: np.ndarray, n_w: np.ndarray) -> WrenchStamped:
        out = WrenchStamped()
        out.header.stamp = sec_to_stamp(t)
        out.header.frame_id = "base_link"
        f, tq = -lin * n_v, -ang * n_w
        out.wrench.force.x, out.wrench.force.y, out.wrench.force.z = (float(f[0]), float(f[1]), float(f[2]))
        out.wrench.torque.x, out.wrench.torque.y, out.wrench.torque.z = (float(tq[0]), float(tq[1]), float(tq[2]))
        return out

    def _publish_window(self, w: WindowImpulse) -> None:
        self.counters["windows"] += 1
        if w.saturated:
            self.counters["saturated_windows"] += 1
            self._warn("saturated", "FT sensor at its range: the window's impulse is clipped and not published")
        elif self._finite(w.linear_impulse, w.angular_impulse, *w.n_v, *w.n_omega):
            self.pub_meas.publish(self._impulse_msg(w.end, w.linear_impulse, w.angular_impulse, w.n_v, w.n_omega))
        if w.predicted_linear is not None and w.predicted_angular is not None:
            if self._finite(w.predicted_linear, w.predicted_angular):
                self.pub_pred.publish(
                    self._impulse_msg(w.end, w.predicted_linear, w.predicted_angular, w.n_v, w.n_omega)
                )
        self._check_limits(w)

    def _finite(self, *values: float) -> bool:
        if all(math.isfinite(float(v)) for v in values):
            return True
        self.counters["withheld_outputs"] += 1
        self._warn("non_finite", "an output was not finite: withheld")
        return False

    # ------------------------------------------------------------ limits (eq 25)

    def _check_limits(self, w: WindowImpulse) -> None:
        """Check the load of this window (measured, and predicted) against the limits; lower the feed at once."""
        on = self.online
        force, torque = on.smoothed, on.smoothed_torque
        if w.predicted_linear is not None and w.predicted_angular is not None:
            dt_c = on.contact_time
            force, torque = max(force, w.predicted_linear / dt_c), max(torque, w.predicted_angular / dt_c)
        if not (math.isfinite(force) and math.isfinite(torque)):
            return
        check = check_limits(force, torque, *self._limits(), self._joint_limit(), saturated=w.saturated)
        if check.ok:
            return
        now = time.monotonic()
        self._limit_check, self._limit_exceeded_at = check, now
        feed = w.feed_rate if self._facts.robot == "free" and w.feed_rate > 0 else float(self._facts.feed_rate or 0)
        cap = self._limit_cap
        # From the feed actually cut and the load it gives, so repeated checks never compound.
        if feed > 0:
            new = lowered_feed(feed, check)
            if cap is None or new < cap:
                self.counters["limit_events"] += 1
                self._limit_cap = new
                self._limit_reason = f"{'; '.join(check.exceeded)} at {feed * 1000:.4g} mm/s"
                self.get_logger().error(
                    f"limit exceeded: {self._limit_reason}; recommended feed lowered to at most {new * 1000:.4g} mm/s"
                )
                self._update_recommendation()
        if now - self._last_limit_diag >= 0.1:  # tell /diagnostics now, not at the next period
            self._last_limit_diag = now
            self._publish_diagnostics()

    def _finish_run(self, run: FinishedRun) -> None:
        self._last_estimate = run
        est = run.estimate
        if est is None:
            self.counters["rejected_runs"] += 1
            self.get_logger().warning(f"run not estimated: {run.error}")
            self._publish_result(run, None)
            return
        self.counters["runs"] += 1
        prior = self._predict_run(est)  # eq 23 from what was known before this run
        f = run.facts
        stored = StoredRun(
            task=f.task,
            material=f.material,
            rpm=f.rpm,
            teeth=f.teeth,
            diameter=f.diameter,
            robot=f.robot,
            feed_rate=est.feed_rate,
            effective_mass=est.effective_mass,
            effective_mass_std=est.effective_mass_std,
            effective_inertia=est.effective_inertia,
            effective_inertia_std=est.effective_inertia_std,
            linear_impulse=est.linear_impulse,
            angular_impulse=est.angular_impulse,
            mean_force=est.mean_force,
            mean_torque=est.mean_torque,
            chip_windows=est.chip_windows,
            source="live",
            extra=extra_json(
                start=run.start,
                end=run.end,
                manipulability=est.manipulability,
                mass_conditioning=est.mass_conditioning,
                notes=list(est.notes),
            ),
        )
        self._memory.append(stored)  # written at once, or kept until the store takes it
        if self.store is not None and not self.store_error:
            self._flush_memory()
        else:
            self._retry_store()
        if len(self._memory) > MEMORY_RUNS:
            self._memory.pop(0)
        self._runs_cache = None
        inertia = InertiaStamped()
        inertia.header.stamp = sec_to_stamp(run.end)
        inertia.header.frame_id = "tool0_controller"
        inertia.inertia.m = float(est.effective_mass)
        inertia.inertia.izz = float(est.effective_inertia)
        if self._finite(est.effective_mass, est.effective_inertia):
            self.pub_inertia.publish(inertia)
        self._update_recommendation()
        self._publish_result(run, stored, prior)
        self.get_logger().info(
            f"run {self.counters['runs']}: feed {est.feed_rate * 1000:.4g} mm/s, M* {est.effective_mass:.4g} "
            f"± {est.effective_mass_std:.2g} kg, I* {est.effective_inertia:.4g} ± {est.effective_inertia_std:.2g} "
            f"kg m^2 over {est.chip_windows} chip windows"
        )

    def _predict_run(self, est: Any) -> tuple[float, float] | None:
        """Predicted impulse per chip of a finished run from the M*, I* known before it (eq 23)."""
        env = self._environment(est.feed_rate)
        if env is None:
            return None
        try:
            sol = generalized_impulse(est.robot_term, est.chip_speed, est.angular_speed, env[0], env[1])
        except ModelError:
            return None
        return sol.linear_impulse, sol.angular_impulse

    def _publish_result(
        self, run: FinishedRun, stored: StoredRun | None, prior: tuple[float, float] | None = None
    ) -> None:
        status = DiagnosticStatus()
        status.name = f"{self.get_fully_qualified_name()}: run"
        status.hardware_id = "ur5e"
        est = run.estimate
        values: dict[str, Any] = {
            "start": run.start,
            "end": run.end,
            "task": run.facts.task,
            "rpm": run.facts.rpm,
            "robot": run.facts.robot,
        }
        saturated = max(run.saturated_samples, est.saturated_samples if est is not None else 0)
        values["saturated_samples"] = saturated
        if est is None:
            status.level, status.message = WARN, f"run not estimated: {run.error}"
        else:
            status.level, status.message = OK, "run estimated"
            if saturated:
                status.level = WARN
                status.message = f"run estimated; {saturated} samples at the sensor range: their windows excluded"
            if est.notes:
                values["notes"] = "; ".join(est.notes)
            env = self._environment(est.feed_rate)
            values.update(
                feed_rate=est.feed_rate,
                effective_mass=est.effective_mass,
                effective_mass_std=est.effective_mass_std,
                effective_inertia=est.effective_inertia,
                effective_inertia_std=est.effective_inertia_std,
                measured_linear_impulse=est.linear_impulse,
                measured_angular_impulse=est.angular_impulse,
                chip_windows=est.chip_windows,
                mean_force=est.mean_force,
                mean_torque=est.mean_torque,
                trend_effective_mass=env[0] if env else math.nan,
                trend_effective_inertia=env[1] if env else math.nan,
                predicted_linear_impulse=prior[0] if prior else math.nan,
                predicted_angular_impulse=prior[1] if prior else math.nan,
            )
        rec = self._recommendation
        if rec is not None:
            values["recommended_feed_rate"] = rec.feed_rate
            values["recommendation"] = rec.reason
        status.values = [KeyValue(key=k, value=repr(v) if isinstance(v, float) else str(v)) for k, v in values.items()]
        if stored is not None:
            values["stored"] = "memory only" if any(r is stored for r in self._memory) else "yes"
            status.values.append(KeyValue(key="stored", value=str(values["stored"])))
        self.pub_result.publish(status)

    def _on_tare(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        response.success = self.online.tare()
        response.message = "tared" if response.success else "cannot tare while the tool is in contact (or no data yet)"
        return response

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.online.reset()
        self._limit_cap, self._limit_reason, self._limit_check = None, "", None
        self._limit_exceeded_at = -math.inf
        self._update_recommendation()
        response.success, response.message = True, "estimator and limit cap reset (stored runs kept)"
        return response

    # ------------------------------------------------------------ diagnostics

    def _status(self, name: str, level: bytes, message: str, **values: Any) -> DiagnosticStatus:
        s = DiagnosticStatus(
            level=level, name=f"{self.get_fully_qualified_name()}: {name}", message=message, hardware_id="ur5e"
        )
        s.values = [KeyValue(key=k, value=f"{v:.6g}" if isinstance(v, float) else str(v)) for k, v in values.items()]
        return s

    def _input_counts(self) -> dict[str, int]:
        on = self.online
        return {
            **self.counters,
            "out_of_order": on.out_of_order,
            "time_jumps": on.time_jumps,
            "saturated_samples": on.saturated_samples,
            "aborted_runs": on.aborted_runs,
            "rebiased": on.rebiased,
        }

    def diagnostics(self, *, tick: bool = False) -> list[DiagnosticStatus]:
        """The node's health, as published on /diagnostics (``tick``: a period ends: recent = since the last)."""
        now = self.get_clock().now().nanoseconds * 1e-9
        timeout = float(self._config["stale_timeout"])
        stale = [k for k in ("wrench", "joints") if now - self._last_input.get(k, -math.inf) > timeout]
        topics = {
            "wrench": self.get_parameter("wrench_topic").value,
            "joints": self.get_parameter("joint_states_topic").value,
        }
        counts = self._input_counts()
        prev = self._prev_counts if self._prev_counts is not None else dict.fromkeys(counts, 0)
        recent = {
            k: counts[k] - prev.get(k, 0)
            for k in (
                "nan_wrench",
                "nan_joint_states",
                "ignored_joint_states",
                "unstamped",
                "out_of_order",
                "saturated_samples",
                "time_jumps",
            )
            if counts[k] > prev.get(k, 0)
        }
        if tick:
            self._prev_counts = counts
        if stale:
            level, msg = STALE, "no data on " + ", ".join(topics[k] for k in stale) + ": recommendation held"
        elif recent:
            level = WARN
            msg = "recently: " + ", ".join(f"{n} {k.replace('_', ' ')}" for k, n in recent.items())
        else:
            level, msg = OK, "receiving"
        inputs = self._status("inputs", level, msg, **counts, last_warning=self._last_warning)
        on = self.online
        last = self._last_estimate
        est_values: dict[str, Any] = {
            "phase": on.phase,
            "bias_force": on.bias[:3].tolist() if on.bias is not None else "unknown",
            "noise": on.noise,
            "aborted_runs": on.aborted_runs,
            "last_abort": on.aborted[-1] if on.aborted else "",
        }
        level, msg = OK, f"{on.phase}, {self.counters['runs']} runs"
        if last is not None and last.estimate is not None:
            est_values.update(
                effective_mass=last.estimate.effective_mass,
                effective_mass_std=last.estimate.effective_mass_std,
                effective_inertia=last.estimate.effective_inertia,
                effective_inertia_std=last.estimate.effective_inertia_std,
            )
        elif last is not None:
            level, msg = WARN, f"{msg}; last run not estimated: {last.error}"
        if on.bias is None and not stale:
            level, msg = WARN, f"{msg}; learning the sensor bias (no contact detection yet)"
        if self._internal_error:
            level, msg = ERROR, f"{msg}; internal error ({self.counters['internal_errors']}): {self._internal_error}"
        estimator = self._status("estimator", level, msg, **est_values)
        limits = self._limits_status()
        pose_level, pose_msg, w = OK, "no pose yet", math.nan
        if on._q is not None:
            w = on.model.manipulability(on._q)
            near = w < float(self._config["manipulability_threshold"])
            pose_level, pose_msg = (WARN, "near-singular: predictions withheld") if near else (OK, "well conditioned")
        pose = self._status("pose", pose_level, pose_msg, manipulability=w)
        self._retry_store()
        runs = self._group_runs()
        store = self._status(
            "calibration store",
            OK if self.store is not None and not self.store_error else ERROR,
            self.store_error or "persisting runs",
            path=self.store.path if self.store else str(self.get_parameter("store_path").value),
            runs_in_group=len(runs),
            runs_in_memory_only=len(self._memory),
        )
        rec = self._recommendation
        rec_level = OK
        if rec is not None and rec.reason == "infeasible":
            rec_level = ERROR
        elif rec is not None and rec.reason == "limit":
            rec_level = WARN
        recommendation = self._status(
            "recommendation",
            rec_level,
            "none" if rec is None else f"{rec.feed_rate * 1000:.4g} mm/s ({rec.reason})",
            feed_rate=rec.feed_rate if rec else math.nan,
            runs=rec.runs if rec else 0,
            note=rec.note if rec else "",
            limit_cap=self._limit_cap if self._limit_cap is not None else "none",
        )
        return [inputs, estimator, limits, pose, store, recommendation]

    def _limits_status(self) -> DiagnosticStatus:
        """Force, torque and joint-torque margins now; ERROR while (and LIMIT_HOLD s after) one is exceeded."""
        on = self.online
        force_lim, torque_lim = self._limits()
        force, torque = max(on.smoothed, 0.0), max(on.smoothed_torque, 0.0)
        values: dict[str, Any] = {
            "force": force,
            "force_margin": force_lim - force,
            "torque": torque,
            "torque_margin": torque_lim - torque,
        }
        now_check = check_limits(force, torque, force_lim, torque_lim, self._joint_limit())
        if now_check.joint_margin is not None:
            values.update(joint_torque_margin=now_check.joint_margin, limiting_joint=now_check.limiting_joint)
        held = self._limit_check  # the latest check that failed
        recent = time.monotonic() - self._limit_exceeded_at <= LIMIT_HOLD
        if not now_check.ok:
            level, msg = ERROR, "limit exceeded: " + "; ".join(now_check.exceeded)
        elif held is not None and recent:
            level, msg = (
                ERROR,
                "limit exceeded (within the last {:g} s): {}".format(LIMIT_HOLD, "; ".join(held.exceeded)),
            )
        elif force_lim - force < 0.2 * force_lim or torque_lim - torque < 0.2 * torque_lim:
            level, msg = WARN, "force/torque within 20 % of the limit"
        else:
            level, msg = OK, "within limits"
        if self._limit_cap is not None:
            values.update(feed_cap=self._limit_cap, cap_reason=self._limit_reason)
            if level == OK:
                level, msg = WARN, f"feed capped at {self._limit_cap * 1000:.4g} mm/s after: {self._limit_reason}"
        values["limit_events"] = self.counters["limit_events"]
        return self._status("limits", level, msg, **values)

    def _on_diagnostics_timer(self) -> None:
        try:
            self._publish_diagnostics(tick=True)
        except Exception as exc:  # a bug must not take the cell's twin down
            self._guard("diagnostics", exc)

    def _publish_diagnostics(self, tick: bool = False) -> None:
        arr = DiagnosticArray()
        arr.header.stamp = self.get_clock().now().to_msg()
        arr.status = self.diagnostics(tick=tick)
        self.pub_diag.publish(arr)

    def destroy_node(self) -> None:
        if self.store is not None:
            self.store.close()
        super().destroy_node()


def make_executor() -> Executor:
    """The executor the nodes spin on: ``UR5E_TWIN_EXECUTOR`` = single (default) or events.

    rclpy's EventsExecutor (experimental in Jazzy) receives more messages per second,
    but in rclpy 7.1 its ``spin()`` does not fire timers (the diagnostics) nor return
    on SIGINT, so the default is the SingleThreadedExecutor.
    """
    if os.environ.get("UR5E_TWIN_EXECUTOR", "single") == "events":
        from rclpy.experimental.events_executor import EventsExecutor

        return EventsExecutor()
    return SingleThreadedExecutor()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``twin_node`` (``ros2 run ur5e_impulse_twin twin_node``)."""
    if args is None:
        args = sys.argv
    if any(a in ("-h", "--help") for a in args[1:]) and "--ros-args" not in args:
        print(
            "usage: twin_node [--ros-args -p name:=value ... --params-file config/twin_node.yaml]\n\n"
            "The ur5e_impulse_twin twin node: subscribes to /joint_states and\n"
            "/force_torque_sensor_broadcaster/wrench, publishes ~/predicted_impulse, ~/measured_impulse,\n"
            "~/effective_inertia, ~/recommended_feed_rate (latched), ~/run_result and /diagnostics;\n"
            "services ~/tare, ~/reset. Parameters: see config/twin_node.yaml."
        )
        return 0
    rclpy.init(args=list(args))
    node = None
    try:
        node = TwinNode()
        executor = make_executor()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError as exc:
        # A message being taken while SIGINT shuts the context down: a shutdown, not a crash.
        if ok():
            raise
        print(f"twin_node: stopped while receiving ({exc})", file=sys.stderr)
    except TwinError as exc:
        print(f"twin_node: error: {exc}", file=sys.stderr)
        return 2
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
