"""What every study shares: one run per job on all cores, then table, results.json, report.md
and plots in the output folder.

A job is a config (on the rigid or the compliant cabinet), a spin-up speed and a controller.
Passive jobs go through the plain simulator, controlled ones through the closed loop; a
built-in law runs it in one compiled call, so both kinds release the GIL and the batch
runner's threads use every core (a plugin law's Python loop holds it).  Rows are typed
(:class:`StudyRow` subclasses); results.json is written from them.
"""
from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np

from hwm_sim.apps.studies.choices import CABINETS
from hwm_sim.apps.studies.metrics import RunFigures, run_metrics
from hwm_sim.core.batch import run_batch
from hwm_sim.core.config import MachineConfig
from hwm_sim.core.model import build_model
from hwm_sim.core.simulator import simulate
from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp


def cabinet_config(cfg: MachineConfig, cabinet: str) -> MachineConfig:
    """``cfg`` on the rigid cabinet of the thesis or on the compliant one (config ``cabinet:``)."""
    if cabinet not in CABINETS:
        raise ValueError(f"unknown cabinet {cabinet!r}; choose from {', '.join(CABINETS)}")
    return cfg.with_overrides({"cabinet": {"compliant": cabinet == "compliant"}})


@dataclass(kw_only=True)
class StudyRow:
    """One run of a study: its identifying columns (in subclasses), figures and cost."""
    cabinet: str
    speed_rpm: float
    figures: RunFigures
    wall_s: float
    estimates: dict[str, float] = field(default_factory=dict)    # what the controller estimated (if any)

    def flat(self) -> dict:
        """The row as results.json holds it: identifying columns, then the figures, then the rest."""
        own = {f.name: getattr(self, f.name) for f in fields(self) if f.name != "figures"}
        return {**own, **self.figures.flat()}


@dataclass(frozen=True)
class Job:
    """One run: a config, a spin-up speed, a controller, and the row class (with its labels) to fill."""
    row: Callable[..., StudyRow]     # e.g. partial(ControlRow, controller="passive", ...)
    cfg: MachineConfig
    speed_rpm: float
    duration_s: float
    window_s: float
    controller: str | None = None     # None: the stock passive dampers through the plain simulator
    params: dict = field(default_factory=dict)
    control_rate_hz: float = 500.0


def run_job(job: Job) -> StudyRow:
    """Run one job and measure its figures."""
    profile = ExponentialSpinUp(job.speed_rpm * RPM, job.cfg.drum.spinup_tau_s)
    t0 = time.perf_counter()
    estimates: dict[str, float] = {}
    if job.controller is None:
        model = build_model(job.cfg)
        truth = simulate(model, profile, job.duration_s, step_s=job.cfg.simulation.step_s,
                         output_rate_hz=job.cfg.simulation.output_rate_hz)
    else:
        from hwm_sim.core.control.closed_loop import closed_loop_run  # numba kernels: off the CLI's start-up
        res = closed_loop_run(job.cfg, profile, job.duration_s, job.controller, job.params,
                              control_rate_hz=job.control_rate_hz, run_id="study")
        model, truth, estimates = res.model, res.truth, res.estimates
    figures = run_metrics(truth, model, job.cfg, job.window_s)
    return job.row(figures=figures, wall_s=time.perf_counter() - t0, estimates=estimates)


def run_jobs(jobs: list[Job], workers: int | None = None) -> tuple[list[StudyRow], float]:
    """Every job on ``workers`` threads (default all cores), in order; rows and the wall time."""
    t0 = time.perf_counter()
    rows = run_batch(run_job, jobs, workers)
    return rows, time.perf_counter() - t0


@dataclass(frozen=True)
class Column:
    key: str
    title: str
    scale: float = 1.0
    fmt: str = ".2f"

    def cell(self, row: dict) -> str:
        value = row[self.key]
        if isinstance(value, bool):
            return "yes" if value else "-"
        if isinstance(value, str):
            return value
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return "n/a"
        return format(value * self.scale, self.fmt)


def format_table(rows: list[dict], columns: list[Column]) -> str:
    """Markdown table (readable as plain text too)."""
    head = "| " + " | ".join(c.title for c in columns) + " |"
    rule = "|" + "|".join("---" if i < 1 else "---:" for i, _ in enumerate(columns)) + "|"
    body = ["| " + " | ".join(c.cell(r) for c in columns) + " |" for r in rows]
    return "\n".join([head, rule, *body])


def _jsonable(value):
    if isinstance(value, dict):
        return {k: _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.floating, float)):
        return None if math.isnan(float(value)) else float(value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def write_outputs(out: Path, study: str, command: str, rows: list[StudyRow], columns: list[Column],
                  settings: dict, notes: list[str], plots: list[Path], wall_s: float) -> str:
    """results.json (a list of rows), report.md; returns the table for printing."""
    out.mkdir(parents=True, exist_ok=True)
    flat = [r.flat() for r in rows]
    (out / "results.json").write_text(json.dumps(_jsonable(flat), indent=1))
    table = format_table(flat, columns)
    sim_s = settings["duration_s"] * len(rows)
    lines = [f"# Study: {study}", "", f"Made by `{command}` ({len(rows)} runs, {wall_s:.1f} s wall "
             f"for {sim_s:.0f} simulated s).", "", "Settings: " + ", ".join(f"{k} = {v}" for k, v in settings.items()),
             "", table, ""]
    lines += notes
    lines += [""] + [f"![{p.stem}]({p.name})" for p in plots]
    (out / "report.md").write_text("\n".join(lines) + "\n")
    return table


def plot_lines(rows: list[StudyRow], x: str, ys: list[tuple[str, str, float]], group: str, path: Path,
               xlabel: str, title: str) -> Path:
    """One panel per (key, label, scale) in ``ys``, one line per value of ``group`` against ``x``."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r.flat() for r in rows]
    fig, axes = plt.subplots(1, len(ys), figsize=(4.2 * len(ys), 3.6), squeeze=False)
    groups = list(dict.fromkeys(r[group] for r in rows))
    for ax, (key, label, scale) in zip(axes[0], ys):
        for g in groups:
            sel = [r for r in rows if r[group] == g]
            xs = [r[x] for r in sel]
            numeric = all(isinstance(v, (int, float)) for v in xs)
            ax.plot(xs if numeric else range(len(xs)), [r[key] * scale for r in sel], "o-", label=str(g))
            if not numeric:
                ax.set_xticks(range(len(xs)), xs)
        ax.set_xlabel(xlabel)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0][0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
