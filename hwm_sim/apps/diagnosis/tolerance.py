"""The declared model-form tolerance of every feature, from an ensemble of perturbed nominal models.

An independent implementation of the machine, or the rig itself, differs from our nominal
model by hundreds of noise floors in ways no candidate expresses (see :mod:`.modelform`).
``MEMBERS`` copies of the nominal model, each with its own draw of the declared
:data:`~.modelform.TOLERANCE` differences, are replayed under every run's conditions; the RMS
of their feature deviations from the nominal replay is the feature's model-form tolerance.
Fits and tests weigh residuals by sqrt(noise floor^2 + tolerance^2), so a feature that model
form moves a lot (an accelerometer's 1x phase, the run-up through the resonance) cannot
dominate the choice of effect, and "explained" means: within noise plus that tolerance.

The test for "explained" is :func:`statistic` (the largest RMS of the residual over all
features and over each channel's), calibrated on the ensemble itself: its 95th percentile
over members, each member's deviation plus a draw of the noise taken in units of the noise
and the other members' tolerance (leave-one-out).

Feature by feature, the tolerance cannot say which features model form moves together.  The
model-form gate therefore also uses its linear structure (:func:`linearised`,
:class:`Whitening`): every elementary part tolerance replayed alone gives a covariance under
which a residual along what part tolerances move together weighs little.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hwm_sim.apps.diagnosis.modelform import TOLERANCE, ModelForm, Sizes, directions

MEMBERS = 24
QUANTILE = 95.0
SEED = 20_260_8


def statistic(target, r: np.ndarray) -> float:
    """How far a residual (noise + tolerance units) is from "explained": the largest of its RMS
    over all features and over each channel's features, so that a gap confined to a few
    channels is not diluted by the many features it leaves alone."""
    per: dict[str, list[float]] = {}
    for key, v in zip(target.keys, r):
        per.setdefault(key[2], []).append(float(v))
    rms = [math.sqrt(float(np.mean(np.square(v)))) for v in per.values()]
    return max([math.sqrt(float(np.mean(r * r))), *rms]) if len(r) else math.nan


@dataclass
class Deviations:
    """Deviations (perturbed - nominal replay) of every feature: key (run, regime, channel,
    feature) -> (K,), one per perturbed model."""
    deviations: dict

    def matrix(self, keys) -> np.ndarray:
        """(members, len(keys)) deviations of ``keys`` (zeros for a key the ensemble lacks)."""
        zeros = np.zeros(self.members)
        return np.stack([self.deviations.get(k, zeros) for k in keys], axis=1)

    @property
    def members(self) -> int:
        return len(next(iter(self.deviations.values()))) if self.deviations else 0


@dataclass
class Tolerance(Deviations):
    """The ensemble's deviations and the sizes they were drawn at."""
    sizes: Sizes

    def sigma(self) -> dict:
        return {k: float(np.sqrt(np.mean(d * d))) for k, d in self.deviations.items()}

    def threshold(self, target) -> float:
        """Largest :func:`statistic` of ``target``'s residual that still reads "explained": the
        ``QUANTILE`` percentile of the statistic over the members, each member's deviation plus
        a draw of the noise, in units of noise and the other members' tolerance (leave-one-out)."""
        if not target.keys:
            return math.nan
        dev = self.matrix(target.keys)
        dev2 = dev ** 2
        rng = np.random.default_rng(SEED)
        stats = []
        for i in range(len(dev2)):
            tol2 = (dev2.sum(axis=0) - dev2[i]) / max(1, len(dev2) - 1)
            r = (dev[i] + target.noise * rng.standard_normal(len(target.keys))) / np.sqrt(target.noise ** 2 + tol2)
            stats.append(statistic(target, r))
        return float(np.percentile(stats, QUANTILE))


def _replayed(replayer, runs, mapper, perturbations, parts=()) -> dict:
    """Feature deviations from the replay of the model of ``parts`` (default: the nominal one) of
    each perturbation applied after the first part (the recalibration, when it leads), on every
    run: key -> (perturbations,), NaN where a perturbed replay lost the feature."""
    parts = list(parts)
    nominal = {r.run_id: replayer.features(r, parts) for r in runs}

    def perturbed(effect):
        variant = [*parts[:1], (effect, {}), *parts[1:]]
        return {r.run_id: replayer.features(r, variant) for r in runs}

    feats = mapper(perturbed, list(perturbations))
    return {(run_id, *key): np.array([f[run_id].get(key, math.nan) for f in feats]) - v
            for run_id, base in nominal.items() for key, v in base.items()}


def ensemble(replayer, runs, mapper, members: int = MEMBERS, sizes: Sizes = TOLERANCE, parts=()) -> Tolerance:
    """Replay ``members`` perturbed copies of the model of ``parts`` (default: the nominal one)
    on every run (``mapper`` runs them in parallel).  A member's differences are drawn for the
    nominal elements and applied after the first part (the recalibration, when it leads), so
    every model perturbed shares the members' draws."""
    raw = _replayed(replayer, runs, mapper,
                    [ModelForm(sizes, [SEED, i], label="tolerance") for i in range(members)], parts)
    deviations = {}
    for key, d in raw.items():
        # a member whose replay lost the feature says nothing about its spread
        d = d[np.isfinite(d)]
        deviations[key] = np.resize(d, members) if len(d) else np.zeros(members)
    return Tolerance(deviations, sizes)


def linearised(replayer, runs, mapper, sizes: Sizes = TOLERANCE) -> Deviations:
    """The declared mechanical model form, linearised: the feature deviation of every
    :func:`~.modelform.directions` (one elementary difference at one standard deviation) from
    the nominal replay, on every run (a lost feature counts as no deviation)."""
    model = replayer.simulated(runs[0], [])[0]
    raw = _replayed(replayer, runs, mapper, directions(sizes, model))
    return Deviations({key: np.where(np.isfinite(d), d, 0.0) for key, d in raw.items()})


@dataclass
class Whitening:
    """The declared model form as a covariance of a target's features, C = D + A A^T (A: the
    linearised directions' deviations, D: the noise and what the directions leave of each
    feature's ensemble tolerance), as a map of residuals in tolerance units whose squared
    norm is the generalised chi-square r^T C^-1 r.  A residual along what part tolerances
    move together (a few millimetres at every attachment point) then weighs little, one across
    them fully, however large the model form is feature by feature."""
    scale: np.ndarray      # (N,) tolerance units -> units of sqrt(D)
    basis: np.ndarray      # (N, M) orthonormal left singular vectors of A / sqrt(D)
    factor: np.ndarray     # (M,) 1 / sqrt(1 + s^2) - 1 of its singular values s
    explained: float       # share of the ensemble's tolerance variance the directions carry

    @property
    def directions(self) -> int:
        return self.basis.shape[1]

    def __call__(self, v: np.ndarray) -> np.ndarray:
        """``v`` (N,) or (N, k), tolerance units, whitened."""
        v = v * (self.scale if v.ndim == 1 else self.scale[:, None])
        coef = self.basis.T @ v
        return v + self.basis @ (self.factor * coef if v.ndim == 1 else self.factor[:, None] * coef)


def whitening(target, linear: Deviations) -> Whitening:
    """The :class:`Whitening` of ``target`` (noise and ensemble tolerance in ``target.sigma``)
    by the linearised model form ``linear``."""
    a = linear.matrix(target.keys).T
    tol2 = target.sigma ** 2 - target.noise ** 2
    carried = np.sum(a * a, axis=1)
    d = np.sqrt(target.noise ** 2 + np.maximum(tol2 - carried, 0.0))
    basis, s, _ = np.linalg.svd(a / d[:, None], full_matrices=False)
    explained = float(np.sum(np.minimum(carried, tol2)) / max(float(np.sum(tol2)), 1e-300))
    return Whitening(target.sigma / d, basis, 1.0 / np.sqrt(1.0 + s * s) - 1.0, explained)
