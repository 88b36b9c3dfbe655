"""What every hwm node shares: the Jazzy main() pattern, parameter declaration from the tables
of :mod:`hwm_bridge.params`, the QoS of the live streams, the producers' bundles and per-sample
topics and the consumers' way of taking them, the lossless consumers' progress announcements,
the single-publisher check, rclpy message classes by name, and polled subscriptions.

Polled subscriptions exist because at 1 kHz x ~20 topics the executor's per-message dispatch
is the bottleneck: measured on this machine, draining a subscription with ``take_message``
from one timer costs about 9 us per message against about 34 us through a callback.
"""
from __future__ import annotations

import contextlib
import importlib
import math
import signal
import sys
import weakref
from collections import deque
from collections.abc import Callable, Sequence

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.callback_groups import CallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.executors import SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import TimeReference
from std_msgs.msg import UInt8MultiArray

from hwm_msgs_py.bundle import pack_bundle, unpack_bundle
from hwm_msgs_py.errors import HwmDataError
from hwm_msgs_py.live import PROGRESS
from hwm_msgs_py.topics import CLOCK
from hwm_sim.core.errors import HwmError

from .environment import PUBLICATION_MODE, apply_defaults
from .errors import NodeError
from .params import Param

STEADY = ClockType.STEADY_TIME


def steady_clock() -> Clock:
    return Clock(clock_type=STEADY)


def ros_type(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Name``; a clear error if its package is not installed."""
    pkg, _, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{pkg}.msg"), name)
    except (ImportError, AttributeError):
        raise LookupError(f"message type {msgtype} is not installed (no Python package {pkg}.msg "
                          f"with {name})") from None


# How much history the live sample streams keep (reliable keep-last): longer than the lag a
# lossless consumer is allowed (CONSUMER_LAG_S) plus Fast DDS's repair window (a writer
# announces what it holds every 3 s; a sample lost on the way is re-sent only while held).
STREAM_HISTORY_S = 5.0
# How far (simulated s) a lossless consumer (sensor_bridge, recorder) may lag before sim_node
# holds; and how long (wall s) it may make no progress before sim_node stops waiting for it.
CONSUMER_LAG_S = 1.0
CONSUMER_STALE_S = 5.0


def stream_qos(depth: int | None = None, latched: bool = False) -> QoSProfile:
    """Reliable; keep-all when ``depth`` is None (what our lossless readers and the player's
    publishers use), else keep-last ``depth``."""
    durability = DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE
    if depth is None:
        return QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                          durability=durability)
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=ReliabilityPolicy.RELIABLE,
                      durability=durability)


def sample_stream_qos(rate_hz: float) -> QoSProfile:
    """What sim_node and sensor_bridge offer on a stream of ``rate_hz`` messages per (simulated)
    second: reliable keep-last ``STREAM_HISTORY_S`` of it (at least the contract's 100).

    A keep-last writer never waits for a reader, so no subscriber, whatever its QoS, can
    stall the simulation: one that falls more than the history behind loses the oldest
    samples.  The consumers that must lose nothing are kept within the history by
    :class:`~hwm_sim.core.flow.ConsumerFlow` instead (they announce their progress).
    """
    return stream_qos(max(100, int(math.ceil(STREAM_HISTORY_S * rate_hz))))


def progress_qos() -> QoSProfile:
    """The lossless consumers' progress announcements: the latest one per consumer, latched so
    that a sim_node started later learns it at once."""
    return stream_qos(1, latched=True)


class ProgressReporter:
    """A lossless consumer's announcements on :data:`~hwm_msgs_py.live.PROGRESS`."""

    def __init__(self, node: Node):
        self._msg = TimeReference(source=node.get_fully_qualified_name())
        self._pub = node.create_publisher(TimeReference, PROGRESS, progress_qos())
        self._node = node
        self.last_ns = -1

    def report(self, stamp_ns: int) -> None:
        """Everything up to ``stamp_ns`` has been taken (sent only when it moved on)."""
        if stamp_ns <= self.last_ns:
            return
        self.last_ns = int(stamp_ns)
        self._msg.header.stamp = self._node.get_clock().now().to_msg()
        self._msg.time_ref.sec, self._msg.time_ref.nanosec = divmod(self.last_ns, 1_000_000_000)
        self._pub.publish(self._msg)


def _node_name(info) -> str:
    return f"{info.node_namespace.rstrip('/')}/{info.node_name}"


class PublisherCensus:
    """Topics that must have a single publisher (/clock, every /hwm and /rig stream): finds the
    ones that have more.  Two simulations on one domain interleave their streams and make
    /clock jump back; this is how a node notices and says so."""

    def __init__(self, node: Node, topics: Sequence[str] = ()):
        self.node = node
        self.topics = list(topics)
        self.duplicates: dict[str, list[str]] = {}

    def add(self, topic: str) -> None:
        if topic not in self.topics:
            self.topics.append(topic)

    def nodes_publishing(self, topic: str) -> set[str]:
        return {_node_name(i) for i in self.node.get_publishers_info_by_topic(topic)}

    def check(self) -> list[str]:
        """Look again; one message per topic that has newly got more than one publisher."""
        found = {}
        for topic in self.topics:
            infos = self.node.get_publishers_info_by_topic(topic)
            if len(infos) > 1:
                found[topic] = sorted(_node_name(i) for i in infos)
        new = [t for t in found if t not in self.duplicates]
        self.duplicates = found
        return [f"{len(found[t])} publishers on {t} ({', '.join(found[t])}): only one may publish it; streams "
                "interleave and are not usable (another simulation or rig on this ROS_DOMAIN_ID?)" for t in new]

    def summary(self) -> str:
        """'' or one line: how many topics have several publishers, and one of them."""
        if not self.duplicates:
            return ""
        topic = CLOCK if CLOCK in self.duplicates else sorted(self.duplicates)[0]
        more = len(self.duplicates) - 1
        return (f"{len(self.duplicates[topic])} publishers on {topic} ({', '.join(self.duplicates[topic])})"
                + (f" and on {more} more topic(s)" if more else ""))


class Outbox:
    """Messages published in order; what a full keep-all queue refuses waits for :meth:`flush`."""

    def __init__(self):
        self.queue: deque = deque()
        self.refusals = 0

    def put(self, pub, data: bytes) -> None:
        self.queue.append((pub, data))

    def flush(self) -> bool:
        """Publish what is queued; False (the rest still queued) when a reader's queue is full."""
        while self.queue:
            pub, data = self.queue[0]
            try:
                pub.publish(data)
            except _rclpy.RCLError:
                self.refusals += 1
                return False
            self.queue.popleft()
        return True


def short_of(counts: dict[str, int], count: int, what: str = "subscribers") -> list[str]:
    """``["<count> <what> on <topics>"]`` for the topics of ``counts`` (topic -> endpoints) that
    have fewer than ``count`` endpoints; empty when none has."""
    short = [t for t, n in counts.items() if n < count]
    return [f"{count} {what} on {', '.join(short)}"] if short else []


def endpoints_ready(node: Node, missing: list[str], clock: Clock, since_ns: int, timeout_s: float, action: str,
                    reached: str | None = None) -> bool:
    """True once nothing is ``missing`` (each entry from :func:`short_of`; logging ``reached``, if
    given), or once ``timeout_s`` has passed since ``since_ns`` on ``clock`` -- then with a warning
    naming what is still missing."""
    if not missing:
        if reached:
            node.get_logger().info(reached)
        return True
    waited = (clock.now().nanoseconds - since_ns) * 1e-9
    if waited < timeout_s:
        return False
    node.get_logger().warning(f"{action} after {waited:.1f} s without {'; '.join(missing)}")
    return True


class SubscriberWait:
    """A node's one hold before it starts sending: released once every topic ``counts()`` names
    has ``count`` subscribers, or ``timeout_s`` (wall, on ``clock``) after ``since_ns`` (default:
    now) -- see :func:`endpoints_ready`.  A count of 0 never holds; once released it stays so."""

    def __init__(self, node: Node, count: int, timeout_s: float, clock: Clock, action: str,
                 reached: str | None = None):
        self.node, self.count, self.timeout_s, self.clock = node, count, timeout_s, clock
        self.action, self.reached = action, reached
        self.since_ns = clock.now().nanoseconds

    def released(self, counts: Callable[[], dict[str, int]]) -> bool:
        """Whether the hold is over; ``counts`` (topic -> subscribers) is asked only while it is not."""
        if self.count > 0 and endpoints_ready(self.node, short_of(counts(), self.count), self.clock, self.since_ns,
                                              self.timeout_s, self.action, self.reached):
            self.count = 0
        return self.count <= 0


class StreamPublishers:
    """A producer's per-sample streams: every batch goes out as one bundle
    (:mod:`hwm_msgs_py.bundle`), which the lossless consumers take, and message by message on
    each topic only while that topic has a subscriber (a viewer, ``ros2 bag record``, a foreign
    node).  So the cost of a per-sample topic is paid only for whoever reads it, and what a
    viewer does to its topic's writer (a slow reliable reader makes it re-send) never touches
    the lossless path."""

    def __init__(self, node: Node, bundle_topic: str, publishers: dict, bundle_qos: QoSProfile):
        """``publishers``: topic -> (rclpy publisher, or None for a topic that goes in the bundle only,
        type ``pkg/msg/Name``)."""
        self.bundle = node.create_publisher(UInt8MultiArray, bundle_topic, bundle_qos)
        self.pubs = {t: p for t, (p, _) in publishers.items()}
        self.types = {t: m for t, (_, m) in publishers.items()}

    def put(self, outbox: Outbox, parts: Sequence[tuple[str, Sequence[bytes]]]) -> None:
        """Queue one batch, ``(topic, CDR messages)`` per topic (a list of bytes or a uint8 array of
        rows): the bundle first, then each read topic's messages in the order given."""
        outbox.put(self.bundle, pack_bundle([(t, self.types[t], m) for t, m in parts]))
        for topic, messages in parts:
            pub = self.pubs[topic]
            if pub is not None and pub.get_subscription_count():
                for m in messages:
                    outbox.put(pub, m if isinstance(m, bytes) else m.tobytes())

    def subscriber_counts(self) -> dict[str, int]:
        """Subscribers of each topic, counting a bundle subscriber as one of every topic it carries."""
        bundled = self.bundle.get_subscription_count()
        return {t: bundled + (p.get_subscription_count() if p is not None else 0) for t, p in self.pubs.items()}


class StreamInput:
    """What a lossless consumer takes of a producer's per-sample streams (``channels``, topic ->
    type): the producer's bundle, subscribed once it has a publisher; a topic whose publishers do
    not all send that bundle (a real rig driver, the player) is subscribed to directly once it has
    been seen for ``grace_s`` (so a producer whose bundle is discovered a little after its topics
    is not taken twice).  :meth:`route` looks at the graph (call it every second or so): a
    recorder thus subscribes to the bundle in the same look as to the producer's latched topics,
    and a producer that waits for its bundle's subscribers starts after both."""

    def __init__(self, node: Node, bundle_topic: str, channels: dict[str, str],
                 direct_qos: Callable[[str], QoSProfile] | None = None, grace_s: float = 1.0):
        self.node, self.bundle_topic, self.channels = node, bundle_topic, dict(channels)
        self.polled = PolledSubscriptions(node)
        self.direct_qos = direct_qos or (lambda topic: stream_qos())
        self.grace_ns = int(grace_s * 1e9)
        self.steady = steady_clock()
        self.first_seen: dict[str, int] = {}
        self.direct: set[str] = set()
        self.untakeable: set[str] = set()
        self.bundled: set[str] = set()        # topics that have arrived in a bundle
        self.bundles = 0
        self.bundle_seq: int | None = None
        self.bundles_lost = 0

    def route(self) -> list[str]:
        """Subscribe directly to the topics that need it; returns them."""
        now = self.steady.now().nanoseconds
        senders = {_node_name(i) for i in self.node.get_publishers_info_by_topic(self.bundle_topic)}
        if senders and self.bundle_topic not in self.polled.subs:
            self.polled.add(self.bundle_topic, UInt8MultiArray, stream_qos())
        new = []
        for topic, msgtype in self.channels.items():
            # a topic that came in a bundle has a bundling producer: taking it directly too, when
            # the graph shows the bundle's sender late or gone (a node shutting down), would
            # record its samples twice
            if topic in self.direct or topic in self.untakeable or topic in self.bundled:
                continue
            nodes = {_node_name(i) for i in self.node.get_publishers_info_by_topic(topic)}
            if not nodes or nodes <= senders:
                continue
            if now - self.first_seen.setdefault(topic, now) < self.grace_ns:
                continue
            try:
                cls = ros_type(msgtype)
            except LookupError as exc:
                self.node.get_logger().error(f"cannot take {topic} from its other publishers: {exc}")
                self.untakeable.add(topic)      # said once; its bundle parts still arrive
                continue
            self.polled.add(topic, cls, self.direct_qos(topic))
            self.direct.add(topic)
            new.append(topic)
        return new

    def drain(self) -> dict[str, list[tuple[bytes, int | None]]]:
        """Everything waiting, by topic: (CDR bytes, publication sequence number or None when it
        came in a bundle), in arrival order.  A malformed bundle is logged and skipped."""
        out: dict[str, list[tuple[bytes, int | None]]] = {}
        for topic, items in self.polled.drain().items():
            if topic != self.bundle_topic:
                out.setdefault(topic, []).extend((raw, info.get("publication_sequence_number")) for raw, info in items)
                continue
            for raw, info in items:
                self._count_bundle(info.get("publication_sequence_number"))
                try:
                    parts = unpack_bundle(raw, f"{self.bundle_topic} message")
                except HwmDataError as exc:
                    self.node.get_logger().error(str(exc))
                    continue
                for part in parts:
                    if part.topic in self.channels and part.topic not in self.direct:
                        self.bundled.add(part.topic)
                        out.setdefault(part.topic, []).extend((m, None) for m in part.messages)
        return out

    def _count_bundle(self, seq: int | None) -> None:
        self.bundles += 1
        if seq is not None and self.bundle_seq is not None and seq > self.bundle_seq + 1:
            self.bundles_lost += seq - self.bundle_seq - 1
        self.bundle_seq = seq


def sim_time_overrides(argv: Sequence[str] | None) -> list[Parameter]:
    """Nodes other than sim_node run on /clock unless the command line says otherwise."""
    if argv is not None and any("use_sim_time" in a for a in argv):
        return []
    return [Parameter("use_sim_time", Parameter.Type.BOOL, True)]


_WIDENING: weakref.WeakSet = weakref.WeakSet()


def _as_double(p: Parameter) -> Parameter:
    return Parameter(p.name, Parameter.Type.DOUBLE, float(p.value))


def _accept_integers_for_doubles(node: Node) -> None:
    """``-p speed_rpm:=800`` (and a launch file, a params file or ``ros2 param set``) gives an integer;
    rclpy refuses it for a double parameter ("expecting DOUBLE").  Every integer set on one of the
    node's double parameters is taken as that double instead."""
    if node in _WIDENING:
        return
    _WIDENING.add(node)

    def widen(params: list[Parameter]) -> list[Parameter]:
        return [_as_double(p) if p.type_ == Parameter.Type.INTEGER and node.has_parameter(p.name)
                and node.describe_parameter(p.name).type == Parameter.Type.DOUBLE.value else p for p in params]
    node.add_pre_set_parameters_callback(widen)


def declare(node: Node, param: Param, cfg=None):
    """Declare ``param`` with its descriptor (range, choices, read-only); returns its value.  A double
    parameter also takes an integer, from the command line, a params file, a launch file or at run time."""
    _accept_integers_for_doubles(node)
    default = param.default_for(cfg)
    if isinstance(default, float):
        # declaring reads the overrides directly (no pre-set callback runs); rclpy has no public view of them
        override = node._parameter_overrides.get(param.name)
        if override is not None and override.type_ == Parameter.Type.INTEGER:
            node._parameter_overrides[param.name] = _as_double(override)
    text = param.description + (f" (one of: {', '.join(param.choices)})" if param.choices else "")
    desc = ParameterDescriptor(description=text, read_only=not param.run_time)
    lo, hi = param.lo, param.hi
    if lo is not None or hi is not None:
        if isinstance(default, float):
            desc.floating_point_range = [FloatingPointRange(
                from_value=-math.inf if lo is None else float(lo), to_value=math.inf if hi is None else float(hi))]
        elif isinstance(default, int) and not isinstance(default, bool):
            desc.integer_range = [IntegerRange(from_value=int(lo if lo is not None else -2**62),
                                               to_value=int(hi if hi is not None else 2**62), step=1)]
    value = node.declare_parameter(param.name, default, desc).value
    if param.choices and value not in param.choices:
        raise NodeError(f"parameter {param.name}: {value!r} is not one of {', '.join(param.choices)}")
    return value


def declare_all(node: Node, params: Sequence[Param], cfg=None) -> dict[str, object]:
    """Declare every parameter of a node's table (:mod:`hwm_bridge.params`); name -> value."""
    return {p.name: declare(node, p, cfg) for p in params}


def check_parameters(checks: dict[str, Callable[[object], str | None]]):
    """An on-set-parameters callback: each check returns None or the reason to refuse."""
    def callback(params: list[Parameter]) -> SetParametersResult:
        for p in params:
            check = checks.get(p.name)
            reason = check(p.value) if check else None
            if reason:
                return SetParametersResult(successful=False, reason=f"{p.name}: {reason}")
        return SetParametersResult(successful=True)
    return callback


class PolledGroup(CallbackGroup):
    """A callback group the executor never dispatches: its subscriptions are drained by a timer."""

    def can_execute(self, entity) -> bool:
        return False

    def beginning_execution(self, entity) -> bool:
        return False

    def ending_execution(self, entity) -> None:
        pass


class PolledSubscriptions:
    """Raw (CDR bytes) subscriptions that :meth:`drain` empties in one go."""

    def __init__(self, node: Node):
        self.node = node
        self.group = PolledGroup()
        self.subs: dict[str, object] = {}

    def add(self, topic: str, msg_cls: type, qos: QoSProfile) -> None:
        self.subs[topic] = self.node.create_subscription(msg_cls, topic, _never_called, qos, raw=True,
                                                         callback_group=self.group)

    def drain(self, limit: int = 100_000) -> dict[str, list[tuple[bytes, dict]]]:
        """Everything waiting, by topic: (CDR bytes, message info) in arrival order."""
        out: dict[str, list[tuple[bytes, dict]]] = {}
        for topic, sub in self.subs.items():
            got = []
            with sub.handle:
                for _ in range(limit):
                    item = sub.handle.take_message(sub.msg_type, True)
                    if item is None:
                        break
                    got.append(item)
            if got:
                out[topic] = got
        return out


def _never_called(msg) -> None:
    raise AssertionError("a polled subscription's callback ran: PolledGroup must keep it from the executor")


@contextlib.contextmanager
def stop_signals(escalate: bool = True):
    """SIGINT and SIGTERM, while in the block, only ask to stop: each is noted in the list it gives,
    which the spinning loop looks at between callbacks.  rclpy's own handlers raise KeyboardInterrupt
    (through Python's) wherever the program is, in the middle of a callback: of the recorder's, say,
    between writing its held messages and forgetting them, so that closing the bag wrote them a
    second time (repeated stamps at the end of the SIGTERM test's bag).  A later SIGINT is noted as
    well (Ctrl-C in a terminal reaches every node and ``hwm run`` passes it on: the bag must still
    close).  With ``escalate`` a later SIGTERM does what it did before the block (it ends a node
    that does not stop); without it every signal waits for the block's end (``hwm run`` closing
    its bag and stopping its nodes)."""
    came: list[int] = []
    term_before = signal.getsignal(signal.SIGTERM)

    def note(signum, frame):
        came.append(signum)
        if escalate:
            signal.signal(signal.SIGTERM, term_before)
    previous = {sig: signal.signal(sig, note) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield came
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def spin_nodes(nodes: Sequence[Node], on_exit: Callable[[], None] | None = None,
               stopped: Sequence[int] = ()) -> int:
    """Spin ``nodes`` on one SingleThreadedExecutor (Jazzy pattern) until ``stopped``
    (:func:`stop_signals`) holds a signal or the context is shut down; then ``on_exit``."""
    executor = SingleThreadedExecutor()
    for n in nodes:
        executor.add_node(n)
    rc = 0
    try:
        # a timeout so that a signal noted while waiting is seen (the timers wake it far sooner)
        while rclpy.ok() and not stopped:
            executor.spin_once(timeout_sec=0.1)
    except HwmError as exc:
        # a user-fixable problem found while running (e.g. the bag path taken meanwhile): one line
        print(f"error: {exc}", file=sys.stderr)
        rc = 2
    finally:
        if on_exit is not None:
            on_exit()
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()
    return rc


def node_main(factory: Callable[[list[str]], Node], args: Sequence[str] | None = None) -> int:
    """Entry point body of a single-node executable.  A signal stops it once the callback running
    has returned (:func:`stop_signals`); one that comes while the node is being made (control_node
    loads its compiled laws first) stops it as soon as it is made."""
    argv = list(sys.argv if args is None else args)
    apply_defaults(PUBLICATION_MODE)
    with stop_signals() as stopped:
        rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
        try:
            node = factory(argv)
        except (HwmError, ParameterException) as exc:
            print(f"error: {exc}", file=sys.stderr)
            rclpy.try_shutdown()
            return 2
        return spin_nodes([node], on_exit=getattr(node, "on_exit", None), stopped=stopped)
