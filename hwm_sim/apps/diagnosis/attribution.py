"""Where, which and how far: localisation, attribution and test-run shrink of the sim-to-real gap.

1. Split the runs three ways (:func:`default_split`): **test** runs no choice uses, and the
   training runs, themselves split into **fit** runs (parameters are fitted there) and
   **validation** runs (every selection step is scored there).  The noise floor is pooled
   over the training runs only.
2. Model-form tolerance (:mod:`.tolerance`): residuals are weighed by noise and the declared
   tolerance together, in fits, tests and the verdict.
3. Recalibration baseline: the nominal parameters alone fitted on the fit runs.
4. Every candidate fitted with the baseline on the fit runs, scored on the validation runs,
   and ranked by its cross-validated gap over every training run (each predicted by the fit
   on the others, linearised: :func:`cross_validated_residual`).  Significant when, after a
   Holm correction over the candidates, both the fit-run and the validation improvement over
   the baseline pass an F test, the validation gap shrinks by at least ``MIN_GAIN`` beyond the
   baseline's (``STRONG_MIN_GAIN`` for a candidate whose fit-run gain is ``STRONG_FIT_MARGIN``
   times its model-form bar: :attr:`Candidate.min_gain`), and the fit-run gain beats what the
   candidate gains on model form alone (:meth:`Diagnosis._model_form_gains`,
   :func:`model_form_bar`), both gains taken with the declared model form as a covariance
   (:class:`~.tolerance.Whitening`).  An effect whose fitted parameters sit at their null is
   never named.  Candidates whose validation fit cannot be told from the best-ranked one's (F
   test at ``AMBIGUITY_P``) are reported together as ambiguous, and the one of them with the
   fewest parameters is named (:meth:`Diagnosis._simplest`).
5. Forward selection: only while the chosen effect leaves a validation residual beyond noise
   plus tolerance, every other candidate not ambiguous with it is tried on top of it and
   kept under the same tests against the one-effect model, on the validation runs.  That
   reference is the chosen effect's fit polished once more: the pair fits go on converging
   the first effect's parameters, which must not count for the second.
6. The selected model (and the baseline alone) is refitted on all training runs; its
   parameters carry the standard error of that fit or, if larger, how far the training runs
   disagree on them (:func:`run_jackknife_stderr`), combined with how far model form moves
   them (:meth:`Diagnosis._named_params`).  An effect whose parameters the data cannot tell
   jointly from their null is not named (:class:`NullTest`, :meth:`Diagnosis._named`).  The
   test runs then give the reported before/after and the verdict status (:class:`Verdict`);
   they confirm the selection or take it back, last effect first, never make it: a second
   effect that does not shrink the test-run gap beyond the first effect alone by ``MIN_GAIN``
   is not named, and nor is an effect (or pair) that does not shrink it beyond recalibration
   by as much.  Both compare gaps weighed by the larger of the nominal model's tolerance and
   the named model's own (:meth:`Diagnosis._confirming`).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from scipy.stats import chi2 as chi2_dist
from scipy.stats import f as f_dist
from scipy.stats import norm

from hwm_sim.apps.diagnosis.bounded_lsq import BoundedLsq
from hwm_sim.apps.diagnosis.effects import EffectError
from hwm_sim.apps.diagnosis.effects.builtin import Recalibration
from hwm_sim.apps.diagnosis.features import pooled_floor
from hwm_sim.apps.diagnosis.fit import Fit, Spec, Target, evaluate, fit, jacobian, probe_start
from hwm_sim.apps.diagnosis.replay import Replayer
from hwm_sim.apps.diagnosis.tolerance import (
    MEMBERS,
    SEED,
    Tolerance,
    Whitening,
    ensemble,
    linearised,
    statistic,
    whitening,
)
from hwm_sim.apps.errors import UsageError
from hwm_sim.core.batch import run_batch

ALPHA = 0.01
MIN_GAIN = 0.10
# A candidate whose fit-run gain is at least STRONG_FIT_MARGIN times its model-form bar has shown
# on the fit runs that model form alone cannot give it that gain; the one validation run then
# need only show it carries over, from STRONG_MIN_GAIN: a small true effect gains little of a
# residual that model form dominates.  The test runs still confirm from MIN_GAIN
# (docs/diagnosis.md 3c, step 3).
STRONG_FIT_MARGIN = 3.0
STRONG_MIN_GAIN = 0.05
AMBIGUITY_P = 0.05
POLISH = 2
POLISH_EVALUATIONS = 16
BOOTSTRAP = 200
# a parameter this close to a bound (fraction of its range) is reported as at the bound
AT_BOUND = 1e-3
# reported parameter interval: +- this many standard errors
INTERVAL_SE = 2.0
# an effect is told from no effect at the confidence that +- INTERVAL_SE standard errors give
# one parameter (0.954)
NULL_LEVEL = float(chi2_dist.cdf(INTERVAL_SE ** 2, 1))
# family-wise chance that some candidate beats the model-form gate on pure model form
MODEL_FORM_ALPHA = 0.05
STATUSES = ("no_gap", "explained", "partially_explained", "unexplained")
# the tests of significance (3c step 3 of docs/diagnosis.md) a candidate can fail, as report.json
# names them and as report.md words them
FAILS = {"p_value": "p", "min_gain": "validation gain", "at_null": "at its null", "model_form": "model-form bar"}


def gap(r: np.ndarray) -> float:
    """RMS of normalised residuals: 1.0 = the model is as close as the noise (and tolerance) allows."""
    return float(math.sqrt(np.mean(r * r))) if len(r) else math.nan


@dataclass
class Split:
    """Which runs do what: parameters are fitted on ``fit``, choices scored on ``validation``,
    the final model refitted on ``train`` (= fit + validation), the verdict measured on ``test``."""
    fit: list
    validation: list
    test: list
    notes: list[str] = field(default_factory=list)

    @property
    def train(self) -> list:
        return self.fit + [r for r in self.validation if r not in self.fit]

    @property
    def cross_validates(self) -> bool:
        """The validation runs are runs the parameters are not fitted on (not so with one
        training run, which is both)."""
        val_ids = {r.run_id for r in self.validation}
        return bool(val_ids) and not val_ids & {r.run_id for r in self.fit}


def _every_third(runs) -> tuple[list, list]:
    """(others, every third run from the second on) in the order of speed, unbalance z, run_id:
    the picked runs lie inside the others' speed range."""
    order = sorted(runs, key=lambda r: (r.run_info["speed_setpoint_rad_s"], r.run_info["unbalance"]["z_m"],
                                        r.run_id))
    picked = [r for i, r in enumerate(order) if i % 3 == 1]
    return [r for r in order if r not in picked], picked


def default_split(runs, heldout=None) -> Split:
    """Test runs: ``heldout`` if declared, else every third run (2 of 6, 4 of 12, 1 of 2 or 3);
    validation runs: every third of the training runs the same way (1 of 2..4, 3 of 8)."""
    notes = []
    test = []
    if heldout:
        ids = {r.run_id for r in runs}
        unknown = sorted(set(heldout) - ids)
        if unknown:
            raise UsageError(f"--heldout: run(s) {', '.join(unknown)} are not in the data set "
                             f"(its runs: {', '.join(sorted(ids))})")
        test = [r for r in runs if r.run_id in heldout]
        if len(test) == len(runs):
            raise UsageError("--heldout holds out every run of the data set; leave at least one for training")
    if len(runs) < 2:
        notes.append(f"only {len(runs)} usable run: no test split is possible, so every score below is "
                     "in-sample (it shows fit, not prediction)")
        return Split(list(runs), list(runs), list(runs), notes)
    if test:
        train = [r for r in runs if r not in test]
    else:
        train, test = _every_third(runs)
    if len(train) < 2:
        notes.append("one training run: the selection is scored on the run it was fitted on (no validation "
                     "run), so it is in-sample; the test run is still untouched")
        return Split(train, train, test, notes)
    fit_runs, validation = _every_third(train)
    return Split(fit_runs, validation, test, notes)


def _leave_one_run_out(jac: np.ndarray, residual: np.ndarray, run_of,
                       bounds=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """For every run g: (its rows, the parameter move of the fit on the other runs), the move one
    Gauss-Newton step from the solution (residual and Jacobian there; no new simulation), kept
    within ``bounds`` (lower, upper arrays of the move) if given."""
    run_of = np.asarray(run_of)
    runs = sorted(set(run_of.tolist()))
    if len(runs) < 2 or not jac.shape[1]:
        return []
    out = []
    for g in runs:
        keep = run_of != g
        if bounds is None:
            move = -np.linalg.pinv(jac[keep]) @ residual[keep]
        else:
            lower, upper = bounds
            span = np.maximum(upper - lower, 1e-300)
            move = BoundedLsq(jac[keep] * span, lower / span, upper / span).move(residual[keep]) * span
        out.append((~keep, move))
    return out


def cross_validated_residual(jac: np.ndarray, residual: np.ndarray, run_of, bounds) -> np.ndarray:
    """Every run's residual as the fit on the other runs predicts it (leave one run out,
    linearised at the solution: :func:`_leave_one_run_out` within the parameters' ranges)."""
    out = residual.copy()
    for rows, move in _leave_one_run_out(jac, residual, run_of, bounds):
        out[rows] = residual[rows] + jac[rows] @ move
    return out


def run_jackknife_stderr(jac: np.ndarray, residual: np.ndarray, run_of) -> np.ndarray:
    """Jackknife standard error over runs of a least-squares fit (residual and Jacobian at its
    solution, ``run_of`` the run of every row): each run left out in turn, the parameters move
    by one Gauss-Newton step of the fit on the others (no new simulation).  Model form pulls a
    parameter differently under each run's conditions (speed, load), so this sees a model form
    the declared tolerance underrates; the fit's own error cannot, its residuals being taken as
    independent."""
    folds = _leave_one_run_out(jac, residual, run_of)
    if not folds:
        return np.zeros(jac.shape[1])
    moves = np.array([move for _, move in folds])
    g = len(folds)
    return np.sqrt((g - 1) / g * np.sum((moves - moves.mean(axis=0)) ** 2, axis=0))


def _f_pvalue(chi2_0: float, chi2_1: float, p: int, dof: int) -> float:
    if chi2_1 >= chi2_0 or dof <= 0 or p <= 0:
        return 1.0
    return float(f_dist.sf(((chi2_0 - chi2_1) / p) / max(chi2_1 / dof, 1e-300), p, dof))


def holm(pvalues: list[float]) -> list[float]:
    """Holm step-down adjusted p-values."""
    order = np.argsort(pvalues)
    m = len(pvalues)
    adjusted, running = [1.0] * m, 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        adjusted[i] = running
    return adjusted


def _bootstrap_gap(r: np.ndarray, seed: int = 0) -> tuple[float, float]:
    if not len(r):
        return math.nan, math.nan
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(r), (BOOTSTRAP, len(r)))
    g = np.sqrt(np.mean(r[idx] ** 2, axis=1))
    return float(np.percentile(g, 16)), float(np.percentile(g, 84))


def per_channel(target: Target, r: np.ndarray) -> dict[str, float]:
    """RMS gap per channel of a residual of ``target``."""
    out: dict[str, list[float]] = {}
    for key, v in zip(target.keys, r):
        out.setdefault(key[2], []).append(v)
    return {ch: gap(np.array(v)) for ch, v in out.items()}


def second_tries(ranked: list[Candidate], best: Candidate, ambiguous: list[str]) -> list[str]:
    """The candidates tried on top of ``best``, in rank order: every other one that the data can
    tell from it and that has a validation gap.  Not only the next few by rank: how an effect
    ranks alone says little of what it adds to another (a door gasket next to a strong cabinet
    compliance ranked last alone at nuisance case 27 of seed 93077)."""
    return [s.name for s in ranked if s is not best and s.name not in ambiguous and math.isfinite(s.val_gap)]


def _second_taken_back(first: str, second: str, second_gain: float) -> str:
    return (f"{second}, added on top of {first} on the validation runs, shrinks the test-run gap beyond {first} "
            f"alone by {100 * second_gain:.0f} % (named from {100 * MIN_GAIN:.0f} %)")


def _why_none(rejected: list[str], test_gain: float, indistinct: list[str], best: Candidate | None,
              lead: str = "") -> str:
    """Why a verdict names no effect, in the words of the report; ``best``: the best-ranked
    candidate, whose shortfall says how near the data came to naming one; ``lead``: why the
    test runs took back a second effect first, ending in "; " (or empty)."""
    if rejected:
        return (f"{lead}{' + '.join(rejected)} won on the validation runs but "
                f"{'shrinks' if len(rejected) == 1 else 'shrink'} the test-run gap beyond recalibration by "
                f"{100 * test_gain:.0f} % (named from {100 * MIN_GAIN:.0f} %), so no effect is named")
    if len(indistinct) == 1:
        return (f"{lead}{indistinct[0]} won the selection, but its parameters cannot be told jointly from their "
                f"null (at {100 * NULL_LEVEL:.1f} % confidence), so no effect is named")
    if indistinct:
        return (f"{lead}{', then '.join(indistinct)} won the selection, but the parameters of each cannot be told "
                f"jointly from their null (at {100 * NULL_LEVEL:.1f} % confidence), so no effect is named")
    if best is None:
        return "no candidate effect is significant"
    return f"no candidate effect is significant (the best ranked, {best.name}, fails on {best.shortfall})"


@dataclass
class Candidate:
    """One variant (recalibration + ``effects``) fitted on the fit runs, scored on validation."""
    effects: tuple[str, ...]
    fit: Fit
    p_extra: int
    r_val: np.ndarray
    p_fit: float
    p_val: float
    val_gap: float
    gain: float                      # 1 - validation gap / the reference model's
    at_null: bool
    fit_gain: float                  # 1 - fit-run gap / the reference model's
    model_form_gains: np.ndarray     # its fit-run gain on each model-form member alone
    # gap over every training run, each predicted by the fit on the others (the validation
    # gap when the split has no separate validation run): what candidates are ranked by
    cv_gap: float
    jac_val: np.ndarray | None       # its Jacobian on the validation runs (None without a separate one)
    model_form_bar: float = math.inf  # what fit_gain must beat (:func:`model_form_bar`)
    p_adjusted: float = 1.0
    fails: tuple[str, ...] = ("unjudged",)   # the keys of FAILS it does not pass (:meth:`Diagnosis._judge`)

    @property
    def significant(self) -> bool:
        return not self.fails

    @property
    def shortfall(self) -> str:
        """The tests it fails, in the words of the report."""
        words = {"p_value": f"p {self.p_adjusted:.2g} after Holm's correction (significant below {ALPHA:g})",
                 "min_gain": f"validation gain {100 * self.gain:.1f} % (named from {100 * self.min_gain:.0f} %)",
                 "at_null": "its parameters at their null",
                 "model_form": (f"fit-run gain {self.fit_gain:.3g}, not above what model form alone gives it "
                                f"({self.model_form_bar:.3g})"),
                 "unjudged": "not judged"}
        return "; ".join(words[k] for k in self.fails)

    @property
    def min_gain(self) -> float:
        """The validation gain it must reach: ``STRONG_MIN_GAIN`` once its fit-run gain is
        ``STRONG_FIT_MARGIN`` times its model-form bar, else ``MIN_GAIN``."""
        strong = 0.0 < self.model_form_bar and self.fit_gain >= STRONG_FIT_MARGIN * self.model_form_bar
        return STRONG_MIN_GAIN if strong else MIN_GAIN

    @property
    def model_form_gain(self) -> float:
        """The largest gain on a model-form member alone."""
        return float(np.max(self.model_form_gains)) if len(self.model_form_gains) else 0.0

    @property
    def name(self) -> str:
        """The effect this candidate adds (the last of ``effects``)."""
        return self.effects[-1]

    @property
    def chi2_val(self) -> float:
        return float(self.r_val @ self.r_val)

    @property
    def p(self) -> float:
        return max(self.p_fit, self.p_val)


@dataclass
class NamedParam:
    """A fitted parameter of a named effect with its uncertainty (final fit on the training runs):
    ``stderr`` combines the fit's own (``stderr_fit``), how far the training runs disagree on it
    (``stderr_runs``, a jackknife over them) and how far declared model form moves it
    (``stderr_model_form``)."""
    effect: str
    name: str
    value: float
    stderr_fit: float
    stderr_runs: float
    stderr_model_form: float
    lo: float
    hi: float
    null: float

    @property
    def stderr(self) -> float:
        # the fit's own error and the runs' disagreement both measure scatter the data show, so
        # the larger stands for both; model form moves the parameter on top of either
        return math.hypot(max(self.stderr_fit, self.stderr_runs), self.stderr_model_form)

    @property
    def interval(self) -> tuple[float, float]:
        half = INTERVAL_SE * self.stderr if math.isfinite(self.stderr) else math.inf
        return max(self.lo, self.value - half), min(self.hi, self.value + half)

    @property
    def at_bound(self) -> str | None:
        tol = AT_BOUND * (self.hi - self.lo)
        for side, bound in (("lo", self.lo), ("hi", self.hi)):
            if bound != self.null and abs(self.value - bound) <= tol:
                return side
        return None


def param_covariance(jac: np.ndarray | None, stderr_data: np.ndarray, shifts: np.ndarray | None) -> np.ndarray:
    """Covariance of a fit's parameters, the matrix of :attr:`NamedParam.stderr`: the data's part
    has the correlation of the fit's own (its Jacobian) and, on the diagonal, the larger of the
    fit's and the runs' variance; model form's part is the second moment of the parameter
    shifts its members cause (rows: members).  Without a Jacobian the parameters are taken as
    uncorrelated."""
    var = np.diag(stderr_data ** 2)
    if jac is not None and jac.shape[1]:
        own = np.linalg.pinv(jac.T @ jac)
        scale = np.sqrt(np.clip(np.diag(own), 1e-300, None))
        var = own / np.outer(scale, scale) * np.outer(stderr_data, stderr_data)
    if shifts is not None and len(shifts):
        var = var + shifts.T @ shifts / len(shifts)
    return var


@dataclass
class NullTest:
    """How far an effect's fitted parameters stand from their null, all together:
    ``chi2`` = d^T C^-1 d, d the parameters' distance from their null and C their covariance
    (:func:`param_covariance`), against the chi-square distribution with one degree of freedom
    per parameter.  For one parameter it is the interval test (+- ``INTERVAL_SE`` standard
    errors); for several it sees what intervals one at a time cannot: two parameters that trade
    against each other in the fit (damper_drift's viscous shift and Stribeck scale, correlated
    -0.96 at nuisance case 17 of seed 52391) each hold their null alone, while together they
    stand far from it."""
    effect: str
    chi2: float
    dof: int

    @property
    def threshold(self) -> float:
        return float(chi2_dist.ppf(NULL_LEVEL, self.dof))

    @property
    def holds_null(self) -> bool:
        """The data cannot tell the effect from no effect (an unknown distance cannot either)."""
        return not self.chi2 > self.threshold


def null_tests(params: list[NamedParam], cov: np.ndarray, index: list[int]) -> list[NullTest]:
    """The :class:`NullTest` of every effect of ``params``; ``index``: each parameter's row in
    ``cov``."""
    out = []
    for e in _effects_of(params):
        rows = [i for i, q in zip(index, params) if q.effect == e]
        d = np.array([q.value - q.null for q in params if q.effect == e])
        out.append(NullTest(e, _standardised_chi2(d, cov[np.ix_(rows, rows)]), len(rows)))
    return out


def _standardised_chi2(d: np.ndarray, c: np.ndarray) -> float:
    """d^T C^-1 d, taken in standard errors and correlations: an effect's parameters differ in
    scale by many orders (seconds, gains, and a parameter at a bound whose error is 1e8), and a
    pseudo-inverse of C itself would drop the well-determined ones (sensor_dynamics at nuisance
    case 38 of seed 61141: its LVDT delay 17 standard errors from its null, yet chi2 7e-43).
    A parameter with no error at all stands infinitely far from its null unless it is on it."""
    if not np.all(np.isfinite(c)):
        return math.nan
    se = np.sqrt(np.clip(np.diag(c), 0.0, None))
    exact = se == 0.0
    if np.any(exact & (d != 0.0)):
        return math.inf
    d, c, se = d[~exact], c[np.ix_(~exact, ~exact)], se[~exact]
    z = d / se
    return float(z @ np.linalg.pinv(c / np.outer(se, se)) @ z)


def _effects_of(params: list[NamedParam]) -> list[str]:
    """The effects ``params`` belong to, each once, in their order."""
    return list(dict.fromkeys(q.effect for q in params))


@dataclass
class Verdict:
    """What the diagnosis concludes, measured on the test runs."""
    status: str
    reason: str
    effects: list[str]
    ambiguous_with: list[str]
    second_ambiguous_with: list[str]
    params: list[NamedParam]
    gap_before: float                 # test runs, noise floors: nominal model as configured
    gap_recalibrated: float           # nominal parameters refitted only
    gap_after: float                  # with the selected effects
    tolerance_gap_recalibrated: float  # the same in noise + tolerance units
    tolerance_gap_after: float
    statistic_recalibrated: float     # tolerance.statistic of the test residual
    statistic_after: float
    threshold: float                  # "explained" when the statistic is at most this
    residual: list[dict]              # where the test residual after the effects lies
    not_confirmed: list[str]          # selected on the validation runs, refuted by the test runs
    selection_test_gain: float        # 1 - confirmation gap with the effects judged last / recalibrated only; NaN: none
    second_test_gain: float           # 1 - confirmation gap with both effects / the first alone; NaN: no second
    # parameters of the effects selected but not named: the data cannot tell them from their null
    indistinct_params: list[NamedParam]
    null_tests: list[NullTest]        # of the named effects and of those not named

    @property
    def indistinct(self) -> list[str]:
        """The effects selected but not named, in selection order."""
        return _effects_of(self.indistinct_params)


class BaselineGaps(NamedTuple):
    """What the candidates are measured against (noise + tolerance units)."""
    nominal_val_gap: float           # validation runs
    recal_val_gap: float
    recal_cv_gap: float              # training runs, each predicted by the fit on the others


@dataclass
class Result:
    """Everything a report is built from."""
    split: Split
    tolerance: Tolerance
    whitening: Whitening             # the model-form gate's metric on the fit runs
    map_target: Target
    nominal_map: np.ndarray
    final_map: np.ndarray
    test_target: Target
    test_all: Target                 # every feature of the test runs (Table 3.2 statistics too)
    nominal_test: np.ndarray          # residuals of test_target (noise + tolerance units)
    recal_test: np.ndarray
    final_test: np.ndarray
    nominal_test_all: np.ndarray      # residuals of test_all
    final_test_all: np.ndarray
    recal_fit: Fit
    final_fit: Fit
    baseline: BaselineGaps
    val_threshold: float
    scored: list[Candidate]
    second: list[Candidate]
    verdict: Verdict
    bootstrap: dict
    notes: list[str]
    simulations: int
    seconds: float


def model_form_bar(gains: np.ndarray, contenders: int) -> float:
    """The fit-run gain a candidate must beat to be more than model form: the upper
    ``1 - MODEL_FORM_ALPHA / contenders`` quantile of its gains on the members (normal fit of
    their mean and spread; Bonferroni over the candidates judged together), and never less than
    the largest member gain.  The bare largest of 24 members is a 1-in-25 bar for one
    candidate; with every candidate judged at once, some candidate clears it far more often (the
    nuisance tier's null data sets at seed 91217: 3 of 5 named an effect)."""
    if not len(gains):
        return 0.0
    z = float(norm.isf(MODEL_FORM_ALPHA / max(1, contenders)))
    return max(float(np.max(gains)), float(np.mean(gains) + z * np.std(gains, ddof=1 if len(gains) > 1 else 0)))


def _scaled_moves(spec: Spec, origin: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(range, lower, upper) of every fitted parameter's move from ``origin`` within its bounds,
    the move in units of its range: what the bounded linear fits work in."""
    lo, hi = spec.bounds()
    span = hi - lo
    return span, (lo - origin) / span, (hi - origin) / span


def _quiet(msg: str) -> None:
    """The log of a copy shipped to a remote worker: its messages have nowhere to go."""


def _group(feature: str) -> str:
    for stem in ("order1", "order2", "order3", "runup_1x", "t32", "orbit"):
        if feature.startswith(stem):
            return stem
    return feature


def localise(target: Target, r: np.ndarray, top: int = 3) -> list[dict]:
    """The largest shares of a residual by channel, by regime and by feature group."""
    total = float(r @ r) or 1.0
    out = []
    for axis, label in ((2, "channel"), (1, "regime"), (3, "feature")):
        acc: dict[str, float] = {}
        for key, v in zip(target.keys, r):
            name = _group(key[axis]) if axis == 3 else key[axis]
            acc[name] = acc.get(name, 0.0) + float(v * v)
        for name, s in sorted(acc.items(), key=lambda kv: -kv[1])[:top]:
            out.append({"by": label, "name": name, "share": s / total})
    return out


@dataclass
class Selection:
    """What the selection on the fit and validation runs chose (3c, steps 3-5)."""
    effects: list[str]                    # the first effect, and a second on top of it
    ambiguous: list[str]                  # what the data cannot tell from the first
    second_ambiguous: list[str]           # ... and from the second
    second: list[Candidate]               # the second-effect tries, scored
    fits: dict                            # every candidate's and try's fit, by its effects


@dataclass
class Chosen:
    """What is named of a :class:`Selection` once the null tests have judged it (3c, step 6)."""
    selection: Selection                  # the last selection made (after refused first effects)
    recal_final: Fit                      # the baseline refitted on every training run
    final_fit: Fit                        # the named effects' model so refitted (the baseline: none)
    named: list[str]                      # the selection's effects that stay named
    params: list[NamedParam]              # their parameters
    refused: list[NamedParam]             # the parameters of every effect refused on the way
    tests: list[NullTest]                 # the named and the refused effects' null tests

    @property
    def ambiguous(self) -> list[str]:
        """What the data cannot tell from the first named effect (none when nothing is named)."""
        return self.selection.ambiguous if self.named else []

    @property
    def second_ambiguous(self) -> list[str]:
        """... and from the second, when both stay named."""
        return self.selection.second_ambiguous if self.named == self.selection.effects else []


class Diagnosis:
    """One diagnosis of a loaded data set; :meth:`run` returns a :class:`Result`."""

    def __init__(self, loaded, cfg, effects: dict, candidates=None, heldout=None, workers: int | None = None,
                 mapper=None, log=None):
        self.loaded, self.cfg, self.effects = loaded, cfg, effects
        self.candidates = list(candidates or effects)
        unknown = [c for c in self.candidates if c not in effects]
        if unknown:
            raise EffectError(f"unknown effect(s) {unknown}; known: {', '.join(effects)}")
        self.workers = workers
        self.mapper = mapper or (lambda fn, jobs: run_batch(fn, jobs, workers))
        self.log = log or (lambda msg: None)
        self.split = default_split(loaded.runs, heldout)
        self.recal = Recalibration()
        self.replayer = Replayer(cfg.simulation.model)

    def __getstate__(self):
        # the candidate fits are shipped to Dask workers with this object: the mapper (it holds
        # the Dask client) and the log (it writes here) stay behind
        state = dict(self.__dict__)
        state["mapper"], state["log"] = None, _quiet
        return state

    def _fit(self, target: Target, spec: Spec, base: Fit | None = None, polish: bool = False,
             spread: bool = False) -> Fit:
        """``spread``: the fit's simulations spread over every worker, for a fit that nothing runs
        beside or one of the two or three that the mapper runs at once (the polishes, the refits on
        the training runs): those seldom end together, and one worker each left the last of
        them on one core for 10-15 s of a 6-run diagnosis.  The many screening fits take one
        worker each."""
        workers = self.workers if spread else 1
        if polish:
            return fit(self.replayer, target, spec, workers=workers, max_evaluations=POLISH_EVALUATIONS)
        return fit(self.replayer, target, spec, workers=workers, known_columns=None if base is None else base.jac)

    def _score(self, effects: tuple, f: Fit, ref_fit: Fit, ref_val: np.ndarray, p_extra: int,
               ref_jac_val: np.ndarray | None) -> Candidate:
        r_val = evaluate(self.replayer, self.t_val, f.parts)
        jac_val = self._validation_jacobian(f, r_val, ref_jac_val)
        chi2_v, chi2_v0 = float(r_val @ r_val), float(ref_val @ ref_val)
        chi2_ref = self._generalised_chi2(ref_fit)
        own = [(q, v) for (e, q), v in zip(f.spec.params(), f.x) if e.id == effects[-1]]
        at_null = all(abs(v - q.null) <= AT_BOUND * (q.hi - q.lo) for q, v in own)
        return Candidate(effects, f, p_extra, r_val,
                         p_fit=_f_pvalue(ref_fit.chi2, f.chi2, p_extra, f.n - len(f.x)),
                         p_val=_f_pvalue(chi2_v0, chi2_v, p_extra, len(r_val)), val_gap=gap(r_val),
                         gain=1.0 - gap(r_val) / max(gap(ref_val), 1e-300), at_null=at_null,
                         fit_gain=1.0 - math.sqrt(self._generalised_chi2(f) / max(chi2_ref, 1e-300)),
                         model_form_gains=self._model_form_gains(f, len(f.x) - len(own)),
                         cv_gap=self._cross_validated_gap(f, r_val, jac_val), jac_val=jac_val)

    def _validation_jacobian(self, f: Fit, r_val: np.ndarray, known: np.ndarray | None) -> np.ndarray | None:
        """``f``'s Jacobian on the validation runs at its solution, the first columns ``known``
        (its reference's, as the screening fits reuse them): what cross-validation needs of
        runs the fit did not see.  None when there is no separate validation run or no fit Jacobian."""
        if not self.split.cross_validates or not self._has_fit_jacobian(f):
            return None
        return jacobian(self.replayer, self.t_val, f.spec, f.x, r_val, known)

    def _has_fit_jacobian(self, f: Fit) -> bool:
        """``f`` carries its Jacobian on the fit runs (one column per parameter)."""
        return f.jac is not None and f.jac.shape == (len(self.t_fit.keys), len(f.x))

    def _cross_validated_gap(self, f: Fit, r_val: np.ndarray, jac_val: np.ndarray | None) -> float:
        """The gap of every training run as the fit on the other training runs predicts it
        (:func:`cross_validated_residual`).  One validation run is one speed and one load: a
        candidate that happens to suit it outranks the right one (the 6 x 15 s benchmark of
        seed 58211 read drum_gyroscopic as mass_error so twice).  Leaving each training run out
        in turn scores every candidate on all of them, with no new simulation beyond the
        validation Jacobian."""
        if jac_val is None:
            return gap(r_val)
        lo, hi = f.spec.bounds()
        run_of = [k[0] for k in self.t_fit.keys] + [k[0] for k in self.t_val.keys]
        return gap(cross_validated_residual(np.vstack([f.jac, jac_val]), np.concatenate([f.residual, r_val]),
                                            run_of, (lo - f.x, hi - f.x)))

    def _generalised_chi2(self, f: Fit) -> float:
        """``f``'s fit-run chi-square under noise plus the declared model form as a covariance
        (:class:`~.tolerance.Whitening`), its parameters refitted in that metric within their
        ranges (linearised at its solution).  The fit itself weighs features independently."""
        if f.residual is None or len(f.residual) != len(self.t_fit.keys):
            return f.chi2
        r = self.whiten(f.residual)
        if not len(f.x) or not self._has_fit_jacobian(f):
            return float(r @ r)
        span, lo, hi = _scaled_moves(f.spec, f.x)
        return BoundedLsq(self.whiten(f.jac * span[None, :]), lo, hi).chi2(r)

    def _model_form_gains(self, f: Fit, n_ref: int) -> np.ndarray:
        """The fit-run gain the last effect of ``f`` achieves when the data are one
        tolerance-ensemble member (its deviation from the nominal replay plus a draw of the
        noise) instead of the rig's: the gap of the reference model (``f``'s first ``n_ref``
        parameters) against that of the whole, each a bounded linear least-squares fit through
        ``f``'s Jacobian, parameters moving from their null within their range, residual and
        Jacobian whitened by the model-form covariance (as the data's gain,
        :meth:`_generalised_chi2`).  A wrong effect soaks up a share of any model-form residual;
        the F tests, which take the residual for independent noise, cannot tell that share
        from a real effect, this can.  In the generalised metric a candidate whose signature is
        what part tolerances move together gains little on members, and must gain as little
        on the data; one across them is judged against noise and what the directions leave."""
        t = self.t_fit
        if not self._has_fit_jacobian(f) or n_ref >= len(f.x):
            return np.zeros(0)
        span, lo, hi = _scaled_moves(f.spec, np.array([q.null for _, q in f.spec.params()]))
        jac = self.whiten(f.jac * span[None, :])
        ref, whole = BoundedLsq(jac[:, :n_ref], lo[:n_ref], hi[:n_ref]), BoundedLsq(jac, lo, hi)
        dev = self.tolerance.matrix(t.keys)
        rng = np.random.default_rng(SEED)
        gains = []
        for d in dev:
            r = self.whiten((d + t.noise * rng.standard_normal(len(t.keys))) / t.sigma)
            gains.append(1.0 - math.sqrt(whole.chi2(r) / max(ref.chi2(r), 1e-300)))
        return np.array(gains)

    @staticmethod
    def _judge(scored: list[Candidate]) -> None:
        adjusted = holm([s.p for s in scored]) if scored else []
        for s, p in zip(scored, adjusted):
            s.p_adjusted = p
            s.model_form_bar = model_form_bar(s.model_form_gains, len(scored))
            passed = {"p_value": p < ALPHA, "min_gain": s.gain >= s.min_gain, "at_null": not s.at_null,
                      "model_form": s.fit_gain > s.model_form_bar}
            s.fails = tuple(k for k in FAILS if not passed[k])

    def _polish(self, scored: list[Candidate], ref_fit: Fit, ref_val: np.ndarray,
                ref_jac_val: np.ndarray | None) -> list[Candidate]:
        """Refit the leading candidates (by cross-validated gap) from where screening left them."""
        lead = sorted(scored, key=lambda s: s.cv_gap)[:POLISH]

        def again(s):
            spec = Spec(s.fit.spec.effects, s.fit.spec.free, s.fit.values())
            return self._score(s.effects, self._fit(self.t_fit, spec, polish=True, spread=True), ref_fit, ref_val,
                               s.p_extra, ref_jac_val)

        better = dict(zip([s.effects for s in lead], self.mapper(again, lead)))
        out = [better.get(s.effects, s) for s in scored]
        self._judge(out)
        return out

    def _simplest(self, best: Candidate, others: list[Candidate]) -> tuple[Candidate, list[str]]:
        """The candidate named among ``best`` (the lowest cross-validated gap) and the significant
        ``others`` whose validation fit cannot be told from it, and the rest of that group,
        reported as ambiguous.  The data cannot choose within the group, so the explanation
        with the fewest parameters is named, ties going to the better ranked: a
        many-parameter effect bends to mimic a one-parameter one more easily than the
        reverse."""
        n = len(best.r_val)
        group = [best] + [s for s in others if s is not best and s.significant
                          and _f_pvalue(s.chi2_val, best.chi2_val, 1, n) > AMBIGUITY_P]
        chosen = min(group, key=lambda s: s.p_extra)
        if chosen is not best:
            self.log(f"{chosen.name} is named: the validation runs cannot tell it from {best.name}, "
                     "and it has fewer parameters")
        return chosen, [s.name for s in group if s is not chosen]

    def _targets(self) -> None:
        loaded, split = self.loaded, self.split
        feats = loaded.features
        train_ids = [r.run_id for r in split.train]
        # the floor the test runs are scored against comes from the training runs alone
        noise = pooled_floor(loaded.run_noise, train_ids) if loaded.run_noise else loaded.sigma
        self.log(f"model-form tolerance: replaying {len(loaded.runs)} runs x {MEMBERS} perturbed nominal models")
        self.tolerance = ensemble(self.replayer, loaded.runs, self.mapper, members=MEMBERS)
        tol = self.tolerance.sigma()
        fit_features = loaded.fit_features
        self.t_fit = Target(split.fit, feats, noise, fit_features, tol)
        self.t_val = Target(split.validation, feats, noise, fit_features, tol)
        self.t_train = Target(split.train, feats, noise, fit_features, tol)
        self.t_test = Target(split.test, feats, noise, fit_features, tol)
        self.t_test_all = Target(split.test, feats, noise, None, tol)
        self.t_map = Target(loaded.runs, feats, loaded.sigma, None)
        self.log(f"model-form covariance: replaying {len(split.fit)} fit runs with each elementary part tolerance")
        linear = linearised(self.replayer, split.fit, self.mapper)
        self.whiten = whitening(self.t_fit, linear)
        self.log(f"  {linear.members} directions carry {100 * self.whiten.explained:.0f} % of the fit runs' "
                 "model-form tolerance variance")

    def run(self) -> Result:
        """The whole diagnosis (see the module docstring)."""
        t_start = time.perf_counter()
        split = self.split
        self._targets()
        self.log(f"{len(self.loaded.runs)} runs: {len(split.fit)} fit, {len(split.validation)} validation, "
                 f"{len(split.test)} test; {len(self.t_fit.keys)} fit features")
        recal_spec = Spec([self.recal], [self.recal.id], {self.recal.id: self.recal.null_params()})
        recal_fit = self._fit(self.t_fit, recal_spec, spread=True)
        recal_val = evaluate(self.replayer, self.t_val, recal_fit.parts)
        recal_jac_val = self._validation_jacobian(recal_fit, recal_val, None)
        gaps = self.val_gaps = BaselineGaps(gap(evaluate(self.replayer, self.t_val, [])), gap(recal_val),
                                            self._cross_validated_gap(recal_fit, recal_val, recal_jac_val))
        self.log(f"validation gap nominal {gaps.nominal_val_gap:.3g}, recalibrated {gaps.recal_val_gap:.3g}; "
                 f"cross-validated recalibrated {gaps.recal_cv_gap:.3g} (noise + tolerance units)")

        # the candidate fits are most of a diagnosis: a line as each one ends (quiet on Dask workers)
        self.log(f"fitting {len(self.candidates)} candidate effects on the fit runs")

        def candidate(cid):
            eff = self.effects[cid]
            # from the nominal point, not the baseline's fit: a strong effect drives the baseline
            # to its bounds, a poor start for the fit that has the right physics
            spec = Spec([self.recal, eff], [self.recal.id, cid],
                        {self.recal.id: self.recal.null_params(), cid: eff.null_params()})
            f = self._fit(self.t_fit, probe_start(self.replayer, self.t_fit, spec, eff), recal_fit)
            scored = self._score((cid,), f, recal_fit, recal_val, len(eff.params), recal_jac_val)
            self.log(f"  {cid} fitted")
            return scored

        scored = self.mapper(candidate, self.candidates)
        self._judge(scored)
        scored = self._polish(scored, recal_fit, recal_val, recal_jac_val)
        ranked = sorted(scored, key=lambda s: s.cv_gap)
        for s in ranked:
            self.log(f"  {s.name:<22} cross-validated gap {s.cv_gap:.3g}  validation gap {s.val_gap:.3g}  "
                     f"p {s.p_adjusted:.2g}  fit-run gain "
                     f"{s.fit_gain:.2f} (model form alone up to {s.model_form_gain:.2f}, bar {s.model_form_bar:.2f})"
                     f"{'  significant' if s.significant else ''}{'  (at its null)' if s.at_null else ''}")
        self.val_threshold = self.tolerance.threshold(self.t_val)
        c = self._choose(recal_fit, ranked, scored)
        fits = c.selection.fits
        first_alone = (lambda first=c.named[0]: self._first_alone(fits, first)) if len(c.named) == 2 else None
        return self._result(split, c.recal_final, c.final_fit, ranked, c.selection.second, c.named, c.ambiguous,
                            c.second_ambiguous, c.params, c.refused, t_start, first_alone, c.tests)

    def _choose(self, recal_fit: Fit, ranked: list[Candidate], scored: list[Candidate]) -> Chosen:
        """The selection, and what :meth:`_named` makes of it: when the data cannot tell the
        first effect's parameters from their null, it is not named, and the next significant
        candidate is tried in its place (the gap benchmark's 50873/1: geometry_error refused,
        ranked ahead of the hidden sensor_dynamics), until one is named or none is left.  The
        refused effects' parameters and null tests are all kept for the report."""
        pool, refused, tests = [s for s in ranked if s.significant], [], []
        recal_final: Fit | None = None
        while True:
            sel = self._select(pool, ranked, scored, _effects_of(refused))
            recal_final, final_fit, kept, params, newly_refused, new_tests = self._named(recal_fit, sel.fits,
                                                                                         sel.effects, recal_final)
            refused, tests = refused + newly_refused, tests + new_tests
            pool = [s for s in pool if s.name != sel.effects[0]] if sel.effects and not kept else []
            if not pool:
                return Chosen(sel, recal_final, final_fit, kept, params, refused, tests)
            self.log(f"the next significant candidate is tried in place of {sel.effects[0]}")

    def _select(self, pool: list[Candidate], ranked: list[Candidate], scored: list[Candidate],
                refused: list[str]) -> Selection:
        """The effects selected from the significant candidates ``pool`` (the best by
        cross-validated gap, or the simplest of those the data cannot tell from it, then a
        second one on top if a residual beyond the threshold is left, never one of the
        ``refused``), what each was ambiguous with, the second-effect tries, and every fit by
        its effects."""
        selected, ambiguous, second_ambiguous, second = [], [], [], []
        best_fit: Fit | None = None        # the first effect's fit, polished once more for a second
        if pool:
            best, ambiguous = self._simplest(pool[0], pool)
            selected = [best.name]
            tries = [t for t in second_tries(ranked, best, ambiguous) if t not in refused]
            self.log(f"validation gap left by {best.name}: {best.val_gap:.3g}, statistic "
                     f"{statistic(self.t_val, best.r_val):.3g} (explained below {self.val_threshold:.3g})")
            if tries and statistic(self.t_val, best.r_val) > self.val_threshold:
                best_fit, second = self._second(best, tries)
                chosen = [s for s in sorted(second, key=lambda s: s.cv_gap) if s.significant]
                if chosen:
                    added, second_ambiguous = self._simplest(chosen[0], second)
                    selected.append(added.name)
        fits = {s.effects: s.fit for s in [*scored, *second]}
        if best_fit is not None:
            fits[(selected[0],)] = best_fit
        return Selection(selected, ambiguous, second_ambiguous, second, fits)

    def _named(self, recal_fit: Fit, fits: dict, selected: list[str], recal_final: Fit | None = None
               ) -> tuple[Fit, Fit, list[str], list[NamedParam], list[NamedParam], list[NullTest]]:
        """The baseline and the ``selected`` model (``fits`` by effects) refitted on every training
        run, the effects that stay named, their parameters, the parameters of those that do not,
        and the null tests of both: an effect the data cannot tell from no effect
        (:class:`NullTest`) is not named.  A second effect was judged on top of the first, so it
        goes with it.  ``recal_final``: the baseline already refitted (by an earlier call), not
        refitted again."""
        todo = ([] if recal_final is not None else [recal_fit]) + ([fits[tuple(selected)]] if selected else [])
        refitted = self._on_train(todo)
        if recal_final is None:
            recal_final, *chosen = refitted
        else:
            chosen = refitted
        final_fit = chosen[0] if chosen else recal_final
        params, tests = self._named_params(final_fit, selected)
        for t in tests:
            self.log(f"{t.effect}: parameters' distance from their null, chi-square {t.chi2:.3g} on {t.dof} "
                     f"(told from no effect above {t.threshold:.3g})")
        indistinct = [t.effect for t in tests if t.holds_null]
        if not indistinct:
            return recal_final, final_fit, selected, params, [], tests
        kept = selected[:1] if selected[0] not in indistinct else []
        self.log(f"{' + '.join(indistinct)}: the data cannot tell its parameters from their null, so "
                 f"{'only ' + kept[0] + ' is named' if kept else 'it is not named'}")
        final_fit = self._first_alone(fits, kept[0]) if kept else recal_final
        refused = [q for q in params if q.effect in indistinct]
        kept_params, kept_tests = self._named_params(final_fit, kept)
        return (recal_final, final_fit, kept, kept_params, refused,
                kept_tests + [t for t in tests if t.effect in indistinct])

    def _first_alone(self, fits: dict, first: str) -> Fit:
        """The first effect's fit without the second, refitted on every training run."""
        return self._on_train([fits[(first,)]])[0]

    def _on_train(self, fits: list[Fit]) -> list[Fit]:
        """``fits`` refitted on every training run, each from where the fit runs left it."""
        if self.split.train == self.split.fit:
            return fits
        specs = [Spec(f.spec.effects, f.spec.free, f.values()) for f in fits]
        return self.mapper(lambda spec: self._fit(self.t_train, spec, polish=True, spread=True), specs)

    def _result(self, split, recal_fit, final_fit, ranked, second, selected, ambiguous, second_ambiguous,
                params, refused, t_start, first_alone: Callable[[], Fit] | None = None,
                tests: list[NullTest] | None = None) -> Result:
        """The verdict on the test runs; ``first_alone`` gives the first of two selected effects
        refitted on the training runs without the second; ``tests``: the selected and the
        refused effects' null tests."""
        tests = list(tests or [])
        t_test = self.t_test
        # the named model's tolerance ensemble first: its simulations would push the models'
        # own test-run replays out of the replayer's cache, to be simulated again below
        confirming = self._confirming(final_fit) if selected else None
        nominal_test, recal_test, final_test = (evaluate(self.replayer, t_test, parts, self.workers)
                                                for parts in ([], recal_fit.parts, final_fit.parts))
        threshold = self.tolerance.threshold(t_test)
        tol_recal = gap(recal_test)
        # the test runs confirm or take back the selection, last effect first, and never make it:
        # a second effect earns its place on them beyond the first alone, as it had to on the
        # validation runs, and what is left must shrink the test-run gap beyond recalibration as
        # much as selection demanded; the calibrated model is what stays named
        taken_back: list[str] = []
        second_gain, second_note = math.nan, ""
        if len(selected) == 2 and first_alone is not None and confirming is not None:
            first_fit = first_alone()
            first_test = evaluate(self.replayer, t_test, first_fit.parts, self.workers)
            second_gain = self._test_gain(confirming, final_fit, first_fit)
            if not second_gain >= MIN_GAIN:
                second_note = _second_taken_back(selected[0], selected[1], second_gain)
                self.log(f"test runs: {second_note}, so it is not named")
                taken_back, selected, second_ambiguous = selected[1:], selected[:1], []
                final_fit, final_test, confirming = first_fit, first_test, self._confirming(first_fit)
                params, first_tests = self._named_params(first_fit, selected)
                tests = first_tests + [t for t in tests if t.effect not in selected]
        gain = self._test_gain(confirming, final_fit, recal_fit) if confirming is not None else math.nan
        rejected = list(selected) if selected and not gain >= MIN_GAIN else []
        if rejected:
            selected, ambiguous, second_ambiguous, params = [], [], [], []
            final_fit, final_test = recal_fit, recal_test
        nominal_all = evaluate(self.replayer, self.t_test_all, [], self.workers)
        final_all = evaluate(self.replayer, self.t_test_all, final_fit.parts, self.workers)
        nominal_map = evaluate(self.replayer, self.t_map, [], self.workers)
        final_map = evaluate(self.replayer, self.t_map, final_fit.parts, self.workers)
        before, recal_gap, after = (gap(t_test.in_noise_floors(r)) for r in (nominal_test, recal_test, final_test))
        tol_after = gap(final_test)
        stat_recal, stat_after = statistic(t_test, recal_test), statistic(t_test, final_test)
        residual = localise(t_test, final_test)
        where = ", ".join(f"{e['name']} ({100 * e['share']:.0f} %)" for e in residual if e["by"] == "channel")
        lead = f"{second_note}; " if second_note else ""
        why_none = _why_none(rejected, gain, _effects_of(refused), ranked[0] if ranked else None, lead)
        if not selected:
            if stat_recal <= threshold:
                status, reason = "no_gap", (f"{why_none}; the recalibrated nominal model is within noise and the "
                                            f"declared model-form tolerance on the test runs ({stat_recal:.3g} <= "
                                            f"{threshold:.3g})")
            else:
                status, reason = "unexplained", (
                    f"{why_none}, and the recalibrated nominal model leaves "
                    f"{stat_recal:.3g} (noise + tolerance units; explained below {threshold:.3g}) on the test runs, "
                    f"mostly in {where}: the effects library does not explain this gap")
        elif stat_after <= threshold:
            status, reason = "explained", (f"{lead}with {' + '.join(selected)} the test-run residual is within noise "
                                           f"and the declared model-form tolerance ({stat_after:.3g} <= "
                                           f"{threshold:.3g})")
        else:
            status, reason = "partially_explained", (
                f"{lead}{' + '.join(selected)} {'shrinks' if len(selected) == 1 else 'shrink'} the test-run gap "
                f"beyond recalibration by {100 * gain:.0f} %, but {stat_after:.3g} remains (explained below "
                f"{threshold:.3g}), mostly in {where}: the effects library does not explain the rest")
        verdict = Verdict(status, reason, selected, ambiguous, second_ambiguous, params, before, recal_gap, after,
                          tol_recal, tol_after, stat_recal, stat_after, threshold, residual, rejected + taken_back,
                          gain, second_gain, refused, tests)
        self.log(f"verdict: {status}: {reason}")
        return Result(split, self.tolerance, self.whiten, self.t_map, nominal_map, final_map, t_test, self.t_test_all,
                      nominal_test, recal_test, final_test, nominal_all, final_all, recal_fit, final_fit,
                      self.val_gaps, self.val_threshold, ranked,
                      second, verdict, {s.name: _bootstrap_gap(s.r_val) for s in ranked}, split.notes,
                      self.replayer.simulations, time.perf_counter() - t_start)

    def _confirming(self, named: Fit) -> Target:
        """The test runs as they judge ``named`` against another model: weighed by noise and,
        feature by feature, the largest of the nominal model's tolerance and ``named``'s own (its
        tolerance ensemble replayed on the test runs).  An effect can bring a lightly damped
        mode close to a running speed, where the declared model form moves the response far
        more than it moves the nominal model's: the test runs must not hold that against the
        effect, nor credit it, by less than model form alone would move it."""
        own = ensemble(self.replayer, self.split.test, self.mapper, members=MEMBERS, parts=named.parts).sigma()
        t = self.t_test
        tol = {k: max(v, own.get(k, 0.0)) for k, v in self.tolerance.sigma().items()}
        return Target(t.runs, self.loaded.features, dict(zip(t.keys, t.noise)), self.loaded.fit_features, tol)

    def _test_gain(self, target: Target, named: Fit, reference: Fit) -> float:
        """1 - test-run gap of ``named`` / that of ``reference`` on ``target``."""
        named_r, reference_r = (evaluate(self.replayer, target, f.parts, self.workers) for f in (named, reference))
        return 1.0 - gap(named_r) / max(gap(reference_r), 1e-300)

    def _named_params(self, f: Fit, selected: list[str]) -> tuple[list[NamedParam], list[NullTest]]:
        """The ``selected`` effects' parameters of the final fit ``f`` and their null tests
        (:class:`NullTest`, with the covariance of these standard errors), each with the fit's own
        standard error, how far the training runs disagree on it (:func:`run_jackknife_stderr`)
        and how far model form moves it: every tolerance-ensemble member's deviation from the
        fitted model pulled through the fit's Jacobian (linearised), RMS over members.  The
        members perturb the fitted model itself, effects included: an effect adds dynamics (a
        cabinet mode, a gasket) whose features model form moves in ways the nominal model's
        cannot show.  The fit's own standard error assumes independent residuals; model-form
        residuals are not, and shift a parameter coherently."""
        if not selected:
            return [], []
        t = self.t_train
        se_form = se_runs = np.zeros(len(f.x))
        jac, shifts = None, None
        if f.jac is not None and f.residual is not None and len(f.x) and f.jac.shape[0] == len(t.keys):
            members = ensemble(self.replayer, self.split.train, self.mapper, members=MEMBERS, parts=f.parts)
            jac, shifts = f.jac, (members.matrix(t.keys) / t.sigma) @ np.linalg.pinv(f.jac).T
            se_form = np.sqrt(np.mean(shifts ** 2, axis=0))
            se_runs = run_jackknife_stderr(f.jac, f.residual, [k[0] for k in t.keys])
        rows = [(i, NamedParam(e.id, q.name, float(v), float(se), float(sr), float(sf), q.lo, q.hi, q.null))
                for i, ((e, q), v, se, sr, sf) in enumerate(zip(f.spec.params(), f.x, f.stderr, se_runs, se_form))
                if e.id in selected]
        params = [q for _, q in rows]
        cov = param_covariance(jac, np.maximum(f.stderr, se_runs), shifts)
        return params, null_tests(params, cov, [i for i, _ in rows])

    def _second(self, best: Candidate, tries: list[str]) -> tuple[Fit, list[Candidate]]:
        """The one-effect reference and the ``tries`` fitted on top of it.  The pair fits go on
        converging the first effect's own parameters; the reference gets the same chance
        first (one more polish of ``best``), or that convergence is credited to the second."""
        first = self.effects[best.name]
        again = self._fit(self.t_fit, Spec(best.fit.spec.effects, best.fit.spec.free, best.fit.values()),
                          polish=True, spread=True)
        base_fit = again if again.chi2 < best.fit.chi2 else best.fit
        base_val = evaluate(self.replayer, self.t_val, base_fit.parts) if base_fit is again else best.r_val
        self.log(f"{best.name} polished once more as the reference: fit-run chi-square {best.fit.chi2:.4g} -> "
                 f"{base_fit.chi2:.4g}, validation gap {best.val_gap:.3g} -> {gap(base_val):.3g}")

        self.log(f"fitting {len(tries)} candidate effects on top of {first.id}")

        def add(cid):
            eff = self.effects[cid]
            start = base_fit.values()
            start[cid] = eff.null_params()
            spec = probe_start(self.replayer, self.t_fit, Spec([self.recal, first, eff],
                                                               [self.recal.id, first.id, cid], start), eff)
            scored = self._score((first.id, cid), self._fit(self.t_fit, spec, base_fit), base_fit, base_val,
                                 len(eff.params), best.jac_val)
            self.log(f"  + {cid} fitted")
            return scored

        scored = self.mapper(add, tries)
        self._judge(scored)
        scored = self._polish(scored, base_fit, base_val, best.jac_val)
        for s in scored:
            self.log(f"  + {'+'.join(s.effects):<28} cross-validated gap {s.cv_gap:.3g}  validation gap "
                     f"{s.val_gap:.3g}  p {s.p_adjusted:.2g}  fit-run "
                     f"gain {s.fit_gain:.2f} (model form alone up to {s.model_form_gain:.2f}, "
                     f"bar {s.model_form_bar:.2f})"
                     f"{'  significant' if s.significant else ''}")
        return base_fit, scored
