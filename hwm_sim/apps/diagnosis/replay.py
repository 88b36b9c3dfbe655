"""Replaying rig runs in simulation under their own conditions, through the same sensor model.

Each run is simulated from rest with its own speed profile (a bag's tachometer trace as
:class:`~hwm_sim.core.spin_profile.MeasuredSpeed`), its
stated unbalance and layout, sampled at its DAQ rate, and read by the rig sensor model with
noise, quantisation and gain error off (those belong to the data, not to the model); the
sensor effects' transforms come last.  Truth is cached by the model-changing parameter
values, so sensor-only parameters and repeated points cost no new simulation.
"""
from __future__ import annotations

import threading
from collections import OrderedDict
from dataclasses import dataclass, field

import numpy as np

from hwm_sim.apps.diagnosis.dataset import Run
from hwm_sim.apps.diagnosis.effects import build_variant, variant_sensors, variant_transforms
from hwm_sim.core.assembly import RunPlan, assemble_run
from hwm_sim.core.model import Model
from hwm_sim.core.newton import NoConvergence
from hwm_sim.core.samples import RigSamples, TruthSamples
from hwm_sim.core.sensors import ideal_sensors

CACHE_RUNS = 48
# readings before the effects' transforms (a few MB each)
CACHE_READINGS = 16


def model_key(parts) -> tuple:
    return tuple((e.id, tuple(p[q.name] for q in e.params if not q.sensor)) for e, p in parts)


def sensor_key(cfg, parts) -> str:
    """What the variant changes in the sensor chain's config (empty for most variants)."""
    return repr([e.sensor_overrides(cfg, p) for e, p in parts])


@dataclass
class _Pending:
    """A simulation under way in one thread, that others asking for the same variant wait for."""
    done: threading.Event = field(default_factory=threading.Event)
    result: tuple | None = None
    error: BaseException | None = None


class Replayer:
    def __init__(self, model_name: str | None = None):
        self.model_name = model_name
        self._cache: OrderedDict = OrderedDict()
        self._lock = threading.Lock()
        self._raw: OrderedDict = OrderedDict()
        self._pending: dict = {}
        self.simulations = 0

    def __getstate__(self):
        # shipped to a remote worker (Dask): the cache and the lock stay here
        return {"model_name": self.model_name}

    def __setstate__(self, state):
        self.__init__(state["model_name"])

    def plan(self, run: Run, model) -> RunPlan:
        """The replay plan of ``run`` with ``model``."""
        return RunPlan(run.profile, run_id=run.run_id, model=model, rate_hz=run.rate_hz, run_info=run.run_info)

    def simulated(self, run: Run, parts) -> tuple[Model, TruthSamples]:
        """The variant's model and its truth over the run (cached)."""
        return self._simulated(run, parts)[:2]

    def _simulated(self, run: Run, parts) -> tuple[Model, TruthSamples, bool]:
        """:meth:`simulated` and whether the truth stayed finite (checked once per simulation, not
        at every evaluation of its readings).  A variant another thread is simulating is waited
        for, not simulated twice."""
        key = (run.run_id, model_key(parts))
        with self._lock:
            if key in self._cache:
                self._cache.move_to_end(key)
                return self._cache[key]
            pending = self._pending.get(key)
            owner = pending is None
            if pending is None:
                self._pending[key] = pending = _Pending()
        if not owner:
            pending.done.wait()
            if pending.error is not None:
                raise pending.error
            assert pending.result is not None
            return pending.result
        try:
            pending.result = self._simulate(run, parts)
        except BaseException as exc:
            pending.error = exc
            raise
        finally:
            with self._lock:
                del self._pending[key]
                if pending.result is not None:
                    self.simulations += 1
                    self._cache[key] = pending.result
                    while len(self._cache) > CACHE_RUNS:
                        self._cache.popitem(last=False)
            pending.done.set()
        return pending.result

    def _simulate(self, run: Run, parts) -> tuple[Model, TruthSamples, bool]:
        plan = self.plan(run, build_variant(run.cfg, parts, self.model_name))
        assembled = assemble_run(run.cfg, plan)
        truth = assembled.simulator.run(run.duration_s, chunk_s=1e9)
        finite = bool(np.all(np.isfinite(truth.pos)) and np.all(np.isfinite(truth.element_force)))
        return assembled.model, truth, finite

    def truth(self, run: Run, parts) -> TruthSamples:
        return self.simulated(run, parts)[1]

    def rig(self, run: Run, parts) -> RigSamples:
        """The variant's readings: the sensor chain's scans of its truth (cached: a fit's
        sensor-only parameters change only the transforms), then the effects' transforms."""
        model, truth = self.simulated(run, parts)
        key = (run.run_id, model_key(parts), sensor_key(run.cfg, parts))
        with self._lock:
            raw = self._raw.get(key)
            if raw is not None:
                self._raw.move_to_end(key)
        if raw is None:
            ideal = ideal_sensors(variant_sensors(run.cfg, parts))
            raw = assemble_run(ideal, self.plan(run, model)).sensors.process(truth)
            with self._lock:
                self._raw[key] = raw
                while len(self._raw) > CACHE_READINGS:
                    self._raw.popitem(last=False)
        for transform in variant_transforms(parts, run.rate_hz):
            raw = transform(raw)
        return raw

    def features(self, run: Run, parts) -> dict:
        """Features of the replay; none when the variant's simulation diverged (a parameter
        beyond what the fixed step can integrate) or its model has no rest pose, which a fit
        then sees as a large gap."""
        try:
            finite = self._simulated(run, parts)[2]
        except NoConvergence:
            # a variant with no rest pose (a probe at the end of a parameter's range) is as far
            # from the rig as one that diverges, not a reason to stop the diagnosis
            return {}
        if not finite:
            return {}
        return run.features_of(self.rig(run, parts))
