"""The verdict's own rules, on residuals made by hand: the model-form bar a candidate must beat,
and effects the test runs refute are not named."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hwm_sim.apps.diagnosis import attribution
from hwm_sim.apps.diagnosis.attribution import (
    MIN_GAIN,
    STRONG_FIT_MARGIN,
    STRONG_MIN_GAIN,
    Diagnosis,
    NamedParam,
    Split,
    model_form_bar,
    null_tests,
    second_tries,
)
from hwm_sim.apps.diagnosis.effects import Param
from hwm_sim.apps.diagnosis.fit import Fit, Spec


def test_the_model_form_bar_rises_with_the_candidates_judged_together():
    gains = np.random.default_rng(0).normal(0.2, 0.05, 24)
    one, nine = model_form_bar(gains, 1), model_form_bar(gains, 9)
    assert one >= gains.max() and nine > one
    # never below the largest member, however tight the others
    tight = np.r_[np.full(23, 0.1), 0.5]
    assert model_form_bar(tight, 9) >= 0.5
    assert model_form_bar(np.zeros(0), 9) == 0.0


def _judged(p: float, gain: float, at_null: bool = False, fit_gain: float = 0.5):
    """A candidate of validation gain ``gain`` and fit-run gain ``fit_gain`` (model form alone
    gains it 0.1), judged alone with raw p value ``p``."""
    c = attribution.Candidate(("x",), None, 1, np.ones(4), p, p, 1.0, gain, at_null, fit_gain, np.full(24, 0.1),
                              1.0, None)
    Diagnosis._judge([c])
    return c


def test_a_candidate_says_which_tests_of_significance_it_fails():
    assert _judged(1e-6, 0.3).fails == () and _judged(1e-6, 0.3).significant
    only_gain = _judged(1e-6, MIN_GAIN / 2, fit_gain=0.2)
    assert only_gain.fails == ("min_gain",) and not only_gain.significant
    assert "validation gain 5.0 % (named from 10 %)" == only_gain.shortfall
    every = _judged(0.5, 0.0, at_null=True, fit_gain=0.05)
    assert every.fails == ("p_value", "min_gain", "at_null", "model_form")
    assert "fit-run gain 0.05, not above what model form alone gives it (0.1)" in every.shortfall
    # a verdict that names nothing says how near the best-ranked candidate came
    why = attribution._why_none([], 0.0, [], only_gain)
    assert why == ("no candidate effect is significant (the best ranked, x, fails on validation gain 5.0 % "
                   "(named from 10 %))")


def test_a_fit_run_gain_far_beyond_the_model_form_bar_needs_less_validation_gain():
    # model form alone gains 0.1 (the bar): from 3 times that, 5 % on the validation run suffices
    assert _judged(1e-6, STRONG_MIN_GAIN, fit_gain=STRONG_FIT_MARGIN * 0.1 + 1e-9).significant
    just_short = _judged(1e-6, STRONG_MIN_GAIN, fit_gain=STRONG_FIT_MARGIN * 0.1 - 1e-3)
    assert just_short.fails == ("min_gain",) and just_short.min_gain == MIN_GAIN
    under = _judged(1e-6, STRONG_MIN_GAIN - 0.01, fit_gain=0.5)
    assert under.fails == ("min_gain",) and under.shortfall == "validation gain 4.0 % (named from 5 %)"


class _Target:
    """Two channels of one test run, noise floor 1, tolerance 0."""

    def __init__(self):
        self.keys = [("r1", "steady", ch, f"order1_{i}") for ch in ("x", "y") for i in range(10)]
        self.sigma = self.noise = np.ones(20)

    def in_noise_floors(self, r):
        return r


class _Tolerance:
    members = 0

    def threshold(self, target):
        return 2.0


class _Replayer:
    simulations = 0


def _diagnosis(residuals: dict) -> Diagnosis:
    d = Diagnosis.__new__(Diagnosis)
    d.t_test = d.t_test_all = d.t_map = d.t_train = _Target()
    d.tolerance, d.replayer, d.workers, d.log = _Tolerance(), _Replayer(), 1, lambda m: None
    d.whiten = None
    d.val_gaps, d.val_threshold = attribution.BaselineGaps(1.0, 1.0, 1.0), 1.0
    d._residuals = residuals
    # the test runs judge every model on the hand-made target (no tolerance of its own)
    d._confirming = lambda named: d.t_test
    return d


def _fit(label: str) -> Fit:
    return Fit(Spec([], [], {}), np.zeros(0), [label], 0.0, 20, np.zeros(0))


@pytest.fixture
def by_label(monkeypatch):
    def install(residuals):
        monkeypatch.setattr(attribution, "evaluate",
                            lambda replayer, target, parts, workers=1: residuals[parts[0] if parts else "nominal"])
        return _diagnosis(residuals)
    return install


def _verdict(d: Diagnosis):
    split = Split([], [], [])
    return d._result(split, _fit("recal"), _fit("final"), [], [], ["door_gasket"], [], [], [], [], 0.0).verdict


def test_an_effect_that_does_not_help_on_the_test_runs_is_not_named(by_label):
    # recalibration alone is within the threshold; the selected effect makes the test runs worse
    d = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 1.5), "final": np.full(20, 1.6)})
    v = _verdict(d)
    assert v.status == "no_gap" and v.effects == [] and v.not_confirmed == ["door_gasket"]
    assert v.selection_test_gain < 0 and "door_gasket" in v.reason
    assert v.gap_after == v.gap_recalibrated


def test_a_refuted_effect_leaves_the_gap_unexplained_when_recalibration_does_not_close_it(by_label):
    short = np.full(20, 5.0 * (1 - MIN_GAIN / 2))
    d = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 5.0), "final": short})
    v = _verdict(d)
    assert v.status == "unexplained" and v.effects == [] and v.not_confirmed == ["door_gasket"]


def test_an_effect_the_test_runs_confirm_is_named(by_label):
    d = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 5.0), "final": np.full(20, 1.0)})
    v = _verdict(d)
    assert v.status == "explained" and v.effects == ["door_gasket"] and v.not_confirmed == []
    d = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 5.0), "final": np.full(20, 3.0)})
    v = _verdict(d)
    assert v.status == "partially_explained" and v.effects == ["door_gasket"]


def _pair_verdict(d: Diagnosis):
    """The verdict on door_gasket + cabinet_compliance selected on the validation runs, the
    residual of door_gasket alone labelled "first"."""
    d._named_params = lambda f, selected: ([], [])
    split = Split([], [], [])
    return d._result(split, _fit("recal"), _fit("final"), [], [], ["door_gasket", "cabinet_compliance"], [], [],
                     [], [], 0.0, lambda: _fit("first")).verdict


def test_a_second_effect_must_earn_its_place_on_the_test_runs_beyond_the_first_alone(by_label):
    # together they shrink the test gap by 52 % beyond recalibration, but 50 % of it is the first's
    barely = np.full(20, 2.5 * (1 - MIN_GAIN / 2))
    d = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 5.0), "first": np.full(20, 2.5),
                  "final": barely})
    v = _pair_verdict(d)
    assert v.effects == ["door_gasket"] and v.not_confirmed == ["cabinet_compliance"]
    assert v.second_test_gain == pytest.approx(MIN_GAIN / 2)
    assert v.selection_test_gain == pytest.approx(0.5) and v.gap_after == 2.5
    assert v.status == "partially_explained"
    assert v.reason.startswith("cabinet_compliance, added on top of door_gasket on the validation runs, shrinks the "
                               "test-run gap beyond door_gasket alone by 5 % (named from 10 %); door_gasket shrinks")
    # a second effect that does earn it stays named
    d = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 5.0), "first": np.full(20, 2.5),
                  "final": np.full(20, 1.0)})
    v = _pair_verdict(d)
    assert v.effects == ["door_gasket", "cabinet_compliance"] and v.not_confirmed == []
    assert v.second_test_gain == pytest.approx(0.6) and v.status == "explained"


def test_when_the_first_alone_is_refuted_too_nothing_is_named_and_both_are_listed(by_label):
    d = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 5.0), "first": np.full(20, 4.9),
                  "final": np.full(20, 4.8)})
    v = _pair_verdict(d)
    assert v.effects == [] and v.not_confirmed == ["door_gasket", "cabinet_compliance"]
    assert v.status == "unexplained" and "door_gasket won on the validation runs but shrinks" in v.reason
    assert v.gap_after == v.gap_recalibrated


def test_the_test_runs_weigh_each_feature_by_the_larger_of_the_nominal_and_the_named_models_tolerance(
        monkeypatch):
    # the named model's own ensemble moves its "x" feature far more than the nominal one's (a mode
    # brought near the running speed), and its "y" feature less
    keys = [("r1", "steady", "x", "order1_amp"), ("r1", "steady", "y", "order1_amp")]
    nominal, own = {keys[0]: 1.0, keys[1]: 4.0}, {keys[0]: 30.0, keys[1]: 2.0}
    d = Diagnosis.__new__(Diagnosis)
    d.tolerance = SimpleNamespace(sigma=lambda: nominal)
    d.split = SimpleNamespace(test=[SimpleNamespace(run_id="r1")])
    d.replayer, d.mapper = None, None
    d.t_test = SimpleNamespace(runs=d.split.test, keys=keys, noise=np.array([3.0, 3.0]))
    d.loaded = SimpleNamespace(features={"r1": {k[1:]: 0.0 for k in keys}}, fit_features=None)
    seen = {}

    def own_ensemble(replayer, runs, mapper, members, parts):
        seen["parts"] = parts
        return SimpleNamespace(sigma=lambda: own)
    monkeypatch.setattr(attribution, "ensemble", own_ensemble)
    target = d._confirming(_fit("named"))
    assert seen["parts"] == ["named"] and target.keys == keys
    assert target.sigma == pytest.approx([math.hypot(3.0, 30.0), math.hypot(3.0, 4.0)])


def _named(monkeypatch, values: dict):
    """Diagnosis._named with training refits that keep their fit and parameters made by hand:
    ``values`` {effect: [(value, stderr), ...]}, null 0, range [-1, 1], uncorrelated."""
    d = _diagnosis({})
    monkeypatch.setattr(d, "_on_train", lambda fits: fits, raising=False)

    def named_params(f, selected):
        params = [NamedParam(e, f"{e}_{i}", v, se, 0.0, 0.0, -1.0, 1.0, 0.0)
                  for e in selected for i, (v, se) in enumerate(values[e])]
        return params, null_tests(params, np.diag([q.stderr ** 2 for q in params]), list(range(len(params))))
    monkeypatch.setattr(d, "_named_params", named_params, raising=False)
    fits = {("a",): _fit("a"), ("b",): _fit("b"), ("a", "b"): _fit("a+b"), ("b", "a"): _fit("b+a")}
    return lambda selected: d._named(_fit("recal"), fits, selected)


def test_an_effect_whose_parameters_cannot_be_told_jointly_from_their_null_is_not_named(monkeypatch):
    named = _named(monkeypatch, {"a": [(0.3, 0.1), (0.01, 0.1)], "b": [(0.15, 0.1), (-0.1, 0.1)]})
    # one parameter far enough from its null is enough to name it (chi-square 9.01 on 2)
    _, final, kept, params, refused, tests = named(["a"])
    assert kept == ["a"] and refused == [] and final.parts == ["a"] and len(params) == 2
    assert [(t.effect, t.holds_null) for t in tests] == [("a", False)]
    # b stands 1.5 and 1 standard errors off (chi-square 3.25 on 2): the calibrated model is the
    # recalibrated one, and b's parameters go to the report as refused
    _, final, kept, params, refused, tests = named(["b"])
    assert kept == [] and final.parts == ["recal"] and params == []
    assert [(q.effect, q.value) for q in refused] == [("b", 0.15), ("b", -0.1)]
    assert [(t.effect, t.holds_null) for t in tests] == [("b", True)]
    # a second effect that cannot be told from no effect leaves the first alone, refitted
    _, final, kept, params, refused, tests = named(["a", "b"])
    assert kept == ["a"] and {q.effect for q in refused} == {"b"} and final.parts == ["a"]
    assert {q.effect for q in params} == {"a"} and [t.effect for t in tests] == ["a", "b"]
    # the second effect was judged on top of the first: without it, neither is named
    _, final, kept, params, refused, tests = named(["b", "a"])
    assert kept == [] and {q.effect for q in refused} == {"b"} and final.parts == ["recal"] and params == []


def test_when_the_first_effect_cannot_be_told_from_no_effect_the_next_significant_one_is_tried(monkeypatch,
                                                                                                  by_label):
    d, said = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 1.5)}), []
    d.log = said.append
    refitted = []

    def on_train(fits):
        refitted.extend(f.parts[0] for f in fits)
        return fits
    monkeypatch.setattr(d, "_on_train", on_train, raising=False)
    d.t_val = None
    monkeypatch.setattr(attribution, "statistic", lambda target, r: 0.0)    # nothing left for a second effect
    values = {"a": (0.1, 1.0), "b": (0.2, 1.0), "c": (5.0, 1.0), "weak": (9.0, 1.0)}

    def named_params(f, selected):
        params = [NamedParam(e, "k", *values[e][:2], 0.0, 0.0, -10.0, 10.0, 0.0) for e in selected]
        return params, null_tests(params, np.eye(len(params)), list(range(len(params))))
    monkeypatch.setattr(d, "_named_params", named_params, raising=False)

    def ranked(*names):
        out = [_candidate(n, 1, 100.0 * 3 ** i, significant=n != "weak") for i, n in enumerate(names)]
        for c in out:
            c.fit = _fit(c.name)
        return out
    # a (0.1 standard errors off its null) and b (0.2) are refused in turn, c is named
    cands = ranked("a", "b", "weak", "c")
    c = d._choose(_fit("recal"), cands, cands)
    assert c.named == c.selection.effects == ["c"] and c.final_fit.parts == ["c"]
    assert [q.effect for q in c.params] == ["c"]
    assert [q.effect for q in c.refused] == ["a", "b"] and [t.effect for t in c.tests] == ["a", "b", "c"]
    assert said.count("the next significant candidate is tried in place of a") == 1
    # the baseline is refitted on the training runs once, not once per candidate tried
    assert refitted == ["recal", "a", "b", "c"]
    # never a candidate that is not significant: with b refused, nothing is named
    cands = ranked("a", "b", "weak")
    c = d._choose(_fit("recal"), cands, cands)
    assert c.named == [] and c.params == [] and c.final_fit is c.recal_final
    assert [q.effect for q in c.refused] == ["a", "b"]
    v = d._result(Split([], [], []), c.recal_final, c.final_fit, cands, [], [], [], [], [], c.refused, 0.0).verdict
    assert v.indistinct == ["a", "b"] and "a, then b won the selection" in v.reason


def _drift(value: tuple[float, float]) -> list[NamedParam]:
    return [NamedParam("damper_drift", name, v, 1.0, 0.0, 0.0, -10.0, 10.0, 0.0)
            for name, v in zip(("viscous", "stribeck"), value)]


def test_the_null_test_sees_two_parameters_that_trade_against_each_other():
    # each 1.4 standard errors from its null: the intervals, one at a time, hold it
    params = _drift((1.4, 1.4))
    assert all(q.interval[0] < q.null < q.interval[1] for q in params)
    uncorrelated = np.eye(2)
    trading = np.array([[1.0, -0.96], [-0.96, 1.0]])
    (alone,) = null_tests(params, uncorrelated, [0, 1])
    assert alone.holds_null and alone.chi2 == pytest.approx(2 * 1.4 ** 2)
    # the fit trades one against the other, so both off the same way is far from the null ...
    (together,) = null_tests(params, trading, [0, 1])
    assert together.chi2 == pytest.approx(2 * 1.4 ** 2 / 0.04) and not together.holds_null
    # ... and off opposite ways along the trade is not
    (along,) = null_tests(_drift((1.4, -1.4)), trading, [0, 1])
    assert along.holds_null
    # one parameter: the interval test itself (+- 2 standard errors)
    for z, holds in ((1.99, True), (2.01, False)):
        (one,) = null_tests(_drift((z,))[:1], np.eye(1), [0])
        assert one.holds_null is holds
    # an unknown covariance cannot tell an effect from none
    (unknown,) = null_tests(params, np.full((2, 2), np.nan), [0, 1])
    assert unknown.holds_null


def test_the_null_test_keeps_a_well_determined_parameter_beside_one_with_a_huge_error():
    # a delay 17 standard errors off its null beside a time constant stuck at its bound, whose
    # error is 1e8 s: the distance is the delay's, whatever the other's scale
    params = [NamedParam("sensor_dynamics", "tau", 0.0, 6e8, 0.0, 0.0, 0.0, 0.03, 0.0),
              NamedParam("sensor_dynamics", "delay", 2.1e-3, 1.2e-4, 0.0, 0.0, 0.0, 0.05, 0.0)]
    cov = np.array([[3.6e17, 1e3], [1e3, 1.44e-8]])
    (t,) = null_tests(params, cov, [0, 1])
    assert t.chi2 == pytest.approx((2.1e-3 / 1.2e-4) ** 2, rel=1e-3) and not t.holds_null
    # a parameter known exactly stands infinitely far from its null, or on it
    exact = [NamedParam("e", "k", 0.5, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0),
             NamedParam("e", "m", 1.0, 1.0, 0.0, 0.0, 0.0, 2.0, 0.0)]
    assert null_tests(exact, np.diag([0.0, 1.0]), [0, 1])[0].chi2 == math.inf
    exact[0].value = 0.0
    assert null_tests(exact, np.diag([0.0, 1.0]), [0, 1])[0].chi2 == pytest.approx(1.0)


def test_the_parameter_covariance_has_the_fits_correlation_the_larger_variance_and_model_form_on_top():
    jac = np.array([[1.0, 1.0], [1.0, 0.0], [0.0, 1.0]])
    own = np.linalg.inv(jac.T @ jac)
    corr = own[0, 1] / math.sqrt(own[0, 0] * own[1, 1])
    shifts = np.array([[0.3, 0.0], [-0.3, 0.0]])
    cov = attribution.param_covariance(jac, np.array([2.0, 1.0]), shifts)
    assert cov[0, 0] == pytest.approx(4.0 + 0.09) and cov[1, 1] == pytest.approx(1.0)
    assert cov[0, 1] == pytest.approx(corr * 2.0) and corr < 0
    assert attribution.param_covariance(None, np.array([2.0, 1.0]), None) == pytest.approx(np.diag([4.0, 1.0]))


def test_a_verdict_says_which_effect_could_not_be_told_from_no_effect(by_label):
    d = by_label({"nominal": np.full(20, 10.0), "recal": np.full(20, 1.5)})
    refused = [NamedParam("b", "b_0", 0.15, 0.1, 0.0, 0.0, -1.0, 1.0, 0.0)]
    v = d._result(Split([], [], []), _fit("recal"), _fit("recal"), [], [], [], [], [], [], refused, 0.0).verdict
    assert v.status == "no_gap" and v.effects == [] and v.indistinct == ["b"] and v.indistinct_params == refused
    assert "b won the selection" in v.reason and "cannot be told jointly from their null" in v.reason


class _Effect:
    def __init__(self, eid):
        self.id, self.params = eid, ()

    def null_params(self):
        return {}


def _second_stage(monkeypatch, polished_chi2: float):
    """Diagnosis._second with fits made by hand: the first effect's fit has chi-square 10, one
    more polish of it ``polished_chi2``; returns (reference, what each pair was judged against)."""
    d = _diagnosis({})
    d.effects, d.recal, d.t_fit, d.t_val = {"a": _Effect("a"), "b": _Effect("b")}, _Effect("recal"), None, None
    d.mapper = lambda f, xs: [f(x) for x in xs]
    first = Fit(Spec([], [], {}), np.zeros(0), [(_Effect("a"), {})], 10.0, 20, np.zeros(0))
    polished = Fit(Spec([], [], {}), np.zeros(0), [(_Effect("a polished"), {})], polished_chi2, 20, np.zeros(0))
    monkeypatch.setattr(d, "_fit", lambda target, spec, base=None, polish=False, spread=False:
                        polished if polish else first, raising=False)
    monkeypatch.setattr(attribution, "evaluate", lambda replayer, target, parts, workers=1: np.full(4, 2.0))
    monkeypatch.setattr(attribution, "probe_start", lambda replayer, target, spec, eff: spec)
    judged = []

    def score(effects, f, ref_fit, ref_val, p, ref_jac_val):
        judged.append(ref_fit)
        return attribution.Candidate(effects, f, p, ref_val, 0.0, 0.0, 1.0, 0.0, False, 0.0, np.zeros(0), 1.0, None)
    monkeypatch.setattr(d, "_score", score, raising=False)
    monkeypatch.setattr(d, "_judge", lambda scored: None, raising=False)
    monkeypatch.setattr(d, "_polish", lambda scored, ref_fit, ref_val, ref_jac_val: scored, raising=False)
    monkeypatch.setattr(d, "log", lambda m: None, raising=False)
    best = attribution.Candidate(("a",), first, 0, np.full(4, 3.0), 0.0, 0.0, 3.0, 0.5, False, 0.5, np.zeros(0),
                                 3.0, None)
    ref, _ = d._second(best, ["b"])
    return ref, judged


def test_a_second_effect_is_judged_against_the_first_polished_once_more(monkeypatch):
    # the pair fits go on converging the first effect: its reference must have had that chance
    ref, judged = _second_stage(monkeypatch, polished_chi2=6.0)
    assert list(ref.values()) == ["a polished"] and [list(f.values()) for f in judged] == [["a polished"]]
    # a polish that does not improve leaves the first fit as it was
    ref, judged = _second_stage(monkeypatch, polished_chi2=12.0)
    assert list(ref.values()) == ["a"] and [list(f.values()) for f in judged] == [["a"]]


def _candidate(name: str, n_params: int, chi2_val: float, significant: bool = True):
    r_val = np.full(100, math.sqrt(chi2_val / 100))
    c = attribution.Candidate((name,), None, n_params, r_val, 0.0, 0.0, math.sqrt(chi2_val), 0.5, False, 0.5,
                              np.zeros(0), math.sqrt(chi2_val), None)
    c.fails = () if significant else ("p_value",)
    return c


def test_of_candidates_the_data_cannot_tell_apart_the_one_with_fewest_parameters_is_named():
    d, said = _diagnosis({}), []
    d.log = said.append
    best, close, far, close_weak = (_candidate("three", 3, 100.0), _candidate("one", 1, 102.0),
                                    _candidate("other", 1, 300.0), _candidate("noise", 1, 101.0, significant=False))
    chosen, ambiguous = d._simplest(best, [best, close, far, close_weak])
    assert chosen is close and ambiguous == ["three"]
    assert said == ["one is named: the validation runs cannot tell it from three, and it has fewer parameters"]
    # a candidate the F test tells apart is no alternative, however simple
    chosen, ambiguous = d._simplest(best, [best, far])
    assert chosen is best and ambiguous == []
    # equal parameter counts: the lower validation gap stays named
    twin = _candidate("twin", 3, 101.0)
    chosen, ambiguous = d._simplest(best, [best, twin])
    assert chosen is best and ambiguous == ["twin"] and len(said) == 1


class _Linear:
    """An effect with two parameters of range [-5, 5] and null 0, for fits made by hand."""
    id = "lin"
    params = tuple(Param(n, -5.0, 5.0, 0.0, "-", 1.0) for n in ("c", "k"))


def test_candidates_are_ranked_on_every_training_run_each_predicted_by_the_others():
    # a straight line over two fit runs and one validation run; the fit on the fit runs, then
    # every training run predicted by the fit on the other two: for a linear model the exact
    # leave-one-run-out refit
    rng = np.random.default_rng(8)
    t = np.linspace(0.0, 1.0, 15)
    jac_run = np.stack([np.ones_like(t), t], axis=1)
    y = {g: 0.5 + slope * t + 0.02 * rng.standard_normal(len(t)) for g, slope in (("a", 1.0), ("b", 1.4), ("c", 0.7))}
    jac_fit = np.vstack([jac_run, jac_run])
    x = np.linalg.lstsq(jac_fit, np.r_[y["a"], y["b"]], rcond=None)[0]
    f = Fit(Spec([_Linear()], ["lin"], {"lin": {"c": 0.0, "k": 0.0}}), x, [], 0.0, 30, np.zeros(2), jac_fit,
            jac_fit @ x - np.r_[y["a"], y["b"]])
    r_val = jac_run @ x - y["c"]
    d = _diagnosis({})
    d.t_fit = SimpleNamespace(keys=[(g, "steady", "ch", i) for g in "ab" for i in range(len(t))])
    d.t_val = SimpleNamespace(keys=[("c", "steady", "ch", i) for i in range(len(t))])
    exact = []
    for g in "abc":
        others = [h for h in "abc" if h != g]
        xg = np.linalg.lstsq(np.vstack([jac_run] * 2), np.r_[y[others[0]], y[others[1]]], rcond=None)[0]
        exact.append(jac_run @ xg - y[g])
    d.split = SimpleNamespace(cross_validates=True)
    assert d._cross_validated_gap(f, r_val, jac_run) == pytest.approx(attribution.gap(np.concatenate(exact)))
    # no separate validation run: no validation Jacobian, and the validation gap ranks
    d.split = SimpleNamespace(cross_validates=False)
    assert d._validation_jacobian(f, r_val, None) is None
    assert d._cross_validated_gap(f, r_val, None) == attribution.gap(r_val)


def test_every_candidate_the_data_can_tell_from_the_first_is_tried_as_the_second():
    def scored(name, val_gap):
        return SimpleNamespace(name=name, val_gap=val_gap)
    ranked = [scored(n, g) for n, g in (("a", 1.0), ("b", 1.1), ("c", 1.2), ("d", math.nan), ("e", 1.3),
                                        ("f", 1.4), ("g", 1.5), ("h", 1.6))]
    # far more than a few: the last-ranked alone may be what the first leaves
    assert second_tries(ranked, ranked[1], ["c"]) == ["a", "e", "f", "g", "h"]
