"""Adaptive speed schedule: friction keyed on the estimated unbalance force through the resonance
passage, bounded for every load, a small level at spin.

Through the low-speed resonances a friction damper limits the build-up if its force is a
fixed fraction of the exciting force (Den Hartog's bound for Coulomb damping under harmonic
forcing: a friction-to-force ratio above pi/4 keeps the resonant amplitude finite), and it
does not lock the tub as long as the dampers' friction together stays below that force.  This
law commands ``beta * m_r_hat * min(omega, omega_cap)^2`` per damper, m_r_hat from the rig's
own signals (:func:`~hwm_sim.core.control.law_kernel.estimate_unbalance`, see :mod:`.estimation`),
blended linearly to ``low_level_N`` over ``blend_rpm`` centred on ``switch_rpm``; the followed
force stops growing at ``force_cap_rpm`` (omega_cap), past the resonances.

Three bounds make it hold across load (docs/control.md, "Why light and heavy loads failed"):

* before the estimator has seen ``min_revs`` revolutions it assumes ``prior_mass_kg``, a light
  load, raised by ``early_weight`` times its partial fit as soon as that shows more.  A prior
  above the real load (the old 0.62 kg for a 0.35 kg load) held a light tub nearly stuck through
  the resonance, and its break-away above it started a free oscillation: the run-up peak;
* ``ceiling_level_N`` bounds the level, near the stock damper's force at high piston speed
  (eq. 2.26's C0 = 85.7 N): above the resonance friction only adds to what reaches the
  cabinet, and 0.4 x a heavy load's force (103-107 N at 1.7 kg) cost tipping and sliding
  margin at 250-400 rpm;
* from ``floor_from_rpm`` on (about 1.6 times the highest mode, where a whirling tub cannot be
  locked by friction) the level is at least ``floor_level_N``: a light load's proportional level
  (20-30 N) left its post-resonance transient less damped than the stock dampers (~60 N) do.

``low_level_N`` stays on at spin because a little friction keeps the supercritical orbit (and
so the run-up peak) below the stock dampers'.  The defaults are a tuning on the compliant cabinet
at 16 stated points (docs/control.md lists them and the variants tried), not a derivation.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from hwm_sim.core.control.base import Param
from hwm_sim.core.control.estimation import ESTIMATOR_PARAMS, ProjectedDamperController, design_model, nominal_config
from hwm_sim.core.control.law_kernel import (
    A_ACT_TAU,
    A_BANDWIDTH,
    A_BETA,
    A_BLEND,
    A_CAP_RPM,
    A_CEIL,
    A_EARLY_WEIGHT,
    A_EST_RPM,
    A_EST_TAU,
    A_FLOOR,
    A_FLOOR_RPM,
    A_HI,
    A_HP_HZ,
    A_K00,
    A_K01,
    A_K10,
    A_K11,
    A_LEAK,
    A_LO,
    A_LOW,
    A_MASS,
    A_MIN_REVS,
    A_PRIOR_MR,
    A_SIZE,
    A_SWITCH,
    LAW_ADAPTIVE,
    S_EARLY_SET,
    S_MR,
    S_MR_EARLY,
)
from hwm_sim.core.control.semi_active_damper import SemiActiveConfig


class AdaptiveScheduled(ProjectedDamperController):
    """Friction ``beta`` times the estimated unbalance force, bounded, below the blend; a small level above it."""
    LAW = LAW_ADAPTIVE
    PARAMS: ClassVar[dict[str, Param]] = {
        "beta": Param(0.4, "friction level per damper as a fraction of the estimated unbalance force", 0.0, 10.0),
        "low_level_N": Param(18.0, "friction level above the blend (N)", 0.0, 1000.0),
        "switch_rpm": Param(400.0, "drum speed at the middle of the blend (rpm)", 0.0, 3000.0),
        "blend_rpm": Param(400.0, "width of the linear blend (rpm)", 0.0, 3000.0),
        "force_cap_rpm": Param(300.0, "drum speed above which the followed force stops growing (rpm)", 0.0, 3000.0),
        "ceiling_level_N": Param(90.0, "most friction level below the blend (N)", 0.0, 1000.0),
        "floor_level_N": Param(50.0, "least friction level below the blend from floor_from_rpm on (N)", 0.0, 1000.0),
        "floor_from_rpm": Param(275.0, "drum speed from which floor_level_N holds (rpm)", 0.0, 3000.0),
        "prior_mass_kg": Param(0.4, "unbalance assumed until the estimate is ready (kg at the drum radius)",
                               0.0, 20.0),
        "early_weight": Param(0.5, "share of the estimator's partial fit that may raise the prior before min_revs",
                              0.0, 1.0),
        "estimate_tau_s": Param(0.5, "memory of the unbalance estimator (s)", 0.01, 100.0),
        "estimate_from_rpm": Param(30.0, "drum speed from which the estimator runs (rpm)", 0.0, 3000.0),
        "min_revs": Param(0.35, "revolutions above estimate_from_rpm before the estimate is used", 0.0, 1000.0),
        "accel_highpass_hz": Param(0.5, "corner of the accelerometers' AC coupling, undone by the estimator (Hz)",
                                   0.0, 10.0),
        **ESTIMATOR_PARAMS,
    }

    def __init__(self, dampers, run_info, params=None):
        cfg = nominal_config(run_info.get("layout"))
        self._mass, self._stiffness = design_model(run_info)
        self._radius = cfg.unbalance.radius_m
        self._actuator = SemiActiveConfig.from_config(cfg)
        super().__init__(dampers, run_info, params)

    def kernel_vector(self):
        p, act = self.params, self._actuator
        v = np.zeros(A_SIZE)
        v[[A_BANDWIDTH, A_LEAK, A_BETA, A_LOW, A_SWITCH, A_BLEND]] = [
            p["bandwidth_hz"], p["leak_hz"], p["beta"], p["low_level_N"], p["switch_rpm"], p["blend_rpm"]]
        v[[A_PRIOR_MR, A_EST_TAU, A_HP_HZ, A_ACT_TAU, A_MASS, A_MIN_REVS, A_EST_RPM, A_LO, A_HI]] = [
            p["prior_mass_kg"] * self._radius, p["estimate_tau_s"], p["accel_highpass_hz"], act.time_constant_s,
            self._mass, p["min_revs"], p["estimate_from_rpm"], act.min_level_N, act.max_level_N]
        v[[A_K00, A_K01, A_K10, A_K11]] = self._stiffness.ravel()
        v[A_CAP_RPM] = p["force_cap_rpm"]
        v[[A_FLOOR, A_CEIL, A_FLOOR_RPM, A_EARLY_WEIGHT]] = [
            p["floor_level_N"], p["ceiling_level_N"], p["floor_from_rpm"], p["early_weight"]]
        return v

    def estimates(self) -> dict[str, float]:
        mr = float(self.state[S_MR])
        out = {"unbalance_mr_kg_m": mr, "unbalance_kg": mr / self._radius}
        if self.state[S_EARLY_SET]:
            out["unbalance_kg_at_blend"] = float(self.state[S_MR_EARLY]) / self._radius
        return out
