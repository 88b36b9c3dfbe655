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


@dataclass(frozen=True)
class Mechanical:
    """One realisation of the mechanical differences, in the units :class:`Sizes` gives them."""
    tub_m: np.ndarray              # (elements, 3) shift of every tub-side attachment point
    cab_m: np.ndarray              # (elements, 3) shift of every cabinet-side attachment point
    spring_k_rel: np.ndarray       # (springs,) relative change of each spring's k
    damper_law_rel: np.ndarray     # (4, dampers) relative change of each damper's C0..C3
    vreg_factor: np.ndarray        # (dampers,) factor on each damper's sign regularisation
    inertia_products_rel: np.ndarray  # (3,) xy, xz, yz products, fraction of sqrt(I_i I_j)

    @classmethod
    def zero(cls, model) -> Mechanical:
        e, dampers = len(model.kind), len(model.indices(DAMPER))
        return cls(np.zeros((e, 3)), np.zeros((e, 3)), np.zeros(len(model.indices(SPRING))),
                   np.zeros((4, dampers)), np.ones(dampers), np.zeros(3))

    def apply(self, model):
        out = model.copy()
        out.tub_pts = out.tub_pts + self.tub_m
        out.cab_pts = out.cab_pts + self.cab_m
        springs, dampers = out.indices(SPRING), out.indices(DAMPER)
        out.rows[springs, SPRING_K] *= 1.0 + self.spring_k_rel
        for slot, rel in zip(_DAMPER_LAW, self.damper_law_rel):
            out.rows[dampers, slot] *= 1.0 + rel
        out.rows[dampers, DAMPER_SIGN_REG] *= self.vreg_factor
        d = np.sqrt(np.diag(out.inertia))
        products = self.inertia_products_rel * np.array([d[0] * d[1], d[0] * d[2], d[1] * d[2]])
        inertia = out.inertia.copy()
        for (i, j), v in zip(_PRODUCTS, products):
            inertia[i, j] = inertia[j, i] = inertia[i, j] + v
        out.inertia = inertia
        return out


_DAMPER_LAW = (DAMPER_C0, DAMPER_C1, DAMPER_C2, DAMPER_C3)
_PRODUCTS = ((0, 1), (0, 2), (1, 2))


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

    def mechanical(self, model) -> Mechanical:
        s, rng = self.sizes, self._rng(0)
        e, springs, dampers = len(model.kind), len(model.indices(SPRING)), len(model.indices(DAMPER))
        tub, cab = self._draw(rng, s.point_m, (e, 3)), self._draw(rng, s.point_m, (e, 3))
        k = self._draw(rng, s.law_rel, springs)
        law = np.stack([self._draw(rng, s.law_rel, dampers) for _ in _DAMPER_LAW])
        lo, hi = s.vreg_factor
        vreg = np.exp(rng.uniform(np.log(lo), np.log(hi), dampers))
        return Mechanical(tub, cab, k, law, vreg, self._draw(rng, s.inertia_products_rel, 3))

    def edit_model(self, model, p):
        return self.mechanical(model).apply(model)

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


class Direction(Effect):
    """One elementary mechanical difference at one standard deviation of its declared size, every
    other difference nil: replayed, it is one column of the linearised model form."""
    params = ()

    def __init__(self, name: str, change: Mechanical):
        self.id = f"model_form_direction_{name}"
        self.change = change
        self.meaning = f"model-form direction {name} (one declared standard deviation)"

    def edit_model(self, model, p):
        return self.change.apply(model)


def directions(sizes: Sizes, model) -> list[Direction]:
    """Every elementary mechanical difference of ``sizes`` (normal) as a :class:`Direction`: each
    coordinate of each attachment point, each spring's k and damper's C0..C3, each product of
    inertia.  The friction sign regularisation has none: its factor is log-uniform, not a
    standard deviation, and it moves no feature (the dampers rarely slide below it)."""
    zero = Mechanical.zero(model)
    springs, dampers = model.indices(SPRING), model.indices(DAMPER)
    out = []

    def add(name, field_name, index, size):
        value = getattr(zero, field_name).copy()
        value[index] = size
        out.append(Direction(name, dataclasses.replace(zero, **{field_name: value})))

    for e, element in enumerate(model.element_names):
        for c, axis in enumerate("xyz"):
            add(f"{element}_tub_{axis}", "tub_m", (e, c), sizes.point_m)
            add(f"{element}_cabinet_{axis}", "cab_m", (e, c), sizes.point_m)
    for i, e in enumerate(springs):
        add(f"{model.element_names[e]}_k", "spring_k_rel", i, sizes.law_rel)
    for j in range(len(_DAMPER_LAW)):
        for i, e in enumerate(dampers):
            add(f"{model.element_names[e]}_C{j}", "damper_law_rel", (j, i), sizes.law_rel)
    for i, (a, b) in enumerate(_PRODUCTS):
        add(f"I_{'xyz'[a]}{'xyz'[b]}", "inertia_products_rel", i, sizes.inertia_products_rel)
    return out
