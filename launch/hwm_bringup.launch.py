"""ROS 2 launch file of the live run, for a full Jazzy install (``launch``/``launch_ros`` are
not in the PyPI wheels, so the tests here exercise :func:`node_parameters` only, not launch
itself; ``hwm run --processes`` is the same graph without it).

    ros2 launch hwm_sim hwm_bringup.launch.py speed_rpm:=800 controller:=skyhook_onoff duration_s:=20

Every node first reads ``params_file`` (default: the packaged ``config/ros_params.yaml``,
every parameter with its default); an argument given here overrides it, an argument left
empty leaves the file's value.  Integers are fine for double parameters (``speed_rpm:=800``).
``use_sim_time`` (default true) is for every node but sim_node, which owns /clock and always
runs on the wall clock.  ``namespace`` goes in front of the node names (and so of their
services and parameters); the topics are the contract's absolute names and stay as they are
(run a second simulation on another ``ROS_DOMAIN_ID``).  The bag goes to
``bags/run_<date>_<time>`` under the current directory unless ``bag_path`` names one.
"""
from datetime import datetime

import yaml
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from launch import LaunchDescription

ARGS = {
    "params_file": ("", "node parameters YAML ('' = the packaged config/ros_params.yaml)"),
    "namespace": ("", "namespace of the nodes (topics keep their absolute contract names)"),
    "use_sim_time": ("true", "nodes other than sim_node follow /clock"),
    "config_file": ("", "machine config YAML ('' = the packaged one)"),
    "speed_rpm": ("", "spin-up target, rpm ('' = from params_file)"),
    "programme_file": ("", "spin programme YAML ('' = spin-up to speed_rpm)"),
    "duration_s": ("15.0", "simulated seconds (0 = run until stopped)"),
    "real_time_factor": ("", "simulated seconds per wall second, 0 = as fast as possible ('' = from params_file)"),
    "controller": ("", "damper controller plugin ('' = from params_file)"),
    "bag_path": ("", "bag directory the recorder creates ('' = bags/run_<date>_<time>)"),
}
# launch argument -> the (node, parameter) it sets
TARGETS = {
    "config_file": [("recorder", "config_file"), ("sensor_bridge", "config_file"), ("sim_node", "config_file")],
    "speed_rpm": [("sim_node", "speed_rpm"), ("sensor_bridge", "speed_setpoint_rpm")],
    "programme_file": [("sim_node", "programme_file")],
    "duration_s": [("sim_node", "duration_s")],
    "real_time_factor": [("sim_node", "real_time_factor")],
    "controller": [("control_node", "controller")],
    "bag_path": [("recorder", "bag_path")],
}
NODES = ("recorder", "control_node", "sensor_bridge", "sim_node")


def node_parameters(values: dict, now: datetime) -> dict:
    """Node -> the parameters the launch arguments ``values`` (text, as typed) set on it, each read as
    YAML the way ``ros2 launch`` reads ``-p`` values (an empty argument sets none)."""
    values = {**values, "bag_path": values.get("bag_path") or now.strftime("bags/run_%Y%m%d_%H%M%S")}
    sim_time = values.get("use_sim_time", "true").strip().lower() in ("true", "1", "yes")
    out = {name: {} if name == "sim_node" else {"use_sim_time": sim_time} for name in NODES}
    for arg, targets in TARGETS.items():
        if values.get(arg, "") != "":
            for node, param in targets:
                out[node][param] = yaml.safe_load(values[arg])
    # sim_node and the bridge hold their first sample until the recorder and the next node listen,
    # the controller its first command until sim_node and the recorder do; sim_node starts only
    # once the controller is up, so the loop is closed from t = 0
    out["sim_node"].update(wait_for_subscribers=2, wait_for_controller=True)
    out["sensor_bridge"]["wait_for_subscribers"] = 2
    out["control_node"]["wait_for_subscribers"] = 2
    return out


def _nodes(context):
    values = {k: LaunchConfiguration(k).perform(context) for k in ARGS}
    params_file = values["params_file"] or PathJoinSubstitution(
        [FindPackageShare("hwm_sim"), "config", "ros_params.yaml"]).perform(context)
    return [Node(package="hwm_sim", executable=name, name=name, namespace=values["namespace"], output="screen",
                 parameters=[params_file, params])
            for name, params in node_parameters(values, datetime.now()).items()]


def generate_launch_description():
    return LaunchDescription([DeclareLaunchArgument(k, default_value=v, description=d) for k, (v, d) in ARGS.items()]
                             + [OpaqueFunction(function=_nodes)])
