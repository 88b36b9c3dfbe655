"""The diagnosis' calibrated.yaml is a machine config the nodes accept (config_file)."""
from __future__ import annotations

import numpy as np
import rclpy
from rclpy.parameter import Parameter
from ros_helpers import use_domain

from hwm_bridge.sim_node import SimNode
from hwm_sim.apps.diagnosis.calibrated import write_calibrated
from hwm_sim.apps.diagnosis.effects import build_variant, load_effects
from hwm_sim.apps.diagnosis.effects.builtin import Recalibration
from hwm_sim.core.config import load_config

DOMAIN = 67


def test_sim_node_runs_the_calibrated_model(tmp_path, monkeypatch):
    cfg = load_config()
    recal, drift = Recalibration(), load_effects()["damper_drift"]
    parts = [(recal, {**recal.null_params(), "stiffness_scale": 1.04, "accel_highpass_shift_hz": 0.3}),
             (drift, {"viscous_shift_N_s_m": 40.0, "stribeck_scale": 1.0})]
    path = tmp_path / "calibrated.yaml"
    assert write_calibrated(path, cfg, parts, "a test") == []
    use_domain(monkeypatch, DOMAIN, tmp_path / "log")
    rclpy.init()
    try:
        node = SimNode(parameter_overrides=[Parameter("config_file", value=str(path))])
        try:
            assert node.cfg.springs.stiffness_N_m == cfg.springs.stiffness_N_m * 1.04
            assert node.cfg.sensors.accel_highpass_hz == cfg.sensors.accel_highpass_hz + 0.3
            variant = build_variant(cfg, parts)
            assert np.allclose(node.model.rows, variant.rows) and np.allclose(node.model.rest_force, variant.rest_force)
        finally:
            node.destroy_node()
    finally:
        rclpy.try_shutdown()
