"""One offline run from config to samples: model -> truth -> rig sensor model.

The ``hwm simulate`` command and the ROS tests' reference both call :func:`offline_run`,
so a recorded live run can be compared with it sample for sample.
"""
from __future__ import annotations

from dataclasses import dataclass

from hwm_sim.core.assembly import RunPlan, assemble_run
from hwm_sim.core.config import MachineConfig
from hwm_sim.core.errors import CoreError
from hwm_sim.core.layout import STATE_SIZE
from hwm_sim.core.model import Model
from hwm_sim.core.samples import RigSamples, TruthSamples
from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp, Programme, SpinProfile


@dataclass
class RunResult:
    """One offline run: its model, the truth samples, the rig's readings and run_info."""
    model: Model
    truth: TruthSamples
    rig: RigSamples
    run_info: dict


def profile_from_args(cfg: MachineConfig, speed_rpm: float | None = None, program: str | None = None) -> SpinProfile:
    """``--program FILE`` or ``--speed-rpm N`` (thesis eq. 2.28 spin-up), default from config."""
    if program is not None:
        return Programme.load(program)
    rpm = cfg.drum.speed_rpm if speed_rpm is None else speed_rpm
    return ExponentialSpinUp(rpm * RPM, cfg.drum.spinup_tau_s)


class RunSizeError(CoreError):
    """A run is too short to hold a sample or too long to fit in memory."""


def chunk_seconds(duration_s: float) -> float:
    """The simulator's chunk in an offline run: progress every 2 %, chunks of at least 0.5 s."""
    return max(0.5, duration_s / 50)


@dataclass(frozen=True)
class RunMemory:
    """What one offline run allocates (bytes), phase by phase, counted from the shapes of the
    float64 arrays the code allocates; what is loaded before the run (modules, compiled kernels)
    is not in it."""
    simulation: int   # Simulator.run: the run's truth samples and one chunk's
    sensors: int      # the DAQ model: truth, the rig readings and the noise drawn for them
    sink: int         # the truth and rig samples (and truth log times) held while the sink writes
                      # them, plus what the sink holds at once

    @property
    def peak(self) -> int:
        """The largest phase: what the run needs at once."""
        return max(self.simulation, self.sensors, self.sink)


def run_memory(cfg: MachineConfig, duration_s: float, sink_bytes: int = 0) -> RunMemory:
    """:class:`RunMemory` of an offline run of ``duration_s`` whose samples go to a sink that
    holds ``sink_bytes`` at once (the bag writer's window; 0 for none)."""
    n_out = duration_s * cfg.simulation.output_rate_hz
    n_daq = duration_s * cfg.sensors.daq_rate_hz
    n_el = len(cfg.springs.elements) + len(cfg.dampers.elements)
    n_accel = 3 * len(cfg.sensors.accel_points_m)
    # TruthSamples: t, pos, quat, vel, omega, acc, alpha, element forces, drum angle and speed,
    # the two work integrals, cabinet displacement
    truth = 1 + 3 + 4 + 3 + 3 + 3 + 3 + 3 * n_el + 2 + 2 + 3
    # a chunk of Simulator.advance: its truth, the integrator's state output and the drum table
    # (angle and speed at every half step)
    n_chunk = chunk_seconds(duration_s) * cfg.simulation.output_rate_hz
    chunk = truth + STATE_SIZE + 2 * 2 * round(1 / (cfg.simulation.step_s * cfg.simulation.output_rate_hz))
    rig = 1 + n_el + 2 + n_accel + 2            # stamp, loadcells, LVDT x y, accelerometers, drum
    noise = n_el + 2 + n_accel
    return RunMemory(simulation=int(8 * (n_out * truth + min(n_chunk, n_out) * chunk)),
                     sensors=int(8 * (n_out * truth + n_daq * (rig + noise))),
                     sink=int(8 * (n_out * (truth + 1) + n_daq * rig) + sink_bytes))


def available_memory_bytes() -> int | None:
    """MemAvailable of /proc/meminfo (Linux), else None (then no check is possible)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_run_size(cfg: MachineConfig, duration_s: float, flag: str = "--duration", sink_bytes: int = 0) -> None:
    """Refuse, before anything is allocated, a run with no output sample or one that needs more
    memory than is available now (:func:`run_memory`)."""
    period = 1.0 / min(cfg.simulation.output_rate_hz, cfg.sensors.daq_rate_hz)
    if not duration_s >= 2 * period:
        raise RunSizeError(f"{flag} {duration_s:g} s is shorter than two samples ({2 * period:g} s)")
    need, have = run_memory(cfg, duration_s, sink_bytes).peak, available_memory_bytes()
    if have is not None and need > have:
        raise RunSizeError(f"{flag} {duration_s:g} s needs {need / 2**30:.1f} GiB of memory for its samples, "
                           f"more than the {have / 2**30:.1f} GiB available; simulate a shorter run")


def offline_run(cfg: MachineConfig, profile: SpinProfile, duration_s: float, model: str | None = None,
                seed: int | None = None, run_id: str = "sim", progress=None, start_time_ns: int = 0,
                sink_bytes: int | None = None) -> RunResult:
    """The whole run at once: truth from the simulator, then the rig's readings of it.

    ``start_time_ns`` (ns since 1970) is the run's epoch: run_info states it and the rig's
    stamps (and a bag's truth stamps) count from it; 0 keeps stamps in sim time.  With
    ``sink_bytes`` (what the samples' sink holds at once) the run is refused
    (:class:`RunSizeError`) if it would not fit in the memory available once the model is
    assembled and its compiled kernels are loaded."""
    run = assemble_run(cfg, RunPlan(profile, profile.setpoint(duration_s), run_id=run_id, model=model, seed=seed,
                                    start_time_ns=start_time_ns))
    if sink_bytes is not None:
        # a run of no samples loads the compiled kernels (tens of MiB): after it, what is
        # available is what the run's arrays may use
        run.sensors.process(run.simulator.advance(0))
        check_run_size(cfg, duration_s, sink_bytes=sink_bytes)
    truth = run.simulator.run(duration_s, progress=progress, chunk_s=chunk_seconds(duration_s))
    return RunResult(run.model, truth, run.sensors.process(truth), run.run_info)
