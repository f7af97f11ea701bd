"""Write rosbag2 bags (MCAP storage) without rosbag2: ``<name>_0.mcap`` plus ``metadata.yaml``.

The layout follows what rosbag2's MCAP storage plugin writes for ROS 2 Jazzy:

- the MCAP header has the ``ros2`` profile; one ``ros2msg`` schema per message type
  (the full text of :mod:`handoff_core.bag.message_definitions`), one ``cdr`` channel
  per topic whose metadata holds ``offered_qos_profiles`` (a YAML list of QoS profiles)
  and ``topic_type_hash`` (the ``RIHS01_`` hash); messages carry log (receive) time,
  publish (send) time and a per-channel sequence number;
- a ``rosbag2`` metadata record (``serialized_metadata``, ``ROS_DISTRO``) at open and
  another, complete one at close, then the summary section (schemas, channels,
  statistics, chunk and metadata indexes) and the footer;
- ``metadata.yaml`` version 9 (``rosbag2_bagfile_information``).

Crash safety: chunks are small and are also closed after ``flush_period`` seconds, and
every closed chunk goes straight to the file; ``metadata.yaml`` is written at open and
rewritten (atomically) every ``metadata_period`` seconds with the counts of the messages
that are on disk. A writer killed with SIGKILL leaves a file that is complete up to its
last chunk (read it with :func:`handoff_core.bag.reader.read_bag`, or run
``ros2 bag reindex``), and a ``metadata.yaml`` that describes those chunks.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml
from mcap.writer import CompressionType
from mcap.writer import Writer as McapWriter

from handoff_core.bag.message_definitions import (
    MessageDefinitionError,
    resolver_for,
)
from handoff_core.bag.yaml_text import MetadataText, dump_yaml
from handoff_core.errors import HandoffError

LOG = logging.getLogger(__name__)

METADATA_VERSION = 9
"""rosbag2 metadata version written (ROS 2 Jazzy)."""
STORAGE_IDENTIFIER = "mcap"
SERIALIZATION_FORMAT = "cdr"
SCHEMA_ENCODING = "ros2msg"
PROFILE = "ros2"
LIBRARY = "handoff_core.bag"
DEFAULT_ROS_DISTRO = "jazzy"
"""Written to the metadata when the caller names no distribution."""

INFINITE_NS = (1 << 63) - 1
"""RMW_DURATION_INFINITE in nanoseconds; written as ``sec: 9223372036, nsec: 854775807``."""

HISTORY_NAMES = {0: "system_default", 1: "keep_last", 2: "keep_all", 3: "unknown"}
RELIABILITY_NAMES = {
    0: "system_default",
    1: "reliable",
    2: "best_effort",
    3: "unknown",
    4: "best_available",
}
DURABILITY_NAMES = {
    0: "system_default",
    1: "transient_local",
    2: "volatile",
    3: "unknown",
    4: "best_available",
}
LIVELINESS_NAMES = {
    0: "system_default",
    1: "automatic",
    2: "manual_by_node",
    3: "manual_by_topic",
    4: "unknown",
    5: "best_available",
}
_POLICIES = {
    "history": HISTORY_NAMES,
    "reliability": RELIABILITY_NAMES,
    "durability": DURABILITY_NAMES,
    "liveliness": LIVELINESS_NAMES,
}
_DURATIONS = ("deadline", "lifespan", "liveliness_lease_duration")


class BagError(HandoffError):
    """The bag cannot be written or read as asked (bad path, closed writer, bad file)."""


# -- QoS profiles (the rosbag2 version-9 YAML form) ---------------------------------------------


def _duration(value: Any) -> dict[str, int]:
    """A ``{sec, nsec}`` mapping from nanoseconds, a ``{sec, nsec}`` mapping or None (infinite)."""
    if value is None:
        value = INFINITE_NS
    if isinstance(value, Mapping):
        return {"sec": int(value.get("sec", 0)), "nsec": int(value.get("nsec", 0))}
    ns = int(value)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _policy(kind: str, value: int | str) -> str:
    """The rosbag2 name of a policy given as an rmw enum value or a name."""
    names = _POLICIES[kind]
    if isinstance(value, int) and not isinstance(value, bool):
        return names.get(value, "unknown")
    text = str(value).strip().lower()
    if text.isdigit():
        return names.get(int(text), "unknown")
    return text if text in names.values() else "unknown"


def qos_profile(
    *,
    history: int | str = "unknown",
    depth: int = 0,
    reliability: int | str = "reliable",
    durability: int | str = "volatile",
    deadline: Any = None,
    lifespan: Any = None,
    liveliness: int | str = "automatic",
    liveliness_lease_duration: Any = None,
    avoid_ros_namespace_conventions: bool = False,
) -> dict[str, Any]:
    """One offered QoS profile as rosbag2 stores it (policy names, ``{sec, nsec}`` durations).

    Policies are rmw enum values or their names (``"transient_local"``); durations are
    nanoseconds, ``{sec, nsec}`` mappings or None for infinite. The defaults are what a
    publisher's endpoint info reports for a default publisher (history unknown, depth 0).
    """
    return {
        "history": _policy("history", history),
        "depth": int(depth),
        "reliability": _policy("reliability", reliability),
        "durability": _policy("durability", durability),
        "deadline": _duration(deadline),
        "lifespan": _duration(lifespan),
        "liveliness": _policy("liveliness", liveliness),
        "liveliness_lease_duration": _duration(liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(avoid_ros_namespace_conventions),
    }


def normalize_qos_profiles(value: str | Iterable[Mapping[str, Any]] | None) -> list[dict[str, Any]]:
    """Profiles from YAML text (either the integer or the named form) or from mappings.

    Raises:
        BagError: the text is not YAML, or not a list of mappings.
    """
    if value is None:
        return []
    if isinstance(value, str):
        if not value.strip():
            return []
        try:
            value = yaml.safe_load(value)
        except yaml.YAMLError as exc:
            raise BagError(f"offered_qos_profiles is not valid YAML: {exc}") from exc
        if value is None:
            return []
    if isinstance(value, Mapping) or not isinstance(value, Iterable):
        raise BagError("offered_qos_profiles must be a list of QoS profile mappings")
    profiles = []
    for item in value:
        if not isinstance(item, Mapping):
            raise BagError("offered_qos_profiles must be a list of QoS profile mappings")
        known = {k: item[k] for k in item if k in _POLICIES or k in _DURATIONS}
        profiles.append(
            qos_profile(
                depth=int(item.get("depth", 0)),
                avoid_ros_namespace_conventions=bool(
                    item.get("avoid_ros_namespace_conventions", False)
                ),
                **known,
            )
        )
    return profiles


def qos_profiles_to_yaml(profiles: Iterable[Mapping[str, Any]]) -> str:
    """The ``offered_qos_profiles`` string of an MCAP channel (``[]`` for no profile)."""
    normalized = normalize_qos_profiles(list(profiles))
    return dump_yaml(normalized).rstrip("\n") if normalized else "[]"


# -- the writer ---------------------------------------------------------------------------------


@dataclass
class _Topic:
    name: str
    msg_type: str
    qos_profiles: list[dict[str, Any]]
    type_hash: str
    channel_id: int
    message_count: int = 0
    committed_count: int = 0
    sequence: int = 0


@dataclass
class _Span:
    """Message count and log-time range of a set of messages."""

    count: int = 0
    start: int = 0
    end: int = 0

    def add(self, log_time_ns: int) -> None:
        if self.count == 0:
            self.start = self.end = log_time_ns
        else:
            self.start = min(self.start, log_time_ns)
            self.end = max(self.end, log_time_ns)
        self.count += 1


@dataclass
class BagSummary:
    """What a closed (or running) writer has written, for logs and reports."""

    path: Path
    mcap_path: Path
    message_count: int
    topic_message_counts: dict[str, int] = field(default_factory=dict)


def _compression(name: str) -> CompressionType:
    table = {
        "": CompressionType.NONE,
        "none": CompressionType.NONE,
        "zstd": CompressionType.ZSTD,
        "lz4": CompressionType.LZ4,
    }
    try:
        return table[name.lower()]
    except KeyError:
        raise BagError(f"unknown chunk compression {name!r}; use 'zstd', 'lz4' or 'none'") from None


class BagWriter:
    """A rosbag2 bag directory being written; thread-safe.

    Example::

        with BagWriter("bags/run1") as bag:
            bag.add_topic("/chatter", "std_msgs/msg/String", qos_profiles_to_yaml([qos_profile()]))
            bag.write("/chatter", "std_msgs/msg/String", cdr, log_time_ns, publish_time_ns)
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        *,
        chunk_size: int = 64 * 1024,
        flush_period: float = 0.5,
        metadata_period: float = 1.0,
        compression: str = "zstd",
        prefixes: Sequence[str | os.PathLike[str]] | None = None,
        ros_distro: str | None = None,
    ) -> None:
        """Create the bag directory ``path`` (it must not exist or be empty) and open the file.

        Args:
            path: bag directory; the file is ``<path>/<basename>_0.mcap``.
            chunk_size: uncompressed bytes after which a chunk is closed and written.
            flush_period: seconds after which a chunk holding messages is closed anyway.
            metadata_period: seconds between rewrites of ``metadata.yaml`` while recording.
            compression: chunk compression, ``"zstd"`` (rosbag2's default), ``"lz4"`` or
                ``"none"``.
            prefixes: install prefixes searched for message definitions, then
                ``sys.prefix`` (a ROS process passes its ``AMENT_PREFIX_PATH`` prefixes).
            ros_distro: written to metadata (default: ``"jazzy"``).

        Raises:
            BagError: the directory exists and is not empty, or an argument is invalid.
        """
        if chunk_size <= 0 or flush_period <= 0 or metadata_period <= 0:
            raise BagError("chunk_size, flush_period and metadata_period must be positive")
        self.path = Path(path)
        if self.path.exists() and (not self.path.is_dir() or any(self.path.iterdir())):
            raise BagError(f"bag directory {self.path} already exists and is not empty")
        self.path.mkdir(parents=True, exist_ok=True)
        self.mcap_path = self.path / f"{self.path.resolve().name}_0.mcap"
        self.chunk_size = int(chunk_size)
        self.flush_period = float(flush_period)
        self.metadata_period = float(metadata_period)
        self.ros_distro = ros_distro or DEFAULT_ROS_DISTRO
        self._resolver = resolver_for(prefixes)
        self._lock = threading.RLock()
        self._topics: dict[str, _Topic] = {}
        self._schemas: dict[str, int] = {}
        self._all = _Span()
        self._committed = _Span()
        self._pending: list[tuple[str, int]] = []  # (topic, log_time) not yet on disk
        self._pending_bytes = 0
        self._pending_since = 0.0
        self._metadata_dirty = True
        self._metadata_text = MetadataText()  # metadata.yaml, each topic's part dumped once
        self._closed = False

        self._file = open(self.mcap_path, "wb")  # noqa: SIM115 - closed in close()
        self._mcap = McapWriter(
            self._file,
            chunk_size=1 << 62,  # chunks are closed by this class, never by the library
            compression=_compression(compression),
        )
        self._mcap.start(profile=PROFILE, library=LIBRARY)
        # Also at open, so that a bag cut short still says which metadata version
        # (policy names, not numbers) its channels' offered_qos_profiles use.
        self._write_metadata_record(final=False)
        self._file.flush()
        self._write_metadata_file(final=False)
        self._stop = threading.Event()
        self._thread = threading.Thread(
            target=self._background, name=f"bag-writer:{self.path.name}", daemon=True
        )
        self._thread.start()

    # -- public API -----------------------------------------------------------------------
    def add_topic(
        self,
        topic: str,
        msg_type: str,
        qos_profiles_yaml: str | Iterable[Mapping[str, Any]] = "",
        *,
        type_description_hash: str | None = None,
    ) -> None:
        """Declare a topic (idempotent for the same type) with its publishers' offered QoS.

        Args:
            topic: topic name, e.g. ``/chatter``.
            msg_type: ``pkg/msg/Type`` (``pkg/srv/Name_Event`` for service events).
            qos_profiles_yaml: offered QoS profiles, YAML text or a list of mappings
                (see :func:`qos_profile`); stored in the channel and in ``metadata.yaml``.
            type_description_hash: ``RIHS01_`` hash; looked up in the installed type
                description when not given.

        Raises:
            BagError: the writer is closed, or the topic was added with another type.
        """
        profiles = normalize_qos_profiles(qos_profiles_yaml)
        with self._lock:
            self._check_open()
            existing = self._topics.get(topic)
            if existing is not None:
                if existing.msg_type != msg_type:
                    raise BagError(
                        f"topic {topic} is recorded as {existing.msg_type}, not {msg_type}"
                    )
                return
            type_hash = type_description_hash
            if type_hash is None:
                type_hash = self._type_hash(msg_type)
            schema_id = self._schema_id(msg_type)
            channel_id = self._mcap.register_channel(
                topic=topic,
                message_encoding=SERIALIZATION_FORMAT,
                schema_id=schema_id,
                metadata={
                    "offered_qos_profiles": qos_profiles_to_yaml(profiles),
                    "topic_type_hash": type_hash,
                },
            )
            self._topics[topic] = _Topic(topic, msg_type, profiles, type_hash, channel_id)
            self._metadata_dirty = True

    def write(
        self,
        topic: str,
        msg_type: str,
        cdr_bytes: bytes,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialized message; the topic is added (no QoS) if it is new.

        Args:
            topic: topic name.
            msg_type: its type, ``pkg/msg/Type``.
            cdr_bytes: the CDR-serialized message (with its 4-byte encapsulation header).
            log_time_ns: receive time, nanoseconds since the epoch.
            publish_time_ns: send time; ``log_time_ns`` when not known.

        Raises:
            BagError: the writer is closed, or the topic has another type.
        """
        if topic not in self._topics:
            self.add_topic(topic, msg_type)
        data = bytes(cdr_bytes)
        log_time = int(log_time_ns)
        publish_time = log_time if publish_time_ns is None else int(publish_time_ns)
        with self._lock:
            self._check_open()
            info = self._topics[topic]
            if info.msg_type != msg_type:
                raise BagError(f"topic {topic} is recorded as {info.msg_type}, not {msg_type}")
            info.sequence += 1
            self._mcap.add_message(
                channel_id=info.channel_id,
                log_time=log_time,
                data=data,
                publish_time=publish_time,
                sequence=info.sequence & 0xFFFFFFFF,
            )
            info.message_count += 1
            self._all.add(log_time)
            if not self._pending:
                self._pending_since = time.monotonic()
            self._pending.append((topic, log_time))
            self._pending_bytes += 31 + len(data)
            if self._pending_bytes >= self.chunk_size:
                self._flush_chunk()

    def flush(self) -> None:
        """Close the current chunk, write it and refresh ``metadata.yaml`` now."""
        with self._lock:
            self._check_open()
            self._flush_chunk()
            self._write_metadata_file(final=False)

    def close(self) -> BagSummary:
        """Write the last chunk, the ``rosbag2`` metadata record, summary, footer and metadata.

        Idempotent; returns what was written.
        """
        with self._lock:
            if self._closed:
                return self.summary()
            self._closed = True
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join()
        with self._lock:
            self._flush_chunk()
            self._write_metadata_record(final=True)
            self._mcap.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()
            self._write_metadata_file(final=True)
            return self.summary()

    def summary(self) -> BagSummary:
        """Counts of the messages given to :meth:`write` so far."""
        with self._lock:
            return BagSummary(
                path=self.path,
                mcap_path=self.mcap_path,
                message_count=self._all.count,
                topic_message_counts={t.name: t.message_count for t in self._topics.values()},
            )

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._closed

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- internals ------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {self.path} is closed")

    def _type_hash(self, msg_type: str) -> str:
        try:
            return self._resolver.type_description_hash(msg_type)
        except MessageDefinitionError:
            return ""

    def _schema_id(self, msg_type: str) -> int:
        if msg_type not in self._schemas:
            try:
                text = self._resolver.full_text(msg_type)
            except MessageDefinitionError as exc:
                LOG.warning("%s; the schema of %s is left empty in the bag", exc, msg_type)
                text = ""
            self._schemas[msg_type] = self._mcap.register_schema(
                name=msg_type, encoding=SCHEMA_ENCODING, data=text.encode("utf-8")
            )
        return self._schemas[msg_type]

    def _flush_chunk(self) -> None:
        """Write the open chunk (if it holds messages) and count its messages as on disk."""
        if not self._pending:
            return
        self._mcap.flush()  # closes the chunk and flushes the file object
        for topic, log_time in self._pending:
            self._topics[topic].committed_count += 1
            self._committed.add(log_time)
        self._pending.clear()
        self._pending_bytes = 0
        self._metadata_dirty = True

    def _background(self) -> None:
        """Close chunks that are older than ``flush_period``; refresh ``metadata.yaml``."""
        tick = min(self.flush_period, self.metadata_period) / 2.0
        last_metadata = time.monotonic()
        while not self._stop.wait(tick):
            with self._lock:
                if self._closed:
                    return
                now = time.monotonic()
                try:
                    if self._pending and now - self._pending_since >= self.flush_period:
                        self._flush_chunk()
                    if self._metadata_dirty and now - last_metadata >= self.metadata_period:
                        self._write_metadata_file(final=False)
                        last_metadata = now
                except OSError as exc:  # disk full and the like: keep the recorder alive
                    LOG.error("bag %s: background flush failed: %s", self.path, exc)

    def _metadata(self, *, final: bool) -> dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping (on-disk counts unless ``final``)."""
        span = self._all if final else self._committed
        duration = span.end - span.start if span.count else 0
        topics = []
        for info in self._topics.values():
            topics.append(
                {
                    "topic_metadata": {
                        "name": info.name,
                        "type": info.msg_type,
                        "serialization_format": SERIALIZATION_FORMAT,
                        "offered_qos_profiles": info.qos_profiles,
                        "type_description_hash": info.type_hash,
                    },
                    "message_count": info.message_count if final else info.committed_count,
                }
            )
        file_name = self.mcap_path.name
        return {
            "version": METADATA_VERSION,
            "storage_identifier": STORAGE_IDENTIFIER,
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": span.start},
            "message_count": span.count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [
                {
                    "path": file_name,
                    "starting_time": {"nanoseconds_since_epoch": span.start},
                    "duration": {"nanoseconds": duration},
                    "message_count": span.count,
                }
            ],
            "custom_data": None,
            "ros_distro": self.ros_distro,
        }

    def _write_metadata_record(self, *, final: bool) -> None:
        """The MCAP metadata record ``rosbag2``: serialized bag metadata and ROS distro."""
        self._mcap.add_metadata(
            "rosbag2",
            {
                "serialized_metadata": dump_yaml(self._metadata(final=final)),
                "ROS_DISTRO": self.ros_distro,
            },
        )

    def _write_metadata_file(self, *, final: bool) -> None:
        """Atomically replace ``metadata.yaml`` (write a temporary file, then rename)."""
        text = self._metadata_text.dump(self._metadata(final=final))
        tmp = self.path / ".metadata.yaml.tmp"
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
            handle.flush()
            if final:
                os.fsync(handle.fileno())
        os.replace(tmp, self.path / "metadata.yaml")
        self._metadata_dirty = False
