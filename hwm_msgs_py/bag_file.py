"""One ``.mcap`` file of a rosbag2 bag, and the bag's ``metadata.yaml``, as Jazzy writes them.

What Jazzy's rosbag2 puts in an MCAP file (rosbag2@jazzy rosbag2_storage_mcap/src/mcap_storage.cpp,
../shared/ROS2_NOTES.md section 2): a Schema per message type with the full ``ros2msg``
definition, a Channel per topic whose metadata holds ``offered_qos_profiles`` (the v9 YAML
list) and ``topic_type_hash`` (RIHS01), and a Metadata record ``rosbag2`` whose
``serialized_metadata`` is the file's own ``rosbag2_bagfile_information`` YAML, which
``ros2 bag info``/``reindex`` read.  ``metadata.yaml`` is version 9 with ``ros_distro: jazzy``.
"""
from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path

import yaml
from rosbags.interfaces import Qos

from .errors import BagError
from .mcap_file import McapFile
from .typestore import store_for

METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
STORAGE = "mcap"
SERIALIZATION = "cdr"


def qos_dict(qos: Qos) -> dict:
    """One offered QoS as metadata v9 writes it (enum names in lower case)."""
    def t(d) -> dict:
        return {"sec": d.sec, "nsec": d.nsec}
    return {"history": qos.history.name.lower(), "depth": qos.depth, "reliability": qos.reliability.name.lower(),
            "durability": qos.durability.name.lower(), "deadline": t(qos.deadline), "lifespan": t(qos.lifespan),
            "liveliness": qos.liveliness.name.lower(), "liveliness_lease_duration": t(qos.liveliness_lease_duration),
            "avoid_ros_namespace_conventions": qos.avoid_ros_namespace_conventions}


@cache
def type_definition(msgtype: str) -> tuple[str, str]:
    """(ros2msg definition with every dependency, RIHS01 hash) of a Jazzy message type."""
    store = store_for(msgtype)
    try:
        text, _ = store.generate_msgdef(msgtype, ros_version=2)
    except KeyError:
        raise BagError(f"message type {msgtype!r} is not a ROS 2 Jazzy type") from None
    return text, store.hash_rihs01(msgtype)


@dataclass
class TopicEntry:
    """A topic of a bag: its ``topic_metadata`` and how many messages it has."""

    name: str
    msgtype: str
    qos: list[Qos]
    message_count: int = 0

    def metadata(self) -> dict:
        return {"topic_metadata": {"name": self.name, "type": self.msgtype, "serialization_format": SERIALIZATION,
                                   "offered_qos_profiles": [qos_dict(q) for q in self.qos],
                                   "type_description_hash": type_definition(self.msgtype)[1]},
                "message_count": self.message_count}


@dataclass
class FileEntry:
    """A closed file of a bag, as ``files`` in metadata.yaml lists it."""

    path: str
    start_ns: int
    duration_ns: int
    message_count: int
    topics: dict[str, int] = field(default_factory=dict)

    def metadata(self) -> dict:
        return {"path": self.path, "starting_time": {"nanoseconds_since_epoch": self.start_ns},
                "duration": {"nanoseconds": self.duration_ns}, "message_count": self.message_count}


def bag_info(files: Sequence[FileEntry], topics: Iterable[TopicEntry]) -> dict:
    """``rosbag2_bagfile_information`` of a bag made of ``files`` (every v9 key, ../shared/ROS2_NOTES.md 2.1)."""
    counted = [f for f in files if f.message_count]
    start = min((f.start_ns for f in counted), default=0)
    end = max((f.start_ns + f.duration_ns for f in counted), default=0)
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE,
        "duration": {"nanoseconds": end - start},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(f.message_count for f in files),
        "topics_with_message_count": [t.metadata() for t in topics],
        # chunk compression is the storage's business: rosbag2 records '' for it, as for none
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [f.metadata() for f in files],
        "custom_data": None,
        "ros_distro": ROS_DISTRO,
    }


# libyaml's emitter when PyYAML has it: the pure-Python one takes ~10 ms per topic's QoS
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)


def _dump(data: object) -> str:
    return yaml.dump(data, Dumper=_DUMPER, sort_keys=False, default_flow_style=False)


@cache
def _qos_yaml(qos: tuple[Qos, ...]) -> str:
    # a bag has two distinct profiles (stream, latched) over its two dozen topics
    return _dump([qos_dict(q) for q in qos]).strip()


def write_metadata_yaml(folder: Path, info: Mapping) -> None:
    """``folder/metadata.yaml``, written aside and renamed so a reader never sees half of it."""
    tmp = folder / "metadata.yaml.tmp"
    tmp.write_text(_dump({"rosbag2_bagfile_information": dict(info)}))
    os.replace(tmp, folder / "metadata.yaml")


class BagFile:
    """One ``.mcap`` file: topics are added with :meth:`add_topic`, :meth:`close` returns its entry."""

    def __init__(self, path: Path, *, compress: bool = False) -> None:
        self.path = Path(path)
        self.mcap = McapFile(self.path, compression="zstd" if compress else "")
        self._schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}
        self.topics: dict[str, TopicEntry] = {}

    def add_topic(self, topic: str, msgtype: str, qos: Sequence[Qos]) -> int:
        """The topic's channel id, adding its schema and channel if new."""
        cid = self.channels.get(topic)
        if cid is not None:
            if self.topics[topic].msgtype != msgtype:
                raise BagError(f"{self.path}: topic {topic} already carries {self.topics[topic].msgtype}, "
                               f"not {msgtype}")
            return cid
        text, digest = type_definition(msgtype)
        sid = self._schemas.get(msgtype)
        if sid is None:
            sid = self._schemas[msgtype] = self.mcap.add_schema(msgtype, "ros2msg", text)
        cid = self.mcap.add_channel(topic, sid, SERIALIZATION, {
            "offered_qos_profiles": _qos_yaml(tuple(qos)), "topic_type_hash": digest})
        self.channels[topic] = cid
        self.topics[topic] = TopicEntry(topic, msgtype, list(qos))
        return cid

    def close(self) -> FileEntry:
        """Write the file's ``rosbag2`` metadata record, summary and footer."""
        mcap = self.mcap
        mcap.flush()
        stats = mcap.stats
        by_topic = {topic: stats.counts[cid] for topic, cid in self.channels.items()}
        for topic, n in by_topic.items():
            self.topics[topic].message_count = n
        entry = FileEntry(self.path.name, stats.start_ns if stats.message_count else 0,
                          stats.end_ns - stats.start_ns if stats.message_count else 0, stats.message_count,
                          by_topic)
        mcap.add_metadata("rosbag2", {"serialized_metadata": _dump(bag_info([entry], self.topics.values()))})
        mcap.close()
        return entry

    def abort(self) -> None:
        self.mcap.abort()
