"""sim_node: owns the simulation and its clock, publishes the truth topics and /clock.

A steady (wall) timer at ``tick_rate_hz`` advances the physics in batches of
``publish_rate_hz / tick_rate_hz`` samples and publishes every sample with its own stamp,
then one /clock message at the batch's last sample: state before the clock tick, so a node
woken by the tick finds the state of that time.  The whole batch also goes out as one bundle
(:mod:`hwm_msgs_py.bundle`) for the lossless consumers, and each topic message by message only
while it has a subscriber (:class:`~hwm_bridge.common.StreamPublishers`).  The node never runs
on sim time itself.

Batches have a fixed size, so damper commands take effect at batch boundaries and a run
with the same programme, seed and commands is the same whatever the pacing
(``real_time_factor`` 1.0, faster, or 0 = as fast as possible).  The logic lives in rclpy-free
classes: :class:`~hwm_sim.core.realtime.Pacer` (pacing, catch-up),
:class:`~hwm_sim.core.run_state.RunControl` and :class:`~hwm_sim.core.run_state.DrumControl`
(run and drum state), :class:`~hwm_sim.core.command_watchdog.CommandWatchdog` (passive
fallback), :class:`~hwm_sim.core.flow.ConsumerFlow` (waiting for the lossless consumers).
"""
from __future__ import annotations

import math
import time
from dataclasses import replace

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from sensor_msgs.msg import JointState, TimeReference
from std_srvs.srv import SetBool, Trigger

from hwm_bridge.errors import NodeError
from hwm_msgs_py.bundle import TRUTH_BUNDLE
from hwm_msgs_py.convert import stability_msg, truth_series
from hwm_msgs_py.errors import HwmDataError
from hwm_msgs_py.live import (
    DAMPER_COMMAND,
    DIAGNOSTICS,
    PROGRESS,
    clock_cdr,
    command_from_cdr,
    status_cdr,
    truth_bundle_channels,
    truth_channels,
)
from hwm_msgs_py.scene import Scene
from hwm_msgs_py.topics import CLOCK, STABILITY
from hwm_msgs_py.typestore import serialize
from hwm_sim.core.assembly import RunPlan, assemble_run
from hwm_sim.core.cabinet_stability import cabinet_stability
from hwm_sim.core.command_watchdog import CommandWatchdog, DamperMode
from hwm_sim.core.config import load_config
from hwm_sim.core.control.semi_active_damper import SemiActiveDampers
from hwm_sim.core.flow import ConsumerFlow
from hwm_sim.core.realtime import Lateness, Pacer, RateMeter
from hwm_sim.core.run_state import DrumControl, RunControl, RunState
from hwm_sim.core.spin_profile import RPM, Programme, ProgrammeError

from .common import (
    CONSUMER_LAG_S,
    CONSUMER_STALE_S,
    Outbox,
    PublisherCensus,
    StreamPublishers,
    check_parameters,
    declare,
    declare_all,
    endpoints_ready,
    node_main,
    progress_qos,
    ros_type,
    sample_stream_qos,
    short_of,
    steady_clock,
    stream_qos,
)
from .params import SIM_NODE
from .scene_publisher import ScenePublisher

OK, WARN, ERROR = 0, 1, 2
RESYNC_LOG_S = 5.0         # at most one re-sync warning per this many wall seconds (the status counts them all)


class SimNode(Node):
    """The simulation as a node: parameters, topics, services, and the tick that runs it."""

    def __init__(self, argv=None, **kwargs):
        super().__init__("sim_node", **kwargs)
        config_file = declare(self, SIM_NODE[0])
        self.cfg = load_config(config_file or None)
        p = declare_all(self, SIM_NODE[1:], self.cfg)
        rate, tick = p["publish_rate_hz"], p["tick_rate_hz"]
        every = rate / tick
        if abs(every - round(every)) > 1e-9 or round(every) < 1:
            raise NodeError(f"parameter publish_rate_hz ({rate}) must be a whole multiple of tick_rate_hz ({tick})")
        self.batch = int(round(every))
        self.drum = DrumControl(self.cfg, p["speed_rpm"], p["spinup_tau_s"], p["programme_file"], p["autostart"])
        # the first programme is exactly the one `hwm simulate` would run, so both runs agree
        plan = RunPlan(self.drum.initial(), model=p["model"], rate_hz=rate, step_s=p["step_s"])
        run = assemble_run(self.cfg, plan)
        self.model, self.sim = run.model, run.simulator
        # load the compiled kernel now, not in the first paced tick (a stall of ~0.3 s there)
        assemble_run(self.cfg, replace(plan, model=self.model)).simulator.advance(1)
        self.batch_period = self.batch * self.sim.sample_period
        self.stab_every = max(1, int(round(rate / p["stability_rate_hz"])))
        self.stop_ramp_s = p["stop_ramp_s"]
        # stamps and /clock read this epoch plus sim time; the physics itself starts at t = 0
        self.epoch_ns = p["start_time_ns"] or time.time_ns()
        self.wait_subs, self.wait_timeout = p["wait_for_subscribers"], p["wait_timeout_s"]
        self.wait_controller = p["wait_for_controller"]

        self.run = RunControl(self.wait_subs > 0 or self.wait_controller, self.sim.sample_period, p["duration_s"])
        self.pacer = Pacer(self.batch_period, 1.0 / tick, p["real_time_factor"])
        self.dampers = [n for n in self.model.element_names if n.startswith("damper_")]
        self.watchdog = CommandWatchdog(self.dampers, p["command_timeout_s"])
        # commands reach the dampers through the semi-active device's range and lag
        self.actuator = SemiActiveDampers(self.dampers, self.cfg)
        self.flow = ConsumerFlow(CONSUMER_LAG_S, CONSUMER_STALE_S)
        self.steady = steady_clock()
        self.lateness = Lateness()
        self.achieved = RateMeter(self.steady.now().nanoseconds, self.sim.t)
        # from the first batch to the end of the latest: the whole run's factor, which a 1 Hz
        # status cannot give for a run shorter than a few seconds
        self.run_meter: RateMeter | None = None
        self.last_batch_ns = 0
        self.t_start_wait = self.steady.now().nanoseconds
        self.holding = False
        self.last_resync_log = -RESYNC_LOG_S * 10**9
        self.published = 0
        self.stab_pending = 0
        self.stab_min: dict[str, float] = {}
        self.run_min: dict[str, float] = {}

        self.truth_topics = truth_channels(self.model.element_names)
        self.scene = ScenePublisher(self, Scene.from_model(self.cfg, self.model))
        rates = {CLOCK: tick, STABILITY: p["stability_rate_hz"]}
        streams = {t: self.scene.streams.get(t) or
                   (self.create_publisher(ros_type(m), t, sample_stream_qos(rates.get(t, rate))), m)
                   for t, m in truth_bundle_channels(self.model.element_names).items()}
        self.streams = StreamPublishers(self, TRUTH_BUNDLE, streams, sample_stream_qos(tick))
        self.diag_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, stream_qos(10))
        self.create_subscription(JointState, DAMPER_COMMAND, self._on_command, stream_qos(), raw=True)
        self.create_subscription(TimeReference, PROGRESS, self._on_progress, progress_qos())
        self.outbox = Outbox()
        self.census = PublisherCensus(self, [*streams, TRUTH_BUNDLE])

        self.create_service(SetBool, "~/pause", self._srv_pause)
        self.create_service(Trigger, "~/step", self._srv_step)
        self.create_service(Trigger, "~/reset", self._srv_reset)
        self.create_service(Trigger, "~/start", self._srv_start)
        self.create_service(Trigger, "~/stop", self._srv_stop)
        self.add_on_set_parameters_callback(check_parameters({"programme_file": _check_programme}))
        self.add_post_set_parameters_callback(self._apply_parameters)
        self.create_timer(1.0 / tick, self._tick, clock=self.steady)
        self.create_timer(1.0, self._publish_status, clock=self.steady)
        rtf = self.pacer.real_time_factor
        self.get_logger().info(
            f"{self.model.name} model, step {p['step_s']} s, {rate:g} samples/s in batches of {self.batch}, "
            f"real_time_factor {rtf:g}{' (as fast as possible)' if rtf == 0 else ''}, "
            f"programme: {self.drum.describe()}")

    @property
    def finished(self) -> bool:
        """Whether the run has reached ``duration_s`` (what ``hwm run`` waits for in process)."""
        return self.run.state is RunState.FINISHED

    # ---- parameters and services ----------------------------------------------------------
    def _stamp(self, sim_t: float) -> int:
        """The stamp (ns since 1970) of sim time ``sim_t``."""
        return self.epoch_ns + int(round(sim_t * 1e9))

    def _drum_now(self) -> tuple[float, float]:
        theta, omega, _ = self.sim.profile.sample(np.array([self.sim.t]))
        return float(theta[0]), float(omega[0])

    def _apply_parameters(self, params):
        drum = {"speed_rpm": "speed_rpm", "spinup_tau_s": "tau_s", "programme_file": "programme_file"}
        changes = {drum[p.name]: p.value for p in params if p.name in drum}
        for p in params:
            if p.name == "real_time_factor":
                self.pacer.real_time_factor = p.value
            elif p.name == "stop_ramp_s":
                self.stop_ramp_s = p.value
            elif p.name == "duration_s":
                self.run.set_duration(p.value, self.sim.t)
            elif p.name == "command_timeout_s":
                self.watchdog.timeout_s = p.value
            elif p.name == "wait_timeout_s":
                self.wait_timeout = p.value
        if changes:
            profile = self.drum.retarget(self.sim.t, *self._drum_now(), **changes)
            if profile is not None:
                self.sim.profile = profile
                self.get_logger().info(f"programme changed: {self.drum.describe()}")

    def _srv_pause(self, req, res):
        reason = self.run.pause(bool(req.data))
        self.pacer.resume()           # resume without catch-up steps
        res.success, res.message = reason is None, reason or self.run.state.value
        return res

    def _srv_step(self, req, res):
        reason = self.run.can_step()
        if reason is None:
            self._batch()
        res.success, res.message = reason is None, reason or f"stepped to t = {self.sim.t:.6f} s"
        return res

    def _srv_reset(self, req, res):
        # the clock keeps going forward: consumers and recorders never see time jump back
        theta, _ = self._drum_now()
        self.sim.reset(t0=self.sim.t)
        self.sim.profile = self.drum.reset(self.sim.t, theta)
        self.pacer.resume()
        res.success, res.message = True, f"tub at rest at t = {self.sim.t:.6f} s"
        return res

    def _srv_start(self, req, res):
        self.sim.profile = self.drum.start(self.sim.t, *self._drum_now())
        res.success, res.message = True, f"started {self.drum.describe()} at t = {self.sim.t:.6f} s"
        return res

    def _srv_stop(self, req, res):
        theta, omega = self._drum_now()
        self.sim.profile = self.drum.stop(self.sim.t, theta, omega, self.stop_ramp_s)
        res.success, res.message = True, f"drum ramps down over {self.stop_ramp_s:g} s from {omega / RPM:.1f} rpm"
        return res

    # ---- subscriptions -------------------------------------------------------------------
    def _on_command(self, data: bytes):
        try:
            commands = command_from_cdr(data)
        except HwmDataError as exc:
            self.get_logger().error(f"ignored a damper command: {exc}")
            return
        unknown = self.watchdog.receive(commands, self.sim.t)
        if unknown:
            self.get_logger().warning(f"{DAMPER_COMMAND} names unknown damper(s) {sorted(unknown)}; "
                                      f"dampers are {self.dampers}")

    def _on_progress(self, msg: TimeReference):
        stamp = msg.time_ref.sec * 1_000_000_000 + msg.time_ref.nanosec
        self.flow.report(msg.source, stamp, self.steady.now().nanoseconds)

    # ---- stepping ------------------------------------------------------------------------
    def _held(self) -> bool:
        """Whether a lossless consumer is too far behind to step on.  While held, pacing starts
        afresh (no catch-up burst into the consumer that just lagged); each hold is logged once."""
        held, stale = self.flow.holding(self._stamp(self.sim.t), self.steady.now().nanoseconds)
        for name in stale:
            self.get_logger().warning(f"{name} has taken nothing for {CONSUMER_STALE_S:g} s: no longer waiting "
                                      "for it (it may lose samples)")
        if held:
            self.pacer.resume()
            if not self.holding:
                lagging = ", ".join(self.flow.lagging(self._stamp(self.sim.t)))
                self.get_logger().info(f"holding at t = {self.sim.t:.3f} s: {lagging} more than "
                                       f"{CONSUMER_LAG_S:g} s behind")
        self.holding = held
        return held

    def _missing_for_start(self) -> list[str]:
        subs = {t: n for t, n in self.streams.subscriber_counts().items() if t in self.truth_topics}
        missing = short_of(subs, self.wait_subs)
        # a controller that came up after the start would leave the first seconds uncontrolled
        if self.wait_controller and not self.watchdog.received:
            missing.append(f"the controller's opening command on {DAMPER_COMMAND}")
        return missing

    def _start_reason(self) -> str:
        what = [f"all truth topics have >= {self.wait_subs} subscribers"] if self.wait_subs else []
        what += ["the controller has sent its opening command"] if self.wait_controller else []
        return f"{' and '.join(what)}: starting"

    def _tick(self):
        if self.run.state is RunState.WAITING and endpoints_ready(
                self, self._missing_for_start(), self.steady, self.t_start_wait, self.wait_timeout, "starting",
                reached=self._start_reason()):
            self.run.consumers_ready()
        # a keep-all reader's queue is full (the player's path) or a lossless consumer lags: hold
        if not self.outbox.flush() or not self.run.steps or self._held():
            return
        now = self.steady.now().nanoseconds
        plan = self.pacer.plan(now, self.sim.t)
        if plan.batches is None:
            # as fast as possible, but hand the executor back every tick for services and commands
            while self.run.steps and self.steady.now().nanoseconds < plan.deadline_ns and not self._held() \
                    and self._batch():
                pass
            return
        if plan.behind_s and now - self.last_resync_log >= RESYNC_LOG_S * 1e9:
            self.get_logger().warning(f"{plan.behind_s:.3f} s behind real time: re-syncing "
                                      f"({self.pacer.resyncs} time(s) so far)")
            self.last_resync_log = now
        for _ in range(plan.batches):
            if not self.run.steps or not self._batch() or self._held():
                break
        self.pacer.done(plan, self.steady.now().nanoseconds, self.sim.t)

    def _batch(self) -> bool:
        """Advance and publish one batch; False when its messages could not all go out yet."""
        n = self.run.samples_left(self.sim.t, self.batch)
        if n <= 0:
            self.run.reached(self.sim.t)
            return True
        dt = n * self.sim.sample_period
        if self.run_meter is None:
            self.run_meter = RateMeter(self.steady.now().nanoseconds, self.sim.t)
        commands, fell_back = self.watchdog.levels(self.sim.t)
        if fell_back:
            self.get_logger().warning(f"{self.watchdog.describe()}: dampers fall back to passive")
        self.sim.set_damper_commands(self.actuator.apply(commands, dt))
        truth = self.sim.advance(n)
        parts = [(s.topic, s.payload) for s in truth_series(truth, epoch_ns=self.epoch_ns)]
        parts += self.scene.parts(truth, self.epoch_ns)
        parts += [(STABILITY, self._stability(truth)), (CLOCK, [clock_cdr(self._stamp(truth.t[-1]))])]
        self.streams.put(self.outbox, parts)
        complete = self.outbox.flush()
        self.published += n
        self.last_batch_ns = self.steady.now().nanoseconds
        due = self.pacer.due_ns(truth.t)
        if due is not None:
            self.lateness.add(self.steady.now().nanoseconds, due)
        if self.run.reached(self.sim.t):
            self.get_logger().info(f"reached duration_s = {self.run.duration_s:g} s")
        return complete

    def _stability(self, truth) -> list[bytes]:
        """The stability message due with this batch (none or one)."""
        st = cabinet_stability(truth.element_force, truth.element_cabinet_points, self.cfg.cabinet,
                               self.cfg.body.gravity_m_s2)
        for k, v in (("tip_margin", st.tip_margin), ("slide_margin", st.slide_margin)):
            low = float(v.min())
            self.stab_min[k] = min(self.stab_min.get(k, math.inf), low)
            self.run_min[k] = min(self.run_min.get(k, math.inf), low)
        self.stab_pending += len(truth)
        if self.stab_pending < self.stab_every:
            return []
        msg = serialize(stability_msg(self._stamp(truth.t[-1]), self.stab_min))
        self.stab_pending, self.stab_min = 0, {}
        return [msg]

    # ---- status ------------------------------------------------------------------------------
    def _publish_status(self):
        achieved = self.achieved.update(self.steady.now().nanoseconds, self.sim.t)
        for name in self.flow.keep_only(self.census.nodes_publishing(PROGRESS)):
            self.get_logger().info(f"{name} left: no longer waiting for it")
        for finding in self.census.check():
            self.get_logger().error(finding)
        state = self.run.state.value
        fallback = self.watchdog.mode is DamperMode.FALLBACK
        level = ERROR if self.census.duplicates else WARN if fallback or self.pacer.resyncs else OK
        _, omega = self._drum_now()
        dampers = self.watchdog.describe()
        values = {
            "state": state, "sim_time_s": round(self.sim.t, 6), "samples_published": self.published,
            "real_time_factor": self.pacer.real_time_factor, "achieved_real_time_factor": round(achieved, 4),
            # pauses included
            "run_real_time_factor": round(self.run_meter.overall(self.last_batch_ns, self.sim.t)
                                          if self.run_meter else math.nan, 4),
            "lateness_p99_ms": round(self.lateness.percentile_ms(99), 3),
            "lateness_max_ms": round(self.lateness.max_ms(), 3), "overruns": self.pacer.resyncs,
            "held_by_full_queues": self.outbox.refusals, "held_for_consumers": self.flow.holds,
            "lagging_consumers": ", ".join(self.flow.lagging(self._stamp(self.sim.t))),
            "dampers": dampers, "passive_fallbacks": self.watchdog.fallbacks,
            "commands_received": self.watchdog.received,
            "programme": self.drum.describe(),
            "drum_speed_rpm": round(omega / RPM, 3),
            "min_tip_margin": self.run_min.get("tip_margin", math.nan),
            "min_slide_margin": self.run_min.get("slide_margin", math.nan),
            "other_publishers": self.census.summary(),
        }
        values = {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in values.items()}
        message = f"{state}, t = {self.sim.t:.3f} s, dampers {dampers}"
        if self.census.duplicates:
            message += f"; {self.census.summary()}"
        self.diag_pub.publish(status_cdr(self._stamp(self.sim.t), "hwm_sim: sim_node", level, message, values,
                                         "sim_node"))


def _check_programme(value) -> str | None:
    if not value:
        return None
    try:
        Programme.load(value)
    except ProgrammeError as exc:
        return str(exc)
    return None


def main(args=None) -> int:
    return node_main(lambda argv: SimNode(argv), args)


if __name__ == "__main__":
    raise SystemExit(main())
