"""The rig's DAQ: samples the truth at the DAQ rate and runs every sensor model on it.

One object serves the offline ``hwm simulate`` (one call on the whole run) and the
``sensor_bridge`` node (one call per received chunk); its random streams and filter states
carry over between calls, so chunked and whole-run processing give identical readings.
"""
from __future__ import annotations

import math

import numpy as np

from hwm_sim.core.config import MachineConfig
from hwm_sim.core.kernels import scan_chunk
from hwm_sim.core.layout import SP_SIZE
from hwm_sim.core.samples import RigSamples, TruthSamples


def run_info_for(cfg: MachineConfig, run_id: str, speed_setpoint_rad_s: float, notes: str = "",
                 **extra) -> dict:
    """The contract's run_info object for a simulated run (extra keys are allowed by it)."""
    info = {
        "schema": "hwm-rig/2",   # ../shared/INTERFACES.md version 2 (hwm_msgs_py.contract.SCHEMA)
        "machine": cfg.machine,
        "run_id": run_id,
        "layout": cfg.dampers.layout,
        "unbalance": {"mass_kg": cfg.unbalance.mass_kg, "radius_m": cfg.unbalance.radius_m,
                      "z_m": cfg.unbalance.z_m},
        "speed_setpoint_rad_s": float(speed_setpoint_rad_s),
        "daq_rate_hz": cfg.sensors.daq_rate_hz,
        "accelerometers": {str(i + 1): list(p) for i, p in enumerate(cfg.sensors.accel_points_m)},
        "notes": notes,
    }
    info.update(extra)
    return info


def sensor_params(cfg: MachineConfig) -> np.ndarray:
    """The parameter vector of :func:`~hwm_sim.core.sensors.scan_kernel.scan` for a config."""
    s = cfg.sensors
    sp = np.zeros(SP_SIZE)
    sp[:] = [s.loadcell_noise_N, s.loadcell_resolution_N, s.lvdt_noise_m, s.lvdt_resolution_m, s.accel_noise_m_s2,
             s.accel_resolution_m_s2, s.tach_angle_resolution_rad,
             1.0 / (1.0 + 2.0 * math.pi * s.accel_highpass_hz / s.daq_rate_hz), float(s.accel_highpass_hz > 0)]
    return sp


def _noise(rng: np.random.Generator, sigma: float, shape: tuple) -> np.ndarray:
    """Unit normal draws for a sensor of noise ``sigma``; zeros, drawn from nothing, when it has
    none (the diagnosis' ideal sensors): the kernel scales them by sigma either way."""
    return rng.standard_normal(shape) if sigma != 0.0 else np.zeros(shape)


class RigSensorModel:
    """The rig's DAQ: every sensor of every scan, noise streams and filter states kept between calls."""

    def __init__(self, cfg: MachineConfig, element_names: list[str], rest_force: np.ndarray, run_info: dict,
                 truth_rate_hz: float, seed: int | None = None, rest_pos: np.ndarray | None = None,
                 transforms: tuple = ()):
        """``transforms`` are callables RigSamples -> RigSamples applied in order to every chunk
        (a sensor's own dynamics, a delay, a miscalibration); they may keep state between
        chunks, as the built-in filters do, so that streaming still equals batch."""
        s = cfg.sensors
        ratio = truth_rate_hz / s.daq_rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"DAQ rate {s.daq_rate_hz} Hz must divide the truth rate {truth_rate_hz} Hz")
        self.cfg, self.names, self.run_info = s, list(element_names), run_info
        # the DAQ clock reads the run's epoch (run_info start_time_ns, if stated) plus sim time
        self.epoch_ns = int(run_info.get("start_time_ns", 0))
        self.loadcells = [n for n in element_names if n.startswith(("spring_", "damper_"))]
        self.lc_idx = np.array([element_names.index(n) for n in self.loadcells])
        self.rest_fx = np.asarray(rest_force)[self.lc_idx, 0]
        self.rest_pos = np.zeros(3) if rest_pos is None else np.asarray(rest_pos, float)
        self.decimate = int(round(ratio))
        self.points = np.array(s.accel_points_m)
        seed = s.seed if seed is None else seed
        self.gains = 1.0 + s.accel_gain_error * np.random.default_rng([seed, 1]).uniform(-1, 1, len(self.points))
        # one stream per sensor type, so chunked processing draws the same numbers as one call
        self.rng_loadcell, self.rng_lvdt, self.rng_accel = (np.random.default_rng([seed, 2, k]) for k in range(3))
        self.params = sensor_params(cfg)
        self.hp_zi = np.zeros((len(self.points), 3))    # the AC coupling's filter state
        self.hp_started = np.zeros(1)
        self._phase = 0            # truth samples seen, modulo decimation
        self.transforms = tuple(transforms)

    def process(self, truth: TruthSamples) -> RigSamples:
        """Readings of the DAQ scans that fall inside this chunk of truth samples."""
        first = (-self._phase - 1) % self.decimate
        pick = np.arange(first, len(truth), self.decimate)
        self._phase = (self._phase + len(truth)) % self.decimate
        n = len(pick)
        n_lc, n_pt = len(self.loadcells), len(self.points)
        s = self.cfg
        noise_lc = _noise(self.rng_loadcell, s.loadcell_noise_N, (n, n_lc))
        noise_lvdt = _noise(self.rng_lvdt, s.lvdt_noise_m, (n, 2))
        noise_acc = _noise(self.rng_accel, s.accel_noise_m_s2, (n, n_pt, 3))
        loadcell, lvdt, accel = np.empty((n, n_lc)), np.empty((n, 2)), np.empty((n, n_pt, 3))
        angle, speed = np.empty(n), np.empty(n)
        cab = np.zeros_like(truth.pos) if truth.cabinet_disp is None else truth.cabinet_disp
        scan_chunk(pick, truth.element_force, self.lc_idx, self.rest_fx, truth.pos, cab, self.rest_pos, truth.acc,
                   truth.alpha, truth.omega, truth.quat_xyzw, truth.drum_angle, truth.drum_speed, self.points,
                   self.gains, self.params, self.hp_zi, self.hp_started, noise_lc, noise_lvdt, noise_acc,
                   loadcell, lvdt, accel, angle, speed)
        rig = RigSamples(
            stamp_ns=self.epoch_ns + np.round(truth.t[pick] * 1e9).astype(np.int64),
            loadcell={name: loadcell[:, i] for i, name in enumerate(self.loadcells)},
            lvdt=lvdt, accel=accel, drum_angle=angle, drum_speed=speed,
            run_info=self.run_info,
        )
        for transform in self.transforms:
            rig = transform(rig)
        return rig
