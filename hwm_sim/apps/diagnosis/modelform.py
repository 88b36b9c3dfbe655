"""Model-form differences: the many small ways a real rig (or another model of the same
machine) differs from ours that no candidate effect and no recalibration parameter expresses.

One mechanism, two users with their own sizes and distributions:

* the diagnosis' **tolerance ensemble** (:data:`TOLERANCE`, normal draws): perturbed copies of
  the nominal model whose feature spread is the declared model-form tolerance of every
  feature (:mod:`.tolerance`);
* the gap benchmark's **nuisance tier** (its own sizes, uniform draws, plus differences the
  ensemble does not have: a finer step, another AC-coupling corner), a truth generator only.

Neither is a candidate: a :class:`ModelForm` is an :class:`~.effects.Effect` only so that
:func:`~.effects.build_variant` and the replay apply it like one.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.signal import lfilter

from hwm_sim.apps.diagnosis.effects import Effect, small_rotation
from hwm_sim.core.layout import DAMPER, DAMPER_C0, DAMPER_C1, DAMPER_C2, DAMPER_C3, DAMPER_SIGN_REG, SPRING, SPRING_K


@dataclass(frozen=True)
class Sizes:
    """Scale of each kind of difference: the standard deviation (``normal``) or the half width
    (``uniform``) of every element's own draw; 0 turns a kind off."""
    distribution: str                # "normal" | "uniform"
    point_m: float                   # every coordinate of every attachment point (tub and cabinet)
    law_rel: float                   # every spring's k, every damper's C0, C1, C2, C3, each on its own
    vreg_factor: tuple[float, float]  # friction sign regularisation x log-uniform factor in [lo, hi]
    inertia_products_rel: float      # products of inertia, as a fraction of sqrt(I_i I_j)
    accel_tilt_rad: float            # mounting orientation of each accelerometer, each axis
    accel_corner_hz: float           # an extra first-order AC-coupling corner, uniform in [0, this]
    loadcell_crosstalk: float        # share of every other loadcell's reading in each loadcell
    lvdt_tilt_rad: float             # rotation of the LVDT pair's axes about z


# the diagnosis' declared tolerance: the lab's part tolerances (a few mm, a few %), not fitted to
# any data set.  The sensors' mounting orientations and AC-coupling corner are not in it: the
# recalibration fits them (:class:`~.effects.builtin.Recalibration`), so they are no part of the gap
TOLERANCE = Sizes("normal", point_m=0.002, law_rel=0.05, vreg_factor=(0.5, 3.0), inertia_products_rel=0.03,
                  accel_tilt_rad=0.0, accel_corner_hz=0.0, loadcell_crosstalk=0.01, lvdt_tilt_rad=0.0)


class ModelForm(Effect):
    """One drawn realisation of model-form differences (no fitted parameters)."""
    params = ()

    def __init__(self, sizes: Sizes, seed, label: str = "model_form"):
        self.id = f"{label}_{'_'.join(str(s) for s in np.atleast_1d(seed))}"
        self.sizes, self.rng_seed = sizes, seed
        self.meaning = f"model-form differences drawn at seed {seed} ({sizes.distribution} sizes)"

    def _rng(self, part: int) -> np.random.Generator:
        return np.random.default_rng([*np.atleast_1d(self.rng_seed).tolist(), part])

    def _draw(self, rng, scale: float, shape):
        if self.sizes.distribution == "uniform":
            return rng.uniform(-scale, scale, shape)
        return rng.normal(0.0, scale, shape)

    def edit_model(self, model, p):
        s, rng = self.sizes, self._rng(0)
        out = model.copy()
        e = len(out.kind)
        out.tub_pts = out.tub_pts + self._draw(rng, s.point_m, (e, 3))
        out.cab_pts = out.cab_pts + self._draw(rng, s.point_m, (e, 3))
        springs, dampers = out.indices(SPRING), out.indices(DAMPER)
        out.rows[springs, SPRING_K] *= 1.0 + self._draw(rng, s.law_rel, len(springs))
        for slot in (DAMPER_C0, DAMPER_C1, DAMPER_C2, DAMPER_C3):
            out.rows[dampers, slot] *= 1.0 + self._draw(rng, s.law_rel, len(dampers))
        lo, hi = s.vreg_factor
        out.rows[dampers, DAMPER_SIGN_REG] *= np.exp(rng.uniform(np.log(lo), np.log(hi), len(dampers)))
        d = np.sqrt(np.diag(out.inertia))
        products = self._draw(rng, s.inertia_products_rel, 3) * np.array([d[0] * d[1], d[0] * d[2], d[1] * d[2]])
        inertia = out.inertia.copy()
        for (i, j), v in zip(((0, 1), (0, 2), (1, 2)), products):
            inertia[i, j] = inertia[j, i] = inertia[i, j] + v
        out.inertia = inertia
        return out

    def sensor_transforms(self, p, rate_hz):
        s, rng = self.sizes, self._rng(1)
        tilts = np.stack([small_rotation(self._draw(rng, s.accel_tilt_rad, 3)) for _ in range(4)])
        corner = float(rng.uniform(0.0, s.accel_corner_hz))
        lc_mix = self._draw(rng, s.loadcell_crosstalk, (16, 16))
        lvdt = small_rotation(np.array([0.0, 0.0, float(self._draw(rng, s.lvdt_tilt_rad, 1)[0])]))[:2, :2]

        def apply(rig):
            accel = np.einsum("aij,naj->nai", tilts[:rig.accel.shape[1]], rig.accel)
            if corner > 0:
                a = 1.0 / (1.0 + 2.0 * np.pi * corner / rate_hz)
                accel = lfilter([a, -a], [1.0, -a], accel, axis=0, zi=-a * accel[:1])[0]
            names = list(rig.loadcell)
            raw = np.stack([rig.loadcell[n] for n in names], axis=1)
            mix = lc_mix[:len(names), :len(names)].copy()
            np.fill_diagonal(mix, 1.0)
            mixed = raw @ mix.T
            return dataclasses.replace(rig, accel=accel, lvdt=rig.lvdt @ lvdt.T,
                                       loadcell={n: mixed[:, i] for i, n in enumerate(names)})
        return [apply]
