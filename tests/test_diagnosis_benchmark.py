"""The gap benchmark's bookkeeping: the case plans of its tiers, the truth generators, the
scores, and resuming an interrupted run (the cases themselves go through make_case + diagnose,
tested in test_diagnosis_attribution)."""
from __future__ import annotations

import contextlib
import dataclasses
import json

import numpy as np
import pytest

from hwm_sim.apps.diagnosis import benchmark
from hwm_sim.apps.diagnosis.benchmark import (
    _SENSOR_CALIBRATION_SIZES,
    DESIGNS,
    NUISANCE_SIZES,
    CaseResult,
    ResumeError,
    _finished_cases,
    draw_params,
    make_case,
    plan,
    run_benchmark,
    score,
)
from hwm_sim.apps.diagnosis.effects import build_variant, load_effects
from hwm_sim.apps.diagnosis.modelform import ModelForm, Sizes
from hwm_sim.apps.diagnosis.truth_effects import TRUTH_ONLY
from hwm_sim.apps.errors import UsageError
from hwm_sim.core.config import load_config
from hwm_sim.core.model import build_model

IDS = sorted(load_effects())


def test_plan_is_reproducible_with_the_stated_shares():
    cases = plan(60, 7, IDS)
    assert cases == plan(60, 7, IDS) and cases != plan(60, 8, IDS)
    sizes = [len(c) for c in cases]
    assert sizes.count(0) == 15 and sizes.count(2) == 12 and sizes.count(1) == 33
    assert all(len(set(c)) == len(c) and set(c) <= set(IDS) for c in cases)
    assert plan(60, 7, IDS, "nuisance") != cases


def test_out_of_library_cases_hide_what_no_candidate_models():
    cases = plan(9, 7, IDS, "out_of_library")
    assert all(len(c) == 1 for c in cases)
    truth_only = [c[0] for c in cases if c[0] not in IDS]
    assert set(truth_only) == set(TRUTH_ONLY) and len(truth_only) == 6
    assert not set(TRUTH_ONLY) & set(IDS)          # truth generators never become candidates


def test_draws_do_not_come_from_the_probe_starts():
    rng = np.random.default_rng(3)
    effect = load_effects()["door_gasket"]
    typical = {q.name: q.typical for q in effect.params}
    values = [v for _ in range(50) for v in draw_params(effect, rng).values() if v]
    assert not any(np.isclose(v, t) for v in values for t in typical.values())
    assert all(q.lo <= v <= q.hi for _ in range(20) for q, v in zip(effect.params, draw_params(effect, rng).values()))


def test_model_form_at_zero_size_is_the_nominal_model_and_otherwise_moves_every_element():
    cfg = load_config()
    zero = Sizes("uniform", 0.0, 0.0, (1.0, 1.0), 0.0, 0.0, 0.0, 0.0, 0.0)
    nominal = build_model(cfg)
    same = build_variant(cfg, [(ModelForm(zero, 1), {})])
    for name in ("tub_pts", "cab_pts", "rows", "inertia", "rest_state"):
        np.testing.assert_allclose(getattr(same, name), getattr(nominal, name), atol=1e-12, err_msg=name)
    moved = build_variant(cfg, [(ModelForm(NUISANCE_SIZES, 1), {})])
    assert np.all(moved.tub_pts != nominal.tub_pts) and moved.inertia[0, 1] != 0.0
    assert len(set(moved.rows[nominal.indices(0), 0])) == len(nominal.indices(0))   # each spring on its own


def _result(case, effects, found, shrink=0.9, error=None, status="explained", left_out=(), params=None,
            interval=None, indistinct=(), sizes=(None, None)):
    return CaseResult(case=case, tier="clean", effects=effects, params=params or {}, nuisance={}, noise_factor=1.0,
                      highpass_hz=None, footprint=["x"], left_out=list(left_out), found=found, status=status,
                      ambiguous_with=[], second_ambiguous_with=[], found_params={}, found_interval=interval or {},
                      at_bound=[], shrink=shrink, heldout_gap_before=10.0, heldout_gap_after=10.0 * (1 - shrink),
                      heldout_gap_recalibrated_only=5.0, tolerance_gap_after=1.0, tolerance_threshold=1.5,
                      top_localization="x", seconds_generate=1.0, seconds_diagnose=2.0, error=error,
                      indistinct=list(indistinct), effect_size_nf=sizes[0], model_form_size_nf=sizes[1])


def test_scores_count_hits_false_claims_spurious_seconds_and_failures():
    results = [_result(0, [], [], status="no_gap", indistinct=["mass_error"]), _result(1, [], ["door_gasket"]),
               _result(2, ["door_gasket"], ["door_gasket"], params={"door_gasket": {"stiffness_N_m": 5.0}},
                       interval={"door_gasket": {"stiffness_N_m": [4.0, 6.0]}}),
               _result(3, ["door_gasket"], ["mass_error"]),
               _result(4, ["mass_error"], ["mass_error"], error="boom"),
               _result(5, ["door_gasket", "mass_error"], ["mass_error", "door_gasket"], shrink=0.5),
               _result(6, ["mass_error"], ["mass_error", "door_gasket"], status="partially_explained")]
    s = score(results, IDS)
    assert s["null_claim_rate"] == 0.5
    assert s["top1_single_effect"] == pytest.approx(2 / 4)        # the failed case counts as wrong
    assert s["spurious_second_rate"] == pytest.approx(1 / 2)      # of cases 2 and 6 (4 failed: found but errored)
    assert s["exact_set_double_effect"] == 1.0 and s["failed_cases"] == 1
    assert s["confusion_matrix"]["counts"]["door_gasket"]["mass_error"] == 1
    assert s["median_test_shrink"] == pytest.approx(0.9)         # of 0.9, 0.9, 0 (failed), 0.5, 0.9
    # explained with the wrong set: case 1 (null) and case 3
    assert s["wrong_explained_rate"] == pytest.approx(2 / 7)
    assert s["parameter_coverage"] == pytest.approx(1 / 5)       # only case 2 has an interval
    assert s["statuses"]["explained"] == 5
    assert s["indistinct_from_null"] == {"hidden": 0, "not_hidden": 1}


def test_top1_is_also_given_per_band_of_effect_size_over_model_form_size():
    results = [_result(0, ["door_gasket"], ["door_gasket"], sizes=(10.0, 100.0)),     # 0.1
               _result(1, ["door_gasket"], [], status="no_gap", sizes=(20.0, 100.0)),  # 0.2
               _result(2, ["mass_error"], ["mass_error"], sizes=(80.0, 100.0)),     # 0.8
               _result(3, ["mass_error"], ["door_gasket"], sizes=(300.0, 100.0)),   # 3
               _result(4, ["mass_error"], ["mass_error"], sizes=(300.0, 100.0)),
               _result(5, [], [], status="no_gap", sizes=(None, 100.0))]
    bands = score(results, IDS)["top1_by_effect_to_model_form"]
    assert [(b["ratio_from"], b["cases"], b["top1"]) for b in bands] == [
        (0.0, 2, 0.5), (0.25, 0, None), (0.5, 1, 1.0), (1.0, 2, 0.5)]
    # no model form (the clean tier) or results that did not measure it: no bands
    assert score([_result(0, ["mass_error"], ["mass_error"], sizes=(5.0, 0.0))], IDS)[
        "top1_by_effect_to_model_form"] is None
    assert score([_result(0, ["mass_error"], ["mass_error"])], IDS)["top1_by_effect_to_model_form"] is None


def test_case_sizes_count_only_the_model_form_no_parameter_expresses(tmp_path, monkeypatch):
    label = make_case(tmp_path / "a", 3, 11, ["door_gasket"], model_form=True)
    assert label["effect_size_nf"] > 1.0 and label["model_form_size_nf"] > 1.0
    clean = make_case(tmp_path / "b", 3, 11, [], model_form=False)
    assert clean["effect_size_nf"] is None and clean["model_form_size_nf"] == 0.0
    # a truth whose model form is only what the recalibration fits (sensor orientation) at the
    # nominal step differs from the expressible truth by nothing
    monkeypatch.setattr(benchmark, "NUISANCE_SIZES", _SENSOR_CALIBRATION_SIZES)
    monkeypatch.setattr(benchmark, "NUISANCE_STEP_FACTOR", 1.0)
    assert make_case(tmp_path / "c", 3, 11, [], model_form=True)["model_form_size_nf"] == 0.0


def test_leaving_the_hidden_effect_out_makes_any_explained_wrong():
    s = score([_result(0, ["door_gasket"], ["mass_error"], left_out=["door_gasket"]),
               _result(1, ["com_offset"], [], status="unexplained")], IDS)
    assert s["wrong_explained_rate"] == 0.5 and s["top1_single_effect"] is None


def _write(path, rows):
    path.write_text("".join(json.dumps(r) + "\n" for r in rows))


def _row(seed, r):
    return {"seed": seed, "library": IDS, **dataclasses.asdict(r)}


def test_a_finished_run_is_resumed_without_redoing_a_case(tmp_path):
    hidden = plan(3, 5, IDS)
    (tmp_path / "clean").mkdir()
    _write(tmp_path / "clean" / "results.jsonl", [_row(5, _result(i, h, h)) for i, h in enumerate(hidden)])
    bench = run_benchmark(3, 5, tmp_path, ["clean"], log=lambda m: None)["clean"]
    assert bench["resumed_cases"] == 3 and bench["cases"] == 3
    assert [r["case"] for r in bench["results"]] == [0, 1, 2]
    assert json.loads((tmp_path / "clean" / "benchmark.json").read_text())["exact_set"] == 1.0


def test_an_interrupted_run_is_scored_without_running_more(tmp_path, capsys):
    from hwm_sim.cli import main

    hidden = plan(5, 5, IDS)
    (tmp_path / "clean").mkdir()
    _write(tmp_path / "clean" / "results.jsonl", [_row(5, _result(i, h, h)) for i, h in enumerate(hidden[:2])])
    assert main(["gap-benchmark", "--tier", "clean", "--cases", "5", "--seed", "5", "--out", str(tmp_path),
                 "--score-only"]) == 0
    bench = json.loads((tmp_path / "clean" / "benchmark.json").read_text())
    assert (bench["cases"], bench["planned_cases"], bench["complete"]) == (2, 5, False)
    assert (tmp_path / "clean" / "results.jsonl").read_text().count("\n") == 2
    assert main(["gap-benchmark", "--tier", "nuisance", "--cases", "5", "--out", str(tmp_path), "--score-only"]) == 2
    assert "--score-only" in capsys.readouterr().err


def test_the_command_prints_top1_per_size_band(tmp_path, capsys):
    from hwm_sim.cli import main

    hidden = plan(4, 5, IDS, "nuisance")
    (tmp_path / "nuisance").mkdir()
    _write(tmp_path / "nuisance" / "results.jsonl",
           [_row(5, _result(i, h, h, sizes=(30.0 if h else None, 100.0))) for i, h in enumerate(hidden)])
    assert main(["gap-benchmark", "--tier", "nuisance", "--cases", "4", "--seed", "5", "--out", str(tmp_path),
                 "--score-only"]) == 0
    singles = sum(len(h) == 1 for h in hidden)
    assert (f"nuisance: top-1 by hidden effect size / unexpressed model-form size: 0-0.25: no case; "
            f"0.25-0.5: 100 % of {singles}; 0.5-1: no case; 1-inf: no case") in capsys.readouterr().out


def test_a_torn_last_line_is_dropped_and_a_foreign_file_refused(tmp_path):
    hidden = plan(3, 5, IDS)
    path = tmp_path / "results.jsonl"
    rows = [_row(5, _result(i, h, h)) for i, h in enumerate(hidden[:2])]
    path.write_text(json.dumps(rows[0]) + "\n" + json.dumps(rows[1])[:40])
    assert list(_finished_cases(path, 5, hidden, IDS)) == [0]
    assert path.read_text().count("\n") == 1 and path.read_text().endswith("\n")
    with pytest.raises(ResumeError, match=r"results\.jsonl:1: case 0 is from another benchmark"):
        _finished_cases(path, 6, hidden, IDS)


def test_cases_map_onto_a_dask_cluster_in_order():
    from hwm_sim.apps.diagnosis.benchmark import _mapper

    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=2, processes=False,
                                  dashboard_address=None) as cluster:
        owner, mapper = _mapper(1, cluster.scheduler_address)
        with owner:
            assert list(mapper(abs, [-3, 2, -1])) == [3, 2, 1]


def test_reports_name_the_final_folder_not_the_staging_one(tmp_path, monkeypatch):
    """`hwm gap-benchmark` works in a staging folder renamed at the end: what it records (the data
    set each diagnosis names in report.json, the command) must be the folder the user gave."""
    import hwm_sim.apps.diagnosis as diagnosis
    staging, final = tmp_path / ".out.x1.partial" / "out", tmp_path / "out"
    seen, designs = [], []

    def make_case(case_dir, number, seed, hidden, config=None, model_form=False, **design):
        designs.append(design)
        (case_dir / "data").mkdir(parents=True)
        return {"effects": hidden, "params": {}, "nuisance": {}, "noise_factor": 1.0, "highpass_hz": None,
                "footprint": [], "effect_size_nf": None, "model_form_size_nf": 0.0}

    def diagnose(dataset, out, **kwargs):
        seen.append(kwargs["shown_dataset"])
        return {"verdict": {"status": "no_gap", "shrink": 0.0}, "localization": [], "cost": {"seconds": 0.0}}
    monkeypatch.setattr(benchmark, "make_case", make_case)
    monkeypatch.setattr(diagnosis, "diagnose", diagnose)
    monkeypatch.setattr(benchmark, "_mapper", lambda jobs, scheduler: (contextlib.nullcontext(), map))  # in here
    run_benchmark(1, 5, staging, ["clean"], log=lambda m: None, shown_out=final, design="6x15")
    assert seen == [str(final / "clean" / "cases" / "000" / "data")]
    for name in ("results.jsonl", "benchmark.json"):
        assert ".partial" not in (staging / "clean" / name).read_text()
    # the design's runs reach the generator; the command line recorded says the design
    assert designs == [{"operating_points": DESIGNS["6x15"].operating_points, "hold_s": 12.0}]
    assert "--design 6x15" in json.loads((staging / "clean" / "benchmark.json").read_text())["command"]


def test_an_interrupted_run_starts_no_more_cases():
    import time

    from hwm_sim.apps.diagnosis.benchmark import _CasePool

    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt), _CasePool(max_workers=1) as pool:
        cases = pool.map(time.sleep, [0.5] * 20)
        next(cases)
        raise KeyboardInterrupt
    # a plain pool runs all 20 (10 s) before letting go
    assert time.perf_counter() - t0 < 5
    # nor does it wait for a case in flight, whose result nothing would keep
    t0 = time.perf_counter()
    with pytest.raises(KeyboardInterrupt), _CasePool(max_workers=1) as pool:
        cases = pool.map(time.sleep, [0.1, 60.0])
        next(cases)
        time.sleep(1.0)                 # the second is running now
        raise KeyboardInterrupt
    assert time.perf_counter() - t0 < 30


def test_a_dead_worker_stops_the_tier_with_a_clear_error_and_keeps_the_finished_cases(tmp_path, monkeypatch):
    from concurrent.futures.process import BrokenProcessPool

    from hwm_sim.apps.diagnosis import benchmark
    from hwm_sim.apps.diagnosis.benchmark import WorkerLostError

    def mapper(fn, jobs):
        raise BrokenProcessPool("A process in the process pool was terminated abruptly")
        yield

    monkeypatch.setattr(benchmark, "_mapper", lambda jobs, scheduler: (contextlib.nullcontext(), mapper))
    with pytest.raises(WorkerLostError, match=r"clean: a case's worker process died .* kept in .*results\.jsonl: "
                                               r"run the same command with --resume"):
        run_benchmark(2, 5, tmp_path / "b", ["clean"], log=lambda m: None)
    assert (tmp_path / "b" / "clean" / "results.jsonl").exists()


def test_a_design_is_recorded_and_a_run_of_another_design_is_not_resumed(tmp_path):
    from hwm_sim.cli import main

    hidden = plan(2, 5, IDS)
    (tmp_path / "clean").mkdir()
    _write(tmp_path / "clean" / "results.jsonl", [_row(5, _result(i, h, h)) for i, h in enumerate(hidden)])
    # rows without a design are the default design's
    assert _finished_cases(tmp_path / "clean" / "results.jsonl", 5, hidden, IDS, "4x8").keys() == {0, 1}
    with pytest.raises(ResumeError, match="--design"):
        _finished_cases(tmp_path / "clean" / "results.jsonl", 5, hidden, IDS, "6x15")
    with pytest.raises(UsageError, match="designs are 4x8, 6x15"):
        run_benchmark(2, 5, tmp_path, ["clean"], design="5x5", score_only=True)
    assert main(["gap-benchmark", "--tier", "clean", "--cases", "2", "--seed", "5", "--out", str(tmp_path),
                 "--score-only"]) == 0
    design = json.loads((tmp_path / "clean" / "benchmark.json").read_text())["design"]
    assert design["name"] == "4x8" and len(design["operating_points_rpm_kg_z"]) == 4 and design["hold_s"] == 5.0
