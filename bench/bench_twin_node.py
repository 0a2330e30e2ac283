"""Benchmark: the twin node fed from another process at 1 kHz wrench + 500 Hz joint states.

Starts the installed ``twin_node`` executable, seeds its calibration store with one
run (so it predicts from the first chip window on), and publishes synthetic drilling
holes back to back for ``--seconds`` (default 30) from this process, stamped with
the wall clock. Prints messages sent vs received by the twin (its /diagnostics
counters), the latency from a wrench's stamp to the twin's predicted impulse for
the chip window it closes (p50/p99), the twin's CPU and its memory (RSS). Not a
test; never gates CI. DDS stays on loopback (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 90))

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ur5e_impulse_twin.core.store import CalibrationStore, StoredRun
from ur5e_impulse_twin.core.synth import SensorModel, default_spec, synthesize_run
from ur5e_impulse_twin.ros.convert import make_joint_state, make_wrench

from twin_process import proc_stats, wait_for_twin

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    args = ap.parse_args()
    exe = shutil.which("twin_node") or str(Path(sys.executable).with_name("twin_node"))
    tmp = Path(tempfile.mkdtemp(prefix="bench_twin_"))
    store_path = tmp / "store.sqlite"
    with CalibrationStore(store_path) as store:
        store.add(
            StoredRun(
                "drilling",
                "ABS",
                1200.0,
                2,
                0.0055,
                "free",
                6e-4,
                3.2,
                0.01,
                7.7e-6,
                1e-8,
                0.34,
                8e-4,
                13.0,
                0.03,
                200,
                "bench",
            )
        )
    twin = subprocess.Popen(
        [exe, "--ros-args", "-p", f"store_path:={store_path}", "-p", "diagnostics_period:=0.5", "--log-level", "warn"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    # One hole of 8 mm plate at 0.8 mm/s, 1 kHz wrench: looped with fresh stamps.
    spec = default_spec("drilling", feed_rate=8e-4, thickness=0.006, seed=5, sensor=SensorModel(rate=1000.0))
    run = synthesize_run(spec)
    rclpy.init()
    node = Node("bench_feeder")
    pub_j = node.create_publisher(JointState, "/joint_states", QOS)
    pub_w = node.create_publisher(WrenchStamped, "/force_torque_sensor_broadcaster/wrench", QOS)
    latencies: list[float] = []
    counters: dict[str, int] = {}

    def on_pred(msg: WrenchStamped) -> None:
        now = node.get_clock().now().nanoseconds * 1e-9
        latencies.append(now - (msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9))

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name.endswith("inputs"):
                counters.update({kv.key: int(kv.value) for kv in s.values if kv.value.isdigit()})

    node.create_subscription(WrenchStamped, "/twin_node/predicted_impulse", on_pred, 1000)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    if not wait_for_twin(ex, [pub_w, pub_j], 20.0):
        print("twin_node did not come up:", twin.stderr.read().decode() if twin.stderr else "", file=sys.stderr)
        twin.kill()
        return 1
    rel_j = run.joint_stamp - spec.start_time
    rel_w = run.wrench_stamp - spec.start_time
    period = float(rel_w[-1]) + 0.01
    cpu0, rss0 = proc_stats(twin.pid)
    t_start = time.time()
    sent_w = sent_j = 0
    iw = ij = 0
    lap = 0
    next_tick = time.monotonic()
    while time.time() - t_start < args.seconds:
        now = time.time()
        elapsed = now - t_start
        while True:
            tj = lap * period + rel_j[ij] if ij < rel_j.size else np.inf
            tw = lap * period + rel_w[iw] if iw < rel_w.size else np.inf
            if min(tj, tw) > elapsed:
                break
            if tj <= tw:
                pub_j.publish(make_joint_state(t_start + tj, run.joint_names, run.position[ij], run.velocity[ij]))
                ij += 1
                sent_j += 1
            else:
                pub_w.publish(make_wrench(t_start + tw, spec.frame_id, run.wrench[iw]))
                iw += 1
                sent_w += 1
            if ij >= rel_j.size and iw >= rel_w.size:
                lap, ij, iw = lap + 1, 0, 0
        ex.spin_once(timeout_sec=0.0)
        next_tick += 0.002
        time.sleep(max(0.0, next_tick - time.monotonic()))
    wall = time.time() - t_start
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    cpu1, rss1 = proc_stats(twin.pid)
    twin.terminate()
    try:
        twin.wait(timeout=10)
    except subprocess.TimeoutExpired:
        twin.kill()
    node.destroy_node()
    rclpy.try_shutdown()
    shutil.rmtree(tmp, ignore_errors=True)
    got_w, got_j = counters.get("wrench_received", 0), counters.get("joint_states_received", 0)
    lat = np.array(latencies) * 1000.0
    print(f"twin_node fed for {wall:.1f} s at 1 kHz wrench + 500 Hz joint states from another process")
    print(f"  wrench        sent {sent_w:7d}  received {got_w:7d}  dropped {sent_w - got_w:5d}")
    print(f"  joint states  sent {sent_j:7d}  received {got_j:7d}  dropped {sent_j - got_j:5d}")
    if lat.size:
        print(
            f"  latency wrench stamp -> predicted impulse: p50 {np.percentile(lat, 50):.2f} ms, "
            f"p99 {np.percentile(lat, 99):.2f} ms over {lat.size} chip windows"
        )
    else:
        print("  no predicted impulses received")
    print(f"  twin CPU {100.0 * (cpu1 - cpu0) / wall:.1f} % of one core; RSS {rss0:.1f} -> {rss1:.1f} MB")
    return 0 if got_w and sent_w - got_w == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
