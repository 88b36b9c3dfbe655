"""``DIR/calibrated.yaml``: the nominal config with the recalibration and the selected effects
folded in, loadable by ``hwm simulate --config`` and the nodes like any machine config.

What a config cannot carry (a sensor's calibration or dynamics, an element the config has no
key for) is listed in the file's header and in the report, never silently dropped.
"""
from __future__ import annotations

from pathlib import Path

import yaml

from hwm_sim.core.config import MachineConfig


def calibrated_config(cfg: MachineConfig, parts) -> tuple[MachineConfig, list[str]]:
    """(config with every expressible part applied, what could not be expressed)."""
    missing = []
    for effect, p in parts:
        moved = [q for q in effect.params if p[q.name] != q.null]
        if not moved:
            continue
        over = effect.calibrated_overrides(cfg, p)
        if over is None:
            missing.append(f"{effect.id} (" + ", ".join(f"{q.name}={p[q.name]:.4g}" for q in moved) + ")")
            continue
        if over:
            cfg = cfg.with_overrides(over)
        sensor = [q for q in moved if q.sensor and q.name not in effect.expressed_sensor_params]
        if sensor:
            missing.append(f"{effect.id} sensor calibration (" +
                           ", ".join(f"{q.name}={p[q.name]:.4g}" for q in sensor) + ")")
    return cfg, missing


def write_calibrated(path: Path, cfg: MachineConfig, parts, source: str) -> list[str]:
    """Write the calibrated config to ``path`` (aside, then renamed); returns what it could not carry."""
    calibrated, missing = calibrated_config(cfg, parts)
    header = [f"# Calibrated model from `hwm diagnose` of {source}: nominal {cfg.source}",
              "# + recalibration + selected effects: " + (", ".join(e.id for e, _ in parts) or "none")]
    if missing:
        header += ["# NOT expressible in a machine config (applied in the diagnosis' replay only):"]
        header += [f"#   {m}" for m in missing]
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("\n".join(header) + "\n" + yaml.safe_dump(calibrated.raw, sort_keys=False))
    tmp.replace(path)
    return missing
