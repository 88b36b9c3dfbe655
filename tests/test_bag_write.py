"""Bags written by hwm_msgs_py, checked the way Jazzy, Foxglove and PlotJuggler read them
(../shared/ROS2_NOTES.md section 2), without ROS."""
from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from msgs_fixtures import make_rig, make_run_info, make_truth

from hwm_msgs_py.bag import BagWriter, write_samples_bag
from hwm_msgs_py.contract import ContractError
from hwm_msgs_py.convert import Series, rig_series, stability_series
from hwm_msgs_py.errors import BagError
from hwm_msgs_py.rig_reader import read_rig_bag, read_topics
from hwm_msgs_py.typestore import msg_class

N = 120
QOS_KEYS = {"history", "depth", "reliability", "durability", "deadline", "lifespan", "liveliness",
            "liveliness_lease_duration", "avoid_ros_namespace_conventions"}


@pytest.fixture(scope="module")
def run():
    info = make_run_info("R1L2")
    truth = make_truth(N, "R1L2")
    rig = make_rig(N, "R1L2", start_ns=1_000_000, run_info=info)
    stability = stability_series(rig.stamp_ns[::10], {"tipping": np.linspace(1, -1, N // 10),
                                                      "sliding": np.full(N // 10, 0.5)})
    return info, truth, rig, stability


@pytest.fixture(scope="module")
def bag(run, tmp_path_factory):
    info, truth, rig, stability = run
    path = tmp_path_factory.mktemp("bags") / "run1"
    calls = []
    write_samples_bag(path, truth, rig, info, extra_topics=[stability], progress=calls.append)
    return path, calls


BUILTINS = {"bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32", "uint32",
            "int64", "uint64", "string", "wstring"}


def _msgdef_sections(name, text):
    """(pkg/Type, body) of the top-level definition and of each dependency in a ros2msg schema."""
    top, *deps = text.split("\n" + "=" * 80 + "\n")
    yield name.replace("/msg/", "/"), top
    for dep in deps:
        head, _, body = dep.partition("\n")
        assert head.startswith("MSG: "), head
        yield head[len("MSG: "):], body


def _field_types(body):
    for line in body.splitlines():
        code = line.split("#", 1)[0].split()
        if code:
            yield re.sub(r"(\[[^]]*\]|<=\d+)$", "", code[0])


def _mcap(path):
    (file,) = path.glob("*.mcap")
    return file


def _metadata(path):
    return yaml.safe_load((path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]


def test_metadata_has_every_jazzy_v9_key(bag):
    path, _ = bag
    meta = _metadata(path)
    for key in ("version", "storage_identifier", "duration", "starting_time", "message_count",
                "relative_file_paths", "topics_with_message_count", "compression_format", "compression_mode",
                "files", "custom_data", "ros_distro"):
        assert key in meta, key
    assert meta["version"] == 9 and meta["storage_identifier"] == "mcap"
    assert isinstance(meta["duration"]["nanoseconds"], int)
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 1_000_000
    assert meta["compression_format"] == "" and meta["compression_mode"] == ""
    assert isinstance(meta["ros_distro"], str)
    for f in meta["files"]:
        assert {"path", "starting_time", "duration", "message_count"} <= set(f)
        assert (path / f["path"]).exists()
    for entry in meta["topics_with_message_count"]:
        topic = entry["topic_metadata"]
        assert {"name", "type", "serialization_format", "offered_qos_profiles", "type_description_hash"} <= set(topic)
        assert topic["serialization_format"] == "cdr"
        assert re.fullmatch(r"RIHS01_[0-9a-f]{64}", topic["type_description_hash"])
        (qos,) = topic["offered_qos_profiles"]  # a YAML sequence (v9), not a string (v4-8)
        assert set(qos) == QOS_KEYS
        assert (qos["history"], qos["depth"], qos["reliability"]) == ("keep_last", 100, "reliable")
        latched = topic["name"] in ("/rig/run_info", "/tf_static")
        assert qos["durability"] == ("transient_local" if latched else "volatile"), topic["name"]


def test_topic_counts(bag, run):
    path, _ = bag
    counts = {e["topic_metadata"]["name"]: e["message_count"] for e in _metadata(path)["topics_with_message_count"]}
    assert counts.pop("/rig/run_info") == 1 and counts.pop("/tf_static") == 1
    assert counts.pop("/hwm/cabinet/stability") == N // 10
    assert set(counts.values()) == {N}
    assert len(counts) == 10 + 11  # truth: pose, twist, accel, 5 wrenches, drum, /tf; rig: 5 + lvdt + 4 + drum
    assert "/clock" not in counts


def test_mcap_summary_and_schemas(bag):
    path, _ = bag
    meta = _metadata(path)
    with _mcap(path).open("rb") as f:
        reader = make_reader(f)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    stats = summary.statistics
    assert stats.message_count == meta["message_count"]
    by_topic = {c.topic: c for c in summary.channels.values()}
    for entry in meta["topics_with_message_count"]:
        channel = by_topic[entry["topic_metadata"]["name"]]
        assert stats.channel_message_counts[channel.id] == entry["message_count"]
        assert channel.message_encoding == "cdr"
        assert yaml.safe_load(channel.metadata["offered_qos_profiles"])[0]["depth"] == 100
    assert summary.chunk_indexes and all(c.message_index_offsets for c in summary.chunk_indexes)
    for schema in summary.schemas.values():
        assert schema.encoding == "ros2msg"
        sections = dict(_msgdef_sections(schema.name, schema.data.decode()))
        for owner, body in sections.items():
            for field_type in _field_types(body):
                if field_type not in BUILTINS:
                    qualified = field_type if "/" in field_type else f"{owner.split('/')[0]}/{field_type}"
                    assert qualified in sections, (schema.name, owner, field_type)


def test_every_message_decodes_with_foxglove_decoder(bag, run):
    path, _ = bag
    info, _, rig, _ = run
    seen = {}
    with _mcap(path).open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages(log_time_order=False):
            seen[channel.topic] = seen.get(channel.topic, 0) + 1
            if channel.topic == "/rig/loadcell/damper_left_1":
                i = seen[channel.topic] - 1
                assert decoded.wrench.force.x == rig.loadcell["damper_left_1"][i]
                assert decoded.header.stamp.sec * 10**9 + decoded.header.stamp.nanosec == message.log_time
            elif channel.topic == "/rig/run_info":
                assert json.loads(decoded.data) == info
    assert sum(seen.values()) == _metadata(path)["message_count"]


def test_run_info_is_first_in_file_and_time_and_log_time_is_stamp(bag):
    path, _ = bag
    with _mcap(path).open("rb") as f:
        reader = make_reader(f)
        in_file = [c.topic for _, c, _ in reader.iter_messages(log_time_order=False)]
        in_time = [(c.topic, m.log_time) for _, c, m in reader.iter_messages(log_time_order=True)]
    assert in_file[:2] == ["/rig/run_info", "/tf_static"]
    assert [t for t, _ in in_time[:2]] == ["/rig/run_info", "/tf_static"]
    times = [t for _, t in in_time]
    assert times == sorted(times) and min(times) > 0


def test_values_round_trip_exactly(bag, run):
    path, _ = bag
    info, truth, rig, stability = run
    back = read_rig_bag(path)
    assert back.run_info == info
    assert np.array_equal(back.stamp_ns, rig.stamp_ns)
    assert back.loadcell.keys() == rig.loadcell.keys()
    for name in rig.loadcell:
        assert np.array_equal(back.loadcell[name], rig.loadcell[name])
    for field in ("lvdt", "accel", "drum_angle", "drum_speed"):
        assert np.array_equal(getattr(back, field), getattr(rig, field)), field

    data = read_topics(path)
    pose = data["/hwm/tub/pose"].columns
    assert np.array_equal(np.stack([pose[f"pose.position.{a}"] for a in "xyz"], 1), truth.pos)
    assert np.array_equal(np.stack([pose[f"pose.orientation.{a}"] for a in "xyzw"], 1), truth.quat_xyzw)
    twist, acc = data["/hwm/tub/twist"].columns, data["/hwm/tub/accel"].columns
    assert np.array_equal(np.stack([twist[f"twist.angular.{a}"] for a in "xyz"], 1), truth.omega)
    assert np.array_equal(np.stack([acc[f"accel.linear.{a}"] for a in "xyz"], 1), truth.acc)
    for e, name in enumerate(truth.element_names):
        wrench = data[f"/hwm/{name}/wrench"].columns
        assert np.array_equal(np.stack([wrench[f"wrench.force.{a}"] for a in "xyz"], 1), truth.element_force[:, e])
        assert set(wrench["header.frame_id"]) == {f"hwm_{name}_mount"}
        assert not np.any(wrench["wrench.torque.x"])
    drum = data["/hwm/drum/state"].columns
    assert np.array_equal(drum["position"][:, 0], truth.drum_angle)
    assert np.array_equal(data["/hwm/drum/state"].log_ns, np.rint(truth.t * 1e9).astype(np.int64))
    tf = data["/tf_static"].messages()[0]
    mounts = {t.child_frame_id: t.transform.translation for t in tf.transforms[1:]}
    assert mounts["hwm_damper_left_2_mount"].y == truth.element_cabinet_points[4, 1]
    diag = data["/hwm/cabinet/stability"].messages()
    assert [m.status[0].level for m in diag][-1] == msg_class("diagnostic_msgs/msg/DiagnosticStatus").ERROR
    assert np.array_equal(data["/hwm/cabinet/stability"].log_ns, stability.log_ns)


def test_progress_reaches_one(bag):
    _, calls = bag
    assert calls[0] == 0.0 and calls[-1] == 1.0 and calls == sorted(calls)


def test_zstd_chunks(tmp_path, run):
    info, _, rig, _ = run
    write_samples_bag(tmp_path / "z", None, rig, info, compress=True)
    meta = _metadata(tmp_path / "z")
    assert meta["compression_mode"] == ""  # chunk compression is the storage's business, not rosbag2's
    with _mcap(tmp_path / "z").open("rb") as f:
        assert {c.compression for c in make_reader(f).get_summary().chunk_indexes} == {"zstd"}
    assert np.array_equal(read_rig_bag(tmp_path / "z").accel, rig.accel)


def test_rig_only_bag_has_unit_tf_static(tmp_path, run):
    info, _, rig, _ = run
    write_samples_bag(tmp_path / "r", None, rig, info)
    (tf,) = read_topics(tmp_path / "r", ["/tf_static"])["/tf_static"].messages()
    assert [t.child_frame_id for t in tf.transforms] == ["hwm_cabinet"]


def test_writer_refuses_bad_input(tmp_path, run):
    info, truth, rig, _ = run
    (tmp_path / "exists").mkdir()
    with pytest.raises(BagError, match="exists already"):
        write_samples_bag(tmp_path / "exists", truth, rig, info)
    with pytest.raises(ContractError, match="'daq_rate_hz'"):
        write_samples_bag(tmp_path / "a", truth, None, {**info, "daq_rate_hz": "fast"})
    with pytest.raises(ContractError, match="differs"):
        write_samples_bag(tmp_path / "b", truth, rig, {**info, "run_id": "other"})
    wrong = make_rig(5, "R1L2", run_info=make_run_info("R2L3"))
    with pytest.raises(ContractError, match="R2L3"):
        write_samples_bag(tmp_path / "c", None, wrong, wrong.run_info)
    nan = make_rig(5, run_info=info)
    nan.lvdt[2, 1] = np.nan
    with pytest.raises(ContractError, match="lvdt"):
        write_samples_bag(tmp_path / "d", None, nan, info)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exists"]


def test_failed_write_leaves_no_partial_bag(tmp_path, run):
    info, truth, _, _ = run
    broken = Series("/hwm/extra", "std_msgs/msg/String", np.array([5_000_000]), [object()])
    with pytest.raises(AttributeError):
        write_samples_bag(tmp_path / "x", truth, None, info, extra_topics=[broken])
    assert not (tmp_path / "x").exists()


def test_bag_writer_streaming(tmp_path):
    info = make_run_info()
    String = msg_class("std_msgs/msg/String")
    with BagWriter(tmp_path / "live", info, start_ns=2_000) as bag:
        bag.write("/hwm/note", String(data="hello"), 3_000)
        bag.write("/hwm/note", bytes.fromhex("000100000300000068690000"), 4_000, "std_msgs/msg/String")
        with pytest.raises(BagError, match="before the bag start"):
            bag.write("/hwm/note", String(data="early"), 1_000)
        with pytest.raises(BagError, match="must carry"):
            bag.write("/rig/lvdt", String(data="x"), 5_000)
        with pytest.raises(BagError, match="give its msgtype"):
            bag.write("/unknown", b"\x00\x01\x00\x00", 5_000)
    notes = read_topics(tmp_path / "live", ["/hwm/note"])["/hwm/note"]
    assert [m.data for m in notes.messages()] == ["hello", "hi"]
    assert notes.log_ns.tolist() == [3_000, 4_000]


def test_bag_writer_closes_bag_when_the_body_raises(tmp_path):
    with pytest.raises(RuntimeError):
        with BagWriter(tmp_path / "crash", make_run_info(), start_ns=10) as bag:
            bag.write("/hwm/note", msg_class("std_msgs/msg/String")(data="kept"), 20)
            raise RuntimeError("recorder died")
    notes = read_topics(tmp_path / "crash", ["/hwm/note"])["/hwm/note"]
    assert [m.data for m in notes.messages()] == ["kept"]


def test_works_without_ros(tmp_path):
    """No rclpy or ROS message package may be needed to write and read bags."""
    code = f"""
import sys
for name in ("rclpy", "std_msgs", "geometry_msgs", "sensor_msgs", "builtin_interfaces", "rosidl_runtime_py"):
    sys.modules[name] = None  # makes any import of it fail
sys.path.insert(0, {str(Path(__file__).parent)!r})
from msgs_fixtures import make_rig, make_run_info, make_truth
from hwm_msgs_py.bag import write_samples_bag
from hwm_msgs_py.rig_reader import read_rig_bag
info = make_run_info()
write_samples_bag({str(tmp_path / "noros")!r}, make_truth(20), make_rig(20, run_info=info), info)
assert len(read_rig_bag({str(tmp_path / "noros")!r})) == 20
"""
    subprocess.run([sys.executable, "-c", code], check=True)


def _records(path):
    from mcap.stream_reader import StreamReader
    with _mcap(path).open("rb") as f:
        return list(StreamReader(f, skip_magic=False, emit_chunks=True).records)


def test_mcap_as_jazzy_writes_it(bag):
    """Channel metadata, the rosbag2 metadata record, summary offsets and CRC as rosbag2 (Jazzy) has them."""
    from mcap.records import Chunk, MessageIndex, Metadata, SummaryOffset
    path, _ = bag
    meta = _metadata(path)
    assert meta["ros_distro"] == "jazzy"
    hashes = {e["topic_metadata"]["name"]: e["topic_metadata"]["type_description_hash"]
              for e in meta["topics_with_message_count"]}
    with _mcap(path).open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        assert sum(1 for _ in reader.iter_messages()) == meta["message_count"]
    for channel in summary.channels.values():
        assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
        assert channel.metadata["topic_type_hash"] == hashes[channel.topic]
    records = _records(path)
    (rosbag2,) = [r for r in records if isinstance(r, Metadata)]
    assert rosbag2.name == "rosbag2"
    inner = yaml.safe_load(rosbag2.metadata["serialized_metadata"])
    assert {k: v for k, v in inner.items() if k not in ("relative_file_paths", "files")} == \
        {k: v for k, v in meta.items() if k not in ("relative_file_paths", "files")}
    assert {r.group_opcode for r in records if isinstance(r, SummaryOffset)} == {0x03, 0x04, 0x08, 0x0B, 0x0D}
    chunks = sum(isinstance(r, Chunk) for r in records)
    assert chunks == len(summary.chunk_indexes) and sum(isinstance(r, MessageIndex) for r in records) >= chunks


def test_stamps_count_from_the_run_epoch(tmp_path, run):
    _, truth, _, _ = run
    epoch = 1_797_000_000_123_000_000
    info = {**make_run_info(), "start_time_ns": epoch}
    rig = make_rig(N, start_ns=epoch + 1_000_000, run_info=info)
    write_samples_bag(tmp_path / "e", truth, rig, info)
    meta = _metadata(tmp_path / "e")
    assert meta["starting_time"]["nanoseconds_since_epoch"] == epoch + 1_000_000
    pose = read_topics(tmp_path / "e", ["/hwm/tub/pose"])["/hwm/tub/pose"]
    assert np.array_equal(pose.log_ns, epoch + np.rint(truth.t * 1e9).astype(np.int64))
    back = read_rig_bag(tmp_path / "e")
    assert back.run_info["start_time_ns"] == epoch and np.array_equal(back.stamp_ns, rig.stamp_ns)
    with pytest.raises(ContractError, match="'start_time_ns'"):
        write_samples_bag(tmp_path / "bad", None, rig, {**info, "start_time_ns": 1.5e18})


def test_irregular_stamps_keep_time_order_and_bytes(tmp_path, run):
    """Series whose stamps interleave irregularly take the writer's slow path; nothing may move."""
    info, _, rig, _ = run
    rng = np.random.default_rng(7)
    String = msg_class("std_msgs/msg/String")
    extra = [Series(f"/hwm/extra_{k}", "std_msgs/msg/String",
                    np.sort(rng.choice(np.arange(1_000_000, 1_000_000 + 10 * N), N, replace=False)),
                    [String(data="x" * int(rng.integers(0, 9))) for _ in range(N)]) for k in range(2)]
    write_samples_bag(tmp_path / "i", None, rig, info, extra_topics=extra)
    with _mcap(tmp_path / "i").open("rb") as f:
        times = [m.log_time for _, _, m in make_reader(f).iter_messages(log_time_order=False)]
    assert times == sorted(times)
    data = read_topics(tmp_path / "i")
    for s in extra:
        assert np.array_equal(data[s.topic].log_ns, s.log_ns)
        assert [m.data for m in data[s.topic].messages()] == [m.data for m in s.payload]
    assert np.array_equal(read_rig_bag(tmp_path / "i").lvdt, rig.lvdt)


def test_split_bag_rotates_and_lists_closed_files(tmp_path, run):
    from hwm_msgs_py.split_bag import SplitBagWriter
    from hwm_msgs_py.topics import QOS_STREAM
    info, _, rig, _ = run
    (lvdt,) = [s for s in rig_series(rig) if s.topic == "/rig/lvdt"]
    with SplitBagWriter(tmp_path / "s", start_ns=int(lvdt.log_ns[0]), run_info=info,
                        max_file_duration_ns=40_000_000, compress=True) as bag:
        bag.add_topic(lvdt.topic, lvdt.msgtype, [QOS_STREAM])
        for t, row in zip(lvdt.log_ns.tolist(), lvdt.payload):
            bag.write(lvdt.topic, t, row.tobytes())
    meta = _metadata(tmp_path / "s")
    assert meta["relative_file_paths"] == [f"s_{i}.mcap" for i in range(3)]
    assert sorted(p.name for p in (tmp_path / "s").iterdir()) == ["metadata.yaml", "s_0.mcap", "s_1.mcap", "s_2.mcap"]
    assert sum(f["message_count"] for f in meta["files"]) == meta["message_count"] == N + 2
    back = read_topics(tmp_path / "s", ["/rig/lvdt"])["/rig/lvdt"]
    assert np.array_equal(back.log_ns, lvdt.log_ns) and back.raw == [row.tobytes() for row in lvdt.payload]


def test_hwm_simulate_stamps_from_its_start_and_compresses(tmp_path):
    from hwm_sim.cli import main
    before = time.time_ns()
    assert main(["simulate", "--out", str(tmp_path / "z"), "--duration", "0.05"]) == 0
    assert main(["simulate", "--out", str(tmp_path / "n"), "--duration", "0.05", "--compress", "none"]) == 0
    for name, compression in (("z", "zstd"), ("n", "")):
        rig = read_rig_bag(tmp_path / name)
        epoch = rig.run_info["start_time_ns"]
        assert before <= epoch <= time.time_ns()
        offsets = rig.stamp_ns - epoch
        assert offsets.min() > 0 and np.all(offsets % 1_000_000 == 0)    # sim time on the DAQ's 1 ms grid
        with _mcap(tmp_path / name).open("rb") as f:
            assert {c.compression for c in make_reader(f).get_summary().chunk_indexes} == {compression}


def test_a_bag_written_window_by_window_is_the_bag_written_at_once(tmp_path, monkeypatch):
    """The writer encodes a time window at a time (its memory does not grow with the run); the
    file must not depend on the window: same chunks, same bytes, also with an extra topic."""
    import hwm_msgs_py.bag as bag_module
    n = 3000
    info = make_run_info("R1L2")
    truth, rig = make_truth(n, "R1L2"), make_rig(n, "R1L2", start_ns=1_000_000, run_info=info)
    extra = stability_series(rig.stamp_ns[::10], {"tipping": np.linspace(1, -1, n // 10)})
    whole = write_samples_bag(tmp_path / "whole" / "run", truth, rig, info, extra_topics=[extra])
    windows = []
    write_window = bag_module._write_window
    monkeypatch.setattr(bag_module, "WRITE_WINDOW_BYTES", 1 << 18)
    monkeypatch.setattr(bag_module, "_write_window", lambda *a, **k: windows.append(a[2]) or write_window(*a, **k))
    # the same bag name in both: the file holds it (metadata record)
    streamed = write_samples_bag(tmp_path / "streamed" / "run", truth, rig, info, extra_topics=[extra])
    assert len(windows) > 10
    assert _mcap(streamed).read_bytes() == _mcap(whole).read_bytes()
    with _mcap(whole).open("rb") as f:
        assert len(list(make_reader(f).get_summary().chunk_indexes)) > 3
