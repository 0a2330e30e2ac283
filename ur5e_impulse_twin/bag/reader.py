"""Read rosbag2 bags (MCAP or SQLite3) with rosbags, and never return a silently short result.

``open_bag`` describes a bag: its metadata, what is actually readable per topic
and per file, and every problem found. ``read_messages`` yields deserialised
messages (rosbags dataclasses), ``read_raw`` the serialised CDR bytes (the fast
path). Both read each storage file with rosbags' per-file reader and pair the
file's channels with the metadata's topics by *topic name only*: rosbags'
directory reader (and ``AnyReader`` on top of it) pairs them by name, type and
offered QoS, and silently yields nothing for a topic whose QoS in metadata.yaml
differs from its MCAP channel's.

What real bags do (DESIGN §5) and what happens here:

- metadata versions 1-9 (v9 stores the offered QoS as a list of mappings, older
  versions as a YAML string): parsed as plain data (``core.config.safe_yaml``:
  yaml's SafeLoader, aliases refused);
- split bags: every file is read, messages are merged in log-time order;
- zstd chunk compression (MCAP) and rosbag2's file/message compression: read;
- a truncated or damaged .mcap that rosbags cannot open: its records up to the
  damage are recovered with the ``mcap`` package's stream reader (deserialising
  stays with rosbags); ``problems`` names the file and the messages lost;
- a storage file listed in the metadata but missing: the other files are read,
  ``problems`` says so;
- schemas that cannot be parsed (service events) and types without embedded
  definitions: the fallback typestore (ROS 2 Jazzy unless given) is tried; else
  the topic is skipped with a problem entry, or BagError if it was asked for;
- anything that is not a bag: BagError.

A read of a damaged bag warns (BagWarning) for every problem that concerns the
topics read, or raises BagError with ``strict=True``; a read of which nothing is
readable although the metadata lists messages (or an explicitly requested topic
of which nothing is readable) always raises.
"""

from __future__ import annotations

import heapq
import operator
import os
import shutil
import sys
import tempfile
import warnings
from collections.abc import Generator, Iterable, Iterator, Mapping, Sequence
from contextlib import ExitStack, closing
from dataclasses import dataclass, field
from pathlib import Path, PurePath
from typing import TYPE_CHECKING, Any, Generic, Literal, NamedTuple, TypeVar, cast

import yaml
from mcap.exceptions import EndOfFile, InvalidMagic
from mcap.records import Channel as McapChannel
from mcap.records import Chunk, Header, Message, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from rosbags.interfaces import Connection, ConnectionExtRosbag2, MessageDefinitionFormat, Qos
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

from ..core.config import safe_yaml
from .errors import BagWarning, bag_error, bag_location

if sys.version_info >= (3, 14):
    from compression import zstd
else:
    from backports import zstd

if TYPE_CHECKING:
    from rosbags.interfaces.typing import Typesdict
    from rosbags.rosbag2.metadata import QosDict
    from rosbags.typesys.store import Typestore

__all__ = [
    "BagFile",
    "BagInfo",
    "BagMessage",
    "BagStream",
    "BagTopic",
    "RawMessage",
    "open_bag",
    "read_messages",
    "read_raw",
]

T = TypeVar("T")
TypeSource = Literal["embedded", "typestore", "none"]

STORAGES: tuple[str, ...] = ("mcap", "sqlite3")
"""Storage plugins rosbags reads (``storage_identifier`` in metadata.yaml)."""
MAX_METADATA_VERSION = 9
"""Newest rosbag2 metadata version rosbags 0.11 understands."""
_IDL_SEPARATOR = "=" * 80 + "\n"
_MSGDEF_FORMATS = {
    "ros2msg": MessageDefinitionFormat.MSG,
    "ros2idl": MessageDefinitionFormat.IDL,
    "omgidl": MessageDefinitionFormat.IDL,
}


# --------------------------------------------------------------------------- public values


@dataclass(frozen=True)
class BagTopic:
    """One topic of a bag.

    ``message_count`` is what metadata.yaml lists, ``read_count`` what the
    storage files actually hold readable. ``offered_qos_profiles`` are the
    profiles as the metadata gives them (parsed from the YAML string of
    versions 4-8, the list of version 9). ``type_source`` says where the
    deserialiser comes from: the definition embedded in the bag, the fallback
    typestore, or nowhere (the topic cannot be decoded, only read raw).
    """

    name: str
    msgtype: str
    message_count: int
    read_count: int
    serialization_format: str
    offered_qos_profiles: tuple[dict[str, Any], ...]
    type_source: TypeSource
    type_description_hash: str = ""

    @property
    def decodable(self) -> bool:
        """True if ``read_messages`` can deserialise this topic."""
        return self.type_source != "none"

    @property
    def lost(self) -> int:
        """Messages the metadata lists but the storage does not hold readable."""
        return max(0, self.message_count - self.read_count)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able mapping of the fields (and ``decodable``)."""
        return {
            "name": self.name,
            "msgtype": self.msgtype,
            "message_count": self.message_count,
            "read_count": self.read_count,
            "serialization_format": self.serialization_format,
            "offered_qos_profiles": [dict(x) for x in self.offered_qos_profiles],
            "type_source": self.type_source,
            "type_description_hash": self.type_description_hash,
            "decodable": self.decodable,
        }


@dataclass(frozen=True)
class BagFile:
    """One storage file: ``metadata_message_count`` is None before metadata version 5."""

    name: str
    metadata_message_count: int | None
    read_count: int
    intact: bool

    def to_dict(self) -> dict[str, Any]:
        """JSON-able mapping of the fields."""
        return {
            "name": self.name,
            "metadata_message_count": self.metadata_message_count,
            "read_count": self.read_count,
            "intact": self.intact,
        }


@dataclass(frozen=True)
class BagInfo:
    """What a bag holds and what is wrong with it.

    ``message_count`` counts the messages actually readable,
    ``metadata_message_count`` what metadata.yaml says. ``start_ns``/``end_ns``
    are the first and last log times read [ns] (0 when nothing is readable),
    ``duration_s`` their difference [s]. ``compression_format``/``_mode`` are
    rosbag2's file or message compression ('' for none); ``chunk_compression``
    the MCAP chunk compressions found (e.g. ``('zstd',)``). ``problems`` lists
    data that is lost or unreadable; ``notes`` what was unusual but read
    correctly (QoS differing between metadata and channel, fallback types).
    """

    path: Path
    storage: str
    version: int
    compression_format: str
    compression_mode: str
    chunk_compression: tuple[str, ...]
    files: tuple[BagFile, ...]
    duration_s: float
    start_ns: int
    end_ns: int
    message_count: int
    metadata_message_count: int
    topics: tuple[BagTopic, ...]
    custom_data: dict[str, str]
    ros_distro: str
    problems: tuple[str, ...]
    notes: tuple[str, ...]

    @property
    def complete(self) -> bool:
        """True if every message the metadata lists is readable and no problem was found."""
        return not self.problems

    def topic(self, name: str) -> BagTopic:
        """The topic called ``name``; BagError naming the topics the bag has if there is none."""
        for topic in self.topics:
            if topic.name == name:
                return topic
        raise bag_error(self.path, f"no such topic; the bag has {_names(t.name for t in self.topics)}", topic=name)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able mapping of the fields."""
        return {
            "path": str(self.path),
            "storage": self.storage,
            "version": self.version,
            "compression_format": self.compression_format,
            "compression_mode": self.compression_mode,
            "chunk_compression": list(self.chunk_compression),
            "files": [x.to_dict() for x in self.files],
            "duration_s": self.duration_s,
            "start_ns": self.start_ns,
            "end_ns": self.end_ns,
            "message_count": self.message_count,
            "metadata_message_count": self.metadata_message_count,
            "topics": [x.to_dict() for x in self.topics],
            "custom_data": dict(self.custom_data),
            "ros_distro": self.ros_distro,
            "problems": list(self.problems),
            "notes": list(self.notes),
        }


class RawMessage(NamedTuple):
    """One serialised message: topic, type name, log time [ns], CDR bytes."""

    topic: str
    msgtype: str
    log_time_ns: int
    rawdata: bytes


@dataclass(frozen=True, slots=True)
class BagMessage:
    """One deserialised message; ``message`` is the rosbags dataclass of ``msgtype``."""

    topic: str
    msgtype: str
    log_time_ns: int
    message: Any


# --------------------------------------------------------------------------- metadata.yaml


@dataclass(frozen=True)
class _TopicMeta:
    name: str
    msgtype: str
    serialization_format: str
    offered_qos_profiles: tuple[dict[str, Any], ...]
    qos_problem: str
    type_description_hash: str
    message_count: int


@dataclass(frozen=True)
class _Metadata:
    version: int
    storage: str
    relative_file_paths: tuple[str, ...]
    file_counts: dict[str, int]
    message_count: int
    start_ns: int
    duration_ns: int
    compression_format: str
    compression_mode: str
    topics: tuple[_TopicMeta, ...]
    custom_data: dict[str, str]
    ros_distro: str


def _one_line(exc: BaseException, limit: int = 240) -> str:
    """The exception's text on one line (YAML and rosbags messages span several)."""
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _names(names: Iterable[str]) -> str:
    listed = ", ".join(repr(x) for x in names)
    return listed or "no topics"


def _field(bag: Path, data: Mapping[str, Any], key: str, kind: type[T], where: str = "", default: T | None = None) -> T:
    """``data[key]`` checked to be a ``kind``; BagError naming the key if it is missing or of another type."""
    value = data.get(key)
    if value is None:
        if default is not None:
            return default
        raise bag_error(bag, f"metadata.yaml: {where}{key} is missing")
    if not isinstance(value, kind) or (kind is int and isinstance(value, bool)):
        got = f"{type(value).__name__} {value!r}"[:80]
        raise bag_error(bag, f"metadata.yaml: {where}{key} must be a {kind.__name__}, not {got}")
    return value


def _nested_int(data: Mapping[str, Any], key: str, inner: str) -> int:
    value = data.get(key)
    number = value.get(inner) if isinstance(value, dict) else None
    return number if isinstance(number, int) else 0


def _qos_profiles(raw: object) -> tuple[tuple[dict[str, Any], ...], str]:
    """The offered QoS profiles as given (a YAML string before v9, a list from v9) and a problem or ''."""
    if raw is None or raw == "":
        return (), ""
    if isinstance(raw, str):
        try:
            raw = safe_yaml(raw)
        except (yaml.YAMLError, ValueError, RecursionError) as exc:
            return (), f"its offered_qos_profiles are not YAML ({_one_line(exc)})"
        if raw is None:
            return (), ""
    if isinstance(raw, list) and all(isinstance(x, dict) for x in raw):
        return tuple(dict(x) for x in raw), ""
    return (), "its offered_qos_profiles are not a list of QoS mappings"


def _parse_topic(bag: Path, index: int, entry: object) -> _TopicMeta:
    where = f"topics_with_message_count[{index}]."
    if not isinstance(entry, dict):
        raise bag_error(bag, f"metadata.yaml: {where[:-1]} must be a mapping")
    meta = _field(bag, entry, "topic_metadata", dict, where)
    inner = where + "topic_metadata."
    qos, qos_problem = _qos_profiles(meta.get("offered_qos_profiles"))
    return _TopicMeta(
        name=_field(bag, meta, "name", str, inner),
        msgtype=_field(bag, meta, "type", str, inner),
        serialization_format=_field(bag, meta, "serialization_format", str, inner, default="cdr"),
        offered_qos_profiles=qos,
        qos_problem=qos_problem,
        type_description_hash=str(meta.get("type_description_hash") or ""),
        message_count=_field(bag, entry, "message_count", int, where),
    )


def _compression(bag: Path, info: Mapping[str, Any]) -> tuple[str, str]:
    mode = str(info.get("compression_mode") or "").lower()
    mode = "" if mode == "none" else mode
    fmt = str(info.get("compression_format") or "").lower() if mode else ""
    if mode not in ("", "file", "message"):
        raise bag_error(bag, f"metadata.yaml: compression_mode {mode!r} is not supported (file, message or none)")
    if mode and fmt != "zstd":
        raise bag_error(bag, f"metadata.yaml: compression_format {fmt!r} is not supported (only zstd)")
    return fmt, mode


def _file_counts(info: Mapping[str, Any]) -> dict[str, int]:
    counts: dict[str, int] = {}
    for entry in info.get("files") or ():
        if (
            isinstance(entry, dict)
            and isinstance(entry.get("path"), str)
            and isinstance(entry.get("message_count"), int)
        ):
            counts[PurePath(entry["path"]).name] = entry["message_count"]
    return counts


def _parse_metadata(bag: Path, info: Mapping[str, Any]) -> _Metadata:
    version = _field(bag, info, "version", int)
    if not 1 <= version <= MAX_METADATA_VERSION:
        raise bag_error(bag, f"metadata.yaml: version {version} is not supported (rosbag2 versions 1-9)")
    storage = _field(bag, info, "storage_identifier", str)
    if storage not in STORAGES:
        raise bag_error(bag, f"metadata.yaml: storage_identifier {storage!r} is not supported (mcap or sqlite3)")
    paths = _field(bag, info, "relative_file_paths", list)
    if not paths or not all(isinstance(x, str) and x for x in paths):
        raise bag_error(bag, "metadata.yaml: relative_file_paths must be a non-empty list of file names")
    names = [PurePath(x).name for x in paths]  # the files are read from the bag directory by name
    twice = sorted({x for x in names if names.count(x) > 1})
    if twice:
        raise bag_error(bag, f"metadata.yaml: relative_file_paths lists {_names(twice)} more than once")
    topics = tuple(
        _parse_topic(bag, i, x) for i, x in enumerate(_field(bag, info, "topics_with_message_count", list, default=[]))
    )
    fmt, mode = _compression(bag, info)
    custom = info.get("custom_data")
    return _Metadata(
        version=version,
        storage=storage,
        relative_file_paths=tuple(paths),
        file_counts=_file_counts(info),
        message_count=_field(bag, info, "message_count", int, default=sum(x.message_count for x in topics)),
        start_ns=_nested_int(info, "starting_time", "nanoseconds_since_epoch"),
        duration_ns=_nested_int(info, "duration", "nanoseconds"),
        compression_format=fmt,
        compression_mode=mode,
        topics=topics,
        custom_data={str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {},
        ros_distro=str(info.get("ros_distro") or ""),
    )


def _read_metadata(bag: Path) -> _Metadata:
    """Parse ``bag/metadata.yaml`` (``safe_yaml``); BagError if it is not rosbag2 metadata."""
    try:
        text = (bag / "metadata.yaml").read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise bag_error(bag, f"metadata.yaml cannot be read ({_one_line(exc)})") from exc
    try:
        doc = safe_yaml(text)
    except (yaml.YAMLError, ValueError, RecursionError) as exc:  # bad dates raise ValueError, deep nesting recurses
        raise bag_error(bag, f"metadata.yaml is not valid YAML ({_one_line(exc)})") from exc
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise bag_error(bag, "metadata.yaml is not rosbag2 metadata (no rosbag2_bagfile_information mapping)")
    return _parse_metadata(bag, info)


def _bag_dir(path: str | os.PathLike[str]) -> Path:
    """The bag directory of ``path`` (a bag directory or its metadata.yaml); BagError if it is not a bag."""
    bag = Path(path)
    if not bag.exists():
        raise bag_error(bag, "does not exist")
    if bag.is_file():
        if bag.name == "metadata.yaml":
            return bag.parent
        hint = "; pass the directory that holds it and its metadata.yaml" if bag.suffix in (".mcap", ".db3") else ""
        raise bag_error(bag, f"is a file, not a rosbag2 bag directory (metadata.yaml + storage files){hint}")
    if (bag / "metadata.yaml").is_file():
        return bag
    try:
        entries = sorted(x.name for x in bag.iterdir())
    except OSError as exc:
        raise bag_error(bag, f"cannot be listed ({_one_line(exc)})") from exc
    storage = [x for x in entries if x.endswith((".mcap", ".db3", ".zstd"))]
    if storage:
        hint = f"; it holds {', '.join(storage)} (`ros2 bag reindex` rebuilds the metadata)"
    else:
        hint = "; the directory is empty" if not entries else ""
    raise bag_error(bag, f"has no metadata.yaml, so it is not a rosbag2 bag{hint}")


# --------------------------------------------------------------------------- storage files


@dataclass(frozen=True)
class _Channel:
    """A storage file's own record of a topic (an MCAP channel or an SQLite topics row)."""

    topic: str
    msgtype: str
    msgdef_format: MessageDefinitionFormat
    msgdef: str
    serialization_format: str
    qos: tuple[Qos, ...] | None


def _normalized_qos(profiles: Sequence[Mapping[str, Any]]) -> tuple[Qos, ...] | None:
    """rosbags' normalised QoS (ints and names alike), None if the profiles are incomplete."""
    try:
        return tuple(parse_qos(cast("list[QosDict]", [dict(x) for x in profiles])))
    except (KeyError, TypeError, ValueError, AttributeError, ReaderError):
        return None


def _channel_from_connection(conn: Connection) -> _Channel:
    ext = conn.ext
    fmt = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else "cdr"
    qos = tuple(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else None
    return _Channel(conn.topic, conn.msgtype, conn.msgdef.format, conn.msgdef.data, fmt, qos)


def _channel_from_mcap(channel: McapChannel, schema: Schema | None) -> _Channel:
    qos: tuple[Qos, ...] | None = None
    profiles, problem = _qos_profiles(channel.metadata.get("offered_qos_profiles"))
    if not problem:
        qos = _normalized_qos(profiles)
    if schema is None:
        return _Channel(channel.topic, "", MessageDefinitionFormat.NONE, "", channel.message_encoding, qos)
    fmt = _MSGDEF_FORMATS.get(schema.encoding, MessageDefinitionFormat.NONE)
    text = schema.data.decode("utf-8", errors="replace")
    return _Channel(channel.topic, schema.name, fmt, text, channel.message_encoding, qos)


class _Storage:
    """One storage file of a bag: its channels, readable messages per channel, and what is wrong with it.

    ``damage`` says why the file is not intact (found on opening), ``failure``
    why a read of it stopped early. This base class is a file that cannot be
    read at all; the subclasses read one.
    """

    def __init__(self, name: str, damage: str = "") -> None:
        self.name = name
        self.channels: dict[int, _Channel] = {}
        self.counts: dict[int, int] = {}
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.chunk_compression: set[str] = set()
        self.damage = damage
        self.failure = ""
        self.read_before_failure = 0

    @property
    def message_count(self) -> int:
        """Readable messages (from the file's index, or counted by a scan)."""
        return sum(self.counts.values())

    def messages(self, ids: frozenset[int]) -> Iterator[tuple[int, int, bytes]]:
        """(channel id, log time [ns], raw data) of the channels ``ids``, in log-time order."""
        return iter(())

    def close(self) -> None:
        """Release the file."""


class _RosbagsStorage(_Storage):
    """A storage file rosbags' per-file reader opened (its channels, not the metadata's topics)."""

    def __init__(self, name: str, reader: Reader) -> None:
        super().__init__(name)
        self._reader = reader
        self._connections = {x.id: x for x in reader.connections}
        for conn in reader.connections:
            self.channels[conn.id] = _channel_from_connection(conn)
            self.counts[conn.id] = conn.msgcount
        if reader.message_count:
            self.start_ns, self.end_ns = reader.start_time, reader.end_time - 1
        self.chunk_compression = {str(x.compression) for x in getattr(reader.storage, "chunks", ())}

    def messages(self, ids: frozenset[int]) -> Iterator[tuple[int, int, bytes]]:
        """(channel id, log time [ns], raw data) of the channels ``ids``, in log-time order."""
        wanted = [conn for cid, conn in self._connections.items() if cid in ids]
        if not wanted:  # rosbags reads every connection when given none
            return
        for conn, timestamp, data in self._reader.messages(wanted):
            yield conn.id, timestamp, bytes(data)

    def close(self) -> None:
        """Release the file."""
        if self._reader.is_open:
            self._reader.close()


def _chunk_records(chunk: Chunk) -> list[Schema | McapChannel | Message]:
    """A chunk's schema and channel records, then its messages in log-time order."""
    inner = breakup_chunk(chunk, validate_crc=True)
    messages = sorted((x for x in inner if isinstance(x, Message)), key=operator.attrgetter("log_time"))
    return [x for x in inner if isinstance(x, (Schema, McapChannel))] + messages


def _describe_damage(exc: Exception, *, at_end: bool) -> str:
    if isinstance(exc, InvalidMagic):
        return "it is not an MCAP file (bad magic)"
    if at_end or isinstance(exc, EndOfFile):
        return "the file ends inside a record (truncated)"
    return _one_line(exc)


def _mcap_records(path: Path, errors: list[str], compressions: set[str]) -> Iterator[Schema | McapChannel | Message]:
    """Schema, channel and message records of an MCAP file in file order, up to the first damage.

    The damage, if any, is appended to ``errors``; the chunk compressions seen to ``compressions``.
    """
    try:
        stream = path.open("rb")
    except OSError as exc:
        errors.append(f"it cannot be opened ({_one_line(exc)})")
        return
    with stream:
        size = os.fstat(stream.fileno()).st_size
        records = StreamReader(stream, emit_chunks=True).records
        while True:
            try:
                record = next(records, None)
                if isinstance(record, Header) and record.profile != "ros2":
                    errors.append(f"its MCAP profile is {record.profile!r}, not 'ros2'")
                    return
                if isinstance(record, Chunk):
                    compressions.add(record.compression)
                    contents: list[Schema | McapChannel | Message] = _chunk_records(record)
                else:
                    contents = [record] if isinstance(record, (Schema, McapChannel, Message)) else []
            except Exception as exc:  # damaged bytes surface as any of several exception types
                errors.append(_describe_damage(exc, at_end=stream.tell() >= size))
                return
            if record is None:
                return
            yield from contents


class _RecoveredMcap(_Storage):
    """An MCAP file rosbags cannot open (no footer or summary, damage): its records up to the damage."""

    def __init__(self, name: str, path: Path, reason: str) -> None:
        super().__init__(name)
        self._path = path
        errors: list[str] = []
        schemas: dict[int, Schema] = {}
        counts: dict[int, int] = {}
        for record in _mcap_records(path, errors, self.chunk_compression):
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, McapChannel):
                self.channels[record.id] = _channel_from_mcap(record, schemas.get(record.schema_id))
            else:
                counts[record.channel_id] = counts.get(record.channel_id, 0) + 1
                self.start_ns = min(record.log_time, self.start_ns if self.start_ns is not None else record.log_time)
                self.end_ns = max(record.log_time, self.end_ns if self.end_ns is not None else record.log_time)
        self.counts = {cid: counts.get(cid, 0) for cid in self.channels}
        end = f"read on up to the damage: {errors[0]}" if errors else "read on to its end"
        self.damage = f"rosbags cannot open it ({reason}); {end}"

    def messages(self, ids: frozenset[int]) -> Iterator[tuple[int, int, bytes]]:
        """(channel id, log time [ns], raw data) of the channels ``ids``, chunk by chunk."""
        for record in _mcap_records(self._path, [], set()):
            if isinstance(record, Message) and record.channel_id in ids and record.channel_id in self.channels:
                yield record.channel_id, record.log_time, record.data


def _decompress_file(src: Path, stack: ExitStack) -> tuple[Path, str]:
    """Decompress a file-compressed storage file into a temporary directory; a problem text or ''."""
    tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="ur5e_bag_")))
    dst = tmp / (src.stem if src.suffix == ".zstd" else src.name)
    try:
        with src.open("rb") as raw, zstd.open(raw, "rb") as infile, dst.open("wb") as out:
            shutil.copyfileobj(infile, out)
    except (zstd.ZstdError, EOFError, OSError) as exc:
        return dst, f"its zstd file compression is damaged ({_one_line(exc)})"
    return dst, ""


def _open_storage(bag: Path, meta: _Metadata, relative: str, stack: ExitStack) -> _Storage:
    """Open one storage file with rosbags, or recover what it can of a damaged MCAP file."""
    path = bag / PurePath(relative).name  # before v4 the paths include the bag directory's name
    if not path.is_file():
        return _Storage(path.name, damage="it is listed in metadata.yaml but missing")
    zstd_problem = ""
    if meta.compression_mode == "file":
        path, zstd_problem = _decompress_file(path, stack)
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises ReaderError, TypeError, struct.error... on bad bytes
        reason = "; ".join(x for x in (zstd_problem, _one_line(exc)) if x)
        if meta.storage == "mcap":
            return _RecoveredMcap(PurePath(relative).name, path, reason)
        return _Storage(PurePath(relative).name, damage=f"rosbags cannot open it ({reason})")
    storage = _RosbagsStorage(PurePath(relative).name, reader)
    stack.callback(storage.close)
    storage.damage = zstd_problem
    return storage


# --------------------------------------------------------------------------- message types


@dataclass(frozen=True)
class _Resolution:
    """Where a message type's deserialiser comes from; ``problem``/``note`` are '' when there is none."""

    store: Typestore | None
    source: TypeSource
    problem: str = ""
    note: str = ""


def _parse_definition(channel: _Channel) -> Typesdict:
    """The types of an embedded definition (the type and what it uses), as AnyReader parses them."""
    if channel.msgdef_format == MessageDefinitionFormat.MSG:
        return get_types_from_msg(channel.msgdef, channel.msgtype)
    typs: Typesdict = {}
    if channel.msgdef.startswith(f"{_IDL_SEPARATOR}IDL: "):
        for part in channel.msgdef.split(_IDL_SEPARATOR)[1:]:
            typs.update(get_types_from_idl(part.split("\n", 1)[1]))
    else:
        typs.update(get_types_from_idl(channel.msgdef))
    return typs


def _embedded_store(channel: _Channel) -> Typestore:
    store = get_typestore(Stores.EMPTY)
    store.register(_parse_definition(channel))
    store.get_msgdef(channel.msgtype)  # generate the deserialiser now: a missing dependency fails here
    return store


def _knows(store: Typestore, msgtype: str) -> bool:
    try:
        store.get_msgdef(msgtype)
    except Exception:  # a type unknown to the store, or one whose code cannot be generated
        return False
    return True


def _hash_problem(store: Typestore, msgtype: str, recorded: str, label: str) -> str:
    if not recorded.startswith("RIHS01_"):
        return ""
    try:
        have = store.hash_rihs01(msgtype)
    except Exception:  # hashing walks the same foreign definitions
        return ""
    if have == recorded:
        return ""
    return f"{label}'s {msgtype} ({have}) is not the recorded type ({recorded}); decoded values may be wrong"


def _resolve(channel: _Channel, recorded_hash: str, fallback: Typestore, label: str) -> _Resolution:
    """Deserialiser of a channel's type: its embedded definition, else the fallback typestore."""
    msgtype = channel.msgtype
    if channel.serialization_format != "cdr":
        return _Resolution(None, "none", f"serialization format {channel.serialization_format!r} is not cdr")
    embedded_error = ""
    if channel.msgdef_format != MessageDefinitionFormat.NONE and channel.msgdef.strip():
        try:
            return _Resolution(_embedded_store(channel), "embedded")
        except Exception as exc:  # rosbags' parser and code generator raise several types
            embedded_error = f"its embedded definition of {msgtype} cannot be parsed ({_one_line(exc, 160)})"
    if msgtype and _knows(fallback, msgtype):
        note = f"{embedded_error or 'the bag embeds no definition of ' + msgtype}; decoded with {label}'s"
        return _Resolution(fallback, "typestore", _hash_problem(fallback, msgtype, recorded_hash, label), note)
    reason = embedded_error or f"the bag embeds no definition of {msgtype or 'its (unnamed) type'}"
    return _Resolution(None, "none", f"cannot be decoded: {reason}, and {label} does not know {msgtype or 'it'}")


# --------------------------------------------------------------------------- an opened bag


@dataclass
class _TopicState:
    """A topic as the metadata and the storage files together describe it."""

    name: str
    meta: _TopicMeta | None
    channels: list[tuple[_Storage, int, _Channel]] = field(default_factory=list)

    @property
    def count(self) -> int:
        return sum(storage.counts.get(cid, 0) for storage, cid, _ in self.channels)

    @property
    def metadata_count(self) -> int:
        return self.meta.message_count if self.meta else 0

    @property
    def msgtype(self) -> str:
        """The type the storage holds (what the messages decode as), else the metadata's."""
        stored = [ch.msgtype for _, _, ch in self.channels if ch.msgtype]
        return stored[0] if stored else self.meta.msgtype if self.meta else ""

    @property
    def msgtypes(self) -> list[str]:
        return sorted({ch.msgtype for _, _, ch in self.channels} or {self.msgtype})


@dataclass(frozen=True)
class _Problem:
    """A problem (or note) and the topic it concerns (None: the whole bag or a file)."""

    topic: str | None
    text: str


class _OpenBag:
    """A bag opened for reading: its metadata, its storage files, its topics by name."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.meta = _read_metadata(path)
        self._stack = ExitStack()
        try:
            self.storages = [_open_storage(path, self.meta, x, self._stack) for x in self.meta.relative_file_paths]
        except BaseException:
            self._stack.close()
            raise
        self.topics = self._pair_topics()

    def close(self) -> None:
        """Close every storage file (idempotent)."""
        self._stack.close()

    def _pair_topics(self) -> dict[str, _TopicState]:
        """Pair the storage channels with the metadata's topics by topic name only (not type, not QoS)."""
        topics = {x.name: _TopicState(x.name, x) for x in self.meta.topics}
        for storage in self.storages:
            for cid, channel in storage.channels.items():
                topics.setdefault(channel.topic, _TopicState(channel.topic, None)).channels.append(
                    (storage, cid, channel)
                )
        return dict(sorted(topics.items()))

    def select(self, topics: str | Iterable[str] | None) -> list[str]:
        """The topic names asked for (all when None); BagError on unknown names."""
        if topics is None:
            return list(self.topics)
        wanted = list(dict.fromkeys([topics] if isinstance(topics, str) else topics))
        unknown = [x for x in wanted if x not in self.topics]
        if unknown:
            what = f"no such topic in the bag; it has {_names(self.topics)}"
            raise bag_error(self.path, what, topic=unknown[0] if len(unknown) == 1 else ", ".join(unknown))
        return wanted

    def resolve_types(self, typestore: Typestore | None) -> dict[str, _Resolution]:
        """Deserialiser of every message type in the storage files, keyed by type name."""
        label = "the given typestore" if typestore is not None else "the ROS 2 Jazzy typestore"
        fallback = typestore if typestore is not None else get_typestore(Stores.ROS2_JAZZY)
        resolved: dict[str, _Resolution] = {}
        for state in self.topics.values():
            recorded = state.meta.type_description_hash if state.meta else ""
            for _, _, channel in state.channels:
                if channel.msgtype not in resolved:
                    resolved[channel.msgtype] = _resolve(channel, recorded, fallback, label)
        return resolved

    def scan(self) -> None:
        """Replace every file's indexed counts by the messages actually readable, noting early stops."""
        for storage in self.storages:
            ids = frozenset(storage.channels)
            counts = dict.fromkeys(storage.channels, 0)
            first: int | None = None
            last: int | None = None
            for cid, timestamp, _ in self._guarded(storage, ids):
                counts[cid] += 1
                first = timestamp if first is None else min(first, timestamp)
                last = timestamp if last is None else max(last, timestamp)
            storage.counts, storage.start_ns, storage.end_ns = counts, first, last

    def _guarded(self, storage: _Storage, ids: frozenset[int]) -> Iterator[tuple[int, int, bytes]]:
        """The storage's messages, decompressed if need be; a damage met on the way ends the file's stream."""
        decompress = self.meta.compression_mode == "message"
        count = 0
        try:
            for cid, timestamp, data in storage.messages(ids):
                yield cid, timestamp, zstd.decompress(data) if decompress else data
                count += 1
        except Exception as exc:  # damaged data surfaces as ReaderError, ZstdError, struct.error...
            storage.failure = _one_line(exc)
            storage.read_before_failure = count

    def _storage_stream(self, storage: _Storage, names: set[str]) -> Iterator[RawMessage]:
        chosen = {cid: ch for cid, ch in storage.channels.items() if ch.topic in names}
        for cid, timestamp, data in self._guarded(storage, frozenset(chosen)):
            channel = chosen[cid]
            yield RawMessage(channel.topic, channel.msgtype, timestamp, data)

    def raw(self, names: Iterable[str]) -> Iterator[RawMessage]:
        """The messages of the topics ``names`` from every file, merged in log-time order."""
        wanted = set(names)
        streams = [
            self._storage_stream(x, wanted)
            for x in self.storages
            if any(c.topic in wanted for c in x.channels.values())
        ]
        if len(streams) == 1:
            return streams[0]
        return heapq.merge(*streams, key=operator.attrgetter("log_time_ns"))

    # ---------------------------------------------------------------- problems and notes

    def file_problems(self) -> list[_Problem]:
        """Missing, truncated, damaged files, and reads that stopped early."""
        problems = []
        for storage in self.storages:
            listed = self.meta.file_counts.get(storage.name)
            of = f" of the {listed} the metadata lists for it" if listed is not None else ""
            if storage.damage:
                readable = f"{storage.message_count} messages readable{of}"
                problems.append(_Problem(None, f"file {storage.name}: {storage.damage}; {readable}"))
            if storage.failure:
                read = f"{storage.read_before_failure} messages read{of}"
                problems.append(
                    _Problem(None, f"file {storage.name}: reading stopped early ({storage.failure}); {read}")
                )
        return problems

    def topic_problems(self) -> tuple[list[_Problem], list[_Problem]]:
        """Per topic: (problems, notes) of counts, types and QoS as the files hold them now."""
        problems: list[_Problem] = []
        notes: list[_Problem] = []
        for state in self.topics.values():
            problems += self._count_problems(state)
            notes += self._pairing_notes(state)
            if state.meta and state.channels and state.msgtypes != [state.meta.msgtype]:
                what = f"metadata.yaml says {state.meta.msgtype}, the storage holds {', '.join(state.msgtypes)}"
                problems.append(_Problem(state.name, f"topic {state.name!r}: {what}; read as stored"))
        return problems, notes

    @staticmethod
    def _count_problems(state: _TopicState) -> list[_Problem]:
        if state.count >= state.metadata_count:
            return []
        lost = state.metadata_count - state.count
        where = "" if state.channels else "; no storage file has a channel for it"
        text = f"topic {state.name!r}: {state.count} of {state.metadata_count} messages readable ({lost} lost){where}"
        return [_Problem(state.name, text)]

    def _pairing_notes(self, state: _TopicState) -> list[_Problem]:
        name = state.name
        notes = []
        if state.meta is None:
            notes.append(_Problem(name, f"topic {name!r}: in the storage files but not in metadata.yaml"))
        elif state.count > state.metadata_count:
            notes.append(
                _Problem(
                    name, f"topic {name!r}: {state.count} messages, the metadata lists only {state.metadata_count}"
                )
            )
        if state.meta and state.meta.qos_problem:
            notes.append(_Problem(name, f"topic {name!r}: {state.meta.qos_problem}"))
        if state.meta and not state.meta.qos_problem:
            given = _normalized_qos(state.meta.offered_qos_profiles)
            if any(ch.qos is not None and ch.qos != given for _, _, ch in state.channels):
                notes.append(
                    _Problem(
                        name,
                        f"topic {name!r}: the offered QoS in metadata.yaml differ from the storage channel's "
                        "(rosbags' AnyReader would pair nothing and yield no message); read by topic name",
                    )
                )
        return notes

    @staticmethod
    def type_problems(state: _TopicState, types: Mapping[str, _Resolution]) -> tuple[list[_Problem], list[_Problem]]:
        """(problems, notes) of the topic's message types."""
        problems: list[_Problem] = []
        notes: list[_Problem] = []
        for msgtype in {ch.msgtype for _, _, ch in state.channels}:
            res = types[msgtype]
            if res.problem:
                problems.append(_Problem(state.name, f"topic {state.name!r}: {res.problem}"))
            if res.note:
                notes.append(_Problem(state.name, f"topic {state.name!r}: {res.note}"))
        return problems, notes

    def decodable(self, state: _TopicState, types: Mapping[str, _Resolution]) -> bool:
        """True if every type the topic's channels carry has a deserialiser."""
        return all(types[ch.msgtype].store is not None for _, _, ch in state.channels)


# --------------------------------------------------------------------------- reading


class BagStream(Generic[T]):
    """The messages of one read in log-time order; it holds the bag's files open until exhausted or closed.

    Iterate it; use it as a context manager (or call ``close``) to stop early.
    ``topics`` are the topics being read; ``info`` describes the bag (index counts),
    so a reader needs no second open of it.
    """

    def __init__(
        self, bag: _OpenBag, topics: Sequence[str], items: Generator[T, None, None], info: BagInfo | None = None
    ) -> None:
        self.path = bag.path
        self.topics = tuple(topics)
        self.info = info
        self._bag = bag
        self._items = items

    def __iter__(self) -> BagStream[T]:
        return self

    def __next__(self) -> T:
        return next(self._items)

    def close(self) -> None:
        """Stop reading and close the bag's files."""
        self._items.close()
        self._bag.close()

    def __enter__(self) -> BagStream[T]:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _report(path: Path, problems: Sequence[_Problem], *, strict: bool) -> None:
    """Raise the problems as one BagError (strict) or warn each as a BagWarning."""
    if not problems:
        return
    if strict:
        raise bag_error(path, "; ".join(x.text for x in problems))
    for problem in problems:
        warnings.warn(f"{bag_location(path)}: {problem.text}", BagWarning, stacklevel=3)


def _check_before_reading(bag: _OpenBag, names: Sequence[str], *, explicit: bool, strict: bool) -> None:
    """Fail if nothing of ``names``, or of one asked-for topic, is readable; report the problems concerning them."""
    topic_problems, _ = bag.topic_problems()
    chosen = set(names)
    if explicit:
        for name in names:
            state = bag.topics[name]
            if state.metadata_count > 0 and state.count == 0:
                texts = "; ".join(x.text for x in bag.file_problems() + topic_problems if x.topic in (None, name))
                raise bag_error(
                    bag.path, f"none of its {state.metadata_count} messages is readable: {texts}", topic=name
                )
    problems = bag.file_problems() + [x for x in topic_problems if x.topic in chosen]
    listed = sum(bag.topics[x].metadata_count for x in names)
    if listed and not sum(bag.topics[x].count for x in names):
        raise bag_error(bag.path, f"none of the {listed} messages is readable: " + "; ".join(x.text for x in problems))
    _report(bag.path, problems, strict=strict)


def _finish(bag: _OpenBag, names: Sequence[str], items: Iterator[T], *, strict: bool) -> Generator[T, None, None]:
    """Yield ``items``, then report files whose reading stopped early; close the bag in any case.

    A read that stopped early before yielding anything of the messages the
    index promised for ``names`` raises BagError (it is not an empty read).
    """
    try:
        count = 0
        for item in items:
            count += 1
            yield item
        stopped = [x for x in bag.file_problems() if "reading stopped early" in x.text]
        indexed = sum(bag.topics[x].count for x in names)
        if stopped and indexed and not count:
            texts = "; ".join(x.text for x in stopped)
            raise bag_error(bag.path, f"none of the {indexed} indexed messages is readable: {texts}")
        _report(bag.path, stopped, strict=strict)
    finally:
        bag.close()


def _open(path: str | os.PathLike[str]) -> _OpenBag:
    return _OpenBag(_bag_dir(path))


def read_raw(
    path: str | os.PathLike[str], topics: str | Iterable[str] | None = None, *, strict: bool = False
) -> BagStream[RawMessage]:
    """Serialised messages (topic, msgtype, log time [ns], CDR bytes) of ``topics`` (None: all), in log-time order.

    The fast path: nothing is deserialised. Unknown topics raise BagError (listing
    the bag's topics) before anything is read; so does an asked-for topic of which
    nothing is readable, and a read that would yield nothing although the metadata
    lists messages. Other problems (a truncated file, counts below the
    metadata) are warned as BagWarning, or raised as BagError with ``strict``.
    """
    bag = _open(path)
    try:
        names = bag.select(topics)
        _check_before_reading(bag, names, explicit=topics is not None, strict=strict)
    except BaseException:
        bag.close()
        raise
    return BagStream(bag, names, _finish(bag, names, bag.raw(names), strict=strict))


def _decode(bag: _OpenBag, names: Sequence[str], types: Mapping[str, _Resolution]) -> Iterator[BagMessage]:
    for raw in bag.raw(names):
        store = types[raw.msgtype].store
        assert store is not None  # only decodable topics are selected
        try:
            message = store.deserialize_cdr(raw.rawdata, raw.msgtype)
        except Exception as exc:  # generated deserialisers raise SerdeError, IndexError... on bad data
            what = (
                f"the {raw.msgtype} message at log time {raw.log_time_ns} ns cannot be deserialised ({_one_line(exc)})"
            )
            raise bag_error(bag.path, what, topic=raw.topic) from exc
        yield BagMessage(raw.topic, raw.msgtype, raw.log_time_ns, message)


def _decodable_selection(
    bag: _OpenBag, topics: str | Iterable[str] | None, types: Mapping[str, _Resolution], *, strict: bool
) -> list[str]:
    """The asked-for topics (None: every decodable one, the others reported as skipped)."""
    names = bag.select(topics)
    problems: list[_Problem] = []
    chosen = []
    for name in names:
        state = bag.topics[name]
        type_problems, _ = bag.type_problems(state, types)
        if bag.decodable(state, types):
            problems += type_problems
            chosen.append(name)
        elif topics is not None:
            raise bag_error(bag.path, "; ".join(x.text.split(": ", 1)[1] for x in type_problems), topic=name)
        else:
            problems += [_Problem(name, f"{x.text}; skipped") for x in type_problems]
    if not chosen and names:
        raise bag_error(bag.path, "no topic can be decoded: " + "; ".join(x.text for x in problems))
    _report(bag.path, problems, strict=strict)
    return chosen


def read_messages(
    path: str | os.PathLike[str],
    topics: str | Iterable[str] | None = None,
    *,
    typestore: Typestore | None = None,
    strict: bool = False,
) -> BagStream[BagMessage]:
    """Deserialised messages of ``topics`` (None: every decodable topic), in log-time order.

    Types are decoded with the definitions embedded in the bag, else with
    ``typestore`` (default: rosbags' ROS 2 Jazzy store). An asked-for topic that
    cannot be decoded, is unknown, or has nothing readable raises BagError before
    anything is read; with ``topics=None`` undecodable topics are skipped with a
    BagWarning. Data problems are warned, or raised with ``strict``, as in ``read_raw``.
    """
    bag = _open(path)
    try:
        types = bag.resolve_types(typestore)
        names = _decodable_selection(bag, topics, types, strict=strict)
        _check_before_reading(bag, names, explicit=topics is not None, strict=strict)
    except BaseException:
        bag.close()
        raise
    return BagStream(bag, names, _finish(bag, names, _decode(bag, names, types), strict=strict), _info(bag, types))


def _info(bag: _OpenBag, types: Mapping[str, _Resolution]) -> BagInfo:
    problems, notes = bag.topic_problems()
    topics = []
    for state in bag.topics.values():
        type_problems, type_notes = bag.type_problems(state, types)
        problems += type_problems
        notes += type_notes
        source: TypeSource = "none"
        if state.channels and bag.decodable(state, types):
            source = (
                "typestore"
                if any(types[ch.msgtype].source == "typestore" for _, _, ch in state.channels)
                else "embedded"
            )
        meta = state.meta
        topics.append(
            BagTopic(
                name=state.name,
                msgtype=state.msgtype,
                message_count=state.metadata_count,
                read_count=state.count,
                serialization_format=meta.serialization_format if meta else state.channels[0][2].serialization_format,
                offered_qos_profiles=meta.offered_qos_profiles if meta else (),
                type_source=source,
                type_description_hash=meta.type_description_hash if meta else "",
            )
        )
    starts = [x.start_ns for x in bag.storages if x.start_ns is not None]
    ends = [x.end_ns for x in bag.storages if x.end_ns is not None]
    start, end = (min(starts), max(ends)) if starts and ends else (0, 0)
    if starts and ends and not bag.meta.start_ns <= start <= end <= bag.meta.start_ns + bag.meta.duration_ns:
        meta_span = f"{bag.meta.start_ns}..{bag.meta.start_ns + bag.meta.duration_ns} ns"
        notes.append(_Problem(None, f"the messages span {start}..{end} ns, the metadata says {meta_span}"))
    return BagInfo(
        path=bag.path,
        storage=bag.meta.storage,
        version=bag.meta.version,
        compression_format=bag.meta.compression_format,
        compression_mode=bag.meta.compression_mode,
        chunk_compression=tuple(sorted({c for x in bag.storages for c in x.chunk_compression if c})),
        files=tuple(
            BagFile(x.name, bag.meta.file_counts.get(x.name), x.message_count, not (x.damage or x.failure))
            for x in bag.storages
        ),
        duration_s=(end - start) * 1e-9,
        start_ns=start,
        end_ns=end,
        message_count=sum(x.count for x in bag.topics.values()),
        metadata_message_count=bag.meta.message_count,
        topics=tuple(topics),
        custom_data=dict(bag.meta.custom_data),
        ros_distro=bag.meta.ros_distro,
        problems=tuple(x.text for x in bag.file_problems() + problems),
        notes=tuple(x.text for x in notes),
    )


def open_bag(path: str | os.PathLike[str], *, typestore: Typestore | None = None, scan: bool = True) -> BagInfo:
    """Describe the rosbag2 bag at ``path`` (its directory, or its metadata.yaml).

    With ``scan`` (default) every message is read (not deserialised) to count what
    is actually readable; without, the counts come from the files' indexes.
    ``typestore`` is the fallback for types the bag embeds no usable definition
    of (default: ROS 2 Jazzy). BagError if ``path`` is not a rosbag2 bag; a
    damaged bag is described, with what is lost in ``problems``.
    """
    with closing(_open(path)) as bag:
        if scan:
            bag.scan()
        return _info(bag, bag.resolve_types(typestore))
