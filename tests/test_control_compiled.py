"""The compiled closed loop: same numbers as the Python loop, and the unbalance estimator."""
import numpy as np
import pytest

from hwm_sim.core.config import load_config
from hwm_sim.core.control import Controller, load_controller
from hwm_sim.core.control.adaptive import AdaptiveScheduled
from hwm_sim.core.control.closed_loop import closed_loop_run
from hwm_sim.core.samples import RigSamples
from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp

CFG = load_config()
DAMPERS = [e.name for e in CFG.dampers.elements]
BUILT_IN = ["passive", "skyhook_onoff", "skyhook_continuous", "groundhook", "speed_scheduled", "lqr_clipped"]


class PythonPath(Controller):
    """A compiled law behind a plain-Python controller: forces the closed loop's plugin path."""

    def __init__(self, inner):
        super().__init__(inner.dampers, inner.run_info)
        self.inner = inner

    def update(self, rig):
        return self.inner.update(rig)


def law(name):
    return AdaptiveScheduled(DAMPERS, {}) if name == "adaptive_scheduled" else load_controller(name)(DAMPERS, {})


@pytest.mark.parametrize("name", [*BUILT_IN, "adaptive_scheduled"])
def test_compiled_loop_equals_the_python_loop_to_the_bit(name):
    cfg = CFG.with_overrides({"cabinet": {"compliant": True}})
    prof = ExponentialSpinUp(500 * RPM, 0.5)
    fast = closed_loop_run(cfg, prof, 1.0, law(name), control_rate_hz=500)
    slow = closed_loop_run(cfg, prof, 1.0, PythonPath(law(name)), control_rate_hz=500)
    assert np.array_equal(fast.truth.pos, slow.truth.pos) and np.array_equal(fast.truth.cabinet_disp,
                                                                             slow.truth.cabinet_disp)
    assert np.array_equal(fast.rig.accel, slow.rig.accel) and np.array_equal(fast.rig.stamp_ns, slow.rig.stamp_ns)
    assert np.array_equal(np.isnan(fast.levels), np.isnan(slow.levels))
    assert np.array_equal(np.nan_to_num(fast.levels), np.nan_to_num(slow.levels))


@pytest.mark.parametrize("cabinet, mass_kg", [(False, 1.3), (True, 0.5)])
def test_unbalance_estimate_from_rig_signals_is_within_ten_percent(cabinet, mass_kg):
    cfg = CFG.with_overrides({"cabinet": {"compliant": cabinet}, "unbalance": {"mass_kg": mass_kg}})
    ctrl = AdaptiveScheduled(DAMPERS, {"layout": cfg.dampers.layout})
    res = closed_loop_run(cfg, ExponentialSpinUp(700 * RPM, 1.0), 6.0, ctrl, control_rate_hz=500)
    est = res.estimates["unbalance_kg"]
    assert est == pytest.approx(mass_kg, rel=0.10)
    assert res.estimates["unbalance_kg_at_blend"] > 0 and ctrl.params["prior_mass_kg"] != pytest.approx(mass_kg)


def _scans(rig, k0, k1):
    part = slice(k0, k1)
    return RigSamples(rig.stamp_ns[part], {k: v[part] for k, v in rig.loadcell.items()}, rig.lvdt[part],
                      rig.accel[part], rig.drum_angle[part], rig.drum_speed[part], rig.run_info)


def test_unbalance_estimates_do_not_depend_on_the_control_rate():
    """The same rig scans handed to the estimator in chunks of 1, 7 and 50 scans (1 kHz, 143 Hz and 20 Hz
    control) give the same estimates; the blend-entry one used to be taken at the end of a chunk, so it
    depended on the control rate (this test fails on that code).  The law's own level enters the
    estimate (its friction is put back), so the law is held at its minimum, the same command whatever the
    chunking; the scans come from a passive run whose friction it does not know, so the estimates are not
    the load's: only their independence from the chunking is checked here."""
    cfg = CFG.with_overrides({"cabinet": {"compliant": True}, "unbalance": {"mass_kg": 1.0}})
    rig = closed_loop_run(cfg, ExponentialSpinUp(600 * RPM, 1.8), 2.0, "passive", control_rate_hz=500).rig
    held_at_minimum = {"beta": 0.0, "floor_level_N": 0.0, "low_level_N": 0.0}
    found = []
    for chunk in (1, 7, 50):
        ctrl = AdaptiveScheduled(DAMPERS, rig.run_info, held_at_minimum)
        for k0 in range(0, len(rig), chunk):
            ctrl.update(_scans(rig, k0, k0 + chunk))
        found.append(ctrl.estimates())
    for est in found[1:]:
        assert est["unbalance_kg_at_blend"] == pytest.approx(found[0]["unbalance_kg_at_blend"], rel=1e-3)
        assert est["unbalance_kg"] == pytest.approx(found[0]["unbalance_kg"], rel=1e-3)
