"""The live nodes' logic without DDS: pacing and catch-up, the run state machine, the damper
command watchdog, stamp alignment of interleaved streams, the recorder's bag-path check."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from hwm_sim.core.command_watchdog import CommandWatchdog, DamperMode
from hwm_sim.core.realtime import MAX_CATCH_UP_S, Lateness, Pacer, PacingError, RateMeter
from hwm_sim.core.run_state import RunControl, RunState

MS = 1_000_000


def run_paced(pacer: Pacer, ticks_ns, sim_t: float = 0.0):
    """Tick at the given wall times; returns the batches run per tick and the final sim time."""
    ran = []
    for now in ticks_ns:
        plan = pacer.plan(now, sim_t)
        sim_t += plan.batches * pacer.batch_period_s
        pacer.done(plan, now, sim_t)
        ran.append(plan.batches)
    return ran, sim_t


def test_pacer_keeps_real_time_at_any_factor():
    for rtf in (0.5, 1.0, 3.0):
        pacer = Pacer(batch_period_s=0.01, tick_s=0.01, real_time_factor=rtf)
        ticks = [k * 10 * MS for k in range(1001)]          # 10 s of wall time
        _, sim_t = run_paced(pacer, ticks)
        assert sim_t == pytest.approx(10.0 * rtf, abs=0.01 + 1e-9), rtf
        assert pacer.resyncs == 0


def test_pacer_catches_up_a_short_stall_and_skips_a_long_one():
    pacer = Pacer(batch_period_s=0.01, tick_s=0.01, real_time_factor=1.0)
    ran, sim_t = run_paced(pacer, [0, 10 * MS, 160 * MS, 170 * MS])      # a 150 ms stall
    assert ran[2] == 15 and pacer.resyncs == 0 and sim_t == pytest.approx(0.17)
    limit = round(MAX_CATCH_UP_S / 0.01)
    ran, sim_t2 = run_paced(pacer, [1170 * MS, 1180 * MS], sim_t)          # a whole second behind
    assert ran[0] == limit and pacer.resyncs == 1
    assert ran[1] == 1, "after a re-sync the backlog is gone, the next tick is on time"
    assert sim_t2 == pytest.approx(sim_t + (limit + 1) * 0.01)


def test_pacer_resume_and_new_factor_do_not_catch_up():
    pacer = Pacer(batch_period_s=0.01, tick_s=0.01, real_time_factor=1.0)
    _, sim_t = run_paced(pacer, [0, 10 * MS])
    pacer.resume()                                                         # e.g. after a pause
    ran, _ = run_paced(pacer, [5000 * MS, 5010 * MS], sim_t)
    assert ran == [0, 1] and pacer.resyncs == 0
    pacer.real_time_factor = 2.0
    ran, _ = run_paced(pacer, [6000 * MS, 6010 * MS], sim_t)
    assert ran == [0, 2]


def test_pacer_as_fast_as_possible_and_refusals():
    pacer = Pacer(batch_period_s=0.01, tick_s=0.01, real_time_factor=0.0)
    plan = pacer.plan(1000, 0.0)
    assert plan.batches is None and plan.deadline_ns == 1000 + 8 * MS
    assert pacer.due_ns(np.array([0.1])) is None
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(PacingError):
            pacer.real_time_factor = bad
    with pytest.raises(PacingError):
        Pacer(0.0, 0.01, 1.0)


def test_lateness_and_rate():
    pacer = Pacer(batch_period_s=0.01, tick_s=0.01, real_time_factor=1.0)
    pacer.plan(0, 0.0)
    due = pacer.due_ns(np.array([0.001, 0.010]))
    np.testing.assert_allclose(due, [1 * MS, 10 * MS])
    late = Lateness(window=3)
    assert late.max_ms() == 0.0 and late.percentile_ms(99) == 0.0
    late.add(12 * MS, due)
    assert late.max_ms() == pytest.approx(11.0) and late.percentile_ms(0) == pytest.approx(2.0)
    late.add(0, np.array([0.0, 0.0]))                                   # the window keeps the last 3
    assert late.max_ms() == pytest.approx(2.0)
    meter = RateMeter(0, 0.0)
    assert meter.update(2000 * MS, 1.0) == pytest.approx(0.5)
    assert meter.update(2000 * MS, 1.5) == pytest.approx(0.5), "no wall time passed: keep the last value"
    assert meter.overall(3000 * MS, 1.5) == pytest.approx(0.5), "since the first reading, not the last"
    assert math.isnan(RateMeter(0, 0.0).overall(0, 1.0))


def test_run_control_transitions():
    run = RunControl(wait_for_consumers=True, sample_period_s=0.001, duration_s=1.0)
    assert run.state is RunState.WAITING and not run.steps
    assert run.can_step() is not None
    run.consumers_ready()
    assert run.state is RunState.RUNNING and run.steps
    assert "only while paused" in run.can_step()
    assert run.pause(True) is None and run.state is RunState.PAUSED and run.can_step() is None
    run.consumers_ready()                                                # no effect once past waiting
    assert run.state is RunState.PAUSED
    assert run.pause(False) is None and run.steps
    assert run.samples_left(0.995, 10) == 5
    assert not run.reached(0.999) and run.reached(1.0) and not run.reached(1.0)
    assert run.state is RunState.FINISHED and "finished" in run.pause(True)
    assert "finished" in run.can_step() and run.samples_left(1.0, 10) == 0
    run.set_duration(2.0, 1.0)
    assert run.state is RunState.RUNNING
    run.set_duration(0.5, 1.0)
    assert run.state is RunState.FINISHED
    run.set_duration(0.0, 1.0)                                           # 0 = no end
    assert run.state is RunState.RUNNING and run.samples_left(5.0, 10) == 10


def test_a_run_finishes_at_its_last_whole_sample():
    """Sim time summed 0.001 s at a time falls short of the duration by rounding: the run
    must finish there, not step empty batches for ever."""
    run = RunControl(wait_for_consumers=False, sample_period_s=0.001, duration_s=60.0)
    t = 0.0
    while run.samples_left(t, 10):
        t += sum([0.001] * run.samples_left(t, 10))
    assert t != 60.0 and abs(t - 60.0) < 1e-9, "the sum is meant to miss 60 by rounding"
    assert run.reached(t) and run.state is RunState.FINISHED


def test_pausing_while_waiting_ends_the_wait():
    run = RunControl(wait_for_consumers=True, sample_period_s=0.001)
    assert run.pause(True) is None and run.state is RunState.PAUSED
    assert run.pause(False) is None and run.state is RunState.RUNNING


def test_watchdog_modes_fallback_and_recovery():
    dog = CommandWatchdog(["damper_a", "damper_b"], timeout_s=0.5)
    assert dog.levels(0.0) == (None, False) and dog.mode is DamperMode.NO_COMMAND
    assert dog.receive({"damper_a": 30.0, "damper_x": 1.0}, 0.1) == {"damper_x"}
    assert dog.receive({"damper_x": 2.0}, 0.1) == set(), "an unknown name is reported once"
    dog.receive({"damper_a": 30.0}, 0.1)
    assert dog.levels(0.3) == ({"damper_a": 30.0}, False) and dog.mode is DamperMode.COMMANDED
    assert dog.levels(0.6) == ({"damper_a": 30.0}, False), "exactly the timeout is still in time"
    assert dog.levels(0.7) == (None, True) and dog.mode is DamperMode.FALLBACK
    assert dog.describe() == "passive fallback: no damper command for 0.600 s (timeout 0.5 s)"
    assert dog.levels(0.8) == (None, False) and dog.fallbacks == 1
    dog.receive({}, 0.8)                                                 # the passive controller
    assert dog.levels(0.8) == ({}, False) and dog.mode is DamperMode.PASSIVE_COMMANDED
    assert dog.levels(2.0) == (None, True) and dog.fallbacks == 2 and dog.received == 4
    with pytest.raises(Exception, match="timeout"):
        dog.timeout_s = 0.0


@pytest.fixture(scope="module")
def two_runs():
    """The truth of two simulations on the same time grid (different speeds), as CDR rows."""
    from hwm_msgs_py.convert import truth_series
    from hwm_sim.core.config import load_config
    from hwm_sim.core.model import build_model
    from hwm_sim.core.simulator import Simulator
    from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp

    cfg = load_config()
    model = build_model(cfg)
    runs = []
    for rpm in (600.0, 300.0):
        sim = Simulator(model, ExponentialSpinUp(rpm * RPM, 0.05), cfg.simulation.step_s, cfg.simulation.output_rate_hz)
        truth = sim.advance(40)
        runs.append({s.topic: [r.tobytes() for r in s.payload] for s in truth_series(truth)})
    return model, runs


def test_aligner_releases_one_stream_in_order(two_runs):
    from hwm_msgs_py.live import TruthStream

    model, (a, _) = two_runs
    stream = TruthStream(model.element_names, model.cab_pts, model.rest_force)
    got = []
    for lo, hi in ((0, 15), (15, 40)):
        for topic, rows in a.items():
            stream.add(topic, rows[lo:hi])
        got.append(stream.pop())
    t = np.concatenate([g.t for g in got])
    assert len(t) == 40 and np.all(np.diff(t) > 0)
    assert not any(stream.aligner.discarded.values()) and not any(stream.aligner.incomplete.values())


def test_aligner_survives_two_interleaved_publishers(two_runs):
    """Two simulations on one domain: every topic gets both streams, interleaved differently
    per topic.  Nothing crashes; each stamp comes out once, in order; the repeats are counted."""
    from hwm_msgs_py.live import TruthStream

    model, (a, b) = two_runs
    stream = TruthStream(model.element_names, model.cab_pts, model.rest_force)
    rng = np.random.default_rng(5)
    out = []
    for lo in range(0, 40, 8):
        for k, topic in enumerate(a):
            rows = a[topic][lo:lo + 8] + b[topic][max(0, lo - 3 * k % 5):lo + 8]
            stream.add(topic, [rows[i] for i in rng.permutation(len(rows))])
        chunk = stream.pop()
        if chunk is not None:
            out.append(chunk)
    t = np.concatenate([c.t for c in out])
    assert np.all(np.diff(t) > 0), "stamps released twice or out of order"
    assert sum(stream.aligner.discarded.values()) > 0
    assert all(len(c.pos) == len(c.t) == len(c.element_force) for c in out)


def test_consumer_flow_holds_for_a_lagging_consumer_and_drops_a_dead_one():
    from hwm_sim.core.flow import ConsumerFlow

    s = 1_000_000_000
    flow = ConsumerFlow(max_lag_s=1.0, stale_s=5.0)
    assert flow.holding(10 * s, 0) == (False, []), "nobody announced: nobody to wait for"
    flow.report("/recorder", 0, 0)
    flow.report("/sensor_bridge", 0, 0)
    assert flow.holding(1 * s, 0) == (False, [])
    assert flow.holding(1 * s + 1, 0) == (True, [])
    assert flow.lagging(1 * s + 1) == ["/recorder", "/sensor_bridge"]
    flow.report("/sensor_bridge", 2 * s, 1 * s)
    flow.report("/recorder", 2 * s, 1 * s)
    flow.report("/recorder", 1 * s, 1 * s)                      # an older announcement changes nothing
    assert flow.holding(3 * s, 2 * s) == (False, [])
    # the recorder stops; sim_node holds for it until it has been stale for 5 s, then goes on
    flow.report("/sensor_bridge", 4 * s, 2 * s)
    assert flow.holding(4 * s, 5 * s) == (True, [])
    assert flow.holding(4 * s, 6 * s + 1) == (False, ["/recorder"])
    assert flow.holding(4 * s, 7 * s) == (False, []), "reported stale once"
    flow.report("/recorder", 4 * s, 8 * s)                      # it came back: waited for again
    flow.report("/sensor_bridge", 6 * s, 8 * s)
    assert flow.holding(6 * s, 8 * s) == (True, []) and flow.lagging(6 * s) == ["/recorder"]
    assert flow.keep_only({"/sensor_bridge"}) == ["/recorder"]
    assert flow.holding(6 * s, 8 * s) == (False, []) and flow.holds == 3


def test_recorder_refuses_a_bag_path_it_cannot_create(tmp_path, monkeypatch):
    from hwm_bridge.errors import NodeError
    from hwm_bridge.recorder import check_new_bag_path

    assert check_new_bag_path(tmp_path / "new" / "deeper" / "bag") == tmp_path / "new" / "deeper" / "bag"
    (tmp_path / "taken").mkdir()
    with pytest.raises(NodeError, match=r"bag_path: .*taken exists already"):
        check_new_bag_path(tmp_path / "taken")
    (tmp_path / "file").write_text("")
    with pytest.raises(NodeError, match="is not a directory"):
        check_new_bag_path(tmp_path / "file" / "bag")
    # root may write anywhere, so the permission check is made to see a directory it may not write
    import hwm_bridge.recorder as recorder
    locked = tmp_path / "locked"
    locked.mkdir()
    real_access = recorder.os.access
    monkeypatch.setattr(recorder.os, "access", lambda p, mode: Path(p) != locked and real_access(p, mode))
    with pytest.raises(NodeError, match="locked is not writable"):
        check_new_bag_path(locked / "sub" / "bag")


def test_parameter_docs_and_params_file_are_generated_from_the_declarations():
    import yaml

    from hwm_bridge import params

    docs, params_file = params.generated(params.DOCS.read_text())
    assert params.DOCS.read_text() == docs, "docs/ros.md is out of date: python -m hwm_bridge.params --write"
    assert params.PARAMS_FILE.read_text() == params_file, \
        "config/ros_params.yaml is out of date: python -m hwm_bridge.params --write"
    for node, table in params.NODES.items():
        assert f"<!-- params: {node} -->" in docs, node
        # the params file loads, and every value in it is exactly the declared default
        values = yaml.safe_load(params_file)[f"/**/{node}"]["ros__parameters"]
        declared = {p.name: p.default for p in table if not isinstance(p.default, params.FromConfig)}
        assert {k: v for k, v in values.items() if k != "use_sim_time"} == declared, node
        for p in table:
            assert isinstance(p.default, (params.FromConfig, str, bool, int, float)), p
            if isinstance(p.default, float):
                assert p.lo is None or p.lo <= p.default <= p.hi, p


def test_drop_counter_counts_sequence_gaps_until_publishers_interleave():
    from hwm_sim.core.recording import DropCounter

    drops = DropCounter()
    for seq in (1, 2, 5, 6, None, 9):
        drops.add("/rig/lvdt", seq)
    assert (drops.topics["/rig/lvdt"].received, drops.topics["/rig/lvdt"].dropped) == (6, 4)
    for seq in (1, 2, 1, 3):                                  # a second publisher starts at 1 again
        drops.add("/clock", seq)
    assert drops.topics["/clock"].dropped is None and drops.received == 10 and drops.dropped == 4


def test_bag_open_gate_waits_for_run_info_and_a_stamped_sample():
    from hwm_sim.core.recording import OpenGate

    s = 1_000_000_000
    gate = OpenGate(timeout_s=5.0)
    assert not gate.ready(0, have_run_info=False, have_data=False, have_stamped=False)
    assert not gate.ready(1 * s, True, False, False), "run_info alone: wait for the first sample"
    assert gate.ready(2 * s, True, True, True)
    gate = OpenGate(timeout_s=5.0)
    assert not gate.ready(1 * s, False, True, True), "data alone: wait for run_info"
    assert not gate.ready(5 * s, False, True, True)
    assert gate.ready(6 * s, False, True, True), "timeout_s after the first arrival: open with what there is"
