"""``hwm run``: sim_node + sensor_bridge + control_node + recorder for one spin programme.

By default the four nodes share one process and one SingleThreadedExecutor (rclpy's form
of composition); ``--processes`` starts each as its own process (``python -m
hwm_bridge.<node>``), as ``ros2 launch`` would.  Either way sim_node and the bridge hold
their first sample back until the recorder and the other consumers have subscribed,
sim_node also until the controller is up and the controller its first command until
sim_node and the recorder listen (so the bag has the loop closed from t = 0), the run
ends at ``--duration`` simulated seconds, the recorder gets the last messages and closes
the bag, and a summary follows: bag path, per-topic counts, peak tub displacement (LVDT),
minimum cabinet stability margins.

rclpy is imported only when the command runs, so ``hwm --help`` works without ROS.
"""
from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

import numpy as np

from hwm_bridge.environment import RUN_DEFAULTS, apply_defaults
from hwm_bridge.errors import NodeError
from hwm_sim.core.arguments import DURATION_S, SEED, SPEED_RPM, number
from hwm_sim.core.errors import HwmError, Terminated

# after the simulation ends, how long (wall) the recorder may take to get the last samples: a
# sample lost on the way is repaired after the writer's next heartbeat, up to 3 s later
_DRAIN_LIMIT_S = 20.0


def add_run_parser(subparsers) -> None:
    r = subparsers.add_parser("run", help="live ROS 2 run: sim + sensor bridge + controller + recorder")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--speed-rpm", type=SPEED_RPM, help="spin-up to this speed, thesis eq. (2.28) (default from config)")
    g.add_argument("--program", help="speed programme YAML")
    r.add_argument("--duration", type=DURATION_S, help="simulated seconds (default from config)")
    r.add_argument("--controller", default="passive", help="damper controller plugin (default passive)")
    r.add_argument("--out", help="bag directory to create (default bags/run_<date>_<time>)")
    r.add_argument("--processes", action="store_true", help="one process per node instead of one process")
    r.add_argument("--config", help="machine config YAML (default: config/lg_wd8990tds.yaml)")
    r.add_argument("--model", choices=["6dof", "3dof", "2dof"], help="default from config")
    r.add_argument("--seed", type=SEED, help="sensor noise / gain-error seed (default from config)")
    r.add_argument("--real-time-factor", type=number(0.0, 1000.0), default=1.0,
                   help="simulated seconds per wall second; 0 = as fast as possible (default 1)")
    r.add_argument("--run-id", help="run_info.run_id (default: the bag's name)")
    r.add_argument("--force", action="store_true", help="replace --out if it is a bag hwm wrote")
    r.add_argument("--compress", choices=["zstd", "none"], default="zstd", help="MCAP chunk compression of the "
                   "recorded bag (default zstd)")
    r.set_defaults(func=run_main)


def _plan(args) -> dict:
    """Validated settings and the parameters of each node."""
    from hwm_sim.core.config import load_config
    from hwm_sim.core.spin_profile import Programme

    cfg = load_config(args.config)
    duration = cfg.simulation.duration_s if args.duration is None else args.duration
    if not duration > 0:
        raise NodeError(f"--duration must be > 0, got {duration}")
    out = Path(args.out) if args.out else Path("bags") / datetime.now().strftime("run_%Y%m%d_%H%M%S")
    speed = cfg.drum.speed_rpm if args.speed_rpm is None else args.speed_rpm
    setpoint = speed
    program = ""
    if args.program:
        program = str(Path(args.program).resolve())
        setpoint = Programme.load(program).setpoint(duration) * 60.0 / (2.0 * math.pi)
    # one epoch for the sim clock and the rig's run_info: the wall clock now
    common = {"config_file": str(Path(args.config).resolve()) if args.config else "", "start_time_ns": time.time_ns()}
    if args.model:
        common["model"] = args.model
    sim = {**common, "speed_rpm": float(speed), "programme_file": program, "duration_s": float(duration),
           "real_time_factor": float(args.real_time_factor), "wait_for_subscribers": 2, "wait_for_controller": True}
    bridge = {**common, "speed_setpoint_rpm": float(setpoint), "run_id": args.run_id or out.name,
              "wait_for_subscribers": 2}
    if args.seed is not None:
        bridge["seed"] = int(args.seed)
    return {"duration": duration, "out": out, "cfg": cfg, "params": {
        "sim_node": sim, "sensor_bridge": bridge, "control_node": {"controller": args.controller,
                                                                  "wait_for_subscribers": 2},
        "recorder": {"bag_path": str(out), "config_file": common["config_file"], "compress": args.compress == "zstd"},
    }}


def stream_topics(cfg) -> list[str]:
    """Bag names of every per-sample truth and rig topic a run of ``cfg`` records."""
    from hwm_msgs_py.live import truth_channels
    from hwm_msgs_py.rig_assembly import rig_channels

    names = [e.name for e in (*cfg.springs.elements, *cfg.dampers.elements)]
    return [*truth_channels(names), *rig_channels(cfg.dampers.layout)]


def missing_tail(last_ns: dict, topics: list[str], final_ns: int) -> list[str]:
    """The topics whose last recorded sample is not yet the run's last."""
    return [t for t in topics if last_ns.get(t, 0) < final_ns]


def _final_ns(plan: dict) -> int:
    rate = plan["cfg"].simulation.output_rate_hz
    return plan["params"]["sim_node"]["start_time_ns"] + int(round(round(plan["duration"] * rate) / rate * 1e9))


# what `hwm run` says when a signal stopped it (exit status 128 + the signal's number, as a shell's)
_STOPPED_BY = {128 + signal.SIGINT: "interrupted", 128 + signal.SIGTERM: "terminated"}


def _exit_status(rc: int, came: list[int]) -> int:
    """A run's exit status: a signal's (128 + its number) unless the run had failed otherwise."""
    return 128 + came[0] if came and rc in (0, *_STOPPED_BY) else rc


class _RunStopped(Exception):
    """The run ended early (interrupted, a node died); the bag keeps what was recorded."""

    def __init__(self, rc: int):
        super().__init__(rc)
        self.rc = rc


def run_main(args) -> int:
    from hwm_sim.core.outputs import StagedOutput
    from hwm_sim.core.progress import Progress

    apply_defaults(RUN_DEFAULTS)
    t0 = time.perf_counter()
    try:
        plan = _plan(args)
        # the recorder writes beside --out; the bag is renamed into place when the run ends, and
        # a run that stops early still keeps what was recorded (marked incomplete)
        with StagedOutput(plan["out"], force=args.force, keep_partial=True,
                          log=lambda msg: print(f"hwm run: {msg}", file=sys.stderr)) as path:
            plan["params"]["recorder"].update(bag_path=str(path), report_path=str(plan["out"]))
            progress = Progress(f"hwm run {plan['duration']:g} s")
            rc = (_run_processes if args.processes else _run_in_process)(plan, progress)
            if rc != 0:
                raise _RunStopped(rc)
    except HwmError as exc:
        print(f"hwm run: error: {exc}", file=sys.stderr)
        return 2
    except _RunStopped as stop:
        if stop.rc in _STOPPED_BY:
            print(f"hwm run: {_STOPPED_BY[stop.rc]}; the bag holds what was recorded (exit status {stop.rc})",
                  file=sys.stderr)
        return stop.rc
    print(f"wall time {time.perf_counter() - t0:.1f} s for {plan['duration']:g} simulated s "
          f"({'one process per node' if args.processes else 'one process'})")
    print(format_summary(summarize(plan["out"])))
    return 0


def _overrides(params: dict) -> list:
    from rclpy.parameter import Parameter
    return [Parameter(k, value=v) for k, v in params.items()]


def _run_in_process(plan: dict, progress) -> int:
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.signals import SignalHandlerOptions

    from .common import stop_signals
    from .control_node import ControlNode
    from .recorder import Recorder
    from .sensor_bridge import SensorBridge
    from .sim_node import SimNode

    # Ctrl-C and SIGTERM stop the run between callbacks, never inside one (the recorder's, say)
    with stop_signals() as stopped:
        rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
        p = plan["params"]
        sim_time = [Parameter("use_sim_time", value=True)]
        nodes = []
        try:
            recorder = Recorder(parameter_overrides=_overrides(p["recorder"]) + sim_time)
            nodes.append(recorder)
            nodes.append(ControlNode(parameter_overrides=_overrides(p["control_node"]) + sim_time))
            nodes.append(SensorBridge(parameter_overrides=_overrides(p["sensor_bridge"]) + sim_time))
            sim = SimNode(parameter_overrides=_overrides(p["sim_node"]))
            nodes.append(sim)
        except (HwmError, ParameterException) as exc:
            print(f"hwm run: error: {exc}", file=sys.stderr)
            for n in nodes:
                n.destroy_node()
            rclpy.try_shutdown()
            return 2
        executor = SingleThreadedExecutor()
        for n in nodes:
            executor.add_node(n)
        try:
            while rclpy.ok() and not sim.finished and not stopped:
                executor.spin_once(timeout_sec=0.05)
                progress(min(1.0, sim.sim.t / plan["duration"]))
            topics, final = stream_topics(plan["cfg"]), _final_ns(plan)
            t_end = time.monotonic()
            while not stopped and rclpy.ok() and missing_tail(recorder.last_ns, topics, final) and \
                    time.monotonic() - t_end < _DRAIN_LIMIT_S:
                executor.spin_once(timeout_sec=0.05)
            late = missing_tail(recorder.last_ns, topics, final)
            if late and not stopped:
                print(f"hwm run: warning: after {_DRAIN_LIMIT_S:g} s the recorder still lacks the last samples of "
                      f"{', '.join(late)}", file=sys.stderr)
        finally:
            with stop_signals(escalate=False) as came:
                print(recorder.report())
                executor.shutdown()
                for n in nodes:
                    n.destroy_node()
                rclpy.try_shutdown()
    return _exit_status(0, [*stopped, *came])


def _ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        text = json.dumps(v) if isinstance(v, bool) else (repr(v) if isinstance(v, float) else str(v))
        out += ["-p", f"{k}:={text if v != '' else repr('')}"]
    return out


def _run_processes(plan: dict, progress) -> int:
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.node import Node

    from hwm_msgs_py.live import DIAGNOSTICS, status_values

    from .common import stop_signals, stream_qos

    order = ["recorder", "control_node", "sensor_bridge", "sim_node"]
    procs: dict[str, subprocess.Popen] = {}
    for name in order:
        procs[name] = subprocess.Popen([sys.executable, "-m", f"hwm_bridge.{name}", *_ros_args(plan["params"][name])])
    rclpy.init()
    monitor = Node("hwm_run_monitor")
    status, recorded = {}, {}

    def on_status(data):
        name, _, _, values = status_values(data)
        if name == "hwm_sim: sim_node":
            status.update(values)
        elif name == "hwm_sim: recorder":
            recorded.update(json.loads(values["last_ns"]))
    monitor.create_subscription(DiagnosticArray, DIAGNOSTICS, on_status, stream_qos(10), raw=True)
    executor = SingleThreadedExecutor()
    executor.add_node(monitor)
    rc = 0
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.1)
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead:
                print(f"hwm run: error: {', '.join(dead)} exited early (status "
                      f"{', '.join(str(procs[n].returncode) for n in dead)})", file=sys.stderr)
                rc = 1
                break
            if "sim_time_s" in status:
                progress(min(1.0, float(status["sim_time_s"]) / plan["duration"]))
            if status.get("state") == "finished":
                break
        topics, final, t_end = stream_topics(plan["cfg"]), _final_ns(plan), time.monotonic()
        while rc == 0 and rclpy.ok() and missing_tail(recorded, topics, final) and \
                time.monotonic() - t_end < _DRAIN_LIMIT_S:
            executor.spin_once(timeout_sec=0.1)
        late = missing_tail(recorded, topics, final)
        if rc == 0 and late:
            print(f"hwm run: warning: after {_DRAIN_LIMIT_S:g} s the recorder still lacks the last samples of "
                  f"{', '.join(late)}", file=sys.stderr)
    except Terminated:
        rc = 128 + signal.SIGTERM
    except (KeyboardInterrupt, ExternalShutdownException):
        rc = 128 + signal.SIGINT
    finally:
        with stop_signals(escalate=False) as came:
            for name in order:          # recorder first: it closes the bag on SIGINT
                p = procs[name]
                if p.poll() is None:
                    p.send_signal(signal.SIGINT)
                try:
                    p.wait(timeout=20)
                except subprocess.TimeoutExpired:
                    print(f"hwm run: {name} did not stop on SIGINT within 20 s; terminating it", file=sys.stderr)
                    p.terminate()
                    p.wait()
            executor.shutdown()
            monitor.destroy_node()
            rclpy.try_shutdown()
    return _exit_status(rc, came)


def summarize(bag: Path) -> dict:
    """Bag path, per-topic counts, peak LVDT displacement, minimum stability margins."""
    from hwm_msgs_py.replay import BagReplay
    from hwm_msgs_py.rig_reader import read_rig_bag, read_topics
    from hwm_msgs_py.topics import STABILITY

    with BagReplay(bag) as b:
        counts = {t: info.count for t, info in sorted(b.topics.items())}
        counts.update(dict.fromkeys(b.unknown))
    out = {"bag": str(bag), "counts": counts}
    rig = read_rig_bag(bag)
    r = np.hypot(rig.lvdt[:, 0], rig.lvdt[:, 1])
    k = int(np.argmax(r))
    out["peak_displacement_m"] = float(r[k])
    out["peak_displacement_t_s"] = float(rig.t[k])
    out["peak_abs_x_m"], out["peak_abs_y_m"] = (float(v) for v in np.abs(rig.lvdt).max(axis=0))
    if STABILITY in counts:
        mins: dict[str, float] = {}
        for msg in read_topics(bag, [STABILITY])[STABILITY].messages():
            for kv in msg.status[0].values:
                mins[kv.key] = min(mins.get(kv.key, math.inf), float(kv.value))
        out["min_margins"] = mins
    return out


def format_summary(s: dict) -> str:
    lines = [f"bag: {s['bag']}", "messages per topic:"]
    lines += [f"  {t:44s} {'?' if n is None else n:>8}" for t, n in s["counts"].items()]
    lines.append(f"peak tub displacement (LVDT, x-y): {s['peak_displacement_m'] * 1e3:.3f} mm at "
                 f"t = {s['peak_displacement_t_s']:.3f} s (|x| max {s['peak_abs_x_m'] * 1e3:.3f} mm, "
                 f"|y| max {s['peak_abs_y_m'] * 1e3:.3f} mm)")
    for key, value in s.get("min_margins", {}).items():
        lines.append(f"min {key.replace('_', ' ')}: {value:.4f}")
    return "\n".join(lines)
