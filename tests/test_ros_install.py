"""Packaging for ROS 2 users: ``colcon build`` of the repo in a temporary workspace installs the
executables where ``ros2 run`` looks, registers the package in the ament index, and the
installed sim_node starts from there.  Also the one-command bringup ``hwm run``."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from ros_helpers import REPO, ros_env

from hwm_msgs_py.contract import run_epoch_ns
from hwm_msgs_py.live import DAMPER_COMMAND
from hwm_msgs_py.rig_reader import read_run_info, read_topics

EXECUTABLES = ("sim_node", "sensor_bridge", "control_node", "recorder", "player")
COLCON = Path(sys.executable).with_name("colcon")


@pytest.fixture(scope="module")
def workspace(tmp_path_factory):
    if not COLCON.exists():
        pytest.fail(f"colcon is not installed next to {sys.executable} (pip install colcon-core colcon-ros)")
    ws = tmp_path_factory.mktemp("ws")
    res = subprocess.run([str(COLCON), "--log-base", "log", "build", "--base-paths", str(REPO),
                          "--build-base", "build", "--install-base", "install"],
                         cwd=ws, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return ws / "install" / "hwm_sim"



def _run_sim_node_to_duration(cmd, env, cwd, log, timeout_s=60.0) -> int:
    """Start a sim_node, wait until it reports its duration_s reached, stop it with SIGINT."""
    with open(log, "w") as out:
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=out, stderr=subprocess.STDOUT)
        try:
            end = time.monotonic() + timeout_s
            while time.monotonic() < end and "reached duration_s" not in log.read_text():
                assert proc.poll() is None, log.read_text()
                time.sleep(0.2)
        finally:
            proc.send_signal(signal.SIGINT)
            rc = proc.wait(timeout=20)
    return rc

def test_colcon_installs_executables_and_registers_the_package(workspace):
    for exe in EXECUTABLES:
        path = workspace / "lib" / "hwm_sim" / exe
        assert path.is_file() and os.access(path, os.X_OK), path
    assert (workspace / "share" / "ament_index" / "resource_index" / "packages" / "hwm_sim").is_file()
    assert (workspace / "share" / "hwm_sim" / "package.xml").is_file()
    assert (workspace / "share" / "hwm_sim" / "config" / "lg_wd8990tds.yaml").is_file()
    assert (workspace / "share" / "hwm_sim" / "launch" / "hwm_bringup.launch.py").is_file()
    # what `ros2 run hwm_sim sim_node` does: ament index prefix, then executables in lib/<pkg>
    code = ("import os; from ament_index_python.packages import get_package_prefix; "
            "p = os.path.join(get_package_prefix('hwm_sim'), 'lib', 'hwm_sim'); "
            "print(sorted(f for f in os.listdir(p) if os.access(os.path.join(p, f), os.X_OK)))")
    env = dict(os.environ, AMENT_PREFIX_PATH=f"{workspace}{os.pathsep}{sys.prefix}")
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    for exe in EXECUTABLES:
        assert f"'{exe}'" in res.stdout, res.stdout


def test_installed_sim_node_starts(workspace, tmp_path):
    env = ros_env(64, tmp_path / "log")
    site = next((workspace / "lib").glob("python3*/site-packages"))
    env.update(AMENT_PREFIX_PATH=f"{workspace}{os.pathsep}{sys.prefix}",
               PYTHONPATH=f"{site}{os.pathsep}{env.get('PYTHONPATH', '')}")
    log = tmp_path / "sim.log"
    rc = _run_sim_node_to_duration([str(workspace / "lib" / "hwm_sim" / "sim_node"), "--ros-args", "-p",
                                    "duration_s:=0.5"], env, tmp_path, log)
    text = log.read_text()
    assert "reached duration_s = 0.5 s" in text, text
    assert rc == 0, text


@pytest.mark.parametrize("processes", [False, True], ids=["one-process", "processes"])
def test_hwm_run_bringup(tmp_path, processes):
    env = ros_env(65 + processes, tmp_path / "log")
    out = tmp_path / "bag"
    cmd = [sys.executable, "-m", "hwm_sim.cli", "run", "--duration", "2", "--out", str(out),
           "--controller", "skyhook_onoff", *(["--processes"] if processes else [])]
    res = subprocess.run(cmd, env=env, cwd=tmp_path, capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stdout[-3000:] + res.stderr[-3000:]
    text = res.stdout
    assert f"bag: {out}" in text
    assert "peak tub displacement" in text and "min tip margin" in text and "min slide margin" in text
    counts = {ln.split()[0]: ln.split()[1] for ln in text.split("messages per topic:")[1].splitlines()
              if ln.startswith("  /")}
    assert counts["/rig/lvdt"] == counts["/hwm/tub/pose"] == "2000", counts
    # the controller was in the loop, and recorded, from the run's start: its opening command
    # (all passive, stamped at the run's epoch) comes first, its own commands follow
    assert int(counts["/hwm/dampers/command"]) > 1, counts
    commands = list(read_topics(out, [DAMPER_COMMAND])[DAMPER_COMMAND].messages())
    first = commands[0].header.stamp
    assert first.sec * 10**9 + first.nanosec == run_epoch_ns(read_run_info(out)) and not list(commands[0].name)
    assert list(commands[1].name), "the controller's own commands name the dampers"
    shutil.rmtree(out)


def test_a_missing_controller_delays_the_start_by_the_wait_timeout_only(tmp_path):
    env = ros_env(69, tmp_path / "log")
    log = tmp_path / "sim.log"
    rc = _run_sim_node_to_duration([sys.executable, "-m", "hwm_bridge.sim_node", "--ros-args", "-p",
                                    "wait_for_controller:=true", "-p", "wait_timeout_s:=0.5", "-p",
                                    "duration_s:=0.2"], env, tmp_path, log)
    text = log.read_text()
    assert "without the controller's opening command on /hwm/dampers/command" in text, text
    assert "reached duration_s = 0.2 s" in text and rc == 0, text


def test_params_file_is_read_and_a_bad_value_refused(tmp_path):
    env = ros_env(67, tmp_path / "log")
    good = tmp_path / "good.yaml"
    good.write_text((REPO / "config" / "ros_params.yaml").read_text().replace("real_time_factor: 1.0",
                                                                                "real_time_factor: 2.5"))
    log = tmp_path / "good.log"
    _run_sim_node_to_duration([sys.executable, "-m", "hwm_bridge.sim_node", "--ros-args", "--params-file",
                               str(good), "-p", "duration_s:=0.2"], env, tmp_path, log)
    assert "real_time_factor 2.5," in log.read_text(), log.read_text()
    bad = tmp_path / "bad.yaml"
    bad.write_text("sim_node:\n  ros__parameters:\n    real_time_factor: -1.0\n")
    res = subprocess.run([sys.executable, "-m", "hwm_bridge.sim_node", "--ros-args", "--params-file", str(bad)],
                         env=env, cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "real_time_factor" in res.stderr, res.stderr


def test_integers_are_taken_for_double_parameters(tmp_path):
    # what `-p speed_rpm:=800`, a launch argument 800 or a params file `real_time_factor: 3` give rclpy
    env = ros_env(68, tmp_path / "log")
    params = tmp_path / "ints.yaml"
    params.write_text("sim_node:\n  ros__parameters:\n    real_time_factor: 3\n")
    log = tmp_path / "ints.log"
    _run_sim_node_to_duration([sys.executable, "-m", "hwm_bridge.sim_node", "--ros-args", "--params-file",
                               str(params), "-p", "speed_rpm:=800", "-p", "duration_s:=1"], env, tmp_path, log)
    text = log.read_text()
    assert "real_time_factor 3," in text and "spin-up to 800 rpm" in text and "reached duration_s = 1 s" in text, text
