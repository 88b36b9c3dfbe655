"""Candidate unmodelled effects: parametrised extensions of the nominal model.

An effect has an ``id``, a documented physical ``meaning``, parameters with physical bounds
and a null value (at the null the effect is absent and the model is the nominal one), and
up to three hooks, applied in this order when a variant is built:

* :meth:`Effect.config_overrides` - changes to the validated config (re-solves free lengths
  and the rest pose through :func:`hwm_sim.core.model.build_model`);
* :meth:`Effect.edit_model` - edits of a built :class:`~hwm_sim.core.model.Model` copy (points,
  rows, inertia, body); the variant is re-settled afterwards;
* :meth:`Effect.sensor_overrides` - changes to the ``sensors`` section of the config that the
  sensor chain reads (an accelerometer's AC-coupling corner): the replay rebuilds only the
  sensor chain, not the simulation;
* :meth:`Effect.sensor_transforms` - RigSamples -> RigSamples callables for the sensor chain
  (no re-simulation is needed when only these change).

Third-party effects plug in through the entry-point group ``hwm_sim.effects`` (each entry
names an :class:`Effect` subclass); :func:`load_effects` returns the built-ins and those.
"""
from __future__ import annotations

from dataclasses import dataclass
from importlib.metadata import entry_points

import numpy as np

from hwm_sim.apps.errors import AppError
from hwm_sim.core.config import MachineConfig
from hwm_sim.core.model import Model, build_model

ENTRY_POINT_GROUP = "hwm_sim.effects"


@dataclass(frozen=True)
class Param:
    name: str
    lo: float
    hi: float
    null: float
    unit: str
    # size of a strong but plausible deviation from the null, for the gap benchmark's draws
    typical: float
    meaning: str = ""
    # finite-difference step; default 1e-3 of the range
    step: float | None = None
    # acts on the sensor chain only: changing it needs no new simulation
    sensor: bool = False
    # probe starts spread evenly over the range on each side of the null (0 = only null +-
    # typical): for a parameter whose response is far from monotonic, e.g. one that moves a
    # resonance through the operating speeds
    scan: int = 0

    def fd_step(self) -> float:
        return self.step if self.step is not None else 1e-3 * (self.hi - self.lo)


class Effect:
    id: str = ""
    meaning: str = ""
    params: tuple[Param, ...] = ()
    # sensor parameters that :meth:`calibrated_overrides` does carry into a config
    expressed_sensor_params: tuple[str, ...] = ()

    def null_params(self) -> dict[str, float]:
        return {p.name: p.null for p in self.params}

    def config_overrides(self, cfg: MachineConfig, p: dict[str, float]) -> dict:
        return {}

    def edit_model(self, model: Model, p: dict[str, float]) -> Model | None:
        """A changed copy of ``model``, or None when this effect leaves the model alone."""
        return None

    def sensor_overrides(self, cfg: MachineConfig, p: dict[str, float]) -> dict:
        """Overrides of the config's ``sensors`` section (only ``sensor`` parameters may drive them)."""
        return {}

    def sensor_transforms(self, p: dict[str, float], rate_hz: float) -> list:
        return []

    def calibrated_overrides(self, cfg: MachineConfig, p: dict[str, float]) -> dict | None:
        """Config overrides that build this effect from a plain config (``calibrated.yaml``), or
        None when the config cannot express it.  An effect with config overrides only is its own
        expression; one that edits the model or the sensor chain must say how (or stay None)."""
        cls = type(self)
        if cls.edit_model is Effect.edit_model and cls.sensor_transforms is Effect.sensor_transforms:
            return self.config_overrides(cfg, p)
        return None

    def describe(self) -> dict:
        return {"id": self.id, "meaning": " ".join(self.meaning.split()),
                "params": [{"name": p.name, "lo": p.lo, "hi": p.hi, "null": p.null, "unit": p.unit,
                            "meaning": p.meaning} for p in self.params]}


class EffectError(AppError):
    """An effect plugin is broken or two plugins claim one id."""


def load_effects() -> dict[str, Effect]:
    """Built-in effects plus those of the ``hwm_sim.effects`` entry-point group, by id."""
    from hwm_sim.apps.diagnosis.effects.builtin import BUILTIN

    effects = {cls.id: cls() for cls in BUILTIN}
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            cls = ep.load()
            effect = cls()
        except Exception as exc:  # a broken plugin must not take the diagnosis down silently
            raise EffectError(f"effect plugin {ep.name!r} ({ep.value}) cannot be loaded: {exc}") from exc
        if not isinstance(effect, Effect) or not effect.id:
            raise EffectError(f"effect plugin {ep.name!r} ({ep.value}) is not an Effect with an id")
        known = effects.get(effect.id)
        if known is not None and type(known) is not type(effect):
            raise EffectError(f"effect plugin {ep.name!r} ({ep.value}) reuses the id {effect.id!r}")
        effects.setdefault(effect.id, effect)
    return effects


def build_variant(cfg: MachineConfig, parts, model_name: str | None = None) -> Model:
    """The model of ``cfg`` with every (effect, params) of ``parts`` applied, settled at rest."""
    for effect, p in parts:
        over = effect.config_overrides(cfg, p)
        if over:
            cfg = cfg.with_overrides(over)
    model = build_model(cfg, model_name)
    edited = False
    for effect, p in parts:
        changed = effect.edit_model(model, p)
        if changed is not None:
            model, edited = changed, True
    return model.settle() if edited else model


def small_rotation(angles) -> np.ndarray:
    """Rotation matrix of the rotation vector ``angles`` (rad; Rodrigues): a sensor's mounting
    orientation."""
    angles = np.asarray(angles, float)
    theta = float(np.linalg.norm(angles))
    if theta == 0.0:
        return np.eye(3)
    k = angles / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def variant_sensors(cfg: MachineConfig, parts) -> MachineConfig:
    """``cfg`` with every part's :meth:`Effect.sensor_overrides` applied (the sensor chain's config)."""
    for effect, p in parts:
        over = effect.sensor_overrides(cfg, p)
        if over:
            cfg = cfg.with_overrides(over)
    return cfg


def variant_transforms(parts, rate_hz: float) -> list:
    return [t for effect, p in parts for t in effect.sensor_transforms(p, rate_hz)]


__all__ = [
    "ENTRY_POINT_GROUP",
    "Effect",
    "EffectError",
    "Param",
    "build_variant",
    "load_effects",
    "small_rotation",
    "variant_sensors",
    "variant_transforms",
]
