"""The declared model form as a covariance: its elementary directions, the whitening that turns
a residual's squared norm into the generalised chi-square, and what a candidate along a part
tolerance gains on model form alone."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from hwm_sim.apps.diagnosis.attribution import Diagnosis
from hwm_sim.apps.diagnosis.bounded_lsq import BoundedLsq
from hwm_sim.apps.diagnosis.effects import Param
from hwm_sim.apps.diagnosis.fit import Fit, Spec
from hwm_sim.apps.diagnosis.modelform import TOLERANCE, directions
from hwm_sim.apps.diagnosis.tolerance import Deviations, Whitening, whitening
from hwm_sim.core.config import load_config
from hwm_sim.core.layout import DAMPER, SPRING
from hwm_sim.core.model import build_model


def _target(n: int, rng) -> SimpleNamespace:
    keys = [("r1", "steady", "ch", f"f{i}") for i in range(n)]
    noise = rng.uniform(0.5, 2.0, n)
    return SimpleNamespace(keys=keys, noise=noise, sigma=np.sqrt(noise ** 2 + rng.uniform(1.0, 9.0, n)))


def test_the_whitened_norm_is_the_generalised_chi_square_of_noise_plus_model_form():
    rng = np.random.default_rng(4)
    t = _target(30, rng)
    a = rng.normal(0.0, 0.8, (30, 4))
    w = whitening(t, Deviations({k: a[i] for i, k in enumerate(t.keys)}))
    tol2 = t.sigma ** 2 - t.noise ** 2
    cov = np.diag(t.noise ** 2 + np.maximum(tol2 - np.sum(a * a, axis=1), 0.0)) + a @ a.T
    v = rng.normal(0.0, 1.0, 30)                         # tolerance units
    phys = v * t.sigma
    assert float(w(v) @ w(v)) == pytest.approx(float(phys @ np.linalg.solve(cov, phys)), rel=1e-10)
    # columns are whitened one by one
    m = rng.normal(0.0, 1.0, (30, 3))
    np.testing.assert_allclose(w(m), np.stack([w(m[:, j]) for j in range(3)], axis=1), atol=1e-12)
    assert 0.0 < w.explained <= 1.0


def test_a_residual_along_what_part_tolerances_move_together_weighs_less_than_one_across_them():
    rng = np.random.default_rng(5)
    t = _target(40, rng)
    a = rng.normal(0.0, 1.5, (40, 2))
    w = whitening(t, Deviations({k: a[i] for i, k in enumerate(t.keys)}))
    along = a[:, 0] / t.sigma
    across = rng.normal(0.0, 1.0, 40)
    across -= a @ np.linalg.lstsq(a, across * t.sigma, rcond=None)[0] / t.sigma
    across *= np.linalg.norm(along) / np.linalg.norm(across)
    assert float(w(along) @ w(along)) < 0.5 * float(w(across) @ w(across))


def test_every_elementary_part_tolerance_is_one_direction_that_moves_one_number_by_its_size():
    model = build_model(load_config())
    found = directions(TOLERANCE, model)
    elements, springs, dampers = len(model.kind), len(model.indices(SPRING)), len(model.indices(DAMPER))
    assert len(found) == 6 * elements + springs + 4 * dampers + 3
    assert len({d.id for d in found}) == len(found)
    for d in found:
        moved = d.edit_model(model, {})
        changes = [(name, np.argwhere(~np.isclose(getattr(moved, name), getattr(model, name), rtol=0, atol=0)))
                   for name in ("tub_pts", "cab_pts", "rows", "inertia")]
        changed = [(name, idx) for name, idx in changes if len(idx)]
        assert len(changed) == 1, d.id
        name, idx = changed[0]
        # an inertia product moves both symmetric entries; anything else exactly one number
        assert len(idx) == (2 if name == "inertia" else 1), d.id
        if name in ("tub_pts", "cab_pts"):
            i, j = idx[0]
            assert getattr(moved, name)[i, j] - getattr(model, name)[i, j] == pytest.approx(TOLERANCE.point_m)
        elif name == "rows":
            i, j = idx[0]
            assert moved.rows[i, j] / model.rows[i, j] == pytest.approx(1.0 + TOLERANCE.law_rel)


class _Lin:
    id = "lin"
    params = (Param("c", -5.0, 5.0, 0.0, "-", 1.0),)


def test_a_candidate_along_a_part_tolerance_gains_on_model_form_only_as_far_as_the_covariance_allows():
    # members are pure draws of one part tolerance (plus noise); a candidate whose signature is
    # that tolerance's soaks them up feature by feature, but not in the generalised metric
    rng = np.random.default_rng(6)
    n = 60
    t = _target(n, rng)
    direction = rng.normal(0.0, 1.0, n) * np.sqrt(t.sigma ** 2 - t.noise ** 2) * 0.9
    members = np.outer(rng.normal(0.0, 1.0, 24), direction)
    d = Diagnosis.__new__(Diagnosis)
    d.t_fit = t
    d.tolerance = SimpleNamespace(matrix=lambda keys: members)
    along = Fit(Spec([_Lin()], ["lin"], {"lin": {"c": 0.0}}), np.zeros(1), [], 1.0, n, np.zeros(1),
                (direction / t.sigma)[:, None], np.zeros(n))
    across = rng.normal(0.0, 1.0, n)
    across -= direction * (across @ direction) / (direction @ direction)
    other = Fit(along.spec, np.zeros(1), [], 1.0, n, np.zeros(1), across[:, None], np.zeros(n))
    d.whiten = Whitening(np.ones(n), np.zeros((n, 0)), np.zeros(0), 0.0)
    plain_along, plain_across = (np.median(d._model_form_gains(f, 0)) for f in (along, other))
    d.whiten = whitening(t, Deviations({k: direction[i:i + 1] for i, k in enumerate(t.keys)}))
    gls_along, gls_across = (np.median(d._model_form_gains(f, 0)) for f in (along, other))
    assert plain_along > 0.2 and gls_along < 0.5 * plain_along
    assert gls_across < 0.2 and plain_across < 0.2


def test_a_bounded_fit_in_the_jacobians_qr_space_is_the_bounded_fit_of_the_tall_problem():
    rng = np.random.default_rng(11)
    jac = rng.normal(size=(400, 6))
    jac[:, 5] = jac[:, 4] + 1e-9 * rng.normal(size=400)      # nearly dependent columns, as effects can be
    lower, upper = np.full(6, -0.3), np.full(6, 0.2)
    solver = BoundedLsq(jac, lower, upper)
    for _ in range(5):
        r = jac @ rng.normal(0.0, 0.5, 6) + rng.normal(0.0, 0.1, 400)
        tall = lsq_linear(jac, -r, bounds=(lower, upper))
        assert np.any(np.isclose(solver.move(r), lower) | np.isclose(solver.move(r), upper))   # a bound is active
        assert solver.chi2(r) == pytest.approx(2.0 * tall.cost, rel=1e-9)
    assert BoundedLsq(jac[:, :0], lower[:0], upper[:0]).chi2(r) == pytest.approx(float(r @ r))
