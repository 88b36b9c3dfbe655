"""The launch file's argument handling (``launch``/``launch_ros`` are not installable here, so they
are stand-ins: what is checked is which parameters each argument sets, not launch itself)."""
from __future__ import annotations

import importlib.util
import sys
import types
from datetime import datetime
from pathlib import Path

import pytest

from hwm_bridge.params import NODES as PARAMETER_TABLES

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def launch_file():
    names = ["launch", "launch.actions", "launch.substitutions", "launch_ros", "launch_ros.actions",
             "launch_ros.substitutions"]
    saved = {n: sys.modules.get(n) for n in names}
    for n in names:
        stub = types.ModuleType(n)
        for attr in ("LaunchDescription", "DeclareLaunchArgument", "OpaqueFunction", "LaunchConfiguration",
                     "PathJoinSubstitution", "Node", "FindPackageShare"):
            setattr(stub, attr, object)
        sys.modules[n] = stub
    try:
        spec = importlib.util.spec_from_file_location("hwm_bringup_launch", REPO / "launch" / "hwm_bringup.launch.py")
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        for n, m in saved.items():
            if m is None:
                sys.modules.pop(n, None)
            else:
                sys.modules[n] = m
    return module


def test_every_argument_sets_a_declared_parameter(launch_file):
    declared = {node: {p.name for p in PARAMETER_TABLES[node]} for node in launch_file.NODES}
    for arg, targets in launch_file.TARGETS.items():
        assert arg in launch_file.ARGS
        for node, param in targets:
            assert param in declared[node], (arg, node, param)


def test_typed_values_defaults_and_timestamped_bag(launch_file):
    args = {k: v for k, (v, _) in launch_file.ARGS.items()}
    now = datetime(2026, 12, 16, 3, 4, 5)
    default = launch_file.node_parameters(args, now)
    # an empty argument leaves the params file's value alone
    assert "speed_rpm" not in default["sim_node"] and "controller" not in default["control_node"]
    assert default["recorder"]["bag_path"] == "bags/run_20261216_030405"
    assert "use_sim_time" not in default["sim_node"]
    assert all(default[n]["use_sim_time"] is True for n in ("recorder", "control_node", "sensor_bridge"))
    given = launch_file.node_parameters({**args, "speed_rpm": "800", "use_sim_time": "false",
                                         "bag_path": "/data/b1", "controller": "skyhook_onoff"}, now)
    assert given["sim_node"]["speed_rpm"] == 800 and given["sensor_bridge"]["speed_setpoint_rpm"] == 800
    assert given["sim_node"]["duration_s"] == 15.0 and given["recorder"]["bag_path"] == "/data/b1"
    assert given["control_node"] == {"use_sim_time": False, "controller": "skyhook_onoff", "wait_for_subscribers": 2}


def test_the_launch_file_waits_as_hwm_run_does(launch_file):
    """Both bringups hold the start the same way: sim_node for its consumers and the controller's
    opening command, the bridge for its consumers, the controller for sim_node and the recorder."""
    import argparse

    from hwm_bridge.bringup import _plan, add_run_parser

    parser = argparse.ArgumentParser()
    add_run_parser(parser.add_subparsers())
    waits = ("wait_for_subscribers", "wait_for_controller")
    launched = launch_file.node_parameters({k: v for k, (v, _) in launch_file.ARGS.items()}, datetime.now())
    run = _plan(parser.parse_args(["run", "--duration", "2", "--out", "bags/x"]))["params"]
    for node in launch_file.NODES:
        assert {k: v for k, v in launched[node].items() if k in waits} == \
            {k: v for k, v in run[node].items() if k in waits}, node
    assert run["sim_node"]["wait_for_controller"] is True and run["control_node"]["wait_for_subscribers"] == 2
