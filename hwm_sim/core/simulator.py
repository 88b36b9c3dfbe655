"""Run a :class:`~hwm_sim.core.model.Model` under a spin profile and collect truth samples.

:class:`Simulator` advances in chunks (the ROS node calls it once per wall-clock tick and may
change damper commands or the spin profile between chunks); :func:`simulate` is one call
for a whole run.  Both go through the same compiled integrator.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import numpy as np

from hwm_sim.core.kernels import integrate
from hwm_sim.core.layout import (
    CAB_DISP,
    DAMPER,
    DAMPER_COMMAND,
    OMEGA_BODY,
    PASSIVE,
    POS,
    QUAT_XYZW,
    STATE_SIZE,
    VEL,
    WORK_DAMPERS,
    WORK_UNBALANCE,
)
from hwm_sim.core.model import Model
from hwm_sim.core.rotation import matrices_xyzw
from hwm_sim.core.samples import TruthSamples
from hwm_sim.core.spin_profile import SpinProfile


def drum_table(profile, t0: float, dt: float, n_steps: int) -> np.ndarray:
    """(4, 2 n + 1) drum angle, speed, acceleration and the time itself at t0, t0 + dt/2, ...,
    t0 + n dt: what :func:`~hwm_sim.core.integrator.integrate` reads at each RK4 stage."""
    t = t0 + 0.5 * dt * np.arange(2 * n_steps + 1)
    return np.vstack([*profile.sample(t), t])


class Simulator:
    """Steps a model under a spin profile in chunks, owning the time and the state."""
    def __init__(self, model: Model, profile: SpinProfile, step_s: float = 2e-4, output_rate_hz: float = 1000.0,
                 state: np.ndarray | None = None, t0: float = 0.0):
        every = 1.0 / (step_s * output_rate_hz)
        if abs(every - round(every)) > 1e-9 or round(every) < 1:
            raise ValueError(f"1/output_rate_hz ({1 / output_rate_hz} s) must be a whole number of steps of {step_s} s")
        self.model, self.profile = model.copy(), profile   # commands edit rows: own a copy
        self.dt, self.out_every = step_s, int(round(every))
        self.state = (model.rest_state if state is None else np.asarray(state, float)).copy()
        self.t = t0
        self._args = self.model.kernel_args()   # rows inside are the model's own: commands reach them

    @property
    def sample_period(self) -> float:
        """Time between two truth samples (s)."""
        return self.dt * self.out_every

    def set_damper_commands(self, commands: dict[str, float] | None) -> None:
        """Friction level (N) per damper name; ``None`` or a missing name = passive Tustin."""
        rows = self.model.rows
        for i in self.model.indices(DAMPER):
            level = None if commands is None else commands.get(self.model.element_names[i])
            rows[i, DAMPER_COMMAND] = PASSIVE if level is None else max(0.0, float(level))

    def reset(self, state: np.ndarray | None = None, t0: float = 0.0) -> None:
        """Back to ``state`` (default: the rest pose) at time ``t0``."""
        self.state = (self.model.rest_state if state is None else state).copy()
        self.t = t0

    def advance(self, n_samples: int) -> TruthSamples:
        """Integrate ``n_samples`` output periods; returns their samples (times after ``t``)."""
        m = self.model
        n_steps = n_samples * self.out_every
        drum = drum_table(self.profile, self.t, self.dt, n_steps)
        out_state = np.empty((n_samples, STATE_SIZE))
        out_force = np.empty((n_samples, len(m.kind), 3))
        out_accel = np.empty((n_samples, 6))
        self.state = integrate(self.state, self.dt, n_steps, self.out_every, drum, *self._args,
                               out_state, out_force, out_accel)
        idx = 2 * self.out_every * np.arange(1, n_samples + 1)
        t = self.t + self.dt * self.out_every * np.arange(1, n_samples + 1)
        self.t = float(self.t + n_steps * self.dt)
        return _truth(m, t, out_state, out_force, out_accel, drum[0, idx], drum[1, idx])

    def run(self, duration_s: float, progress: Callable[[float], None] | None = None,
            chunk_s: float = 1.0) -> TruthSamples:
        """Integrate ``duration_s`` in chunks of ``chunk_s`` and return all samples.

        Each chunk is copied into arrays of the whole run at once, so the run holds its samples
        and one chunk, not every chunk beside their join; a run in one chunk is that chunk."""
        n_total = int(round(duration_s / self.sample_period))
        per_chunk = max(1, int(round(chunk_s / self.sample_period)))
        out, done = None, 0
        while done < n_total or out is None:
            part = self.advance(min(per_chunk, n_total - done))
            if out is None and len(part) == n_total:
                out = part
            else:
                if out is None:
                    out = _empty_run(part, n_total)
                _put_rows(out, part, done)
            done += len(part)
            if progress and n_total:
                progress(done / n_total)
        return out


def simulate(model: Model, profile: SpinProfile, duration_s: float, step_s: float = 2e-4,
             output_rate_hz: float = 1000.0, progress=None) -> TruthSamples:
    """One whole run of ``model`` under ``profile``."""
    sim = Simulator(model, profile, step_s, output_rate_hz)
    return sim.run(duration_s, progress=progress, chunk_s=max(1.0, duration_s / 50))


def _truth(m: Model, t, state, force, accel, angle, speed) -> TruthSamples:
    quat_xyzw = state[:, QUAT_XYZW].copy()     # its own rows, as every field: the kernels take them
    R = matrices_xyzw(quat_xyzw)
    omega = np.einsum("nij,nj->ni", R, state[:, OMEGA_BODY])
    return TruthSamples(
        t=t, pos=state[:, POS].copy(), quat_xyzw=quat_xyzw, vel=state[:, VEL].copy(),
        omega=omega, acc=accel[:, :3].copy(), alpha=accel[:, 3:].copy(), element_names=list(m.element_names),
        element_force=force, element_cabinet_points=m.cab_pts.copy(), element_rest_force=m.rest_force.copy(),
        drum_angle=angle, drum_speed=speed,        # fancy-indexed by the caller: already its own
        work={"dampers": state[:, WORK_DAMPERS].copy(), "unbalance": state[:, WORK_UNBALANCE].copy()},
        cabinet_disp=state[:, CAB_DISP].copy(),
    )


# the fields of TruthSamples with a row per sample
_PER_SAMPLE = ("t", "pos", "quat_xyzw", "vel", "omega", "acc", "alpha", "element_force", "drum_angle", "drum_speed",
               "cabinet_disp")


def _empty_run(part: TruthSamples, n: int) -> TruthSamples:
    """Truth samples like ``part`` with ``n`` rows, not yet filled."""
    def empty(a):
        return None if a is None else np.empty((n, *a.shape[1:]), a.dtype)
    return replace(part, **{name: empty(getattr(part, name)) for name in _PER_SAMPLE},
                   work={k: empty(v) for k, v in part.work.items()})


def _put_rows(out: TruthSamples, part: TruthSamples, at: int) -> None:
    """``part``'s samples into rows ``at``... of ``out``."""
    rows = slice(at, at + len(part))
    for name in _PER_SAMPLE:
        if getattr(part, name) is not None:
            getattr(out, name)[rows] = getattr(part, name)
    for k, v in part.work.items():
        out.work[k][rows] = v


def concat(parts: list[TruthSamples]) -> TruthSamples:
    """Truth samples of consecutive chunks joined into one run."""
    first = parts[0]
    cat = lambda name: np.concatenate([getattr(p, name) for p in parts])  # noqa: E731
    return TruthSamples(
        t=cat("t"), pos=cat("pos"), quat_xyzw=cat("quat_xyzw"), vel=cat("vel"), omega=cat("omega"),
        acc=cat("acc"), alpha=cat("alpha"), element_names=first.element_names,
        element_force=cat("element_force"), element_cabinet_points=first.element_cabinet_points,
        element_rest_force=first.element_rest_force, drum_angle=cat("drum_angle"), drum_speed=cat("drum_speed"),
        work={k: np.concatenate([p.work[k] for p in parts]) for k in first.work},
        cabinet_disp=cat("cabinet_disp"),
    )
