"""A rosbag2 MCAP bag written as a series of files, for live recording.

A file's index, summary and footer are written only when it closes, so a recorder that
crashes would lose the open file's index.  :class:`SplitBagWriter` closes the current file
whenever it reaches a size or a (log-time) duration and starts the next, and rewrites the
bag's ``metadata.yaml`` after each file closes; a crash then loses at most the open file's
index, and even that file holds every complete 1 MiB chunk already written (the MCAP
streaming reader reads them; ``ros2 bag reindex`` rebuilds it).

The open file is written in its own folder ``<bag>/<name>_<i>/`` and moved to
``<bag>/<name>_<i>.mcap`` when closed.

``/rig/run_info`` and ``/tf_static`` go first, once, into the first file (rosbag2 keeps
transient-local messages where they arrived; a reader of the whole bag finds them first).
"""
from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

from rosbags.interfaces import Qos

from .bag_file import BagFile, FileEntry, TopicEntry, bag_info, write_metadata_yaml
from .contract import SCHEMA, upgrade_run_info, validate_run_info
from .convert import received_run_info, run_info_msg
from .errors import BagError
from .scene import tf_static_msg
from .topics import QOS_LATCHED, RUN_INFO, STRING, TF_MESSAGE, TF_STATIC
from .typestore import serialize


class SplitBagWriter:
    """Open with :meth:`open`, declare topics with :meth:`add_topic`, :meth:`write`, :meth:`close`.

    ``run_info`` is the object, or the CDR bytes of a received ``/rig/run_info`` (kept as
    they are, after checking them).  ``max_file_bytes`` / ``max_file_duration_ns``: 0 = no
    limit of that kind.  ``compress`` zstd-compresses the MCAP chunks.
    """

    def __init__(self, path: str | Path, *, start_ns: int, run_info: Mapping | bytes | None = None,
                 tf_static: object | None = None, max_file_bytes: int = 0, max_file_duration_ns: int = 0,
                 compress: bool = False):
        self.path = Path(path)
        if int(start_ns) <= 0:
            raise BagError(f"{self.path}: start_ns must be > 0, got {start_ns}")
        self.start_ns = int(start_ns)
        self.run_info: dict | None
        self._run_info_cdr: bytes | None
        if isinstance(run_info, (bytes, bytearray, memoryview)):
            self._run_info_cdr = bytes(run_info)
            self.run_info = received_run_info(self._run_info_cdr, f"{self.path} {RUN_INFO}")
            if self.run_info["schema"] != SCHEMA:
                # live topics can only carry version 2 names, so what this bag holds is version 2
                self.run_info = upgrade_run_info(self.run_info)
                self._run_info_cdr = serialize(run_info_msg(self.run_info), STRING)
        else:
            self.run_info = None if run_info is None else validate_run_info(run_info, str(self.path), writing=True)
            self._run_info_cdr = None if self.run_info is None else serialize(run_info_msg(self.run_info), STRING)
        self.tf_static = tf_static_msg(self.start_ns) if tf_static is None else tf_static
        self.max_bytes, self.max_ns = int(max_file_bytes), int(max_file_duration_ns)
        self.compress = compress
        self.topics: dict[str, TopicEntry] = {}
        self.closed_files: list[FileEntry] = []
        self._file: BagFile | None = None
        self._index = 0
        self._bytes = 0
        self._first_ns: int | None = None

    @property
    def name(self) -> str:
        return self.path.name

    def open(self) -> SplitBagWriter:
        if self.path.exists():
            raise BagError(f"{self.path} exists already; a bag is only ever written into a new directory")
        self.path.mkdir(parents=True)
        self._open_file()
        if self._run_info_cdr is not None:
            self.add_topic(RUN_INFO, STRING, [QOS_LATCHED])
            self.write(RUN_INFO, self.start_ns, self._run_info_cdr)
        self.add_topic(TF_STATIC, TF_MESSAGE, [QOS_LATCHED])
        self.write(TF_STATIC, self.start_ns, serialize(self.tf_static, TF_MESSAGE))
        return self

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos]) -> None:
        known = self.topics.get(topic)
        if known is not None and known.msgtype != msgtype:
            raise BagError(f"{self.path}: topic {topic} already carries {known.msgtype}, not {msgtype}")
        self.topics[topic] = TopicEntry(topic, msgtype, list(offered_qos))

    def _stem(self) -> str:
        return f"{self.name}_{self._index}"

    def _open_file(self) -> None:
        # the open file lives in its own folder, so neither a reader of the bag nor
        # `ros2 bag reindex` mistakes it for a finished one
        aside = self.path / self._stem()
        aside.mkdir()
        self._file = BagFile(aside / f"{self._stem()}.mcap", compress=self.compress)
        self._bytes, self._first_ns = 0, None

    def write(self, topic: str, log_ns: int, data: bytes | memoryview) -> None:
        if self._file is None:
            raise BagError(f"{self.path}: bag is not open")
        entry = self.topics.get(topic)
        if entry is None:
            raise BagError(f"{self.path}: topic {topic} was not added (add_topic first)")
        log_ns = int(log_ns)
        if self._first_ns is not None and (
                (self.max_bytes and self._bytes >= self.max_bytes)
                or (self.max_ns and log_ns - self._first_ns >= self.max_ns)):
            self._close_file()
            self._open_file()
        cid = self._file.add_topic(topic, entry.msgtype, entry.qos)
        self._file.mcap.write(cid, log_ns, bytes(data))
        self._bytes += len(data) + 31          # MCAP message record overhead
        self._first_ns = log_ns if self._first_ns is None else min(self._first_ns, log_ns)

    def _close_file(self) -> None:
        file, self._file = self._file, None
        if file is None:
            return
        entry = file.close()
        os.replace(file.path, self.path / entry.path)
        file.path.parent.rmdir()
        self.closed_files.append(entry)
        self._index += 1
        for topic in self.topics.values():
            topic.message_count = sum(f.topics.get(topic.name, 0) for f in self.closed_files)
        recorded = [t for t in self.topics.values() if any(t.name in f.topics for f in self.closed_files)]
        write_metadata_yaml(self.path, bag_info(self.closed_files, recorded))

    def close(self) -> None:
        """Close the open file and write the final metadata.yaml (idempotent)."""
        if self._file is not None:
            self._close_file()

    def __enter__(self) -> SplitBagWriter:
        return self.open()

    def __exit__(self, *exc_info) -> None:
        self.close()
