"""Fields of many messages of one type as column arrays, to and from CDR bytes.

rosbags builds and serializes one message object at a time (about 10 us each), and a 15 s
run has ~300k messages.  Once a message's strings and sequence lengths are fixed (frame id,
joint names, ...) its CDR byte layout is fixed too: a prototype message gives the template
bytes (serialized by rosbags) and the offset of every numeric field, so N messages are the
rows of an (N, size) uint8 array filled column by column.  tests/test_bag_cdr.py checks the
bytes against rosbags' and rclpy's serializers.

Columns are keyed by dotted field path (``header.stamp.sec``, ``wrench.force.x``); fixed
arrays and sequences give 2-D columns (``orientation_covariance`` (N, 9), ``name`` (N, k)),
string fields are columns too, and a sequence of messages gives the columns of each position
(``transforms[0].transform.translation.x``).
"""
from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import numpy as np
from rosbags.interfaces import Nodetype

from .errors import BagError
from .typestore import deserialize, message_fields

_DTYPES = {
    "bool": "?", "byte": "u1", "char": "u1", "int8": "i1", "uint8": "u1",
    "int16": "<i2", "uint16": "<u2", "int32": "<i4", "uint32": "<u4",
    "int64": "<i8", "uint64": "<u8", "float32": "<f4", "float64": "<f8",
}
_HEADER = 4  # CDR encapsulation; alignment counts from the byte after it
_LITTLE_ENDIAN_HEADER = b"\x00\x01\x00\x00"    # CDR_LE, no options


def _fields(msg: Any, msgtype: str, prefix: str = "") -> Iterator[tuple[str, str, str, Any]]:
    """Leaves in CDR order as (kind, path, base type, value).

    kind is 'num' (scalar, or 1-D array for arrays/sequences), 'str', 'strs' (list of
    strings) or 'count' (the uint32 length in front of a sequence).
    """
    for name, (node, arg) in message_fields(msgtype):
        path, value = prefix + name, getattr(msg, name)
        if node == Nodetype.NAME:
            yield from _fields(value, arg, path + ".")
        elif node == Nodetype.BASE:
            yield ("str" if arg[0] == "string" else "num"), path, arg[0], value
        else:
            (subnode, subarg) = arg[0]
            if node == Nodetype.SEQUENCE:
                yield "count", path, "uint32", len(value)
            if subnode != Nodetype.BASE:
                # messages in a sequence (TFMessage.transforms): one column set per position
                for i, item in enumerate(value):
                    yield from _fields(item, subarg, f"{path}[{i}].")
            elif subarg[0] == "string":
                yield "strs", path, "string", list(value)
            else:
                yield "num", path, subarg[0], np.asarray(value)


def _align(pos: int, width: int) -> int:
    return -(-pos // width) * width


def _string_column(value: object, n: int) -> np.ndarray:
    return np.tile(np.asarray(value, dtype=str), (n, 1)) if isinstance(value, list) else np.full(n, value)


class FixedLayout:
    """CDR layout of messages that share the prototype's strings and sequence lengths.

    The template is the prototype's little-endian CDR, written here from the field walk that
    also gives the offsets (no rosbags serializer is generated for it: tests/test_bag_cdr.py
    checks the bytes against rosbags' and rclpy's)."""

    def __init__(self, prototype: object, msgtype: str) -> None:
        self.msgtype = msgtype
        # (offset, bytes) of every value, and the spans that must equal the template for a
        # message to have this layout: the encapsulation kind, string lengths and contents,
        # sequence counts.  Padding is not among them (Fast-CDR leaves it uninitialised).
        pieces: list[tuple[int, bytes]] = [(0, _LITTLE_ENDIAN_HEADER)]
        spans: list[tuple[int, int]] = [(0, 2)]

        def put(pos: int, data: bytes) -> int:     # a 4-aligned length or count and what follows it
            start = _HEADER + _align(pos, 4)
            pieces.append((start, data))
            spans.append((start, start + len(data)))
            return start - _HEADER + len(data)

        self._strings: dict[str, Any] = {}
        self._empty: dict[str, str] = {}
        names, formats, offsets = [], [], []
        pos = 0
        for kind, path, base, value in _fields(prototype, msgtype):
            if kind == "num":
                width, shape = np.dtype(_DTYPES[base]).itemsize, np.shape(value)
                if shape == (0,):  # rosbags (like Fast-CDR) does not align an empty sequence
                    self._empty[path] = _DTYPES[base]
                    continue
                pos = _align(pos, width)
                names.append(path)
                formats.append(np.dtype((_DTYPES[base], shape)) if shape else np.dtype(_DTYPES[base]))
                offsets.append(_HEADER + pos)
                pieces.append((_HEADER + pos, np.asarray(value, _DTYPES[base]).tobytes()))
                pos += width * int(np.prod(shape))
            elif kind == "count":
                pos = put(pos, np.uint32(value).tobytes())
            else:
                for item in value if kind == "strs" else [value]:
                    data = item.encode()
                    pos = put(pos, np.uint32(len(data) + 1).tobytes() + data + b"\0")
                self._strings[path] = value
        self.size = _HEADER + pos
        self.template = np.zeros(self.size, np.uint8)
        for at, data in pieces:
            self.template[at:at + len(data)] = np.frombuffer(data, np.uint8)
        self._structural = np.zeros(self.size, bool)
        for a, b in spans:
            self._structural[a:b] = True
        self._dtype = np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": self.size})

    @property
    def columns(self) -> list[str]:
        return list(self._dtype.names or ())

    def encode(self, n: int, columns: Mapping[str, object]) -> np.ndarray:
        """(n, size) uint8 rows, one CDR message each; fields not given keep the prototype's."""
        rows = np.tile(self.template, (n, 1))
        view = rows.view(self._dtype)[:, 0]
        for path, values in columns.items():
            if path not in (self._dtype.names or ()):
                raise KeyError(f"{self.msgtype} has no numeric field {path!r} (fields: {', '.join(self.columns)})")
            view[path] = values
        return rows

    def decode(self, rows: np.ndarray) -> dict[str, np.ndarray] | None:
        """Columns of (n, size) uint8 rows, or ``None`` if any row has another layout."""
        n = len(rows)
        if rows.shape[1:] != (self.size,):
            return None
        if not (rows[:, self._structural] == self.template[self._structural]).all():
            return None
        view = np.ascontiguousarray(rows).view(self._dtype)[:, 0]
        out = {path: view[path].copy() for path in self._dtype.names or ()}
        out.update({path: _string_column(value, n) for path, value in self._strings.items()})
        out.update({path: np.zeros((n, 0), dtype) for path, dtype in self._empty.items()})
        return out


def columns_from_messages(msgs: Sequence[object], msgtype: str) -> dict[str, np.ndarray]:
    """Columns of decoded messages; raises :class:`BagError` if a field changes length."""
    values: dict[str, list] = {}
    dtypes: dict[str, str | type] = {}
    for msg in msgs:
        for kind, path, base, value in _fields(msg, msgtype):
            if kind != "count":
                values.setdefault(path, []).append(value)
                dtypes[path] = str if kind in ("str", "strs") else _DTYPES[base]
    out = {}
    for path, column in values.items():
        if len(column) != len(msgs):
            raise BagError(f"{msgtype}: field {path!r} is in {len(column)} of {len(msgs)} messages (a sequence "
                           "changes length); read the messages instead of columns")
        try:
            out[path] = np.array(column, dtype=dtypes[path])
        except ValueError:
            raise BagError(f"{msgtype}: field {path!r} changes length between messages; "
                           "read the messages instead of columns") from None
    return out


def columns_from_cdr(raws: Sequence[bytes], msgtype: str) -> dict[str, np.ndarray]:
    """Columns of CDR messages: the fixed-layout fast path when the data allows, else per message."""
    if not raws:
        return {}
    layout = FixedLayout(deserialize(raws[0], msgtype), msgtype)
    size = layout.size
    # Writers may append padding (Fast-CDR sizes some buffers by estimate), so rows are cut.
    if all(len(raw) >= size for raw in raws):
        rows = np.frombuffer(b"".join(raw[:size] for raw in raws), np.uint8).reshape(len(raws), size)
        columns = layout.decode(rows)
        if columns is not None:
            return columns
    return columns_from_messages([deserialize(raw, msgtype) for raw in raws], msgtype)
