"""Typed, validated configuration loaded from the YAML files in ``config/``.

Every value is checked where it is read; a bad one raises :class:`ConfigError` naming the
file and the dotted key, so a typo never turns into a traceback deep in the physics.
"""
from __future__ import annotations

import copy
import difflib
import math
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from hwm_sim.core.errors import CoreError
from hwm_sim.core.inputs import load_yaml

# a point or a per-axis value (x, y, z); parsed as a tuple of exactly three floats
Vector3 = tuple[float, ...]

DEFAULT_CONFIG_NAME = "lg_wd8990tds.yaml"
MODELS = ("6dof", "3dof", "2dof")
# the drum's speed range, shared by drum.speed_rpm, programme steps and --speed-rpm
SPEED_RPM_RANGE = (0.0, 3000.0)


class ConfigError(CoreError):
    """A configuration value is missing or invalid; the message names file and key."""


def config_dir() -> Path:
    """``config/`` of a source checkout, else ``<prefix>/share/hwm_sim/config`` of an install."""
    here = Path(__file__).resolve().parents[2] / "config"
    if here.is_dir():
        return here
    for prefix in [sys.prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)]:
        candidate = Path(prefix) / "share" / "hwm_sim" / "config"
        if prefix and candidate.is_dir():
            return candidate
    raise ConfigError("cannot find the hwm_sim config directory (neither a source checkout nor an install)")


def default_config_path() -> Path:
    """The packaged machine config, ``config/lg_wd8990tds.yaml``."""
    return config_dir() / DEFAULT_CONFIG_NAME


def unknown_keys_message(keys, known, what: str = "key") -> str | None:
    """``unknown key 'complient' (did you mean 'compliant'?)`` for the first of ``keys`` not in
    ``known``, or None; a typo in a key that has a default must never pass silently."""
    for key in keys:
        if key not in known:
            close = difflib.get_close_matches(str(key), [str(k) for k in known], n=1, cutoff=0.6)
            hint = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(map(str, known))}"
            return f"unknown {what} {key!r} ({hint})"
    return None


class _Reader:
    """Reads typed values out of a nested mapping, naming ``file: a.b.c`` on failure."""

    def __init__(self, data: Any, file: str, prefix: str = ""):
        if not isinstance(data, dict):
            raise ConfigError(f"{file}: {prefix or 'top level'} must be a mapping, got {type(data).__name__}")
        self.data, self.file, self.prefix = data, file, prefix

    def _key(self, key: str) -> str:
        return f"{self.prefix}.{key}" if self.prefix else key

    def fail(self, key: str, why: str) -> ConfigError:
        return ConfigError(f"{self.file}: {self._key(key)}: {why}")

    def only(self, *known: str) -> _Reader:
        """Refuse any key of this section that is not in ``known``, naming the nearest known one."""
        why = unknown_keys_message(self.data, known)
        if why:
            raise ConfigError(f"{self.file}: {self.prefix or 'top level'}: {why}")
        return self

    def raw(self, key: str) -> Any:
        if key not in self.data:
            raise self.fail(key, "missing")
        return self.data[key]

    def sub(self, key: str) -> _Reader:
        return _Reader(self.raw(key), self.file, self._key(key))

    def number(self, key: str, lo: float | None = None, hi: float | None = None,
               lo_open: bool = False, default: float | None = None) -> float:
        if default is not None and key not in self.data:
            return float(default)
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.fail(key, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.fail(key, f"must be finite, got {value!r}")
        if lo is not None and (value <= lo if lo_open else value < lo):
            raise self.fail(key, f"must be {'>' if lo_open else '>='} {lo}, got {value}")
        if hi is not None and value > hi:
            raise self.fail(key, f"must be <= {hi}, got {value}")
        return value

    def integer(self, key: str, lo: int | None = None, default: int | None = None) -> int:
        if default is not None and key not in self.data:
            return default
        value = self.raw(key)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(key, f"must be an integer, got {value!r}")
        if lo is not None and value < lo:
            raise self.fail(key, f"must be >= {lo}, got {value}")
        return value

    def choice(self, key: str, options: tuple[str, ...] | list[str], default: str | None = None) -> str:
        if default is not None and key not in self.data:
            return default
        value = self.raw(key)
        if value not in options:
            raise self.fail(key, f"must be one of {', '.join(map(str, options))}; got {value!r}")
        return value

    def vector(self, key: str, n: int, value: Any = None) -> tuple[float, ...]:
        value = self.raw(key) if value is None else value
        if not isinstance(value, (list, tuple)) or len(value) != n:
            raise self.fail(key, f"must be a list of {n} numbers, got {value!r}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
                raise self.fail(key, f"must be a list of {n} finite numbers, got {value!r}")
            out.append(float(v))
        return tuple(out)


@dataclass(frozen=True)
class BodyConfig:
    mass_kg: float
    inertia_kgm2: Vector3
    gravity_m_s2: float


@dataclass(frozen=True)
class ElementGeometry:
    """One spring or damper: contract name, cabinet point and body-fixed tub point (m)."""
    name: str
    cabinet_m: Vector3
    tub_m: Vector3


@dataclass(frozen=True)
class SpringConfig:
    stiffness_N_m: float
    cubic_N_m3: float
    geometry: str
    elements: tuple[ElementGeometry, ...]


@dataclass(frozen=True)
class TustinLaw:
    C0_N: float
    C1_N_s_m: float
    C2_N: float
    C3_m_s: float
    sign_regularisation_m_s: float
    low_speed: str              # "clamped" | "thesis"


@dataclass(frozen=True)
class DamperConfig:
    law: TustinLaw
    layout: str
    elements: tuple[ElementGeometry, ...]


@dataclass(frozen=True)
class UnbalanceConfig:
    mass_kg: float
    radius_m: float
    z_m: float
    # laundry migrating during a run: linear drifts from the stated values at t = 0
    mr_rate_per_s: float = 0.0
    z_rate_m_s: float = 0.0


@dataclass(frozen=True)
class DrumConfig:
    spinup_tau_s: float
    speed_rpm: float
    polar_inertia_kgm2: float


@dataclass(frozen=True)
class SimulationConfig:
    model: str
    step_s: float
    output_rate_hz: float
    duration_s: float


@dataclass(frozen=True)
class SensorConfig:
    daq_rate_hz: float
    seed: int
    loadcell_resolution_N: float
    loadcell_noise_N: float
    lvdt_resolution_m: float
    lvdt_noise_m: float
    accel_resolution_m_s2: float
    accel_noise_m_s2: float
    accel_gain_error: float
    accel_highpass_hz: float
    accel_points_m: tuple[Vector3, ...]
    tach_angle_resolution_rad: float


@dataclass(frozen=True)
class CabinetConfig:
    width_m: float
    height_m: float
    mass_kg: float
    floor_x_m: float
    friction: float
    compliant: bool
    mount_stiffness_N_m: Vector3
    mount_damping_N_s_m: Vector3


@dataclass(frozen=True)
class MachineConfig:
    machine: str
    body: BodyConfig
    springs: SpringConfig
    dampers: DamperConfig
    unbalance: UnbalanceConfig
    drum: DrumConfig
    simulation: SimulationConfig
    sensors: SensorConfig
    cabinet: CabinetConfig
    source: str = field(default="<memory>", compare=False)
    raw: dict = field(default_factory=dict, compare=False, repr=False)
    # configs derived by with_overrides, by the repr of their overrides: a diagnosis derives the
    # same variant of one config again and again (every replay of a candidate at a point), and
    # parsing is far slower than the lookup.  A config is never changed (frozen, and ``raw`` is
    # its own copy, written by nobody), so a derived one can be handed out twice.
    _derived: dict = field(default_factory=dict, init=False, compare=False, repr=False)

    def with_overrides(self, overrides: dict) -> MachineConfig:
        """A validated config with nested keys replaced, e.g. ``{"unbalance": {"mass_kg": 1.0}}``.

        The same overrides of the same config give the same (immutable) object."""
        # repr tells apart every value a config holds (1, 1.0, True, -0.0 and 0.0; every float exactly)
        key = repr(overrides)
        derived = self._derived.get(key)
        if derived is None:
            derived = parse_config(_merged(self.raw, overrides), f"{self.source} (with overrides)")
            if len(self._derived) >= DERIVED_MEMO:
                self._derived.clear()
            self._derived[key] = derived
        return derived


# derived configs remembered per config (a few kB each); a diagnosis repeats only the
# variants of its last few evaluation points, so a small memo catches nearly every repeat
DERIVED_MEMO = 32


def _merged(base: dict, over: dict) -> dict:
    """``base`` with ``over``'s nested keys replaced; a new dict along every overridden path, the
    rest shared with ``base`` (:func:`parse_config` copies the whole before keeping it)."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(base.get(key), dict):
            out[key] = _merged(base[key], value)
        else:
            out[key] = value
    return out


def _layouts(d: _Reader) -> dict[str, dict[str, tuple[float, ...]]]:
    """Every named layout's axial damper positions per side, all checked (not only the one used)."""
    layouts = d.sub("layouts")
    out: dict[str, dict[str, tuple[float, ...]]] = {}
    for name in layouts.data:
        spec = layouts.sub(name).only("right_z_m", "left_z_m")
        out[name] = {}
        for side in ("right", "left"):
            key = f"{side}_z_m"
            zs = spec.raw(key)
            if not isinstance(zs, list) or not zs:
                raise spec.fail(key, f"must be a non-empty list of axial positions, got {zs!r}")
            out[name][side] = spec.vector(key, len(zs))
    return out


def _layout_dampers(d: _Reader, layout: str | None) -> tuple[ElementGeometry, ...]:
    """The dampers of the named ``layout`` (None: custom dampers are used; the layouts are checked)."""
    layouts = _layouts(d)
    cab_x, cab_y = d.vector("right_cabinet_m", 2)
    tub_x, tub_y = d.vector("right_tub_m", 2)
    if layout is None:
        return ()
    if layout not in layouts:
        raise d.fail("layout", f"unknown layout {layout!r}; known: {', '.join(layouts)}")
    return tuple(ElementGeometry(f"damper_{side}_{i}", (cab_x, sign * cab_y, z), (tub_x, sign * tub_y, z))
                 for side, sign in (("right", 1.0), ("left", -1.0))
                 for i, z in enumerate(layouts[layout][side], start=1))


def _custom_dampers(d: _Reader, items: list) -> tuple[ElementGeometry, ...]:
    out = []
    for i, item in enumerate(items):
        r = _Reader(item, d.file, f"{d.prefix}.custom[{i}]").only("name", "cabinet_m", "tub_m")
        name = r.raw("name")
        if not isinstance(name, str) or not name.startswith(("damper_right_", "damper_left_")):
            raise r.fail("name", f"must be damper_right_<n> or damper_left_<n>, got {name!r}")
        out.append(ElementGeometry(name, r.vector("cabinet_m", 3), r.vector("tub_m", 3)))
    names = [e.name for e in out]
    if len(set(names)) != len(names):
        raise d.fail("custom", f"duplicate damper names in {names}")
    return tuple(out)


def _compliance(c: _Reader):
    compliant = c.data.get("compliant", False)
    if not isinstance(compliant, bool):
        raise c.fail("compliant", f"must be true or false, got {compliant!r}")
    # the mounts are checked whenever given, so a bad value never waits for the day it is used
    mounts = {key: c.vector(key, 3) for key in ("mount_stiffness_N_m", "mount_damping_N_s_m")
              if compliant or key in c.data}
    k, d = mounts.get("mount_stiffness_N_m", (1.0,)), mounts.get("mount_damping_N_s_m", (0.0,))
    if min(k) <= 0 or min(d) < 0:
        raise c.fail("mount_stiffness_N_m", f"stiffness must be > 0 and damping >= 0, got {k}, {d}")
    if not compliant:
        return False, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
    if c.number("mass_kg", 0, lo_open=True) <= 0:
        raise c.fail("mass_kg", "a compliant cabinet needs a mass > 0")
    return True, k, d


def semi_active_levels(data: Any, source: str) -> tuple[float, float, float]:
    """``semi_active``: the off and saturated levels (N) and the lag (s) of a commandable damper."""
    r = _Reader(data, source, "semi_active").only("min_level_N", "max_level_N", "time_constant_s")
    lo = r.number("min_level_N", 0)
    hi = r.number("max_level_N", 0, lo_open=True)
    if hi < lo:
        raise r.fail("max_level_N", f"must be >= min_level_N ({lo}), got {hi}")
    return lo, hi, r.number("time_constant_s", 0)


def parse_config(data: Any, source: str) -> MachineConfig:
    r = _Reader(data, source).only("machine", "body", "springs", "dampers", "unbalance", "drum", "simulation",
                                   "sensors", "cabinet", "semi_active")
    if "semi_active" in r.data:         # checked here too, not only when a controller needs it
        semi_active_levels(r.data["semi_active"], source)
    b = r.sub("body").only("mass_kg", "inertia_kgm2", "gravity_m_s2")
    body = BodyConfig(b.number("mass_kg", 0, lo_open=True),
                      b.vector("inertia_kgm2", 3), b.number("gravity_m_s2", 0))
    if min(body.inertia_kgm2) <= 0:
        raise b.fail("inertia_kgm2", f"principal inertias must be > 0, got {body.inertia_kgm2}")

    s = r.sub("springs").only("stiffness_N_m", "cubic_N_m3", "geometry", "right", "left")
    geometry = s.choice("geometry", ("symmetric", "printed"))
    right = s.sub("right").only("cabinet_m", "tub_m")
    left = s.sub("left").only("cabinet_m", "cabinet_printed_m", "tub_m")
    # both readings of Table 2.5 are checked when given, whichever one the geometry picks
    readings = {key: left.vector(key, 3) for key in ("cabinet_m", "cabinet_printed_m") if key in left.data}
    chosen = "cabinet_printed_m" if geometry == "printed" else "cabinet_m"
    left_cab = readings[chosen] if chosen in readings else left.vector(chosen, 3)
    springs = SpringConfig(
        s.number("stiffness_N_m", 0, lo_open=True), s.number("cubic_N_m3", default=0.0), geometry,
        (ElementGeometry("spring_right", right.vector("cabinet_m", 3), right.vector("tub_m", 3)),
         ElementGeometry("spring_left", left_cab, left.vector("tub_m", 3))))

    d = r.sub("dampers").only("law", "right_cabinet_m", "right_tub_m", "layouts", "layout", "custom")
    lw = d.sub("law").only("C0_N", "C1_N_s_m", "C2_N", "C3_m_s", "sign_regularisation_m_s", "low_speed")
    law = TustinLaw(lw.number("C0_N"), lw.number("C1_N_s_m"), lw.number("C2_N"),
                    lw.number("C3_m_s", 0, lo_open=True), lw.number("sign_regularisation_m_s", 0, lo_open=True),
                    lw.choice("low_speed", ("clamped", "thesis")))
    custom = d.data.get("custom") or []
    if not isinstance(custom, list):
        raise d.fail("custom", f"must be a list, got {custom!r}")
    layout = "custom" if custom else d.raw("layout")
    if not isinstance(layout, str):
        raise d.fail("layout", f"must be a layout name, got {layout!r}")
    named = _layout_dampers(d, None if custom else layout)
    elements = _custom_dampers(d, custom) if custom else named
    dampers = DamperConfig(law, layout, elements)

    u = r.sub("unbalance").only("mass_kg", "radius_m", "z_m", "mr_rate_per_s", "z_rate_m_s")
    unbalance = UnbalanceConfig(u.number("mass_kg", 0), u.number("radius_m", 0), u.number("z_m"),
                                u.number("mr_rate_per_s", -1.0, 1.0, default=0.0),
                                u.number("z_rate_m_s", -0.1, 0.1, default=0.0))

    dr = r.sub("drum").only("spinup_tau_s", "speed_rpm", "polar_inertia_kgm2")
    drum = DrumConfig(dr.number("spinup_tau_s", 0, lo_open=True), dr.number("speed_rpm", *SPEED_RPM_RANGE),
                      dr.number("polar_inertia_kgm2", 0, default=0.0))

    sm = r.sub("simulation").only("model", "step_s", "output_rate_hz", "duration_s")
    simulation = SimulationConfig(sm.choice("model", MODELS), sm.number("step_s", 0, 0.01, lo_open=True),
                                  sm.number("output_rate_hz", 0, lo_open=True),
                                  sm.number("duration_s", 0, lo_open=True))
    if abs(round(1.0 / (simulation.step_s * simulation.output_rate_hz)) * simulation.step_s
           * simulation.output_rate_hz - 1.0) > 1e-9:
        raise sm.fail("output_rate_hz", f"1/output_rate_hz must be a whole number of steps of {simulation.step_s} s")

    se = r.sub("sensors").only("daq_rate_hz", "seed", "loadcell", "lvdt", "accelerometer", "tachometer")
    lc, lv = se.sub("loadcell").only("resolution_N", "noise_N"), se.sub("lvdt").only("resolution_m", "noise_m")
    ac = se.sub("accelerometer").only("resolution_m_s2", "noise_m_s2", "gain_error", "highpass_hz", "points_m")
    ta = se.sub("tachometer").only("angle_resolution_rad")
    pts = ac.sub("points_m")
    if sorted(pts.data) != ["1", "2", "3", "4"]:
        raise pts.fail("", f"must name accelerometers '1'..'4', got {sorted(pts.data)}")
    sensors = SensorConfig(
        se.number("daq_rate_hz", 0, lo_open=True), se.integer("seed", 0),
        lc.number("resolution_N", 0), lc.number("noise_N", 0),
        lv.number("resolution_m", 0), lv.number("noise_m", 0),
        ac.number("resolution_m_s2", 0), ac.number("noise_m_s2", 0), ac.number("gain_error", 0, 0.5),
        ac.number("highpass_hz", 0), tuple(pts.vector(k, 3) for k in ("1", "2", "3", "4")),
        ta.number("angle_resolution_rad", 0))
    ratio = simulation.output_rate_hz / sensors.daq_rate_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise se.fail("daq_rate_hz", f"must divide simulation.output_rate_hz ({simulation.output_rate_hz})")

    c = r.sub("cabinet").only("width_m", "height_m", "mass_kg", "floor_x_m", "friction", "compliant",
                              "mount_stiffness_N_m", "mount_damping_N_s_m")
    cabinet = CabinetConfig(c.number("width_m", 0, lo_open=True), c.number("height_m", 0, lo_open=True),
                            c.number("mass_kg", 0), c.number("floor_x_m", 0, lo_open=True),
                            c.number("friction", 0, 2, lo_open=True), *_compliance(c))

    machine = r.raw("machine")
    return MachineConfig(str(machine), body, springs, dampers, unbalance, drum, simulation, sensors, cabinet,
                         source=source, raw=copy.deepcopy(data))


def load_config(path: str | os.PathLike | None = None) -> MachineConfig:
    """Load and validate a machine config (default: ``config/lg_wd8990tds.yaml``)."""
    path = Path(path) if path is not None else default_config_path()
    return parse_config(load_yaml(path, "config", ConfigError), str(path))
