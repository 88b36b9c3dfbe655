"""Writing rosbag2 bags (metadata v9, MCAP storage, CDR) that Jazzy, Foxglove and PlotJuggler open.

See ../shared/ROS2_NOTES.md section 2 for what those readers require and
:mod:`hwm_msgs_py.bag_file` for how a file is laid out.
"""
from __future__ import annotations

import shutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.lib.stride_tricks import as_strided

from hwm_sim.core.samples import RigSamples, TruthSamples

from .bag_file import BagFile, bag_info, write_metadata_yaml
from .contract import ContractError, run_epoch_ns, validate_run_info
from .convert import Series, check_rig, rig_series, run_info_msg, seconds_to_ns, truth_series
from .errors import BagError
from .mcap_file import MESSAGE_HEADER, message_headers, message_record
from .scene import Scene, tf_series, tf_static_msg, truth_mounts
from .topics import QOS_STREAM, ROBOT_DESCRIPTION, RUN_INFO, STRING, TF_STATIC, topic_spec
from .typestore import msg_class, serialize

_RAW = (bytes, bytearray, memoryview, np.ndarray)


class BagWriter:
    """One rosbag2 MCAP bag in one file, as a context manager.

    Entering writes ``/rig/run_info`` and ``/tf_static`` at ``start_ns``, so they come first
    both in the file and in time; later messages may not be logged before ``start_ns``.
    Topics are added on first use with the topic's offered QoS (reliable, keep-last 100,
    transient-local for the latched topics).  Leaving always closes the bag, also on an
    exception, so whatever a recorder got so far is indexed and readable.

    ``compress`` zstd-compresses MCAP chunks; rosbag2's per-message mode is never used
    because Jazzy's MCAP plugin rejects it.
    """

    def __init__(self, path: str | Path, run_info: Mapping, *, start_ns: int, tf_static: object | None = None,
                 compress: bool = False) -> None:
        self.path = Path(path)
        self.run_info = validate_run_info(run_info, str(self.path), writing=True)
        if int(start_ns) <= 0:
            raise BagError(f"{self.path}: start_ns must be > 0, got {start_ns}")
        self.start_ns = int(start_ns)
        self._tf_static = tf_static_msg(self.start_ns) if tf_static is None else tf_static
        self._compress = compress
        self.file: BagFile | None = None

    def __enter__(self) -> BagWriter:
        try:
            self.path.mkdir(parents=True)
        except FileExistsError:
            raise BagError(f"{self.path} exists already; a bag is only ever written into a new directory") from None
        self.file = BagFile(self.path / f"{self.path.name}.mcap", compress=self._compress)
        try:
            self.write(RUN_INFO, run_info_msg(self.run_info), self.start_ns)
            self.write(TF_STATIC, self._tf_static, self.start_ns)
        except BaseException:
            self._close()
            raise
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._close()

    def _close(self) -> None:
        file, self.file = self.file, None
        if file is not None:
            entry = file.close()
            write_metadata_yaml(self.path, bag_info([entry], file.topics.values()))

    def _open_file(self) -> BagFile:
        if self.file is None:
            raise BagError(f"{self.path}: bag is not open (use 'with BagWriter(...) as bag')")
        return self.file

    def connection(self, topic: str, msgtype: str | None = None) -> int:
        """The topic's channel id, added now if new; ``msgtype`` defaults to the known topic's type."""
        file = self._open_file()
        spec = topic_spec(topic)
        known = file.topics.get(topic)
        msgtype = msgtype or (known.msgtype if known else spec.msgtype if spec else None)
        if msgtype is None:
            raise BagError(f"{self.path}: topic {topic} is not a known topic; give its msgtype")
        if spec and spec.msgtype != msgtype:
            raise BagError(f"{self.path}: topic {topic} must carry {spec.msgtype}, not {msgtype}")
        return file.add_topic(topic, msgtype, [spec.qos if spec else QOS_STREAM])

    def write(self, topic: str, data: Any, log_ns: int, msgtype: str | None = None) -> None:
        """Log a message (rosbags object, or CDR bytes-like) on ``topic`` at ``log_ns``."""
        if isinstance(data, _RAW):
            cid = self.connection(topic, msgtype)
        else:
            cid = self.connection(topic, msgtype or data.__msgtype__)
            data = serialize(data, self._open_file().topics[topic].msgtype)
        self.write_raw(cid, int(log_ns), data)

    def write_raw(self, channel: int, log_ns: int, data: bytes | bytearray | memoryview | np.ndarray) -> None:
        """Hot path: CDR bytes on a channel from :meth:`connection`."""
        if log_ns < self.start_ns:
            raise BagError(f"{self.path}: log time {log_ns} ns is before the bag start {self.start_ns} ns "
                           "(run_info and tf_static must come first)")
        self._open_file().mcap.write(channel, log_ns, data if isinstance(data, (bytes, bytearray)) else bytes(data))


def _payload_rows(s: Series) -> np.ndarray | list[bytes]:
    """A series' messages as (n, size) CDR rows, or as a list of CDR bytes when sizes differ."""
    if isinstance(s.payload, np.ndarray) and s.payload.ndim == 2 and s.payload.dtype == np.uint8:
        return s.payload
    return [bytes(p) if isinstance(p, _RAW) else serialize(p, s.msgtype) for p in s.payload]


def _runs(offsets: np.ndarray) -> Iterable[tuple[int, int, int]]:
    """(first, stop, stride) of maximal stretches of rows whose offsets step evenly."""
    n = len(offsets)
    step = np.diff(offsets)
    changes = np.flatnonzero(step[1:] != step[:-1]) + 1      # step[r] differs from step[r - 1]
    first = 0
    while first < n:
        if first == n - 1:
            yield first, n, 1
            return
        k = np.searchsorted(changes, first + 1)
        last = int(changes[k]) if k < len(changes) else n - 1   # rows first..last step by step[first]
        yield first, last + 1, int(step[first])
        first = last + 1


def _message_records(series: list[Series], channels: list[int]) -> tuple[np.ndarray, ...]:
    """Every message of ``series`` as MCAP Message records in time order, in one buffer.

    Returns (records, channel, log_ns, offset) with one entry per message in file order.
    Ties in time keep the order of ``series``.  Rows of one series that land evenly spaced
    in the output (all series share their stamps: the usual case) are copied as one
    strided block, so the cost is a copy of the bytes, not a loop over messages.
    """
    rows = [_payload_rows(s) for s in series]
    counts = [len(s) for s in series]
    log_ns = np.concatenate([s.log_ns for s in series]).astype(np.int64)
    size = np.concatenate([np.full(len(r), MESSAGE_HEADER.itemsize + r.shape[1]) if isinstance(r, np.ndarray)
                           else MESSAGE_HEADER.itemsize + np.array([len(p) for p in r], dtype=np.int64)
                           for r in rows]).astype(np.int64)
    order = np.argsort(log_ns, kind="stable")
    ends = np.cumsum(size[order])
    start_sorted = ends - size[order]
    where = np.empty_like(start_sorted)
    where[order] = start_sorted                       # each message's offset, in series order
    records = np.empty(int(ends[-1]) if len(ends) else 0, np.uint8)
    base = 0
    for r, n, cid in zip(rows, counts, channels):
        at = where[base:base + n]
        stamps = log_ns[base:base + n]
        base += n
        if isinstance(r, list):
            for o, t, data in zip(at.tolist(), stamps.tolist(), r):
                rec = message_record(cid, t, data)
                records[o:o + len(rec)] = np.frombuffer(rec, np.uint8)
            continue
        head = message_headers(n, cid, stamps, r.shape[1]).view(np.uint8).reshape(n, MESSAGE_HEADER.itemsize)
        width = MESSAGE_HEADER.itemsize + r.shape[1]
        for a, b, stride in _runs(at):
            block = as_strided(records[at[a]:], shape=(b - a, width), strides=(stride, 1))
            block[:, :MESSAGE_HEADER.itemsize] = head[a:b]
            block[:, MESSAGE_HEADER.itemsize:] = r[a:b]
    channel = np.repeat(np.asarray(channels, np.uint16), counts)[order]
    return records, channel, log_ns[order].astype(np.uint64), start_sorted.astype(np.uint64)


# What writing one window of messages holds per message besides its CDR row and its record
# (31 bytes + the row): the index arrays _message_records builds (at most ten int64 at once).
_INDEX_BYTES = 10 * 8
# The bytes write_samples_bag holds at once for the window it writes: rows, records, index and
# the compressed chunks.
WRITE_WINDOW_BYTES = 32 << 20


@dataclass
class _Source:
    """Messages of one or more series that share their log times: ``series(rows)`` builds them."""

    log_ns: np.ndarray
    series: Callable[[slice], list[Series]]

    def bytes_per_message(self, compress: bool) -> int:
        """What a window holds per log time of this source (from its first row's messages); with
        ``compress`` also the record's compressed copy, at most its size (the chunks of a window
        are compressed at once and held until written)."""
        return sum(2 * len(row) + MESSAGE_HEADER.itemsize + _INDEX_BYTES
                   + (len(row) + MESSAGE_HEADER.itemsize if compress else 0)
                   for s in self.series(slice(0, 1)) for row in _payload_rows(s))


def _extra_source(s: Series) -> _Source:
    if len(s.payload) != len(s.log_ns):
        raise BagError(f"{s.topic}: {len(s.payload)} messages but {len(s.log_ns)} log times")
    log_ns = np.asarray(s.log_ns, dtype=np.int64)
    return _Source(log_ns, lambda rows: [Series(s.topic, s.msgtype, log_ns[rows], s.payload[rows])])


def _window_ns(sources: list[_Source], compress: bool) -> float:
    """The time span of one window: about WRITE_WINDOW_BYTES of what a window holds; the whole
    run at once if a source's log times are not in order (windows are cut by time)."""
    if any(np.any(np.diff(src.log_ns) < 0) for src in sources):
        return np.inf
    first = min(int(src.log_ns[0]) for src in sources)
    span = max(int(src.log_ns[-1]) for src in sources) - first + 1
    held = sum(len(src.log_ns) * src.bytes_per_message(compress) for src in sources)
    return max(1.0, span * WRITE_WINDOW_BYTES / held)


def _part(progress: Callable[[float], None] | None, k: int, n: int) -> Callable[[float], None] | None:
    """``progress`` of the whole for the k-th of n equal parts."""
    if progress is None:
        return None
    return lambda f: progress((k + f) / n)


def _write_window(bag: BagWriter, sources: list[_Source], lo_ns: int, hi_ns: int, more: bool,
                  progress: Callable[[float], None] | None) -> None:
    """The messages logged in [lo_ns, hi_ns) of every source, encoded and written in time order."""
    series = [s for src in sources
              for s in src.series(slice(*np.searchsorted(src.log_ns, [lo_ns, hi_ns]).tolist())) if len(s)]
    if series:
        records, channel, log_ns, offset = _message_records(series, [bag.connection(s.topic) for s in series])
        bag._open_file().mcap.write_records(records, channel, log_ns, offset, progress, more=more)


def write_samples_bag(path: str | Path, truth: TruthSamples | None, rig: RigSamples | None, run_info: Mapping,
                      extra_topics: Iterable[Series] = (), *, scene: Scene | None = None, compress: bool = False,
                      progress: Callable[[float], None] | None = None) -> Path:
    """Write a run's truth and rig samples (and any extra series) time-ordered into a new bag.

    Log time is each message's header stamp; truth stamps are run_info ``start_time_ns``
    (0 if it has none) plus the sample time.  ``/rig/run_info`` and ``/tf_static`` go first
    at the earliest stamp, then (with a ``scene``) ``/robot_description``.  Truth brings ``/tf``
    (the tub and drum frames).  Without a ``scene`` the mounts come from the truth and
    ``hwm_cabinet`` sits at the ``world`` origin (the floor height is the config's).
    Messages are encoded and written a time window at a time, so what the writer holds beside
    the samples is about WRITE_WINDOW_BYTES, whatever the run's length.
    ``progress(fraction)`` is called once per chunk.  On failure no
    partial bag is left at ``path``.  ``/clock`` is not recorded: ``ros2 bag play --clock``
    publishes its own, and two ``/clock`` publishers fight.
    """
    path = Path(path)
    if path.exists():
        raise BagError(f"{path} exists already; a bag is only ever written into a new directory")
    info = validate_run_info(run_info, str(path), writing=True)
    sources: list[_Source] = []
    if truth is not None and len(truth):
        epoch = run_epoch_ns(info)
        sources.append(_Source(seconds_to_ns(truth.t) + epoch, lambda rows: [
            *truth_series(truth, rows, epoch_ns=epoch), tf_series(truth, rows, epoch_ns=epoch)]))
    if rig is not None:
        if rig.run_info != info:
            raise ContractError(f"{path}: rig.run_info differs from the run_info given for the bag")
        check_rig(rig)          # all of it now, not window by window after half the bag is written
        if len(rig):
            sources.append(_Source(np.asarray(rig.stamp_ns, dtype=np.int64), lambda rows: rig_series(rig, rows)))
    sources += [_extra_source(s) for s in extra_topics if len(s)]
    if not sources:
        raise BagError(f"{path}: nothing to write (no truth, rig or extra samples)")

    start_ns = int(min(src.log_ns.min() for src in sources))
    end_ns = int(max(src.log_ns.max() for src in sources))
    window = _window_ns(sources, compress)
    n_windows = 1 if np.isinf(window) else int(np.ceil((end_ns + 1 - start_ns) / window))
    edges = [start_ns + int(k * window) for k in range(n_windows)] + [end_ns + 1]
    if scene is not None:
        tf_static = scene.tf_static_msg(start_ns)
    else:
        tf_static = tf_static_msg(start_ns, truth_mounts(truth) if truth is not None else None)
    try:
        with BagWriter(path, info, start_ns=start_ns, tf_static=tf_static, compress=compress) as bag:
            if scene is not None:
                bag.write(ROBOT_DESCRIPTION, msg_class(STRING)(data=scene.urdf()), start_ns)
            # every channel before the first message, in the order of the sources
            for src in sources:
                for s in src.series(slice(0, 1)):
                    bag.connection(s.topic, s.msgtype)
            if progress is not None:
                progress(0.0)
            for k in range(n_windows):
                _write_window(bag, sources, edges[k], edges[k + 1], more=k < n_windows - 1,
                              progress=_part(progress, k, n_windows))
    except BaseException:
        shutil.rmtree(path, ignore_errors=True)
        raise
    if progress is not None:
        progress(1.0)
    return path
