"""A machining bag as arrays: joint states mapped by name, the wrench, the run facts.

Joint states are mapped by joint name (the driver's order varies; extra joints are
ignored); a message lacking a UR5e joint, or with ``name``/``position``/``velocity``
lengths that disagree, is skipped and counted. The wrench frame (``tool0_controller``
or ``tool0``) comes from the messages' ``header.frame_id``.
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..core.estimator import Signals
from ..core.robot import JOINT_NAMES
from .errors import BagError, BagWarning
from .reader import BagInfo, read_messages
from .writer import JOINT_STATES_TOPIC, RUN_KEY, WRENCH_TOPIC

JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"
WRENCH_TYPE = "geometry_msgs/msg/WrenchStamped"


@dataclass(frozen=True)
class LoadedRun:
    """A bag's signals, its facts (empty if it carries none) and what reading it noticed."""

    path: str
    info: BagInfo
    signals: Signals
    facts: dict[str, Any]
    skipped_joint_states: int
    problems: tuple[str, ...]


def run_facts(info: BagInfo) -> dict[str, Any]:
    """The run facts stored in a bag's custom_data ({} when it has none)."""
    raw = info.custom_data.get(RUN_KEY)
    if raw is None:
        return {}
    try:
        facts = json.loads(raw)
    except json.JSONDecodeError as exc:
        raise BagError(f"bag '{info.path}': custom_data {RUN_KEY} is not JSON: {exc}") from None
    if not isinstance(facts, dict):
        raise BagError(f"bag '{info.path}': custom_data {RUN_KEY} must be a JSON object")
    return facts


def _permutation(names: list[str]) -> np.ndarray | None:
    """Indices that take a message's arrays to chain order; None if a UR5e joint is missing."""
    where = {n: k for k, n in enumerate(names)}
    if any(n not in where for n in JOINT_NAMES):
        return None
    return np.array([where[n] for n in JOINT_NAMES])


def load_run(
    path: str | os.PathLike[str],
    *,
    joint_topic: str = JOINT_STATES_TOPIC,
    wrench_topic: str = WRENCH_TOPIC,
) -> LoadedRun:
    """Read a machining bag into :class:`Signals` (times in s from the header stamps)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", BagWarning)
        stream = read_messages(path, [joint_topic, wrench_topic])
        info = stream.info
        assert info is not None
        for topic, msgtype in ((joint_topic, JOINT_STATE_TYPE), (wrench_topic, WRENCH_TYPE)):
            found = info.topic(topic)
            if found.msgtype != msgtype:
                stream.close()
                raise BagError(f"bag '{info.path}', topic '{topic}': is {found.msgtype}, expected {msgtype}")
        jt: list[float] = []
        pos: list[Any] = []
        vel: list[Any] = []
        wt: list[float] = []
        wr: list[tuple[float, float, float, float, float, float]] = []
        frames: dict[str, int] = {}
        skipped = 0
        last_names: list[str] | None = None
        perm: np.ndarray | None = None
        with stream:
            for m in stream:
                msg = m.message
                stamp = msg.header.stamp
                if m.topic == wrench_topic:
                    f, t = msg.wrench.force, msg.wrench.torque
                    wt.append(stamp.sec + stamp.nanosec * 1e-9)
                    wr.append((f.x, f.y, f.z, t.x, t.y, t.z))
                    frame = msg.header.frame_id
                    frames[frame] = frames.get(frame, 0) + 1
                    continue
                names = msg.name
                if names != last_names:
                    last_names, perm = names, _permutation(names)
                p, v = msg.position, msg.velocity
                if perm is None or len(p) != len(names) or len(v) not in (0, len(names)):
                    skipped += 1
                    continue
                jt.append(stamp.sec + stamp.nanosec * 1e-9)
                pos.append(p[perm])
                vel.append(v[perm] if len(v) else np.zeros(6))
    problems = tuple(str(w.message) for w in caught if issubclass(w.category, BagWarning))
    if not jt:
        raise BagError(
            f"bag '{info.path}', topic '{joint_topic}': no usable joint states "
            f"({skipped} skipped: missing UR5e joints or inconsistent lengths)"
        )
    if not wt:
        raise BagError(f"bag '{info.path}', topic '{wrench_topic}': no wrench messages")
    frame = max(frames, key=lambda k: frames[k])
    if frame not in ("tool0_controller", "tool0"):
        raise BagError(
            f"bag '{info.path}', topic '{wrench_topic}': frame '{frame}' is neither tool0_controller nor tool0"
        )
    signals = Signals(
        joint_time=np.asarray(jt),
        position=np.asarray(pos),
        velocity=np.asarray(vel),
        wrench_time=np.asarray(wt),
        wrench=np.asarray(wr),
        frame=frame,
    )
    return LoadedRun(str(info.path), info, signals, run_facts(info), skipped, problems)
