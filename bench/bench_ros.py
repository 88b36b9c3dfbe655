"""Benchmark of the live ROS 2 node suite on this machine (real rclpy, Fast DDS on loopback).

    .venv/bin/python bench/bench_ros.py [--duration 60] [--afap-duration 20] [--slow QOS,..] [--json FILE]

1. Real time: sim_node, sensor_bridge, control_node (passive) and recorder as separate
   processes, ``--duration`` simulated seconds at 1 kHz with every truth and rig topic
   (~20 topics).  Reports the achieved real-time factor, sample lateness (p99, max: wall
   time of publishing minus the sample's due time), recorder completeness per topic, and
   CPU per node (user + system, % of one core over the run).
2. The same beside a slow subscriber (``--slow``, one run per QoS, default reliable keep-all)
   that sleeps 10 ms per message on /rig/lvdt (1 kHz) from before the start to the end: the
   simulation must keep real time and the recorder get everything, the slow one what it can.
3. As fast as possible, sim_node alone (nobody subscribed): simulated seconds per second.
4. As fast as possible with the whole pipeline: simulated seconds per second, and what the
   recorder got of it (sim_node waits for the recorder and sensor_bridge, so nothing is lost).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "tests"))
sys.path.insert(0, str(REPO))

from ros_helpers import SLOW_QOS, SLOW_SLEEP_S, Monitor, NodeProcess, SlowSubscriber, stop_all, use_domain  # noqa: E402

CLK = os.sysconf("SC_CLK_TCK")
SLOW_TOPIC = "/rig/lvdt"       # a 1 kHz topic


def _stat_cpu_s(stat: str) -> float:
    fields = stat.rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK


def cpu_s(pid: int) -> float:
    """User + system CPU seconds of a process and its threads so far."""
    return _stat_cpu_s(Path(f"/proc/{pid}/stat").read_text())


def thread_cpu_s(pid: int) -> dict[str, float]:
    """CPU seconds so far per thread name of a process (threads of one name summed): tells the
    Python thread (named after the executable) from the middleware's (Fast DDS names its own)."""
    out: dict[str, float] = {}
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            stat = (task / "stat").read_text()
        except OSError:         # the thread ended meanwhile
            continue
        name = stat[stat.index("(") + 1:stat.rindex(")")]
        out[name] = out.get(name, 0.0) + _stat_cpu_s(stat)
    return out


class _Env:
    def __init__(self, domain, work):
        import pytest
        self.mp = pytest.MonkeyPatch()
        self.env = use_domain(self.mp, domain, work / "log")


def run_graph(work: Path, domain: int, duration: float, rtf: float, with_consumers: bool,
              slow: str | None = None) -> dict:
    from hwm_bridge.bringup import missing_tail, stream_topics
    from hwm_sim.core.config import load_config

    e = _Env(domain, work)
    bag = work / f"bag_{domain}"
    procs = []
    epoch = time.time_ns()          # one epoch for sim_node and sensor_bridge, as `hwm run` gives them
    if with_consumers:
        procs += [NodeProcess("recorder", {"bag_path": str(bag)}, e.env, work),
                  NodeProcess("control_node", {"controller": "passive"}, e.env, work),
                  NodeProcess("sensor_bridge", {"wait_for_subscribers": 2, "start_time_ns": epoch}, e.env, work)]
    procs.append(NodeProcess("sim_node", {"duration_s": duration, "real_time_factor": rtf, "start_time_ns": epoch,
                                          "wait_for_subscribers": 2 if with_consumers else 1}, e.env, work))
    slow_proc = SlowSubscriber(SLOW_TOPIC, slow, e.env, work) if slow else None
    monitor = Monitor(f"bench_monitor_{domain}", clock=True,
                      hold_topic=None if with_consumers else "/hwm/tub/pose")
    out: dict = {}
    try:
        monitor.wait(lambda: monitor.sim().get("state") in ("running", "finished"), 120, "the start", procs)
        t0, c0 = time.monotonic(), {p.name: cpu_s(p.proc.pid) for p in procs}
        th0 = {p.name: thread_cpu_s(p.proc.pid) for p in procs}
        monitor.wait(lambda: monitor.sim().get("state") == "finished", duration * 20 + 120, "the end", procs)
        wall = time.monotonic() - t0
        c1 = {p.name: cpu_s(p.proc.pid) for p in procs}
        th1 = {p.name: thread_cpu_s(p.proc.pid) for p in procs}
        status = dict(monitor.sim())
        # /clock as a subscriber saw it, and sim_node's own account from its first batch to its last:
        # a subscriber of an as-fast-as-possible run keeps only the /clock messages it can take,
        # and may get none
        if monitor.clock_first and monitor.clock_last and monitor.clock_last[0] > monitor.clock_first[0]:
            (w0, s0), (w1, s1) = monitor.clock_first, monitor.clock_last
            out.update(clock_wall_s=w1 - w0, clock_sim_s=(s1 - s0) * 1e-9,
                       sim_s_per_wall_s=(s1 - s0) * 1e-9 / (w1 - w0))
        else:
            out.update(clock_wall_s=None, clock_sim_s=None, sim_s_per_wall_s=None)
        run_factor = float(status["run_real_time_factor"])
        out.update(run_sim_s_per_wall_s=run_factor,
                   cpu_percent={n: round(100 * (c1[n] - c0[n]) / wall, 1) for n in c0},
                   lateness_p99_ms=float(status["lateness_p99_ms"]), lateness_max_ms=float(status["lateness_max_ms"]),
                   overruns=int(status["overruns"]), samples_published=int(status["samples_published"]),
                   held_for_consumers=int(status.get("held_for_consumers", 0)),
                   passive_fallbacks=int(status["passive_fallbacks"]),
                   cpu_s_per_sim_s={n: round((c1[n] - c0[n]) / duration, 3) for n in c0},
                   cpu_s_per_sim_s_by_thread={n: {t: round((v - th0[n].get(t, 0.0)) / duration, 3)
                                                  for t, v in sorted(th1[n].items())
                                                  if v - th0[n].get(t, 0.0) >= 0.001 * duration}
                                              for n in th1})
        if with_consumers:
            topics, final = stream_topics(load_config()), epoch + int(round(duration * 1e9))

            def last():
                s = monitor.status.get("hwm_sim: recorder")
                return json.loads(s["last_ns"]) if s else {}
            t_drain = time.monotonic()
            end = t_drain + 30
            while time.monotonic() < end and missing_tail(last(), topics, final):
                monitor.executor.spin_once(timeout_sec=0.1)
            out["recorder_drain_s"] = time.monotonic() - t_drain
            # until everything is in the bag: what a user waiting for the bag gets (the run as
            # sim_node timed it, then the drain from the 1 Hz status's "finished": up to a second
            # of it is missed)
            out["end_to_end_sim_s_per_wall_s"] = duration / (duration / run_factor + out["recorder_drain_s"])
    finally:
        monitor.close()
        logs = {}
        if with_consumers:
            procs[0].stop()
            logs["recorder"] = procs[0].log()
        stop_all(procs + ([slow_proc] if slow_proc else []))
        e.mp.undo()
    if slow_proc:
        out["slow_subscriber"] = {"topic": SLOW_TOPIC, "qos": slow, "sleep_ms_per_message": SLOW_SLEEP_S * 1e3,
                                  "received": slow_proc.received(), "published": int(round(duration * 1000))}
    if with_consumers:
        from hwm_msgs_py.replay import BagReplay
        with BagReplay(bag) as b:
            counts = {t: i.count for t, i in b.topics.items()}
        expected = int(round(duration * 1000))
        # every per-sample stream, and /tf (in sim_node's bundle, so recorded even without tf2_msgs)
        data = {t: n for t, n in counts.items() if t in [*stream_topics(load_config()), "/tf"]}
        out["recorded_topics"] = len(data)
        out["recorder_completeness"] = min(n / expected for n in data.values())
        out["recorded_min_max"] = [min(data.values()), max(data.values()), expected]
        drops = [ln.split()[2] for ln in logs["recorder"].splitlines() if ln.startswith("  /")]
        out["recorder_drops"] = sum(int(d) for d in drops if d.isdigit())
        shutil.rmtree(bag, ignore_errors=True)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="simulated seconds of the real-time runs")
    ap.add_argument("--afap-duration", type=float, default=20.0, help="simulated seconds of the afap runs "
                    "(0 = skip them)")
    ap.add_argument("--slow", default="reliable_keep_all",
                    help=f"comma-separated QoS of a slow subscriber to {SLOW_TOPIC} (one real-time run each, "
                         f"beside the run without one; '' = none): {', '.join(SLOW_QOS)}")
    ap.add_argument("--json", help="write the figures there too")
    ap.add_argument("--profile", help="run every node under cProfile, statistics in DIR/<run>/<node>.prof")
    args = ap.parse_args(argv)
    slow = [q.strip() for q in args.slow.split(",") if q.strip()]
    unknown = set(slow) - set(SLOW_QOS)
    if unknown:
        ap.error(f"--slow: unknown QoS {', '.join(sorted(unknown))}; choose from {', '.join(SLOW_QOS)}")
    work = Path(tempfile.mkdtemp(prefix="bench_ros_"))
    results = {"machine": f"{os.cpu_count()} cores", "load_avg_at_start": os.getloadavg()}
    runs = [("real_time", 90, args.duration, 1.0, True, None)]
    runs += [(f"real_time_slow_{q}", 93 + i, args.duration, 1.0, True, q) for i, q in enumerate(slow)]
    if args.afap_duration > 0:
        runs += [("afap_sim_only", 91, args.afap_duration, 0.0, False, None),
                 ("afap_pipeline", 92, args.afap_duration, 0.0, True, None)]
    for name, domain, duration, rtf, consumers, slow_qos in runs:
        print(f"{name}: {duration:g} simulated s ...", flush=True)
        if args.profile:
            (Path(args.profile) / name).mkdir(parents=True, exist_ok=True)
            os.environ["HWM_PROFILE_DIR"] = str(Path(args.profile).absolute() / name)
        results[name] = run_graph(work, domain, duration, rtf, consumers, slow_qos)
        print(json.dumps(results[name], indent=1), flush=True)
        if args.json:       # what is measured so far survives an interrupted run
            Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    results["load_avg_at_end"] = os.getloadavg()
    if args.json:
        Path(args.json).write_text(json.dumps(results, indent=1) + "\n")
    shutil.rmtree(work, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
