"""Test helpers for real rclpy over real DDS: isolated contexts, spinning until a condition, feeding runs."""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import numpy as np
import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ur5e_impulse_twin.core.synth import SynthRun
from ur5e_impulse_twin.ros.convert import make_joint_state, make_wrench

DRIVER_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
LATCHED = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


@contextmanager
def ros_context() -> Iterator[Context]:
    """An isolated rclpy Context on the test session's domain (conftest sets ROS_DOMAIN_ID)."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


def spin_until(executor: SingleThreadedExecutor, cond: Callable[[], bool], timeout: float = 10.0) -> bool:
    """Spin ``executor`` until ``cond()`` or ``timeout`` seconds; return ``cond()``."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        executor.spin_once(timeout_sec=0.01)
    return cond()


class Collector:
    """Keeps every message a subscription receives."""

    def __init__(self, node: Node, msg_type: Any, topic: str, qos: QoSProfile | int = 50) -> None:
        self.messages: list[Any] = []
        node.create_subscription(msg_type, topic, self.messages.append, qos)


class Driver(Node):
    """Plays a SynthRun to a twin as the UR driver would: driver QoS, header stamps from the run."""

    def __init__(self, context: Context, name: str = "fake_driver") -> None:
        super().__init__(name, context=context)
        self.pub_j = self.create_publisher(JointState, "/joint_states", DRIVER_QOS)
        self.pub_w = self.create_publisher(WrenchStamped, "/force_torque_sensor_broadcaster/wrench", DRIVER_QOS)

    def messages(
        self,
        run: SynthRun,
        *,
        names: tuple[str, ...] | None = None,
        columns: list[int] | None = None,
        extra_joint: bool = False,
        frame_id: str | None = None,
        wrench: np.ndarray | None = None,
    ) -> list[tuple[float, Any, Any]]:
        """(stamp, publisher, message) of the whole run in time order."""
        names = names or run.joint_names
        cols = columns if columns is not None else list(range(len(run.joint_names)))
        out: list[tuple[float, Any, Any]] = []
        for k, t in enumerate(run.joint_stamp):
            pos, vel = run.position[k][cols], run.velocity[k][cols]
            nm = list(names)
            if extra_joint:
                nm, pos, vel = [*nm, "gripper_joint"], np.append(pos, 0.01), np.append(vel, 0.0)
            out.append((float(t), self.pub_j, make_joint_state(float(t), nm, pos, vel)))
        w_all = run.wrench if wrench is None else wrench
        for k, t in enumerate(run.wrench_stamp):
            out.append((float(t), self.pub_w, make_wrench(float(t), frame_id or run.spec.frame_id, w_all[k])))
        out.sort(key=lambda x: x[0])
        return out

    def play(
        self,
        executor: SingleThreadedExecutor,
        msgs: list[tuple[float, Any, Any]],
        received: Callable[[], int],
        chunk: int = 40,
    ) -> None:
        """Publish in chunks, spinning until the twin has taken each chunk (no drops)."""
        sent = 0
        base = received()
        for i in range(0, len(msgs), chunk):
            for _, pub, msg in msgs[i : i + chunk]:
                pub.publish(msg)
                sent += 1
            target = base + sent
            spin_until(executor, lambda target=target: received() >= target, timeout=5.0)  # type: ignore[misc]
