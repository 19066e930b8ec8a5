"""Tests of the fast estimator (amphib_rollid.fast) and of the confidence intervals.

Truth: solve_ivp of eq. (9)/(10) written here, seeded noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from amphib_rollid.fast import bounded_lm, equation_error
from amphib_rollid.ga import GAConfig
from amphib_rollid.model import RollDecayModel
from amphib_rollid.simulate import Problem, estimate_scales
from amphib_rollid.terms import terms_from_spec

NOISE = math.radians(0.05)


def truth(t: np.ndarray, x0: float, n: float, k: float, d: float = 0.0,
          p: float = 0.0) -> np.ndarray:
    def rhs(_t: float, s: np.ndarray) -> list[float]:
        x, v = s
        return [v, -2 * n * v - d * abs(v) * v - k * x - p * x * abs(x)]
    return np.asarray(solve_ivp(rhs, (t[0], t[-1]), [x0, 0.0], t_eval=t, method='DOP853',
                                rtol=1e-11, atol=1e-13).y[0])


def test_equation_error_start_is_close() -> None:
    t = np.arange(0.0, 20.0, 0.01)
    y = truth(t, 0.12, 0.04, 9.0) + np.random.default_rng(0).normal(0, NOISE, t.size)
    prob = Problem(terms_from_spec('linear'), t, y, {}, 1, estimate_scales(t, y))
    th = equation_error(prob)
    assert th[0] == pytest.approx(0.04, rel=0.15)
    assert th[1] == pytest.approx(9.0, rel=0.02)
    assert th[2] == pytest.approx(0.12, abs=0.005)


def test_fast_reaches_the_ga_cost_or_better() -> None:
    t = np.arange(0.0, 12.0, 0.01)
    y = truth(t, 0.15, 0.02, 9.0, d=1.0, p=5.0) + \
        np.random.default_rng(1).normal(0, NOISE, t.size)
    ga = RollDecayModel('paper', optimizer='ga', seed=0,
                        ga=GAConfig(population=24, generations=15),
                        linear_reference=False).fit(t, y)
    fast = RollDecayModel('paper', optimizer='fast', linear_reference=False).fit(t, y)
    assert fast.cost_ <= ga.cost_
    assert fast.optimizer_used_ == 'fast'
    # the free-run error of the fast fit is at the noise floor
    assert math.radians(fast.metrics_.rmse_deg) <= 1.2 * NOISE


def test_auto_keeps_the_best_of_fast_and_ga_on_a_multimodal_library() -> None:
    t = np.arange(0.0, 10.0, 0.01)

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        x, v = s
        kink = math.copysign(max(abs(x) - 0.06, 0.0), x)
        return [v, -0.06 * v - 9.0 * x + 4.0 * kink]  # side body leaves the water
    y = solve_ivp(rhs, (0, t[-1]), [0.15, 0.0], t_eval=t, rtol=1e-11, atol=1e-13,
                  max_step=0.01).y[0] + np.random.default_rng(4).normal(0, NOISE, t.size)
    lib = 'linear,restoring_breakpoint'
    fast = RollDecayModel(lib, optimizer='fast', linear_reference=False).fit(t, y)
    auto = RollDecayModel(lib, optimizer='auto', seed=1, linear_reference=False).fit(t, y)
    assert auto.cost_ <= fast.cost_
    assert auto.history_  # the GA ran
    assert auto.params_['phi_b'] == pytest.approx(0.06, rel=0.1)
    assert auto.params_['dk/Ix'] == pytest.approx(-4.0, rel=0.1)


def test_bounded_lm_matches_scipy_on_a_bounded_problem() -> None:
    rng = np.random.default_rng(2)
    a = rng.normal(size=(200, 3))
    b = a @ np.array([1.0, -2.0, 0.5]) + rng.normal(0, 0.1, 200)
    lo, hi = np.array([0.0, -1.0, 0.0]), np.array([5.0, 5.0, 5.0])

    def fun(x: np.ndarray) -> np.ndarray:
        return a @ x - b

    x, _, _, ok, _ = bounded_lm(fun, lambda x: a, np.array([1.0, 1.0, 1.0]), lo, hi,
                                np.ones(3), 200, 1e-12)
    ref = least_squares(fun, np.array([1.0, 1.0, 1.0]), bounds=(lo, hi), method='trf',
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    assert ok
    np.testing.assert_allclose(x, ref.x, atol=1e-6)
    assert x[1] == pytest.approx(-1.0)  # held at its bound


def _coverage(seeds: range, lib: str, truth_p: dict[str, float], duration: float) -> dict:
    t = np.arange(0.0, duration, 0.01)
    clean = truth(t, 0.15, truth_p['N/Ix'], truth_p['k/Ix'], d=truth_p.get('d/Ix', 0.0))
    hits = {k: 0 for k in truth_p}
    for s in seeds:
        y = clean + np.random.default_rng(1000 + s).normal(0, NOISE, t.size)
        m = RollDecayModel(lib, optimizer='fast', linear_reference=False).fit(t, y)
        for k, v in truth_p.items():
            lo, hi = m.ci_[k]
            hits[k] += int(lo <= v <= hi)
    return {k: h / len(seeds) for k, h in hits.items()}


@pytest.mark.slow
def test_confidence_intervals_cover_the_truth_about_95_percent() -> None:
    cov = _coverage(range(40), 'linear', {'N/Ix': 0.04, 'k/Ix': 9.0}, 20.0)
    for k, c in cov.items():
        assert 0.85 <= c <= 1.0, (k, c)
    cov2 = _coverage(range(30), 'linear_damping,quadratic_damping,linear_restoring',
                     {'N/Ix': 0.02, 'd/Ix': 1.0, 'k/Ix': 9.0}, 15.0)
    for k, c in cov2.items():
        assert 0.83 <= c <= 1.0, (k, c)
