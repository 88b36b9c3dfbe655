"""TruthSamples / RigSamples rows to ROS messages, and the few one-off messages of a run.

The bulk converters return :class:`Series` whose payload rows are CDR bytes, ready for a
bag or for rclpy's ``publisher.publish(bytes(row))``; ``*_messages`` give rosbags message
objects of one row, decoded from those same bytes so both views always agree.
"""
from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np
from rosbags.interfaces import Nodetype

from hwm_sim.core.samples import RigSamples, TruthSamples

from .cdr_columns import FixedLayout
from .contract import ContractError, layout_elements, validate_run_info
from .errors import BagError
from .topics import (
    ACCEL_STAMPED,
    ACCELEROMETERS,
    CLOCK_MSG,
    DIAGNOSTIC_ARRAY,
    DRUM_JOINT,
    DRUM_STATE,
    FRAME_CABINET,
    IMU,
    JOINT_STATE,
    POSE_STAMPED,
    RIG_DRUM,
    RIG_LVDT,
    STABILITY,
    STRING,
    TUB_ACCEL,
    TUB_POSE,
    TUB_TWIST,
    TWIST_STAMPED,
    VECTOR3_STAMPED,
    WRENCH_STAMPED,
    element_wrench,
    is_valid_name,
    mount_frame,
    rig_accel,
    rig_loadcell,
)
from .typestore import deserialize, message_fields, msg_class


@dataclass(frozen=True)
class Series:
    """Messages of one topic: ``payload[i]`` (CDR bytes-like or a rosbags message) at ``log_ns[i]``."""

    topic: str
    msgtype: str
    log_ns: np.ndarray
    payload: Sequence | np.ndarray

    def __len__(self) -> int:
        return len(self.log_ns)


def seconds_to_ns(t: object) -> np.ndarray:
    """Stamps in ns of times in s; a zero stamp means "unset" in ROS and "none" in MCAP, so it is refused."""
    ns = np.rint(np.asarray(t, dtype=float) * 1e9)
    if ns.size and not (np.all(np.isfinite(ns)) and ns.min() > 0):
        raise ValueError("sample times must be finite and > 0 s (a zero stamp means 'unset' in ROS)")
    return ns.astype(np.int64)


def stamp_columns(ns: np.ndarray, prefix: str = "header.stamp") -> dict[str, np.ndarray]:
    sec, nanosec = np.divmod(np.asarray(ns, dtype=np.int64), 1_000_000_000)
    return {f"{prefix}.sec": sec, f"{prefix}.nanosec": nanosec}


def stamps_ns(columns: Mapping[str, np.ndarray], prefix: str = "header.stamp") -> np.ndarray:
    """Inverse of :func:`stamp_columns`."""
    return columns[f"{prefix}.sec"].astype(np.int64) * 1_000_000_000 + columns[f"{prefix}.nanosec"]


def time_msg(ns: int) -> object:
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return msg_class("builtin_interfaces/msg/Time")(sec=sec, nanosec=nanosec)


def header_msg(ns: int, frame_id: str) -> object:
    return msg_class("std_msgs/msg/Header")(stamp=time_msg(ns), frame_id=frame_id)


def zero_message(msgtype: str) -> Any:
    """A message with numbers 0, strings '' and sequences empty; quaternions are (0, 0, 0, 1),
    their ROS 2 default, because a zero quaternion is no rotation at all."""
    fields = {}
    for name, (node, arg) in message_fields(msgtype):
        if node == Nodetype.NAME:
            fields[name] = zero_message(arg)
        elif node == Nodetype.BASE:
            fields[name] = {"string": "", "bool": False, "float32": 0.0, "float64": 0.0}.get(arg[0], 0)
        else:
            (subnode, subarg), length = arg
            if subnode == Nodetype.BASE and subarg[0] != "string":
                fields[name] = np.zeros(length if node == Nodetype.ARRAY else 0, np.dtype(_numpy_type(subarg[0])))
            else:
                fields[name] = [zero_message(subarg) if subnode == Nodetype.NAME else ""] * (
                    length if node == Nodetype.ARRAY else 0)
    msg = msg_class(msgtype)(**fields)
    if msgtype == "geometry_msgs/msg/Quaternion":
        msg.w = 1.0
    return msg


def _numpy_type(base: str) -> str:
    return {"bool": "bool", "byte": "uint8", "char": "uint8"}.get(base, base)


@cache
def _layout(msgtype: str, frame_id: str) -> FixedLayout:
    proto = zero_message(msgtype)
    proto.header.frame_id = frame_id
    if msgtype == IMU:
        # sensor_msgs/Imu: covariance[0] = -1 marks an estimate as absent (no gyro, no attitude).
        proto.orientation_covariance[0] = -1.0
        proto.angular_velocity_covariance[0] = -1.0
    elif msgtype == JOINT_STATE:
        proto.name = [DRUM_JOINT]
        proto.position = np.zeros(1)
        proto.velocity = np.zeros(1)
    return FixedLayout(proto, msgtype)


def _xyz(prefix: str, values: np.ndarray, axes: str = "xyz") -> dict[str, np.ndarray]:
    return {f"{prefix}.{a}": values[:, i] for i, a in enumerate(axes)}


def _series(topic: str, msgtype: str, frame_id: str, ns: np.ndarray, columns: Mapping) -> Series:
    rows = _layout(msgtype, frame_id).encode(len(ns), {**stamp_columns(ns), **columns})
    return Series(topic, msgtype, ns, rows)


def _require_shape(owner: str, name: str, value: np.ndarray, shape: tuple) -> None:
    if np.shape(value) != shape:
        raise ValueError(f"{owner}.{name} has shape {np.shape(value)}, expected {shape}")


def _check_truth(truth: TruthSamples) -> None:
    n, e = len(truth.t), len(truth.element_names)
    for name, shape in (("pos", (n, 3)), ("quat_xyzw", (n, 4)), ("vel", (n, 3)), ("omega", (n, 3)),
                        ("acc", (n, 3)), ("alpha", (n, 3)), ("element_force", (n, e, 3)),
                        ("element_cabinet_points", (e, 3)), ("drum_angle", (n,)), ("drum_speed", (n,))):
        _require_shape("TruthSamples", name, getattr(truth, name), shape)
    bad = [name for name in truth.element_names if not is_valid_name(name)]
    if bad or len(set(truth.element_names)) != e:
        raise ValueError(f"TruthSamples.element_names must be unique ROS name tokens, got {truth.element_names}")


def truth_series(truth: TruthSamples, rows: slice = slice(None), epoch_ns: int = 0) -> list[Series]:
    """CDR rows of every per-sample truth topic (pose, twist, accel, element wrenches, drum),
    stamped ``epoch_ns`` (the run's start, run_info ``start_time_ns``) plus the sample time."""
    _check_truth(truth)
    ns = seconds_to_ns(truth.t[rows]) + int(epoch_ns)
    out = [
        _series(TUB_POSE, POSE_STAMPED, FRAME_CABINET, ns, {
            **_xyz("pose.position", truth.pos[rows]), **_xyz("pose.orientation", truth.quat_xyzw[rows], "xyzw")}),
        _series(TUB_TWIST, TWIST_STAMPED, FRAME_CABINET, ns, {
            **_xyz("twist.linear", truth.vel[rows]), **_xyz("twist.angular", truth.omega[rows])}),
        _series(TUB_ACCEL, ACCEL_STAMPED, FRAME_CABINET, ns, {
            **_xyz("accel.linear", truth.acc[rows]), **_xyz("accel.angular", truth.alpha[rows])}),
    ]
    force = truth.element_force[rows]
    for i, name in enumerate(truth.element_names):
        # The wrench acts at the attachment point, so it is given in that point's frame and
        # its torque about that point is zero.
        out.append(_series(element_wrench(name), WRENCH_STAMPED, mount_frame(name), ns,
                           _xyz("wrench.force", force[:, i])))
    out.append(_series(DRUM_STATE, JOINT_STATE, FRAME_CABINET, ns, {
        "position": truth.drum_angle[rows, None], "velocity": truth.drum_speed[rows, None]}))
    return out


def check_rig(rig: RigSamples, rows: slice = slice(None)) -> list[str]:
    """The layout's element names, once ``rig`` has the contract's shapes and finite ``rows``."""
    info = validate_run_info(rig.run_info, "RigSamples.run_info")
    elements = layout_elements(info["layout"])
    if set(rig.loadcell) != set(elements):
        raise ContractError(f"RigSamples.loadcell has {sorted(rig.loadcell)}, but layout {info['layout']} "
                            f"needs exactly {elements}")
    n = len(rig.stamp_ns)
    for name, value, shape in (*((f"loadcell[{e!r}]", rig.loadcell[e], (n,)) for e in elements),
                               ("lvdt", rig.lvdt, (n, 2)), ("accel", rig.accel, (n, len(ACCELEROMETERS), 3)),
                               ("drum_angle", rig.drum_angle, (n,)), ("drum_speed", rig.drum_speed, (n,))):
        _require_shape("RigSamples", name, value, shape)
        if not np.all(np.isfinite(value[rows])):
            raise ContractError(f"RigSamples.{name} has NaN or infinite values; the contract's readers reject them")
    return elements


def rig_series(rig: RigSamples, rows: slice = slice(None)) -> list[Series]:
    """CDR rows of every ``/rig`` data topic, exactly as ../shared/INTERFACES.md specifies."""
    elements = check_rig(rig, rows)
    ns = np.asarray(rig.stamp_ns[rows], dtype=np.int64)
    if ns.size and ns.min() <= 0:
        raise ValueError("RigSamples.stamp_ns must be > 0 (a zero stamp means 'unset' in ROS)")
    out = [_series(rig_loadcell(e), WRENCH_STAMPED, FRAME_CABINET, ns, {"wrench.force.x": rig.loadcell[e][rows]})
           for e in elements]
    out.append(_series(RIG_LVDT, VECTOR3_STAMPED, FRAME_CABINET, ns, _xyz("vector", rig.lvdt[rows], "xy")))
    accel = rig.accel[rows]
    out.extend(_series(rig_accel(k), IMU, FRAME_CABINET, ns, _xyz("linear_acceleration", accel[:, i]))
               for i, k in enumerate(ACCELEROMETERS))
    out.append(_series(RIG_DRUM, JOINT_STATE, FRAME_CABINET, ns, {
        "position": rig.drum_angle[rows, None], "velocity": rig.drum_speed[rows, None]}))
    return out


def _row_messages(series: list[Series]) -> dict[str, object]:
    return {s.topic: deserialize(s.payload[0], s.msgtype) for s in series}


def truth_messages(truth: TruthSamples, i: int) -> dict[str, object]:
    """rosbags message objects of truth row ``i``, by topic."""
    i = range(len(truth))[i]
    return _row_messages(truth_series(truth, slice(i, i + 1)))


def rig_messages(rig: RigSamples, i: int) -> dict[str, object]:
    """rosbags message objects of DAQ scan ``i``, by topic."""
    i = range(len(rig))[i]
    return _row_messages(rig_series(rig, slice(i, i + 1)))


def _plain(value: object) -> object:
    if isinstance(value, (np.generic, np.ndarray)):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} {value!r} has no JSON form")


def run_info_msg(run_info: Mapping) -> object:
    """``/rig/run_info``: the validated run_info as one JSON object (numpy values as plain numbers)."""
    info = validate_run_info(run_info, "run_info", writing=True)
    try:
        text = json.dumps(info, allow_nan=False, default=_plain)
    except (TypeError, ValueError) as exc:
        raise ContractError(f"run_info is not valid JSON: {exc}") from None
    return msg_class(STRING)(data=text)


def received_run_info(data: bytes, source: str) -> dict:
    """The run_info object in the CDR bytes of a received ``/rig/run_info``, checked against the
    contract (:class:`~hwm_msgs_py.errors.HwmDataError` naming ``source`` if it is not one)."""
    text = deserialize(bytes(data), STRING).data
    try:
        return validate_run_info(json.loads(text), source)
    except json.JSONDecodeError as exc:
        raise BagError(f"{source}: not valid JSON ({exc})") from None


def clock_msg(stamp_ns: int) -> object:
    return msg_class(CLOCK_MSG)(clock=time_msg(stamp_ns))


def stability_msg(stamp_ns: int, margins: Mapping[str, float]) -> object:
    """``/hwm/cabinet/stability``: one status listing each margin (> 0 = safe), ERROR once any is <= 0."""
    T = msg_class
    status = T("diagnostic_msgs/msg/DiagnosticStatus")
    exhausted = [name for name, value in margins.items() if not value > 0]
    return T(DIAGNOSTIC_ARRAY)(header=header_msg(stamp_ns, FRAME_CABINET), status=[status(
        level=status.ERROR if exhausted else status.OK,
        name="hwm_sim: cabinet stability",
        message=f"margin exhausted: {', '.join(exhausted)}" if exhausted else "stable",
        hardware_id=FRAME_CABINET,
        values=[T("diagnostic_msgs/msg/KeyValue")(key=name, value=f"{float(value):.9g}")
                for name, value in margins.items()],
    )])


def stability_series(stamp_ns: np.ndarray, margins: Mapping[str, np.ndarray]) -> Series:
    """:func:`stability_msg` for each stamp (margins: name -> (N,) values), for ``extra_topics``."""
    ns = np.asarray(stamp_ns, dtype=np.int64)
    msgs = [stability_msg(t, {name: values[i] for name, values in margins.items()}) for i, t in enumerate(ns)]
    return Series(STABILITY, DIAGNOSTIC_ARRAY, ns, msgs)
