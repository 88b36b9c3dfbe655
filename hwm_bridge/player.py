"""player: replays any rosbag2 bag that follows the contract (ours or anyone's) onto its
topics with the original timing times ``rate``, publishing /clock from the bag's log time.

Messages go out as the CDR bytes stored in the bag.  A topic whose type has no Python
message package here (e.g. ``tf2_msgs`` is not in the PyPI wheels) or is not a Jazzy type
is named and left out; a requested topic the bag lacks stops the player with its name.
A contract version 1 bag goes out under version 2 names (see :mod:`hwm_msgs_py.replay`).
The bag's own /clock is not replayed when the player publishes the clock: one /clock
publisher only.  Never run it together with sim_node, which owns /clock too.
"""
from __future__ import annotations

from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosReliability
from rosgraph_msgs.msg import Clock as ClockMsg

from hwm_bridge.errors import NodeError
from hwm_msgs_py.contract import SCHEMA
from hwm_msgs_py.live import clock_cdr
from hwm_msgs_py.replay import BagReplay
from hwm_msgs_py.topics import CLOCK

from .common import Outbox, SubscriberWait, declare_all, node_main, ros_type, steady_clock, stream_qos
from .params import PLAYER


class Player(Node):
    def __init__(self, argv=None, **kwargs):
        super().__init__("player", **kwargs)
        p = declare_all(self, PLAYER)
        path, topics, tick = p["bag_path"], p["topics"], p["tick_rate_hz"]
        self.rate, self.loop, self.offset_s = p["rate"], p["loop"], p["start_offset_s"]
        self.publish_clock, self.exit_when_done = p["publish_clock"], p["exit_when_done"]
        if not path:
            raise NodeError("parameter bag_path: no bag given (--ros-args -p bag_path:=DIR)")
        wanted = [t.strip() for t in topics.split(",") if t.strip()] or None
        self.bag = BagReplay(path, wanted).open()
        for topic, msgtype in self.bag.unknown.items():
            self.get_logger().warning(f"not replaying {topic}: {msgtype} is not a ROS 2 Jazzy message type")
        if self.bag.schema is None:
            self.get_logger().warning(f"{path}: {self.bag.run_info_problem}: not a contract bag, replaying it anyway")
        elif self.bag.schema != SCHEMA:
            self.get_logger().info(f"{path} is a {self.bag.schema} bag: replaying it under {SCHEMA} names")
        self.pubs = {}
        for topic, t in self.bag.topics.items():
            if topic == CLOCK and self.publish_clock:
                self.get_logger().info(f"the bag's {CLOCK} is replaced by the player's clock")
                continue
            try:
                cls = ros_type(t.msgtype)
            except LookupError as exc:
                self.get_logger().warning(f"not replaying {topic}: {exc}")
                continue
            latched = t.qos.durability == QosDurability.TRANSIENT_LOCAL
            if t.qos.reliability == QosReliability.BEST_EFFORT:
                qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=max(1, t.qos.depth),
                                 reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE)
            else:
                # latched topics keep what the bag offered; streams are replayed lossless
                qos = stream_qos(max(1, t.qos.depth) if latched else None, latched)
            self.pubs[topic] = self.create_publisher(cls, topic, qos)
        self.clock_pub = self.create_publisher(ClockMsg, CLOCK, stream_qos()) if self.publish_clock else None
        self.steady = steady_clock()
        self.wait = SubscriberWait(self, p["wait_for_subscribers"], p["wait_timeout_s"], self.steady, "starting")
        self.counts = dict.fromkeys(self.pubs, 0)
        self.outbox = Outbox()
        self.passes = 0
        self._restart()
        self.create_timer(1.0 / tick, self._tick, clock=self.steady)
        self.get_logger().info(f"replaying {len(self.pubs)} topics of {path} at {self.rate:g}x"
                               f"{', looping' if self.loop else ''}")

    def _restart(self):
        self.origin_ns = self.bag.start_ns + int(self.offset_s * 1e9)
        self.messages = self.bag.messages(self.origin_ns)
        self.pending = next(self.messages, None)
        self.wall0 = None
        self.passes += 1

    def _ready(self) -> bool:
        return self.wait.released(lambda: {t: p.get_subscription_count() for t, p in self.pubs.items()})

    def _tick(self):
        if not self._ready() or not self.outbox.flush():
            return
        now = self.steady.now().nanoseconds
        if self.wall0 is None:
            self.wall0 = now
        horizon = self.origin_ns + int((now - self.wall0) * self.rate)
        last = None
        while self.pending is not None and self.pending[1] <= horizon:
            topic, log_ns, data = self.pending
            pub = self.pubs.get(topic)
            if pub is not None:
                self.outbox.put(pub, bytes(data))
                self.counts[topic] += 1
            last = log_ns
            self.pending = next(self.messages, None)
        if last is not None and self.clock_pub is not None:
            self.outbox.put(self.clock_pub, clock_cdr(last))
        if not self.outbox.flush():
            return
        if self.pending is None:
            if self.loop:
                self._restart()
            elif self.exit_when_done:
                self._finish()

    def _finish(self):
        for topic, pub in self.pubs.items():
            if not pub.wait_for_all_acked(Duration(seconds=5.0)):
                self.get_logger().warning(f"{topic}: not every subscriber acknowledged the last messages")
        total = sum(self.counts.values())
        self.get_logger().info(f"done: {total} messages on {len(self.pubs)} topics")
        self.bag.close()
        self.context.try_shutdown()


def main(args=None) -> int:
    return node_main(lambda argv: Player(argv), args)


if __name__ == "__main__":
    raise SystemExit(main())
