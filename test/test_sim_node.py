"""The sim node over real DDS: bag replay and live synthesis, in-process and as the installed executable.

Every in-process test runs on its own rclpy Context (domain from ROS_DOMAIN_ID,
set by conftest) with one executor; a listener node in the same context records
what the sim node publishes. Bags are small synthetic runs written once per
module (drilling 0.8 mm/s through a 4 mm plate: ~8.4 s, 4219 samples per topic)
and replayed 4-8 times faster.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger

from ur5e_impulse_twin.bag.errors import BagError
from ur5e_impulse_twin.bag.reader import read_messages
from ur5e_impulse_twin.bag.writer import JOINT_STATES_TOPIC, WRENCH_TOPIC, write_run_bag
from ur5e_impulse_twin.core.errors import ModelError, TwinError
from ur5e_impulse_twin.core.synth import (
    DRIVER_JOINT_ORDER,
    SensorModel,
    SynthRun,
    default_spec,
    ground_truth,
    load_chip_load,
    synthesize_run,
)
from ur5e_impulse_twin.ros.sim_node import Playhead, SimConfigError, SimNode, driver_qos, parse_remaps, replay_qos

ROOT = Path(__file__).resolve().parents[1]
SIM_NODE = Path(sys.executable).parent / "sim_node"
REAL_BAGS = ROOT.parent / "shared" / "bags_real"
DOMAIN = int(os.environ["ROS_DOMAIN_ID"])
FEED = 8e-4  # m/s
THICKNESS = 0.004  # m
THIN = 0.002  # m, live-mode plate: short holes


def stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


# --------------------------------------------------------------------------- fixtures


@dataclass(frozen=True)
class Bag:
    """A bag written for the tests, with what it holds (stamps straight from the bag)."""

    path: Path
    run: SynthRun
    wrench_stamps: tuple[int, ...]
    wrench_log_times: tuple[int, ...]
    joint_count: int
    first_messages: tuple[tuple[str, int], ...]  # (topic, header stamp) of the first messages, in replay order
    start_ns: int
    end_ns: int

    @property
    def wrench_count(self) -> int:
        return len(self.wrench_stamps)

    def wrench_stamps_from(self, offset_s: float) -> list[int]:
        """Header stamps of the wrenches a replay starting ``offset_s`` into the bag plays."""
        first = self.start_ns + round(offset_s * 1e9)
        return [s for s, t in zip(self.wrench_stamps, self.wrench_log_times, strict=True) if t >= first]

    @property
    def duration_s(self) -> float:
        return (self.end_ns - self.start_ns) * 1e-9


def _bag(path: Path, feed: float, seed: int, start_time: float) -> Bag:
    spec = default_spec("drilling", feed_rate=feed, thickness=THICKNESS, seed=seed, start_time=start_time)
    run = synthesize_run(spec)
    write_run_bag(run, path)
    with read_messages(path) as stream:
        msgs = [(m.topic, m.log_time_ns, stamp_ns(m.message.header.stamp)) for m in stream]
    stamps = tuple(stamp for topic, _, stamp in msgs if topic == WRENCH_TOPIC)
    log_times = tuple(log for topic, log, _ in msgs if topic == WRENCH_TOPIC)
    first = tuple((topic, stamp) for topic, _, stamp in msgs[:5])
    joints = sum(1 for topic, _, _ in msgs if topic == JOINT_STATES_TOPIC)
    return Bag(path, run, stamps, log_times, joints, first, msgs[0][1], msgs[-1][1])


@pytest.fixture(scope="module")
def bags(tmp_path_factory: pytest.TempPathFactory) -> tuple[Bag, Bag]:
    root = tmp_path_factory.mktemp("sim_bags")
    return _bag(root / "run_a", FEED, 0, 1.7e9), _bag(root / "run_b", 1.2e-3, 1, 1.7e9 + 100.0)


@dataclass
class Received:
    """What a subscription received, kept serialized (so the listener keeps up) and decoded on demand."""

    msg_type: Any
    raw: list[bytes] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.raw)

    def messages(self) -> list[Any]:
        return [deserialize_message(x, self.msg_type) for x in self.raw]


@dataclass
class Listener:
    """A subscriber node recording what arrives per topic."""

    node: Node
    received: dict[str, Received] = field(default_factory=dict)

    def listen(self, topic: str, msg_type: Any, qos: QoSProfile | None = None) -> Received:
        got = Received(msg_type)
        self.received[topic] = got
        profile = qos or QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=50000, reliability=ReliabilityPolicy.RELIABLE
        )
        self.node.create_subscription(msg_type, topic, got.raw.append, profile, raw=True)
        return got

    def messages(self, topic: str) -> list[Any]:
        return self.received[topic].messages()


class Ros:
    """An isolated context, one executor, the nodes added to it; ``close`` shuts everything down."""

    def __init__(self) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Node] = []

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def sim(self, namespace: str | None = None, **params: Any) -> SimNode:
        node = SimNode(
            context=self.context,
            namespace=namespace,
            parameter_overrides=[Parameter(k, value=v) for k, v in params.items()],
        )
        self.add(node)
        return node

    def listener(self, name: str = "listener") -> Listener:
        node = Node(name, context=self.context)
        self.add(node)
        return Listener(node)

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def spin_for(self, seconds: float) -> None:
        self.spin_until(lambda: False, seconds)

    def call(self, node: Node, service: str, timeout: float = 5.0) -> Any:
        client = node.create_client(Trigger, service)
        assert self.spin_until(client.service_is_ready, timeout), f"{service} not available"
        future = client.call_async(Trigger.Request())
        assert self.spin_until(future.done, timeout), f"{service} did not answer"
        node.destroy_client(client)
        return future.result()

    def close(self) -> None:
        try:
            for node in self.nodes:
                self.executor.remove_node(node)
                node.destroy_node()
            self.executor.shutdown()
        finally:
            rclpy.try_shutdown(context=self.context)


@pytest.fixture
def ros() -> Iterator[Ros]:
    r = Ros()
    try:
        yield r
    finally:
        r.close()


def latched() -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=100,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def last_status(listener: Listener, topic: str = "/sim_node/status") -> dict[str, Any]:
    return dict(json.loads(listener.messages(topic)[-1].data))


# --------------------------------------------------------------------------- ROS-free pieces


def test_playhead_rate_pause_jump_and_delay() -> None:
    head = Playhead(4.0, start_ns=1_000)
    assert head.play_time(0) == 0  # still in the start delay
    assert head.play_time(1_000 + 250) == 1_000
    head.pause(1_500)
    assert head.play_time(9_999) == 2_000
    head.jump(3_000, 10_000)
    head.resume(10_000)
    assert head.play_time(10_100) == 3_400
    assert head.clock_time(3_400) == 10_100
    head.set_rate(1.0, 10_100)
    assert head.play_time(10_200) == 3_500
    with pytest.raises(SimConfigError, match="rate"):
        head.set_rate(0.0, 0)


def test_replay_qos_keeps_the_policies_and_scales_the_depth_with_the_rate() -> None:
    recorded = driver_qos()
    assert replay_qos(recorded, 1.0, 500.0).depth == 10  # the driver's own QoS at rate 1
    fast = replay_qos(recorded, 8.0, 500.0)
    assert fast.depth == 80  # the same 20 ms of messages at 8x
    assert (fast.reliability, fast.durability, fast.history) == (
        ReliabilityPolicy.RELIABLE,
        DurabilityPolicy.VOLATILE,
        HistoryPolicy.KEEP_LAST,
    )
    assert replay_qos(latched(), 4.0, 1.0).durability == DurabilityPolicy.TRANSIENT_LOCAL


def test_parse_remaps() -> None:
    assert parse_remaps(["/a:=b", " /c := /d "]) == {"/a": "b", "/c": "/d"}
    for bad in ("/a", ":=b", "/a:="):
        with pytest.raises(SimConfigError, match="from:=to"):
            parse_remaps([bad])


# --------------------------------------------------------------------------- bag mode


def test_replay_delivers_every_message_in_order_with_the_bag_stamps(ros: Ros, bags: tuple[Bag, Bag]) -> None:
    bag = bags[0]
    listener = ros.listener()
    wrenches = listener.listen(WRENCH_TOPIC, WrenchStamped)
    joints = listener.listen(JOINT_STATES_TOPIC, JointState)
    listener.listen("/sim_node/status", String, latched())
    t0 = time.monotonic()
    sim = ros.sim(bags=[str(bag.path)], rate=4.0)
    assert ros.spin_until(sim.finished.done, 15.0)
    elapsed = time.monotonic() - t0
    assert ros.spin_until(lambda: len(wrenches) >= bag.wrench_count and len(joints) >= bag.joint_count, 5.0)

    assert sim.finished.result() == 0 and sim.exit_code == 0
    msgs = wrenches.messages()
    assert [stamp_ns(m.header.stamp) for m in msgs] == list(bag.wrench_stamps)  # all, in order, stamps untouched
    assert len(joints) == bag.joint_count
    forces = np.array([[m.wrench.force.z, m.wrench.torque.z] for m in msgs])
    np.testing.assert_array_equal(forces, bag.run.wrench[:, [2, 5]])
    assert {m.header.frame_id for m in msgs} == {"tool0_controller"}
    assert tuple(joints.messages()[0].name) == DRIVER_JOINT_ORDER
    # rate 4 plays the bag in about a quarter of its duration (loose bounds: not a timing test)
    assert 0.2 * bag.duration_s < elapsed < 0.6 * bag.duration_s
    ros.spin_until(lambda: last_status(listener)["state"] == "done", 2.0)
    status = last_status(listener)
    assert status["state"] == "done"
    assert status["published"] == bag.wrench_count + bag.joint_count


def test_rewrite_timestamps_stamps_now_and_keeps_the_data(ros: Ros, bags: tuple[Bag, Bag]) -> None:
    bag = bags[0]
    listener = ros.listener()
    wrenches = listener.listen(WRENCH_TOPIC, WrenchStamped)
    clock = listener.node.get_clock()
    before = clock.now().nanoseconds
    sim = ros.sim(bags=[str(bag.path)], rate=8.0, rewrite_timestamps=True, topics=[WRENCH_TOPIC])
    assert ros.spin_until(sim.finished.done, 15.0)
    after = clock.now().nanoseconds
    assert ros.spin_until(lambda: len(wrenches) >= bag.wrench_count, 5.0)
    assert len(wrenches) == bag.wrench_count
    # Stamped when published: inside the replay, spread over it (~duration / rate), in order.
    msgs = wrenches.messages()
    stamps = np.array([stamp_ns(m.header.stamp) for m in msgs])
    assert before <= stamps[0] and stamps[-1] <= after
    assert (stamps[-1] - stamps[0]) * 1e-9 > 0.8 * bag.duration_s / 8.0
    assert np.all(np.diff(stamps) >= 0)
    np.testing.assert_array_equal([m.wrench.force.z for m in msgs], bag.run.wrench[:, 2])


def test_several_bags_offset_topic_selection_relative_remap_and_clock(ros: Ros, bags: tuple[Bag, Bag]) -> None:
    a, b = bags
    listener = ros.listener()
    moved = listener.listen("/cell/replayed/wrench", WrenchStamped)
    original = listener.listen(WRENCH_TOPIC, WrenchStamped)
    joints = listener.listen(JOINT_STATES_TOPIC, JointState)
    best_effort = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
    clock = listener.listen("/clock", ClockMsg, best_effort)
    sim = ros.sim(
        namespace="/cell",
        bags=[str(a.path), str(b.path)],
        rate=6.0,
        start_offset=3.0,  # into each bag
        topics=[WRENCH_TOPIC],
        remap=[f"{WRENCH_TOPIC}:=replayed/wrench"],  # relative: follows the node's namespace
        clock_frequency=50.0,
    )
    assert ros.spin_until(sim.finished.done, 20.0)
    expected = a.wrench_stamps_from(3.0) + b.wrench_stamps_from(3.0)
    assert ros.spin_until(lambda: len(moved) >= len(expected), 5.0)
    ros.spin_for(0.2)
    assert [stamp_ns(m.header.stamp) for m in moved.messages()] == expected
    assert len(original) == 0 and len(joints) == 0
    times = [stamp_ns(m.clock) for m in clock.messages()]
    assert len(times) > 20
    assert all(a.start_ns + 3e9 <= t <= a.end_ns or b.start_ns + 3e9 <= t <= b.end_ns for t in times)
    assert any(t <= a.end_ns for t in times) and any(t >= b.start_ns for t in times)
    assert times == sorted(times)


def test_start_paused_play_next_publishes_one_message_per_call(ros: Ros, bags: tuple[Bag, Bag]) -> None:
    bag = bags[0]
    listener = ros.listener()
    got: list[tuple[str, int]] = []
    for topic, kind in ((WRENCH_TOPIC, WrenchStamped), (JOINT_STATES_TOPIC, JointState)):
        listener.node.create_subscription(
            kind, topic, lambda m, t=topic: got.append((t, stamp_ns(m.header.stamp))), 1000
        )
    status = listener.listen("/sim_node/status", String, latched())
    sim = ros.sim(bags=[str(bag.path)], start_paused=True)
    ros.spin_for(0.3)
    assert got == []
    for k in range(3):
        reply = ros.call(listener.node, "/sim_node/play_next")
        assert reply.success, reply.message
        assert ros.spin_until(lambda k=k: len(got) > k, 2.0)
        ros.spin_for(0.15)
        assert len(got) == k + 1
    assert [t for t, _ in got] == [t for t, _ in bag.first_messages[:3]]
    assert [s for _, s in got] == [s for _, s in bag.first_messages[:3]]

    reply = ros.call(listener.node, "/sim_node/toggle_paused")
    assert reply.success and reply.message == "resumed"
    assert ros.spin_until(lambda: len(got) > 50, 3.0)
    reply = ros.call(listener.node, "/sim_node/play_next")
    assert not reply.success and "not paused" in reply.message
    assert ros.call(listener.node, "/sim_node/pause").success
    assert ros.spin_until(lambda: json.loads(status.messages()[-1].data)["state"] == "paused", 2.0)
    published = json.loads(status.messages()[-1].data)["published"]  # when it paused
    assert ros.spin_until(lambda: len(got) >= published, 5.0)
    ros.spin_for(0.3)
    assert len(got) == published  # nothing more while paused
    assert not sim.finished.done()


def test_loop_replays_a_second_pass(ros: Ros, bags: tuple[Bag, Bag]) -> None:
    bag = bags[0]
    listener = ros.listener()
    wrenches = listener.listen(WRENCH_TOPIC, WrenchStamped)
    one_pass = bag.wrench_stamps_from(5.0)  # each pass starts at the offset, as ros2 bag play --loop does
    sim = ros.sim(bags=[str(bag.path)], rate=8.0, loop=True, topics=[WRENCH_TOPIC], start_offset=5.0)
    assert ros.spin_until(lambda: len(wrenches) > len(one_pass) + 100, 10.0)
    assert not sim.finished.done()
    # Switching loop off at run time ends the replay after the pass it is in.
    assert sim.set_parameters([Parameter("loop", value=False)])[0].successful
    assert ros.spin_until(sim.finished.done, 10.0)
    assert ros.spin_until(lambda: len(wrenches) >= 2 * len(one_pass), 5.0)
    stamps = [stamp_ns(m.header.stamp) for m in wrenches.messages()]
    assert stamps == 2 * one_pass


def test_runtime_rate_is_validated(ros: Ros, bags: tuple[Bag, Bag]) -> None:
    sim = ros.sim(bags=[str(bags[0].path)], start_paused=True)
    assert sim.set_parameters([Parameter("rate", value=2.5)])[0].successful
    assert not sim.set_parameters([Parameter("rate", value=-1.0)])[0].successful
    assert not sim.set_parameters([Parameter("mode", value="live")])[0].successful  # read-only
    assert sim.get_parameter("rate").value == 2.5


BAD_INPUTS = [
    ({"bags": ["{missing}"]}, BagError, "does not exist"),
    ({"bags": ["{a}"], "topics": ["/nope"]}, SimConfigError, "/nope"),
    ({"bags": ["{a}"], "remap": ["garbage"]}, SimConfigError, "from:=to"),
    ({"bags": ["{a}"], "start_offset": 100.0}, SimConfigError, "past its end"),
    ({"bags": ["{real}"]}, SimConfigError, "test_msgs/msg/Arrays"),
    ({}, SimConfigError, "at least one bag"),
    ({"mode": "replay"}, SimConfigError, "'bag' or 'live'"),
    ({"bags": ["{a}"], "rate": 0.0}, ParameterException, "rate"),
    ({"mode": "live", "task": "boring"}, ModelError, "task"),
    ({"mode": "live", "material": "unobtainium"}, ModelError, "unobtainium"),
    ({"mode": "live", "thickness": 0.001}, ModelError, "thickness"),
    ({"mode": "live", "holes": 2, "feeds": [1e-4, 2e-4, 3e-4]}, SimConfigError, "3 entries for 2 holes"),
    ({"mode": "live", "sample_rate": 700}, ParameterException, "sample_rate"),
]


@pytest.mark.parametrize(("params", "error", "match"), BAD_INPUTS)
def test_bad_input_is_one_clear_error(
    ros: Ros, bags: tuple[Bag, Bag], tmp_path: Path, params: dict[str, Any], error: type[Exception], match: str
) -> None:
    where = {"a": str(bags[0].path), "missing": str(tmp_path / "missing_bag"), "real": ""}
    real = REAL_BAGS / "rosbag2__rosbag2_tests_resources_mcap_cdr_test"
    if params.get("bags") == ["{real}"]:
        if not real.is_dir():
            pytest.skip("shared/bags_real is not beside the package")
        where["real"] = str(real)
    resolved = {k: [x.format(**where) for x in v] if k == "bags" else v for k, v in params.items()}
    with pytest.raises(error, match=match) as info:
        ros.sim(**resolved)
    if params.get("bags") == ["{missing}"]:
        assert where["missing"] in str(info.value)
    assert isinstance(info.value, (TwinError, ParameterException))


# --------------------------------------------------------------------------- live mode


def _spec(feed: float, seed: int) -> Any:
    return default_spec(
        "drilling", feed_rate=feed, thickness=THIN, seed=seed, start_time=0.0, sensor=SensorModel(rate=500.0)
    )


def test_live_plan_publishes_the_driver_topics_and_announces_each_hole(ros: Ros) -> None:
    listener = ros.listener()
    joints = listener.listen(JOINT_STATES_TOPIC, JointState)
    wrenches = listener.listen(WRENCH_TOPIC, WrenchStamped)
    holes = listener.listen("/sim_node/hole", String, latched())
    feeds = [1.5e-3, 1.0e-3]
    before = listener.node.get_clock().now().nanoseconds
    sim = ros.sim(mode="live", holes=2, feeds=feeds, thickness=THIN, rate=4.0, gap=0.4, seed=3)
    assert ros.spin_until(sim.finished.done, 30.0)
    after = listener.node.get_clock().now().nanoseconds
    runs = [synthesize_run(_spec(f, 3 + k)) for k, f in enumerate(feeds)]
    n_joint = sum(len(r.joint_stamp) for r in runs)
    n_wrench = sum(len(r.wrench_stamp) for r in runs)
    assert ros.spin_until(lambda: len(joints) >= n_joint and len(wrenches) >= n_wrench and len(holes) >= 2, 5.0)
    assert sim.exit_code == 0
    assert (len(joints), len(wrenches)) == (n_joint, n_wrench)

    joint_msgs, wrench_msgs = joints.messages(), wrenches.messages()
    assert all(tuple(m.name) == DRIVER_JOINT_ORDER and len(m.position) == 6 for m in joint_msgs)
    assert {m.header.frame_id for m in wrench_msgs} == {"tool0_controller"}
    # The data is the synthesized runs' (hole k uses seed + k), stamped with the node clock.
    np.testing.assert_allclose(
        [m.wrench.force.z for m in wrench_msgs], np.concatenate([r.wrench[:, 2] for r in runs]), rtol=0, atol=1e-12
    )
    np.testing.assert_allclose(
        [m.position[1] for m in joint_msgs], np.concatenate([r.position[:, 1] for r in runs]), rtol=0, atol=1e-12
    )
    for got, own in ((joint_msgs, [r.joint_stamp for r in runs]), (wrench_msgs, [r.wrench_stamp for r in runs])):
        stamps = np.array([stamp_ns(m.header.stamp) for m in got])
        assert np.all(np.diff(stamps) > 0)
        assert before <= stamps[0] <= after  # the session starts at the node clock's now ...
        # ... and the stamps keep the synthesized time scale at rate 4 (the run's own physics)
        first = stamps[: own[0].size]
        np.testing.assert_allclose(np.diff(first) * 1e-9, np.diff(own[0]), rtol=0, atol=2e-6)

    announced = [json.loads(m.data) for m in holes.messages()]
    assert [h["index"] for h in announced] == [0, 1]
    assert [h["feed_rate"] for h in announced] == feeds
    assert [h["feed_source"] for h in announced] == ["plan", "plan"]
    load = load_chip_load("ABS", "drilling")
    for h, f in zip(announced, feeds, strict=True):
        truth = ground_truth(_spec(f, 0).process, load)
        assert math.isclose(h["effective_mass"], truth.effective_mass, rel_tol=1e-12)
        assert math.isclose(h["effective_inertia"], truth.effective_inertia, rel_tol=1e-12)
        assert h["start_stamp"] < h["phases"]["full"][0] < h["phases"]["full"][1] < h["end_stamp"]
    assert announced[0]["effective_mass"] != announced[1]["effective_mass"]
    assert announced[1]["start_stamp"] > announced[0]["end_stamp"]  # hole 2 after hole 1 plus the gap


def test_live_follows_the_latched_recommendation(ros: Ros) -> None:
    listener = ros.listener()
    holes = listener.listen("/sim_node/hole", String, latched())
    recommend = listener.node.create_publisher(Float64, "/test_twin/recommended_feed_rate", latched())
    sim = ros.sim(
        mode="live",
        holes=3,
        feeds=[1.5e-3],
        thickness=THIN,
        rate=8.0,
        gap=0.2,
        follow_recommendation=True,
        recommendation_topic="/test_twin/recommended_feed_rate",
    )
    assert ros.spin_until(lambda: len(holes) >= 1, 10.0)
    recommend.publish(Float64(data=0.4))  # mm/s sent as m/s: ignored, hole 2 keeps the feed of hole 1
    ros.spin_for(0.05)
    assert ros.spin_until(lambda: len(holes) >= 2, 10.0)
    recommend.publish(Float64(data=1.0e-3))  # latched, before hole 3 starts
    assert ros.spin_until(sim.finished.done, 30.0)
    assert ros.spin_until(lambda: len(holes) >= 3, 5.0)
    first, second, third = (json.loads(m.data) for m in holes.messages())
    assert (first["feed_rate"], first["feed_source"]) == (1.5e-3, "plan")
    assert (second["feed_rate"], second["feed_source"]) == (1.5e-3, "previous")
    assert (third["feed_rate"], third["feed_source"]) == (1.0e-3, "recommendation")
    truth = ground_truth(_spec(1.0e-3, 0).process, load_chip_load("ABS", "drilling"))
    assert math.isclose(third["effective_mass"], truth.effective_mass, rel_tol=1e-12)
    assert [h["seed"] for h in (first, second, third)] == [0, 1, 2]  # hole k uses seed + k


# --------------------------------------------------------------------------- the installed executable


def _start(args: list[str], log: Path) -> subprocess.Popen[bytes]:
    """Start the installed sim_node; its output goes to ``log`` (a pipe could fill and stall it)."""
    exe = SIM_NODE if SIM_NODE.is_file() else Path(shutil.which("sim_node") or SIM_NODE)
    assert exe.is_file(), f"{exe} missing: pip install -e the package"
    with log.open("wb") as out:  # the child keeps its own copy of the descriptor
        return subprocess.Popen([str(exe), *args], stdout=out, stderr=subprocess.STDOUT, env=dict(os.environ))


def _reap(proc: subprocess.Popen[bytes]) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_executable_replays_a_bag_to_another_process(ros: Ros, bags: tuple[Bag, Bag], tmp_path: Path) -> None:
    bag = bags[0]
    listener = ros.listener()
    wrenches = listener.listen(WRENCH_TOPIC, WrenchStamped)
    args = ["--ros-args", "--params-file", str(ROOT / "config" / "sim_node.yaml")]
    args += ["-p", "mode:=bag", "-p", f"bags:=[{bag.path}]", "-p", f"topics:=[{WRENCH_TOPIC}]", "-p", "rate:=2.0"]
    args += ["-p", "wait_for_subscribers:=1"]  # starts once this process's subscriber is matched
    log = tmp_path / "sim_node.log"
    proc = _start(args, log)
    try:
        assert ros.spin_until(lambda: proc.poll() is not None, 30.0), "sim_node did not exit"
        ros.spin_until(lambda: len(wrenches) >= bag.wrench_count, 3.0)
    finally:
        _reap(proc)
    output = log.read_text()
    assert proc.returncode == 0, output
    assert "Traceback" not in output
    assert "done: played" in output
    assert [stamp_ns(m.header.stamp) for m in wrenches.messages()] == list(bag.wrench_stamps)


def test_executable_with_a_missing_bag_exits_2_with_one_error_line(tmp_path: Path) -> None:
    missing = tmp_path / "no_such_bag"
    log = tmp_path / "sim_node.log"
    proc = _start(["--ros-args", "-p", f"bags:=[{missing}]"], log)
    try:
        proc.wait(timeout=30)
    finally:
        _reap(proc)
    output = log.read_text()
    assert proc.returncode == 2, output
    errors = [line for line in output.splitlines() if "ERROR" in line]
    assert len(errors) == 1 and str(missing) in errors[0], output
    assert "Traceback" not in output
