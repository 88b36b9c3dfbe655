"""The effects library: null = nominal, each effect moves the features it should, plugins."""
from __future__ import annotations

import numpy as np
import pytest

from hwm_sim.apps.diagnosis import effects as effects_mod
from hwm_sim.apps.diagnosis.effects import (
    EffectError,
    build_variant,
    load_effects,
    variant_sensors,
    variant_transforms,
)
from hwm_sim.apps.diagnosis.effects.builtin import BUILTIN, Recalibration
from hwm_sim.apps.diagnosis.features import run_features, windows_for
from hwm_sim.apps.validation import ideal_sensors
from hwm_sim.core.config import load_config
from hwm_sim.core.model import build_model
from hwm_sim.core.sensors import RigSensorModel, run_info_for
from hwm_sim.core.simulator import Simulator
from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp, Programme

ISSUE_IDS = {"drum_gyroscopic", "door_gasket", "cabinet_compliance", "spring_nonlinearity", "damper_drift",
             "unbalance_error", "sensor_dynamics", "geometry_error", "mass_error", "damper_bushing"}
CFG = load_config().with_overrides({"unbalance": {"z_m": 0.1}})
PROFILE = Programme([{"ramp_to_rpm": 611, "duration_s": 2.0}, {"hold_rpm": 611, "duration_s": 2.5}])


def _features(parts, profile=PROFILE, duration_s=4.5):
    cfg = ideal_sensors(variant_sensors(CFG, parts))
    model = build_variant(cfg, parts)
    truth = Simulator(model, profile, cfg.simulation.step_s, 1000.0).run(duration_s, chunk_s=1e9)
    rig = RigSensorModel(cfg, truth.element_names, truth.element_rest_force, run_info_for(cfg, "t", 64.0), 1000.0,
                         transforms=variant_transforms(parts, 1000.0)).process(truth)
    return run_features(rig, windows_for(rig))


@pytest.fixture(scope="module")
def nominal():
    return _features([])


def _amp(f, channel, order=1):
    regime = next(k[0] for k in f if k[0].startswith("steady"))
    re = f[(regime, channel, f"order{order}_re")]
    im = f.get((regime, channel, f"order{order}_im"), 0.0)
    return abs(complex(re, im))


def _with(effect_id, **values):
    effect = load_effects()[effect_id]
    return [(effect, {**effect.null_params(), **values})]


def test_library_has_the_issue_effects_with_bounded_documented_params():
    lib = load_effects()
    assert ISSUE_IDS <= set(lib)
    for effect in lib.values():
        assert len(effect.meaning.split()) > 10
        for q in effect.params:
            assert q.lo <= q.null <= q.hi and q.lo < q.hi and q.typical > 0 and q.unit


@pytest.mark.parametrize("cls", (*BUILTIN, Recalibration))
def test_every_effect_at_its_null_is_the_nominal_model(cls):
    effect = cls()
    nominal = build_model(CFG)
    variant = build_variant(CFG, [(effect, effect.null_params())])
    for name in ("rows", "tub_pts", "cab_pts", "body", "inertia", "rest_force"):
        assert np.array_equal(getattr(nominal, name), getattr(variant, name)), name
    assert variant_transforms([(effect, effect.null_params())], 1000.0) == []


def test_unbalance_mr_scales_the_1x_displacement(nominal):
    f = _features(_with("unbalance_error", mr_scale=1.2))
    # well above the suspension modes the tub's 1x motion is mass-controlled: ~ m r / M
    assert _amp(f, "x") / _amp(nominal, "x") == pytest.approx(1.2, rel=0.05)


def test_a_migrating_unbalance_grows_the_1x_through_the_run_unlike_a_fixed_error():
    rate, spin_up = 0.04, ExponentialSpinUp(611 * RPM, CFG.drum.spinup_tau_s)
    nominal = _features([], spin_up, 12.0)
    steady = next(k[0] for k in nominal if k[0].startswith("steady"))
    band = next(k[0] for k in nominal if k[0].startswith("runup 350"))
    # the steady window runs from 0.5 s after the speed settles within 1 % (8.3 s) to 12 s:
    # there the migrating m*r has grown, on average, to what this fixed error states
    t_mid = (1.8 * np.log(100) + 0.5 + 12.0) / 2
    cases = {"fixed": _features(_with("unbalance_error", mr_scale=1 + rate * t_mid), spin_up, 12.0),
             "migrating": _features(_with("unbalance_error", mr_rate_per_s=rate), spin_up, 12.0)}

    def gain(f, regime, feature):
        z = [complex(g[(regime, "spring_left", f"{feature}_re")], g[(regime, "spring_left", f"{feature}_im")])
             for g in (f, nominal)]
        return abs(z[0]) / abs(z[1])
    at_speed = {k: gain(f, steady, "order1") for k, f in cases.items()}
    runup = {k: gain(f, band, "runup_1x") for k, f in cases.items()}
    assert at_speed["migrating"] == pytest.approx(at_speed["fixed"], rel=0.02)
    assert at_speed["fixed"] > 1.3
    # early in the run (350-450 rpm, ~2 s in) the migrating unbalance has moved a fifth as far
    # (the friction makes the response grow faster than the forcing, for both)
    assert runup["migrating"] - 1 < 0.5 * (runup["fixed"] - 1), (runup, at_speed)


def test_sensor_gain_and_lowpass_act_on_their_sensor_only(nominal):
    f = _features(_with("sensor_dynamics", lvdt_gain=1.1, loadcell_tau_s=0.005))
    assert _amp(f, "x") / _amp(nominal, "x") == pytest.approx(1.1, rel=1e-6)
    w = 611 * RPM
    expected = 1 / np.sqrt(1 + (w * 0.005) ** 2)
    assert _amp(f, "spring_right") / _amp(nominal, "spring_right") == pytest.approx(expected, rel=0.01)
    assert _amp(f, "accel1_x") == pytest.approx(_amp(nominal, "accel1_x"), rel=1e-9)


def _complex(f, channel):
    regime = next(k[0] for k in f if k[0].startswith("steady"))
    return f[(regime, channel, "order1_re")] + 1j * f[(regime, channel, "order1_im")]


def _recalibrated(**values):
    recal = Recalibration()
    return [(recal, {**recal.null_params(), **values})]


def test_the_recalibration_turns_an_accelerometer_and_the_lvdts_about_z(nominal):
    f = _features(_recalibrated(accel_1_tilt_z_rad=0.05, accel_2_gain=1.05))
    x, y = _complex(nominal, "accel1_x"), _complex(nominal, "accel1_y")
    assert _complex(f, "accel1_x") == pytest.approx(np.cos(0.05) * x - np.sin(0.05) * y, rel=1e-6)
    assert _complex(f, "accel1_y") == pytest.approx(np.sin(0.05) * x + np.cos(0.05) * y, rel=1e-6)
    assert _complex(f, "accel2_y") == pytest.approx(1.05 * _complex(nominal, "accel2_y"), rel=1e-6)
    assert _complex(f, "accel3_x") == pytest.approx(_complex(nominal, "accel3_x"), rel=1e-9)
    # the LVDT-x 1x is the phase reference of every feature, so only amplitudes are compared
    g = _features(_recalibrated(lvdt_tilt_rad=0.04))
    lx, ly = (np.hypot(_amp(nominal, c), 0) for c in ("x", "y"))
    assert _amp(g, "y") != pytest.approx(ly, rel=1e-3)
    assert _amp(g, "x") ** 2 + _amp(g, "y") ** 2 == pytest.approx(lx ** 2 + ly ** 2, rel=0.02)


def test_the_recalibration_moves_the_accelerometer_corner(nominal):
    shift = 1.0
    parts = _recalibrated(accel_highpass_shift_hz=shift)
    assert variant_sensors(CFG, parts).sensors.accel_highpass_hz == CFG.sensors.accel_highpass_hz + shift
    f = _features(parts)
    rate, fc = 1000.0, CFG.sensors.accel_highpass_hz
    z = np.exp(1j * 611 * RPM / rate)

    def highpass(corner):
        # the DAQ's first-order AC coupling y[n] = a (y[n-1] + x[n] - x[n-1]) at the 1x
        a = 1.0 / (1.0 + 2.0 * np.pi * corner / rate)
        return a * (1 - 1 / z) / (1 - a / z)

    # the higher corner leads in phase and passes a little less
    expected = highpass(fc + shift) / highpass(fc)
    turn = _complex(f, "accel3_y") / _complex(nominal, "accel3_y")
    assert np.angle(turn) == pytest.approx(np.angle(expected), rel=0.05)
    assert abs(turn) == pytest.approx(abs(expected), abs=1e-3)
    assert _amp(f, "spring_right") == pytest.approx(_amp(nominal, "spring_right"), rel=1e-9)


def test_the_docs_table_lists_every_effect_with_its_ranges():
    from pathlib import Path
    docs = (Path(__file__).resolve().parents[1] / "docs" / "diagnosis.md").read_text()
    rows = {line.split("|")[1].strip(" `"): line for line in docs.splitlines() if line.startswith("| `")}
    for effect in [*load_effects().values(), Recalibration()]:
        for p in effect.describe()["params"]:
            assert f"`{p['name']}` [{p['lo']:g}, {p['hi']:g}] ({p['null']:g}) {p['unit']}" in rows[effect.id], \
                (effect.id, p["name"])


def test_more_viscous_damping_raises_the_damper_force(nominal):
    f = _features(_with("damper_drift", viscous_shift_N_s_m=100.0))
    assert _amp(f, "damper_right_1") > 1.05 * _amp(nominal, "damper_right_1")


def test_drum_gyroscopic_raises_the_supercritical_tilt(nominal):
    f = _features(_with("drum_gyroscopic", polar_inertia_kgm2=0.4))
    # the off-plane unbalance whirls the tub's tilt forward and synchronously, far above the
    # tilt modes: the drum's angular momentum then acts as a negative inertia, the response
    # grows like I / (I - J) (I = 1.95 and 3.12 kg m^2 here), and the axial accelerations with it
    ratio = _amp(f, "accel1_z") / _amp(nominal, "accel1_z")
    assert 1.1 < ratio < 1.95 / (1.95 - 0.4)


def test_bushing_delays_friction_reversal_and_smooths_the_damper_force(nominal):
    f = _features(_with("damper_bushing", compliance_m_N=3e-5))
    assert _amp(f, "damper_right_1", 3) < 0.8 * _amp(nominal, "damper_right_1", 3)


@pytest.mark.parametrize("effect_id,values,channel", [
    ("spring_nonlinearity", {"cubic_N_m3": 8e5}, "spring_right"),
    ("cabinet_compliance", {"compliance_x_m_N": 1e-5}, "x"),
    ("geometry_error", {"spring_left_cabinet_dy_m": 0.03}, "spring_left"),
    ("mass_error", {"inertia_scale_y": 0.7}, "accel1_z"),
    ("door_gasket", {"stiffness_N_m": 2e4}, "y"),
])
def test_other_effects_move_their_channel(nominal, effect_id, values, channel):
    f = _features(_with(effect_id, **values))
    assert abs(_amp(f, channel) / _amp(nominal, channel) - 1) > 0.01


class _EntryPoint:
    def __init__(self, name, target):
        self.name, self.value, self._target = name, f"tests:{name}", target

    def load(self):
        return self._target


class _Plugin(effects_mod.Effect):
    id = "lab_special"
    meaning = "a lab's own effect"


def test_plugins_come_through_the_entry_point_group(monkeypatch):
    calls = []

    def fake(group):
        calls.append(group)
        return [_EntryPoint("lab_special", _Plugin)]

    monkeypatch.setattr(effects_mod, "entry_points", fake)
    lib = load_effects()
    assert calls == ["hwm_sim.effects"] and isinstance(lib["lab_special"], _Plugin)
    assert ISSUE_IDS <= set(lib)


def test_a_plugin_reusing_a_builtin_id_is_refused(monkeypatch):
    class Clash(_Plugin):
        id = "door_gasket"

    monkeypatch.setattr(effects_mod, "entry_points", lambda group: [_EntryPoint("clash", Clash)])
    with pytest.raises(EffectError, match="reuses the id 'door_gasket'"):
        load_effects()


def test_two_scanned_parameters_are_probed_on_a_full_grid(monkeypatch):
    """Two mount resonances: from the best of each alone, neither coordinate improves on its
    own, and only the grid finds the better probe."""
    from types import SimpleNamespace

    from hwm_sim.apps.diagnosis import fit as fit_mod

    effect = load_effects()["cabinet_compliance"]
    step = 2e-5 / 8
    # probe chi-square by grid index (x, y)
    table = {(2, 0): 50.0, (4, 4): 10.0}

    def chi(p):
        return table.get((round(p["compliance_x_m_N"] / step), round(p["compliance_y_m_N"] / step)), 100.0)
    monkeypatch.setattr(fit_mod, "simulate_features",
                        lambda replayer, runs, parts_list, workers: [{"chi": chi(p[0][1])} for p in parts_list])
    target = SimpleNamespace(runs=[], residual=lambda f: np.array([f["chi"]]))
    spec = fit_mod.Spec([effect], [effect.id], {effect.id: effect.null_params()})
    start = fit_mod.probe_start(None, target, spec, effect).start[effect.id]
    assert start == pytest.approx({"compliance_x_m_N": 4 * step, "compliance_y_m_N": 4 * step})


def test_a_scanned_parameter_is_probed_across_its_range(monkeypatch):
    """cabinet_compliance moves the mount resonance through the operating speeds: its fit
    starts from the best of probes over the whole range, not only null +- typical."""
    from hwm_sim.apps.diagnosis import fit as fit_mod

    effect = load_effects()["cabinet_compliance"]
    probed = []
    monkeypatch.setattr(fit_mod, "simulate_features",
                        lambda replayer, runs, parts_list, workers: [probed.append(dict(p[0][1])) or {}
                                                                     for p in parts_list])
    spec = fit_mod.Spec([effect], [effect.id], {effect.id: effect.null_params()})
    fit_mod.probe_start(None, fit_mod.Target([], {}, {}), spec, effect)
    for name in ("compliance_x_m_N", "compliance_y_m_N"):
        alone = sorted({p[name] for p in probed if p[name] > 0})
        np.testing.assert_allclose(alone, 2e-5 * np.arange(1, 9) / 8)
    # every pair of the null and the 8 values above it (0 is also the lower bound): a 9 x 9 grid
    assert probed[0] == effect.null_params() and len(probed) == 9 * 9
