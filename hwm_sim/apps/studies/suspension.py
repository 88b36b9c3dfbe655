"""Passive suspension studies of thesis chapter 4: damper cabinet-attachment position, damper
layouts and spring stiffness.  One mechanism: a list of config variants, each spun up to
each speed with the stock passive dampers, and the same figures for every run.
"""
from __future__ import annotations

from dataclasses import dataclass
from functools import partial
from pathlib import Path

from hwm_sim.apps.studies.choices import CABINETS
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

THESIS_SPEEDS = (610.99, 764.77)   # Table 3.2's measured spin speeds

BASE_COLUMNS = [
    Column("cabinet", "cabinet"), Column("speed_rpm", "rpm", fmt=".2f"),
    Column("steady_disp_amp_x_m", "x amp mm", 1e3), Column("steady_disp_amp_y_m", "y amp mm", 1e3),
    Column("steady_force_amp_N", "force amp N", fmt=".1f"),
    Column("steady_force_amp_x_N", "F_x amp N", fmt=".1f"), Column("steady_force_amp_y_N", "F_y amp N", fmt=".1f"),
    Column("min_tip_margin", "min tip", fmt=".3f"), Column("min_slide_margin", "min slide", fmt=".3f"),
    Column("runup_peak_m", "run-up peak mm", 1e3),
    Column("cabinet_accel_amp_m_s2", "cabinet accel amp mm/s^2", 1e3, ".0f"),
    Column("cabinet_accel_rms_m_s2", "cabinet accel rms mm/s^2", 1e3, ".0f"),
]


@dataclass(kw_only=True)
class DamperPositionRow(StudyRow):
    """Dampers' cabinet points at ``d_m`` from the cabinet's side edge."""
    d_m: float
    d_over_half_width: float


@dataclass(kw_only=True)
class LayoutRow(StudyRow):
    """One damper layout (thesis naming, e.g. R1L2)."""
    layout: str


@dataclass(kw_only=True)
class SpringRow(StudyRow):
    """Both springs at ``stiffness_N_m`` (``stiffness_factor`` times the thesis's)."""
    stiffness_N_m: float
    stiffness_factor: float


def _variant_study(name: str, variants: list[tuple[partial, dict]], cfg: MachineConfig, out: Path, command: str,
                   speeds, duration_s: float, window_s: float, workers, extra_columns: list[Column],
                   x: str, xlabel: str, notes: list[str], cabinets=CABINETS):
    """Every variant (its row with labels, its config overrides) x speed x cabinet, passive dampers."""
    jobs = [Job(partial(row, cabinet=cab, speed_rpm=float(rpm)),
                cabinet_config(cfg, cab).with_overrides(overrides), float(rpm), duration_s, window_s)
            for cab in cabinets for row, overrides in variants for rpm in speeds]
    rows, wall = run_jobs(jobs, workers)
    plots = []
    for cab in cabinets:
        panels = [("steady_force_amp_N", "transmitted force amplitude (N)", 1.0),
                  ("min_tip_margin", "min tip margin", 1.0), ("min_slide_margin", "min slide margin", 1.0),
                  ("steady_disp_amp_y_m", "y amplitude (mm)", 1e3)]
        if cab == "compliant":
            panels.insert(1, ("cabinet_accel_amp_m_s2", "cabinet acceleration amplitude (mm/s^2)", 1e3))
        plots.append(plot_lines([r for r in rows if r.cabinet == cab], x, panels, "speed_rpm",
                                out / f"{name}_{cab}.png", xlabel, f"{name} study (passive dampers, {cab} cabinet)"))
    settings = {"duration_s": duration_s, "steady_window_s": window_s,
                "spin-up": f"eq. 2.28, tau {cfg.drum.spinup_tau_s} s", "unbalance_kg": cfg.unbalance.mass_kg,
                "model": cfg.simulation.model, "cabinets": ", ".join(cabinets)}
    table = write_outputs(out, name, command, rows, extra_columns + BASE_COLUMNS, settings, notes, plots, wall)
    return rows, table, notes


def dampers_study(cfg: MachineConfig, out: Path, command: str, distances=None, speeds=THESIS_SPEEDS,
                  duration_s: float = 70.0, window_s: float = 10.0, workers=None, cabinets=CABINETS):
    """Damper cabinet points moved from stock towards the cabinet's middle: d from the edge."""
    half = cfg.cabinet.width_m / 2
    stock = list(cfg.dampers.elements)
    d_stock = half - max(abs(e.cabinet_m[1]) for e in stock)
    if distances is None:
        distances = [d_stock] + [half * f for f in (0.25, 0.5, 0.75, 1.0) if half * f > d_stock]
    bad = [d for d in distances if not 0.0 <= d <= half]
    if bad:
        raise ValueError(f"damper distances {bad} m are outside 0..L/2 = {half} m (cabinet.width_m / 2)")
    variants = []
    for d in distances:
        custom = [{"name": e.name, "tub_m": list(e.tub_m),
                   "cabinet_m": [e.cabinet_m[0], (1 if e.cabinet_m[1] > 0 else -1) * (half - d), e.cabinet_m[2]]}
                  for e in stock]
        variants.append((partial(DamperPositionRow, d_m=float(d), d_over_half_width=float(d / half)),
                         {"dampers": {"custom": custom}}))
    notes = [f"d = distance of the dampers' cabinet points from the cabinet's side edge (|y| = L/2 - d, "
             f"L = {cfg.cabinet.width_m} m); stock d = {d_stock * 1e3:.0f} mm; tub points unchanged; layout "
             f"{cfg.dampers.layout}.  The thesis concluded d = L/2 is best (up to 14.5 % less measured "
             "cabinet acceleration); the rigid cabinet does not move, the compliant one gives our model's "
             "cabinet acceleration for the same change."]
    return _variant_study("dampers", variants, cfg, out, command, speeds, duration_s, window_s, workers,
                          [Column("d_m", "d mm", 1e3, ".0f")], "d_m", "d from the edge (m)", notes, cabinets)


def layouts_study(cfg: MachineConfig, out: Path, command: str, layouts=("R1L1", "R1L2", "R2L2", "R2L3", "R3L3"),
                  speeds=THESIS_SPEEDS, duration_s: float = 70.0, window_s: float = 10.0, workers=None,
                  cabinets=CABINETS):
    """Every damper layout of the thesis (number and side of the dampers)."""
    variants = [(partial(LayoutRow, layout=lay), {"dampers": {"layout": lay, "custom": []}}) for lay in layouts]
    return _variant_study(
        "layouts", variants, cfg, out, command, speeds, duration_s, window_s, workers,
        [Column("layout", "layout")], "layout", "layout",
        ["Every element's dynamic force amplitude (N, magnitude of the 3-D force on the cabinet) is in "
         "results.json (`element_force_amp_N`, and the loadcell x component in `element_force_x_amp_N`), "
         "tilt amplitudes in `tilt_amp_*_mrad`.  The thesis recommended R2L2."], cabinets)


def springs_study(cfg: MachineConfig, out: Path, command: str, factors=(0.5, 0.75, 1.0, 1.25, 1.5, 2.0),
                  speeds=THESIS_SPEEDS, duration_s: float = 70.0, window_s: float = 10.0, workers=None,
                  cabinets=CABINETS):
    """Both springs' stiffness scaled by each factor."""
    k0 = cfg.springs.stiffness_N_m
    variants = [(partial(SpringRow, stiffness_N_m=k0 * f, stiffness_factor=float(f)),
                 {"springs": {"stiffness_N_m": k0 * f}}) for f in factors]
    return _variant_study("springs", variants, cfg, out, command, speeds, duration_s, window_s, workers,
                          [Column("stiffness_N_m", "k N/m", fmt=".0f")], "stiffness_N_m", "spring stiffness (N/m)",
                          [f"Both springs scaled together from the thesis's k = {k0:g} N/m (Table 2.5); free "
                           "lengths re-solved so the rest pose is unchanged."], cabinets)
