"""recorder: records the ``/hwm``, ``/rig`` and ``/clock`` topics (or a chosen set) into a
rosbag2 MCAP bag per the contract, as the CDR bytes that arrived.

``bag_path`` is checked when the node starts (it must not exist; where it would be created
must be writable).  sim_node's and sensor_bridge's streams are taken from their bundles
(:mod:`hwm_msgs_py.bundle`) and written message by message under their own topics; a stream
whose publisher sends no bundle is subscribed to as any other topic.  Subscriptions are
reliable (when the publishers are), keep-all (or keep-last ``depth`` >= 100, the contract's
minimum), transient-local where every publisher offers it, and each topic's offered QoS goes
into the bag.  The recorder announces its
progress on the sample streams, so sim_node never runs away from it (:mod:`hwm_sim.core.flow`),
and reports a topic with more than one publisher.
``/rig/run_info`` is written first (with ``/tf_static`` for viewers); the bag opens once
run_info and the first stamped sample have arrived (or ``run_info_timeout_s`` after either),
holding back what came before.  Log time is the message's
``header.stamp`` (``/clock``: its time), so a live bag lines up with ``hwm simulate``'s;
messages without a stamp get the recorder's (sim) clock.  Files rotate by size or duration
(see :mod:`hwm_msgs_py.split_bag`).  Drops are counted from gaps in each publisher's
sequence numbers.
"""
from __future__ import annotations

import os
import sys
from collections import deque
from datetime import datetime
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from hwm_bridge.errors import NodeError
from hwm_msgs_py.bundle import RIG_BUNDLE, TRUTH_BUNDLE
from hwm_msgs_py.contract import run_epoch_ns
from hwm_msgs_py.convert import received_run_info
from hwm_msgs_py.errors import HwmDataError
from hwm_msgs_py.live import (
    DIAGNOSTICS,
    header_stamp_ns,
    stamp_offset,
    status_cdr,
    truth_bundle_channels,
    truth_channels,
)
from hwm_msgs_py.rig_assembly import rig_channels
from hwm_msgs_py.scene import Scene
from hwm_msgs_py.split_bag import SplitBagWriter
from hwm_msgs_py.topics import RUN_INFO, topic_spec
from hwm_sim.core.config import load_config
from hwm_sim.core.model import build_model
from hwm_sim.core.recording import DropCounter, OpenGate, TopicCount

from .common import (
    PolledSubscriptions,
    ProgressReporter,
    PublisherCensus,
    StreamInput,
    declare_all,
    node_main,
    ros_type,
    sim_time_overrides,
    steady_clock,
    stream_qos,
)
from .params import RECORDER

# topics that are the middleware's, not the run's
_IGNORED = {"/parameter_events", "/rosout", "/tf_static"}


def bag_qos(profile: QoSProfile) -> Qos:
    """rclpy's view of an offered QoS -> the rosbags record of it (same enum values as rmw)."""
    def t(d) -> QosTime:
        sec, nsec = divmod(d.nanoseconds, 1_000_000_000)
        return QosTime(sec=sec, nsec=nsec)
    return Qos(history=QosHistory(int(profile.history)), depth=profile.depth,
               reliability=QosReliability(int(profile.reliability)), durability=QosDurability(int(profile.durability)),
               deadline=t(profile.deadline), lifespan=t(profile.lifespan),
               liveliness=QosLiveliness(int(profile.liveliness)),
               liveliness_lease_duration=t(profile.liveliness_lease_duration),
               avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def check_new_bag_path(path: Path) -> Path:
    """``path`` as a bag directory to create: refused (:class:`NodeError`) if it exists or if
    the directory it would be created in is not writable, before anything is recorded."""
    if path.exists() or path.is_symlink():
        raise NodeError(f"parameter bag_path: {path} exists already; a bag is only ever written into a new "
                        "directory (choose another bag_path)")
    parent = path.absolute().parent
    while not parent.exists():          # the writer creates missing parents
        parent = parent.parent
    if not parent.is_dir():
        raise NodeError(f"parameter bag_path: cannot create {path}: {parent} is not a directory")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise NodeError(f"parameter bag_path: cannot create {path}: {parent} is not writable")
    return path


class Recorder(Node):
    """Selected topics in, a split MCAP bag out; a lossless consumer of the sample streams."""

    def __init__(self, argv=None, **kwargs):
        kwargs.setdefault("parameter_overrides", sim_time_overrides(argv))
        super().__init__("recorder", **kwargs)
        p = declare_all(self, RECORDER)
        self.bag_path = check_new_bag_path(Path(p["bag_path"] or datetime.now().strftime("hwm_%Y%m%d_%H%M%S")))
        self.shown_path = Path(p["report_path"]) if p["report_path"] else self.bag_path
        self.depth = p["depth"]
        if 0 < self.depth < 100:
            raise NodeError(f"parameter depth: {self.depth} is below the contract's keep-last minimum of 100 "
                            "(0 = keep-all)")
        self.wanted = [t.strip() for t in p["topics"].split(",") if t.strip()]
        self.prefixes = [x.strip() for x in p["prefixes"].split(",") if x.strip()]
        self.max_bytes = int(p["max_file_size_mb"] * 1e6)
        self.max_ns = int(p["max_file_duration_s"] * 1e9)
        self.info_timeout = p["run_info_timeout_s"]
        self.compress = p["compress"]
        cfg = load_config(p["config_file"] or None)
        self.scene = Scene.from_model(cfg, build_model(cfg, cfg.simulation.model))
        elements = [e.name for e in (*cfg.springs.elements, *cfg.dampers.elements)]
        # the per-sample streams whose progress sim_node waits for
        self.streams = {*truth_channels(elements), *rig_channels(cfg.dampers.layout)}

        self.polled = PolledSubscriptions(self)
        # sim_node's and sensor_bridge's streams come in their bundles (hwm_msgs_py.bundle)
        bundled = {TRUTH_BUNDLE: truth_bundle_channels(elements), RIG_BUNDLE: rig_channels(cfg.dampers.layout)}
        self.inputs = [StreamInput(self, b, chosen, self._direct_qos) for b, channels in bundled.items()
                       if (chosen := {t: m for t, m in channels.items() if self._selected(t)})]
        self.carried = {t for i in self.inputs for t in i.channels}
        self.types: dict[str, str] = {}
        self.qos: dict[str, list[Qos]] = {}
        self.stamp_at: dict[str, int | None] = {}     # where the log-time stamp is in the CDR
        self.drops = DropCounter()
        self.last_ns: dict[str, int] = {}      # latest log time per topic
        self.held: deque[tuple[str, int, bytes]] = deque()
        self.run_info_raw: bytes | None = None
        self.bag: SplitBagWriter | None = None
        self.steady = steady_clock()
        self.gate = OpenGate(self.info_timeout)
        self.closed = False
        self.unknown_types: set[str] = set()
        self.progress = ProgressReporter(self)
        self.census = PublisherCensus(self)
        self.create_timer(1.0 / p["tick_rate_hz"], self._tick, clock=self.steady)
        self.create_timer(0.5, self._discover, clock=self.steady)
        # what it has so far, so a bringup knows when the recorder has caught up
        self.status_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, stream_qos(10))
        self.create_timer(0.5, self._publish_status, clock=self.steady)
        self._discover()
        self.get_logger().info(f"recording {', '.join(self.wanted) or 'topics under ' + ', '.join(self.prefixes)} "
                               f"into {self.shown_path}")

    def _selected(self, topic: str) -> bool:
        if topic in _IGNORED:
            return False
        return topic in self.wanted if self.wanted else any(topic.startswith(p) for p in self.prefixes)

    def _discover(self):
        for finding in self.census.check():
            self.get_logger().error(finding)
        for inp in self.inputs:
            for topic in inp.route():
                self.get_logger().info(f"{topic}: its publisher sends no {inp.bundle_topic}; recording it topic "
                                       "by topic")
                self._register(topic, inp.channels[topic])
        for topic, types in self.get_topic_names_and_types():
            if topic in self.polled.subs or topic in self.carried or not self._selected(topic):
                continue
            if not self.get_publishers_info_by_topic(topic):
                continue
            try:
                cls = ros_type(types[0])
            except LookupError as exc:
                self._cannot_record(topic, exc)
                continue
            if self._register(topic, types[0]):
                self.polled.add(topic, cls, self._direct_qos(topic))

    def _cannot_record(self, topic: str, why) -> None:
        if topic not in self.unknown_types:
            self.get_logger().error(f"cannot record {topic}: {why}")
            self.unknown_types.add(topic)

    def _direct_qos(self, topic: str) -> QoSProfile:
        """What the recorder asks of ``topic``'s publishers when it subscribes to them."""
        offered = [p.qos_profile for p in self.get_publishers_info_by_topic(topic)]
        reliable = all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
        latched = bool(offered) and all(q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered)
        if not reliable:
            self.get_logger().warning(f"{topic} has a best-effort publisher: recording best-effort, "
                                      "messages may be lost")
        return QoSProfile(history=HistoryPolicy.KEEP_ALL if self.depth == 0 else HistoryPolicy.KEEP_LAST,
                          depth=max(self.depth, 1),
                          reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)

    def _register(self, topic: str, msgtype: str) -> bool:
        """Make ``topic`` a bag topic (its type, where its stamp is, the QoS its publishers offer);
        False (said once) if its type is not one the bag can describe."""
        if topic in self.types:
            return True
        try:
            self.stamp_at[topic] = stamp_offset(msgtype)
        except KeyError as exc:
            self._cannot_record(topic, f"type {exc} is not a Jazzy type")
            return False
        self.types[topic] = msgtype
        self.qos[topic] = [bag_qos(p.qos_profile) for p in self.get_publishers_info_by_topic(topic)]
        if not self.qos[topic] and (spec := topic_spec(topic)) is not None:
            # in a bundle only (/tf where tf2_msgs is missing): what the contract offers it with
            self.qos[topic] = [spec.qos]
        self.drops.topics.setdefault(topic, TopicCount())
        self.census.add(topic)
        if self.bag is not None:
            self.bag.add_topic(topic, msgtype, self.qos[topic])
        return True

    def _carried_type(self, topic: str) -> str:
        return next(i.channels[topic] for i in self.inputs if topic in i.channels)

    def _log_ns(self, topic: str, raw: bytes) -> int:
        at = self.stamp_at[topic]
        stamp = None if at is None else header_stamp_ns(raw, at)
        return self.get_clock().now().nanoseconds if stamp is None else stamp

    def _tick(self):
        if self.closed:
            return
        arrived = {t: [(raw, info.get("publication_sequence_number")) for raw, info in items]
                   for t, items in self.polled.drain().items()}
        for inp in self.inputs:
            arrived.update(inp.drain())
        for topic, items in arrived.items():
            if not self._register(topic, self.types.get(topic) or self._carried_type(topic)):
                continue
            for raw, seq in items:
                self.drops.add(topic, seq)
                if topic == RUN_INFO and self.bag is None:
                    self.run_info_raw = bytes(raw)
                    continue
                log_ns = self._log_ns(topic, raw)
                self.last_ns[topic] = max(log_ns, self.last_ns.get(topic, 0))
                self.held.append((topic, log_ns, raw))
        streams = [t for t in self.types if t in self.streams]
        if streams:
            self.progress.report(min(self.last_ns.get(t, 0) for t in streams))
        if self.bag is None:
            stamped = any(t > 0 for _, t, _ in self.held)
            if not self.gate.ready(self.steady.now().nanoseconds, self.run_info_raw is not None, bool(self.held),
                                   stamped):
                return
            if not stamped and self.get_clock().now().nanoseconds == 0:
                # neither a stamp nor a clock yet (a latched /robot_description came first): a bag that
                # started at 0 would put the run's epoch-stamped samples ~1.8e18 ns after its start
                return
            self._open()
        # each message leaves the queue as it is written: a tick cut short by an error is finished by
        # close() without writing one twice
        while self.held:
            topic, log_ns, raw = self.held.popleft()
            self.bag.write(topic, max(log_ns, self.bag.start_ns), raw)

    def _publish_status(self):
        total, n_topics = self.drops.received, len(self.drops.topics)
        drops = self.drops.dropped + sum(i.bundles_lost for i in self.inputs)
        others = self.census.summary()
        level = 2 if others else 1 if drops else 0
        self.status_pub.publish(status_cdr(
            self.get_clock().now().nanoseconds, "hwm_sim: recorder", level,
            f"{total} messages on {n_topics} topics, {drops} dropped" + (f"; {others}" if others else ""),
            {"received": total, "dropped": drops, "topics": n_topics, "last_ns": self.last_ns,
             "bag": str(self.shown_path) if self.bag is not None else "", "other_publishers": others}, "recorder"))

    def _run_epoch_ns(self) -> int:
        """The run's epoch as its run_info states it, 0 if it states none (or is no contract
        run_info: the writer says so)."""
        try:
            return run_epoch_ns(received_run_info(self.run_info_raw, RUN_INFO)) if self.run_info_raw else 0
        except HwmDataError:
            return 0

    def _open(self):
        times = [t for _, t, _ in self.held if t > 0]
        start = min(times) if times else max(1, self.get_clock().now().nanoseconds)
        # the bag starts at the run's t = 0 when it comes first, so what is stamped there
        # (control_node's opening command) is logged at its stamp however late it arrives
        epoch = self._run_epoch_ns()
        if 0 < epoch < start:
            start = epoch
        run_info = self.run_info_raw
        if run_info is None:
            self.get_logger().warning(f"no {RUN_INFO} after {self.info_timeout:g} s of data: the bag will not be a "
                                      "contract bag")
        try:
            check_new_bag_path(self.bag_path)     # again: someone may have created it since the start
        except NodeError:
            self.closed = True                    # record nothing more, and say so once
            raise
        try:
            self.bag = SplitBagWriter(self.bag_path, start_ns=start, run_info=run_info,
                                      tf_static=self.scene.tf_static_msg(start), max_file_bytes=self.max_bytes,
                                      max_file_duration_ns=self.max_ns, compress=self.compress).open()
        except HwmDataError as exc:       # a run_info that is not the contract's: the path was checked
            self.get_logger().error(f"{exc}; recording {RUN_INFO} as an ordinary topic")
            self.bag = SplitBagWriter(self.bag_path, start_ns=start, tf_static=self.scene.tf_static_msg(start),
                                      max_file_bytes=self.max_bytes, max_file_duration_ns=self.max_ns,
                                      compress=self.compress).open()
            self.held.insert(0, (RUN_INFO, start, run_info))
        for topic, msgtype in self.types.items():
            if not (topic == RUN_INFO and self.bag.run_info is not None):   # the writer declared it
                self.bag.add_topic(topic, msgtype, self.qos[topic])
        self.get_logger().info(f"bag {self.shown_path} open")

    def close(self) -> dict:
        """Write what is queued, close the bag; returns {topic: (received, dropped or None)}."""
        if not self.closed:
            self._tick()
            if self.bag is None and (self.held or self.run_info_raw is not None):
                self._open()
                self._tick()
            self.closed = True
            if self.bag is not None:
                self.bag.close()
        return {t: (c.received, c.dropped) for t, c in self.drops.topics.items()}

    def report(self) -> str:
        stats = self.close()
        if self.bag is None:
            return f"recorder: nothing recorded (no selected topic had a publisher); no bag at {self.shown_path}"
        lines = [f"recorder: bag {self.shown_path} ({len(self.bag.closed_files)} file(s))",
                 f"  {'topic':44s} {'received':>9s} {'dropped':>8s}"]
        for topic in sorted(stats):
            n, d = stats[topic]
            lines.append(f"  {topic:44s} {n:9d} {'?' if d is None else d:>8}")
        lines.append(f"  {'total':44s} {sum(n for n, _ in stats.values()):9d}")
        for inp in self.inputs:
            if inp.bundles:
                # the streams in it came this way: a lost bundle is where their drops would show
                lines.append(f"  {inp.bundle_topic:44s} {inp.bundles:9d} {inp.bundles_lost:>8}")
        return "\n".join(lines)

    def on_exit(self):
        print(self.report(), file=sys.stdout, flush=True)


def main(args=None) -> int:
    return node_main(lambda argv: Recorder(argv), args)


if __name__ == "__main__":
    raise SystemExit(main())
