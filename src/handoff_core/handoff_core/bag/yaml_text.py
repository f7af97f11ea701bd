"""The YAML text of a bag's metadata, in the block style rosbag2 (yaml-cpp) writes.

`dump_yaml` is PyYAML's pure-Python emitter (its C emitter cannot indent sequences
under their key, as yaml-cpp does). That emitter is slow: ``metadata.yaml`` of 30
topics (about the handoff graph's) took 26 ms to dump, and the recorder rewrites it
every second, a quarter of its CPU at rest. Nearly all of that text is the
topics' ``topic_metadata`` (name, type, QoS profiles, hash), which never changes once
a topic is recorded. `MetadataText` dumps each topic's once and the rest of the
document every time, and gives the same text as `dump_yaml` (tests/bag).
"""

from __future__ import annotations

import copy
from typing import Any

import yaml

ROOT = "rosbag2_bagfile_information"
"""The key of the whole ``metadata.yaml`` document."""
_TOPICS = "topics_with_message_count"
_PLACEHOLDER_PREFIX = "TOPICMETADATA"
_PLACEHOLDER = _PLACEHOLDER_PREFIX + "{:08d}"
"""A plain scalar no other value of the skeleton can be (the file names end in .mcap)."""


class _Rosbag2Dumper(yaml.SafeDumper):
    """YAML in yaml-cpp's block style: sequences indented under their key, ``~`` for null,
    and a value met twice written out twice (no ``&id001`` anchors and aliases)."""

    def increase_indent(self, flow: bool = False, indentless: bool = False) -> Any:
        return super().increase_indent(flow, False)

    def ignore_aliases(self, data: Any) -> bool:
        return True


_Rosbag2Dumper.add_representer(
    type(None), lambda dumper, _: dumper.represent_scalar("tag:yaml.org,2002:null", "~")
)


def dump_yaml(data: Any) -> str:
    """YAML text of ``data`` in the block style rosbag2 uses (insertion order kept)."""
    return yaml.dump(
        data, Dumper=_Rosbag2Dumper, sort_keys=False, default_flow_style=False, allow_unicode=True
    )


class MetadataText:
    """``dump_yaml({ROOT: info})`` for a bag's metadata mapping `info`, each topic's
    ``topic_metadata`` text dumped once and kept (by topic name, while it is equal)."""

    def __init__(self) -> None:
        self._fragments: dict[str, tuple[dict[str, Any], str]] = {}

    def dump(self, info: dict[str, Any]) -> str:
        topics = info.get(_TOPICS)
        if not topics or not all(_cacheable(entry) for entry in topics):
            return dump_yaml({ROOT: info})
        skeleton_topics = []
        fragments = []
        for i, entry in enumerate(topics):
            fragments.append(self._fragment(entry["topic_metadata"]))
            skeleton_topics.append({**entry, "topic_metadata": _PLACEHOLDER.format(i)})
        skeleton = dump_yaml({ROOT: {**info, _TOPICS: skeleton_topics}})
        lines = []
        for line in skeleton.splitlines(keepends=True):
            head, sep, value = line.rstrip("\n").rpartition("topic_metadata: ")
            if sep and value.startswith(_PLACEHOLDER_PREFIX) and head.strip() in ("-", ""):
                lines.append(f"{head}topic_metadata:\n")
                lines.append(fragments[int(value[len(_PLACEHOLDER_PREFIX) :])])
            else:
                lines.append(line)
        return "".join(lines)

    def _fragment(self, topic_metadata: dict[str, Any]) -> str:
        """The lines under ``topic_metadata:`` at its depth in the document."""
        name = topic_metadata["name"]
        kept = self._fragments.get(name)
        if kept is not None and kept[0] == topic_metadata:
            return kept[1]
        alone = dump_yaml({ROOT: {_TOPICS: [{"topic_metadata": topic_metadata}]}})
        lines = alone.splitlines(keepends=True)
        if len(lines) < 4 or not lines[2].rstrip("\n").endswith("- topic_metadata:"):
            raise ValueError(f"unexpected YAML for the topic_metadata of {name}: {lines[:3]}")
        fragment = "".join(lines[3:])
        self._fragments[name] = (copy.deepcopy(topic_metadata), fragment)
        return fragment


def _cacheable(entry: Any) -> bool:
    """A topic entry whose topic_metadata is a non-empty mapping with a string name."""
    if not isinstance(entry, dict):
        return False
    meta = entry.get("topic_metadata")
    return isinstance(meta, dict) and bool(meta) and isinstance(meta.get("name"), str)
