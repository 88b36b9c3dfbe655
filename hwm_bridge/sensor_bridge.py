"""sensor_bridge: the simulated rig's DAQ.  Truth topics in, exactly the contract's ``/rig``
topics out, through the same :class:`~hwm_sim.core.sensors.RigSensorModel` as ``hwm simulate``
(noise, quantisation, gain error, tare, DAQ rate, seed), so a live run and an offline run
of the same programme and seed carry the same readings.  A real rig driver publishes the
same topics and replaces this node; nothing downstream can tell.

It is a lossless consumer of the truth, which it takes from sim_node's bundle: it announces how
far it has got (:class:`~hwm_bridge.common.ProgressReporter`) and sim_node does not run away from
it.  Its readings go out as a bundle per tick and, while read, topic by topic.
"""
from __future__ import annotations

import json
import time

from rclpy.node import Node
from std_msgs.msg import String

from hwm_msgs_py.bundle import RIG_BUNDLE, TRUTH_BUNDLE
from hwm_msgs_py.convert import rig_series
from hwm_msgs_py.live import TruthStream, truth_channels
from hwm_msgs_py.rig_assembly import rig_channels
from hwm_msgs_py.topics import RUN_INFO
from hwm_sim.core.assembly import RunPlan, assemble_run
from hwm_sim.core.config import load_config
from hwm_sim.core.spin_profile import RPM, Programme

from .common import (
    Outbox,
    ProgressReporter,
    PublisherCensus,
    StreamInput,
    StreamPublishers,
    SubscriberWait,
    declare,
    declare_all,
    node_main,
    ros_type,
    sample_stream_qos,
    sim_time_overrides,
    steady_clock,
    stream_qos,
)
from .params import SENSOR_BRIDGE


class SensorBridge(Node):
    """Truth in, rig readings out, every tick."""

    def __init__(self, argv=None, **kwargs):
        kwargs.setdefault("parameter_overrides", sim_time_overrides(argv))
        super().__init__("sensor_bridge", **kwargs)
        cfg = load_config(declare(self, SENSOR_BRIDGE[0]) or None)
        p = declare_all(self, SENSOR_BRIDGE[1:], cfg)
        epoch = p["start_time_ns"] or time.time_ns()
        # the simulator's drum programme does not reach the rig's readings: a constant one will do
        run = assemble_run(cfg, RunPlan(Programme([{"hold_rpm": 0.0, "duration_s": 1.0}]),
                                        p["speed_setpoint_rpm"] * RPM, run_id=p["run_id"], model=p["model"],
                                        seed=p["seed"], rate_hz=p["truth_rate_hz"], notes=p["notes"] or None,
                                        generator="hwm_sim sensor_bridge", start_time_ns=epoch))
        m, self.run_info, self.sensors = run.model, run.run_info, run.sensors
        # sim time back from the stamps; the sensor model adds the same epoch, so rig stamps
        # equal truth stamps even when sim_node was started with another epoch
        self.truth = TruthStream(m.element_names, m.cab_pts, m.rest_force, epoch_ns=epoch)

        self.input = StreamInput(self, TRUTH_BUNDLE, truth_channels(m.element_names))
        self.input.route()
        qos = sample_stream_qos(cfg.sensors.daq_rate_hz)
        self.rig = StreamPublishers(self, RIG_BUNDLE, {t: (self.create_publisher(ros_type(mt), t, qos), mt)
                                                       for t, mt in rig_channels(self.run_info["layout"]).items()},
                                    sample_stream_qos(p["tick_rate_hz"]))
        self.info_pub = self.create_publisher(String, RUN_INFO, stream_qos(1, latched=True))
        self.info_pub.publish(String(data=json.dumps(self.run_info, allow_nan=False)))
        self.progress = ProgressReporter(self)
        self.census = PublisherCensus(self, [TRUTH_BUNDLE, *self.input.channels, *self.rig.pubs, RIG_BUNDLE,
                                             RUN_INFO])

        self.steady = steady_clock()
        self.wait = SubscriberWait(self, p["wait_for_subscribers"], p["wait_timeout_s"], self.steady, "publishing")
        self.held: list = []
        self.outbox = Outbox()
        self.scans = 0
        self.create_timer(1.0 / p["tick_rate_hz"], self._tick, clock=self.steady)
        self.create_timer(1.0, self._check_publishers, clock=self.steady)
        self.get_logger().info(f"run {p['run_id']!r}, layout {self.run_info['layout']}, seed {p['seed']}, "
                               f"DAQ {cfg.sensors.daq_rate_hz:g} Hz")

    def _check_publishers(self):
        for finding in self.census.check():
            self.get_logger().error(finding)
        for topic in self.input.route():
            self.get_logger().info(f"{topic}: its publisher sends no {TRUTH_BUNDLE}; taking it topic by topic")

    def _release(self) -> bool:
        return self.wait.released(self.rig.subscriber_counts)

    def _tick(self):
        # while a keep-all reader's queue is full, take no more truth
        if not self.outbox.flush():
            return
        for topic, items in self.input.drain().items():
            self.truth.add(topic, [raw for raw, _ in items])
        truth = self.truth.pop()
        if truth is not None:
            self.progress.report(self.truth.epoch_ns + int(round(truth.t[-1] * 1e9)))
            rig = self.sensors.process(truth)
            if len(rig):
                self.held.append(rig)
        if not self.held or not self._release():
            return
        for rig in self.held:
            self.rig.put(self.outbox, [(s.topic, s.payload) for s in rig_series(rig)])
            self.scans += len(rig)
        self.held = []
        self.outbox.flush()

    def on_exit(self):
        # printed, not logged: at exit the context (and with it /rosout) may be gone already
        skipped = {t: n for t, n in self.truth.aligner.incomplete.items() if n}
        repeated = {t: n for t, n in self.truth.aligner.discarded.items() if n}
        print(f"sensor_bridge: published {self.scans} DAQ scans" +
              (f"; truth samples missing on some topic, skipped: {skipped}" if skipped else "") +
              (f"; truth stamps repeated or going back (a second publisher?), discarded: {repeated}"
               if repeated else ""), flush=True)


def main(args=None) -> int:
    return node_main(lambda argv: SensorBridge(argv), args)


if __name__ == "__main__":
    raise SystemExit(main())
