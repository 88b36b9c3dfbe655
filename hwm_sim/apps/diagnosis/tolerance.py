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
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hwm_sim.apps.diagnosis.modelform import TOLERANCE, ModelForm, Sizes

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
class Tolerance:
    """Deviations (member - nominal) of every feature: key (run, regime, channel, feature) -> (K,)."""
    deviations: dict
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

    def matrix(self, keys) -> np.ndarray:
        """(members, len(keys)) deviations of ``keys`` (zeros for a key the ensemble lacks)."""
        zeros = np.zeros(self.members)
        return np.stack([self.deviations.get(k, zeros) for k in keys], axis=1)

    @property
    def members(self) -> int:
        return len(next(iter(self.deviations.values()))) if self.deviations else 0


def ensemble(replayer, runs, mapper, members: int = MEMBERS, sizes: Sizes = TOLERANCE, parts=()) -> Tolerance:
    """Replay ``members`` perturbed copies of the model of ``parts`` (default: the nominal one)
    on every run (``mapper`` runs them in parallel).  A member's differences are drawn for the
    nominal elements and applied after the first part (the recalibration, when it leads), so
    every model perturbed shares the members' draws."""
    parts = list(parts)
    nominal = {r.run_id: replayer.features(r, parts) for r in runs}

    def member(i):
        perturbed = [*parts[:1], (ModelForm(sizes, [SEED, i], label="tolerance"), {}), *parts[1:]]
        return {r.run_id: replayer.features(r, perturbed) for r in runs}

    feats = mapper(member, list(range(members)))
    deviations = {}
    for run_id, base in nominal.items():
        for key, v in base.items():
            vals = [f[run_id].get(key, math.nan) for f in feats]
            d = np.array(vals) - v
            # a member whose replay lost the feature says nothing about its spread
            d = d[np.isfinite(d)]
            deviations[(run_id, *key)] = np.resize(d, members) if len(d) else np.zeros(members)
    return Tolerance(deviations, sizes)
