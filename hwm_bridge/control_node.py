"""control_node: runs a damper controller on what a real controller could measure (the
``/rig`` topics, never the truth) and publishes its damper commands for sim_node.

The controller is the ``controller`` parameter, a name from the ``hwm_sim.controllers``
entry-point group, and can be swapped while running; each installed controller's tunables
are the parameters ``<controller>.<key>``.  A command goes out for every chunk of scans,
also for ``passive`` (an empty command), so sim_node's timeout notices a dead controller
whichever law runs.  Before any of them, as soon as the run is known (and, with
``wait_for_subscribers``, that many nodes listen), an opening command, all passive, stamped at
the run's start: sim_node's ``wait_for_controller`` waits for it, so the loop is closed, and
recorded, from t = 0.  What the controller estimates about the machine (e.g. the unbalance of
``adaptive_scheduled``) goes out as JSON on ``/hwm/control/estimates`` with each command.
"""
from __future__ import annotations

import json

from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hwm_bridge.errors import NodeError
from hwm_msgs_py.bundle import RIG_BUNDLE
from hwm_msgs_py.contract import run_epoch_ns, validate_run_info
from hwm_msgs_py.errors import ContractError
from hwm_msgs_py.live import DAMPER_COMMAND, RigStream, command_cdr
from hwm_msgs_py.topics import RUN_INFO
from hwm_sim.core.control import ControllerError, available_controllers, load_compiled_laws, load_controller

from .common import (
    Outbox,
    StreamInput,
    SubscriberWait,
    check_parameters,
    declare,
    declare_all,
    node_main,
    sample_stream_qos,
    sim_time_overrides,
    steady_clock,
    stream_qos,
)
from .params import CONTROL_NODE, Param

ESTIMATES = "/hwm/control/estimates"    # std_msgs/String, JSON: stamp_ns and the controller's estimates


class ControlNode(Node):
    """A controller plugin between the rig topics and the damper command."""

    def __init__(self, argv=None, **kwargs):
        kwargs.setdefault("parameter_overrides", sim_time_overrides(argv))
        super().__init__("control_node", **kwargs)
        self.classes = {}
        for name in sorted(available_controllers()):
            try:
                self.classes[name] = load_controller(name)
            except (ControllerError, ImportError) as exc:
                self.get_logger().error(f"controller plugin {name!r} unusable: {exc}")
        p = declare_all(self, CONTROL_NODE)
        name = p["controller"]
        if name not in self.classes:
            raise NodeError(f"parameter controller: {name!r} is not installed; installed: "
                             f"{', '.join(sorted(self.classes)) or 'none'}")
        for cname, cls in self.classes.items():
            for key, tunable in cls.PARAMS.items():
                declare(self, Param(f"{cname}.{key}", float(tunable.default), tunable.description, tunable.lo,
                                    tunable.hi, run_time=True))
        self.add_on_set_parameters_callback(check_parameters({"controller": self._check_controller}))
        self.add_post_set_parameters_callback(self._apply_parameters)

        self.name = name
        self.controller = None
        self.rig: RigStream | None = None
        self.input: StreamInput | None = None
        self.cmd_pub = self.create_publisher(JointState, DAMPER_COMMAND, sample_stream_qos(p["tick_rate_hz"]))
        self.estimates_pub = self.create_publisher(String, ESTIMATES, 10)
        self.create_subscription(String, RUN_INFO, self._on_run_info, stream_qos(1, latched=True))
        self.commands_sent = 0
        self.outbox = Outbox()
        self.steady = steady_clock()
        self.wait = SubscriberWait(self, p["wait_for_subscribers"], p["wait_timeout_s"], self.steady,
                                   "sending commands", f"{DAMPER_COMMAND} has {p['wait_for_subscribers']} "
                                   "subscribers: sending commands")
        self.opened = False                         # the run's opening command has gone out
        self.create_timer(1.0 / p["tick_rate_hz"], self._tick, clock=self.steady)
        self.create_timer(1.0, self._route, clock=self.steady)
        load_compiled_laws()
        self.get_logger().info(f"controller {name!r}; installed: {', '.join(sorted(self.classes))}; "
                               f"waiting for {RUN_INFO}")

    def _check_controller(self, value) -> str | None:
        if value not in self.classes:
            return f"{value!r} is not installed; installed: {', '.join(sorted(self.classes)) or 'none'}"
        return None

    def _params_of(self, name: str) -> dict[str, float]:
        return {k: self.get_parameter(f"{name}.{k}").value for k in self.classes[name].PARAMS}

    def _make(self, name: str):
        dampers = [e for e in self.rig.elements if e.startswith("damper_")]
        return self.classes[name](dampers, self.rig.run_info, self._params_of(name))

    def _apply_parameters(self, params):
        for p in params:
            if p.name == "controller" and p.value != self.name:
                self.name = p.value
                if self.rig is not None:
                    self.controller = self._make(self.name)
                self.get_logger().info(f"controller swapped to {self.name!r}")
            elif "." in p.name and self.controller is not None and p.name.split(".", 1)[0] == self.name:
                self.controller.set_param(p.name.split(".", 1)[1], p.value)

    def _on_run_info(self, msg: String):
        try:
            info = validate_run_info(json.loads(msg.data), RUN_INFO)
        except (json.JSONDecodeError, ContractError) as exc:
            self.get_logger().error(f"ignored {RUN_INFO}: {exc}")
            return
        if self.rig is not None and self.rig.run_info == info:
            return
        if self.rig is None:        # the wait counts from the first run_info
            self.wait.since_ns = self.steady.now().nanoseconds
        self.rig = RigStream(info)
        self.opened = False
        if self.input is not None:
            for sub in self.input.polled.subs.values():
                self.destroy_subscription(sub)
        self.input = StreamInput(self, RIG_BUNDLE, self.rig.channels)
        self._route()
        self.controller = self._make(self.name)
        self.get_logger().info(f"run {info['run_id']!r}, layout {info['layout']}: controlling "
                               f"{', '.join(self.controller.dampers)}")

    def _route(self):
        for topic in self.input.route() if self.input is not None else ():
            self.get_logger().info(f"{topic}: its publisher sends no {RIG_BUNDLE}; taking it topic by topic")

    def _take_input(self) -> None:
        for topic, items in self.input.drain().items():
            self.rig.add(topic, [raw for raw, _ in items])

    def _tick(self):
        if self.rig is None or self.input is None:
            return
        if not self.wait.released(lambda: {DAMPER_COMMAND: self.cmd_pub.get_subscription_count()}):
            # what arrives meanwhile is kept here, not left to overflow the readers' queues; the
            # first command then answers all of it
            self._take_input()
            return
        if not self.opened:
            # all passive, at the run's start: what sim_node's wait_for_controller waits for
            self.outbox.put(self.cmd_pub, command_cdr(run_epoch_ns(self.rig.run_info), None))
            self.opened = True
            self.commands_sent += 1
        if not self.outbox.flush():
            return
        self._take_input()
        chunk = self.rig.pop()
        if chunk is None:
            return
        commands = self.controller.update(chunk)
        self.outbox.put(self.cmd_pub, command_cdr(int(chunk.stamp_ns[-1]), commands))
        self.outbox.flush()
        estimates = self.controller.estimates()
        if estimates:
            self.estimates_pub.publish(String(data=json.dumps({"stamp_ns": int(chunk.stamp_ns[-1]), **estimates})))
        self.commands_sent += 1


def main(args=None) -> int:
    return node_main(lambda argv: ControlNode(argv), args)


if __name__ == "__main__":
    raise SystemExit(main())
