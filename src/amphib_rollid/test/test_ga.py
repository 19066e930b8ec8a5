"""Tests of the paper's genetic algorithm (amphib_rollid.ga); truth from solve_ivp here."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amphib_rollid.ga import GAConfig, run_ga
from amphib_rollid.model import RollDecayModel
from amphib_rollid.simulate import Problem, estimate_scales
from amphib_rollid.terms import terms_from_spec

T = np.arange(0.0, 10.0, 0.01)


def decay(seed: int, n_ix: float = 0.05, k_ix: float = 9.0) -> np.ndarray:
    sol = solve_ivp(lambda t, s: [s[1], -2 * n_ix * s[1] - k_ix * s[0]], (0, T[-1]),
                    [0.1, 0.0], t_eval=T, rtol=1e-11, atol=1e-13)
    return sol.y[0] + np.random.default_rng(seed).normal(0, math.radians(0.05), T.size)


SMALL = GAConfig(population=16, generations=8)


def test_same_seed_same_result_bit_for_bit() -> None:
    y = decay(0)
    a = RollDecayModel('linear', optimizer='ga', seed=11, ga=SMALL).fit(T, y)
    b = RollDecayModel('linear', optimizer='ga', seed=11, ga=SMALL).fit(T, y)
    assert a.theta_.tobytes() == b.theta_.tobytes()
    assert a.history_ == b.history_
    assert a.cost_ == b.cost_
    c = RollDecayModel('linear', optimizer='ga', seed=12, ga=SMALL).fit(T, y)
    assert c.theta_.tobytes() != a.theta_.tobytes()


def test_history_is_kept_and_never_increases_with_elitism() -> None:
    y = decay(1)
    m = RollDecayModel('linear', optimizer='ga', seed=0, ga=SMALL).fit(T, y)
    h = np.array(m.history_)
    assert h.size == SMALL.generations + 1
    assert np.all(np.diff(h) <= 0.0)
    assert h[-1] < h[0]


def test_ga_finds_the_linear_coefficients() -> None:
    y = decay(2)
    prob = Problem(terms_from_spec('linear'), T, y, {}, 1, estimate_scales(T, y))
    res = run_ga(prob, GAConfig(population=30, generations=40), np.random.default_rng(3))
    assert res.theta[0] == pytest.approx(0.05, rel=0.1)
    assert res.theta[1] == pytest.approx(9.0, rel=0.01)
    assert res.n_evals == 30 + 40 * (30 - 2)
    assert np.all(res.theta >= prob.lower) and np.all(res.theta <= prob.upper)


def test_gaconfig_checks_ranges() -> None:
    with pytest.raises(ValueError, match='population'):
        GAConfig(population=2)
    with pytest.raises(ValueError, match='mutation_rate'):
        GAConfig(mutation_rate=1.5)
    with pytest.raises(ValueError, match='elitism'):
        GAConfig(population=10, elitism=10)
