"""The tangent-linear (sensitivity) Jacobians against central differences of the RK4 free
run: stateless libraries (Problem.jacobian_tangent's prefix scan) and libraries with memory
states and delay lines (amphib_rollid.tangent)."""

from __future__ import annotations

import numpy as np
import pytest

from amphib_rollid.simulate import Problem, estimate_scales
from amphib_rollid.tangent import _affine_scan, delay_plan
from amphib_rollid.terms import terms_from_spec

T = np.arange(0.0, 30.0, 0.01)
# a record only sets the data scales (the Jacobian is of the model's free run)
Y = 0.1 * np.exp(-0.05 * T) * np.cos(2.0 * T)


def _central(prob: Problem, th: np.ndarray) -> np.ndarray:
    cols = []
    for i in range(th.size):
        h = 1e-6 * max(abs(th[i]), 1e-2)
        tp, tm = th.copy(), th.copy()
        tp[i] += h
        tm[i] -= h
        cols.append((prob.residual(tp) - prob.residual(tm)) / (2.0 * h))
    return np.column_stack(cols)


def test_the_stateless_tangent_jacobian_matches_central_differences() -> None:
    lib = terms_from_spec('paper,roll_offset')
    prob = Problem(lib, T, Y, {}, 1, estimate_scales(T, Y))
    th = np.array([0.02, 1.0, 0.1, 9.0, 5.0, 0.001, 0.15, 0.0])
    jt = prob.jacobian_tangent(th)
    jf = _central(prob, th)
    rel = np.linalg.norm(jt - jf, axis=0) / np.linalg.norm(jf, axis=0)
    assert np.all(rel < 2e-3), rel


CASES = [
    # wave forcing, a delayed memory (1.6 s: blocks of ~160 intervals) and a breakpoint
    ('linear_damping,linear_restoring,roll_offset,wave_excitation,delayed_memory,'
     'restoring_breakpoint',
     [0.05, 4.0, 0.001, 0.02, 2.1, 0.3, 0.05, 1.0, 1.2, 3.0, 1.6, 0.5, 0.06, 0.1, 0.0],
     5e-3),
    # a plain memory beside a non-linear stiffness (no delay line: one block)
    ('linear_damping,linear_restoring,radiation_memory,cubic_restoring',
     [0.05, 4.0, 1.0, 1.2, 3.0, 2.0, 0.1, 0.0], 5e-4),
    # a delay shorter than half an interval: the read is the interval's start
    ('linear_damping,linear_restoring,delayed_memory',
     [0.05, 4.0, 1.0, 1.2, 3.0, 0.004, 0.1, 0.0], 5e-3),
    # a coupling to an auxiliary channel beside the delayed memory
    ('linear_damping,linear_restoring,delayed_memory,coupling[pitch]',
     [0.05, 4.0, 1.0, 1.2, 3.0, 0.8, 0.5, 0.1, 0.0], 5e-3),
]


@pytest.mark.parametrize('spec,theta,tol', CASES)
def test_the_sensitivity_jacobian_of_memory_models_matches_central_differences(
        spec: str, theta: list[float], tol: float) -> None:
    aux = {'pitch': 0.02 * np.sin(1.3 * T) * np.exp(-0.1 * T)}
    lib = terms_from_spec(spec)
    prob = Problem(lib, T, Y, aux, 1, estimate_scales(T, Y, aux))
    th = np.array(theta)
    assert prob.tangent_available()
    assert delay_plan(lib, T, theta[:lib.n_params]) is not None
    jt = prob.jacobian_tangent(th)
    jf = _central(prob, th)
    rel = np.linalg.norm(jt - jf, axis=0) / np.linalg.norm(jf, axis=0)
    assert np.all(rel < tol), rel
    # and it is not the forward-difference Jacobian in disguise (that agrees to ~1e-5)
    jb = prob.jacobian_batch(th)
    assert np.max(np.linalg.norm(jt - jb, axis=0) / np.linalg.norm(jb, axis=0)) > 1e-6


def test_a_delay_of_a_few_intervals_falls_back_to_forward_differences() -> None:
    lib = terms_from_spec('linear_damping,linear_restoring,delayed_memory,quadratic_damping')
    th = np.array([0.05, 4.0, 1.0, 1.2, 3.0, 0.05, 0.3, 0.1, 0.0])
    prob = Problem(lib, T, Y, {}, 1, estimate_scales(T, Y))
    assert delay_plan(lib, T, list(th[:lib.n_params])) is None
    np.testing.assert_array_equal(prob.jacobian_tangent(th), prob.jacobian_batch(th))
    rel = np.linalg.norm(prob.jacobian_tangent(th) - _central(prob, th), axis=0)
    assert np.all(rel / np.linalg.norm(_central(prob, th), axis=0) < 5e-3)


def test_the_prefix_scan_solves_the_affine_recurrence() -> None:
    rng = np.random.default_rng(3)
    mm = np.eye(4)[None] + 0.05 * rng.normal(size=(37, 4, 4))
    bb = rng.normal(size=(37, 4, 5))
    s0 = rng.normal(size=(4, 5))
    s = s0
    want = []
    for j in range(37):
        s = mm[j] @ s + bb[j]
        want.append(s)
    np.testing.assert_allclose(_affine_scan(mm, bb, s0), np.array(want), rtol=1e-12,
                               atol=1e-12)
