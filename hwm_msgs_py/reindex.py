"""``hwm reindex BAG``: rebuild a bag's ``metadata.yaml`` from its ``.mcap`` files, as
``ros2 bag reindex`` does, salvaging files that a killed writer left unfinished.

A killed recorder leaves, besides the files it closed, the file it was writing: rosbags keeps
an MCAP's index, summary and footer for ``close()``, and :class:`~hwm_msgs_py.split_bag.
SplitBagWriter` keeps that open file in ``<bag>/<stem>/<stem>.mcap``.  Such a file holds every
chunk that was flushed before the kill; the last one may be cut short.  Salvaging streams its
records up to the last complete chunk and writes them, indexed, into a new file beside it
(``<bag>/<stem>.mcap`` for the recorder's open file, ``<stem>.salvaged.mcap`` for an
unfinished file at the top level); the original is never changed or deleted.  Then
``metadata.yaml`` is written aside and renamed into place, listing every readable file.
"""
from __future__ import annotations

import os
import re
import shutil
from dataclasses import dataclass, field
from pathlib import Path

import yaml
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos

from .errors import BagError
from .typestore import typestore

SALVAGED = ".salvaged"
# the custom_data key (rosbag2 keeps custom_data through its own reindex) that lists the
# unfinished files of a recording that was cut short; its streams then end where each one's
# last flushed chunk (or closed file) ended, and readers accept that ragged end
CUT_KEY = "hwm_cut_short"


@dataclass
class FileIndex:
    """What one usable .mcap file holds: per-topic counts and its log-time span."""

    path: str                              # relative to the bag
    counts: dict[str, int]                 # topic -> messages
    topics: dict[str, tuple[str, str]]     # topic -> (msgtype, offered QoS YAML)
    start_ns: int
    end_ns: int

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


@dataclass
class ReindexResult:
    """The rewritten metadata.yaml, the files it lists and what was salvaged from where."""

    metadata: Path
    files: list[str]
    message_count: int
    notes: list[str] = field(default_factory=list)


def _order(path: Path) -> tuple:
    """Files in recording order: ``bag_2`` before ``bag_10``."""
    stem = path.name.split(".")[0]
    m = re.search(r"_(\d+)$", stem)
    return (stem[:m.start()] if m else stem, int(m.group(1)) if m else -1, path.name)


def _cut_files(bag: Path) -> set[str]:
    """The unfinished files an earlier reindex listed in metadata.yaml's custom_data."""
    try:
        info = yaml.safe_load((Path(bag) / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        return set(filter(None, str((info.get("custom_data") or {}).get(CUT_KEY, "")).split(",")))
    except (OSError, UnicodeDecodeError, yaml.YAMLError, TypeError, KeyError, AttributeError):
        return set()


def is_cut_short(bag: Path) -> bool:
    """Whether ``hwm reindex`` found ``bag`` cut short (an unfinished file; its metadata says so)."""
    return bool(_cut_files(bag))


def _is_bag(folder: Path) -> bool:
    return (folder / "metadata.yaml").is_file()


def folder_of_bags(path: Path) -> BagError | None:
    """The error to raise when ``path``, given as one bag, is a folder of bags (a data set)."""
    bags = sorted(p.name for p in path.iterdir() if p.is_dir() and _is_bag(p)) if path.is_dir() else []
    if _is_bag(path) or not bags:
        return None
    return BagError(f"{path}: not a bag but a folder of {len(bags)} bags ({', '.join(bags[:3])}"
                    f"{', ...' if len(bags) > 3 else ''}): a data set, to be given whole where one is asked for")


def unfinished_files(bag: Path, *, unseen: bool = False) -> list[Path]:
    """The recorder's open files (``<bag>/<stem>/<stem>.mcap``) that no top-level file replaces:
    a killed recording whose tail metadata.yaml does not list.  ``unseen``: only those that no
    reindex has looked at yet.  A folder with a metadata.yaml of its own is a bag, not an open
    file (``bag`` is then a folder of bags, a data set, and not a bag itself)."""
    seen = _cut_files(bag) if unseen else set()
    out = []
    for sub in sorted(p for p in bag.iterdir() if p.is_dir() and not _is_bag(p)):
        inner = sub / f"{sub.name}.mcap"
        if inner.is_file() and not (bag / inner.name).exists() and str(inner.relative_to(bag)) not in seen:
            out.append(inner)
    return sorted(out, key=_order)


def _complete_index(path: Path, rel: str) -> FileIndex | None:
    """The index of a complete MCAP (summary with statistics), else None."""
    try:
        with open(path, "rb") as fh:
            summary = make_reader(fh).get_summary()
    except Exception:      # any damage means "not complete": the file is salvaged instead
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    counts: dict[str, int] = {}
    topics: dict[str, tuple[str, str]] = {}
    for cid, ch in summary.channels.items():
        schema = summary.schemas.get(ch.schema_id)
        topics[ch.topic] = (schema.name if schema else "", ch.metadata.get("offered_qos_profiles", ""))
        counts[ch.topic] = counts.get(ch.topic, 0) + stats.channel_message_counts.get(cid, 0)
    return FileIndex(rel, counts, topics, stats.message_start_time, stats.message_end_time)


def _salvage(src: Path, dst: Path, rel: str) -> tuple[FileIndex | None, str]:
    """Copy every record of ``src`` up to its last complete chunk into a new indexed ``dst``
    (None: not one message came before the cut)."""
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    counts: dict[str, int] = {}
    topics: dict[str, tuple[str, str]] = {}
    by_id: dict[int, Channel] = {}
    schema_name: dict[int, str] = {}
    start, end, why = None, None, "the file ends cleanly"
    tmp = dst.with_name(f".{dst.name}.partial")
    try:
        with open(src, "rb") as fin, open(tmp, "wb") as fout:
            writer = Writer(fout, compression=CompressionType.NONE)
            writer.start(profile="ros2", library="hwm reindex")
            try:
                for record in StreamReader(fin, validate_crcs=True).records:
                    if isinstance(record, Schema):
                        schemas[record.id] = writer.register_schema(record.name, record.encoding, record.data)
                        schema_name[record.id] = record.name
                    elif isinstance(record, Channel):
                        if record.id not in channels:
                            channels[record.id] = writer.register_channel(
                                record.topic, record.message_encoding, schemas.get(record.schema_id, 0),
                                dict(record.metadata))
                            by_id[record.id] = record
                    elif isinstance(record, Message) and record.channel_id in channels:
                        ch = by_id[record.channel_id]
                        writer.add_message(channels[record.channel_id], record.log_time, record.data,
                                           record.publish_time, record.sequence)
                        counts[ch.topic] = counts.get(ch.topic, 0) + 1
                        topics[ch.topic] = (schema_name.get(ch.schema_id, ""),
                                            ch.metadata.get("offered_qos_profiles", ""))
                        start = record.log_time if start is None else min(start, record.log_time)
                        end = record.log_time if end is None else max(end, record.log_time)
            except Exception as exc:    # the cut-off tail: a partial chunk or record
                why = f"the rest ({type(exc).__name__}) is an unfinished chunk"
            writer.finish()
        if start is None or end is None:
            tmp.unlink()
            return None, why
        os.replace(tmp, dst)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return FileIndex(rel, counts, topics, start, end), why


def _bag_files(bag: Path) -> list[tuple[Path, Path]]:
    """(source, usable file) pairs: a top-level file is used as it is or via its salvaged copy,
    a recorder's open file via its top-level namesake."""
    pairs = []
    for f in sorted(bag.glob("*.mcap"), key=_order):
        if f.name.endswith(f"{SALVAGED}.mcap"):
            continue
        pairs.append((f, f))
    pairs += [(f, bag / f.name) for f in unfinished_files(bag)]
    return sorted(pairs, key=lambda p: _order(p[1]))


def _index_one(bag: Path, src: Path, usable: Path, notes: list[str], cut: list[str]) -> FileIndex | None:
    salvaged = usable.with_name(usable.name[:-len(".mcap")] + f"{SALVAGED}.mcap")
    if src == usable:
        done = _complete_index(src, src.name)
        if done is not None:
            return done
        if salvaged.exists():                        # salvaged by an earlier reindex
            done = _complete_index(salvaged, salvaged.name)
            if done is not None:
                cut.append(str(src.relative_to(bag)))
                return done
        target = salvaged
    else:                                            # the recorder's open file, in its folder
        done = _complete_index(src, usable.name)
        if done is not None:                         # closed, but killed before the move
            shutil.copyfile(src, usable.with_name(f".{usable.name}.partial"))
            os.replace(usable.with_name(f".{usable.name}.partial"), usable)
            notes.append(f"{src.relative_to(bag)}: complete; copied to {usable.name}")
            return done
        target = usable
    index, why = _salvage(src, target, target.name)
    cut.append(str(src.relative_to(bag)))
    if index is None:
        notes.append(f"{src.relative_to(bag)}: unfinished and holds no complete chunk (the writer was stopped "
                     "before it flushed its first 1 MiB chunk); nothing to salvage")
        return None
    notes.append(f"{src.relative_to(bag)}: unfinished; salvaged {index.message_count} messages into "
                 f"{target.name} ({why}; the original is kept)")
    return index


def _topic_metadata(topic: str, msgtype: str, qos_yaml: str) -> dict:
    store = typestore()
    return {"name": topic, "type": msgtype, "serialization_format": "cdr",
            "offered_qos_profiles": dump_qos_v9(parse_qos(qos_yaml)) if qos_yaml else [],
            "type_description_hash": store.hash_rihs01(msgtype) if msgtype in store.types else ""}


def reindex(bag: str | Path) -> ReindexResult:
    """Rebuild ``bag/metadata.yaml`` from every readable ``.mcap`` file of the bag."""
    bag = Path(bag)
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory")
    pairs = _bag_files(bag)
    if not pairs:
        raise folder_of_bags(bag) or BagError(f"{bag}: no .mcap files to index")
    notes: list[str] = []
    cut: list[str] = []
    files = [f for f in (_index_one(bag, src, usable, notes, cut) for src, usable in pairs) if f is not None]
    if not files:
        raise BagError(f"{bag}: no complete chunk to salvage in {', '.join(str(s.relative_to(bag)) for s, _ in pairs)} "
                       "(the writer was stopped before it flushed its first 1 MiB chunk)")
    old_path = bag / "metadata.yaml"
    old: dict = {}
    if old_path.exists():
        try:
            old = (yaml.safe_load(old_path.read_text()) or {}).get("rosbag2_bagfile_information") or {}
        except (OSError, UnicodeDecodeError, yaml.YAMLError, AttributeError):
            notes.append(f"{old_path}: unreadable; replaced")
    custom = dict(old.get("custom_data") or {})
    cut += _cut_files(bag)
    if cut:
        custom[CUT_KEY] = ",".join(sorted(set(cut)))
    counts: dict[str, int] = {}
    topics: dict[str, tuple[str, str]] = {}
    for f in files:
        for topic, n in f.counts.items():
            counts[topic] = counts.get(topic, 0) + n
        for topic, spec in f.topics.items():
            topics.setdefault(topic, spec)
    start, end = min(f.start_ns for f in files), max(f.end_ns for f in files)
    info = {
        "version": 9, "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start}, "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": sum(counts.values()),
        "topics_with_message_count": [{"topic_metadata": _topic_metadata(t, *topics[t]), "message_count": counts[t]}
                                      for t in topics],
        "compression_format": "", "compression_mode": "",
        "relative_file_paths": [f.path for f in files],
        "files": [{"path": f.path, "starting_time": {"nanoseconds_since_epoch": f.start_ns},
                   "duration": {"nanoseconds": f.end_ns - f.start_ns}, "message_count": f.message_count}
                  for f in files],
        # what rosbag2's reindex keeps too
        "custom_data": custom or None, "ros_distro": old.get("ros_distro", "rosbags"),
    }
    tmp = bag / ".metadata.yaml.partial"
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}, sort_keys=False))
    os.replace(tmp, old_path)
    return ReindexResult(old_path, [f.path for f in files], info["message_count"], notes)
