"""End to end over real DDS: sim_node, sensor_bridge, control_node and recorder in separate
processes; the recorded bag is compared sample for sample with the offline path, then
replayed by the player into a second recorder."""
from __future__ import annotations

import glob
import os
import time

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages
from msgs_fixtures import invalid_ros_names
from ros_helpers import Monitor, NodeProcess, SlowSubscriber, stop_all, use_domain

from hwm_bridge.bringup import missing_tail, stream_topics
from hwm_bridge.scene_publisher import MARKER_RATE_HZ
from hwm_msgs_py.bundle import RIG_BUNDLE, TRUTH_BUNDLE
from hwm_msgs_py.convert import stamps_ns
from hwm_msgs_py.live import header_stamp_ns, stamp_offset
from hwm_msgs_py.rig_reader import list_topics, read_rig_bag, read_topics
from hwm_msgs_py.topics import RIG_LVDT, RUN_INFO, TF_STATIC, TUB_POSE
from hwm_sim.core.config import load_config
from hwm_sim.core.pipeline import offline_run, profile_from_args

DOMAIN = 61
DURATION = 3.0
EPOCH = time.time_ns()      # the run's start_time_ns, given to sim_node and sensor_bridge alike
UNSTAMPED_SLACK_NS = 1_000_000_000   # 1 s of sim time: a third of a second of wall time at rate 3


@pytest.fixture(scope="module")
def live_bag(tmp_path_factory):
    work = tmp_path_factory.mktemp("pipeline")
    mp = pytest.MonkeyPatch()
    env = use_domain(mp, DOMAIN, work / "log")
    tf2 = _tf2_msgs(work / "msgs")
    if tf2 is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(tf2), *filter(None, [env.get("PYTHONPATH")])])
        mp.syspath_prepend(str(tf2))
    bag = work / "live"
    procs = [
        NodeProcess("recorder", {"bag_path": str(bag), "max_file_duration_s": 1.0}, env, work),
        NodeProcess("control_node", {"controller": "passive"}, env, work),
        NodeProcess("sensor_bridge", {"wait_for_subscribers": 2, "run_id": "live", "start_time_ns": EPOCH}, env,
                    work),
        NodeProcess("sim_node", {"duration_s": DURATION, "wait_for_subscribers": 2, "start_time_ns": EPOCH}, env,
                    work),
    ]
    # a reliable keep-all reader that cannot keep up: it must neither stall nor thin the run
    slow = SlowSubscriber("/rig/lvdt", "reliable_keep_all", env, work)
    monitor = Monitor()
    statuses, live_topics, tf_received, subscribers = [], [], [], {}
    if tf2 is not None:
        # a plain rclpy subscriber of the real type, as tf2_ros's listener is
        from tf2_msgs.msg import TFMessage
        monitor.node.create_subscription(TFMessage, "/tf", tf_received.append, 100)
    try:
        monitor.wait(lambda: monitor.sim().get("state") == "finished", 60, "the simulation to finish", procs)
        live_topics = sorted(t for t, _ in monitor.node.get_topic_names_and_types())
        subscribers = {t: monitor.node.count_subscribers(t) for t in (TRUTH_BUNDLE, RIG_BUNDLE, TUB_POSE, RIG_LVDT)}
        statuses = [h for h in monitor.history if h[0] == "hwm_sim: sim_node"]
        # the recorder reports twice a second: done once its count stops growing
        topics, final = stream_topics(load_config()), EPOCH + int(DURATION * 1e9)
        monitor.wait(lambda: not missing_tail(monitor.recorder_last(), topics, final), 30,
                     "the recorder to get every topic's last sample", procs)
    finally:
        monitor.close()
        rc = procs[0].stop()
        stop_all([*procs[1:], slow])
        mp.undo()
    assert rc == 0, procs[0].log()
    yield {"bag": bag, "work": work, "statuses": statuses, "recorder_log": procs[0].log(), "env": env,
           "live_topics": live_topics, "subscribers": subscribers, "tf_received": tf_received, "tf2": tf2,
           "slow_received": slow.received()}


def _tf2_msgs(dest):
    """tf2_msgs built from the wheels' rosidl generators (hwm_bridge.msgs_build), or None without a compiler."""
    from hwm_bridge.errors import NodeError
    from hwm_bridge.msgs_build import build_tf2_msgs
    try:
        return build_tf2_msgs(dest) / "python"
    except NodeError as exc:
        if "is not installed" in str(exc):
            return None
        raise


def test_every_live_and_recorded_topic_is_a_legal_ros_name(live_bag):
    live = live_bag["live_topics"]
    expected = {"/rig/accel_1", "/rig/run_info", "/hwm/tub/pose", "/hwm/markers", "/robot_description", "/clock"}
    if live_bag["tf2"] is not None:
        expected |= {"/tf", "/tf_static"}
    assert expected <= set(live), live
    assert invalid_ros_names(live) == []
    assert invalid_ros_names(list_topics(live_bag["bag"])) == []


def test_viewer_layouts_name_what_a_live_bag_holds(live_bag):
    from layout_paths import missing_references
    assert missing_references(live_bag["bag"]) == []


def test_tf_goes_out_live(live_bag):
    if live_bag["tf2"] is None:
        pytest.skip("no C compiler here to build tf2_msgs: /tf cannot be published live")
    got = live_bag["tf_received"]
    assert got and {t.child_frame_id for m in got for t in m.transforms} == {"hwm_tub", "hwm_drum"}


def test_the_bag_has_every_tf_sample_and_it_is_the_tub_pose(live_bag):
    # the recorder takes /tf from sim_node's bundle, with or without tf2_msgs installed
    data = read_topics(live_bag["bag"], ["/tf", TUB_POSE])
    tf, pose = data["/tf"].columns, data[TUB_POSE].columns
    stamps, pose_ns = stamps_ns(tf, "transforms[0].header.stamp"), stamps_ns(pose)
    assert len(pose_ns) == int(DURATION * 1000)
    np.testing.assert_array_equal(stamps, pose_ns)
    np.testing.assert_array_equal(data["/tf"].log_ns, stamps)
    for a in "xyz":
        np.testing.assert_array_equal(tf[f"transforms[0].transform.translation.{a}"], pose[f"pose.position.{a}"])


def test_recorded_rig_equals_offline_run(live_bag):
    cfg = load_config()
    off = offline_run(cfg, profile_from_args(cfg), DURATION, start_time_ns=EPOCH)
    rig = read_rig_bag(live_bag["bag"])
    assert rig.run_info["start_time_ns"] == EPOCH
    assert len(rig) == len(off.rig) == int(DURATION * cfg.sensors.daq_rate_hz)
    np.testing.assert_array_equal(rig.stamp_ns, off.rig.stamp_ns)
    for name in off.rig.loadcell:
        np.testing.assert_array_equal(rig.loadcell[name], off.rig.loadcell[name], err_msg=name)
    np.testing.assert_array_equal(rig.lvdt, off.rig.lvdt)
    np.testing.assert_array_equal(rig.accel, off.rig.accel)
    np.testing.assert_array_equal(rig.drum_angle, off.rig.drum_angle)
    # Unquantised channels agree to rounding only: the live node advances in 10 ms batches and
    # the offline run in 0.5 s chunks, so sim time is summed differently in the last bit.
    np.testing.assert_allclose(rig.drum_speed, off.rig.drum_speed, rtol=1e-12, atol=0)
    pose = read_topics(live_bag["bag"], [TUB_POSE])[TUB_POSE].columns
    np.testing.assert_array_equal(stamps_ns(pose), EPOCH + np.rint(off.truth.t * 1e9).astype(np.int64))
    np.testing.assert_allclose(np.stack([pose[f"pose.position.{a}"] for a in "xyz"], 1), off.truth.pos,
                               rtol=1e-9, atol=1e-15)


def test_bag_is_a_contract_bag_readable_without_ros(live_bag):
    bag = live_bag["bag"]
    files = sorted(glob.glob(str(bag / "*.mcap")))
    assert len(files) >= 3, "1 s rotation over a 3 s run must give several closed files"
    first = next(iter(read_ros2_messages(files[0])))
    assert first.channel.topic == RUN_INFO and first.ros_msg.data.startswith("{")
    topics = {}
    for f in files:
        for m in read_ros2_messages(f):
            topics[m.channel.topic] = topics.get(m.channel.topic, 0) + 1
    assert topics == list_topics_counts(bag)
    assert topics[RUN_INFO] == 1 and topics[TF_STATIC] == 1
    assert "/rig/accel_1" in topics and "/rig/accel/1" not in topics
    assert topics["/rig/lvdt"] == topics["/hwm/tub/pose"] == topics["/tf"] == int(DURATION * 1000)
    # every marker sim_node made, from its bundle: one per 1/30 s rounded up to the next 1 ms sample
    markers = read_topics(bag, ["/hwm/markers"])["/hwm/markers"].log_ns
    step = int(np.ceil(1e3 / MARKER_RATE_HZ)) * 1_000_000
    assert markers[0] == EPOCH + 1_000_000 and set(np.diff(markers)) == {step}
    assert markers[-1] > EPOCH + int(DURATION * 1e9) - step
    assert topics["/hwm/dampers/command"] > 0


def list_topics_counts(bag):
    from hwm_msgs_py.replay import BagReplay
    with BagReplay(bag) as b:
        return {t: info.count for t, info in b.topics.items()} | dict.fromkeys(b.unknown, 0)


def test_a_slow_reliable_keep_all_subscriber_holds_nothing_back(live_bag):
    """A reliable keep-all reader sleeping 10 ms a message was attached to /rig/lvdt all along:
    the publishers never waited for it (held_by_full_queues), it got only part of its stream,
    and the recorder everything (the other tests).  That the streams are offered keep-last is
    checked in test_ros_params (DDS does not tell a subscriber the writer's history); how the
    run keeps real time beside such a reader is measured in bench/bench_ros.py, not here."""
    final = live_bag["statuses"][-1][3]
    assert int(final["held_by_full_queues"]) == 0, final
    assert 0 < live_bag["slow_received"] < int(DURATION * 1000), live_bag["slow_received"]


def test_the_lossless_consumers_take_the_bundles_and_leave_the_topics_to_viewers(live_bag):
    # sensor_bridge and the recorder on sim_node's bundle, control_node and the recorder on the
    # bridge's; nobody on /hwm/tub/pose (so sim_node does not publish it), the slow reader on /rig/lvdt
    assert live_bag["subscribers"] == {TRUTH_BUNDLE: 2, RIG_BUNDLE: 2, TUB_POSE: 0, RIG_LVDT: 1}


def test_commands_reached_the_simulator_and_nothing_was_dropped(live_bag):
    # the status is sampled once a wall second; the last one (state finished) holds the run's end
    # (a fallback on a loaded machine is allowed: it is reported, and recovers on the next command)
    final = live_bag["statuses"][-1][3]
    assert final["state"] == "finished" and int(final["commands_received"]) > 0, final
    # paced at real time, the whole run cannot have gone faster than the wall clock (beyond a batch)
    assert 0.0 < float(final["run_real_time_factor"]) <= 1.05, final
    assert final["dampers"] == "passive (commanded)" or final["dampers"].startswith("passive fallback"), final
    lines = [ln for ln in live_bag["recorder_log"].splitlines() if ln.startswith("  /")]
    assert lines, live_bag["recorder_log"]
    for ln in lines:
        _, _, dropped = ln.split()
        assert dropped == "0", ln


def test_every_stamped_message_is_logged_at_its_stamp(live_bag):
    # the bag starts at the run's epoch, so nothing stamped in the run (control_node's opening
    # command at t = 0, whenever it arrives) is moved to a later start
    for topic, data in read_topics(live_bag["bag"]).items():
        at = stamp_offset(data.msgtype)
        if at is not None:
            stamps = [header_stamp_ns(raw, at) for raw in data.raw]
            np.testing.assert_array_equal(np.asarray(data.log_ns, dtype=np.int64), stamps, err_msg=topic)


def test_record_play_record_gives_the_same_messages(live_bag, tmp_path):
    mp = pytest.MonkeyPatch()
    env = use_domain(mp, DOMAIN + 20, tmp_path / "log")
    if live_bag["tf2"] is not None:
        env["PYTHONPATH"] = live_bag["env"]["PYTHONPATH"]
    again = tmp_path / "again"
    rec = NodeProcess("recorder", {"bag_path": str(again)}, env, tmp_path)
    player = NodeProcess("player", {"bag_path": str(live_bag["bag"]), "rate": 3.0, "wait_for_subscribers": 1},
                         env, tmp_path)
    try:
        assert player.proc.wait(timeout=180) == 0, player.log()   # ~63k messages through Python
    finally:
        assert rec.stop() == 0, rec.log()
        stop_all([player])
        mp.undo()
    if live_bag["tf2"] is None:
        assert "not replaying /tf_static" in player.log()   # tf2_msgs is not in the PyPI wheels: said, not hidden
    a = read_topics(live_bag["bag"])
    b = read_topics(again)
    # the player publishes its own clock, and leaves out (and names) a type it cannot publish here
    replayed = {t for t in a if t != "/clock" and f"not replaying {t}:" not in player.log()}
    assert replayed <= set(b)
    for topic in sorted(replayed):
        assert b[topic].raw == a[topic].raw, topic
        if stamp_offset(a[topic].msgtype) is not None:
            np.testing.assert_array_equal(b[topic].log_ns, a[topic].log_ns, err_msg=topic)
        else:
            # no stamp (/robot_description): logged at the recorder's sim clock when taken, which runs
            # up to a few of the player's ticks past the message's own time
            late = np.asarray(b[topic].log_ns, dtype=np.int64) - np.asarray(a[topic].log_ns, dtype=np.int64)
            assert np.all((late >= 0) & (late <= UNSTAMPED_SLACK_NS)), (topic, late)
