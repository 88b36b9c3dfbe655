"""read_rig_bag / read_dataset on bags written by someone else, and on bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from msgs_fixtures import make_rig, make_run_info, make_truth
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from hwm_msgs_py.bag import write_samples_bag
from hwm_msgs_py.contract import ContractError
from hwm_msgs_py.errors import BagError
from hwm_msgs_py.rig_reader import list_topics, read_dataset, read_rig_bag, read_topics

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
START_NS = 1_700_000_000_250_000_000
N = 200


def _header(ns, frame="hwm_cabinet"):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9),
                                    frame_id=frame)


def _v(x=0.0, y=0.0, z=0.0):
    return T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _scan_messages(rig, i, retype=(), frame="hwm_cabinet"):
    """One DAQ scan as a third-party rig driver would publish it (plain rosbags, no hwm_msgs_py)."""
    ns = int(rig.stamp_ns[i])
    out = []
    for name, values in rig.loadcell.items():
        out.append((f"/rig/loadcell/{name}", "geometry_msgs/msg/WrenchStamped", T["geometry_msgs/msg/WrenchStamped"](
            header=_header(ns), wrench=T["geometry_msgs/msg/Wrench"](force=_v(values[i]), torque=_v()))))
    if "/rig/lvdt" in retype:
        out.append(("/rig/lvdt", "geometry_msgs/msg/PointStamped", T["geometry_msgs/msg/PointStamped"](
            header=_header(ns), point=T["geometry_msgs/msg/Point"](x=rig.lvdt[i, 0], y=rig.lvdt[i, 1], z=0.0))))
    else:
        out.append(("/rig/lvdt", "geometry_msgs/msg/Vector3Stamped", T["geometry_msgs/msg/Vector3Stamped"](
            header=_header(ns, frame), vector=_v(rig.lvdt[i, 0], rig.lvdt[i, 1]))))
    cov = np.zeros(9)
    cov[0] = -1
    for k in range(4):
        out.append((f"/rig/accel_{k + 1}", "sensor_msgs/msg/Imu", T["sensor_msgs/msg/Imu"](
            header=_header(ns), orientation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=cov, angular_velocity=_v(), angular_velocity_covariance=cov,
            linear_acceleration=_v(*rig.accel[i, k]), linear_acceleration_covariance=np.zeros(9))))
    # another driver may publish more joints than the drum, in any order
    out.append(("/rig/drum/state", "sensor_msgs/msg/JointState", T["sensor_msgs/msg/JointState"](
        header=_header(ns, ""), name=["motor", "drum"], position=np.array([9.0, rig.drum_angle[i]]),
        velocity=np.array([99.0, rig.drum_speed[i]]), effort=np.zeros(0))))
    return out


_RIG_INFO = object()


def write_foreign_bag(path, rig, *, run_info=_RIG_INFO, omit=lambda topic, scan: False, retype=(), extra=(),
                      lvdt_frame="hwm_cabinet"):
    """A contract bag from plain rosbags code: log time = arrival (jittered), scan order shuffled.

    ``omit(topic, scan)`` leaves messages out; ``extra`` adds (topic, msgtype, msg, log_ns).
    """
    rng = np.random.default_rng(3)
    info = rig.run_info if run_info is _RIG_INFO else run_info
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}

        def put(topic, msgtype, msg, log_ns):
            if topic not in conns:
                conns[topic] = writer.add_connection(topic, msgtype, typestore=STORE)
            data = bytes(STORE.serialize_cdr(msg, msgtype))
            if msgtype == "sensor_msgs/msg/Imu":
                data += b"\x00\x00\x00\x00"  # padding as a DDS payload may carry
            writer.write(conns[topic], log_ns, data)

        if info is not None:
            text = info if isinstance(info, str) else json.dumps(info)
            put("/rig/run_info", "std_msgs/msg/String", T["std_msgs/msg/String"](data=text), START_NS - 10**9)
        for i in range(len(rig)):
            msgs = [m for m in _scan_messages(rig, i, retype, lvdt_frame) if not omit(m[0], i)]
            for j in rng.permutation(len(msgs)):
                topic, msgtype, msg = msgs[j]
                put(topic, msgtype, msg, int(rig.stamp_ns[i]) + int(rng.integers(0, 3_000_000)))
        for topic, msgtype, msg, log_ns in extra:
            put(topic, msgtype, msg, log_ns)
    return path


@pytest.fixture
def foreign_rig():
    return make_rig(N, "R1L2", start_ns=START_NS)


def _assert_same(back, rig):
    assert np.array_equal(back.stamp_ns, rig.stamp_ns)
    for name in rig.loadcell:
        assert np.array_equal(back.loadcell[name], rig.loadcell[name]), name
    for field in ("lvdt", "accel", "drum_angle", "drum_speed"):
        assert np.array_equal(getattr(back, field), getattr(rig, field)), field


def test_foreign_bag_with_epoch_stamps_and_shuffled_scans(tmp_path, foreign_rig):
    path = write_foreign_bag(tmp_path / "foreign", foreign_rig)
    back = read_rig_bag(path)
    _assert_same(back, foreign_rig)
    assert back.run_info == foreign_rig.run_info
    assert back.t[0] == 0.0 and back.t[-1] == pytest.approx((N - 1) * 1e-3)


def _as_dict(value):
    """A rosbags message as the plain dict another library's encoder takes."""
    if hasattr(value, "__dataclass_fields__"):
        return {k: _as_dict(getattr(value, k)) for k in value.__dataclass_fields__ if k != "__msgtype__"}
    if isinstance(value, np.ndarray | list):
        return [_as_dict(v) for v in value]
    return value.item() if isinstance(value, np.generic) else value


def write_other_library_bag(path, rig):
    """A contract bag whose MCAP file and CDR come from mcap-ros2-support's writer (zstd chunks of
    4 kB) and whose metadata.yaml is what Humble's rosbag2 writes (version 5): nothing of rosbags
    but the message definitions' text."""
    from mcap_ros2.writer import Writer as McapWriter

    path.mkdir()
    counts, types, schemas = {}, {}, {}
    first, last = int(rig.stamp_ns[0]) - 10**9, int(rig.stamp_ns[-1])
    with open(path / "run_0.mcap", "wb") as f:
        writer = McapWriter(f, chunk_size=4096)
        info = ("/rig/run_info", "std_msgs/msg/String", T["std_msgs/msg/String"](data=json.dumps(rig.run_info)))
        for i, msgs in [(-1, [info])] + [(i, _scan_messages(rig, i)) for i in range(len(rig))]:
            for topic, msgtype, msg in msgs:
                if msgtype not in schemas:
                    schemas[msgtype] = writer.register_msgdef(msgtype, STORE.generate_msgdef(msgtype, ros_version=2)[0])
                counts[topic], types[topic] = counts.get(topic, 0) + 1, msgtype
                log_ns = first if i < 0 else int(rig.stamp_ns[i])
                writer.write_message(topic, schemas[msgtype], _as_dict(msg), log_time=log_ns, publish_time=log_ns)
        writer.finish()
    meta = {"version": 5, "storage_identifier": "mcap", "duration": {"nanoseconds": last - first},
            "starting_time": {"nanoseconds_since_epoch": first}, "message_count": sum(counts.values()),
            "topics_with_message_count": [
                {"topic_metadata": {"name": t, "type": types[t], "serialization_format": "cdr",
                                    "offered_qos_profiles": ""}, "message_count": n} for t, n in counts.items()],
            "compression_format": "", "compression_mode": "", "relative_file_paths": ["run_0.mcap"]}
    (path / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": meta}, sort_keys=False))
    return path


def test_bag_of_another_mcap_library_with_humble_metadata(tmp_path, foreign_rig):
    back = read_rig_bag(write_other_library_bag(tmp_path / "other", foreign_rig))
    _assert_same(back, foreign_rig)
    assert back.run_info == foreign_rig.run_info


def test_foreign_r2l3_bag(tmp_path):
    rig = make_rig(N, "R2L3", start_ns=START_NS, run_info=make_run_info("R2L3"))
    back = read_rig_bag(write_foreign_bag(tmp_path / "r2l3", rig))
    assert list(back.loadcell) == ["spring_right", "spring_left", "damper_right_1", "damper_right_2",
                                   "damper_left_1", "damper_left_2", "damper_left_3"]
    _assert_same(back, rig)


def test_channels_starting_late_are_trimmed_within_tolerance(tmp_path, foreign_rig):
    # a recorder that subscribed to one accelerometer 3 scans late
    path = write_foreign_bag(tmp_path / "late", foreign_rig, omit=lambda topic, i: topic == "/rig/accel_1" and i < 3)
    back = read_rig_bag(path)
    assert np.array_equal(back.stamp_ns, foreign_rig.stamp_ns[3:])
    assert np.array_equal(back.accel, foreign_rig.accel[3:])
    with pytest.raises(ContractError, match=r"/rig/accel_\d.*beyond the common span"):
        read_rig_bag(path, edge_tolerance_s=0.001)


def _error(path, cls=ContractError):
    with pytest.raises(cls) as info:
        read_rig_bag(path)
    message = str(info.value)
    assert str(path) in message
    return message


def test_not_a_bag(tmp_path):
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "readme.txt").write_text("hi")
    assert "no metadata.yaml" in _error(tmp_path / "plain", BagError)
    assert "no such bag" in _error(tmp_path / "nothing", BagError)


def test_corrupt_mcap(tmp_path, foreign_rig):
    path = write_foreign_bag(tmp_path / "corrupt", foreign_rig)
    (mcap,) = path.glob("*.mcap")
    data = mcap.read_bytes()
    mcap.write_bytes(data[: len(data) // 2])
    assert "not a readable rosbag2 bag" in _error(path, BagError)
    mcap.write_bytes(b"garbage" * 100)
    assert "not a readable rosbag2 bag" in _error(path, BagError)


def test_no_run_info(tmp_path, foreign_rig):
    path = write_foreign_bag(tmp_path / "noinfo", foreign_rig, run_info=None)
    assert "no /rig/run_info" in _error(path)


def test_malformed_run_info_names_key_and_file(tmp_path, foreign_rig):
    bad = {**foreign_rig.run_info, "accelerometers": {"1": [0, 0, 0], "2": [0, 0], "3": [0, 0, 0], "4": [0, 0, 0]}}
    del bad["notes"]
    message = _error(write_foreign_bag(tmp_path / "bad_info", foreign_rig, run_info=bad))
    assert "'accelerometers.2'" in message and "'notes' is missing" in message
    assert "not valid JSON" in _error(write_foreign_bag(tmp_path / "json", foreign_rig, run_info="{nope"))


def test_missing_channel_is_named(tmp_path, foreign_rig):
    path = write_foreign_bag(tmp_path / "missing", foreign_rig,
                             omit=lambda topic, i: topic in ("/rig/loadcell/damper_left_2", "/rig/accel_3"))
    message = _error(path)
    assert "missing channel /rig/loadcell/damper_left_2" in message and "missing channel /rig/accel_3" in message


def test_wrong_type_on_a_topic(tmp_path, foreign_rig):
    path = write_foreign_bag(tmp_path / "retyped", foreign_rig, retype=("/rig/lvdt",))
    assert "/rig/lvdt has type geometry_msgs/msg/PointStamped" in _error(path)


def test_frame_other_than_hwm_cabinet(tmp_path, foreign_rig):
    message = _error(write_foreign_bag(tmp_path / "frame", foreign_rig, lvdt_frame="/hwm_cabinet"))
    assert "/rig/lvdt: header.frame_id ['/hwm_cabinet']" in message


def test_nan_values(tmp_path, foreign_rig):
    foreign_rig.accel[57, 2, 1] = np.nan
    message = _error(write_foreign_bag(tmp_path / "nan", foreign_rig))
    assert "/rig/accel_3: 1 NaN" in message and "t=0.057000 s" in message


def test_time_gap_is_located(tmp_path, foreign_rig):
    message = _error(write_foreign_bag(tmp_path / "gap", foreign_rig, omit=lambda topic, i: 100 <= i < 110))
    assert "time gap" in message and "0.011 s after t=0.099000 s" in message


def test_scan_missing_in_one_channel(tmp_path, foreign_rig):
    path = write_foreign_bag(tmp_path / "hole", foreign_rig, omit=lambda topic, i: topic == "/rig/lvdt" and i == 42)
    assert "/rig/lvdt: 1 scans missing that other channels have, first at t=0.042000 s" in _error(path)


def test_rate_disagreeing_with_run_info(tmp_path, foreign_rig):
    path = write_foreign_bag(tmp_path / "rate", foreign_rig, run_info={**foreign_rig.run_info, "daq_rate_hz": 500.0})
    assert "daq_rate_hz=500.0" in _error(path)


def test_mixed_layout(tmp_path, foreign_rig):
    extra = make_rig(N, "R2L3", start_ns=START_NS, run_info=make_run_info("R2L3"))
    scan = _scan_messages(extra, 0)
    stray = [(t, m, msg, START_NS) for t, m, msg in scan if t == "/rig/loadcell/damper_left_3"]
    message = _error(write_foreign_bag(tmp_path / "mixed", foreign_rig, extra=stray))
    assert "damper_left_3" in message and "mixed layouts" in message


def test_unknown_layout(tmp_path, foreign_rig):
    message = _error(write_foreign_bag(tmp_path / "layout", foreign_rig,
                                       run_info={**foreign_rig.run_info, "layout": "R1L2X"}))
    assert "'layout'" in message and "R<n>L<m>" in message


def test_two_different_run_infos(tmp_path, foreign_rig):
    other = T["std_msgs/msg/String"](data=json.dumps({**foreign_rig.run_info, "run_id": "other"}))
    path = write_foreign_bag(tmp_path / "two", foreign_rig, extra=[("/rig/run_info", "std_msgs/msg/String", other,
                                                                      START_NS + 5)])
    assert "different run_info" in _error(path)


def test_read_topics_errors(tmp_path, foreign_rig):
    path = write_foreign_bag(tmp_path / "t", foreign_rig)
    with pytest.raises(BagError, match="no topic /hwm/tub/pose"):
        read_topics(path, ["/hwm/tub/pose"])
    assert list_topics(path)["/rig/lvdt"] == "geometry_msgs/msg/Vector3Stamped"


def test_dataset_reports_every_bad_file_and_keeps_the_good(tmp_path, foreign_rig):
    folder = tmp_path / "dataset"
    folder.mkdir()
    info = make_run_info(run_id="ours")
    write_samples_bag(folder / "a_ours", make_truth(N), make_rig(N, run_info=info), info)
    write_foreign_bag(folder / "b_foreign", foreign_rig)
    write_foreign_bag(folder / "c_duplicate", make_rig(N, start_ns=START_NS, run_info=foreign_rig.run_info))
    write_foreign_bag(folder / "d_missing", make_rig(N, start_ns=START_NS, run_info={
        **foreign_rig.run_info, "run_id": "missing"}), omit=lambda topic, i: topic == "/rig/lvdt")
    (folder / "e_empty").mkdir()
    (folder / "notes.txt").write_text("not a bag, ignored")
    data = read_dataset(folder)
    assert [p.name for p in data.runs] == ["a_ours", "b_foreign"]
    assert sorted(p.name for p in data.problems) == ["c_duplicate", "d_missing", "e_empty"]
    assert "already used by" in data.problems[folder / "c_duplicate"][0]
    assert any("missing channel /rig/lvdt" in p for p in data.problems[folder / "d_missing"])
    assert all(str(folder / "e_empty") in p for p in data.problems[folder / "e_empty"])
    with pytest.raises(BagError, match="not a folder"):
        read_dataset(folder / "notes.txt")
