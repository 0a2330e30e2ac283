"""Writing machining runs as rosbag2 directories (metadata v9, MCAP, cdr, zstd chunks) with rosbags.

Topics and frames are the UR ROS 2 driver's: ``/joint_states`` (sensor_msgs/JointState,
driver joint order) and ``/force_torque_sensor_broadcaster/wrench``
(geometry_msgs/WrenchStamped, frame ``tool0_controller``). The run's facts and
ground truth travel as JSON in the bag's ``custom_data`` under :data:`RUN_KEY`.
"""

from __future__ import annotations

import json
import math
import os
import shutil
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer, WriterError
from rosbags.typesys import Stores, get_typestore

from ..core.synth import SynthRun
from .errors import BagError

JOINT_STATES_TOPIC = "/joint_states"
WRENCH_TOPIC = "/force_torque_sensor_broadcaster/wrench"
RUN_KEY = "ur5e_impulse_twin.run"

#: What ros2_control broadcasters offer: reliable, volatile, keep last 10.
DRIVER_QOS = Qos(
    QosHistory.KEEP_LAST,
    10,
    QosReliability.RELIABLE,
    QosDurability.VOLATILE,
    QosTime(0, 0),
    QosTime(0, 0),
    QosLiveliness.AUTOMATIC,
    QosTime(0, 0),
    False,
)

_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _stamp(t: float) -> Any:
    sec = math.floor(t)
    nsec = round((t - sec) * 1e9)
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    return _TYPESTORE.types["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=nsec)


def write_run_bag(
    run: SynthRun,
    path: str | os.PathLike[str],
    *,
    overwrite: bool = False,
    extra_facts: dict[str, Any] | None = None,
    with_facts: bool = True,
) -> Path:
    """Write ``run`` as a rosbag2 directory at ``path``; return it.

    The bag directory must not exist unless ``overwrite``; messages are logged at
    their header stamps (the recorder's clock on the robot PC). ``with_facts``
    False leaves custom_data empty, as ``ros2 bag record`` on a real cell does.
    """
    out = Path(path)
    if out.exists():
        if not overwrite:
            raise BagError(f"{out}: already exists (pass overwrite to replace it)")
        if not (out / "metadata.yaml").is_file():
            raise BagError(f"{out}: exists and is not a rosbag2 directory; refusing to replace it")
        shutil.rmtree(out)
    facts = run.facts()
    if extra_facts:
        facts.update(extra_facts)
    ts = _TYPESTORE
    header_t = ts.types["std_msgs/msg/Header"]
    joint_t = ts.types["sensor_msgs/msg/JointState"]
    wrench_stamped_t = ts.types["geometry_msgs/msg/WrenchStamped"]
    wrench_t = ts.types["geometry_msgs/msg/Wrench"]
    vec_t = ts.types["geometry_msgs/msg/Vector3"]
    names = list(run.joint_names)
    effort = np.zeros(len(names))
    position = np.ascontiguousarray(run.position, dtype=np.float64)
    velocity = np.ascontiguousarray(run.velocity, dtype=np.float64)
    try:
        writer = Writer(out, version=9, storage_plugin=StoragePlugin.MCAP)
        writer.set_compression(CompressionMode.STORAGE, CompressionFormat.ZSTD)
        if with_facts:
            writer.set_custom_data(RUN_KEY, json.dumps(facts, allow_nan=False))
        with writer:
            c_joint = writer.add_connection(
                JOINT_STATES_TOPIC, joint_t.__msgtype__, typestore=ts, offered_qos_profiles=[DRIVER_QOS]
            )
            c_wrench = writer.add_connection(
                WRENCH_TOPIC, wrench_stamped_t.__msgtype__, typestore=ts, offered_qos_profiles=[DRIVER_QOS]
            )
            joint_msgs = (
                (
                    round(t * 1e9),
                    joint_t(
                        header=header_t(stamp=_stamp(float(t)), frame_id=""),
                        name=names,
                        position=position[k],
                        velocity=velocity[k],
                        effort=effort,
                    ),
                )
                for k, t in enumerate(run.joint_stamp)
            )
            wrench_msgs = (
                (
                    round(t * 1e9),
                    wrench_stamped_t(
                        header=header_t(stamp=_stamp(float(t)), frame_id=run.spec.frame_id),
                        wrench=wrench_t(
                            force=vec_t(x=float(w[0]), y=float(w[1]), z=float(w[2])),
                            torque=vec_t(x=float(w[3]), y=float(w[4]), z=float(w[5])),
                        ),
                    ),
                )
                for t, w in zip(run.wrench_stamp, run.wrench, strict=True)
            )
            _write_merged(writer, [(c_joint, joint_msgs), (c_wrench, wrench_msgs)])
    except (WriterError, OSError) as exc:
        raise BagError(f"{out}: cannot write the bag: {exc}") from exc
    return out


def _write_merged(writer: Writer, streams: Sequence[tuple[Any, Any]]) -> None:
    """Write several time-ordered message streams in one global time order."""
    import heapq

    def tagged(i: int, conn: Any, gen: Any) -> Any:
        for t, msg in gen:
            yield t, i, conn, msg

    merged = heapq.merge(*(tagged(i, c, g) for i, (c, g) in enumerate(streams)), key=lambda x: (x[0], x[1]))
    for t, _, conn, msg in merged:
        writer.write(conn, t, _TYPESTORE.serialize_cdr(msg, conn.msgtype))
