"""The controller interface every ``hwm_sim.controllers`` plugin implements.

A controller sees only what a real rig measures: :class:`~hwm_sim.core.samples.RigSamples`
chunks (loadcells, LVDT, accelerometers, drum angle and speed, run_info), never the
simulator's truth.  It answers with a friction level in N per damper name; a damper it
leaves out, or ``None`` for all, runs as the stock passive Tustin damper.

To add one, subclass :class:`Controller`, list its tunables in ``PARAMS`` and register it::

    # in the lab package's setup.py
    entry_points={"hwm_sim.controllers": ["my_law = my_lab.control:MyLaw"]}

``control_node`` then accepts ``controller:=my_law`` and exposes each ``PARAMS`` entry as the
ROS parameter ``<name>.<key>`` (e.g. ``skyhook_onoff.on_level_N``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import ClassVar

import numpy as np

from hwm_sim.core.control.law_kernel import LAW_PASSIVE, MAT_COLS, STATE_SIZE, run_law
from hwm_sim.core.errors import CoreError
from hwm_sim.core.samples import RigSamples

GROUP = "hwm_sim.controllers"


class ControllerError(CoreError):
    """An unknown controller, a plugin that is no Controller, or a bad parameter value."""


@dataclass(frozen=True)
class Param:
    """One tunable of a controller: float default, meaning, and the closed range it accepts."""
    default: float
    description: str
    lo: float = -math.inf
    hi: float = math.inf

    def check(self, key: str, value: float) -> float:
        value = float(value)
        if not math.isfinite(value) or not self.lo <= value <= self.hi:
            raise ControllerError(f"{key} must be a finite number in [{self.lo}, {self.hi}], got {value!r}")
        return value


class Controller:
    """Base class of damper controllers.

    ``dampers`` are the damper names of the run (from its loadcells); ``params`` holds a
    value for every ``PARAMS`` key.  :meth:`update` is called with consecutive chunks of
    DAQ scans (any length >= 1, stamps increasing); its answer holds until the next call.
    """

    PARAMS: ClassVar[dict[str, Param]] = {}

    def __init__(self, dampers: list[str], run_info: dict, params: dict[str, float] | None = None):
        self.dampers = list(dampers)
        self.run_info = run_info
        self.params = {key: p.default for key, p in self.PARAMS.items()}
        for key, value in (params or {}).items():
            self.set_param(key, value)

    def set_param(self, key: str, value: float) -> None:
        if key not in self.PARAMS:
            known = ", ".join(self.PARAMS) or "none"
            raise ControllerError(f"{type(self).__name__} has no parameter {key!r} (known: {known})")
        self.params[key] = self.PARAMS[key].check(key, value)

    def reset(self) -> None:
        """Forget filter states (the simulation was reset or the controller swapped in)."""

    def update(self, rig: RigSamples) -> dict[str, float] | None:
        raise NotImplementedError

    def estimates(self) -> dict[str, float]:
        """What the controller has estimated about the machine so far, by name (e.g. the
        unbalance); control_node publishes it.  Empty for a law that estimates nothing."""
        return {}


class CompiledController(Controller):
    """A controller whose law is one of the compiled built-ins (:mod:`.law_kernel`).

    The closed loop runs such a controller inside its compiled loop (50x real time and more);
    ``control_node`` calls :meth:`update`, which runs the same compiled law on each chunk.
    Subclasses set ``LAW`` and give :meth:`kernel_vector` (the law's parameters in its order)
    and, if the law uses damper geometry, :meth:`kernel_matrix`.
    """

    LAW: ClassVar[int]

    def __init__(self, dampers: list[str], run_info: dict, params: dict[str, float] | None = None):
        super().__init__(dampers, run_info, params)
        self.reset()
        self._build()

    def set_param(self, key: str, value: float) -> None:
        super().set_param(key, value)
        if hasattr(self, "_vector"):     # not during __init__: the subclass may not be ready
            self._build()

    def _build(self) -> None:
        self._vector, self._matrix = self.kernel_vector(), self.kernel_matrix()

    def reset(self) -> None:
        self.state = np.zeros(STATE_SIZE)

    def kernel_vector(self) -> np.ndarray:
        """The law's parameter vector ``p`` (default: PARAMS values in their declared order)."""
        return np.array([self.params[key] for key in self.PARAMS], float)

    def kernel_matrix(self) -> np.ndarray:
        """One row per damper of ``mat`` (see :mod:`.law_kernel`); zeros if the law needs none."""
        return np.zeros((len(self.dampers), MAT_COLS))

    def kernel(self) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
        """(law, p, mat, state) for :func:`~hwm_sim.core.control.law_kernel.run_law`; the state is live."""
        return self.LAW, self._vector, self._matrix, self.state

    def update(self, rig: RigSamples) -> dict[str, float] | None:
        law, p, mat, state = self.kernel()
        out = np.empty(len(self.dampers))
        run_law(law, p, mat, state, np.ascontiguousarray(rig.stamp_ns, np.int64), np.ascontiguousarray(rig.lvdt, float),
                np.ascontiguousarray(rig.accel, float), np.ascontiguousarray(rig.drum_angle, float),
                np.ascontiguousarray(rig.drum_speed, float), 0, len(rig), out)
        if np.isnan(out).all():
            return None
        return {name: float(v) for name, v in zip(self.dampers, out) if not math.isnan(v)}


def load_compiled_laws() -> None:
    """Load (or, on a fresh install, compile) the built-in laws' kernel now: a node that met it
    first in a live run would hold its dampers for the seconds numba takes, and a node stopped
    then never stores the compiled code, so every run would pay it again."""
    run_law(LAW_PASSIVE, np.zeros(0), np.zeros((0, MAT_COLS)), np.zeros(STATE_SIZE), np.zeros(0, np.int64),
            np.zeros((0, 2)), np.zeros((0, 4, 3)), np.zeros(0), np.zeros(0), 0, 0, np.empty(0))


def available_controllers() -> dict[str, EntryPoint]:
    """Installed controller entry points by name."""
    return {ep.name: ep for ep in entry_points(group=GROUP)}


def load_controller(name: str) -> type[Controller]:
    eps = available_controllers()
    if name not in eps:
        raise ControllerError(f"no controller {name!r} in entry-point group {GROUP!r}; "
                              f"installed: {', '.join(sorted(eps)) or 'none'}")
    cls = eps[name].load()
    if not (isinstance(cls, type) and issubclass(cls, Controller)):
        raise ControllerError(f"controller {name!r} ({eps[name].value}) is not a "
                              "hwm_sim.core.control.Controller subclass")
    return cls
