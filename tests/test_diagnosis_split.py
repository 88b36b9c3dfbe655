"""The honest split, the training-only noise floor, the model-form tolerance and its threshold
(pure functions: no simulation)."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from hwm_sim.apps.diagnosis.attribution import NamedParam, cross_validated_residual, default_split, run_jackknife_stderr
from hwm_sim.apps.diagnosis.features import pooled_floor
from hwm_sim.apps.diagnosis.modelform import TOLERANCE
from hwm_sim.apps.diagnosis.tolerance import Tolerance, statistic


def _runs(n):
    return [SimpleNamespace(run_id=f"r{i}", run_info={"speed_setpoint_rad_s": 40.0 + i, "unbalance": {"z_m": 0.0}})
            for i in range(n)]


@pytest.mark.parametrize("n, fit, validation, test", [(2, 1, 1, 1), (3, 1, 1, 1), (6, 3, 1, 2), (12, 5, 3, 4)])
def test_default_split_sizes_and_no_test_run_in_any_choice(n, fit, validation, test):
    s = default_split(_runs(n))
    assert (len(s.fit), len(s.validation), len(s.test)) == (fit, validation, test)
    assert s.cross_validates == (n > 2)        # two runs: the one training run fits and validates
    chosen = {r.run_id for r in s.fit + s.validation}
    assert not chosen & {r.run_id for r in s.test}
    assert {r.run_id for r in s.train} | {r.run_id for r in s.test} == {f"r{i}" for i in range(n)}
    # the test runs lie inside the training speed range
    speeds = [r.run_info["speed_setpoint_rad_s"] for r in s.train]
    assert all(min(speeds) < r.run_info["speed_setpoint_rad_s"] < max(speeds) for r in s.test) or n == 2


def test_declared_test_runs_are_kept_out():
    s = default_split(_runs(6), heldout=["r0", "r5"])
    assert [r.run_id for r in s.test] == ["r0", "r5"]
    assert len(s.fit) == 3 and len(s.validation) == 1


def test_the_noise_floor_is_pooled_over_the_training_runs_only():
    est = {f"r{i}": {("steady@600rpm", "x", "order1_re"): (float(i + 1), 0.1)} for i in range(3)}
    floor = pooled_floor(est, ["r0", "r1"])
    assert floor[("r2", "steady@600rpm", "x", "order1_re")] == pytest.approx(1.5)
    est["r2"] = {("steady@600rpm", "x", "order1_re"): (1e3, 0.1)}      # a noisy test run changes nothing
    assert pooled_floor(est, ["r0", "r1"]) == floor


def test_an_ensemble_member_sits_below_the_threshold_and_a_twice_larger_gap_above():
    rng = np.random.default_rng(0)
    keys = [("r", "steady", f"ch{i // 10}", f"f{i}") for i in range(200)]
    dev = {k: rng.normal(0, 5.0, 12) for k in keys}
    tol = Tolerance(dev, TOLERANCE)
    sigma = np.sqrt(1.0 + np.array([np.mean(dev[k] ** 2) for k in keys]))
    target = SimpleNamespace(keys=keys, noise=np.ones(len(keys)), sigma=sigma)
    thr = tol.threshold(target)
    member = rng.normal(0, 5.0, len(keys)) + rng.normal(0, 1.0, len(keys))
    assert statistic(target, member / sigma) < thr < statistic(target, 2.0 * member / sigma)
    # a gap on one channel only is not diluted by the features it leaves alone
    local = member / sigma
    local[:10] *= 4.0
    assert statistic(target, local) > thr


def test_a_parameter_at_its_bound_is_flagged_and_its_interval_stays_inside_the_range():
    q = NamedParam("e", "k", 1.0, 0.3, 0.0, 0.0, 0.0, 1.0, 0.0)
    assert q.at_bound == "hi" and q.interval == (pytest.approx(0.4), 1.0)
    assert NamedParam("e", "k", 0.0, 0.1, 0.0, 0.0, 0.0, 1.0, 0.0).at_bound is None    # the null is no bound


def test_the_parameter_uncertainty_takes_the_larger_of_fit_and_run_scatter_plus_model_form():
    assert NamedParam("e", "k", 0.5, 0.3, 0.1, 0.4, 0.0, 1.0, 0.0).stderr == pytest.approx(0.5)
    assert NamedParam("e", "k", 0.5, 0.1, 0.3, 0.4, 0.0, 1.0, 0.0).stderr == pytest.approx(0.5)
    assert NamedParam("e", "k", 0.5, 0.1, 0.3, 0.0, 0.0, 1.0, 0.0).stderr == pytest.approx(0.3)


def test_the_run_jackknife_sees_runs_that_disagree_and_nothing_when_they_agree():
    # a straight-line fit on three runs; the residual of the joint fit at its solution
    rng = np.random.default_rng(3)
    x = np.tile(np.linspace(0.0, 1.0, 20), 3)
    run_of = np.repeat(["a", "b", "c"], 20)
    jac = np.stack([np.ones_like(x), x], axis=1)

    def se(y):
        theta = np.linalg.lstsq(jac, y, rcond=None)[0]
        return run_jackknife_stderr(jac, jac @ theta - y, run_of)

    agree = 1.0 + 2.0 * x
    assert np.allclose(se(agree), 0.0, atol=1e-12)
    # each run's slope differs by about 0.3: the jackknife says so, whatever the noise within runs
    slopes = np.repeat([1.7, 2.0, 2.3], 20)
    disagree = 1.0 + slopes * x + 0.01 * rng.standard_normal(len(x))
    _, s_slope = se(disagree)
    assert 0.1 < s_slope < 0.4
    # leaving a run out is exact for a linear model: compare with refitting on the others
    refits = np.array([np.linalg.lstsq(jac[run_of != g], disagree[run_of != g], rcond=None)[0]
                       for g in "abc"])
    assert s_slope == pytest.approx(np.sqrt(2 / 3 * np.sum((refits[:, 1] - refits[:, 1].mean()) ** 2)))


def test_cross_validation_predicts_each_run_from_the_others_within_the_parameter_ranges():
    rng = np.random.default_rng(5)
    x = np.tile(np.linspace(0.0, 1.0, 20), 3)
    run_of = np.repeat(["a", "b", "c"], 20)
    jac = np.stack([np.ones_like(x), x], axis=1)
    y = 1.0 + np.repeat([1.7, 2.0, 2.3], 20) * x + 0.01 * rng.standard_normal(len(x))
    theta = np.linalg.lstsq(jac, y, rcond=None)[0]
    r = jac @ theta - y
    wide = (np.full(2, -10.0), np.full(2, 10.0))
    cv = cross_validated_residual(jac, r, run_of, wide)
    # exact for a linear model: each run's residual under the fit on the other two
    for g in "abc":
        others = np.linalg.lstsq(jac[run_of != g], y[run_of != g], rcond=None)[0]
        assert np.allclose(cv[run_of == g], jac[run_of == g] @ others - y[run_of == g])
    # held out, a run is predicted worse than it is fitted
    assert np.sum(cv ** 2) > np.sum(r ** 2)
    # a parameter that may not move keeps every prediction at the joint fit's residual
    assert np.allclose(cross_validated_residual(jac, r, run_of, (np.zeros(2), np.full(2, 1e-12))), r)
    # one run: nothing to leave out
    assert np.allclose(cross_validated_residual(jac, r, np.repeat("a", 60), wide), r)


def test_the_tolerance_members_perturb_the_model_they_are_given_after_its_first_part():
    from hwm_sim.apps.diagnosis.modelform import ModelForm
    from hwm_sim.apps.diagnosis.tolerance import ensemble

    seen: list[list[str]] = []

    class Replayer:
        """Features that say which parts built them: 1 per model-form part, 10 per other part."""

        def features(self, run, parts):
            seen.append([type(e).__name__ if isinstance(e, ModelForm) else e for e, _ in parts])
            return {("hold", "x", "a1"): sum(1.0 if isinstance(e, ModelForm) else 10.0 for e, _ in parts)}

    rep, runs = Replayer(), [SimpleNamespace(run_id="r1"), SimpleNamespace(run_id="r2")]
    tol = ensemble(rep, runs, lambda fn, jobs: [fn(j) for j in jobs], members=3,
                   parts=[("recal", {}), ("cabinet", {})])
    assert seen[:2] == [["recal", "cabinet"]] * 2                     # the fitted model itself
    assert all(s == ["recal", "ModelForm", "cabinet"] for s in seen[2:]) and len(seen) == 2 + 3 * 2
    assert np.array_equal(tol.deviations[("r1", "hold", "x", "a1")], np.ones(3))
    nominal = ensemble(Replayer(), runs[:1], lambda fn, jobs: [fn(j) for j in jobs], members=2)
    assert seen[-1] == ["ModelForm"] and nominal.members == 2


def test_a_variant_without_a_rest_pose_is_a_large_gap_not_a_stopped_diagnosis():
    from hwm_sim.apps.diagnosis.effects import Effect
    from hwm_sim.apps.diagnosis.replay import Replayer
    from hwm_sim.core.config import load_config
    from hwm_sim.core.newton import NoConvergence

    class NoRestPose(Effect):
        id = "no_rest_pose"

        def edit_model(self, model, p):
            raise NoConvergence("rest pose of model 6dof: no root near the start")

    run = SimpleNamespace(run_id="r1", cfg=load_config())
    assert Replayer().features(run, [(NoRestPose(), {})]) == {}


def test_a_variant_another_thread_is_simulating_is_waited_for_not_simulated_twice():
    import threading
    import time
    from types import SimpleNamespace

    from hwm_sim.apps.diagnosis.replay import Replayer

    class Slow(Replayer):
        calls = 0

        def _simulate(self, run, parts):
            type(self).calls += 1
            time.sleep(0.2)
            if parts and parts[0][0].id == "fails":
                raise RuntimeError("no rest pose")
            return ("model", run.run_id, True)

    rep, run = Slow(), SimpleNamespace(run_id="r1")
    fails = [(SimpleNamespace(id="fails", params=()), {})]
    got, errors = [], []

    def ask(parts):
        try:
            got.append(rep._simulated(run, parts))
        except RuntimeError as exc:
            errors.append(str(exc))

    threads = [threading.Thread(target=ask, args=([],)) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert Slow.calls == 1 and rep.simulations == 1 and got == [("model", "r1", True)] * 4
    # a failure reaches every thread that waited for it and is not cached
    threads = [threading.Thread(target=ask, args=(fails,)) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert Slow.calls == 2 and errors == ["no rest pose"] * 3 and rep.simulations == 1
    ask(fails)
    assert Slow.calls == 3
