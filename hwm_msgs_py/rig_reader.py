"""Reading bags: any topic generically, and the rig channels of any contract-following bag.

"Contract-following" is ../shared/INTERFACES.md: whoever wrote the bag, stamps need not
start at 0, arrival order means nothing, and all channels of one DAQ scan share a stamp.
"""
from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import Reader

from hwm_sim.core.outputs import marked_incomplete
from hwm_sim.core.samples import RigSamples

from .cdr_columns import columns_from_cdr
from .contract import ContractError, layout_elements, topic_in_bag, validate_run_info
from .errors import BagError, HwmDataError
from .reindex import folder_of_bags, is_cut_short, unfinished_files
from .rig_assembly import rig_channels, rig_from_columns
from .topics import RUN_INFO, STRING
from .typestore import deserialize, typestore


@dataclass
class TopicData:
    """The messages of one topic, in bag (log time) order."""

    topic: str
    msgtype: str
    log_ns: np.ndarray
    raw: list[bytes]

    def __len__(self) -> int:
        return len(self.raw)

    def messages(self) -> list[Any]:
        """rosbags message objects."""
        return [deserialize(raw, self.msgtype) for raw in self.raw]

    @cached_property
    def columns(self) -> dict[str, np.ndarray]:
        """Field path -> array over messages (see :mod:`hwm_msgs_py.cdr_columns`)."""
        return columns_from_cdr(self.raw, self.msgtype)


@contextmanager
def _open(path: Path) -> Iterator[Reader]:
    if not path.exists():
        raise BagError(f"{path}: no such bag")
    if path.is_dir() and not (path / "metadata.yaml").exists():
        nested = folder_of_bags(path)
        if nested:
            raise nested
        if any(path.glob("*.mcap")) or any(path.glob("*/*.mcap")):
            raise BagError(f"{path}: no metadata.yaml, but .mcap files (a recorder that was killed leaves its bag "
                           f"so): run `hwm reindex {path}` to index what they hold")
        raise BagError(f"{path}: not a rosbag2 directory (no metadata.yaml)")
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # rosbags raises many types on damaged files
        raise BagError(f"{path}: not a readable rosbag2 bag ({type(exc).__name__}: {' '.join(str(exc).split())})") \
            from exc
    try:
        yield reader
    finally:
        reader.close()


def list_topics(path: str | Path) -> dict[str, str]:
    """Topic -> message type of every topic in the bag."""
    path = Path(path)
    with _open(path) as reader:
        return _topic_types(path, reader)


def _topic_types(path: Path, reader: Reader) -> dict[str, str]:
    types: dict[str, set[str]] = {}
    for conn in reader.connections:
        types.setdefault(conn.topic, set()).add(conn.msgtype)
    mixed = {t: sorted(m) for t, m in types.items() if len(m) > 1}
    if mixed:
        raise BagError(f"{path}: topics with more than one message type: {mixed}")
    return {t: m.pop() for t, m in types.items()}


def read_topics(path: str | Path, topics: Iterable[str] | None = None) -> dict[str, TopicData]:
    """Messages of ``topics`` (default: all).  A requested topic that is absent, or whose type is
    not ROS 2 Jazzy's (unknown name, or a definition whose hash differs), is an error."""
    path = Path(path)
    with _open(path) as reader:
        return _read_topics(path, reader, topics)


def _read_topics(path: Path, reader: Reader, topics: Iterable[str] | None) -> dict[str, TopicData]:
    """:func:`read_topics` from an open bag."""
    types = _topic_types(path, reader)
    wanted = list(types) if topics is None else list(topics)
    missing = [t for t in wanted if t not in types]
    if missing:
        raise BagError(f"{path}: no topic {', '.join(missing)} (the bag has {', '.join(sorted(types))})")
    store = typestore()
    conns = [c for c in reader.connections if c.topic in wanted]
    for conn in conns:
        if conn.msgtype not in store.types:
            raise BagError(f"{path}: topic {conn.topic} has type {conn.msgtype}, unknown to ROS 2 Jazzy")
        if conn.digest.startswith("RIHS01_") and conn.digest != store.hash_rihs01(conn.msgtype):
            raise BagError(f"{path}: topic {conn.topic} has a {conn.msgtype} whose definition differs from "
                           "ROS 2 Jazzy's (type hash mismatch)")
    log: dict[str, list[int]] = {t: [] for t in wanted}
    raw: dict[str, list[bytes]] = {t: [] for t in wanted}
    try:
        for conn, timestamp, data in reader.messages(connections=conns):
            log[conn.topic].append(timestamp)
            raw[conn.topic].append(data)
    except Exception as exc:
        raise BagError(f"{path}: damaged bag, reading messages failed ({type(exc).__name__}: {exc})") from exc
    return {t: TopicData(t, types[t], np.array(log[t], dtype=np.int64), raw[t]) for t in wanted}


def _run_info(path: Path, data: TopicData) -> dict:
    source = f"{path} {RUN_INFO}"
    if data.msgtype != STRING:
        raise ContractError(f"{source}: type {data.msgtype}, the contract says {STRING}")
    texts = {msg.data for msg in data.messages()}
    if len(texts) > 1:
        raise ContractError(f"{source}: {len(texts)} different run_info messages in one bag (mixed runs?)")
    if not texts:
        raise ContractError(f"{source}: topic has no message")
    try:
        obj = json.loads(texts.pop())
    except json.JSONDecodeError as exc:
        raise ContractError(f"{source}: not valid JSON ({exc})") from None
    return validate_run_info(obj, source)


def read_run_info(path: str | Path) -> dict:
    """The bag's validated run_info (either contract version)."""
    path = Path(path)
    with _open(path) as reader:
        return _read_run_info(path, reader)


def _read_run_info(path: Path, reader: Reader) -> dict:
    if RUN_INFO not in _topic_types(path, reader):
        raise ContractError(f"{path}: no {RUN_INFO} topic, so the run (layout, rate, accelerometer points) is unknown")
    return _run_info(path, _read_topics(path, reader, [RUN_INFO])[RUN_INFO])


@dataclass
class RigChannels:
    """run_info and the columns of the layout's channels a bag has, by (version 2) topic name."""

    run_info: dict
    columns: dict[str, dict[str, np.ndarray]]
    problems: list[str]


def read_rig_channels(path: str | Path) -> RigChannels:
    """The rig channels of a bag of either contract version, as they are: ``problems`` names every
    missing or mistyped channel (in the bag's own naming), stray loadcells and the channels left out."""
    path = Path(path)
    # one opening for run_info, the topics and the channels: opening a bag parses its metadata,
    # and four openings were a fifth to a quarter of the time a 15 s bag took to read
    with _open(path) as reader:
        info = _read_run_info(path, reader)
        types = _topic_types(path, reader)
        schema = info["schema"]
        channels = rig_channels(info["layout"])
        in_bag = {t: topic_in_bag(t, schema) for t in channels}

        def named(topic: str) -> str:
            return topic if in_bag[topic] == topic else f"{topic} ({schema} name {in_bag[topic]})"
        problems = [f"missing channel {named(t)}" for t in channels if in_bag[t] not in types]
        problems += [f"topic {in_bag[t]} has type {types[in_bag[t]]}, the contract says {m}"
                     for t, m in channels.items() if in_bag[t] in types and types[in_bag[t]] != m]
        stray = sorted(t for t in types if t.startswith("/rig/loadcell/") and t not in channels)
        if stray:
            problems.append(f"loadcell topics {stray} do not belong to layout {info['layout']} "
                            f"(elements {layout_elements(info['layout'])}): mixed layouts?")
        usable = [t for t, m in channels.items() if types.get(in_bag[t]) == m]
        data = _read_topics(path, reader, [in_bag[t] for t in usable])
        return RigChannels(info, {t: data[in_bag[t]].columns for t in usable}, problems)


def read_rig_bag(path: str | Path, *, edge_tolerance_s: float = 0.1) -> RigSamples:
    """The rig channels of a contract-following bag (version 1 or 2), aligned by ``header.stamp``.

    Raises :class:`BagError` (unreadable bag) or :class:`ContractError` (readable but not
    usable: no/malformed run_info, missing or mistyped channel, NaN, time gap, ...), whose
    message names the file and lists every problem found.
    """
    path = Path(path)
    # the closed files of a killed recording read on their own (read_topics), but a run's
    # statistics must not silently stop where the recorder died
    unfinished = unfinished_files(path, unseen=True) if path.is_dir() else []
    if unfinished:
        raise BagError(f"{path}: {unfinished[0].relative_to(path)} is a recording file that was never closed "
                       f"(a killed recorder?) and metadata.yaml does not list it: run `hwm reindex {path}` "
                       "to add what it holds")
    got = read_rig_channels(path)
    if got.problems:
        raise ContractError(f"{path}: " + "; ".join(got.problems), [f"{path}: {p}" for p in got.problems])
    # a recording stopped early (killed and reindexed, or `hwm run` interrupted) ends each stream
    # where the recorder last got it: a ragged end, of which the common span is read
    ragged = is_cut_short(path) or marked_incomplete(path)
    return rig_from_columns(got.run_info, got.columns, str(path), edge_tolerance_s, ragged_end=ragged)


@dataclass
class Dataset:
    """The usable runs of a folder, and what was wrong with every other entry."""

    runs: dict[Path, RigSamples] = field(default_factory=dict)
    problems: dict[Path, list[str]] = field(default_factory=dict)


def read_dataset(folder: str | Path, *, edge_tolerance_s: float = 0.1) -> Dataset:
    """Read every bag (sub-directory or ``.mcap`` file) of ``folder``; nothing is dropped silently.

    A run_id seen before (run_ids must be unique in a data set) makes the later bag a problem.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise BagError(f"{folder}: not a folder")
    out = Dataset()
    seen: dict[str, Path] = {}
    for entry in sorted(folder.iterdir()):
        if entry.name.startswith(".") or not (entry.is_dir() or entry.suffix == ".mcap"):
            continue
        try:
            rig = read_rig_bag(entry, edge_tolerance_s=edge_tolerance_s)
        except HwmDataError as exc:
            out.problems[entry] = exc.problems
            continue
        run_id = rig.run_info["run_id"]
        if run_id in seen:
            out.problems[entry] = [f"{entry}: run_id {run_id!r} is already used by {seen[run_id]}"]
            continue
        seen[run_id] = entry
        out.runs[entry] = rig
    return out
