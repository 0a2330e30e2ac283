"""Soak: the twin node fed at 2x the nominal rate for 10 minutes, with faults from the catalogue mixed in.

Starts the installed ``twin_node`` executable on an empty calibration store and
publishes synthetic drilling holes back to back from this process at 1 kHz wrench
+ 1 kHz joint states (the UR driver gives 500 Hz), stamped with the wall clock.
Holes take turns with faults: NaN/Inf samples, joint states of the wrong shape,
a 1 s stall of both inputs, a clock step back and forward, a saturated sensor, and
every 7th hole a looping-bag restart in the middle of the cut (that run is
discarded by design). Prints, every 30 s and at the end: messages sent vs
received and processed by the twin (its /diagnostics counters), the twin's RSS at
the start (after a 30 s warm-up) and at the end (must stay flat within 10 MB), and
whether every run the twin reported as finished reached the store. Exit 1 if a
check fails. Not a test; never gates CI. DDS stays on loopback.

    .venv/bin/python bench/soak_twin_node.py --minutes 10      (make soak)
"""

from __future__ import annotations

import argparse
import math
import os
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(10 + os.getpid() % 90))

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import WrenchStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from ur5e_impulse_twin.core.synth import SensorModel, default_spec, synthesize_run
from ur5e_impulse_twin.ros.convert import make_joint_state, make_wrench

from twin_process import proc_stats, wait_for_twin

QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
FAULTS = ("clean", "nan", "bad_joint_states", "stall", "clock_step", "saturation")
RSS_FLAT_MB = 10.0


class Feeder:
    """Publishes holes at their own sample times on the wall clock, one fault per hole."""

    def __init__(self, node: Node, run: Any) -> None:
        self.pub_j = node.create_publisher(JointState, "/joint_states", QOS)
        self.pub_w = node.create_publisher(WrenchStamped, "/force_torque_sensor_broadcaster/wrench", QOS)
        self.run = run
        t0 = float(run.spec.start_time)
        self.rel_j = run.joint_stamp - t0
        self.rel_w = run.wrench_stamp - t0
        self.duration = float(max(self.rel_w[-1], self.rel_j[-1])) + 0.5  # a pause between holes
        self.full = tuple(float(x) - t0 for x in run.phases["full"])
        self.sent = {"wrench": 0, "joint_states": 0}
        self.faulty = {"nan": 0, "bad_joint_states": 0, "saturated": 0}
        # merged schedule: (relative time, kind, index)
        sched = [(float(t), 1, k) for k, t in enumerate(self.rel_j)]
        sched += [(float(t), 0, k) for k, t in enumerate(self.rel_w)]
        sched.sort()
        self.schedule = sched

    def messages(self, hole: int, fault: str, restart: bool) -> list[tuple[float, float, Any, Any]]:
        """(due time relative to the hole's start, stamp offset, publisher, message) of one hole."""
        run = self.run
        out: list[tuple[float, float, Any, Any]] = []
        stamp_shift = -30.0 if fault == "clock_step" else 0.0  # a clock 30 s behind for this hole
        stall = (0.2, 1.2) if fault == "stall" else None  # s, both inputs silent (out of contact)
        sat = (self.full[0] + 0.5, self.full[0] + 0.7) if fault == "saturation" else None
        mid = 0.5 * (self.full[0] + self.full[1])
        for i, (t, kind, k) in enumerate(self.schedule):
            if stall and stall[0] <= t < stall[1]:
                continue
            if kind == 1:
                names = list(run.joint_names)
                pos, vel = run.position[k].copy(), run.velocity[k].copy()
                if fault == "nan" and i % 150 == 0:
                    vel[k % 6] = math.inf
                    self.faulty["nan"] += 1
                if fault == "bad_joint_states" and i % 50 == 0:
                    names, pos, vel = names[:5], pos[:5], vel[:5]
                    self.faulty["bad_joint_states"] += 1
                out.append((t, stamp_shift, self.pub_j, (names, pos, vel)))
            else:
                w = run.wrench[k].copy()
                if fault == "nan" and i % 100 == 0:
                    w[i % 6] = math.nan
                    self.faulty["nan"] += 1
                if sat and sat[0] <= t < sat[1]:
                    w[0] = run.spec.sensor.force_range
                    self.faulty["saturated"] += 1
                out.append((t, stamp_shift, self.pub_w, w))
            if restart and t >= mid:  # a looping bag restarts from its beginning mid-cut
                break
        return out

    def publish(self, base: float, item: tuple[float, float, Any, Any]) -> None:
        """Publish ``item`` stamped ``base`` + its time + its shift."""
        t, shift, pub, payload = item
        stamp = base + t + shift
        if pub is self.pub_j:
            names, pos, vel = payload
            pub.publish(make_joint_state(stamp, names, pos, vel))
            self.sent["joint_states"] += 1
        else:
            pub.publish(make_wrench(stamp, self.run.spec.frame_id, payload))
            self.sent["wrench"] += 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="soak duration (default 10)")
    args = ap.parse_args()
    exe = shutil.which("twin_node") or str(Path(sys.executable).with_name("twin_node"))
    tmp = Path(tempfile.mkdtemp(prefix="soak_twin_"))
    store_path = tmp / "store.sqlite"
    log_path = tmp / "twin.log"
    log = log_path.open("wb")
    twin = subprocess.Popen(
        [exe, "--ros-args", "-p", f"store_path:={store_path}", "-p", "diagnostics_period:=1.0"],
        stdout=log,
        stderr=subprocess.STDOUT,
        env=dict(os.environ, ROS_LOG_DIR=str(tmp / "log")),
    )
    spec = default_spec(
        "drilling", feed_rate=8e-4, thickness=0.004, seed=5, sensor=SensorModel(rate=1000.0, joint_rate=1000.0)
    )
    run = synthesize_run(spec)
    rclpy.init()
    node = Node("soak_feeder")
    feeder = Feeder(node, run)
    counters: dict[str, int] = {}
    results: list[dict[str, str]] = []

    def on_diag(msg: DiagnosticArray) -> None:
        for s in msg.status:
            if s.name.endswith(": inputs"):
                counters.update({kv.key: int(kv.value) for kv in s.values if kv.value.isdigit()})

    def on_result(msg: DiagnosticStatus) -> None:
        results.append({kv.key: kv.value for kv in msg.values} | {"_message": msg.message})

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    node.create_subscription(DiagnosticStatus, "/twin_node/run_result", on_result, 50)
    ex = SingleThreadedExecutor()
    ex.add_node(node)
    if not wait_for_twin(ex, [feeder.pub_w, feeder.pub_j], 30.0):
        print("twin_node did not come up:\n" + log_path.read_text(), file=sys.stderr)
        twin.kill()
        return 1

    seconds = 60.0 * args.minutes
    t_start = time.time()
    rss_start: float | None = None
    cpu0, rss_first = proc_stats(twin.pid)
    holes, restarts, faults_done = 0, 0, dict.fromkeys(FAULTS, 0)
    stamp_offset = 0.0
    next_report = 30.0
    print(f"soak: twin_node pid {twin.pid}, {args.minutes:g} min at 1 kHz wrench + 1 kHz joint states")
    print(f"  store {store_path}")
    while time.time() - t_start < seconds:
        fault = FAULTS[holes % len(FAULTS)]
        restart = holes % 7 == 6
        items = feeder.messages(holes, fault, restart)
        base = time.time()
        i = 0
        while i < len(items):
            elapsed = time.time() - base
            while i < len(items) and items[i][0] <= elapsed:
                feeder.publish(base + stamp_offset, items[i])
                i += 1
            ex.spin_once(timeout_sec=0.0)
            time.sleep(0.002)
        if restart:
            restarts += 1
            # the next hole repeats this one's stamps, as a looping bag does: time goes back mid-cut
            stamp_offset -= time.time() - base
        else:
            pause_end = base + feeder.duration
            while time.time() < pause_end:
                ex.spin_once(timeout_sec=0.01)
        faults_done[fault] += 1
        holes += 1
        elapsed = time.time() - t_start
        if rss_start is None and elapsed >= 30.0:
            rss_start = proc_stats(twin.pid)[1]
        if elapsed >= next_report:
            next_report += 30.0
            print(
                f"  {elapsed:6.0f} s: {holes} holes, {len(results)} run results, "
                f"RSS {proc_stats(twin.pid)[1]:.1f} MB, received {counters.get('wrench_received', 0)} wrench / "
                f"{counters.get('joint_states_received', 0)} joint states",
                flush=True,
            )
    wall = time.time() - t_start
    end = time.monotonic() + 5.0
    while time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
    cpu1, rss_end = proc_stats(twin.pid)
    twin.send_signal(2)
    try:
        twin.wait(timeout=20)
    except subprocess.TimeoutExpired:
        twin.kill()
    node.destroy_node()
    rclpy.try_shutdown()
    log.close()
    with sqlite3.connect(store_path) as db:
        rows = int(db.execute("SELECT count(*) FROM runs").fetchone()[0])
        integrity = str(db.execute("PRAGMA integrity_check").fetchone()[0])
    estimated = [r for r in results if "effective_mass" in r]
    stored_yes = [r for r in estimated if r.get("stored") == "yes"]
    got_w, got_j = counters.get("wrench_received", 0), counters.get("joint_states_received", 0)
    dropped_by_twin = sum(counters.get(k, 0) for k in ("nan_samples", "ignored_joint_states", "out_of_order"))
    rss_start = rss_start if rss_start is not None else rss_first
    growth = rss_end - rss_start
    print(f"twin_node soaked for {wall / 60:.1f} min: {holes} holes ({restarts} restarted mid-cut by design)")
    print(f"  faults: {', '.join(f'{k} {v}' for k, v in faults_done.items())}; injected samples {feeder.faulty}")
    sent_w = feeder.sent["wrench"]
    print(f"  wrench        sent {sent_w:8d}  received {got_w:8d}  lost {sent_w - got_w:6d}")
    print(
        f"  joint states  sent {feeder.sent['joint_states']:8d}  received {got_j:8d}  "
        f"lost {feeder.sent['joint_states'] - got_j:6d}"
    )
    print(
        f"  processed {got_w + got_j - dropped_by_twin} of {got_w + got_j} received; dropped by design "
        f"{dropped_by_twin} (NaN {counters.get('nan_samples', 0)}, bad joint states "
        f"{counters.get('ignored_joint_states', 0)}, out of order {counters.get('out_of_order', 0)}); "
        f"time jumps {counters.get('time_jumps', 0)}, aborted runs {counters.get('aborted_runs', 0)}, "
        f"saturated samples {counters.get('saturated_samples', 0)}"
    )
    print(
        f"  runs: {len(results)} reported, {len(estimated)} estimated, {len(stored_yes)} stored per the twin; "
        f"store holds {rows} rows (integrity {integrity})"
    )
    print(
        f"  RSS {rss_start:.1f} MB after warm-up -> {rss_end:.1f} MB at the end ({growth:+.1f} MB; "
        f"flat within {RSS_FLAT_MB:g} MB: {'yes' if abs(growth) <= RSS_FLAT_MB else 'NO'}); "
        f"CPU {100.0 * (cpu1 - cpu0) / wall:.1f} % of one core"
    )
    ok = (
        abs(growth) <= RSS_FLAT_MB
        and rows == len(estimated)
        and integrity == "ok"
        and len(estimated) == holes - restarts
        and counters.get("aborted_runs", 0) == restarts
        and got_w == sent_w
    )
    print(f"  estimated {len(estimated)} of {holes - restarts} complete holes; {restarts} restarts discarded")
    print("  every finished run reached the store: " + ("yes" if rows == len(estimated) else "NO"))
    print("soak " + ("passed" if ok else "FAILED") + f" (twin log: {log_path})")
    if ok:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
