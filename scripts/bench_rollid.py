#!/usr/bin/env python3
"""Benchmark of the roll identification estimators (issue 5, "Speed").

On a 30 s, 100 Hz decay with the 5-parameter model of eq. (10) (plus the fitted initial
state: 7 unknowns), once on a synthetic trial (truth by solve_ivp, 0.05 deg noise) and
once on the real KVLCC2 record, it times:

- ``fast``  RollDecayModel(optimizer='fast') (whole fit incl. CI, without the eq. 9
  reference fit for rer_linear),
- ``ga``    RollDecayModel(optimizer='ga') with the default GAConfig,
- ``de``    scipy.optimize.differential_evolution on the same cost (0.5 * sum of squared
  free-run residuals), each evaluation a solve_ivp (RK45, rtol 1e-8) of eq. (10), same
  search box as the GA, seed 0, polish on; one run.

Prints a table (time s, cost rad^2, NRMSE %) and the speed-up of fast over DE. Numbers go
to docs/rollid.md. Timings on a shared machine are provisional.

Usage: python scripts/bench_rollid.py [--de-maxiter N] [--skip-de] [--skip-ga]
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import differential_evolution

from amphib_rollid.model import RollDecayModel

KVLCC2 = Path('/work/shared/data/kvlcc2-roll-decay/model_test_21337.csv')


def synthetic() -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(0.0, 30.0, 0.01)

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        x, v = s
        return [v, -2 * 0.02 * v - 1.0 * abs(v) * v - 0.3 * v ** 3 - 9.0 * x
                - 5.0 * x * abs(x)]
    y = solve_ivp(rhs, (0, t[-1]), [0.15, 0.0], t_eval=t, rtol=1e-11, atol=1e-13).y[0]
    return t, y + np.random.default_rng(0).normal(0, math.radians(0.05), t.size)


def kvlcc2() -> tuple[np.ndarray, np.ndarray]:
    data = np.loadtxt(KVLCC2, delimiter=',', skiprows=1, usecols=(0, 4))
    t, phi = data[:, 0], data[:, 1]
    near = (t > 24.0) & (t < 26.0)
    i = np.flatnonzero(near)[np.argmax(np.abs(phi[near]))]
    off = float(np.mean(phi[t > t[-1] - 20.0]))
    sel = (t >= t[i]) & (t <= t[i] + 30.0)
    return t[sel] - t[i], phi[sel] - off


def ivp_cost(t: np.ndarray, y: np.ndarray, th: np.ndarray) -> float:
    """The DE's cost: 0.5 SSE of the solve_ivp (RK45, rtol 1e-8) free run of eq. (10)."""
    n, d, e, k, p, x0, v0 = th

    def rhs(_t: float, s: np.ndarray) -> list[float]:
        x, v = s
        return [v, -2 * n * v - d * abs(v) * v - e * v ** 3 - k * x - p * x * abs(x)]
    sol = solve_ivp(rhs, (t[0], t[-1]), [x0, v0], t_eval=t, rtol=1e-8, atol=1e-10)
    if not sol.success or sol.y.shape[1] != t.size:
        return 1e6
    r = sol.y[0] - y
    return 0.5 * float(r @ r)


def de_fit(t: np.ndarray, y: np.ndarray, bounds: list[tuple[float, float]],
           maxiter: int) -> tuple[float, float, int, np.ndarray]:
    n_evals = 0

    def cost(th: np.ndarray) -> float:
        nonlocal n_evals
        n_evals += 1
        n, d, e, k, p, x0, v0 = th

        def rhs(_t: float, s: np.ndarray) -> list[float]:
            x, v = s
            return [v, -2 * n * v - d * abs(v) * v - e * v ** 3 - k * x - p * x * abs(x)]
        sol = solve_ivp(rhs, (t[0], t[-1]), [x0, v0], t_eval=t, rtol=1e-8, atol=1e-10)
        if not sol.success or sol.y.shape[1] != t.size:
            return 1e6
        r = sol.y[0] - y
        return 0.5 * float(r @ r)

    t0 = time.perf_counter()
    res = differential_evolution(cost, bounds, seed=0, maxiter=maxiter, polish=True,
                                 tol=1e-8, updating='immediate', workers=1)
    return time.perf_counter() - t0, float(res.fun), n_evals, np.asarray(res.x)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--de-maxiter', type=int, default=15)
    ap.add_argument('--skip-de', action='store_true')
    ap.add_argument('--skip-ga', action='store_true')
    args = ap.parse_args()
    cases = [('synthetic eq.10', synthetic())]
    if KVLCC2.exists():
        cases.append(('KVLCC2 21337', kvlcc2()))
    for name, (t, y) in cases:
        rng_y = float(y.max() - y.min())
        print(f'== {name}: {t.size} samples, {t[-1] - t[0]:.1f} s')
        times = []
        for _ in range(3):
            t0 = time.perf_counter()
            fast = RollDecayModel('paper', optimizer='fast', linear_reference=False).fit(t, y)
            times.append(time.perf_counter() - t0)
        tf = float(np.median(times))
        print(f'fast : {tf:8.3f} s  cost {fast.cost_:.6e}  NRMSE {100 * fast.metrics_.nrmse:.4f} %'
              f'  (min {min(times):.3f} s)')
        sim_t = []
        th = fast.theta_
        for _ in range(20):
            t0 = time.perf_counter()
            fast.problem_.simulate(th)
            sim_t.append(time.perf_counter() - t0)
        print(f'       one free-run simulation: {1e3 * float(np.median(sim_t)):.2f} ms')
        if not args.skip_ga:
            t0 = time.perf_counter()
            ga = RollDecayModel('paper', optimizer='ga', seed=0, linear_reference=False)
            ga.fit(t, y)
            tg = time.perf_counter() - t0
            print(f'ga   : {tg:8.3f} s  cost {ga.cost_:.6e}  NRMSE {100 * ga.metrics_.nrmse:.4f} %'
                  f'  ({len(ga.history_) - 1} generations of {ga.ga.population})')
        if not args.skip_de:
            prob = fast.problem_
            bounds = list(zip(prob.search_lower.tolist(), prob.search_upper.tolist()))
            td, cd, ne, th_de = de_fit(t, y, bounds, args.de_maxiter)
            nr = math.sqrt(2 * cd / t.size) / rng_y
            print(f'de   : {td:8.3f} s  cost {cd:.6e}  NRMSE {100 * nr:.4f} %  ({ne} solve_ivp, '
                  f'maxiter {args.de_maxiter})')
            # the same cost evaluated both ways (integrator differences are ~1e-6 relative)
            c_fast_ivp = ivp_cost(t, y, fast.theta_)
            c_de_rk4 = prob.cost(th_de)
            print(f'       cross-check: fast optimum under the DE cost {c_fast_ivp:.6e}; '
                  f'DE optimum under the RK4 cost {c_de_rk4:.6e}')
            print(f'speed-up fast vs DE: {td / tf:.0f}x; fast cost <= DE cost (DE\'s '
                  f'integrator): {c_fast_ivp <= cd * (1 + 1e-9)}; (RK4): '
                  f'{fast.cost_ <= c_de_rk4 * (1 + 1e-9)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
