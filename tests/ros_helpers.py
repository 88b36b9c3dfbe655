"""Shared pieces of the tests/test_ros_*.py modules: a private DDS domain per module on
loopback, node processes started as ``python -m hwm_bridge.<node>``, and an in-test node
that watches /diagnostics.

Each module passes its own ROS_DOMAIN_ID (60-99), so modules never see each other's nodes
even when run in parallel, nor a developer's own ROS graph.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def ros_env(domain: int, log_dir: Path) -> dict:
    env = dict(os.environ)
    env.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
               RMW_IMPLEMENTATION="rmw_fastrtps_cpp", ROS_LOG_DIR=str(log_dir), PYTHONUNBUFFERED="1")
    env.pop("ROS_LOCALHOST_ONLY", None)
    return env


def use_domain(monkeypatch, domain: int, log_dir: Path) -> dict:
    """Point this test process (rclpy reads the environment at init) and its children at ``domain``."""
    env = ros_env(domain, log_dir)
    for key in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "RMW_IMPLEMENTATION", "ROS_LOG_DIR"):
        monkeypatch.setenv(key, env[key])
    return env


def ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for key, value in params.items():
        text = json.dumps(value) if isinstance(value, bool) else repr(value) if isinstance(value, (float, str)) \
            else str(value)
        out += ["-p", f"{key}:={text}"]
    return out


class NodeProcess:
    """One node in its own process; output goes to ``<dir>/<name>.log``."""

    def __init__(self, module: str, params: dict, env: dict, workdir: Path, name: str | None = None):
        self.name = name or module
        self.log_path = workdir / f"{self.name}.log"
        self._log = open(self.log_path, "w")
        # HWM_PROFILE_DIR: each node under cProfile, its statistics in <dir>/<name>.prof at exit
        profile = env.get("HWM_PROFILE_DIR")
        runner = ["-m", "cProfile", "-o", str(Path(profile) / f"{self.name}.prof")] if profile else []
        self.proc = subprocess.Popen([sys.executable, *runner, "-m", f"hwm_bridge.{module}", *ros_args(params)],
                                     cwd=workdir, env=env, stdout=self._log, stderr=subprocess.STDOUT)

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text()

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, sig=signal.SIGINT, timeout: float = 20.0) -> int:
        if self.alive():
            self.proc.send_signal(sig)
        try:
            rc = self.proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.proc.wait()
            pytest.fail(f"{self.name} did not stop within {timeout} s of signal {sig}; log:\n{self.log()[-3000:]}")
        self._log.close()
        return rc


def stop_all(procs) -> None:
    for p in procs:
        if p.alive():
            p.proc.send_signal(signal.SIGINT)
    for p in procs:
        try:
            p.proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.proc.kill()
            p.proc.wait()


class Monitor:
    """An rclpy node in the test process that keeps the latest status of each /diagnostics source."""

    def __init__(self, name: str = "test_monitor", clock: bool = False, hold_topic: str | None = None):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data

        from hwm_bridge.common import stream_qos
        from hwm_msgs_py.live import DIAGNOSTICS, status_values

        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node(name)
        self.status: dict[str, dict] = {}
        self.history: list[tuple[str, int, str, dict]] = []

        def on_status(data):
            src, level, message, values = status_values(data)
            self.status[src] = dict(values, level=level, message=message)
            self.history.append((src, level, message, values))
        self.node.create_subscription(DiagnosticArray, DIAGNOSTICS, on_status, stream_qos(100), raw=True)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        # (wall time, sim time) of the first and the latest /clock tick
        self.clock_first: tuple[float, int] | None = None
        self.clock_last: tuple[float, int] | None = None
        if clock:
            from rosgraph_msgs.msg import Clock

            from hwm_msgs_py.live import header_stamp_ns

            def on_clock(data):
                tick = (time.monotonic(), header_stamp_ns(data))
                self.clock_first = self.clock_first or tick
                self.clock_last = tick
            # best effort, like rclpy's TimeSource: a watcher must not slow the simulation down
            self.node.create_subscription(Clock, "/clock", on_clock, qos_profile_sensor_data, raw=True)
        if hold_topic:
            # a best-effort subscriber that only makes a node's wait_for_subscribers count it
            from hwm_bridge.common import ros_type
            from hwm_msgs_py.topics import POSE_STAMPED
            self.node.create_subscription(ros_type(POSE_STAMPED), hold_topic, lambda data: None,
                                          qos_profile_sensor_data, raw=True)

    def sim(self) -> dict:
        return self.status.get("hwm_sim: sim_node", {})

    def recorder_last(self) -> dict:
        """The recorder's latest log time per bag topic (ns), from its status."""
        status = self.status.get("hwm_sim: recorder")
        return json.loads(status["last_ns"]) if status else {}

    def wait(self, predicate, timeout: float, what: str, procs=()):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.1)
            if predicate():
                return
            for p in procs:
                if not p.alive():
                    pytest.fail(f"{p.name} exited (status {p.proc.returncode}) while waiting for {what}; "
                                f"log:\n{p.log()[-3000:]}")
        logs = "".join(f"\n--- {p.name}:\n{p.log()[-2000:]}" for p in procs)
        pytest.fail(f"timed out after {timeout} s waiting for {what}; last sim status {self.sim()}{logs}")

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


# a consumer that cannot keep up with a 1 kHz topic, in each of these QoS
SLOW_QOS = ("reliable_keep_all", "reliable_keep_last", "best_effort")
SLOW_SLEEP_S = 0.010


def slow_subscriber(topic: str, qos_name: str, sleep_s: float, out: str) -> int:
    """A consumer that cannot keep up: sleeps ``sleep_s`` per message on ``topic``; at exit
    writes how many messages it got to ``out``."""
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

    from hwm_bridge.common import ros_type
    from hwm_msgs_py.live import truth_channels
    from hwm_msgs_py.rig_assembly import rig_channels
    from hwm_sim.core.config import load_config

    qos = {"reliable_keep_all": QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE),
           "reliable_keep_last": QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE),
           "best_effort": QoSProfile(depth=100, reliability=ReliabilityPolicy.BEST_EFFORT)}[qos_name]
    cfg = load_config()
    types = truth_channels([e.name for e in (*cfg.springs.elements, *cfg.dampers.elements)])
    types.update(rig_channels(cfg.dampers.layout))
    msgtype = types[topic]
    rclpy.init()
    node = rclpy.create_node("slow_subscriber")
    got = [0]

    def on_msg(data):
        got[0] += 1
        time.sleep(sleep_s)
    node.create_subscription(ros_type(msgtype), topic, on_msg, qos, raw=True)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        Path(out).write_text(str(got[0]))
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


class SlowSubscriber:
    """:func:`slow_subscriber` in its own process (its sleeps stall no executor but its own)."""

    def __init__(self, topic: str, qos_name: str, env: dict, work: Path):
        self.name = f"slow_subscriber({qos_name} on {topic})"
        self.out = work / f"slow_{qos_name}.count"
        self.proc = subprocess.Popen([sys.executable, __file__, "--slow-child", topic, qos_name, str(self.out)],
                                     env=env, cwd=work)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        return ""

    def received(self) -> int:
        return int(self.out.read_text()) if self.out.exists() else -1


if __name__ == "__main__":
    if sys.argv[1:2] != ["--slow-child"]:
        raise SystemExit("usage: ros_helpers.py --slow-child TOPIC QOS OUT_FILE")
    raise SystemExit(slow_subscriber(sys.argv[2], sys.argv[3], SLOW_SLEEP_S, sys.argv[4]))
