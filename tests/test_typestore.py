"""The bag writers' own small type store against rosbags' Jazzy store, and its cache."""
from __future__ import annotations

import pickle

import pytest

from hwm_msgs_py import typestore as ts


def test_writer_types_match_the_jazzy_store():
    small, full = ts.writer_typestore(), ts.typestore()
    assert small is not full
    for msgtype in ts.WRITER_TYPES:
        assert small.generate_msgdef(msgtype, ros_version=2) == full.generate_msgdef(msgtype, ros_version=2)
        assert small.hash_rihs01(msgtype) == full.hash_rihs01(msgtype)
        assert ts.store_for(msgtype) is small
    assert ts.store_for("nav_msgs/msg/Odometry") is full      # any other type: the full store


@pytest.mark.parametrize("content", [b"", b"not a pickle", pickle.dumps({"std_msgs/msg/String": None})])
def test_damaged_cache_is_rebuilt(tmp_path, monkeypatch, content):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    path = ts._writer_cache()
    path.parent.mkdir(parents=True)
    path.write_bytes(content)
    ts.writer_typestore.cache_clear()
    try:
        store = ts.writer_typestore()
        assert set(ts.WRITER_TYPES) <= store.fielddefs.keys()
        assert set(ts.WRITER_TYPES) <= pickle.loads(path.read_bytes()).keys()
    finally:
        ts.writer_typestore.cache_clear()
