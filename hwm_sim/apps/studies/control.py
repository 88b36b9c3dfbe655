"""Control study: every controller against the passive dampers in the same spin-ups, on the
rigid cabinet of the thesis and on the compliant one.

Spin-ups by thesis eq. (2.28) to each speed, with each unbalance; every row is one run, and
the passive run of the same cabinet, speed and unbalance is the reference of its change
columns.  The goal a row is judged by depends on its cabinet: on the rigid one, issue 5's
(transmitted force below -31 % of passive without a larger run-up peak); on the compliant one,
issue 13's (steady cabinet acceleration at least 30 % below passive, run-up peak no larger,
tipping and sliding margins no smaller).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import partial
from pathlib import Path

from hwm_sim.apps.studies.choices import CABINETS, DEFAULT_CONTROLLERS
from hwm_sim.apps.studies.common import (
    Column,
    Job,
    StudyRow,
    cabinet_config,
    plot_lines,
    run_jobs,
    write_outputs,
)
from hwm_sim.core.config import MachineConfig
from hwm_sim.core.control.base import available_controllers

FORCE_GOAL_PCT = -31.0          # issue 5, rigid cabinet
CABINET_GOAL_PCT = -30.0        # issue 13, compliant cabinet

COLUMNS = [
    Column("cabinet", "cabinet"), Column("controller", "controller"), Column("speed_rpm", "rpm", fmt=".0f"),
    Column("unbalance_kg", "m_u kg", fmt=".2f"),
    Column("runup_peak_m", "run-up peak mm", 1e3), Column("runup_change_pct", "vs passive %", fmt="+.1f"),
    Column("resonance_peak_m", "resonance-band peak mm", 1e3),
    Column("steady_force_amp_N", "force amp N", fmt=".1f"), Column("force_change_pct", "vs passive %", fmt="+.1f"),
    Column("cabinet_accel_amp_m_s2", "cabinet accel amp mm/s^2", 1e3, ".0f"),
    Column("cabinet_accel_change_pct", "vs passive %", fmt="+.1f"),
    Column("cabinet_accel_rms_m_s2", "cabinet accel rms mm/s^2", 1e3, ".0f"),
    Column("min_tip_margin", "min tip", fmt=".3f"), Column("min_slide_margin", "min slide", fmt=".3f"),
    Column("steady_damper_power_W", "power W", fmt=".1f"),
    Column("unbalance_estimate_at_blend_error_pct", "m_u estimate error at blend %", fmt="+.1f"),
    Column("unbalance_estimate_error_pct", "final %", fmt="+.1f"), Column("goal_met", "goal"),
]


@dataclass(kw_only=True)
class ControlRow(StudyRow):
    """One controller at one operating point; change columns against passive at the same point."""
    controller: str
    unbalance_kg: float
    runup_change_pct: float = math.nan
    force_change_pct: float = math.nan
    cabinet_accel_change_pct: float = math.nan     # NaN on the rigid cabinet (it does not move)
    goal_met: bool = False
    sim_s_per_wall_s: float = math.nan
    unbalance_estimate_error_pct: float = math.nan            # the controller's final estimate vs the truth
    unbalance_estimate_at_blend_error_pct: float = math.nan   # its estimate on entering the blend (early spin)

    def judge(self, ref: ControlRow, duration_s: float) -> None:
        """Fill the change columns and the goal of this row's cabinet against the passive ``ref``."""
        f, r = self.figures, ref.figures
        self.force_change_pct = _change(f.steady_force_amp_N, r.steady_force_amp_N)
        self.runup_change_pct = _change(f.runup_peak_m, r.runup_peak_m)
        self.cabinet_accel_change_pct = _change(f.cabinet_accel_amp_m_s2, r.cabinet_accel_amp_m_s2)
        no_worse_runup = f.runup_peak_m <= r.runup_peak_m
        if self.cabinet == "rigid":
            met = self.force_change_pct < FORCE_GOAL_PCT and no_worse_runup
        else:
            met = (self.cabinet_accel_change_pct <= CABINET_GOAL_PCT and no_worse_runup
                   and f.min_tip_margin >= r.min_tip_margin and f.min_slide_margin >= r.min_slide_margin)
        self.goal_met = bool(self.controller != "passive" and met)
        self.sim_s_per_wall_s = duration_s / self.wall_s
        if "unbalance_kg" in self.estimates:
            self.unbalance_estimate_error_pct = _change(self.estimates["unbalance_kg"], self.unbalance_kg)
        if "unbalance_kg_at_blend" in self.estimates:
            self.unbalance_estimate_at_blend_error_pct = _change(self.estimates["unbalance_kg_at_blend"],
                                                                 self.unbalance_kg)


def _change(value: float, ref: float) -> float:
    return 100.0 * (value / ref - 1.0) if ref > 0 else math.nan


def control_study(cfg: MachineConfig, out: Path, command: str, speeds=(600, 800, 1000, 1200),
                  unbalances=(0.62, 1.0), controllers=DEFAULT_CONTROLLERS, duration_s: float = 20.0,
                  window_s: float = 5.0, control_rate_hz: float = 500.0, workers: int | None = None,
                  cabinets=CABINETS, params: dict[str, dict] | None = None, points: str | None = None):
    """Every controller x speed x unbalance x cabinet; ``params`` per controller name overrides its defaults;
    ``points`` names the point set the speeds and unbalances came from (recorded in the report)."""
    known = available_controllers()
    missing = [c for c in controllers if c not in known]
    if missing:
        raise ValueError(f"unknown controller(s) {missing}; installed: {', '.join(sorted(known))}")
    if "passive" not in controllers:
        controllers = ("passive", *controllers)
    params = params or {}
    jobs = [Job(partial(ControlRow, cabinet=cab, controller=c, speed_rpm=float(rpm), unbalance_kg=float(mu)),
                cabinet_config(cfg, cab).with_overrides({"unbalance": {"mass_kg": float(mu)}}), float(rpm),
                duration_s, window_s, controller=c, params=params.get(c, {}), control_rate_hz=control_rate_hz)
            for cab in cabinets for mu in unbalances for rpm in speeds for c in controllers]
    rows, wall = run_jobs(jobs, workers)
    reference = {(r.cabinet, r.speed_rpm, r.unbalance_kg): r for r in rows if r.controller == "passive"}
    for r in rows:
        r.judge(reference[(r.cabinet, r.speed_rpm, r.unbalance_kg)], duration_s)
    plots = []
    for cab in cabinets:
        for mu in unbalances:
            judged = ("cabinet_accel_change_pct", "cabinet acceleration vs passive (%)", 1.0) if cab == "compliant" \
                else ("force_change_pct", "transmitted force vs passive (%)", 1.0)
            plots.append(plot_lines([r for r in rows if r.unbalance_kg == mu and r.cabinet == cab], "speed_rpm",
                                    [judged, ("runup_change_pct", "run-up peak vs passive (%)", 1.0),
                                     ("min_tip_margin", "min tip margin", 1.0)],
                                    "controller", out / f"control_{cab}_{mu:g}kg.png", "spin speed (rpm)",
                                    f"controllers against passive, {cab} cabinet, unbalance {mu:g} kg"))
    notes = ["Goal on the rigid cabinet (issue 5): transmitted force below -31 % of passive at spin speed "
             "without a larger run-up peak.  On the compliant cabinet (issue 13): steady cabinet acceleration "
             "at least 30 % below passive, run-up peak no larger, tipping and sliding margins no smaller."]
    for cab in cabinets:
        judged = [r for r in rows if r.cabinet == cab and r.controller != "passive"]
        met = [f"{r.controller} at {r.speed_rpm:.0f} rpm / {r.unbalance_kg:g} kg" for r in judged if r.goal_met]
        notes.append(f"{cab} cabinet, runs meeting it: {len(met)} of {len(judged)}"
                     + (": " + "; ".join(met) if met else "."))
    cost = sorted(r.wall_s / duration_s for r in rows if r.controller != "passive")
    if cost:
        notes.append(f"Closed-loop cost: median {cost[len(cost) // 2]:.4f} s wall per simulated s "
                     f"(control rate {control_rate_hz:g} Hz, all runs sharing {workers or 'all'} worker threads).")
    settings = {"duration_s": duration_s, "steady_window_s": window_s, "control_rate_hz": control_rate_hz,
                "spin-up": f"eq. 2.28, tau {cfg.drum.spinup_tau_s} s", "layout": cfg.dampers.layout,
                "model": cfg.simulation.model, "cabinets": ", ".join(cabinets)}
    if points:
        settings["points"] = points
    if params:
        settings["params"] = params
    table = write_outputs(out, "control", command, rows, COLUMNS, settings, notes, plots, wall)
    return rows, table, notes
