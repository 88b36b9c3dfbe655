"""Live streams: the per-sample CDR messages of the truth and rig topics back into sample
chunks, plus the small messages only live nodes send (clock, damper commands, node status).

A node receives each topic separately and in its own time, so :class:`StampAligner` holds
what arrived and releases the stamps that every topic has delivered; a stamp that some
topic skipped is counted in ``incomplete`` (never silently merged).  Decoding uses one
cached :class:`~hwm_msgs_py.cdr_columns.FixedLayout` per topic: messages from our own nodes
all share it, anything else falls back to per-message decoding.
"""
from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from rosbags.interfaces import Nodetype

from hwm_sim.core.samples import RigSamples, TruthSamples

from .cdr_columns import FixedLayout, columns_from_cdr
from .contract import layout_elements
from .convert import clock_msg, header_msg, stamp_columns, stamps_ns
from .errors import HwmDataError
from .rig_assembly import rig_channels
from .topics import (
    ACCEL_STAMPED,
    ACCELEROMETERS,
    CLOCK,
    CLOCK_MSG,
    DIAGNOSTIC_ARRAY,
    DRUM_STATE,
    JOINT_STATE,
    MARKER_ARRAY,
    MARKERS,
    POSE_STAMPED,
    RIG_DRUM,
    RIG_LVDT,
    STABILITY,
    TF,
    TF_MESSAGE,
    TUB_ACCEL,
    TUB_POSE,
    TUB_TWIST,
    TWIST_STAMPED,
    WRENCH_STAMPED,
    element_wrench,
    rig_accel,
    rig_loadcell,
)
from .typestore import deserialize, message_fields, msg_class, serialize

# Semi-active damper commands: JointState with name = damper names and effort = friction
# level (N).  A damper left out, or a NaN effort, is passive; an empty message says "all
# passive" and still counts as a sign of life for sim_node's command timeout.
DAMPER_COMMAND = "/hwm/dampers/command"
DIAGNOSTICS = "/diagnostics"
# sensor_msgs/TimeReference from each consumer that must lose nothing (sensor_bridge, recorder):
# time_ref = the latest stamp it has taken, source = its node name; sim_node holds while one
# lags (hwm_sim.core.flow).  Outside /hwm and /rig, so it is never recorded.
PROGRESS = "/hwm_sim/consumer_progress"


def truth_channels(element_names: Sequence[str]) -> dict[str, str]:
    """Topic -> type of every per-sample truth topic sim_node publishes."""
    out = {TUB_POSE: POSE_STAMPED, TUB_TWIST: TWIST_STAMPED, TUB_ACCEL: ACCEL_STAMPED}
    out.update({element_wrench(e): WRENCH_STAMPED for e in element_names})
    out[DRUM_STATE] = JOINT_STATE
    return out


def truth_bundle_channels(element_names: Sequence[str]) -> dict[str, str]:
    """Topic -> type of everything in sim_node's bundle (:data:`~hwm_msgs_py.bundle.TRUTH_BUNDLE`): the
    truth topics, /tf, the markers, the stability diagnostics and /clock (last: state before the tick)."""
    return {**truth_channels(element_names), TF: TF_MESSAGE, MARKERS: MARKER_ARRAY, STABILITY: DIAGNOSTIC_ARRAY,
            CLOCK: CLOCK_MSG}


class ColumnDecoder:
    """CDR messages of one topic -> columns, with the layout of the last fast decode cached."""

    def __init__(self, msgtype: str):
        self.msgtype = msgtype
        self._layout: FixedLayout | None = None

    def __call__(self, raws: Sequence[bytes]) -> dict[str, np.ndarray]:
        layout = self._layout
        if layout is not None and all(len(r) == layout.size for r in raws):
            cols = layout.decode(np.frombuffer(b"".join(raws), np.uint8).reshape(len(raws), layout.size))
            if cols is not None:
                return cols
        cols = columns_from_cdr(raws, self.msgtype)
        self._layout = FixedLayout(deserialize(raws[0], self.msgtype), self.msgtype)
        return cols


class StampAligner:
    """Per-topic messages in, column chunks of the stamps all topics have out.

    Stamps come out strictly increasing.  A stamp a topic repeats, or one at or before what
    was already released, is discarded and counted in ``discarded`` (two publishers of one
    topic interleave like this); a stamp some topic skipped is counted in ``incomplete``.
    """

    def __init__(self, channels: Mapping[str, str]):
        self.channels = dict(channels)
        self._decoders = {t: ColumnDecoder(m) for t, m in channels.items()}
        self._raw: dict[str, list[bytes]] = {t: [] for t in channels}
        self._pending: dict[str, tuple[np.ndarray, dict[str, np.ndarray]] | None] = dict.fromkeys(channels)
        self.incomplete: dict[str, int] = dict.fromkeys(channels, 0)
        self.discarded: dict[str, int] = dict.fromkeys(channels, 0)
        self._released = -1        # the latest stamp released

    def add(self, topic: str, raws: Sequence[bytes]) -> None:
        self._raw[topic].extend(raws)

    def _decode(self) -> None:
        for topic, raws in self._raw.items():
            if not raws:
                continue
            cols = self._decoders[topic](raws)
            self._raw[topic] = []
            ns = stamps_ns(cols)
            old = self._pending[topic]
            if (old is None or not len(old[0])) and ns[0] > self._released and bool(np.all(ns[1:] > ns[:-1])):
                self._pending[topic] = (ns, cols)       # in order and new: what one publisher sends
                continue
            if old is not None:
                ns = np.concatenate([old[0], ns])
                cols = {k: np.concatenate([old[1][k], v]) for k, v in cols.items()}
            # sorted, each stamp once (its first arrival), nothing already released
            uniq, first = np.unique(ns, return_index=True)
            keep = first[uniq > self._released]
            self.discarded[topic] += len(ns) - len(keep)
            self._pending[topic] = (ns[keep], {k: v[keep] for k, v in cols.items()})

    def pop(self) -> tuple[np.ndarray, dict[str, dict[str, np.ndarray]]] | None:
        """(stamps, topic -> columns) of every stamp delivered on all topics, or None."""
        self._decode()
        pending = {t: p for t, p in self._pending.items() if p is not None and len(p[0])}
        if len(pending) < len(self._pending):
            return None
        first_ns = next(iter(pending.values()))[0]
        if all(np.array_equal(ns, first_ns) for ns, _ in pending.values()):
            # every topic delivered the same stamps (a bundle does): all of it goes out as it is
            for topic in pending:
                self._pending[topic] = None
            self._released = max(self._released, int(first_ns[-1]))
            return first_ns, {t: cols for t, (_, cols) in pending.items()}
        bound = min(int(ns[-1]) for ns, _ in pending.values())
        stamps = [ns[ns <= bound] for ns, _ in pending.values()]
        common = stamps[0]
        for upto in stamps[1:]:
            common = np.intersect1d(common, upto, assume_unique=True)
        out: dict[str, dict[str, np.ndarray]] = {}
        for topic, (ns, cols) in pending.items():
            done = ns <= bound
            take = done & np.isin(ns, common, assume_unique=True)
            self.incomplete[topic] += int(done.sum() - take.sum())
            out[topic] = {k: v[take] for k, v in cols.items()}
            rest = ~done
            self._pending[topic] = (ns[rest], {k: v[rest] for k, v in cols.items()})
        self._released = max(self._released, bound)
        if not len(common):
            return None
        return common, out


def _xyz(cols: Mapping[str, np.ndarray], prefix: str, axes: str = "xyz") -> np.ndarray:
    return np.stack([cols[f"{prefix}.{a}"] for a in axes], axis=1)


class TruthStream:
    """sim_node's truth topics -> :class:`TruthSamples` chunks (what sensor_bridge consumes)."""

    def __init__(self, element_names: Sequence[str], cabinet_points: np.ndarray, rest_force: np.ndarray,
                 epoch_ns: int = 0):
        """``epoch_ns``: the stamp of sim time 0 (sim_node's ``start_time_ns``)."""
        self.epoch_ns = int(epoch_ns)
        self.element_names = list(element_names)
        self.cabinet_points = np.asarray(cabinet_points, float)
        self.rest_force = np.asarray(rest_force, float)
        self.aligner = StampAligner(truth_channels(self.element_names))

    def add(self, topic: str, raws: Sequence[bytes]) -> None:
        self.aligner.add(topic, raws)

    def pop(self) -> TruthSamples | None:
        got = self.aligner.pop()
        if got is None:
            return None
        ns, c = got
        pose, twist, accel, drum = c[TUB_POSE], c[TUB_TWIST], c[TUB_ACCEL], c[DRUM_STATE]
        force = np.stack([_xyz(c[element_wrench(e)], "wrench.force") for e in self.element_names], axis=1)
        return TruthSamples(
            t=(ns - self.epoch_ns) * 1e-9, pos=_xyz(pose, "pose.position"),
            quat_xyzw=_xyz(pose, "pose.orientation", "xyzw"),
            vel=_xyz(twist, "twist.linear"), omega=_xyz(twist, "twist.angular"),
            acc=_xyz(accel, "accel.linear"), alpha=_xyz(accel, "accel.angular"),
            element_names=list(self.element_names), element_force=force,
            element_cabinet_points=self.cabinet_points, element_rest_force=self.rest_force,
            drum_angle=drum["position"][:, 0].copy(), drum_speed=drum["velocity"][:, 0].copy(),
        )


class RigStream:
    """The ``/rig`` data topics of a run -> :class:`RigSamples` chunks (what a controller sees)."""

    def __init__(self, run_info: Mapping):
        self.run_info = dict(run_info)
        self.elements = layout_elements(self.run_info["layout"])
        self.aligner = StampAligner(rig_channels(self.run_info["layout"]))

    @property
    def channels(self) -> dict[str, str]:
        return self.aligner.channels

    def add(self, topic: str, raws: Sequence[bytes]) -> None:
        self.aligner.add(topic, raws)

    def pop(self) -> RigSamples | None:
        got = self.aligner.pop()
        if got is None:
            return None
        ns, c = got
        drum = c[RIG_DRUM]
        return RigSamples(
            stamp_ns=ns, loadcell={e: c[rig_loadcell(e)]["wrench.force.x"] for e in self.elements},
            lvdt=_xyz(c[RIG_LVDT], "vector", "xy"),
            accel=np.stack([_xyz(c[rig_accel(k)], "linear_acceleration") for k in ACCELEROMETERS], axis=1),
            drum_angle=drum["position"][:, 0].copy(), drum_speed=drum["velocity"][:, 0].copy(),
            run_info=self.run_info,
        )


_CLOCK = FixedLayout(clock_msg(1), "rosgraph_msgs/msg/Clock")


def clock_cdr(stamp_ns: int) -> bytes:
    return _CLOCK.encode(1, stamp_columns(np.array([stamp_ns]), "clock"))[0].tobytes()


_STAMPS = ("std_msgs/msg/Header", "builtin_interfaces/msg/Time")


def stamp_offset(msgtype: str) -> int | None:
    """Where in a CDR message of ``msgtype`` the stamp it is logged at starts: 4 when its first field
    is a Header or a Time (stamped types, Clock), 8 when it is a sequence of such messages (TFMessage:
    the first transform's stamp), None for a type without a stamp."""
    fields = message_fields(msgtype)
    if not fields:
        return None
    _, (node, arg) = fields[0]
    if node == Nodetype.NAME:
        return 4 if arg in _STAMPS else None
    if node == Nodetype.SEQUENCE and arg[0][0] == Nodetype.NAME and stamp_offset(arg[0][1]) == 4:
        return 8
    return None


def header_stamp_ns(data: bytes, offset: int = 4) -> int | None:
    """The stamp at ``offset`` (see :func:`stamp_offset`), None when the message is too short to hold one
    (an empty sequence)."""
    if len(data) < offset + 8:
        return None
    sec = int.from_bytes(data[offset:offset + 4], "little", signed=True)
    return sec * 1_000_000_000 + int.from_bytes(data[offset + 4:offset + 8], "little")


def command_cdr(stamp_ns: int, commands: Mapping[str, float] | None) -> bytes:
    """The damper command message (JointState) for ``commands`` (None or empty: all passive)."""
    levels = dict(commands or {})
    msg = msg_class(JOINT_STATE)(
        header=header_msg(stamp_ns, ""), name=list(levels), position=np.zeros(0), velocity=np.zeros(0),
        effort=np.array([float(v) for v in levels.values()], dtype=np.float64))
    return serialize(msg, JOINT_STATE)


def command_from_cdr(data: bytes) -> dict[str, float]:
    """Damper name -> friction level (N); a negative level asks for that damper's passive law.

    A NaN or infinite level is an error (a broken controller), never a silent passive damper.
    """
    msg: Any = deserialize(data, JOINT_STATE)
    if len(msg.effort) != len(msg.name):
        raise HwmDataError(f"{DAMPER_COMMAND}: {len(msg.name)} names but {len(msg.effort)} efforts")
    bad = [n for n, e in zip(msg.name, msg.effort) if not np.isfinite(e)]
    if bad:
        raise HwmDataError(f"{DAMPER_COMMAND}: non-finite level for {', '.join(bad)}")
    return {n: float(e) for n, e in zip(msg.name, msg.effort) if e >= 0}


def status_cdr(stamp_ns: int, name: str, level: int, message: str, values: Mapping[str, object],
               hardware_id: str = "") -> bytes:
    """``/diagnostics`` DiagnosticArray with one status (level: 0 OK, 1 WARN, 2 ERROR, 3 STALE)."""
    T = msg_class
    status = T("diagnostic_msgs/msg/DiagnosticStatus")(
        level=int(level), name=name, message=message, hardware_id=hardware_id,
        values=[T("diagnostic_msgs/msg/KeyValue")(key=k, value=v if isinstance(v, str) else json.dumps(v))
                for k, v in values.items()])
    return serialize(T(DIAGNOSTIC_ARRAY)(header=header_msg(stamp_ns, ""), status=[status]), DIAGNOSTIC_ARRAY)


def status_values(data: bytes) -> tuple[str, int, str, dict[str, str]]:
    """(name, level, message, key -> value) of the first status of a DiagnosticArray."""
    msg: Any = deserialize(data, DIAGNOSTIC_ARRAY)
    st = msg.status[0]
    return st.name, int(st.level), st.message, {kv.key: kv.value for kv in st.values}


__all__ = ["DAMPER_COMMAND", "DIAGNOSTICS", "PROGRESS", "ColumnDecoder", "RigStream", "StampAligner",
           "TruthStream", "clock_cdr", "command_cdr", "command_from_cdr", "header_stamp_ns", "stamp_offset",
           "status_cdr", "status_values", "truth_channels"]
