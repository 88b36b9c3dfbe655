"""Bounded least-squares fits of effect parameters on the normalised features of some runs.

The residual is (sim - rig) / noise floor over the data set's fit features of the
given runs; :func:`scipy.optimize.least_squares` (trust-region reflective, physical bounds)
drives it with a forward-difference Jacobian whose columns are simulated in parallel.
Parameters are scaled by their bound range, so one tolerance fits all units.
"""
from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from hwm_sim.apps.diagnosis.replay import Replayer
from hwm_sim.core.batch import run_batch

MAX_EVALUATIONS = 10


@dataclass
class Spec:
    """The effects of a variant, in order; ``free`` effects are fitted, the rest held at ``fixed``."""
    effects: list
    free: list          # effect ids whose parameters are fitted
    start: dict         # effect id -> params dict (start values or fixed values)

    def params(self):
        return [(e, q) for e in self.effects if e.id in self.free for q in e.params]

    def parts(self, x) -> list:
        values = {e.id: dict(self.start[e.id]) for e in self.effects}
        for (e, q), v in zip(self.params(), x):
            values[e.id][q.name] = float(v)
        return [(e, values[e.id]) for e in self.effects]

    def x0(self) -> np.ndarray:
        return np.array([self.start[e.id][q.name] for e, q in self.params()], float)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(lower, upper) bound of every fitted parameter."""
        params = self.params()
        return np.array([q.lo for _, q in params]), np.array([q.hi for _, q in params])


@dataclass
class Fit:
    spec: Spec
    x: np.ndarray
    parts: list
    chi2: float
    n: int
    stderr: np.ndarray
    jac: np.ndarray | None = None
    residual: np.ndarray | None = None

    def values(self) -> dict:
        return {e.id: dict(p) for e, p in self.parts}


class Target:
    """Rig features of a set of runs with their noise floor and model-form tolerance, as aligned
    arrays; residuals are in units of ``sigma`` = sqrt(noise^2 + tolerance^2)."""

    def __init__(self, runs, rig_features: dict, noise: dict, fit_features=None, tolerance: dict | None = None):
        """``fit_features``: the feature names to use; None = every feature (a gap map).
        ``tolerance``: key -> model-form tolerance; None = noise floor only."""
        self.runs = list(runs)
        self.keys = [(r.run_id, *k) for r in self.runs for k in rig_features[r.run_id]
                     if fit_features is None or k[2] in fit_features]
        self.value = np.array([rig_features[k[0]][k[1:]] for k in self.keys])
        self.noise = np.array([noise[k] for k in self.keys])
        tol = np.array([(tolerance or {}).get(k, 0.0) for k in self.keys])
        self.sigma = np.sqrt(self.noise ** 2 + tol ** 2)

    def in_noise_floors(self, r: np.ndarray) -> np.ndarray:
        """A residual of this target re-expressed in noise floors."""
        return r * self.sigma / self.noise

    def residual(self, sim_features: dict) -> np.ndarray:
        sim = np.array([sim_features[k[0]].get(k[1:], np.nan) for k in self.keys])
        r = (sim - self.value) / self.sigma
        # a feature the variant cannot produce (e.g. its run-up band shifted) counts as a large gap
        return np.where(np.isfinite(r), r, 1e3)


def simulate_features(replayer: Replayer, runs, parts_list, workers: int | None) -> list[dict]:
    """Features of every run for every parts list: [{run_id: features}], runs in parallel."""
    jobs = [(i, r) for i in range(len(parts_list)) for r in runs]
    feats = run_batch(lambda job: replayer.features(job[1], parts_list[job[0]]), jobs, workers)
    out = [{} for _ in parts_list]
    for (i, r), f in zip(jobs, feats):
        out[i][r.run_id] = f
    return out


def _cached_residuals(replayer: Replayer, target: Target, spec: Spec, workers: int | None,
                      cache: dict[bytes, np.ndarray]):
    """points -> their residuals on ``target``, simulated together, each point only once
    (``cache``: point bytes -> residual)."""
    def residuals(xs) -> list[np.ndarray]:
        todo = [x for x in xs if x.tobytes() not in cache]
        if todo:
            feats = simulate_features(replayer, target.runs, [spec.parts(x) for x in todo], workers)
            for x, f in zip(todo, feats):
                cache[x.tobytes()] = target.residual(f)
        return [cache[x.tobytes()] for x in xs]
    return residuals


def _forward_jacobian(residuals, spec: Spec, x: np.ndarray, known_columns: np.ndarray | None) -> np.ndarray:
    """Forward-difference Jacobian at ``x`` of ``residuals`` (a list of points -> their residuals,
    simulated together); the first ``known_columns.shape[1]`` columns are taken as given."""
    params = spec.params()
    first = 0 if known_columns is None else known_columns.shape[1]
    points = []
    for j in range(first, len(x)):
        q, xp = params[j][1], x.copy()
        step = q.fd_step()
        # step inwards at the upper bound
        xp[j] = x[j] + step if x[j] + step <= q.hi else x[j] - step
        points.append(xp)
    r0, *rs = residuals([x, *points])
    cols = [(r - r0) / (p[j] - x[j]) for j, (r, p) in enumerate(zip(rs, points), start=first)]
    return np.stack(([known_columns[:, j] for j in range(first)] if first else []) + cols, axis=1)


def jacobian(replayer: Replayer, target: Target, spec: Spec, x: np.ndarray, r0: np.ndarray,
             known_columns: np.ndarray | None = None, workers: int | None = 1) -> np.ndarray:
    """The Jacobian a fit of ``spec`` would use (forward differences, the same steps) at ``x`` on
    ``target``'s runs, whose residual there is ``r0``: for runs the fit did not see."""
    x = np.asarray(x, float)
    residuals = _cached_residuals(replayer, target, spec, workers, {x.tobytes(): r0})
    return _forward_jacobian(residuals, spec, x, known_columns)


def fit(replayer: Replayer, target: Target, spec: Spec, workers: int | None = 1,
        max_evaluations: int = MAX_EVALUATIONS, known_columns: np.ndarray | None = None) -> Fit:
    """``known_columns`` (n, k): Jacobian columns of the first k parameters, reused instead of
    re-simulated (the baseline's, when a candidate is fitted on top of a fitted baseline: its
    columns barely change, and the candidate's own columns carry the new information)."""
    lo, hi = spec.bounds()
    residuals = _cached_residuals(replayer, target, spec, workers, {})

    def fun(x):
        return residuals([np.asarray(x, float)])[0]

    def jac(x):
        return _forward_jacobian(residuals, spec, np.asarray(x, float), known_columns)

    x0 = np.clip(spec.x0(), lo, hi)
    if len(x0) == 0:
        r = fun(x0)
        return Fit(spec, x0, spec.parts(x0), float(r @ r), len(r), np.zeros(0), residual=r)
    sol = least_squares(fun, x0, jac=jac, bounds=(lo, hi), x_scale=hi - lo, method="trf",
                        max_nfev=max_evaluations, xtol=1e-8, ftol=1e-8, gtol=1e-10)
    r = fun(sol.x)
    chi2, n = float(r @ r), len(r)
    J = sol.jac
    try:
        cov = np.linalg.pinv(J.T @ J) * chi2 / max(1, n - len(x0))
        stderr = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        stderr = np.full(len(x0), np.nan)
    return Fit(spec, sol.x, spec.parts(sol.x), chi2, n, stderr, J, r)


def _probe_values(q) -> list[float]:
    if q.scan:
        return [q.null + (end - q.null) * k / q.scan for end in (q.lo, q.hi) if end != q.null
                for k in range(1, q.scan + 1)]
    return [v for v in (q.null - q.typical, q.null + q.typical) if q.lo <= v <= q.hi]


def probe_start(replayer: Replayer, target: Target, spec: Spec, effect, workers: int | None = 1) -> Spec:
    """``spec`` started at the best of: the null, each of ``effect``'s parameters alone at null
    +- its typical deviation, and, for parameters with ``scan``, that many points spread over
    each side of their range, on a full grid when there are several.  A coarse look before the
    local fit, because some effects respond far from linearly (a mount resonance crossing the
    running speed) and their gradient at the null says little about where the fit should go.
    Two resonances together are not found one at a time, nor by sweeping one coordinate after
    the other: in the gap benchmark's 50873/18 the sweeps stopped at cabinet compliances of 10
    and 0 um/N, in the wrong basin, where the grid point 7.5 and 7.5 probes 4 times better and
    the hidden 8.7 and 6.8 lie."""
    start = dict(spec.start[effect.id])
    scanned = [q for q in effect.params if q.scan]
    grid = [dict(zip([q.name for q in scanned], values))
            for values in itertools.product(*[[q.null, *_probe_values(q)] for q in scanned])]
    probes = [{**start, **g} for g in grid]      # no scanned parameter: the one empty grid point
    probes += [{**start, q.name: v} for q in effect.params if not q.scan for v in _probe_values(q)]
    variants = [Spec(spec.effects, spec.free, {**spec.start, effect.id: p}) for p in probes]
    feats = simulate_features(replayer, target.runs, [v.parts(v.x0()) for v in variants], workers)
    chi2 = [float(np.sum(target.residual(f) ** 2)) for f in feats]
    return variants[int(np.argmin(chi2))]


def evaluate(replayer: Replayer, target: Target, parts, workers: int | None = 1) -> np.ndarray:
    """Normalised residual of a fixed variant on ``target``'s runs."""
    return target.residual(simulate_features(replayer, target.runs, [parts], workers)[0])
