"""MetadataText: the metadata.yaml text with each topic's topic_metadata dumped once is
the text of one whole dump (handoff_core.bag.yaml_text)."""

from __future__ import annotations

import yaml

from handoff_core.bag.writer import normalize_qos_profiles, qos_profile
from handoff_core.bag.yaml_text import ROOT, MetadataText, dump_yaml


def _info(topics: list[tuple[str, str, list, int]], count: int) -> dict:
    return {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": 12_345},
        "starting_time": {"nanoseconds_since_epoch": 1_700_000_000_000_000_000 + count},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": name,
                    "type": msg_type,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": qos,
                    "type_description_hash": "RIHS01_" + "ab" * 32,
                },
                "message_count": n,
            }
            for name, msg_type, qos, n in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": ["bag_0.mcap"],
        "files": [{"path": "bag_0.mcap", "message_count": count}],
        "custom_data": None,
        "ros_distro": "jazzy",
    }


def test_the_same_text_as_one_whole_dump_as_counts_and_topics_change():
    latched = normalize_qos_profiles([qos_profile(durability=1, depth=1)])
    plain = normalize_qos_profiles([qos_profile()])
    long_name = "/" + "/".join(["a_rather_long_namespace_segment"] * 6) + "/joint_states"
    topics = [
        ("/hander/joint_states", "sensor_msgs/msg/JointState", plain, 0),
        ("/handoff/ranked_grasps", "handoff_msgs/msg/RankedGrasps", latched, 0),
        (long_name, "sensor_msgs/msg/JointState", plain + latched, 0),
        ("/no_qos", "std_msgs/msg/String", [], 0),
    ]
    text = MetadataText()
    for step in range(6):
        counts = [(name, t, q, step * (i + 1)) for i, (name, t, q, _) in enumerate(topics)]
        if step == 3:  # a topic added while recording
            counts.append(("/late", "std_msgs/msg/String", plain, 1))
        if step == 4:  # a topic's profiles differ: its text is dumped again
            counts[0] = (counts[0][0], counts[0][1], latched, counts[0][3])
        info = _info(counts, sum(c[3] for c in counts))
        expected = dump_yaml({ROOT: info})
        assert text.dump(info) == expected
        assert yaml.safe_load(expected)[ROOT] == info


def test_no_topics_and_odd_entries_fall_back_to_the_whole_dump():
    text = MetadataText()
    for info in (_info([], 0), {**_info([], 0), "topics_with_message_count": [{"x": 1}]}):
        assert text.dump(info) == dump_yaml({ROOT: info})
