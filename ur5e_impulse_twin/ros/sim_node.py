"""The sim node: stands in for the UR5e and its wrist FT sensor.

It publishes what the UR ROS 2 driver publishes, ``/joint_states``
(sensor_msgs/JointState) and ``/force_torque_sensor_broadcaster/wrench``
(geometry_msgs/WrenchStamped, frame ``tool0_controller``), in one of two modes:

- **bag**: replays rosbag2 bags like ``ros2 bag play`` (rate, loop, start
  offset, delay, topic selection, remaps, ``/clock``, pause/resume/play-next
  services), several bags one after another, each topic with the QoS its
  recorder offered. Raw CDR bytes go out unchanged unless header stamps are
  rewritten to now. Messages play in log-time order; a jump in log time longer
  than ``max_gap`` plays as ``max_gap`` (a bag made of two recordings an hour
  apart does not sleep an hour), and a loop pass lasts at least
  ``loop_min_period`` (a one-message bag does not flood). A bag lacking one of
  the driver topics is replayed with a warning naming it (and ``~/status``
  lists it); a message that cannot be deserialised (when stamps are
  rewritten) is skipped with an error naming the bag and topic.
- **live**: synthesizes machining runs (``core.synth``) hole after hole and
  publishes them as they fall due, stamped with the node clock; it can take the
  feed of each later hole from a twin's latched recommendation (closing the
  twin's loop), and announces every hole with its feed and ground truth on
  ``~/hole``.

A plan's times run ``rate`` times faster than the recorded / synthesized times.
Bag replay is scheduled on a steady clock (like ``ros2 bag play``); live runs on
the node clock, so ``use_sim_time`` works. Bad input (a missing or malformed
bag, an invalid parameter) is one error line and exit code 2.
"""

from __future__ import annotations

import importlib
import importlib.util
import itertools
import json
import math
import sys
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Final

import numpy as np
import rclpy
import rclpy.logging
from geometry_msgs.msg import WrenchStamped
from numpy.typing import NDArray
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.context import Context
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from rclpy.timer import Timer
from rclpy.utilities import try_shutdown
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from ..bag.errors import BagError, BagWarning
from ..bag.reader import RawMessage, open_bag, read_raw
from ..bag.writer import JOINT_STATES_TOPIC, WRENCH_TOPIC
from ..core.errors import ModelError, TwinError
from ..core.predict import check_robot_mode
from ..core.process import check_task
from ..core.robot import UR5eModel
from ..core.synth import RunSpec, SensorModel, SynthRun, default_spec, load_chip_load, synthesize_run
from .convert import make_joint_state, make_wrench, qos_from_bag

__all__ = [
    "EXIT_BAD_INPUT",
    "EXIT_FAILED",
    "EXIT_OK",
    "BagSource",
    "Playhead",
    "SimConfigError",
    "SimNode",
    "driver_qos",
    "main",
    "message_class",
    "parse_remaps",
    "plan_bags",
    "replay_qos",
]

EXIT_OK: Final = 0
EXIT_FAILED: Final = 1  # a replay or run that broke off (a bag damaged mid-way)
EXIT_BAD_INPUT: Final = 2  # a missing or malformed bag, an invalid parameter

NODE_NAME: Final = "sim_node"
#: Where the live mode publishes (relative, so a namespace or remap moves them).
LIVE_JOINT_STATES: Final = JOINT_STATES_TOPIC.lstrip("/")
LIVE_WRENCH: Final = WRENCH_TOPIC.lstrip("/")
DEFAULT_RECOMMENDATION_TOPIC: Final = "/twin_node/recommended_feed_rate"
#: Feeds a recommendation may set [m/s]; above this it is most likely mm/s sent as m/s.
MAX_FEED_RATE: Final = 0.05
TICK_PERIOD: Final = 0.004  # s: publish everything due, 250 times a second
MAX_PER_TICK: Final = 20000  # messages; bounds a tick when the rate is huge
STATUS_PERIOD: Final = 1.0  # s
#: The topics of the UR driver that a replay stands in for; a bag lacking one is replayed with a warning.
DRIVER_TOPICS: Final = (JOINT_STATES_TOPIC, WRENCH_TOPIC)
#: A looped bag up to this size [bytes of messages] is kept in memory after its first pass, so a short
#: bag looped fast does not reopen its files many times a second.
LOOP_CACHE_BYTES: Final = 64 * 1024 * 1024
JUMP_WARNINGS: Final = 5  # log-time jumps warned one by one; the rest are counted in ~/status

Array = NDArray[np.float64]


class SimConfigError(TwinError, ValueError):
    """A sim node parameter or bag plan is invalid; the message names the input and what is wrong."""


# --------------------------------------------------------------------------- QoS


def _qos(
    depth: int,
    reliability: ReliabilityPolicy = ReliabilityPolicy.RELIABLE,
    durability: DurabilityPolicy = DurabilityPolicy.VOLATILE,
) -> QoSProfile:
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability)


def driver_qos() -> QoSProfile:
    """What the UR driver's ros2_control broadcasters offer: reliable, volatile, keep last 10."""
    return _qos(10)


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local: a late subscriber still gets the last ``depth`` messages."""
    return _qos(depth, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def clock_qos() -> QoSProfile:
    """rclcpp's ClockQoS, which ``ros2 bag play --clock`` uses: best effort, keep last 1."""
    return _qos(1, reliability=ReliabilityPolicy.BEST_EFFORT)


MAX_DEPTH: Final = 10000


def replay_qos(qos: QoSProfile, rate: float, frequency: float) -> QoSProfile:
    """``qos`` for publishing a ``frequency`` [Hz] stream ``rate`` times faster.

    Reliability, durability and history kind stay as given; a keep-last depth is
    scaled with the rate, so the writer holds the same span of time for late
    acknowledgements as the original publisher did (10 at 500 Hz: 20 ms), and
    at least two ticks' worth of messages. A reliable keep-last writer drops
    samples not yet acknowledged once more than ``depth`` are outstanding; depth
    is not part of QoS matching, so subscribers match exactly as before.
    """
    if qos.history != HistoryPolicy.KEEP_LAST:
        return qos
    scale = max(rate, 1.0)
    depth = max(qos.depth, math.ceil(qos.depth * scale), math.ceil(2.0 * frequency * scale * TICK_PERIOD) + 1)
    depth = min(depth, max(MAX_DEPTH, qos.depth))
    return qos if depth == qos.depth else _qos(depth, qos.reliability, qos.durability)


# --------------------------------------------------------------------------- ROS-free helpers


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``["from:=to", ...]`` -> {from: to}; SimConfigError naming the bad entry."""
    out: dict[str, str] = {}
    for item in items:
        src, sep, dst = item.partition(":=")
        src, dst = src.strip(), dst.strip()
        if not sep or not src or not dst:
            raise SimConfigError(f"remap entry {item!r} is not of the form 'from:=to'")
        if src in out and out[src] != dst:
            raise SimConfigError(f"remap entries map {src!r} to both {out[src]!r} and {dst!r}")
        out[src] = dst
    return out


def _remapped(topic: str, remaps: Mapping[str, str]) -> str:
    """The name ``topic`` is published under (a remap key matches with or without the leading slash)."""
    if topic in remaps:
        return remaps[topic]
    bare = topic.lstrip("/")
    for src, dst in remaps.items():
        if src.lstrip("/") == bare:
            return dst
    return topic


def message_class(msgtype: str) -> Any:
    """The Python message class of ``pkg/msg/Name`` (or ``pkg/Name``), None if it is not installed."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        pkg, kind, name = parts[0], "msg", parts[1]
    elif len(parts) == 3:
        pkg, kind, name = parts
    else:
        return None
    if kind != "msg" or not all(p.isidentifier() for p in (pkg, name)):
        return None
    # A type name comes from a bag: import only a ROS interface package (one with rosidl
    # type support next to it), never whatever module the name happens to name.
    try:
        spec = importlib.util.find_spec(pkg)
    except (ImportError, ValueError):
        return None
    locations = list(spec.submodule_search_locations or []) if spec is not None else []
    if not any(Path(loc).glob(f"{pkg}_s__rosidl_typesupport_*") for loc in locations):
        return None
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
    except ImportError:
        return None
    return getattr(module, name, None)


def _has_header(cls: Any) -> bool:
    fields = getattr(cls, "get_fields_and_field_types", None)
    return callable(fields) and fields().get("header") == "std_msgs/Header"


class Playhead:
    """Maps a clock [ns] to play time [ns] at ``rate``, with pause, resume, jumps and rate changes.

    Play time is 0 until ``start_ns`` (a start delay) and then runs ``rate``
    times faster than the clock while not paused; ``clock_time`` is the inverse
    (the clock time at which a play time falls due).
    """

    def __init__(self, rate: float, *, start_ns: int, paused: bool = False) -> None:
        if not rate > 0.0 or not math.isfinite(rate):
            raise SimConfigError(f"rate must be a positive number (got {rate!r})")
        self._rate = float(rate)
        self._anchor_clock = int(start_ns)
        self._anchor_play = 0
        self._paused = paused

    @property
    def rate(self) -> float:
        return self._rate

    @property
    def paused(self) -> bool:
        return self._paused

    def play_time(self, now_ns: int) -> int:
        """Play time [ns] at clock time ``now_ns``."""
        if self._paused:
            return self._anchor_play
        return self._anchor_play + max(0, round((now_ns - self._anchor_clock) * self._rate))

    def clock_time(self, play_ns: int) -> int:
        """Clock time [ns] at which ``play_ns`` falls due (while playing)."""
        return self._anchor_clock + round((play_ns - self._anchor_play) / self._rate)

    def pause(self, now_ns: int) -> None:
        if not self._paused:
            self._anchor_play = self.play_time(now_ns)
            self._paused = True

    def resume(self, now_ns: int) -> None:
        if self._paused:
            self._anchor_clock = now_ns
            self._paused = False

    def jump(self, play_ns: int, now_ns: int) -> None:
        """Continue from ``play_ns`` (play-next while paused)."""
        self._anchor_play = play_ns
        self._anchor_clock = max(now_ns, self._anchor_clock) if self._paused else now_ns

    def set_rate(self, rate: float, now_ns: int) -> None:
        if not rate > 0.0 or not math.isfinite(rate):
            raise SimConfigError(f"rate must be a positive number (got {rate!r})")
        if not self._paused:
            self._anchor_play = self.play_time(now_ns)
            self._anchor_clock = max(now_ns, self._anchor_clock)  # keeps a pending start delay
        self._rate = float(rate)


@dataclass(frozen=True)
class BagSource:
    """One bag of a replay: the topics played from it and the log-time span played [ns]."""

    path: Path
    topics: tuple[str, ...]
    first_ns: int  # log time the replay starts at (bag start + start_offset)
    end_ns: int
    message_count: int  # messages of the played topics (index counts)
    topic_counts: tuple[tuple[str, int], ...] = ()  # (topic, messages) of the played topics
    missing: tuple[str, ...] = ()  # driver topics (of those asked for) this bag has no messages of

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.first_ns) * 1e-9

    def frequency(self, topic: str) -> float:
        """Mean message rate of ``topic`` in this bag [Hz] (0 if it is not played from it)."""
        count = dict(self.topic_counts).get(topic, 0)
        return count / self.duration_s if self.duration_s > 0.0 else float(count)


@dataclass(frozen=True)
class OutputTopic:
    """A topic as published: the name after remaps, its type, class and QoS (from the first bag that has it)."""

    bag_topic: str
    name: str
    msgtype: str
    msg_class: Any
    qos: QoSProfile
    has_header: bool


def plan_bags(
    paths: Sequence[str],
    *,
    topics: Sequence[str] = (),
    remaps: Mapping[str, str] | None = None,
    start_offset: float = 0.0,
    resolve: Callable[[str], Any] = message_class,
) -> tuple[list[BagSource], dict[str, OutputTopic], list[str]]:
    """Check the bags of a replay and decide what is played from each; return (sources, outputs, notes).

    ``topics`` selects (empty: every topic of each bag whose message type this
    Python has; the others are skipped with a note). A bag without messages of
    a driver topic (of those selected) is played with a note naming the topic
    (``BagSource.missing``). Raises BagError (a path that
    is no bag, a bag of which nothing is readable) or SimConfigError (an asked-for
    topic in none of the bags, a bag with nothing to play, types that disagree
    between bags or are not installed, an offset past a bag's end), each naming
    the bag and what is wrong.
    """
    remaps = dict(remaps or {})
    if not paths:
        raise SimConfigError("bag mode needs at least one bag: set the 'bags' parameter (a list of bag directories)")
    if not math.isfinite(start_offset) or start_offset < 0.0:
        raise SimConfigError(f"start_offset must be >= 0 s (got {start_offset!r})")
    wanted = list(dict.fromkeys(topics))
    sources: list[BagSource] = []
    outputs: dict[str, OutputTopic] = {}
    notes: list[str] = []
    seen: set[str] = set()
    missing_types: dict[str, str] = {}
    for path_text in paths:
        path = Path(path_text).expanduser()
        info = open_bag(path, scan=False)
        where = f"bag {str(path)!r}"
        seen.update(t.name for t in info.topics)
        notes += [f"{where}: {p}" for p in info.problems]
        chosen = []
        for topic in info.topics:
            if wanted and topic.name not in wanted:
                continue
            if topic.message_count == 0 and topic.read_count == 0:
                continue
            known = outputs.get(topic.name)
            if known is not None:
                if known.msgtype != topic.msgtype:
                    raise SimConfigError(
                        f"{where}, topic {topic.name!r}: type {topic.msgtype} differs from {known.msgtype} "
                        "in an earlier bag of the replay"
                    )
                chosen.append(topic.name)
                continue
            cls = resolve(topic.msgtype)
            if cls is None:
                if wanted:
                    raise SimConfigError(
                        f"{where}, topic {topic.name!r}: message type {topic.msgtype} is not installed in this "
                        "Python environment, so it cannot be published"
                    )
                missing_types[topic.name] = topic.msgtype
                continue
            name = _remapped(topic.name, remaps)
            qos = qos_from_bag(topic.offered_qos_profiles, driver_qos())
            outputs[topic.name] = OutputTopic(topic.name, name, topic.msgtype, cls, qos, _has_header(cls))
            chosen.append(topic.name)
        if not chosen:
            if wanted:
                what = f"has none of the topics {', '.join(wanted)} (it has {_listing(t.name for t in info.topics)})"
            elif missing_types:
                types = sorted({missing_types[t.name] for t in info.topics if t.name in missing_types})
                what = f"has no topic that can be published: type(s) {', '.join(types)} not installed"
            else:
                what = "holds no messages"
            raise SimConfigError(f"{where}: {what}")
        # Reading checks what the index cannot: a bag of which nothing is readable raises here.
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", BagWarning)
            read_raw(path, chosen).close()
        notes += [str(w.message) for w in caught if issubclass(w.category, BagWarning)]
        first = info.start_ns + round(start_offset * 1e9)
        if first > info.end_ns:
            raise SimConfigError(
                f"{where}: start_offset {start_offset:g} s is past its end (it lasts {info.duration_s:.3f} s)"
            )
        counts = tuple((t.name, t.message_count) for t in info.topics if t.name in chosen)
        missing = tuple(t for t in DRIVER_TOPICS if (not wanted or t in wanted) and t not in chosen)
        if missing:
            notes.append(
                f"{where}: has no {' and no '.join(missing)} messages, so nothing is published on "
                f"{'them' if len(missing) > 1 else 'it'} from this bag; replaying {', '.join(chosen)} only"
            )
        sources.append(BagSource(path, tuple(chosen), first, info.end_ns, sum(n for _, n in counts), counts, missing))
    absent = [t for t in wanted if t not in seen]
    if absent:
        raise SimConfigError(f"topic(s) {', '.join(absent)} are in none of the bags ({_listing(sorted(seen))})")
    for skipped, msgtype in sorted(missing_types.items()):
        notes.append(f"topic {skipped!r} skipped: message type {msgtype} is not installed in this Python environment")
    names: dict[str, str] = {}
    for out in outputs.values():
        other = names.setdefault(out.name, out.bag_topic)
        if other != out.bag_topic and outputs[other].msgtype != out.msgtype:
            raise SimConfigError(
                f"topics {other!r} and {out.bag_topic!r} are both published as {out.name!r} "
                f"but have different types ({outputs[other].msgtype}, {out.msgtype})"
            )
    return sources, outputs, notes


def _listing(names: Iterator[str] | Sequence[str]) -> str:
    items = list(names)
    return ", ".join(items) if items else "no topics"


# --------------------------------------------------------------------------- parameters


def _descriptor(
    description: str,
    *,
    read_only: bool = False,
    fp_range: tuple[float, float] | None = None,
    int_range: tuple[int, int, int] | None = None,
    constraints: str = "",
) -> Any:
    d = ParameterDescriptor(description=description, read_only=read_only, additional_constraints=constraints)
    if fp_range is not None:
        d.floating_point_range = [FloatingPointRange(from_value=fp_range[0], to_value=fp_range[1], step=0.0)]
    if int_range is not None:
        d.integer_range = [IntegerRange(from_value=int_range[0], to_value=int_range[1], step=int_range[2])]
    return d


@dataclass(frozen=True)
class _Param:
    name: str
    default: Any  # a value, or a Parameter.Type for arrays that default to empty
    description: str
    read_only: bool = True
    fp_range: tuple[float, float] | None = None
    int_range: tuple[int, int, int] | None = None
    constraints: str = ""


PARAMETERS: Final[tuple[_Param, ...]] = (
    _Param("mode", "bag", "bag: replay rosbag2 bags; live: synthesize machining runs", constraints="bag | live"),
    _Param(
        "rate",
        1.0,
        "playback speed: recorded / synthesized time runs this many times faster",
        read_only=False,
        fp_range=(1e-3, 1000.0),
    ),
    _Param(
        "delay", 0.0, "wall-clock delay before the first message [s] (lets subscribers connect)", fp_range=(0.0, 3600.0)
    ),
    _Param(
        "wait_for_subscribers",
        0,
        "start (then wait 'delay') once every published data topic has this many subscribers (0: don't wait)",
        int_range=(0, 1000, 1),
    ),
    _Param("exit_when_done", True, "exit (code 0) when everything is played", read_only=False),
    # --- bag mode
    _Param("bags", Parameter.Type.STRING_ARRAY, "bag mode: rosbag2 bag directories, played one after another"),
    _Param("loop", False, "bag mode: start again from the first bag after the last", read_only=False),
    _Param("start_offset", 0.0, "bag mode: start this far into each bag [s]", fp_range=(0.0, 1e6)),
    _Param("topics", Parameter.Type.STRING_ARRAY, "bag mode: topics to play (empty: all)"),
    _Param("remap", Parameter.Type.STRING_ARRAY, "bag mode: topic remaps 'from:=to' (to may be relative)"),
    _Param(
        "clock_frequency",
        0.0,
        "bag mode: publish /clock with the bag time at this frequency [Hz] (0: no /clock)",
        fp_range=(0.0, 1000.0),
    ),
    _Param("start_paused", False, "bag mode: start paused (~/resume, ~/play_next, ~/toggle_paused)"),
    _Param(
        "max_gap",
        1.0,
        "bag mode: a jump forward in log time longer than this [s of bag time] plays as this long "
        "(a bag of recordings hours apart does not sleep for hours); 0: play every gap in full",
        read_only=False,
        fp_range=(0.0, 1e9),
    ),
    _Param(
        "loop_min_period",
        0.1,
        "bag mode, loop: a pass over the bags lasts at least this long [s of bag time, scaled by rate], "
        "so a bag of one message or one instant does not flood",
        read_only=False,
        fp_range=(1e-3, 3600.0),
    ),
    _Param(
        "rewrite_timestamps",
        False,
        "bag mode: set header stamps to the node clock's now (else the recorded bytes go out unchanged)",
        read_only=False,
    ),
    # --- live mode
    _Param("task", "drilling", "live mode: machining task", constraints="drilling | milling"),
    _Param("rpm", 0.0, "live mode: spindle speed [rpm] (0: the tool config's)", fp_range=(0.0, 60000.0)),
    _Param(
        "feeds",
        [0.0],
        "live mode: feed rate per hole [m/s] (one value: every hole; 0: the tool config's); "
        "with follow_recommendation only the first is used",
    ),
    _Param("holes", 1, "live mode: number of holes (runs)", int_range=(1, 100000, 1)),
    _Param("material", "", "live mode: workpiece material of config/materials.yaml ('': the tool config's)"),
    _Param("thickness", 0.0, "live mode: plate thickness [m] (0: the tool config's)", fp_range=(0.0, 1.0)),
    _Param("cut_length", 0.0, "live mode: milling cut length [m] (0: the tool config's)", fp_range=(0.0, 10.0)),
    _Param("robot", "free", "live mode: free (the UR5e feeds) or rigid (locked arm, feed table)"),
    _Param("sample_rate", 500, "live mode: FT sample rate [Hz]", int_range=(500, 1000, 500)),
    _Param("noise", 1.0, "live mode: sensor noise, bias and jitter scale (0: ideal signals)", fp_range=(0.0, 100.0)),
    _Param("seed", 0, "live mode: random seed; hole k uses seed + k", int_range=(0, 2**31 - 1, 1)),
    _Param("gap", 1.0, "live mode: time between holes [s] (scaled by rate)", fp_range=(0.0, 3600.0)),
    _Param(
        "follow_recommendation",
        False,
        "live mode: holes after the first take the twin's latest recommended feed",
        read_only=False,
    ),
    _Param(
        "recommendation_topic",
        DEFAULT_RECOMMENDATION_TOPIC,
        "live mode: std_msgs/Float64 recommended feed [m/s] (reliable, transient-local)",
    ),
)


# --------------------------------------------------------------------------- the node


@dataclass(eq=False)
class _Segment:
    """A stretch of a replay where play time follows log time: log time ``first_log`` plays at ``base_play`` [ns].

    A replay is one segment per bag and pass, split further where the log time
    jumps (a gap longer than max_gap, a step back).
    """

    pass_index: int
    source: int
    base_play: int
    first_log: int


@dataclass
class _Pending:
    """The next message of a replay, with the play time it falls due at [ns] and its segment."""

    source: int
    pass_index: int
    raw: RawMessage
    play_ns: int
    segment: _Segment


@dataclass
class _Hole:
    """A synthesized run being published."""

    index: int
    run: SynthRun
    feed_rate: float
    source: str
    joint_play: NDArray[np.int64]
    wrench_play: NDArray[np.int64]
    end_play: int
    ji: int = 0
    wi: int = 0


class SimNode(Node):
    """Stands in for the UR5e and its FT sensor: bag replay or live synthesis (see the module docstring).

    ``finished`` completes when everything is played (and ``exit_when_done``) or
    playback broke off; ``exit_code`` then says how (EXIT_OK / EXIT_FAILED).
    Construction raises SimConfigError, BagError, ModelError or rclpy's
    ParameterException on bad input.
    """

    def __init__(
        self,
        node_name: str = NODE_NAME,
        *,
        context: Context | None = None,
        namespace: str | None = None,
        parameter_overrides: list[Parameter] | None = None,
        cli_args: list[str] | None = None,
    ) -> None:
        super().__init__(
            node_name,
            context=context,
            namespace=namespace,
            parameter_overrides=parameter_overrides,
            cli_args=cli_args,
        )
        self.finished: Future = Future()
        self.exit_code = EXIT_OK
        self.state = "starting"
        self._timers: list[Timer] = []
        self._warned: set[str] = set()
        self._messages: Iterator[tuple[int, int, RawMessage]] | None = None
        self._clock_source: Clock = self.get_clock()
        self._playhead = Playhead(1.0, start_ns=0, paused=True)
        self._wait_for = 0
        self._hole_log: list[dict[str, Any]] = []
        try:
            self._values = self._declare_parameters()
            self._mode = str(self._values["mode"])
            self._rate = float(self._values["rate"])
            self._exit_when_done = bool(self._values["exit_when_done"])
            self._status_pub = self.create_publisher(String, "~/status", latched_qos())
            if self._mode == "bag":
                self._setup_bag()
            elif self._mode == "live":
                self._setup_live()
            else:
                raise SimConfigError(f"parameter 'mode' must be 'bag' or 'live' (got {self._mode!r})")
            self.add_on_set_parameters_callback(self._validate_parameters)
            self.add_post_set_parameters_callback(self._apply_parameters)
            self._timers.append(self.create_timer(STATUS_PERIOD, self._publish_status, clock=self._clock_source))
        except BaseException:
            self.destroy_node()
            raise

    # ----------------------------------------------------------------- parameters

    def _declare_parameters(self) -> dict[str, Any]:
        values: dict[str, Any] = {}
        for p in PARAMETERS:
            desc = _descriptor(
                p.description,
                read_only=p.read_only,
                fp_range=p.fp_range,
                int_range=p.int_range,
                constraints=p.constraints,
            )
            param = self.declare_parameter(p.name, p.default, desc)
            value = param.value
            values[p.name] = [] if value is None and isinstance(p.default, Parameter.Type) else value
        return values

    def _validate_parameters(self, params: list[Parameter]) -> Any:
        for p in params:
            if p.name == "rate" and not (isinstance(p.value, float) and p.value > 0.0 and math.isfinite(p.value)):
                return SetParametersResult(successful=False, reason=f"rate must be > 0 (got {p.value!r})")
        return SetParametersResult(successful=True)

    def _apply_parameters(self, params: list[Parameter]) -> None:
        for p in params:
            if p.name == "rate":
                self._rate = float(p.value)
                self._playhead.set_rate(self._rate, self._now_ns())
                self.get_logger().info(f"rate set to {self._rate:g}")
            elif p.name == "loop":
                self._loop = bool(p.value)
            elif p.name == "rewrite_timestamps":
                self._rewrite = bool(p.value)
            elif p.name == "max_gap":
                self._max_gap_ns = round(float(p.value) * 1e9)
            elif p.name == "loop_min_period":
                self._loop_min_ns = round(float(p.value) * 1e9)
            elif p.name == "follow_recommendation":
                self._follow = bool(p.value)
            elif p.name == "exit_when_done":
                self._exit_when_done = bool(p.value)
                if self._exit_when_done and self.state == "done" and not self.finished.done():
                    self.finished.set_result(self.exit_code)

    # ----------------------------------------------------------------- common

    def _now_ns(self) -> int:
        return self._clock_source.now().nanoseconds

    def _warn_once(self, text: str) -> None:
        if text not in self._warned:
            self._warned.add(text)
            self.get_logger().warning(text)

    def _status(self) -> dict[str, Any]:
        base: dict[str, Any] = {"mode": self._mode, "state": self.state, "rate": self._rate}
        return base | (self._bag_status() if self._mode == "bag" else self._live_status())

    def _publish_status(self) -> None:
        self._status_pub.publish(String(data=json.dumps(self._status(), allow_nan=False)))

    def _set_state(self, state: str) -> None:
        if state != self.state:
            self.state = state
            self._publish_status()

    def _finish(self, code: int) -> None:
        """Stop publishing; complete ``finished`` if the node should exit."""
        if self.state in ("done", "failed"):
            return
        for timer in self._timers:
            timer.cancel()
        self.exit_code = code
        self._set_state("done" if code == EXIT_OK else "failed")
        if (code != EXIT_OK or self._exit_when_done) and not self.finished.done():
            self.finished.set_result(code)

    def flush(self, timeout_s: float = 2.0) -> bool:
        """Wait (bounded) until reliable subscribers acknowledged everything published; True if they did."""
        ok = True
        for pub in self._flush_publishers():
            ok = pub.wait_for_all_acked(Duration(seconds=timeout_s)) and ok
        return ok

    def _flush_publishers(self) -> list[Publisher]:
        pubs: list[Publisher] = [self._status_pub, *self._data_publishers()]
        return pubs + ([self._hole_pub] if self._mode == "live" else [])

    def destroy_node(self) -> None:
        if self._messages is not None:
            close = getattr(self._messages, "close", None)
            if callable(close):
                close()
            self._messages = None
        super().destroy_node()

    # ----------------------------------------------------------------- bag mode

    def _setup_bag(self) -> None:
        v = self._values
        remaps = parse_remaps(v["remap"])
        sources, outputs, notes = plan_bags(
            v["bags"], topics=v["topics"], remaps=remaps, start_offset=float(v["start_offset"])
        )
        for note in notes:
            self._warn_once(note)
        self._sources = sources
        self._outputs = outputs
        self._loop = bool(v["loop"])
        self._rewrite = bool(v["rewrite_timestamps"])
        self._max_gap_ns = round(float(v["max_gap"]) * 1e9)
        self._loop_min_ns = round(float(v["loop_min_period"]) * 1e9)
        self._clock_source = Clock(clock_type=ClockType.STEADY_TIME)
        self._publishers_by_topic: dict[str, Publisher] = {}
        for topic, out in outputs.items():
            hz = max(src.frequency(topic) for src in sources)
            qos = replay_qos(out.qos, self._rate, hz)
            self._publishers_by_topic[topic] = self.create_publisher(out.msg_class, out.name, qos)
        self._counts = dict.fromkeys(outputs, 0)
        self._published = 0
        self._pending: _Pending | None = None
        self._exhausted = False
        self._segment: _Segment | None = None
        self._prev_segment: _Segment | None = None  # where the bag time runs in a shortened gap before _segment
        self._pass_start = 0  # play time [ns] the current pass starts at
        self._last_log = 0  # log time [ns] of the last message read
        self._last_play = 0  # its play time [ns]
        self._jumps = 0  # log-time gaps shortened and steps back met
        self._pass_logged_ns = 0
        self._jump_warnings = 0
        self._undecodable = dict.fromkeys(outputs, 0)  # messages skipped: cannot be deserialised
        self._current_bag = -1
        self._pass = 0
        self._started_ns = 0
        self._messages = self._bag_messages()

        paused = bool(v["start_paused"])
        self._init_start(paused=paused)
        self._clock_pub: Publisher | None = None
        frequency = float(v["clock_frequency"])
        if frequency > 0.0:
            self._clock_pub = self.create_publisher(ClockMsg, "/clock", clock_qos())
            self._timers.append(self.create_timer(1.0 / frequency, self._publish_clock, clock=self._clock_source))
        self.create_service(Trigger, "~/pause", self._srv_pause)
        self.create_service(Trigger, "~/resume", self._srv_resume)
        self.create_service(Trigger, "~/toggle_paused", self._srv_toggle)
        self.create_service(Trigger, "~/play_next", self._srv_play_next)
        self._timers.append(self.create_timer(TICK_PERIOD, self._bag_tick, clock=self._clock_source))

        total = sum(s.message_count for s in sources)
        span = sum(s.duration_s for s in sources)
        played = ", ".join(
            f"{o.bag_topic}" + (f" -> {o.name}" if o.name != o.bag_topic else "") for o in outputs.values()
        )
        self.get_logger().info(
            f"replaying {len(sources)} bag(s), {total} messages over {span:.3f} s at rate {self._rate:g}"
            f"{' (looping)' if self._loop else ''}: {played}"
        )
        if paused:
            self._set_state("paused")
            self.get_logger().info("paused: call ~/resume, ~/toggle_paused or ~/play_next")
        else:
            self._set_state("waiting" if self._delay_ns > 0 or self._wait_for > 0 else "playing")
            self._log_start()

    def _init_start(self, *, paused: bool = False) -> None:
        """The playhead: it starts after 'delay', once 'wait_for_subscribers' are there (unless paused)."""
        self._delay_ns = round(float(self._values["delay"]) * 1e9)
        self._wait_for = 0 if paused else int(self._values["wait_for_subscribers"])
        now = self._now_ns()
        self._playhead = Playhead(self._rate, start_ns=now + self._delay_ns, paused=paused or self._wait_for > 0)
        self._started_ns = now + self._delay_ns

    def _log_start(self) -> None:
        if self._wait_for > 0:
            names = ", ".join(p.topic_name for p in self._data_publishers())
            self.get_logger().info(f"waiting for {self._wait_for} subscriber(s) on each of {names}")
        elif self._delay_ns > 0:
            self.get_logger().info(f"starting in {self._delay_ns * 1e-9:g} s")

    def _data_publishers(self) -> list[Publisher]:
        if self._mode == "bag":
            return list(self._publishers_by_topic.values())
        return [self._joint_pub, self._wrench_pub]

    def _gate_open(self) -> bool:
        """False while subscribers are awaited; once they are there, the playhead starts (after the delay)."""
        if self._wait_for <= 0:
            return True
        if any(p.get_subscription_count() < self._wait_for for p in self._data_publishers()):
            return False
        self._wait_for = 0
        now = self._now_ns()
        self._playhead = Playhead(self._rate, start_ns=now + self._delay_ns)
        self._started_ns = now + self._delay_ns
        self.get_logger().info(
            "subscribers connected: starting" + (f" in {self._delay_ns * 1e-9:g} s" if self._delay_ns else "")
        )
        return True

    def _bag_messages(self) -> Iterator[tuple[int, int, RawMessage]]:
        """(bag index, pass, message) of the replay in order; a looped bag is kept in memory if it is small."""
        cache: dict[int, list[RawMessage]] = {}
        cached_bytes = 0
        for pass_index in itertools.count():
            for i, src in enumerate(self._sources):
                self._current_bag, self._pass = i, pass_index
                now = self._now_ns()
                if (len(self._sources) > 1 or pass_index > 0) and (
                    pass_index == 0 or now - self._pass_logged_ns >= 1_000_000_000  # a fast loop: once a second
                ):
                    self._pass_logged_ns = now
                    self.get_logger().info(
                        f"playing bag {i + 1}/{len(self._sources)} {str(src.path)!r}"
                        + (f" (pass {pass_index + 1})" if pass_index else "")
                    )
                if i in cache:
                    for raw in cache[i]:
                        yield i, pass_index, raw
                    continue
                keep: list[RawMessage] | None = [] if self._loop else None
                with read_raw(src.path, src.topics) as stream:
                    for raw in stream:
                        if raw.log_time_ns < src.first_ns:
                            continue
                        if keep is not None:
                            cached_bytes += len(raw.rawdata)
                            if cached_bytes > LOOP_CACHE_BYTES:
                                keep = None  # too big to keep: every pass reads it again
                            else:
                                keep.append(raw)
                        yield i, pass_index, raw
                if keep is not None:
                    cache[i] = keep
            if not self._loop:
                return

    def _peek(self) -> _Pending | None:
        if self._pending is None and not self._exhausted and self._messages is not None:
            try:
                source, pass_index, raw = next(self._messages)
            except StopIteration:
                self._exhausted = True
                return None
            segment = self._place(source, pass_index, raw)
            play = segment.base_play + raw.log_time_ns - segment.first_log
            self._last_log, self._last_play = raw.log_time_ns, play
            self._pending = _Pending(source, pass_index, raw, play, segment)
        return self._pending

    def _place(self, source: int, pass_index: int, raw: RawMessage) -> _Segment:
        """The segment ``raw`` plays in: a new one at a new bag or pass, or where the log time jumps.

        A bag follows the previous one without a pause (as ``ros2 bag play``
        plays several bags); a loop pass starts no earlier than
        ``loop_min_period`` after the previous pass started; a jump forward
        longer than ``max_gap`` (also from the start of the bag or offset to its
        first played message) plays as ``max_gap``; a step back in log time
        (possible only in a damaged bag's storage order) continues without a pause.
        """
        seg = self._segment
        log = raw.log_time_ns
        src = self._sources[source]
        cap = self._max_gap_ns
        where = f"bag {str(src.path)!r}"
        first_pass = pass_index == 0
        if seg is None or (seg.pass_index, seg.source) != (pass_index, source):
            base = self._last_play if seg is not None else 0
            if seg is not None and pass_index != seg.pass_index:
                base = max(base, self._pass_start + self._loop_min_ns)
            if seg is None or pass_index != seg.pass_index:
                self._pass_start = base
            new = _Segment(pass_index, source, base, src.first_ns)
            self._prev_segment = seg
            wait = log - src.first_ns
            if cap > 0 and wait > cap:
                self._jumps += 1
                if first_pass:
                    self._warn_jump(
                        f"{where}: its first message to play ({raw.topic}) is {wait * 1e-9:.3f} s after "
                        f"where the replay starts; waiting max_gap {cap * 1e-9:g} s instead"
                    )
                self._prev_segment = new
                new = _Segment(pass_index, source, base + cap, log)
        else:
            step = log - self._last_log
            if step < 0:
                text = "goes back"
                new = _Segment(pass_index, source, self._last_play, log)
            elif cap > 0 and step > cap:
                text = "jumps forward"
                new = _Segment(pass_index, source, self._last_play + cap, log)
            else:
                return seg
            self._jumps += 1
            if first_pass:
                then = f"playing the gap as max_gap {cap * 1e-9:g} s" if step > 0 else "playing on without a pause"
                self._warn_jump(
                    f"{where}: log time {text} {abs(step) * 1e-9:.3f} s at {log * 1e-9:.9f} s ({raw.topic}); {then}"
                )
            self._prev_segment = seg
        self._segment = new
        return new

    def _warn_jump(self, text: str) -> None:
        """Warn a log-time jump; after JUMP_WARNINGS of them, one line says the rest are only counted."""
        self._jump_warnings += 1
        if self._jump_warnings <= JUMP_WARNINGS:
            self.get_logger().warning(text)
        elif self._jump_warnings == JUMP_WARNINGS + 1:
            self.get_logger().warning(
                "more log-time jumps: not logged one by one, counted in ~/status 'time_jumps' "
                "(max_gap:=0.0 plays every gap in full)"
            )

    def _emit(self, item: _Pending) -> bool:
        """Publish ``item``; False if it was skipped (it cannot be deserialised to rewrite its stamp)."""
        raw = item.raw
        out = self._outputs[raw.topic]
        pub = self._publishers_by_topic[raw.topic]
        self._pending = None
        if self._rewrite and out.has_header:
            try:
                msg = deserialize_message(raw.rawdata, out.msg_class)
            except (RuntimeError, ValueError, TypeError) as exc:  # rclpy raises RMWError on bad CDR
                self._undecodable[raw.topic] += 1
                if self._undecodable[raw.topic] == 1:
                    where = self._sources[item.source].path
                    self.get_logger().error(
                        f"bag {str(where)!r}, topic {raw.topic!r}: the {out.msgtype} message at log time "
                        f"{raw.log_time_ns} ns cannot be deserialised ({_one_line(exc)}); skipping it "
                        "(and any more such messages of this topic, counted in ~/status 'undecodable')"
                    )
                return False
            msg.header.stamp = self.get_clock().now().to_msg()
            pub.publish(msg)
        else:
            data = raw.rawdata
            pub.publish(data if type(data) is bytes else bytes(data))
        self._counts[raw.topic] += 1
        self._published += 1
        return True

    def _guarded(self, action: Callable[[], None]) -> None:
        """Run a replay step; bag warnings become log lines, a read error ends the replay (exit code 1)."""
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", BagWarning)
            try:
                action()
            except (BagError, OSError, ValueError, RuntimeError) as exc:
                where = self._sources[self._current_bag].path if self._current_bag >= 0 else "the replay"
                text = str(exc) if isinstance(exc, BagError) else f"bag {str(where)!r}: {exc}"
                self.get_logger().error(f"replay stopped: {text}")
                self._finish(EXIT_FAILED)
        for w in caught:
            self._warn_once(str(w.message))

    def _bag_tick(self) -> None:
        self._guarded(self._play_due)

    def _play_due(self) -> None:
        if self.state in ("done", "failed"):
            return
        if not self._gate_open() or self._playhead.paused:
            return
        now = self._now_ns()
        if self.state == "waiting" and now >= self._started_ns:
            self._set_state("playing")
        play_now = self._playhead.play_time(now)
        for _ in range(MAX_PER_TICK):
            item = self._peek()
            if item is None:
                self._bag_done()
                return
            if item.play_ns > play_now:
                return
            self._emit(item)

    def _bag_done(self) -> None:
        elapsed = (self._now_ns() - self._started_ns) * 1e-9
        counts = ", ".join(f"{t}: {n}" for t, n in self._counts.items())
        self.get_logger().info(
            f"done: played {self._published} messages from {len(self._sources)} bag(s) in {elapsed:.3f} s ({counts})"
        )
        self._finish(EXIT_OK)

    def _bag_time_ns(self) -> int:
        """The replayed bag's time now [ns] (held at the next message; within the bag's span)."""
        item = self._peek()
        seg = self._segment
        if seg is None:
            return self._sources[0].first_ns
        play = self._playhead.play_time(self._now_ns())
        prev = self._prev_segment
        if play < seg.base_play and prev is not None:  # in a shortened gap or a pass's minimum period
            t = prev.first_log + play - prev.base_play
            return max(prev.first_log, min(t, self._sources[prev.source].end_ns))
        t = seg.first_log + play - seg.base_play
        upper = item.raw.log_time_ns if item is not None and item.segment is seg else self._sources[seg.source].end_ns
        return max(seg.first_log, min(t, upper))

    def _publish_clock(self) -> None:
        def step() -> None:
            if self._clock_pub is not None and self.state not in ("done", "failed"):
                ns = self._bag_time_ns()
                msg = ClockMsg()
                msg.clock.sec, msg.clock.nanosec = divmod(ns, 1_000_000_000)
                self._clock_pub.publish(msg)

        self._guarded(step)

    def _bag_status(self) -> dict[str, Any]:
        bag = self._sources[self._current_bag] if self._current_bag >= 0 else self._sources[0]
        return {
            "bag": str(bag.path),
            "bag_index": max(self._current_bag, 0),
            "bags": len(self._sources),
            "pass": self._pass,
            "published": self._published,
            "counts": dict(self._counts),
            "total": sum(s.message_count for s in self._sources),
            "loop": self._loop,
            "missing_topics": list(bag.missing),  # driver topics the current bag has no messages of
            "time_jumps": self._jumps,  # log-time gaps shortened to max_gap, steps back
            "undecodable": {t: n for t, n in self._undecodable.items() if n},  # messages skipped
        }

    def _refusal(self) -> str | None:
        """Why a pause/resume/play-next request cannot be served now, or None."""
        if self.state in ("done", "failed"):
            return f"replay is {self.state}"
        if self._wait_for > 0:
            return f"waiting for {self._wait_for} subscriber(s) per topic before starting"
        return None

    def _srv_pause(self, request: Any, response: Any) -> Any:
        if (refusal := self._refusal()) is not None:
            response.success, response.message = False, refusal
        elif self._playhead.paused:
            response.success, response.message = True, "already paused"
        else:
            self._playhead.pause(self._now_ns())
            self._set_state("paused")
            response.success, response.message = True, "paused"
        return response

    def _srv_resume(self, request: Any, response: Any) -> Any:
        if (refusal := self._refusal()) is not None:
            response.success, response.message = False, refusal
        elif not self._playhead.paused:
            response.success, response.message = True, "already playing"
        else:
            self._playhead.resume(self._now_ns())
            self._set_state("playing")
            response.success, response.message = True, "resumed"
        return response

    def _srv_toggle(self, request: Any, response: Any) -> Any:
        return (self._srv_resume if self._playhead.paused else self._srv_pause)(request, response)

    def _srv_play_next(self, request: Any, response: Any) -> Any:
        response.success = False
        if (refusal := self._refusal()) is not None:
            response.message = refusal
        elif not self._playhead.paused:
            response.message = "not paused: play_next works while paused"
        else:
            result: list[str] = []

            def step() -> None:
                item = self._peek()
                if item is None:
                    result.append("no more messages")
                    self._bag_done()
                    return
                sent = self._emit(item)
                self._playhead.jump(item.play_ns, self._now_ns())
                what = "published" if sent else "skipped (cannot be deserialised)"
                result.append(f"{what} {item.raw.topic} at log time {item.raw.log_time_ns} ns")

            self._guarded(step)
            response.success = bool(result) and result[0].startswith("published")
            response.message = result[0] if result else "replay stopped"
        return response

    # ----------------------------------------------------------------- live mode

    def _setup_live(self) -> None:
        v = self._values
        task = check_task(str(v["task"]))
        robot = check_robot_mode(str(v["robot"]))
        holes = int(v["holes"])
        feeds = [float(x) for x in v["feeds"]]
        self._follow = bool(v["follow_recommendation"])
        if not feeds:
            raise SimConfigError("parameter 'feeds' must hold at least one feed rate [m/s]")
        if any(not math.isfinite(f) or f < 0.0 for f in feeds):
            raise SimConfigError(f"parameter 'feeds' must hold feed rates >= 0 m/s (got {feeds})")
        if len(feeds) not in (1, holes) and not self._follow:
            raise SimConfigError(f"parameter 'feeds' has {len(feeds)} entries for {holes} holes (give 1 or {holes})")
        overrides: dict[str, Any] = {"robot": robot}
        for name in ("rpm", "thickness", "cut_length"):
            if float(v[name]) > 0.0:
                overrides[name] = float(v[name])
        if v["material"]:
            overrides["material"] = str(v["material"])
        sensor = SensorModel(rate=float(v["sample_rate"])).scaled(float(v["noise"]))
        overrides["sensor"] = sensor
        overrides["start_time"] = 0.0
        base = default_spec(task, **overrides)
        load_chip_load(base.material, base.task)  # an unknown material fails now, not at the first hole
        self._seed = int(v["seed"])
        self._feeds = [f if f > 0.0 else base.feed_rate for f in feeds]
        for f in self._feeds if not self._follow else self._feeds[:1]:
            self._spec(base, f, 0)  # every planned hole is a valid run
        self._base_spec = base
        self._holes = holes
        self._gap_ns = round(float(v["gap"]) * 1e9)
        self._model = UR5eModel(base.payload)
        self._clock_source = self.get_clock()
        self._joint_pub = self.create_publisher(
            JointState, LIVE_JOINT_STATES, replay_qos(driver_qos(), self._rate, sensor.joint_rate)
        )
        self._wrench_pub = self.create_publisher(
            WrenchStamped, LIVE_WRENCH, replay_qos(driver_qos(), self._rate, sensor.rate)
        )
        self._hole_pub = self.create_publisher(String, "~/hole", latched_qos(depth=min(max(holes, 1), 1000)))
        self._recommended: float | None = None
        self._stamp_origin: float | None = None
        self._rec_topic = str(v["recommendation_topic"])
        self.create_subscription(Float64, self._rec_topic, self._on_recommendation, latched_qos())
        self._hole: _Hole | None = None
        self._next_hole = 0
        self._next_start_play = 0
        self._last_feed = self._feeds[0]
        self._published = 0
        self._init_start()
        self._timers.append(self.create_timer(TICK_PERIOD, self._live_tick))
        plan = "recommended feeds after the first" if self._follow else f"feeds {self._feeds} m/s"
        self.get_logger().info(
            f"live: {holes} {task} hole(s) in {base.material} at {base.rpm:g} rpm, {plan}, "
            f"robot {robot}, {sensor.rate:g} Hz, rate {self._rate:g}"
            + (f"; following {self._rec_topic}" if self._follow else "")
        )
        self._set_state("waiting")
        self._log_start()

    def _spec(self, base: RunSpec, feed_rate: float, index: int) -> RunSpec:
        """Hole ``index`` at ``feed_rate`` (RunSpec validates it: ModelError if it is no valid run)."""
        return replace(base, feed_rate=feed_rate, seed=self._seed + index)

    def _on_recommendation(self, msg: Any) -> None:
        value = float(msg.data)
        if not math.isfinite(value) or not 0.0 < value <= MAX_FEED_RATE:
            self._warn_once(
                f"ignoring recommended feed {value!r} m/s from {self._rec_topic}: "
                f"outside (0, {MAX_FEED_RATE:g}] m/s (feeds are m/s, not mm/s)"
            )
            return
        if value != self._recommended:
            self.get_logger().info(f"recommended feed {value:.6g} m/s received on {self._rec_topic}")
        self._recommended = value

    def _choose_feed(self, index: int) -> tuple[float, str]:
        if index == 0:
            return self._feeds[0], "plan"
        if self._follow:
            if self._recommended is not None:
                return self._recommended, "recommendation"
            self._warn_once(f"no recommended feed received on {self._rec_topic} yet: keeping the last feed")
            return self._last_feed, "previous"
        return self._feeds[index if len(self._feeds) > 1 else 0], "plan"

    def _start_hole(self, index: int) -> None:
        feed, source = self._choose_feed(index)
        try:
            spec = self._spec(self._base_spec, feed, index)
        except ModelError as exc:
            self.get_logger().error(f"hole {index + 1}: feed {feed:g} m/s is not a valid run ({exc}); using the plan's")
            feed, source = self._feeds[0], "plan"
            spec = self._spec(self._base_spec, feed, index)
        run = synthesize_run(spec, self._model)
        base = self._playhead.play_time(self._now_ns())  # after synthesis: the hole starts now
        t0 = float(min(run.joint_stamp[0], run.wrench_stamp[0]))
        joint_play = base + np.round((run.joint_stamp - t0) * 1e9).astype(np.int64)
        wrench_play = base + np.round((run.wrench_stamp - t0) * 1e9).astype(np.int64)
        end = int(max(joint_play[-1], wrench_play[-1]))
        self._hole = _Hole(index, run, feed, source, joint_play, wrench_play, end)
        self._last_feed = feed
        origin = {
            "plan": "the plan",
            "recommendation": "the twin's recommendation",
            "previous": "the previous hole (no recommendation yet)",
        }[source]
        self.get_logger().info(
            f"hole {index + 1}/{self._holes}: feed {feed:.6g} m/s from {origin}; "
            f"ground truth M* {run.truth.effective_mass:.6g} kg, I* {run.truth.effective_inertia:.6g} kg m^2"
        )
        info = self._hole_info(self._hole, t0)
        self._hole_log.append(info)
        self._hole_pub.publish(String(data=json.dumps(info, allow_nan=False)))
        self._set_state("hole")

    def _live_stamp(self, play_ns: int) -> float:
        """Header stamp [s] of a live sample due at play time ``play_ns``.

        Stamps keep the synthesized time scale: at ``rate`` > 1 they run ahead of the
        wall clock, so the twin sees the run's own physics (feed, chip times, phases)
        rather than a run squeezed in time.
        """
        if self._stamp_origin is None:
            self._stamp_origin = self._playhead.clock_time(play_ns) * 1e-9 - play_ns * 1e-9
        return self._stamp_origin + play_ns * 1e-9

    def _hole_info(self, hole: _Hole, t0: float) -> dict[str, Any]:
        run = hole.run
        base = int(min(hole.joint_play[0], hole.wrench_play[0]))

        def stamp(t: float) -> float:
            return self._live_stamp(base + round((t - t0) * 1e9))

        facts = run.facts()
        return {
            "index": hole.index,
            "holes": self._holes,
            "feed_rate": hole.feed_rate,
            "feed_source": hole.source,
            "task": run.spec.task,
            "rpm": run.spec.rpm,
            "material": run.spec.material,
            "thickness": run.spec.thickness,
            "cut_length": run.spec.cut_length,
            "robot": run.spec.robot,
            "seed": run.spec.seed,
            "sample_rate": run.spec.sensor.rate,
            "effective_mass": run.truth.effective_mass,
            "effective_inertia": run.truth.effective_inertia,
            "ground_truth": facts["ground_truth"],
            "contact_time": facts["contact_time"],
            "start_stamp": stamp(t0),
            "end_stamp": self._live_stamp(hole.end_play),
            "phases": {k: [stamp(a), stamp(b)] for k, (a, b) in run.phases.items()},
            "joint_states": len(run.joint_stamp),
            "wrenches": len(run.wrench_stamp),
        }

    def _live_tick(self) -> None:
        if self.state in ("done", "failed") or not self._gate_open():
            return
        play_now = self._playhead.play_time(self._now_ns())
        if self._hole is None:
            if self._next_hole >= self._holes:
                self.get_logger().info(f"done: {self._holes} hole(s), {self._published} messages")
                self._finish(EXIT_OK)
                return
            if play_now < self._next_start_play or play_now <= 0:
                return
            try:
                self._start_hole(self._next_hole)
            except (TwinError, ValueError, ArithmeticError, np.linalg.LinAlgError) as exc:
                self.get_logger().error(f"hole {self._next_hole + 1}: cannot synthesize the run: {exc}")
                self._finish(EXIT_FAILED)
                return
            play_now = self._playhead.play_time(self._now_ns())
        hole = self._hole
        assert hole is not None
        self._publish_due(hole, play_now)
        if hole.ji >= hole.joint_play.size and hole.wi >= hole.wrench_play.size:
            self._hole = None
            self._next_hole += 1
            self._next_start_play = hole.end_play + self._gap_ns
            if self._next_hole < self._holes:
                self._set_state("gap")

    def _publish_due(self, hole: _Hole, play_now: int) -> None:
        run = hole.run
        names = run.joint_names
        frame = run.spec.frame_id
        nj, nw = hole.joint_play.size, hole.wrench_play.size
        for _ in range(MAX_PER_TICK):
            tj = int(hole.joint_play[hole.ji]) if hole.ji < nj else None
            tw = int(hole.wrench_play[hole.wi]) if hole.wi < nw else None
            if tj is not None and tj <= play_now and (tw is None or tj <= tw):
                t = self._live_stamp(tj)
                self._joint_pub.publish(make_joint_state(t, names, run.position[hole.ji], run.velocity[hole.ji]))
                hole.ji += 1
            elif tw is not None and tw <= play_now:
                t = self._live_stamp(tw)
                self._wrench_pub.publish(make_wrench(t, frame, run.wrench[hole.wi]))
                hole.wi += 1
            else:
                return
            self._published += 1

    def _live_status(self) -> dict[str, Any]:
        hole = self._hole
        return {
            "hole": (hole.index if hole is not None else self._next_hole),
            "holes": self._holes,
            "feed_rate": hole.feed_rate if hole is not None else None,
            "published": self._published,
            "follow_recommendation": self._follow,
            "recommended_feed_rate": self._recommended,
        }

    @property
    def hole_log(self) -> list[dict[str, Any]]:
        """What ``~/hole`` announced, hole by hole (live mode)."""
        return list(self._hole_log)


# --------------------------------------------------------------------------- entry point

_RCLError: type[Exception] = _rclpy.RCLError
_BAD_INPUT = (TwinError, ParameterException, NameValidationException, _RCLError)


def _one_line(exc: BaseException) -> str:
    return " ".join(str(exc).split()) or type(exc).__name__


def main(args: list[str] | None = None) -> int:
    """``ros2 run ur5e_impulse_twin sim_node [--ros-args ...]``: 0 when played, 2 on bad input, 1 if broken off."""
    argv = sys.argv if args is None else args
    if any(a in ("-h", "--help") for a in argv[1:]) and "--ros-args" not in argv:
        print(
            "usage: sim_node --ros-args -p mode:=bag -p bags:=[BAG,...] [-p rate:=R ...]\n"
            "       sim_node --ros-args -p mode:=live [-p holes:=N -p follow_recommendation:=true ...]\n\n"
            "Stands in for the UR5e and its FT sensor: publishes /joint_states and\n"
            "/force_torque_sensor_broadcaster/wrench from rosbag2 bags (like ros2 bag play) or from\n"
            "synthesized machining runs. Parameters: see config/sim_node.yaml."
        )
        return 0
    try:
        rclpy.init(args=args)
    except _RCLError as exc:  # unparsable --ros-args, a params file that cannot be read
        print(f"[ERROR] [{NODE_NAME}]: cannot start: {_one_line(exc)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    node: SimNode | None = None
    code = EXIT_OK
    try:
        try:
            node = SimNode()
        except _BAD_INPUT as exc:
            rclpy.logging.get_logger(NODE_NAME).error(_one_line(exc))
            return EXIT_BAD_INPUT
        # Not rclpy.experimental.EventsExecutor: in this rclpy (7.1.6 wheels) its spin() and
        # spin_until_future_complete() without a timeout busy-loop without running any timer.
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.spin_until_future_complete(node.finished)
        code = node.exit_code
        node.flush()
    except (KeyboardInterrupt, ExternalShutdownException):
        code = EXIT_OK
    finally:
        if node is not None:
            node.destroy_node()
        try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
