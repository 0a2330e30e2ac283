"""bag.fastdecode: the vectorised decode is bit-identical to rosbags' deserialise; any other layout falls back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from ur5e_impulse_twin.bag import fastdecode
from ur5e_impulse_twin.bag.errors import BagError
from ur5e_impulse_twin.bag.load import _decoded_arrays, load_run
from ur5e_impulse_twin.bag.reader import read_messages
from ur5e_impulse_twin.bag.writer import DRIVER_QOS
from ur5e_impulse_twin.interface import JOINT_NAMES, JOINT_STATES_TOPIC, WRENCH_TOPIC

ROOT = Path(__file__).resolve().parents[2]
BAGS = sorted(p for p in (ROOT / "bags").iterdir() if (p / "metadata.yaml").is_file())
REAL = ROOT.parent / "shared" / "bags_real"
REAL_BAGS = sorted(p for p in REAL.iterdir() if (p / "metadata.yaml").is_file()) if REAL.is_dir() else []
JAZZY = get_typestore(Stores.ROS2_JAZZY)
TOPICS = (JOINT_STATES_TOPIC, WRENCH_TOPIC)


def _bits(values: Any) -> bytes:
    return np.asarray(values, dtype=np.float64).tobytes()


def _decoded(path: Path) -> tuple[fastdecode.JointStateArrays | None, fastdecode.WrenchArrays | None]:
    with read_messages(path, TOPICS) as stream:
        chunks = stream.chunks()
        assert chunks is not None, "the bundled bags are chunked MCAP files"
        recs = fastdecode.records(chunks, TOPICS)
    joint, wrench = recs[JOINT_STATES_TOPIC], recs[WRENCH_TOPIC]  # None: messages of several lengths
    return (
        fastdecode.decode_joint_state(joint) if joint is not None else None,
        fastdecode.decode_wrench(wrench) if wrench is not None else None,
    )


def _signals_equal(a: Any, b: Any) -> None:
    for name in ("joint_time", "position", "velocity", "wrench_time", "wrench"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape and x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
    assert a.frame == b.frame


@pytest.mark.parametrize("path", BAGS, ids=[p.name for p in BAGS])
def test_bundled_bag_is_bit_identical_to_rosbags(path: Path) -> None:
    joints, wrenches = _decoded(path)
    assert joints is not None and wrenches is not None, "the bundled bags have a fixed layout"
    seen = {JOINT_STATES_TOPIC: 0, WRENCH_TOPIC: 0}
    with read_messages(path, TOPICS) as stream:
        for m in stream:  # every message as rosbags deserialises it
            k = seen[m.topic]
            seen[m.topic] += 1
            msg = m.message
            arrays: Any = joints if m.topic == JOINT_STATES_TOPIC else wrenches
            assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (arrays.sec[k], arrays.nanosec[k])
            assert msg.header.frame_id == arrays.frame
            if m.topic == WRENCH_TOPIC:
                f, t = msg.wrench.force, msg.wrench.torque
                assert _bits((f.x, f.y, f.z, t.x, t.y, t.z)) == wrenches.wrench[k].tobytes()
            else:
                assert tuple(msg.name) == joints.names
                for name in ("position", "velocity", "effort"):
                    assert _bits(getattr(msg, name)) == getattr(joints, name)[k].tobytes(), name
    assert seen == {JOINT_STATES_TOPIC: len(joints.sec), WRENCH_TOPIC: len(wrenches.sec)}
    with read_messages(path, TOPICS) as stream:  # the loader's two paths agree to the bit
        joint_time, position, velocity, skipped, wrench_time, wrench, frames = _decoded_arrays(
            stream, JOINT_STATES_TOPIC, WRENCH_TOPIC, str(path)
        )
    loaded = load_run(path)
    assert loaded.skipped_joint_states == skipped
    assert loaded.signals.frame == max(frames, key=lambda x: frames[x])
    for x, y in (
        (loaded.signals.joint_time, joint_time),
        (loaded.signals.position, position),
        (loaded.signals.velocity, velocity),
        (loaded.signals.wrench_time, wrench_time),
        (loaded.signals.wrench, wrench),
    ):
        assert x.tobytes() == y.tobytes()


def test_chunk_scan_at_once_finds_the_records_one_by_one_does() -> None:
    with read_messages(BAGS[0], TOPICS) as stream:
        chunks = stream.chunks()
        assert chunks is not None
        for file_chunks, channels in chunks:
            for chunk, index in file_chunks:
                data = np.frombuffer(chunk, dtype=np.uint8)
                start = 0
                while chunk[start] != 0x05:
                    start += 9 + int.from_bytes(chunk[start + 1 : start + 9], "little")
                ids = np.asarray(sorted(channels))
                tiled = fastdecode._tiled(data, start, ids)
                assert tiled is not None
                walked = tuple(fastdecode._walked(chunk, start))
                assert all(np.array_equal(a, b) for a, b in zip(tiled, walked, strict=True))
                assert tiled[0].size > 100
                # The message index gives the same records; a damaged one gives none (then the scan runs).
                hint = fastdecode._indexed_starts(index, len(chunk))
                assert hint is not None
                indexed = fastdecode._tiled(data, start, ids, hint)
                assert indexed is not None
                assert all(np.array_equal(a, b) for a, b in zip(indexed, walked, strict=True))
                assert fastdecode._tiled(data, start, ids, np.delete(hint, hint.size // 2)) is None
                assert fastdecode._tiled(data, start, ids, hint + 1) is None
                assert fastdecode._indexed_starts(index[:-1], len(chunk)) is None
                assert fastdecode._indexed_starts(b"\x06" + index[1:], len(chunk)) is None


@pytest.mark.skipif(not REAL_BAGS, reason="shared/bags_real is not beside the package")
@pytest.mark.parametrize("path", REAL_BAGS, ids=[p.name for p in REAL_BAGS])
def test_real_bags_fall_back_cleanly(path: Path) -> None:
    with read_messages(path) as stream:
        types = {t.name: t.msgtype for t in stream.info.topics} if stream.info else {}
        chunks = stream.chunks()
        assert chunks is not None
        recs = fastdecode.records(chunks, stream.topics)
        messages: dict[str, list[Any]] = {}
        for m in stream:
            messages.setdefault(m.topic, []).append(m.message)
    assert set(recs) == set(stream.topics)
    raw: dict[str, list[tuple[int, bytes]]] = {}
    with Reader(path) as reader:  # rosbags' own reading of the same bag, nothing deserialised
        for connection, timestamp, data in reader.messages():
            raw.setdefault(connection.topic, []).append((timestamp, bytes(data)))
    for topic, rec in recs.items():
        if rec is None:  # messages of several lengths (rosbags reads them so): never a fixed layout
            assert len({len(d) for _, d in raw[topic]}) > 1, topic
            continue
        assert len(rec) == len(messages.get(topic, [])) == len(raw.get(topic, []))
        # the rows the chunk scan found are rosbags' serialised messages byte for byte, in its order
        assert [int(t) for t in rec.log_time] == [t for t, _ in raw[topic]]
        assert [row.tobytes() for row in rec.rows] == [d for _, d in raw[topic]]
        for msgtype, decode in (
            ("sensor_msgs/msg/JointState", fastdecode.decode_joint_state),
            ("geometry_msgs/msg/WrenchStamped", fastdecode.decode_wrench),
        ):
            if types[topic] == msgtype:  # none of these bags has them; kept for bags that do
                assert decode(rec) is not None
    with pytest.raises(BagError, match="no such topic"):
        load_run(path)


# --------------------------------------------------------------------------- layouts that are not fixed


def _stamp(k: int) -> Any:
    ns = 1_700_000_000 * 10**9 + k * 2_000_000
    return JAZZY.types["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9)


def _wrench(k: int, frame: str) -> Any:
    t = JAZZY.types
    vec = t["geometry_msgs/msg/Vector3"]
    return t["geometry_msgs/msg/WrenchStamped"](
        header=t["std_msgs/msg/Header"](stamp=_stamp(k), frame_id=frame),
        wrench=t["geometry_msgs/msg/Wrench"](
            force=vec(x=0.1 * k, y=-2.0, z=np.nan if k == 7 else 3.0), torque=vec(x=0.0, y=-0.0, z=1e-300)
        ),
    )


def _joint(k: int, names: list[str], velocity: bool = True) -> Any:
    t = JAZZY.types
    position = np.linspace(-1.0, 1.0, len(names)) + 1e-3 * k
    return t["sensor_msgs/msg/JointState"](
        header=t["std_msgs/msg/Header"](stamp=_stamp(k), frame_id=""),
        name=names,
        position=position,
        velocity=0.5 * position if velocity else np.zeros(0),
        effort=np.zeros(0),
    )


def _write(path: Path, joints: list[Any], wrenches: list[Any]) -> Path:
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        jc = writer.add_connection(
            JOINT_STATES_TOPIC, "sensor_msgs/msg/JointState", typestore=JAZZY, offered_qos_profiles=[DRIVER_QOS]
        )
        wc = writer.add_connection(
            WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", typestore=JAZZY, offered_qos_profiles=[DRIVER_QOS]
        )
        for k in range(max(len(joints), len(wrenches))):
            stamp = 1_700_000_000 * 10**9 + k * 2_000_000
            if k < len(joints):
                writer.write(jc, stamp, JAZZY.serialize_cdr(joints[k], joints[k].__msgtype__))
            if k < len(wrenches):
                writer.write(wc, stamp, JAZZY.serialize_cdr(wrenches[k], wrenches[k].__msgtype__))
    return path


def _both_paths(path: Path) -> None:
    with read_messages(path, TOPICS) as stream:
        expected = _decoded_arrays(stream, JOINT_STATES_TOPIC, WRENCH_TOPIC, str(path))
    loaded = load_run(path)
    assert loaded.skipped_joint_states == expected[3]
    for x, y in zip(
        (loaded.signals.joint_time, loaded.signals.position, loaded.signals.velocity),
        expected[:3],
        strict=True,
    ):
        assert x.tobytes() == y.tobytes()


N = 400


def test_fixed_layout_in_a_new_bag_decodes_every_value(tmp_path: Path) -> None:
    names = list(reversed(JOINT_NAMES))  # the driver's order varies: mapped by name
    bag = _write(tmp_path / "fixed", [_joint(k, names) for k in range(N)], [_wrench(k, "tool0") for k in range(N)])
    joints, wrenches = _decoded(bag)
    assert joints is not None and wrenches is not None
    assert joints.names == tuple(names) and wrenches.frame == "tool0"
    assert wrenches.wrench[7, 2] != wrenches.wrench[7, 2]  # the NaN kept
    assert _bits(-0.0) == wrenches.wrench[3, 4].tobytes()  # and the sign of zero
    assert joints.effort.shape == (N, 0)
    loaded = load_run(bag)
    assert np.array_equal(loaded.signals.position[:, ::-1], joints.position)
    _both_paths(bag)


@pytest.mark.parametrize(
    "case",
    ["frame changes length", "frame changes letters", "names reordered", "velocity dropped", "joint missing"],
)
def test_layout_that_is_not_fixed_falls_back(tmp_path: Path, case: str) -> None:
    names = list(JOINT_NAMES)
    swapped = [names[1], names[0], *names[2:]]
    joints = [_joint(k, names) for k in range(N)]
    wrenches = [_wrench(k, "tool0_controller") for k in range(N)]
    if case == "frame changes length":
        wrenches[N // 2] = _wrench(N // 2, "tool0")
    elif case == "frame changes letters":
        wrenches[N // 2] = _wrench(N // 2, "tool0_controllex")
    elif case == "names reordered":
        joints[N // 3] = _joint(N // 3, swapped)
    elif case == "velocity dropped":
        joints[N // 3] = _joint(N // 3, names, velocity=False)
    else:
        joints = [_joint(k, names[:5]) for k in range(N // 4)] + [_joint(k, names) for k in range(N // 4, N)]
    bag = _write(tmp_path / "bag", joints, wrenches)
    decoded_joints, decoded_wrenches = _decoded(bag)
    if case.startswith("frame"):
        assert decoded_wrenches is None and decoded_joints is not None
    else:
        assert decoded_joints is None and decoded_wrenches is not None
    _both_paths(bag)
    loaded = load_run(bag)
    if case == "frame changes letters":
        assert loaded.signals.frame == "tool0_controller"
    if case == "velocity dropped":
        assert loaded.signals.velocity[N // 3].tolist() == [0.0] * 6
    if case == "joint missing":
        assert loaded.skipped_joint_states == N // 4


def test_decoders_refuse_other_bytes() -> None:
    rows = np.frombuffer(bytes(JAZZY.serialize_cdr(_wrench(1, "tool0"), "geometry_msgs/msg/WrenchStamped")), np.uint8)
    recs = fastdecode.Records(np.zeros(3, dtype=np.int64), np.tile(rows, (3, 1)))
    assert fastdecode.decode_wrench(recs) is not None
    assert fastdecode.decode_joint_state(recs) is None  # a wrench is not a joint state
    big = recs.rows.copy()
    big[:, 1] = 0  # big-endian CDR
    assert fastdecode.decode_wrench(fastdecode.Records(recs.log_time, big)) is None
    longer = np.concatenate([recs.rows, np.zeros((3, 8), dtype=np.uint8)], axis=1)  # a field more than the standard
    assert fastdecode.decode_wrench(fastdecode.Records(recs.log_time, longer)) is None
    varied = recs.rows.copy()
    varied[2, 12] ^= 1  # a byte of frame_id in one message
    assert fastdecode.decode_wrench(fastdecode.Records(recs.log_time, varied)) is None
    stamps = recs.rows.copy()
    stamps[2, 4:12] = 0xFF  # stamps vary: still the one layout
    decoded = fastdecode.decode_wrench(fastdecode.Records(recs.log_time, stamps))
    assert decoded is not None and decoded.sec[2] == -1 and decoded.nanosec[2] == 2**32 - 1
