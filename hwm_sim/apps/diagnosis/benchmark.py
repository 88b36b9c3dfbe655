"""``hwm gap-benchmark``: the diagnosis proven blind on generated data sets.

Each case's truth is the nominal model plus zero, one or two hidden effects (drawn at random,
random magnitudes from weak to strong), with nuisance tolerances on mass, spring stiffness,
damper friction and accelerometer gains, and sensor noise 1-2x the configured.  The case is
written to disk as contract bags (``cases/<n>/data``, rig topics only, run_info without any
hint), its label to ``cases/<n>/truth.json`` beside it, and :func:`hwm_sim.apps.diagnosis.diagnose`
is run on the data folder alone.  Scores come from comparing ``report.json`` with the label
afterwards.  Where an effect acts ("footprint") is measured at generation time, noise free,
as the channels whose features the hidden effects change most (in noise-floor units).
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import math
import shutil
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from hwm_sim.apps.diagnosis.attribution import STATUSES
from hwm_sim.apps.diagnosis.modelform import ModelForm, Sizes
from hwm_sim.apps.diagnosis.truth_effects import TRUTH_ONLY
from hwm_sim.apps.errors import AppError, UsageError

# (rpm, unbalance kg, unbalance z m) of the runs of every generated data set: two planar and
# two off-plane unbalances (tilts), speeds below, at and above the thesis's 611 rpm
OPERATING_POINTS = ((450.0, 0.62, 0.0), (611.0, 0.62, 0.1), (611.0, 0.80, 0.0), (765.0, 0.50, -0.1))
RAMP_S, HOLD_S = 3.0, 5.0


@dataclass(frozen=True)
class Design:
    """The runs of every generated data set: operating points (rpm, unbalance kg, unbalance z m),
    each a ramp of RAMP_S and a hold of ``hold_s``."""
    operating_points: tuple[tuple[float, float, float], ...]
    hold_s: float


# "4x8" is the benchmark's own (docs/gap-benchmark.md's figures unless a section says otherwise);
# "6x15" is shaped like the data sets of issue 8 and bench/bench_diagnosis.py: three speeds,
# planar and off-plane unbalance
DESIGNS = {"4x8": Design(OPERATING_POINTS, HOLD_S),
           "6x15": Design(((450.0, 0.62, 0.0), (450.0, 0.80, 0.1), (611.0, 0.62, 0.0), (611.0, 0.62, 0.1),
                           (765.0, 0.50, 0.0), (765.0, 0.50, -0.1)), 12.0)}
DEFAULT_DESIGN = "4x8"
NUISANCE = {"mass_scale": 0.02, "stiffness_scale": 0.03, "friction_scale": 0.05,
            **{f"accel_{n}_gain": 0.05 for n in "1234"}}
NOISE_FACTOR = (1.0, 2.0)
# a hidden parameter moves from its null by this fraction of the way to its bound (uniform):
# a distribution of its own, not the probe starts' typical deviations
STRENGTH = (0.1, 0.5)
NULL_SHARE, DOUBLE_SHARE = 0.25, 0.20
FOOTPRINT_CHANNELS = 3
TIERS = ("clean", "nuisance", "out_of_library")
# the nuisance tier's model-form truth: larger than the diagnosis' declared tolerance and
# uniform, not normal, plus what the tolerance ensemble never has (a finer integrator step,
# another AC-coupling corner of the accelerometers)
NUISANCE_SIZES = Sizes("uniform", point_m=0.003, law_rel=0.08, vreg_factor=(1.0, 5.0), inertia_products_rel=0.05,
                       accel_tilt_rad=0.05, accel_corner_hz=0.0, loadcell_crosstalk=0.02, lvdt_tilt_rad=0.025)
NUISANCE_STEP_FACTOR = 0.5
# the part of the nuisance tier's model form that the recalibration fits (accelerometer and LVDT
# orientation): what remains beyond it is the model form no parameter expresses
_SENSOR_CALIBRATION_SIZES = dataclasses.replace(
    NUISANCE_SIZES, point_m=0.0, law_rel=0.0, vreg_factor=(1.0, 1.0), inertia_products_rel=0.0, loadcell_crosstalk=0.0)
NUISANCE_HIGHPASS_HZ = (0.2, 1.2)


def plan(cases: int, seed: int, ids: list[str], tier: str = "clean") -> list[list[str]]:
    """Hidden effects of every case.  Clean and nuisance: >= 25 % null, 20 % two effects, the
    rest one.  Out of library: one effect each, in turn a library effect left out of the
    candidates and each truth-only effect of :mod:`.truth_effects`."""
    rng = np.random.default_rng([seed, 0, TIERS.index(tier)])
    if tier == "out_of_library":
        kinds = [None, *sorted(TRUTH_ONLY)]
        return [[str(rng.choice(ids))] if kinds[i % len(kinds)] is None else [kinds[i % len(kinds)]]
                for i in range(cases)]
    n_null = math.ceil(NULL_SHARE * cases)
    n_double = round(DOUBLE_SHARE * cases)
    kinds = [0] * n_null + [2] * n_double + [1] * (cases - n_null - n_double)
    rng.shuffle(kinds)
    return [sorted(rng.choice(ids, size=k, replace=False).tolist()) for k in kinds]


def draw_params(effect, rng) -> dict:
    """One or two parameters moved from the null towards a bound by a random share of the way."""
    p = effect.null_params()
    movable = list(effect.params)
    k = 1 if len(movable) == 1 else int(rng.integers(1, 3))
    for i in rng.choice(len(movable), size=k, replace=False):
        q = movable[i]
        ends = [b for b in (q.lo, q.hi) if b != q.null]
        end = ends[int(rng.integers(len(ends)))]
        p[q.name] = float(q.null + rng.uniform(*STRENGTH) * (end - q.null))
    return p


def _run_cfg(cfg, rpm, mass, z, noise, highpass_hz=None):
    s = cfg.sensors
    accel = {"noise_m_s2": s.accel_noise_m_s2 * noise, "gain_error": 0.0}
    if highpass_hz is not None:
        accel["highpass_hz"] = highpass_hz
    return cfg.with_overrides({
        "unbalance": {"mass_kg": mass, "z_m": z},
        "sensors": {"loadcell": {"noise_N": s.loadcell_noise_N * noise}, "lvdt": {"noise_m": s.lvdt_noise_m * noise},
                    "accelerometer": accel}})


def make_case(case_dir: Path, number: int, seed: int, hidden: list[str], config=None, params=None,
              nuisance: bool = True, operating_points=OPERATING_POINTS, hold_s: float = HOLD_S,
              model_form: bool = False) -> dict:
    """Write the case's bags into ``case_dir/data`` and return its label (not written there).

    ``params`` {effect: values} replaces the random draw; ``nuisance=False`` keeps the stock
    parts and sensors exact (tests use both, the benchmark neither); ``model_form`` adds the
    nuisance tier's model-form differences (:data:`NUISANCE_SIZES`, a finer step, another
    AC-coupling corner)."""
    from hwm_msgs_py.bag import write_samples_bag
    from hwm_sim.apps.diagnosis.effects import build_variant, load_effects, variant_transforms
    from hwm_sim.apps.diagnosis.effects.builtin import Recalibration
    from hwm_sim.apps.diagnosis.features import noise_floor, run_features, windows_for
    from hwm_sim.core.assembly import RunPlan, assemble_run
    from hwm_sim.core.config import load_config
    from hwm_sim.core.sensors import ideal_sensors as ideal
    from hwm_sim.core.spin_profile import RPM, Programme

    rng = np.random.default_rng([seed, 1, number])
    cfg = load_config(config)
    library = {**load_effects(), **TRUTH_ONLY}
    recal = Recalibration()
    tolerances = recal.null_params()
    for name, tol in NUISANCE.items():
        tolerances[name] = float(1.0 + rng.uniform(-tol, tol)) if nuisance else 1.0
    truth_params = {e: draw_params(library[e], rng) for e in hidden}
    truth_params.update(params or {})
    noise = float(rng.uniform(*NOISE_FACTOR))
    base = [(recal, tolerances)]
    highpass, step_factor = None, 1.0
    variants = {"bare": base}
    if model_form:
        truth_form = [seed, 2, number]
        base.append((ModelForm(NUISANCE_SIZES, truth_form, label="truth"), {}))
        highpass, step_factor = float(rng.uniform(*NUISANCE_HIGHPASS_HZ)), NUISANCE_STEP_FACTOR
        # the same truth without what neither the recalibration nor a candidate expresses: the
        # sensor calibration differences alone, at the nominal step
        variants["expressible"] = [(recal, tolerances),
                                   (ModelForm(_SENSOR_CALIBRATION_SIZES, truth_form, label="truth"), {})]
    variants["truth"] = base + [(library[e], truth_params[e]) for e in hidden]
    data = case_dir / "data"
    data.mkdir(parents=True)
    rigs, windows = {}, {}
    ideal_features: dict[str, dict] = {label: {} for label in variants}
    for i, (rpm, mass, z) in enumerate(operating_points):
        run_cfg = _run_cfg(cfg, rpm, mass, z, noise, highpass)
        profile = Programme([{"ramp_to_rpm": rpm, "duration_s": RAMP_S}, {"hold_rpm": rpm, "duration_s": hold_s}])
        run_id = f"op{i + 1}_{rpm:.0f}rpm"
        rate = run_cfg.sensors.daq_rate_hz
        sensor_seed = int(rng.integers(2**31))
        runs = {label: assemble_run(run_cfg, RunPlan(
                    profile, rpm * RPM, run_id=run_id, model=build_variant(run_cfg, variant), seed=sensor_seed,
                    rate_hz=rate, step_s=run_cfg.simulation.step_s * (1.0 if label == "expressible" else step_factor),
                    notes="generated by hwm gap-benchmark", generator="hwm gap-benchmark",
                    transforms=variant_transforms(variant, rate)))
                for label, variant in variants.items()}
        truths = {label: run.simulator.run(RAMP_S + hold_s, chunk_s=1e9) for label, run in runs.items()}
        info = runs["truth"].run_info
        rig = runs["truth"].sensors.process(truths["truth"])
        write_samples_bag(data / run_id, None, rig, info, compress=True)
        rigs[run_id], windows[run_id] = rig, windows_for(rig)
        for label, store in ideal_features.items():
            ideal_rig = assemble_run(ideal(run_cfg), RunPlan(
                profile, run_id=run_id, model=runs[label].model, rate_hz=rate, run_info=info,
                transforms=variant_transforms(variants[label], rate))).sensors.process(truths[label])
            store[run_id] = run_features(ideal_rig, windows[run_id])
    sigma = noise_floor(rigs, windows)

    def difference(a: str, b: str) -> dict[str, list[float]]:
        # noise free feature differences between two variants, in noise floors, per channel
        per_channel: dict[str, list[float]] = {}
        for run_id in rigs:
            for key, v in ideal_features[a][run_id].items():
                if key in ideal_features[b][run_id]:
                    per_channel.setdefault(key[1], []).append(
                        (v - ideal_features[b][run_id][key]) / sigma[(run_id, *key)])
        return per_channel

    def rms(xs: list[float]) -> float:
        return float(np.sqrt(np.mean(np.square(xs))))

    def overall(per_channel: dict[str, list[float]]) -> float:
        return rms([x for xs in per_channel.values() for x in xs])

    change = difference("truth", "bare")
    footprint = sorted(change, key=lambda ch: -rms(change[ch]))
    return {"case": number, "effects": hidden, "params": truth_params, "nuisance": tolerances, "noise_factor": noise,
            "highpass_hz": highpass, "footprint": footprint[:FOOTPRINT_CHANNELS] if hidden else [],
            "effect_size_nf": overall(change) if hidden else None,
            "model_form_size_nf": overall(difference("bare", "expressible")) if model_form else 0.0}


@dataclass
class CaseJob:
    """One case to generate and diagnose."""
    number: int
    seed: int
    hidden: list[str]
    tier: str
    out: str
    shown_out: str                     # ``out`` as the user named it (``out`` may be its staging folder)
    config: str | None
    keep_data: bool
    plots: bool
    candidates: list[str] | None       # None = the whole library
    design: str = DEFAULT_DESIGN


@dataclass
class CaseResult:
    """A case's label beside the diagnosis' verdict (one line of results.jsonl)."""
    case: int
    tier: str
    effects: list[str]
    params: dict
    nuisance: dict
    noise_factor: float
    highpass_hz: float | None
    footprint: list[str]
    left_out: list[str]
    found: list[str]
    status: str | None
    ambiguous_with: list[str]
    second_ambiguous_with: list[str]
    found_params: dict
    found_interval: dict
    at_bound: list[dict]
    shrink: float | None
    heldout_gap_before: float | None
    heldout_gap_after: float | None
    heldout_gap_recalibrated_only: float | None
    tolerance_gap_after: float | None
    tolerance_threshold: float | None
    top_localization: str | None
    seconds_generate: float
    seconds_diagnose: float
    error: str | None = None
    not_confirmed: list[str] = dataclasses.field(default_factory=list)
    indistinct: list[str] = dataclasses.field(default_factory=list)
    # RMS over every run's features, noise free, in noise floors: what the hidden effects change,
    # and what the model form no parameter expresses changes (0 in the clean tier); None in
    # results of a version that did not measure them
    effect_size_nf: float | None = None
    model_form_size_nf: float | None = None


def run_case(job: CaseJob) -> CaseResult:
    """Generate one case, diagnose its data folder alone, compare afterwards."""
    from hwm_sim.apps.diagnosis import diagnose

    case_dir = Path(job.out) / "cases" / f"{job.number:03d}"
    if case_dir.exists():
        shutil.rmtree(case_dir)
    t0 = time.perf_counter()
    design = DESIGNS[job.design]
    label = make_case(case_dir, job.number, job.seed, job.hidden, job.config, model_form=job.tier != "clean",
                      operating_points=design.operating_points, hold_s=design.hold_s)
    t_gen = time.perf_counter() - t0
    error, v, top = None, {}, None
    # the diagnosis sees the data folder and nothing else
    try:
        rep = diagnose(case_dir / "data", case_dir / "diagnosis", config=job.config, jobs=1, plots=job.plots,
                       effects=job.candidates, log=lambda msg: None,
                       shown_dataset=str(Path(job.shown_out) / case_dir.relative_to(job.out) / "data"))
        v = rep["verdict"]
        top = rep["localization"][0]["channel"] if rep["localization"] else None
        seconds = rep["cost"]["seconds"]
    except Exception as exc:  # one broken case must not end the benchmark: it scores as a failure
        error, seconds = f"{type(exc).__name__}: {exc}", time.perf_counter() - t0 - t_gen
    (case_dir / "truth.json").write_text(json.dumps(label, indent=1) + "\n")
    if not job.keep_data:
        shutil.rmtree(case_dir / "data")
    return CaseResult(
        case=job.number, tier=job.tier, effects=label["effects"], params=label["params"], nuisance=label["nuisance"],
        noise_factor=label["noise_factor"], highpass_hz=label["highpass_hz"], footprint=label["footprint"],
        left_out=[e for e in job.hidden if job.candidates is not None and e not in job.candidates],
        found=v.get("effects", []), status=v.get("status"), ambiguous_with=v.get("ambiguous_with", []),
        second_ambiguous_with=v.get("second_ambiguous_with", []), found_params=v.get("params", {}),
        found_interval=v.get("param_interval", {}), at_bound=v.get("at_bound", []), shrink=v.get("shrink"),
        heldout_gap_before=v.get("heldout_gap_before"), heldout_gap_after=v.get("heldout_gap_after"),
        heldout_gap_recalibrated_only=v.get("heldout_gap_recalibrated_only"),
        tolerance_gap_after=v.get("tolerance_gap_after"), tolerance_threshold=v.get("tolerance_threshold"),
        top_localization=top, seconds_generate=t_gen, seconds_diagnose=seconds, error=error,
        not_confirmed=v.get("not_confirmed", []), indistinct=v.get("indistinct_from_null", []),
        effect_size_nf=label["effect_size_nf"], model_form_size_nf=label["model_form_size_nf"])


def _covered(r: CaseResult, effect: str) -> bool:
    """Every hidden parameter of ``effect`` inside the reported interval."""
    hidden, interval = r.params.get(effect, {}), r.found_interval.get(effect, {})
    return bool(interval) and all(interval[k][0] <= v <= interval[k][1] for k, v in hidden.items() if k in interval)


# edges of the effect-to-model-form size ratio by which top-1 is also given
SIZE_RATIO_EDGES = (0.0, 0.25, 0.5, 1.0, math.inf)


def _by_size_ratio(nameable: list[CaseResult], top1) -> list[dict] | None:
    """``top1`` (a share of the cases it is given) per band of the hidden effect's size over the
    unexpressed model form's (tiers with model form, results that measured both)."""
    sized = [r for r in nameable if r.effect_size_nf is not None and r.model_form_size_nf]
    if not sized:
        return None
    bands = []
    for lo, hi in itertools.pairwise(SIZE_RATIO_EDGES):
        band = [r for r in sized if lo <= r.effect_size_nf / r.model_form_size_nf < hi]
        bands.append({"ratio_from": lo, "ratio_to": hi, "cases": len(band), "top1": top1(band)})
    return bands


def score(results: list[CaseResult], ids: list[str]) -> dict:
    """One tier's figures."""
    single = [r for r in results if len(r.effects) == 1]
    null = [r for r in results if not r.effects]
    effectful = [r for r in results if r.effects]
    labels = [*sorted(set(ids) | {e for r in results for e in r.effects}), "none"]
    confusion = {t: dict.fromkeys(labels, 0) for t in labels}
    for r in single + null:
        true = r.effects[0] if r.effects else "none"
        found = r.found[0] if r.found else "none"
        confusion[true].setdefault(found, 0)
        confusion[true][found] += 1

    def rate(items, ok):
        # a failed case counts as wrong, also on null data (it claims nothing but proves nothing)
        return float(np.mean([bool(ok(r)) and not r.error for r in items])) if items else None

    # cases where the diagnosis could name the truth: its effects are candidates
    nameable = [r for r in single if not r.left_out and r.effects[0] in ids]
    right_first = [r for r in nameable if r.found[:1] == r.effects and not r.error]
    named = [(r, e) for r in effectful for e in r.found if e in r.effects]
    shrinks = [0.0 if r.error else r.shrink for r in effectful]
    statuses = {s: sum(1 for r in results if r.status == s) for s in STATUSES}
    return {
        "cases": len(results), "null_cases": len(null), "single_effect_cases": len(single),
        "failed_cases": sum(1 for r in results if r.error),
        "double_effect_cases": len(effectful) - len(single),
        "statuses": statuses,
        "top1_single_effect": rate(nameable, lambda r: r.found[:1] == r.effects),
        # the same, per band of effect size / unexplainable model-form size (a detection limit)
        "top1_by_effect_to_model_form": _by_size_ratio(
            nameable, lambda band: rate(band, lambda r: r.found[:1] == r.effects)),
        "top1_single_effect_counting_ambiguous": rate(
            nameable, lambda r: r.effects[0] in r.found[:1] + r.ambiguous_with),
        "exact_set": rate(results, lambda r: sorted(r.found) == sorted(r.effects)),
        "exact_set_double_effect": rate([r for r in effectful if len(r.effects) == 2],
                                        lambda r: sorted(r.found) == sorted(r.effects)),
        "null_claim_rate": float(np.mean([bool(r.found) for r in null])) if null else None,
        # a second effect named where the first was right and there is no second
        "spurious_second_rate": float(np.mean([len(r.found) > 1 for r in right_first])) if right_first else None,
        "median_test_shrink": float(np.median(shrinks)) if shrinks else None,
        "median_shrink_beyond_recalibration": float(np.median(
            [0.0 if r.error else 1.0 - r.heldout_gap_after / r.heldout_gap_recalibrated_only
             for r in effectful])) if effectful else None,
        # "explained" with a set that is not the truth (out of library: any "explained" is wrong)
        "wrong_explained_rate": rate(results, lambda r: r.status == "explained"
                                     and (sorted(r.found) != sorted(r.effects) or bool(r.left_out)
                                          or any(e not in ids for e in r.effects))),
        "parameter_coverage": float(np.mean([_covered(r, e) for r, e in named])) if named else None,
        "named_effects_at_bound": sum(1 for r in results for b in r.at_bound),
        # effects the selection chose but did not name, their parameters not told from their null
        "indistinct_from_null": {"hidden": sum(e in r.effects for r in results for e in r.indistinct),
                                 "not_hidden": sum(e not in r.effects for r in results for e in r.indistinct)},
        "localization_precision": rate(effectful, lambda r: r.top_localization in r.footprint),
        "confusion_matrix": {"rows_true_columns_found": labels, "counts": confusion},
        "per_effect_top1": {e: rate([r for r in nameable if r.effects == [e]], lambda r, e=e: r.found[:1] == [e])
                            for e in ids},
        "median_seconds_per_case": float(np.median([r.seconds_generate + r.seconds_diagnose
                                                    for r in results])) if results else None,
    }


class ResumeError(AppError):
    """--out holds results that are not this benchmark's."""


class WorkerLostError(AppError):
    """A case's worker process died (killed, out of memory) and took the pool with it."""


def _finished_cases(path: Path, seed: int, hidden: list[list[str]], ids: list[str],
                    design: str = DEFAULT_DESIGN) -> dict[int, CaseResult]:
    """Cases of an earlier, interrupted run of this same benchmark; anything else there stops it."""
    if not path.exists():
        return {}
    done = {}
    lines = path.read_text().splitlines()
    for n, line in enumerate(lines, 1):
        try:
            r = json.loads(line)
            # results written before designs existed are of the default one
            run_seed, library, run_design = r.pop("seed"), r.pop("library"), r.pop("design", DEFAULT_DESIGN)
            same = run_seed == seed and library == ids and run_design == design
            result = CaseResult(**r)
        except (json.JSONDecodeError, KeyError, TypeError) as exc:
            if n == len(lines):
                # the last line torn by the interruption: that case runs again
                path.write_text("".join(ln + "\n" for ln in lines[:-1]))
                break
            raise ResumeError(f"{path}:{n}: not a benchmark result ({exc}); use another --out") from exc
        if not same or result.case >= len(hidden) or result.effects != hidden[result.case]:
            raise ResumeError(f"{path}:{n}: case {result.case} is from another benchmark (seed, --cases, --design "
                             f"or effects library differ); use another --out")
        done[result.case] = result
    return done


class _CasePool(ProcessPoolExecutor):
    """Processes for the cases; an interrupted run cancels the cases not yet started (a plain
    pool would run every one of them before letting go) and stops those in flight: their
    results can no longer reach results.jsonl, and a case takes minutes (``--resume`` makes
    them again from scratch)."""

    def __exit__(self, exc_type, exc, tb):
        if exc_type is not None:
            # the executor has no public way to stop its workers before Python 3.14
            for proc in list((self._processes or {}).values()):
                proc.terminate()
        self.shutdown(wait=True, cancel_futures=exc_type is not None)
        return False


def _mapper(jobs: int, scheduler: str | None):
    """Cases in parallel processes, or as tasks of a Dask cluster."""
    if scheduler:
        from hwm_sim.apps.diagnosis import dask_client
        client = dask_client(scheduler)
        return client, lambda fn, items: (f.result() for f in client.map(fn, items, pure=False))
    pool = _CasePool(max_workers=max(1, jobs), mp_context=get_context("spawn"))
    return pool, pool.map


def run_tier(tier: str, cases: int, seed: int, out: Path, jobs: int = 1, config=None, keep_data: bool = False,
             plots_for: int = 2, scheduler: str | None = None, log=print, shown_out: Path | None = None,
             score_only: bool = False, design: str = DEFAULT_DESIGN) -> dict:
    """One tier of the benchmark into ``out`` (results.jsonl, benchmark.json); ``shown_out``: the
    folder the user named, for the command line recorded in benchmark.json (``out`` may be the
    folder it is staged in).  ``score_only``: score the cases already finished there, run none.
    ``design``: a key of :data:`DESIGNS`."""
    from hwm_sim.apps.diagnosis.effects import load_effects

    out.mkdir(parents=True, exist_ok=True)
    ids = sorted(load_effects())
    hidden = plan(cases, seed, ids, tier)
    # every finished case is appended here at once, so an interrupted run keeps what it did and
    # a rerun with the same --cases/--seed/--out picks up where it stopped
    done_file = out / "results.jsonl"
    done = _finished_cases(done_file, seed, hidden, ids, design)
    if done and not score_only:
        log(f"{tier}: {len(done)} case(s) already in {done_file}: resuming with the other {cases - len(done)}")
    jobs_list = [CaseJob(i, seed, h, tier, str(out), str(shown_out or out), config, keep_data, i < plots_for,
                         [c for c in ids if c not in h] if tier == "out_of_library" and set(h) <= set(ids) else None,
                         design)
                 for i, h in enumerate(hidden) if i not in done and not score_only]
    t0 = time.perf_counter()
    results = list(done.values())
    owner, mapper = _mapper(jobs, scheduler)
    try:
        with owner, open(done_file, "a") as sink:
            for r in mapper(run_case, jobs_list):
                results.append(r)
                sink.write(json.dumps({"seed": seed, "library": ids, "design": design, **dataclasses.asdict(r)},
                                      default=float) + "\n")
                sink.flush()
                shrink = "failed: " + r.error if r.error else f"{r.status}, shrink {r.shrink:.3f}"
                log(f"{tier} case {r.case:3d}: hidden {r.effects or ['none']}, found {r.found or ['none']}"
                    f"{' (ambiguous with ' + ', '.join(r.ambiguous_with) + ')' if r.ambiguous_with else ''}, "
                    f"{shrink}, {r.seconds_generate + r.seconds_diagnose:.0f} s")
    except BrokenProcessPool as exc:
        raise WorkerLostError(
            f"{tier}: a case's worker process died (killed by a signal or out of memory: {exc}); the "
            f"{len(results) - len(done)} case(s) this run finished are kept in {done_file}: run the same command "
            "with --resume to continue") from exc
    results.sort(key=lambda r: r.case)
    command = (f"hwm gap-benchmark --tier {tier} --cases {cases} --seed {seed} --out {(shown_out or out).parent} "
               f"--jobs {jobs}" + (f" --design {design}" if design != DEFAULT_DESIGN else ""))
    if len(results) < cases:
        log(f"{tier}: scored {len(results)} of the {cases} planned cases (the run did not finish)")
    bench = {"tier": tier, "seed": seed, "command": command, "planned_cases": cases,
             "complete": len(results) == cases, **score(results, ids),
             "wall_seconds": time.perf_counter() - t0,
             "resumed_cases": len(done),
             "design": {"name": design, "operating_points_rpm_kg_z": DESIGNS[design].operating_points,
                        "ramp_s": RAMP_S, "hold_s": DESIGNS[design].hold_s,
                        "nuisance_tolerances": NUISANCE, "noise_factor": NOISE_FACTOR, "strength": STRENGTH,
                        "model_form": dataclasses.asdict(NUISANCE_SIZES) if tier != "clean" else None,
                        "step_factor": NUISANCE_STEP_FACTOR if tier != "clean" else 1.0,
                        "highpass_hz": NUISANCE_HIGHPASS_HZ if tier != "clean" else None},
             "results": [dataclasses.asdict(r) for r in results]}
    tmp = out / "benchmark.json.part"
    tmp.write_text(json.dumps(bench, indent=1, default=float) + "\n")
    tmp.replace(out / "benchmark.json")
    return bench


def run_benchmark(cases: int, seed: int, out: Path, tiers=TIERS, jobs: int = 1, config=None,
                  keep_data: bool = False, plots_for: int = 2, scheduler: str | None = None, log=print,
                  shown_out: Path | None = None, score_only: bool = False, design: str = DEFAULT_DESIGN) -> dict:
    """Every tier in ``tiers``, each into ``out/<tier>/`` and scored on its own."""
    unknown = [t for t in tiers if t not in TIERS]
    if unknown:
        raise UsageError(f"--tier: unknown tier(s) {', '.join(unknown)}; tiers are {', '.join(TIERS)}")
    if design not in DESIGNS:
        raise UsageError(f"--design: unknown design {design!r}; designs are {', '.join(DESIGNS)}")
    return {t: run_tier(t, cases, seed, out / t, jobs, config, keep_data, plots_for, scheduler, log,
                        (shown_out or out) / t, score_only, design) for t in tiers}
