"""Reading a bag for replay: its topics with type and offered QoS, then its messages in
log-time order as CDR bytes, from any start time.  Works on any rosbag2 bag (ours or
anyone's); what cannot be replayed is named, never skipped quietly.

Topics come out under contract version 2 names: a version 1 bag's ``/rig/accel/<n>`` (no
legal ROS 2 name) as ``/rig/accel_<n>``, and its run_info with ``"schema": "hwm-rig/2"``
(see :func:`~hwm_msgs_py.contract.upgrade_run_info`), so what goes live is one consistent version.
"""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rosbags.interfaces import Qos
from rosbags.rosbag2 import Reader

from .contract import SCHEMA, topic_from_bag, upgrade_run_info
from .convert import received_run_info, run_info_msg
from .errors import BagError, HwmDataError
from .topics import QOS_STREAM, RUN_INFO, STRING, topic_spec
from .typestore import serialize, typestore


@dataclass(frozen=True)
class BagTopic:
    name: str
    msgtype: str
    qos: Qos
    count: int


class BagReplay:
    """``with BagReplay(path, topics) as bag`` (or :meth:`open` / :meth:`close`): ``bag.topics``,
    ``bag.start_ns``, ``bag.messages(from_ns)``; ``bag.schema`` is the run_info's contract version
    (None: no usable run_info, ``bag.run_info_problem`` says why).  ``topics`` may use either version's names."""

    def __init__(self, path: str | Path, topics: Iterable[str] | None = None):
        self.path = Path(path)
        self.wanted = list(topics) if topics else None
        self._reader: Reader | None = None

    def __enter__(self) -> BagReplay:
        return self.open()

    def open(self) -> BagReplay:
        if not (self.path / "metadata.yaml").exists() and not self.path.is_file():
            raise BagError(f"{self.path}: not a rosbag2 bag (no metadata.yaml)")
        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except Exception as exc:  # rosbags raises many types on damaged files
            raise BagError(f"{self.path}: not a readable rosbag2 bag ({type(exc).__name__}: {exc})") from exc
        conns = self._reader.connections
        self.schema, self._run_info_cdr = self._read_schema(conns)
        self._live = {c.topic: topic_from_bag(c.topic, self.schema) for c in conns}
        present = set(self._live.values())
        if self.wanted is not None:
            self.wanted = [topic_from_bag(t, self.schema) for t in self.wanted]
            missing = [t for t in self.wanted if t not in present]
            if missing:
                raise BagError(f"{self.path}: no topic {', '.join(missing)} in this bag "
                               f"(it has {', '.join(sorted(present))})")
        store = typestore()
        self.topics: dict[str, BagTopic] = {}
        self.unknown: dict[str, str] = {}
        for c in conns:
            name = self._live[c.topic]
            if self.wanted is not None and name not in self.wanted:
                continue
            if c.msgtype not in store.types:
                self.unknown[name] = c.msgtype
                continue
            offered = getattr(c.ext, "offered_qos_profiles", None) or []
            spec = topic_spec(name)
            qos = offered[0] if offered else (spec.qos if spec else QOS_STREAM)
            have = self.topics.get(name)
            self.topics[name] = BagTopic(name, c.msgtype, qos, c.msgcount + (have.count if have else 0))
        self._conns = [c for c in conns if self._live[c.topic] in self.topics]
        self.start_ns = self._reader.start_time
        self.end_ns = self._reader.end_time
        return self

    def _read_schema(self, conns: list) -> tuple[str | None, bytes | None]:
        """The run_info's schema, and the CDR of its version 2 form when the bag is older (else None)."""
        info_conns = [c for c in conns if c.topic == RUN_INFO and c.msgtype == STRING]
        self.run_info_problem = f"no {RUN_INFO} of type {STRING}" if not info_conns else None
        if not info_conns:
            return None, None
        try:
            _, _, data = next(self._opened().messages(connections=info_conns))
            info = received_run_info(data, f"{self.path} {RUN_INFO}")
        except StopIteration:
            self.run_info_problem = f"{RUN_INFO} has no message"
            return None, None
        except HwmDataError as exc:
            self.run_info_problem = str(exc)
            return None, None
        if info["schema"] == SCHEMA:
            return SCHEMA, None
        return info["schema"], serialize(run_info_msg(upgrade_run_info(info)), STRING)

    def __exit__(self, *exc_info) -> None:
        self.close()

    def close(self) -> None:
        if self._reader is not None:
            self._reader.close()
            self._reader = None

    def _opened(self) -> Reader:
        if self._reader is None:
            raise BagError(f"{self.path}: the bag is not open (use 'with BagReplay(...)')")
        return self._reader

    def messages(self, from_ns: int | None = None) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time ns, CDR bytes) in log-time order, from ``from_ns`` on."""
        reader = self._opened()
        try:
            for conn, log_ns, data in reader.messages(connections=self._conns, start=from_ns):
                if conn.topic == RUN_INFO and self._run_info_cdr is not None:
                    data = self._run_info_cdr
                yield self._live[conn.topic], log_ns, data
        except Exception as exc:  # rosbags raises many types on damaged files
            raise BagError(f"{self.path}: damaged bag, reading messages failed ({type(exc).__name__}: {exc})") from exc
