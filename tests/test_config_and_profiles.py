"""Config validation, speed programmes, sensor model, steady-state statistics."""
import math

import numpy as np
import pytest

from hwm_sim.core.config import DERIVED_MEMO, ConfigError, default_config_path, load_config
from hwm_sim.core.model import build_model
from hwm_sim.core.samples import RigSamples
from hwm_sim.core.sensors import RigSensorModel, run_info_for
from hwm_sim.core.simulator import Simulator
from hwm_sim.core.spin_profile import RPM, ExponentialSpinUp, MeasuredSpeed, Programme, ProgrammeError
from hwm_sim.core.steady_state import revolution_amplitude, steady_state

BASE = default_config_path().read_text()


def _write(tmp_path, text):
    p = tmp_path / "machine.yaml"
    p.write_text(text)
    return p


def test_default_config_loads_with_the_stock_layout():
    cfg = load_config()
    assert [e.name for e in cfg.dampers.elements] == ["damper_right_1", "damper_left_1", "damper_left_2"]
    assert cfg.dampers.elements[1].cabinet_m == (0.402, -0.278, 0.1)
    assert cfg.springs.elements[1].cabinet_m == (-0.328, -0.284, 0.0)


@pytest.mark.parametrize("layout,n", [("R1L1", 2), ("R2L2", 4), ("R2L3", 5), ("R3L3", 6)])
def test_layouts(layout, n):
    cfg = load_config().with_overrides({"dampers": {"layout": layout}})
    assert len(cfg.dampers.elements) == n
    assert len(build_model(cfg).element_names) == n + 2


def test_a_derived_config_is_remembered_by_its_exact_overrides():
    cfg = load_config()
    over = {"unbalance": {"mass_kg": 1.0, "z_m": 0.0}}
    derived = cfg.with_overrides(over)
    assert cfg.with_overrides({"unbalance": {"mass_kg": 1.0, "z_m": 0.0}}) is derived
    assert derived.unbalance.mass_kg == 1.0
    assert cfg.unbalance.mass_kg == 0.62 and cfg.raw["unbalance"]["mass_kg"] == 0.62     # the parent is untouched
    # values that compare equal are told apart (-0.0 builds another config than 0.0)
    minus_zero = cfg.with_overrides({"unbalance": {"mass_kg": 1.0, "z_m": -0.0}})
    assert minus_zero is not derived and math.copysign(1.0, minus_zero.unbalance.z_m) == -1.0
    assert cfg.with_overrides({"unbalance": {"mass_kg": 1, "z_m": 0.0}}) is not derived
    # the caller's dict is not kept: changing it later changes neither config nor memo
    over["unbalance"]["mass_kg"] = 2.0
    assert derived.raw["unbalance"]["mass_kg"] == 1.0 and cfg.with_overrides(over).unbalance.mass_kg == 2.0
    for _ in range(2):      # a bad override is refused every time, not remembered
        with pytest.raises(ConfigError, match=r"unbalance\.mass_kg: must be >= 0"):
            cfg.with_overrides({"unbalance": {"mass_kg": -1.0}})
    for k in range(DERIVED_MEMO + 5):
        assert cfg.with_overrides({"unbalance": {"z_m": k / 100}}).unbalance.z_m == k / 100
    assert len(cfg._derived) <= DERIVED_MEMO


@pytest.mark.parametrize("old,new,needle", [
    ("mass_kg: 32.5", "mass_kg: -1", "body.mass_kg: must be > 0"),
    ("stiffness_N_m: 5652.0", "stiffness_N_m: lots", "springs.stiffness_N_m: must be a number"),
    ("  layout: R1L2", "  layout: R9L9", "dampers.layout: unknown layout 'R9L9'"),
    ("model: 6dof", "model: 7dof", "simulation.model: must be one of"),
    ("C3_m_s: 0.07", "C3_m_s: .nan", "dampers.law.C3_m_s: must be finite"),
    ("low_speed: clamped", "low_speed: sticky", "dampers.law.low_speed"),
    ("inertia_kgm2: [1.95, 3.12, 2.95]", "inertia_kgm2: [1.95, 3.12]", "body.inertia_kgm2: must be a list of 3"),
])
def test_bad_config_names_key_and_file(tmp_path, old, new, needle):
    assert old in BASE
    path = _write(tmp_path, BASE.replace(old, new, 1))
    with pytest.raises(ConfigError) as err:
        load_config(path)
    assert needle in str(err.value) and str(path) in str(err.value)


def test_malformed_yaml_and_missing_file(tmp_path):
    with pytest.raises(ConfigError, match=r"machine.yaml: malformed YAML \(line"):
        load_config(_write(tmp_path, "body: [1, 2\nsprings: {"))
    with pytest.raises(ConfigError, match="cannot read config"):
        load_config(tmp_path / "nope.yaml")
    with pytest.raises(ConfigError, match="top level: unknown key 'sprongs' \\(did you mean 'springs'\\?\\)"):
        load_config(_write(tmp_path, BASE.replace("springs:", "sprongs:", 1)))
    # a typo in a key that has a default is refused too, not silently replaced by the default
    with pytest.raises(ConfigError, match="cabinet: unknown key 'complient' \\(did you mean 'compliant'\\?\\)"):
        load_config(_write(tmp_path, BASE.replace("compliant: false", "complient: true", 1)))


def test_exponential_spinup_is_self_consistent():
    prof = ExponentialSpinUp(100.0, 1.8)
    t = np.linspace(0, 10, 100001)
    th, w, a = prof.sample(t)
    assert np.allclose(np.gradient(th, t)[1:-1], w[1:-1], atol=1e-6)   # central differences inside
    assert np.allclose(np.gradient(w, t)[1:-1], a[1:-1], atol=1e-5)
    assert w[-1] == pytest.approx(100.0 * (1 - math.exp(-10 / 1.8)))


def test_programme_is_continuous_and_ends_on_its_last_speed():
    prog = Programme([{"hold_rpm": 50, "duration_s": 2}, {"ramp_to_rpm": 93, "duration_s": 3},
                      {"spinup_to_rpm": 1000, "tau_s": 1.8, "duration_s": 10}])
    t = np.linspace(0, 20, 200001)
    th, w, _ = prog.sample(t)
    assert w[0] == pytest.approx(50 * RPM)
    assert np.max(np.abs(np.diff(th))) < 1000 * RPM * 1e-4 * 1.01     # angle never jumps
    assert np.allclose(np.gradient(th, t)[1:-1], w[1:-1], atol=0.05)
    assert w[-1] == pytest.approx(prog.final_speed) and prog.final_speed > 0.99 * 1000 * RPM
    with pytest.raises(ProgrammeError, match="step 2: needs exactly one"):
        Programme([{"hold_rpm": 50, "duration_s": 2}, {"duration_s": 3}])
    with pytest.raises(ProgrammeError, match="duration_s must be a positive number"):
        Programme([{"hold_rpm": 50, "duration_s": -2}])


def test_measured_trace_replays_speed():
    t = np.linspace(5.0, 15.0, 1001)
    w = 60.0 * (1 - np.exp(-(t - 5.0)))
    prof = MeasuredSpeed(t, w)
    th, ww, _ = prof.sample(np.array([0.0, 10.0]))
    assert ww[1] == pytest.approx(w[-1]) and th[0] == 0.0
    with pytest.raises(ProgrammeError, match="NaN"):
        MeasuredSpeed(t, np.where(t > 9, np.nan, w))


def test_sensor_model_chunked_equals_whole_and_is_seeded():
    cfg = load_config()
    m = build_model(cfg)
    prof = ExponentialSpinUp(610.99 * RPM)
    info = run_info_for(cfg, "t", 64.0)
    whole_truth = Simulator(m, prof, 5e-4, 1000.0).run(2.0)
    whole = RigSensorModel(cfg, whole_truth.element_names, whole_truth.element_rest_force, info,
                           1000.0).process(whole_truth)
    sim = Simulator(m, prof, 5e-4, 1000.0)
    chunked = RigSensorModel(cfg, whole_truth.element_names, whole_truth.element_rest_force, info, 1000.0)
    parts = [chunked.process(sim.advance(n)) for n in (3, 997, 1000)]
    for name in whole.loadcell:
        assert np.array_equal(np.concatenate([p.loadcell[name] for p in parts]), whole.loadcell[name])
    assert np.array_equal(np.concatenate([p.accel for p in parts]), whole.accel)
    other = RigSensorModel(cfg, whole_truth.element_names, whole_truth.element_rest_force, info, 1000.0,
                           seed=7).process(whole_truth)
    assert not np.array_equal(other.lvdt, whole.lvdt)
    # quantisation to the loadcell resolution
    q = whole.loadcell["spring_right"] / cfg.sensors.loadcell_resolution_N
    assert np.allclose(q, np.round(q))


def test_decimation_to_a_slower_daq():
    cfg = load_config().with_overrides({"sensors": {"daq_rate_hz": 250.0}})
    m = build_model(cfg)
    truth = Simulator(m, ExponentialSpinUp(50.0), 5e-4, 1000.0).run(1.0)
    rig = RigSensorModel(cfg, truth.element_names, truth.element_rest_force, {}, 1000.0).process(truth)
    assert len(rig) == 250 and np.allclose(np.diff(rig.stamp_ns), 4_000_000)


def test_revolution_amplitude_of_a_sine():
    t = np.linspace(0, 5, 50001)
    angle = 2 * np.pi * 7 * t
    values = 3.0 * np.sin(angle + 0.3) + 0.5
    assert revolution_amplitude(values, angle) == pytest.approx(3.0, rel=1e-4)
    rig = RigSamples(np.round(t * 1e9).astype(np.int64) + 10**9, {"spring_right": values},
                     np.c_[values, values], np.zeros((len(t), 4, 3)), angle, np.full_like(t, 14 * np.pi), {})
    window, stats = steady_state(rig)
    assert window.start_s == pytest.approx(2.5)
    assert stats[0].max == pytest.approx(3.5, rel=1e-6) and stats[0].amplitude == pytest.approx(3.0, rel=1e-4)


def test_sensor_transform_plugs_into_the_daq():
    cfg = load_config()
    m = build_model(cfg)
    truth = Simulator(m, ExponentialSpinUp(50.0), 5e-4, 1000.0).run(1.0)

    def half_gain_lvdt(rig):
        rig.lvdt = 0.5 * rig.lvdt
        return rig

    plain = RigSensorModel(cfg, truth.element_names, truth.element_rest_force, {}, 1000.0).process(truth)
    scaled = RigSensorModel(cfg, truth.element_names, truth.element_rest_force, {}, 1000.0,
                            transforms=(half_gain_lvdt,)).process(truth)
    assert np.array_equal(scaled.lvdt, 0.5 * plain.lvdt) and np.abs(plain.lvdt).max() > 0


def test_the_shipped_compliant_cabinet_values_parse_as_numbers():
    # YAML 1.1 reads an exponent without a sign (2.0e5) as a string: the config must not
    cab = load_config().with_overrides({"cabinet": {"compliant": True}}).cabinet
    assert cab.compliant and all(isinstance(k, float) and k > 1e4 for k in cab.mount_stiffness_N_m)
