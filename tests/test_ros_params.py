"""Parameters and services of the nodes, in one process over real rclpy (services and
parameter requests travel through DDS like any client's)."""
from __future__ import annotations

import time

import pytest
import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from ros_helpers import use_domain
from std_srvs.srv import SetBool, Trigger

from hwm_bridge.control_node import ControlNode
from hwm_bridge.sim_node import SimNode
from hwm_sim.core.layout import POS
from hwm_sim.core.run_state import DrumState

DOMAIN = 63


@pytest.fixture
def graph(tmp_path, monkeypatch):
    use_domain(monkeypatch, DOMAIN, tmp_path / "log")
    rclpy.init()
    programme = tmp_path / "prog.yaml"
    programme.write_text("programme:\n  - {ramp_to_rpm: 90, duration_s: 2}\n  - {hold_rpm: 90, duration_s: 5}\n")
    sim = SimNode(parameter_overrides=[Parameter("real_time_factor", value=0.5)])
    ctl = ControlNode(parameter_overrides=[Parameter("use_sim_time", value=True)])
    client = rclpy.create_node("test_client")
    ex = SingleThreadedExecutor()
    for n in (sim, ctl, client):
        ex.add_node(n)
    yield {"sim": sim, "ctl": ctl, "client": client, "ex": ex, "programme": programme}
    ex.shutdown()
    for n in (sim, ctl, client):
        n.destroy_node()
    rclpy.try_shutdown()


def call(g, srv_type, name, request, timeout=10.0):
    cli = g["client"].create_client(srv_type, name)
    assert cli.wait_for_service(timeout_sec=timeout), f"service {name} not available"
    future = cli.call_async(request)
    g["ex"].spin_until_future_complete(future, timeout_sec=timeout)
    assert future.done(), f"no answer from {name}"
    return future.result()


def set_param(g, node, name, value):
    req = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    return call(g, SetParameters, f"/{node}/set_parameters", req).results[0]


def test_parameter_refusals(graph):
    g = graph
    res = set_param(g, "sim_node", "real_time_factor", -1.0)
    assert not res.successful and "real_time_factor" in res.reason
    assert g["sim"].get_parameter("real_time_factor").value == 0.5
    res = set_param(g, "sim_node", "real_time_factor", "2")        # a string for a double
    assert not res.successful
    res = set_param(g, "sim_node", "programme_file", "/no/such/programme.yaml")
    assert not res.successful and "/no/such/programme.yaml" in res.reason
    assert g["sim"].get_parameter("programme_file").value == ""
    res = set_param(g, "sim_node", "step_s", 1e-4)                  # read-only
    assert not res.successful
    res = set_param(g, "control_node", "controller", "no_such_law")
    assert not res.successful and "no_such_law" in res.reason and "passive" in res.reason
    assert g["ctl"].get_parameter("controller").value == "passive"
    # good values are taken, at run time; an integer for a double is that double
    res = set_param(g, "sim_node", "real_time_factor", 2)
    assert res.successful, res.reason
    assert g["sim"].pacer.real_time_factor == 2.0
    assert g["sim"].get_parameter("real_time_factor").type_ == Parameter.Type.DOUBLE
    assert set_param(g, "sim_node", "wait_timeout_s", 7).successful and g["sim"].wait_timeout == 7.0
    assert set_param(g, "sim_node", "real_time_factor", 3.0).successful
    assert g["sim"].pacer.real_time_factor == 3.0
    assert set_param(g, "control_node", "controller", "skyhook_onoff").successful
    assert g["ctl"].name == "skyhook_onoff"
    assert set_param(g, "sim_node", "programme_file", str(g["programme"])).successful
    assert g["sim"].sim.profile.setpoint(g["sim"].sim.t) == pytest.approx(90 * 2 * 3.141592653589793 / 60)


def test_pause_step_reset_start_stop(graph):
    g = graph
    sim = g["sim"]
    assert call(g, SetBool, "/sim_node/pause", SetBool.Request(data=True)).success
    t0 = sim.sim.t
    end = time.monotonic() + 0.5
    while time.monotonic() < end:
        g["ex"].spin_once(timeout_sec=0.05)
    assert sim.sim.t == t0, "paused, yet time advanced"
    res = call(g, Trigger, "/sim_node/step", Trigger.Request())
    assert res.success and sim.sim.t == pytest.approx(t0 + sim.batch_period)
    res = call(g, Trigger, "/sim_node/stop", Trigger.Request())
    assert res.success and "ramps down" in res.message and sim.drum.state is DrumState.STOPPING
    for _ in range(50):
        call(g, Trigger, "/sim_node/step", Trigger.Request())
    res = call(g, Trigger, "/sim_node/reset", Trigger.Request())
    assert res.success
    t_reset = sim.sim.t
    assert t_reset > t0, "reset must keep the clock going forward"
    call(g, Trigger, "/sim_node/step", Trigger.Request())
    assert abs(sim.sim.state[POS] - sim.model.rest_state[POS]).max() < 1e-6
    res = call(g, Trigger, "/sim_node/start", Trigger.Request())
    assert res.success and sim.drum.state is DrumState.PROGRAMME
    assert call(g, SetBool, "/sim_node/pause", SetBool.Request(data=False)).success
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        g["ex"].spin_once(timeout_sec=0.05)
    assert sim.sim.t > t_reset + 0.1
    res = call(g, Trigger, "/sim_node/step", Trigger.Request())
    assert not res.success and "paused" in res.message


def test_sample_streams_are_offered_reliable_keep_last(graph):
    """Keep-last writers never wait for a reader, so no subscriber can stall the simulation;
    depth >= 100 is the contract's recording QoS (docs/ros.md, QoS)."""
    from rclpy.qos import HistoryPolicy, ReliabilityPolicy

    from hwm_bridge.sensor_bridge import SensorBridge
    from hwm_msgs_py.bundle import RIG_BUNDLE, TRUTH_BUNDLE
    from hwm_msgs_py.topics import MARKERS

    sim = graph["sim"]
    bridge = SensorBridge()
    pubs = [*sim.streams.pubs.values(), sim.streams.bundle, graph["ctl"].cmd_pub, *bridge.rig.pubs.values(),
            bridge.rig.bundle]
    # the markers are a 30 Hz picture for 3D views, keep-last 10; /tf is absent without tf2_msgs
    offered = {pub.topic_name: pub.qos_profile for pub in pubs if pub is not None and pub.topic_name != MARKERS}
    bridge.destroy_node()
    for topic, qos in offered.items():
        assert (qos.history, qos.reliability) == (HistoryPolicy.KEEP_LAST, ReliabilityPolicy.RELIABLE), topic
        assert qos.depth >= 100, topic
    assert offered["/hwm/tub/pose"].depth == 5000 and offered["/rig/lvdt"].depth == 5000   # 5 s at 1 kHz
    assert offered[TRUTH_BUNDLE].depth == offered[RIG_BUNDLE].depth == 500                 # 5 s of 10 ms batches
