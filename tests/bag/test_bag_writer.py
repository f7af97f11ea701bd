"""BagWriter output read back by independent readers, metadata.yaml, crash safety, schemas."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path

import pytest
import yaml
from geometry_msgs.msg import PoseStamped
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.msg import normalize_msgtype
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from std_srvs.srv import SetBool

from handoff_core.bag.message_definitions import (
    DELIMITER_LINE,
    MessageDefinitionError,
    MessageDefinitionResolver,
    message_definition,
    search_prefixes,
)
from handoff_core.bag.reader import MAGIC, decode_bag, deserialize_cdr, read_bag, read_topics
from handoff_core.bag.writer import (
    BagError,
    BagWriter,
    normalize_qos_profiles,
    qos_profile,
    qos_profiles_to_yaml,
)
from handoff_ros.ament import ament_prefixes

REPO = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000_000_000_000


def _pose(i: int) -> PoseStamped:
    msg = PoseStamped()
    msg.header.frame_id = f"frame_{i}"
    msg.header.stamp.sec = 100 + i
    msg.header.stamp.nanosec = 7 * i
    msg.pose.position.x = 0.5 * i
    msg.pose.position.y = -1.25
    msg.pose.position.z = 3.0 + i
    msg.pose.orientation.z = 0.6
    msg.pose.orientation.w = 0.8
    return msg


def _joints(i: int) -> JointState:
    msg = JointState()
    msg.header.frame_id = "base"
    msg.name = ["j1", "j2", "j3"]
    msg.position = [0.1 * i, 0.2, -0.3]
    msg.velocity = [1.0, 2.0, float(i)]
    msg.effort = []
    return msg


def _event(i: int) -> SetBool.Event:
    event = SetBool.Event()
    event.info.event_type = event.info.REQUEST_RECEIVED if i % 2 else event.info.RESPONSE_SENT
    event.info.sequence_number = i
    event.info.stamp.sec = i
    event.info.client_gid = list(range(16))
    if i % 2:
        event.request = [SetBool.Request(data=True)]
    else:
        event.response = [SetBool.Response(success=True, message=f"done {i}")]
    return event


TOPICS = {
    "/chatter": ("std_msgs/msg/String", lambda i: String(data=f"hello {i}")),
    "/pose": ("geometry_msgs/msg/PoseStamped", _pose),
    "/joint_states": ("sensor_msgs/msg/JointState", _joints),
    "/set_flag/_service_event": ("std_srvs/srv/SetBool_Event", _event),
}
LATCHED_QOS = [qos_profile(durability="transient_local", reliability="reliable", depth=1)]


@pytest.fixture
def written_bag(tmp_path: Path) -> tuple[Path, dict[str, list], list[tuple[str, int, int]]]:
    """A bag with 5 messages on each of the four topics; publish time = log time - 1000."""
    path = tmp_path / "sample"
    originals: dict[str, list] = {topic: [] for topic in TOPICS}
    order: list[tuple[str, int, int]] = []
    with BagWriter(path, chunk_size=512) as bag:
        bag.add_topic("/pose", "geometry_msgs/msg/PoseStamped", qos_profiles_to_yaml(LATCHED_QOS))
        for i in range(5):
            for k, (topic, (msg_type, make)) in enumerate(TOPICS.items()):
                msg = make(i)
                log_time = T0 + i * 10_000_000 + k
                bag.write(topic, msg_type, serialize_message(msg), log_time, log_time - 1000)
                originals[topic].append(msg)
                order.append((topic, i, log_time))
    return path, originals, order


def _assert_same(decoded: object, original: object, where: str) -> None:
    """Compare a rosbags-decoded message with the rclpy original, field by field."""
    fields = original.get_fields_and_field_types()
    for name in fields:
        want = getattr(original, name)
        got = getattr(decoded, name)
        if hasattr(want, "get_fields_and_field_types"):
            _assert_same(got, want, f"{where}.{name}")
        elif isinstance(want, list) and want and hasattr(want[0], "get_fields_and_field_types"):
            assert len(got) == len(want), f"{where}.{name}"
            for j, (g, w) in enumerate(zip(got, want, strict=True)):
                _assert_same(g, w, f"{where}.{name}[{j}]")
        elif isinstance(want, (str, int, float, bool)):
            assert got == want, f"{where}.{name}: {got!r} != {want!r}"
        else:  # arrays and sequences of primitives
            assert list(got) == list(want), f"{where}.{name}: {got!r} != {want!r}"


def test_rosbags_decodes_every_message_with_stored_schemas(written_bag) -> None:
    path, originals, order = written_bag
    store = get_typestore(Stores.EMPTY)
    seen: dict[str, list] = {topic: [] for topic in TOPICS}
    with Reader(path) as reader:
        assert {c.topic: c.msgtype for c in reader.connections} == {
            t: v[0] for t, v in TOPICS.items()
        }
        for conn in reader.connections:
            types = get_types_from_msg(conn.msgdef.data, conn.msgtype)
            store.register({k: v for k, v in types.items() if k not in store.fielddefs})
        for conn, timestamp, raw in reader.messages():
            msg = deserialize_cdr(store, raw, normalize_msgtype(conn.msgtype))
            seen[conn.topic].append((timestamp, msg))
        pose_conn = next(c for c in reader.connections if c.topic == "/pose")
        assert pose_conn.ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        assert pose_conn.digest.startswith("RIHS01_")
    for topic, items in seen.items():
        assert len(items) == 5, topic
        expected_times = [t for (tp, _i, t) in order if tp == topic]
        assert [t for t, _ in items] == expected_times
        for i, (_t, msg) in enumerate(items):
            _assert_same(msg, originals[topic][i], f"{topic}[{i}]")
    # the library's own entry point gives the same
    decoded = list(decode_bag(path))
    assert len(decoded) == 20
    assert decoded[0].message.data == "hello 0"


def test_metadata_yaml_fields_and_counts(written_bag) -> None:
    path, _originals, order = written_bag
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    times = [t for (_tp, _i, t) in order]
    assert meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    assert meta["message_count"] == 20
    assert meta["starting_time"]["nanoseconds_since_epoch"] == min(times)
    assert meta["duration"]["nanoseconds"] == max(times) - min(times)
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    assert meta["relative_file_paths"] == ["sample_0.mcap"]
    assert meta["files"] == [
        {
            "path": "sample_0.mcap",
            "starting_time": {"nanoseconds_since_epoch": min(times)},
            "duration": {"nanoseconds": max(times) - min(times)},
            "message_count": 20,
        }
    ]
    assert meta["ros_distro"]
    assert "custom_data" in meta
    by_topic = {e["topic_metadata"]["name"]: e for e in meta["topics_with_message_count"]}
    assert set(by_topic) == set(TOPICS)
    for topic, entry in by_topic.items():
        tmeta = entry["topic_metadata"]
        assert entry["message_count"] == 5
        assert tmeta["type"] == TOPICS[topic][0]
        assert tmeta["serialization_format"] == "cdr"
        assert tmeta["type_description_hash"].startswith("RIHS01_")
    pose_qos = by_topic["/pose"]["topic_metadata"]["offered_qos_profiles"]
    assert pose_qos[0]["durability"] == "transient_local"
    assert pose_qos[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
    assert by_topic["/chatter"]["topic_metadata"]["offered_qos_profiles"] == []
    # the String hash is the one rosidl generated for std_msgs/msg/String
    assert by_topic["/chatter"]["topic_metadata"]["type_description_hash"] == (
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )


def test_mcap_records_follow_the_ros2_profile(written_bag) -> None:
    path, _originals, order = written_bag
    with open(path / "sample_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 20
        assert summary.statistics.chunk_count > 1  # small chunks
        assert {s.name: s.encoding for s in summary.schemas.values()} == {
            v[0]: "ros2msg" for v in TOPICS.values()
        }
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert "offered_qos_profiles" in channel.metadata
            assert channel.metadata["topic_type_hash"].startswith("RIHS01_")
            assert summary.schemas[channel.schema_id].name == TOPICS[channel.topic][0]
        latched = next(c for c in summary.channels.values() if c.topic == "/pose")
        assert normalize_qos_profiles(latched.metadata["offered_qos_profiles"]) == LATCHED_QOS
        records = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        # one at open (a cut-short file has it too), the complete one at close
        assert len(records) == 2
        final = yaml.safe_load(records[-1].metadata["serialized_metadata"])
        assert final["version"] == 9 and final["message_count"] == 20
        assert records[-1].metadata["ROS_DISTRO"]
        messages = [(ch.topic, msg) for _s, ch, msg in reader.iter_messages(log_time_order=False)]
    assert [(tp, m.log_time) for tp, m in messages] == [(tp, t) for tp, _i, t in order]
    assert all(m.publish_time == m.log_time - 1000 for _tp, m in messages)


def test_read_bag_and_topics(written_bag) -> None:
    path, originals, order = written_bag
    items = list(read_bag(path))
    assert [(m.topic, m.log_time_ns) for m in items] == [(tp, t) for tp, _i, t in order]
    first_pose = next(m for m in items if m.topic == "/pose")
    assert first_pose.msg_type == "geometry_msgs/msg/PoseStamped"
    # (not byte-compared with a new serialize_message: Fast CDR leaves padding uninitialized)
    assert deserialize_message(first_pose.data, PoseStamped) == originals["/pose"][0]
    topics = read_topics(path)
    assert topics["/pose"].transient_local and not topics["/chatter"].transient_local
    assert {name: t.message_count for name, t in topics.items()} == dict.fromkeys(TOPICS, 5)


def test_concurrent_writers_lose_nothing(tmp_path: Path) -> None:
    path = tmp_path / "threads"
    bag = BagWriter(path, chunk_size=300)

    def worker(k: int) -> None:
        for i in range(200):
            payload = serialize_message(String(data=f"{k}:{i}"))
            bag.write(f"/t{k}", "std_msgs/msg/String", payload, T0 + i * 10 + k)

    threads = [threading.Thread(target=worker, args=(k,)) for k in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert bag.close().message_count == 800
    seen: dict[str, list[str]] = {}
    for msg in read_bag(path):
        seen.setdefault(msg.topic, []).append(deserialize_message(msg.data, String).data)
    assert seen == {f"/t{k}": [f"{k}:{i}" for i in range(200)] for k in range(4)}


def test_partly_filled_chunk_reaches_disk_without_flush(tmp_path: Path) -> None:
    path = tmp_path / "idle"
    bag = BagWriter(path, chunk_size=1 << 20, flush_period=0.1, metadata_period=0.1)
    try:
        bag.write("/a", "std_msgs/msg/String", serialize_message(String(data="only")), T0)
        for _ in range(200):  # the background flush writes the chunk; wait for it
            if list(read_bag(path)):
                break
            time.sleep(0.05)
        assert [deserialize_message(m.data, String).data for m in read_bag(path)] == ["only"]
        for _ in range(200):
            meta = yaml.safe_load((path / "metadata.yaml").read_text())
            if meta["rosbag2_bagfile_information"]["message_count"] == 1:
                break
            time.sleep(0.05)
        assert (
            meta["rosbag2_bagfile_information"]["topics_with_message_count"][0]["message_count"]
            == 1
        )
    finally:
        bag.close()


def test_writer_refuses_non_empty_directory_and_type_change(tmp_path: Path) -> None:
    (tmp_path / "busy").mkdir()
    (tmp_path / "busy" / "file").write_text("x")
    with pytest.raises(BagError, match="not empty"):
        BagWriter(tmp_path / "busy")
    bag = BagWriter(tmp_path / "bag")
    bag.write("/a", "std_msgs/msg/String", serialize_message(String(data="x")), T0)
    with pytest.raises(BagError, match="recorded as std_msgs/msg/String"):
        bag.write("/a", "std_msgs/msg/Bool", b"\x00\x01\x00\x00\x01", T0 + 1)
    bag.close()
    with pytest.raises(BagError, match="closed"):
        bag.write("/a", "std_msgs/msg/String", b"", T0 + 2)


def test_truncated_file_reads_up_to_last_complete_chunk(written_bag, tmp_path: Path) -> None:
    path, _originals, order = written_bag
    data = (path / "sample_0.mcap").read_bytes()
    with open(path / "sample_0.mcap", "rb") as stream:
        indexes = make_reader(stream).get_summary().chunk_indexes
    chunks = sorted(indexes, key=lambda c: c.chunk_start_offset)
    assert len(chunks) >= 3
    cut = chunks[2]
    cut_dir = tmp_path / "cut"
    cut_dir.mkdir()
    # cut inside the third chunk record: only the first two chunks are complete
    (cut_dir / "cut_0.mcap").write_bytes(data[: cut.chunk_start_offset + cut.chunk_length // 2])
    kept = list(read_bag(cut_dir))
    # the chunk index's end time is that of its last message; messages were written in order
    expected = [(tp, t) for tp, _i, t in order if t <= chunks[1].message_end_time]
    assert [(m.topic, m.log_time_ns) for m in kept] == expected


_KILLED_WRITER = textwrap.dedent(
    """
    import struct, sys
    from handoff_core.bag.writer import BagWriter

    def cdr_string(text):
        raw = text.encode() + b"\\0"
        return b"\\0\\1\\0\\0" + struct.pack("<I", len(raw)) + raw

    bag = BagWriter(sys.argv[1], chunk_size=256, flush_period=0.05, metadata_period=0.05)
    for i in range(200):
        bag.write("/count", "std_msgs/msg/String", cdr_string(f"n{i}"), 1000 + i)
    bag.flush()
    print("FLUSHED", flush=True)
    i = 200
    while True:
        bag.write("/count", "std_msgs/msg/String", cdr_string(f"n{i}"), 1000 + i)
        i += 1
    """
)


def test_bag_of_a_killed_writer_is_readable(tmp_path: Path) -> None:
    path = tmp_path / "killed"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(
        [str(REPO / "src" / "handoff_core"), env.get("PYTHONPATH", "")]
    )
    proc = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(path)],
        stdout=subprocess.PIPE,
        env=env,
        text=True,
    )
    try:
        assert proc.stdout.readline().strip() == "FLUSHED"
        # let it write (many more chunks) until the metadata shows more than was flushed
        for _ in range(400):
            meta = yaml.safe_load((path / "metadata.yaml").read_text())
            if meta["rosbag2_bagfile_information"]["message_count"] > 400:
                break
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=0.05)
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    assert not (path / "killed_0.mcap").read_bytes().endswith(MAGIC)  # no summary, no footer
    items = list(read_bag(path))
    texts = [m.data[8:-1].decode() for m in items]
    assert len(texts) >= 200
    assert texts == [f"n{i}" for i in range(len(texts))]  # a gap-free prefix
    assert [m.log_time_ns for m in items] == [1000 + i for i in range(len(items))]
    meta = yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    # metadata.yaml only ever counts messages that were already on disk
    assert 200 <= meta["message_count"] <= len(items)
    assert meta["topics_with_message_count"][0]["message_count"] == meta["message_count"]
    assert meta["relative_file_paths"] == ["killed_0.mcap"]


# -- message definitions --------------------------------------------------------------------------


def _blocks(text: str) -> tuple[str, list[str]]:
    """The top-level text and the names of the ``MSG:`` blocks of a schema text."""
    parts = text.split(DELIMITER_LINE + "\n")
    names = []
    for part in parts[1:]:
        first, _, _rest = part.partition("\n")
        assert first.startswith("MSG: ")
        names.append(first[len("MSG: ") :])
    return parts[0], names


def test_nested_schema_has_each_dependency_once() -> None:
    text = message_definition("visualization_msgs/msg/MarkerArray")
    top, names = _blocks(text)
    assert top.strip() == "Marker[] markers"
    assert len(names) == len(set(names))
    assert set(names) == {
        "visualization_msgs/Marker",
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "builtin_interfaces/Duration",
        "geometry_msgs/Pose",
        "geometry_msgs/Point",
        "geometry_msgs/Quaternion",
        "geometry_msgs/Vector3",
        "std_msgs/ColorRGBA",
        "visualization_msgs/UVCoordinate",
        "visualization_msgs/MeshFile",
        "sensor_msgs/CompressedImage",
    }
    # every block holds the installed .msg text of that type
    resolver = MessageDefinitionResolver()
    for block in text.split(DELIMITER_LINE + "\n")[1:]:
        header, _, body = block.partition("\n")
        pkg, name = header[len("MSG: ") :].split("/")
        assert body == resolver.find_file(pkg, "msg", name, "msg").read_text()
    # rosbags can build every type from it
    types = get_types_from_msg(text, "visualization_msgs/msg/MarkerArray")
    assert "visualization_msgs/msg/MeshFile" in types


def test_service_event_schema_is_built_from_the_srv() -> None:
    text = message_definition("std_srvs/srv/SetBool_Event")
    top, names = _blocks(text)
    assert top.splitlines() == [
        "service_msgs/ServiceEventInfo info",
        "std_srvs/SetBool_Request[<=1] request",
        "std_srvs/SetBool_Response[<=1] response",
    ]
    assert names == [
        "service_msgs/ServiceEventInfo",
        "builtin_interfaces/Time",
        "std_srvs/SetBool_Request",
        "std_srvs/SetBool_Response",
    ]


def _fake_prefix(root: Path) -> Path:
    """An install prefix with a package using the Header shorthand, bounds and an action."""
    share = root / "share" / "fake_msgs"
    (share / "msg").mkdir(parents=True)
    (share / "srv").mkdir()
    (share / "action").mkdir()
    (share / "msg" / "Part.msg").write_text("# a part\nstring<=8 label\nfloat64[3] xyz\n")
    (share / "msg" / "Thing.msg").write_text(
        "Header header  # the shorthand\n"
        "Part[<=4] parts\n"
        "fake_msgs/Part[] more_parts\n"
        "geometry_msgs/Point[2] ends\n"
        "int32 LIMIT=4\n"
        'string NAME="a # b"\n'
        "wstring<=3 short\n"
    )
    (share / "srv" / "Make.srv").write_text("Thing thing\n---\nbool ok\nPart part\n")
    action = "int32 n\n---\nThing result\n---\nfloat32 done\n"
    (share / "action" / "Build.action").write_text(action)
    return root


def test_fake_package_header_shorthand_bounds_and_prefix_order(tmp_path: Path) -> None:
    prefix = _fake_prefix(tmp_path / "prefix")
    resolver = MessageDefinitionResolver([prefix, *search_prefixes()])
    top, names = _blocks(resolver.full_text("fake_msgs/msg/Thing"))
    assert top.startswith("Header header")
    assert names == [
        "std_msgs/Header",
        "builtin_interfaces/Time",
        "fake_msgs/Part",
        "geometry_msgs/Point",
    ]
    _top, names = _blocks(resolver.full_text("fake_msgs/srv/Make_Event"))
    assert names[:2] == ["service_msgs/ServiceEventInfo", "builtin_interfaces/Time"]
    assert names[2:] == [
        "fake_msgs/Make_Request",
        "fake_msgs/Thing",
        "std_msgs/Header",
        "fake_msgs/Part",
        "geometry_msgs/Point",
        "fake_msgs/Make_Response",
    ]
    feedback = resolver.full_text("fake_msgs/action/Build_FeedbackMessage")
    top, names = _blocks(feedback)
    assert top == "unique_identifier_msgs/UUID goal_id\nfake_msgs/Build_Feedback feedback\n"
    assert names == ["unique_identifier_msgs/UUID", "fake_msgs/Build_Feedback"]
    get_types_from_msg(feedback, "fake_msgs/action/Build_FeedbackMessage")
    _top, names = _blocks(resolver.full_text("fake_msgs/action/Build_GetResult_Event"))
    assert "fake_msgs/Build_GetResult_Response" in names
    assert "fake_msgs/Build_Result" in names
    with pytest.raises(MessageDefinitionError, match="no definition"):
        resolver.full_text("fake_msgs/msg/Missing")
    with pytest.raises(MessageDefinitionError, match="not of the form"):
        resolver.full_text("fake_msgs/thing/Thing")


def test_the_core_searches_the_prefixes_it_is_given_not_the_environment(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    prefix = _fake_prefix(tmp_path / "prefix")
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    with pytest.raises(MessageDefinitionError, match="no definition"):
        message_definition("fake_msgs/msg/Part")  # the core reads no AMENT_PREFIX_PATH
    # The ROS side reads the environment and hands the prefixes over; sys.prefix comes last.
    prefixes = ament_prefixes()
    assert prefixes == [prefix]
    assert search_prefixes(prefixes) == [prefix, Path(sys.prefix)]
    text = message_definition("fake_msgs/msg/Part", prefixes)
    assert text == "# a part\nstring<=8 label\nfloat64[3] xyz\n"
    with BagWriter(tmp_path / "bag", prefixes=prefixes, ros_distro="rolling") as bag:
        bag.write("/part", "fake_msgs/msg/Part", b"\x00\x01\x00\x00", T0)
    assert read_topics(tmp_path / "bag")["/part"].message_definition == text
    meta = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    assert meta["rosbag2_bagfile_information"]["ros_distro"] == "rolling"


def test_ament_prefixes_of_the_environment() -> None:
    sep = os.pathsep
    assert ament_prefixes({"AMENT_PREFIX_PATH": f"/a{sep}{sep}/b"}) == [Path("/a"), Path("/b")]
    assert ament_prefixes({}) == []


def test_missing_schema_is_left_empty_not_fatal(tmp_path: Path) -> None:
    with BagWriter(tmp_path / "unknown") as bag:
        bag.write("/x", "nowhere_msgs/msg/Nothing", b"\x00\x01\x00\x00", T0)
    topics = read_topics(tmp_path / "unknown")
    assert topics["/x"].message_definition == ""
    assert topics["/x"].message_count == 1
