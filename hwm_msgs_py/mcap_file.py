"""MCAP files written the way rosbag2's Jazzy MCAP storage plugin writes them, fast.

Layout (https://mcap.dev/spec, ../shared/ROS2_NOTES.md section 2.2): magic, Header (profile
``ros2``), chunks of ~1 MiB (optionally zstd) each followed by its MessageIndex records, the
Metadata records, DataEnd, then the summary: Schema, Channel, Statistics, ChunkIndex and
MetadataIndex records, SummaryOffsets and the Footer.  Schema and Channel records also go
into the first chunk that follows them, as rosbags and the mcap C++ writer do, so a reader
of the data section alone (a file cut short by a crash) still knows every channel.

Two ways in: :meth:`McapFile.write` appends one message (a recorder, ~1 us each), and
:meth:`McapFile.write_records` takes many ready-made Message records as one buffer and
cuts it into chunks without touching the bytes again (``hwm simulate``, millions of
messages per second).  As in rosbag2, message sequence numbers are 0 and chunk and data
CRCs are not computed (0 = "not computed" in the spec); the summary CRC is.
"""
from __future__ import annotations

import contextlib
import os
import struct
import zlib
from collections.abc import Callable, Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from itertools import pairwise
from pathlib import Path

import numpy as np

from .errors import BagError

MAGIC = b"\x89MCAP0\r\n"
CHUNK_SIZE = 1 << 20                # uncompressed bytes per chunk, rosbags' choice
COMPRESSIONS = ("", "zstd")
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, 0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA = 0x07, 0x08, 0x0B, 0x0C
OP_METADATA_INDEX, OP_SUMMARY_OFFSET, OP_DATA_END = 0x0D, 0x0E, 0x0F

# A Message record: opcode, record length, then channel id, sequence, log and publish time.
MESSAGE_HEADER = np.dtype({"names": ["op", "length", "channel", "sequence", "log_time", "publish_time"],
                           "formats": ["u1", "<u8", "<u2", "<u4", "<u8", "<u8"],
                           "offsets": [0, 1, 9, 11, 15, 23], "itemsize": 31})
_MESSAGE_FIXED = MESSAGE_HEADER.itemsize - 9     # record length = this + data length
_INDEX_ENTRY = np.dtype([("log_time", "<u8"), ("offset", "<u8")])
_NO_TIME = 2**64 - 1
_Records = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]     # records, channel, log_ns, offset


def _string(text: str | bytes) -> bytes:
    data = text.encode() if isinstance(text, str) else bytes(text)
    return struct.pack("<I", len(data)) + data


def _string_map(items: Mapping[str, str]) -> bytes:
    body = b"".join(_string(k) + _string(v) for k, v in items.items())
    return struct.pack("<I", len(body)) + body


def _record(op: int, body: bytes) -> bytes:
    return struct.pack("<BQ", op, len(body)) + body


def message_headers(n: int, channel: int, log_ns: np.ndarray, data_size: int) -> np.ndarray:
    """(n,) Message record headers of ``n`` messages of ``data_size`` bytes on ``channel``."""
    head = np.zeros(n, MESSAGE_HEADER)
    head["op"] = OP_MESSAGE
    head["length"] = _MESSAGE_FIXED + data_size
    head["channel"] = channel
    head["log_time"] = log_ns
    head["publish_time"] = log_ns
    return head


def message_record(channel: int, log_ns: int, data: bytes | bytearray | memoryview) -> bytes:
    """One Message record (sequence 0, publish time = log time, as rosbag2 writes them)."""
    return struct.pack("<BQHIQQ", OP_MESSAGE, _MESSAGE_FIXED + len(data), channel, 0, log_ns, log_ns) + data


def _workers() -> int:
    """Threads for chunk compression: the cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1


def _zstd() -> Callable[[bytes | memoryview], bytes]:
    try:
        from compression import zstd  # Python >= 3.14
    except ImportError:
        from backports import zstd  # what rosbags uses below 3.14
    return zstd.compress


@dataclass
class _ChunkInfo:
    start: int
    end: int
    offset: int
    length: int
    index_offsets: dict[int, int]
    index_length: int
    compressed_size: int
    uncompressed_size: int


@dataclass
class FileStats:
    """What a closed file holds: message count per channel id, first and last log time."""

    counts: dict[int, int] = field(default_factory=dict)
    start_ns: int = _NO_TIME
    end_ns: int = 0

    @property
    def message_count(self) -> int:
        return sum(self.counts.values())


class McapFile:
    """An MCAP file being written; :meth:`close` writes the summary and footer.

    ``compression`` is ``""`` or ``"zstd"`` (chunk compression, which rosbag2's MCAP plugin
    reads; its per-message compression it rejects).
    """

    def __init__(self, path: str | Path, *, compression: str = "", library: str = "hwm_sim",
                 chunk_size: int = CHUNK_SIZE) -> None:
        if compression not in COMPRESSIONS:
            raise BagError(f"{path}: compression {compression!r} is not one of {', '.join(map(repr, COMPRESSIONS))}")
        self.path = Path(path)
        self.compression = compression
        self._compress = _zstd() if compression else None
        self.chunk_size = chunk_size
        try:
            self._file = self.path.open("xb")
        except FileExistsError:
            raise BagError(f"{self.path} exists already; not overwriting it") from None
        self._pos = 0
        self._put(MAGIC + _record(OP_HEADER, _string("ros2") + _string(library)))
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._chunks: list[_ChunkInfo] = []
        self._metadata: list[tuple[int, int, str]] = []
        self.stats = FileStats()
        self._buf = bytearray()                  # the open chunk (streaming writes)
        self._index: list[tuple[int, int, int]] = []
        # the last, not yet full chunk of write_records(..., more=True): records, channel, log_ns, offset
        self._tail: _Records | None = None

    # ---- records ---------------------------------------------------------------------
    def _put(self, data: bytes | memoryview) -> None:
        self._file.write(data)
        self._pos += len(data)

    def add_schema(self, name: str, encoding: str, data: str) -> int:
        sid = len(self._schemas) + 1
        rec = _record(OP_SCHEMA, struct.pack("<H", sid) + _string(name) + _string(encoding) + _string(data))
        self._schemas.append(rec)
        self._buf += rec
        return sid

    def add_channel(self, topic: str, schema_id: int, message_encoding: str, metadata: Mapping[str, str]) -> int:
        cid = len(self._channels) + 1
        rec = _record(OP_CHANNEL, struct.pack("<HH", cid, schema_id) + _string(topic) + _string(message_encoding)
                      + _string_map(metadata))
        self._channels.append(rec)
        self.stats.counts[cid] = 0
        self._buf += rec
        return cid

    def add_metadata(self, name: str, items: Mapping[str, str]) -> None:
        """A Metadata record (rosbag2 keeps its ``serialized_metadata`` in one named ``rosbag2``)."""
        self.flush()
        rec = _record(OP_METADATA, _string(name) + _string_map(items))
        self._metadata.append((self._pos, len(rec), name))
        self._put(rec)

    # ---- messages ----------------------------------------------------------------------
    def write(self, channel: int, log_ns: int, data: bytes | bytearray | memoryview) -> None:
        """Append one message; the chunk is written out once it holds ``chunk_size`` bytes."""
        self._index.append((channel, log_ns, len(self._buf)))
        self._buf += message_record(channel, log_ns, data)
        if len(self._buf) >= self.chunk_size:
            self.flush()

    def write_records(self, records: np.ndarray, channel: np.ndarray, log_ns: np.ndarray, offset: np.ndarray,
                      progress: Callable[[float], None] | None = None, more: bool = False) -> None:
        """Many Message records, back to back in ``records`` (uint8), in file order.

        ``channel``, ``log_ns`` and ``offset`` give each record's channel id, log time and
        start in ``records``.  The open chunk is written first; ``records`` is then cut at
        record starts into chunks of at least ``chunk_size`` bytes (but the last), compressed on
        worker threads (zstd releases the GIL, so the chunks compress on every core while this
        thread writes the ones done, in order).  With ``more`` the last, partly filled chunk is
        held back and continued by the next call, so a bag written window by window has the
        same full chunks as one written at once.  ``progress(fraction)`` is called after each chunk.
        """
        if not len(offset):
            return
        if self._tail is None:
            self.flush()
        else:
            # the held-back chunk takes the first records, up to where a chunk started with it ends
            tail, self._tail = self._tail, None
            k = int(np.searchsorted(offset, self.chunk_size - len(tail[0])))
            lo = int(offset[k]) if k < len(offset) else len(records)
            head = _joined(tail, (records[:lo], channel[:k], log_ns[:k], offset[:k]))
            if k == len(offset) and more:
                self._tail = head
                return
            self._chunk(memoryview(head[0].data), *head[1:])
            records, channel, log_ns, offset = records[lo:], channel[k:], log_ns[k:], offset[k:] - lo
            if not len(offset):
                return
        total = len(records)
        # each chunk ends at the first record starting chunk_size or more after its own start
        bounds = [0]
        while (cut := int(np.searchsorted(offset, offset[bounds[-1]] + self.chunk_size))) < len(offset):
            bounds.append(cut)
        bounds.append(len(offset))
        view = memoryview(records.data)
        pieces = [(a, b, int(offset[a]), int(offset[b]) if b < len(offset) else total) for a, b in pairwise(bounds)]
        if more:
            # held back, and copied so that the caller's buffer is freed before its next one is built
            a, _, lo, _ = pieces.pop()
            self._tail = (records[lo:].copy(), channel[a:].copy(), log_ns[a:].copy(), offset[a:] - lo)
        compress = self._compress
        with contextlib.ExitStack() as stack:
            if compress is None or not pieces:
                payloads: Iterable[bytes | memoryview] = (view[lo:hi] for _, _, lo, hi in pieces)
            else:
                workers = ThreadPoolExecutor(max_workers=min(len(pieces), _workers()))
                stack.callback(workers.shutdown, cancel_futures=True)     # an error stops the queued ones
                payloads = workers.map(compress, [view[lo:hi] for _, _, lo, hi in pieces])
            for (a, b, lo, hi), payload in zip(pieces, payloads):
                self._put_chunk(hi - lo, payload, channel[a:b], log_ns[a:b], offset[a:b] - lo)
                if progress is not None:
                    progress(hi / total)

    def flush(self) -> None:
        """Write what is held back (a chunk of :meth:`write_records` to be continued, the open chunk)."""
        if self._tail is not None:
            tail, self._tail = self._tail, None
            self._chunk(memoryview(tail[0].data), *tail[1:])
        if not self._buf:
            return
        if self._index:
            chan, log, off = (np.array(v, dtype=d) for v, d in zip(zip(*self._index), ("<u2", "<u8", "<u8")))
        else:
            chan, log, off = np.zeros(0, "<u2"), np.zeros(0, "<u8"), np.zeros(0, "<u8")
        data, self._buf, self._index = bytes(self._buf), bytearray(), []
        self._chunk(data, chan, log, off)

    def _chunk(self, data: bytes | memoryview, channel: np.ndarray, log_ns: np.ndarray, offset: np.ndarray) -> None:
        self._put_chunk(len(data), self._compress(data) if self._compress else data, channel, log_ns, offset)

    def _put_chunk(self, size: int, payload: bytes | memoryview, channel: np.ndarray, log_ns: np.ndarray,
                   offset: np.ndarray) -> None:
        """A Chunk record of ``size`` uncompressed bytes (``payload``: as stored), then its MessageIndex records."""
        start, end = (int(log_ns.min()), int(log_ns.max())) if len(log_ns) else (0, 0)
        chunk_at = self._pos
        head = struct.pack("<QQQI", start, end, size, 0) + _string(self.compression) + struct.pack(
            "<Q", len(payload))
        self._put(struct.pack("<BQ", OP_CHUNK, len(head) + len(payload)) + head)
        self._put(payload)
        chunk_len = self._pos - chunk_at
        index_offsets: dict[int, int] = {}
        if len(channel):
            order = np.argsort(channel, kind="stable")
            ids, first = np.unique(channel[order], return_index=True)
            entries = np.empty(len(order), _INDEX_ENTRY)
            entries["log_time"] = log_ns[order]
            entries["offset"] = offset[order]
            for cid, a, b in zip(ids.tolist(), first.tolist(), [*first[1:].tolist(), len(order)]):
                body = entries[a:b].tobytes()
                index_offsets[cid] = self._pos
                self._put(_record(OP_MESSAGE_INDEX, struct.pack("<HI", cid, len(body)) + body))
                self.stats.counts[cid] += b - a
            self.stats.start_ns = min(self.stats.start_ns, start)
            self.stats.end_ns = max(self.stats.end_ns, end)
        self._chunks.append(_ChunkInfo(start, end, chunk_at, chunk_len, index_offsets,
                                       self._pos - chunk_at - chunk_len, len(payload), size))

    # ---- summary ------------------------------------------------------------------------
    def close(self) -> FileStats:
        """Write the open chunk, DataEnd, the summary and the footer; returns the file's statistics."""
        self.flush()
        self._put(_record(OP_DATA_END, struct.pack("<I", 0)))
        summary_start = self._pos
        groups: list[tuple[int, int, int]] = []
        summary = bytearray()

        def group(op: int, records: list[bytes]) -> None:
            if records:
                groups.append((op, summary_start + len(summary), sum(map(len, records))))
                summary.extend(b"".join(records))

        group(OP_SCHEMA, self._schemas)
        group(OP_CHANNEL, self._channels)
        stats = self.stats
        counts = b"".join(struct.pack("<HQ", cid, n) for cid, n in sorted(stats.counts.items()))
        group(OP_STATISTICS, [_record(OP_STATISTICS, struct.pack(
            "<QHIIIIQQI", stats.message_count, len(self._schemas), len(self._channels), 0, len(self._metadata),
            len(self._chunks), stats.start_ns if stats.message_count else 0, stats.end_ns, len(counts)) + counts)])
        group(OP_CHUNK_INDEX, [_record(OP_CHUNK_INDEX, struct.pack("<QQQQ", c.start, c.end, c.offset, c.length)
                                       + _chunk_index_map(c.index_offsets) + struct.pack("<Q", c.index_length)
                                       + _string(self.compression)
                                       + struct.pack("<QQ", c.compressed_size, c.uncompressed_size))
                               for c in self._chunks])
        group(OP_METADATA_INDEX, [_record(OP_METADATA_INDEX, struct.pack("<QQ", at, length) + _string(name))
                                  for at, length, name in self._metadata])
        offsets_start = summary_start + len(summary)
        for op, at, length in groups:
            summary.extend(_record(OP_SUMMARY_OFFSET, struct.pack("<BQQ", op, at, length)))
        footer_head = struct.pack("<BQQQ", OP_FOOTER, 20, summary_start, offsets_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        self._put(bytes(summary) + footer_head + struct.pack("<I", crc) + MAGIC)
        self._file.close()
        return stats

    def abort(self) -> None:
        """Close the file as it is (no summary): for a failed write that removes it anyway."""
        self._file.close()


def _joined(first: _Records, second: _Records) -> _Records:
    """Two runs of records as one, the second after the first."""
    records, channel, log_ns, offset = (np.concatenate([a, b]) for a, b in zip(first, second))
    offset[len(first[3]):] += np.uint64(len(first[0]))
    return records, channel, log_ns, offset


def _chunk_index_map(offsets: Mapping[int, int]) -> bytes:
    body = b"".join(struct.pack("<HQ", cid, at) for cid, at in offsets.items())
    return struct.pack("<I", len(body)) + body
