"""The one ROS 2 Jazzy type store and CDR (de)serialization used by bags and live nodes alike.

``Stores.LATEST`` is not Jazzy in rosbags 0.11, so the store is named explicitly.  rosbags
builds its message classes at run time, so messages and their classes are typed ``Any`` here.

rosbags' Jazzy store imports the definitions of every distro before it and builds a class for
each (~0.1 s of CPU, a tenth of ``hwm simulate``).  The types our writers write
(:data:`WRITER_TYPES` and what they contain) come from a store of just those, built from their
definitions as rosbags' Jazzy store holds them, which are kept in the user's cache directory
(keyed on the source of rosbags' Jazzy store; rebuilt from the full store when missing or unreadable).  Every
other type, and every reader that asks :func:`typestore` itself, gets the full store.
"""
from __future__ import annotations

import hashlib
import os
import pickle
import tempfile
from functools import cache
from pathlib import Path
from typing import Any

import rosbags.typesys
from rosbags.interfaces import Nodetype
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import normalize_fieldname
from rosbags.typesys.store import Typestore

from .errors import BagError
from .topics import (
    ACCEL_STAMPED,
    CLOCK_MSG,
    DIAGNOSTIC_ARRAY,
    IMU,
    JOINT_STATE,
    MARKER_ARRAY,
    POSE_STAMPED,
    STRING,
    TF_MESSAGE,
    TWIST_STAMPED,
    VECTOR3_STAMPED,
    WRENCH_STAMPED,
)

WRITER_TYPES = (STRING, POSE_STAMPED, TWIST_STAMPED, ACCEL_STAMPED, WRENCH_STAMPED, VECTOR3_STAMPED, IMU,
                JOINT_STATE, DIAGNOSTIC_ARRAY, CLOCK_MSG, TF_MESSAGE, MARKER_ARRAY)

_LITTLE_ENDIAN = b"\x00\x01"
_BIG_ENDIAN = b"\x00\x00"


@cache
def typestore() -> Typestore:
    """The Jazzy type store (built once)."""
    return get_typestore(Stores.ROS2_JAZZY)


def _dependencies(store: Typestore, msgtype: str, found: dict) -> None:
    if msgtype in found:
        return
    found[msgtype] = store.fielddefs[msgtype]
    for _, (node, arg) in found[msgtype][1]:
        if node == Nodetype.NAME:
            _dependencies(store, arg, found)
        elif node in (Nodetype.ARRAY, Nodetype.SEQUENCE) and arg[0][0] == Nodetype.NAME:
            _dependencies(store, arg[0][1], found)


def _writer_cache() -> Path:
    # keyed on the source of rosbags' Jazzy store, which holds the definitions: reading it costs
    # ~1 ms, rosbags' version from importlib.metadata ~30 ms of every bag write's start-up
    jazzy = Path(rosbags.typesys.__file__).parent / "stores" / "ros2_jazzy.py"
    key = hashlib.sha256(jazzy.read_bytes() + repr(WRITER_TYPES).encode()).hexdigest()[:16]
    base = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "hwm_sim" / "types"
    return base / f"jazzy-{key}.pickle"


@cache
def writer_typestore() -> Typestore:
    """A store of :data:`WRITER_TYPES` and the types they contain, as rosbags' Jazzy store defines them."""
    path = _writer_cache()
    try:
        fielddefs = pickle.loads(path.read_bytes())
        if not isinstance(fielddefs, dict) or not set(WRITER_TYPES) <= fielddefs.keys():
            raise ValueError(f"{path} lacks types")
    except Exception:     # missing, from an older writer, or damaged: rebuilt from rosbags' store
        fielddefs = {}
        for msgtype in WRITER_TYPES:
            _dependencies(typestore(), msgtype, fielddefs)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile(dir=path.parent, delete=False) as tmp:
                tmp.write(pickle.dumps(fielddefs))
            os.replace(tmp.name, path)
        except OSError:
            pass          # an unwritable cache only costs the full store's build next time
    store = Typestore()
    store.register(fielddefs)
    return store


def store_for(msgtype: str) -> Typestore:
    """The store that holds ``msgtype``: the writers' own if it is one of theirs, else the full one."""
    small = writer_typestore()
    return small if msgtype in small.fielddefs else typestore()


def message_fields(msgtype: str) -> list[tuple[str, tuple[Any, Any]]]:
    """``(name, (node type, argument))`` of each field, as rosbags' message definition holds them
    (read from the store's field definitions: its ``get_msgdef`` would first generate every CDR
    and ROS 1 (de)serializer of the type and of the types in it, which the fixed-layout path
    never calls and which were most of the layouts' first-use cost)."""
    return [(normalize_fieldname(name), desc) for name, desc in store_for(msgtype).fielddefs[msgtype][1]]


def msg_class(msgtype: str) -> Any:
    """Message class, e.g. ``msg_class('geometry_msgs/msg/Vector3')(x=1.0, y=0.0, z=0.0)``."""
    try:
        return store_for(msgtype).types[msgtype]
    except KeyError:
        raise BagError(f"message type {msgtype!r} is not a ROS 2 Jazzy type") from None


def serialize(msg: Any, msgtype: str | None = None) -> bytes:
    """Little-endian CDR with encapsulation header: what rclpy's ``publish(bytes)`` sends."""
    msgtype = msgtype or msg.__msgtype__
    return bytes(store_for(msgtype).serialize_cdr(msg, msgtype, little_endian=True))


def deserialize(data: bytes | memoryview, msgtype: str) -> Any:
    """Inverse of :func:`serialize`, also for CDR produced by Fast-DDS.

    rosbags' ``deserialize_cdr`` rejects more than 3 trailing bytes, but rmw_fastrtps
    serializes some types (e.g. JointState) into a buffer sized by its estimate, a few
    bytes longer than the content; those trailing bytes are tolerated here.
    """
    store = store_for(msgtype)
    head = bytes(data[:2])
    if len(data) < 4 or head not in (_LITTLE_ENDIAN, _BIG_ENDIAN):
        raise BagError(f"{msgtype}: not a CDR message (encapsulation {head.hex() or 'missing'})")
    msgdef = store.get_msgdef(msgtype)
    func = msgdef.deserialize_cdr_le if head == _LITTLE_ENDIAN else msgdef.deserialize_cdr_be
    try:
        message, _ = func(memoryview(data)[4:], 0, msgdef.cls, store)
    except Exception as exc:  # rosbags raises struct/Unicode/Value/Serde errors on short or bad bytes
        raise BagError(f"{msgtype}: cannot decode CDR message: {exc}") from exc
    return message
