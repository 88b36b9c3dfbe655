"""Bundles (hwm_msgs_py.bundle): the lossless consumers' path, without DDS."""
from __future__ import annotations

import numpy as np
import pytest

from hwm_msgs_py.bundle import BUNDLE_TYPE, pack_bundle, unpack_bundle
from hwm_msgs_py.convert import truth_series
from hwm_msgs_py.errors import HwmDataError
from hwm_msgs_py.live import clock_cdr
from hwm_msgs_py.typestore import deserialize
from hwm_sim.core.assembly import RunPlan, assemble_run
from hwm_sim.core.config import load_config
from hwm_sim.core.pipeline import profile_from_args


def _truth_series():
    cfg = load_config()
    run = assemble_run(cfg, RunPlan(profile_from_args(cfg), rate_hz=1000.0))
    return truth_series(run.simulator.advance(10), epoch_ns=5_000_000_000)


def test_a_bundle_carries_every_message_byte_for_byte():
    series = _truth_series()
    clocks = [clock_cdr(5_000_000_000 + k) for k in (1, 22)]
    parts = [(s.topic, s.msgtype, s.payload) for s in series] + [("/clock", "rosgraph_msgs/msg/Clock", clocks)]
    data = pack_bundle(parts)
    # a valid UInt8MultiArray to any CDR reader
    msg = deserialize(data, BUNDLE_TYPE)
    assert len(msg.layout.dim) == 0 and len(msg.data) == len(data) - 16
    got = unpack_bundle(data)
    assert [(p.topic, p.msgtype) for p in got] == [(t, m) for t, m, _ in parts]
    for s, part in zip(series, got):
        assert part.messages == [row.tobytes() for row in s.payload]
    assert got[-1].messages == clocks


def test_messages_come_out_padded_to_four_bytes_as_dds_delivers_them():
    odd = [b"\x00\x01\x00\x00abc", b"\x00\x01\x00\x00abcd"]
    part, = unpack_bundle(pack_bundle([("/t", "std_msgs/msg/String", odd)]))
    assert part.messages == [odd[0] + b"\0", odd[1]]
    rows = np.arange(14, dtype=np.uint8).reshape(2, 7)
    part, = unpack_bundle(pack_bundle([("/t", "std_msgs/msg/String", rows)]))
    assert part.messages == [bytes(r) + b"\0" for r in rows]


@pytest.mark.parametrize("cut", [3, 17, -1])
def test_a_damaged_bundle_is_a_named_error(cut):
    data = pack_bundle([(s.topic, s.msgtype, s.payload) for s in _truth_series()[:2]])
    bad = data[:cut]
    with pytest.raises(HwmDataError, match="from sim_node: malformed bundle"):
        unpack_bundle(bad, "from sim_node")


def test_not_a_bundle_is_refused():
    with pytest.raises(HwmDataError, match="malformed"):
        unpack_bundle(b"\x00\x01\x00\x00" + np.array([1, 0, 0], "<u4").tobytes())
