"""How many noise floors each kind of model-form difference costs, and the accelerometer corner.

Generates a 6-run data set of the nominal model (sensor noise only) in a temporary folder, then
replays the nominal model against copies with one kind of the gap benchmark's nuisance-tier
differences (:data:`~hwm_sim.apps.diagnosis.benchmark.NUISANCE_SIZES`) switched on at a time, and
against other accelerometer AC-coupling corners; prints the RMS deviation of every feature from
the nominal replay in noise floors (all features, and the worst channels).  docs/diagnosis.md
(section 3b) quotes its output: why the sensor systematics belong in the recalibration.
"""
from __future__ import annotations

import argparse
import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from hwm_sim.apps.diagnosis import load_dataset
from hwm_sim.apps.diagnosis.benchmark import NUISANCE_SIZES, RAMP_S, make_case
from hwm_sim.apps.diagnosis.modelform import ModelForm, Sizes
from hwm_sim.apps.diagnosis.replay import Replayer
from hwm_sim.core.assembly import assemble_run
from hwm_sim.core.config import load_config
from hwm_sim.core.sensors import ideal_sensors

POINTS = ((450.0, 0.62, 0.0), (450.0, 0.80, 0.1), (611.0, 0.62, 0.0), (611.0, 0.62, 0.1),
          (765.0, 0.50, 0.0), (765.0, 0.50, -0.1))
OFF = {"point_m": 0.0, "law_rel": 0.0, "vreg_factor": (1.0, 1.0), "inertia_products_rel": 0.0,
       "accel_tilt_rad": 0.0, "accel_corner_hz": 0.0, "loadcell_crosstalk": 0.0, "lvdt_tilt_rad": 0.0}
MECHANICAL = ("point_m", "law_rel", "vreg_factor", "inertia_products_rel")


def deviation(loaded, nominal, features_of) -> tuple[float, list[tuple[str, float]]]:
    """(RMS over all features, the three worst channels) of features_of(run) - nominal, in floors."""
    per: dict[str, list[float]] = {}
    for run in loaded.runs:
        feats = features_of(run)
        for key, v in nominal[run.run_id].items():
            per.setdefault(key[1], []).append((feats.get(key, np.nan) - v) / loaded.sigma[(run.run_id, *key)])
    every = np.concatenate([np.square(v) for v in per.values()])
    worst = sorted(((ch, float(np.sqrt(np.nanmean(np.square(v))))) for ch, v in per.items()), key=lambda kv: -kv[1])
    return float(np.sqrt(np.nanmean(every))), worst[:3]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--draws", type=int, default=2, help="draws of each kind")
    ap.add_argument("--hold", type=float, default=12.0, help="seconds at speed of every run")
    args = ap.parse_args()
    cfg = load_config(None)
    with tempfile.TemporaryDirectory() as tmp:
        make_case(Path(tmp) / "case", 0, 1, [], nuisance=False, operating_points=POINTS, hold_s=args.hold)
        loaded = load_dataset(Path(tmp) / "case" / "data", cfg)
    replayer = Replayer(cfg.simulation.model)
    nominal = {r.run_id: replayer.features(r, []) for r in loaded.runs}
    kinds: dict[str, Sizes] = {"all": NUISANCE_SIZES,
                               "mechanical": dataclasses.replace(NUISANCE_SIZES, **{k: v for k, v in OFF.items()
                                                                                   if k not in MECHANICAL})}
    for k in OFF:
        if getattr(NUISANCE_SIZES, k) != OFF[k]:
            kinds[k] = dataclasses.replace(NUISANCE_SIZES, **{kk: v for kk, v in OFF.items() if kk != k})
    print(f"{len(loaded.runs)} runs x {RAMP_S + args.hold:g} s; RMS feature deviation from the nominal replay, "
          "noise floors")
    for name, sizes in kinds.items():
        for draw in range(args.draws):
            # the label keeps every kind's truth apart in the replay's cache
            part = [(ModelForm(sizes, [draw], label=f"budget_{name}"), {})]
            rms, worst = deviation(loaded, nominal, lambda r, part=part: replayer.features(r, part))
            print(f"  {name:<22} draw {draw}: {rms:7.1f}   worst: " + ", ".join(f"{c} {v:.0f}" for c, v in worst))
    for corner in (0.2, 0.35, 0.8, 1.2):
        def with_corner(run, corner=corner):
            model, truth = replayer.simulated(run, [])
            sensors = ideal_sensors(run.cfg.with_overrides({"sensors": {"accelerometer": {"highpass_hz": corner}}}))
            rig = assemble_run(sensors, replayer.plan(run, model)).sensors.process(truth)
            return run.features_of(rig)
        rms, worst = deviation(loaded, nominal, with_corner)
        print(f"  accelerometer corner {corner:g} Hz (configured {cfg.sensors.accel_highpass_hz:g}): {rms:7.1f}   "
              "worst: " + ", ".join(f"{c} {v:.0f}" for c, v in worst))


if __name__ == "__main__":
    main()
