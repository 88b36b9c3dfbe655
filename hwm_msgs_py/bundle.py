"""Bundles: every message of a batch, of several topics, in one DDS message.

The lossless consumers (sensor_bridge, control_node, the recorder) take a producer's samples
from its bundle topic instead of one message per sample and topic.  At 1 kHz x ~20 topics
this is what keeps the live graph within a 2-core machine (one message per 10 ms batch
instead of ~200), and it separates the consumers that must lose nothing from what viewers
subscribe to: the per-sample topics are published only while someone subscribes to them
(see docs/ros.md, "QoS").

A bundle is a ``std_msgs/msg/UInt8MultiArray`` (empty layout) whose ``data`` holds parts, each
the messages of one topic, as the CDR bytes the topic itself carries::

    part := u16 len, topic (utf-8) | u16 len, type (utf-8) | u32 count | u32 size | messages
    messages := count x size bytes             (size > 0: every message has that size)
              | count x (u32 len, len bytes)   (size == 0)

little-endian.  Each message is padded with zeros to a multiple of 4 bytes, as Fast DDS delivers
it to another process, so a consumer gets from a bundle the very bytes the topic would have
given it.  The bundle topics live under ``/hwm_sim/`` (never recorded as such).
"""
from __future__ import annotations

import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .errors import HwmDataError

BUNDLE_TYPE = "std_msgs/msg/UInt8MultiArray"
TRUTH_BUNDLE = "/hwm_sim/truth_bundle"     # sim_node: truth topics, /clock, stability
RIG_BUNDLE = "/hwm_sim/rig_bundle"         # sensor_bridge: the /rig data topics

# CDR little-endian encapsulation; layout.dim = [] (u32 0), layout.data_offset = 0, then data's length
_HEAD = struct.Struct("<4sIII")
_ENCAPSULATION = b"\x00\x01\x00\x00"
_U16 = struct.Struct("<H")
_COUNT_SIZE = struct.Struct("<II")
_U32 = struct.Struct("<I")


@dataclass(frozen=True)
class BundlePart:
    """The messages of one topic in a bundle, in publishing order."""

    topic: str
    msgtype: str
    messages: list[bytes]


def _text(value: str) -> bytes:
    raw = value.encode()
    return _U16.pack(len(raw)) + raw


def pack_bundle(parts: Iterable[tuple[str, str, Sequence[bytes] | np.ndarray]]) -> bytes:
    """CDR of a bundle of ``(topic, type, messages)``; ``messages`` is a list of CDR bytes or a
    2-D uint8 array with one message per row (what :func:`~hwm_msgs_py.convert.truth_series` gives)."""
    chunks: list[bytes] = []
    for topic, msgtype, messages in parts:
        chunks += [_text(topic), _text(msgtype)]
        if isinstance(messages, np.ndarray):
            rows = np.ascontiguousarray(messages, dtype=np.uint8)
            if rows.shape[1] % 4:
                rows = np.pad(rows, ((0, 0), (0, -rows.shape[1] % 4)))
            chunks += [_COUNT_SIZE.pack(rows.shape[0], rows.shape[1]), rows.tobytes()]
        else:
            chunks.append(_COUNT_SIZE.pack(len(messages), 0))
            for m in messages:
                pad = -len(m) % 4
                chunks += [_U32.pack(len(m) + pad), bytes(m) + b"\0" * pad]
    payload = b"".join(chunks)
    return _HEAD.pack(_ENCAPSULATION, 0, 0, len(payload)) + payload


def unpack_bundle(data: bytes, source: str = "a bundle") -> list[BundlePart]:
    """The parts of a bundle's CDR; :class:`HwmDataError` naming ``source`` if it is not one."""
    view = memoryview(data)
    try:
        enc, dims, _, length = _HEAD.unpack_from(view, 0)
        if enc != _ENCAPSULATION or dims != 0 or _HEAD.size + length > len(view):
            raise ValueError("not a little-endian UInt8MultiArray with an empty layout")
        at, end = _HEAD.size, _HEAD.size + length
        parts = []
        while at < end:
            texts = []
            for _ in range(2):
                (n,) = _U16.unpack_from(view, at)
                texts.append(bytes(view[at + 2:at + 2 + n]).decode())
                at += 2 + n
            count, size = _COUNT_SIZE.unpack_from(view, at)
            at += _COUNT_SIZE.size
            messages = []
            for _ in range(count):
                if size:
                    n = size
                else:
                    (n,) = _U32.unpack_from(view, at)
                    at += _U32.size
                if at + n > end:
                    raise ValueError(f"part {texts[0]!r} runs past the end")
                messages.append(bytes(view[at:at + n]))
                at += n
            parts.append(BundlePart(texts[0], texts[1], messages))
    except (struct.error, ValueError, UnicodeDecodeError) as exc:
        raise HwmDataError(f"{source}: malformed bundle ({exc})") from None
    return parts
