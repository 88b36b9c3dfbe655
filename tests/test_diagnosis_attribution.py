"""Attribution end to end on data sets written to disk as contract bags (the benchmark's path):
a known hidden effect is named, explained and its test-run gap shrinks; a null data set claims
nothing; the calibrated model out is a config `hwm simulate` accepts."""
from __future__ import annotations

import json

import numpy as np
import pytest

from hwm_sim.apps.diagnosis import diagnose
from hwm_sim.apps.diagnosis.benchmark import OPERATING_POINTS, make_case
from hwm_sim.apps.diagnosis.effects import build_variant, load_effects
from hwm_sim.apps.diagnosis.report import report_md
from hwm_sim.cli import main
from hwm_sim.core.config import load_config
from hwm_sim.core.model import build_model

CANDIDATES = ["damper_drift", "door_gasket", "unbalance_error", "damper_bushing", "sensor_dynamics"]
POINTS = OPERATING_POINTS[:3]
DRIFT = {"damper_drift": {"viscous_shift_N_s_m": 60.0, "stribeck_scale": 1.0}}


def _diagnosed(tmp_path_factory, name, hidden, params):
    case = tmp_path_factory.mktemp(name)
    label = make_case(case, 0, 11, hidden, params=params, operating_points=POINTS, hold_s=3.0)
    rep = diagnose(case / "data", case / "report", effects=CANDIDATES, jobs=2, plots=False, log=lambda m: None)
    return label, rep, case


@pytest.fixture(scope="module")
def with_effect(tmp_path_factory):
    return _diagnosed(tmp_path_factory, "drift", ["damper_drift"], DRIFT)


@pytest.fixture(scope="module")
def null(tmp_path_factory):
    return _diagnosed(tmp_path_factory, "null", [], None)


def test_known_effect_is_named_explained_and_its_test_gap_shrinks(with_effect):
    _, rep, _ = with_effect
    v = rep["verdict"]
    assert v["status"] == "explained" and v["effects"] == ["damper_drift"]
    assert v["heldout_gap_after"] < 0.3 * v["heldout_gap_before"]
    # credited beyond what retuning the nominal parameters does
    assert v["heldout_gap_after"] < 0.5 * v["heldout_gap_recalibrated_only"]
    fitted = v["params"]["damper_drift"]["viscous_shift_N_s_m"]
    lo, hi = v["param_interval"]["damper_drift"]["viscous_shift_N_s_m"]
    # the interval holds the hidden value and excludes the null: the effect is resolved
    assert fitted == pytest.approx(60.0, rel=0.25) and lo <= 60.0 <= hi and lo > 0.0
    assert v["param_stderr"]["damper_drift"]["viscous_shift_N_s_m"] > 0
    top = rep["candidates"][0]
    assert top["effect"] == "damper_drift" and top["significant"] and top["fails"] == []


def test_null_data_set_claims_nothing_and_says_no_gap(null):
    _, rep, _ = null
    v = rep["verdict"]
    assert v["effects"] == [] and v["status"] == "no_gap"
    assert not any(c["significant"] for c in rep["candidates"]) and all(c["fails"] for c in rep["candidates"])
    assert f"the best ranked, {rep['candidates'][0]['effect']}, fails on " in v["reason"]
    # the nuisance tolerances are the recalibration's job, and it closes the gap to the noise
    assert v["heldout_gap_recalibrated_only"] < 3.0


def test_report_json_schema_and_the_three_way_split(with_effect):
    _, _, case = with_effect
    rep = json.loads((case / "report" / "report.json").read_text())
    assert rep["schema"] == "hwm-gap/2"
    runs = rep["runs"]
    assert runs["test"] == runs["heldout"] and runs["test"] and runs["fit"] and runs["validation"]
    assert not set(runs["test"]) & (set(runs["fit"]) | set(runs["validation"]))
    assert set(runs["train"]) == set(runs["fit"]) | set(runs["validation"])
    gaps = [e["gap"] for e in rep["localization"]]
    assert gaps == sorted(gaps, reverse=True) and gaps[0] > 1
    assert {c["effect"] for c in rep["candidates"]} == set(CANDIDATES)
    v = rep["verdict"]
    assert v["status"] in ("no_gap", "explained", "partially_explained", "unexplained")
    # what the candidates rank by, and the baseline it is compared with: the named effect does better
    named = {c["effect"]: c for c in rep["candidates"]}[v["effects"][0]]
    assert 0 < named["cross_validated_gap"] < rep["validation"]["recalibrated_cross_validated_gap"]
    assert v["shrink"] == pytest.approx(1 - v["heldout_gap_after"] / v["heldout_gap_before"])
    amps = [r for r in v["table_3_2"] if r["statistic"] == "amp"]
    assert {r["run"] for r in amps} == set(runs["test"]) and {"x", "y"} <= {r["channel"] for r in amps}
    md = (case / "report" / "report.md").read_text()
    assert md.splitlines()[0].startswith(f"**Verdict: {v['status']}**")


def test_the_calibrated_model_is_a_config_that_simulates(with_effect, tmp_path):
    _, rep, case = with_effect
    path = case / "report" / "calibrated.yaml"
    assert rep["calibrated_model"]["path"] == path.name
    cfg = load_config(path)
    # the damper drift went into the law: the calibrated config builds the fitted variant
    lib = load_effects()
    fitted = rep["verdict"]["params"]["damper_drift"]
    recal = dict(rep["recalibration"]["params"])
    nominal = load_config()
    refit = json.loads((case / "report" / "report.json").read_text())
    assert refit["calibrated_model"]["not_expressed"] == [] or all(
        "sensor" in m or m.startswith("recalibration") for m in refit["calibrated_model"]["not_expressed"])
    assert cfg.dampers.law.C1_N_s_m == pytest.approx(nominal.dampers.law.C1_N_s_m + fitted["viscous_shift_N_s_m"])
    assert cfg.dampers.law.C0_N != nominal.dampers.law.C0_N or recal.get("friction_scale") == 1.0
    assert main(["simulate", "--config", str(path), "--out", str(tmp_path / "bag"), "--duration", "0.5"]) == 0
    assert (tmp_path / "bag" / "metadata.yaml").exists()
    _ = lib


def test_calibrated_config_builds_the_same_model_as_the_variant():
    from hwm_sim.apps.diagnosis.calibrated import calibrated_config

    lib = load_effects()
    cfg = load_config()
    parts = [(lib["damper_drift"], {"viscous_shift_N_s_m": 30.0, "stribeck_scale": 1.4}),
             (lib["geometry_error"], {"spring_left_cabinet_dy_m": 0.0, "damper_right_tub_dx_m": -0.005,
                                      "damper_right_tub_dy_m": 0.004}),
             (lib["drum_gyroscopic"], {"polar_inertia_kgm2": 0.2}),
             (lib["mass_error"], {"inertia_scale_x": 1.1, "inertia_scale_y": 0.9, "inertia_scale_z": 1.0})]
    calibrated, missing = calibrated_config(cfg, parts)
    assert missing == []
    a, b = build_model(calibrated), build_variant(cfg, parts)
    for name in ("tub_pts", "cab_pts", "rows", "body", "inertia", "rest_state"):
        np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=1e-9, atol=1e-12, err_msg=name)
    # a config re-derives the spring free lengths, the effect keeps them: not expressible
    for effect, p in (("door_gasket", {"stiffness_N_m": 1e4, "damping_N_s_m": 0.0}),
                      ("geometry_error", {"spring_left_cabinet_dy_m": 0.01, "damper_right_tub_dx_m": 0.0,
                                          "damper_right_tub_dy_m": 0.0})):
        _, missing = calibrated_config(cfg, [(lib[effect], p)])
        assert len(missing) == 1 and missing[0].startswith(effect)


def test_candidate_fits_run_on_a_dask_cluster(tmp_path):
    distributed = pytest.importorskip("distributed")
    case = tmp_path / "case"
    make_case(case, 0, 11, ["damper_drift"], params=DRIFT, operating_points=POINTS, hold_s=3.0)
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        rep = diagnose(case / "data", case / "report", effects=["damper_drift", "door_gasket"],
                       scheduler=cluster.scheduler_address, plots=False, log=lambda m: None)
    assert rep["verdict"]["effects"] == ["damper_drift"]


def test_report_md_says_which_of_ambiguous_effects_is_named(with_effect):
    _, _, case = with_effect
    rep = json.loads((case / "report" / "report.json").read_text())
    assert rep["verdict"]["effects"]
    rep["verdict"]["ambiguous_with"] = ["mass_error"]
    line = next(s for s in report_md(rep, []).splitlines() if s.startswith("**Effects named"))
    assert "cannot be told apart on this data from: mass_error" in line
    assert "the one with the fewest parameters is named" in line
    rep["verdict"]["ambiguous_with"] = []
    line = next(s for s in report_md(rep, []).splitlines() if s.startswith("**Effects named"))
    assert "fewest parameters" not in line


def test_report_md_gives_the_parameters_of_an_effect_not_named_and_their_distance_from_the_null(with_effect):
    _, _, case = with_effect
    rep = json.loads((case / "report" / "report.json").read_text())
    assert rep["verdict"]["indistinct_params"] == {}
    rep["verdict"]["indistinct_from_null"] = ["damper_drift"]
    rep["verdict"]["indistinct_params"] = {"damper_drift": {
        "params": {"viscous_shift_N_s_m": 32.6}, "stderr": {"viscous_shift_N_s_m": 17.4},
        "interval": {"viscous_shift_N_s_m": [-2.2, 67.4]},
        "parts": {"viscous_shift_N_s_m": {"fit": 7.8, "runs": 5.0, "model_form": 15.6}}}}
    rep["verdict"]["null_test"] = {"damper_drift": {"chi2": 3.51, "dof": 1, "threshold": 4.0}}
    lines = report_md(rep, []).splitlines()
    assert ("- `damper_drift` (not named): viscous_shift_N_s_m = 32.6 +- 17.4 (of which model form 15.6), "
            "interval [-2.2, 67.4]; distance from the null: chi-square 3.51 on 1 (told from no effect above 4)"
            ) in lines


def test_report_md_says_which_second_effect_the_test_runs_took_back(with_effect):
    _, _, case = with_effect
    rep = json.loads((case / "report" / "report.json").read_text())
    assert rep["verdict"]["not_confirmed"] == [] and rep["verdict"]["second_test_gain"] is None
    first = rep["verdict"]["effects"][0]
    rep["verdict"]["not_confirmed"] = ["mass_error"]
    lines = report_md(rep, []).splitlines()
    assert (f"**Not named**: mass_error was added on the validation runs, but the test runs do not confirm it "
            f"beyond {first} alone (see the reason above).") in lines
    assert not any(s.startswith("**No effect named") for s in lines)
