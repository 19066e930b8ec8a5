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

``--diagnose`` instead times the diagnosis (issue 6, "Speed"): ``diagnose(trial, 'linear')``
with the whole library and the automatic ``ladder`` in this one process (workers=1), in
CPU seconds of the process (``time.process_time``, meaningful on a loaded machine, unlike
wall time), on 30 s, 100 Hz hidden-effect trials made by
``amphib_dynamics.hidden_effects.make_trial`` (MCAP written and read back by
``load_trial``, as scripts/bench_hidden_effects.py does) for several effects at 0.02 and
0.1 deg noise, and on the first 30 s after release of the real KVLCC2 record. It prints
per-trial CPU seconds and the medians; ``--save DIR`` writes each trial's diagnose/ladder
JSON, ``--compare DIR`` checks the current results against saved ones (same ranking,
``significant`` flags and verdict; delta BIC and NRMSE within ``--rtol``).

Usage: python scripts/bench_rollid.py [--de-maxiter N] [--skip-de] [--skip-ga]
       python scripts/bench_rollid.py --diagnose [--effects a,b] [--seeds N] [--seed0 S]
           [--ladder-every K] [--save DIR | --compare DIR]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import differential_evolution

from amphib_rollid.model import RollDecayModel

# The shared data sit beside the repository (CI copies shared/ next to its clone).
KVLCC2 = (Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'kvlcc2-roll-decay'
          / 'model_test_21337.csv')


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
        return ivp_cost(t, y, th)

    t0 = time.perf_counter()
    res = differential_evolution(cost, bounds, seed=0, maxiter=maxiter, polish=True,
                                 tol=1e-8, updating='immediate', workers=1)
    return time.perf_counter() - t0, float(res.fun), n_evals, np.asarray(res.x)


#: Effects of the --diagnose bench (default): no effect and a spread of library effects.
DIAG_EFFECTS = ('none', 'quadratic_damping', 'cubic_damping', 'cubic_restoring',
                'coulomb_friction', 'restoring_breakpoint', 'wave_excitation',
                'radiation_memory', 'roll_offset', 'coupling')


def _diag_trials(effects: list[str], noises: list[float], seeds: range, tmp: Path,
                 kvlcc2: Path) -> list[tuple[str, Any]]:
    from amphib_dynamics.hidden_effects import make_trial
    from amphib_rollid.loaders import load_trial
    out: list[tuple[str, Any]] = []
    for seed in seeds:
        for noise in noises:
            for eff in effects:
                name = f'{eff}_{noise:g}_{seed}'
                path = tmp / f'{name}.mcap'
                make_trial(None if eff == 'none' else eff, strength_frac=0.03,
                           noise_deg=noise, seed=seed, out_path=path, duration_s=30.0)
                out.append((name, load_trial(path)))
                path.unlink()
    if kvlcc2.exists():
        out.append(('kvlcc2_w30', load_trial(str(kvlcc2)).window(0.0, 30.0)))
    else:
        print(f'bench: {kvlcc2} not found, KVLCC2 trial skipped', file=sys.stderr)
    return out


def _key(d: dict[str, Any]) -> dict[str, Any]:
    """What --compare checks of one diagnose JSON."""
    return {'rank': [c['spec'] for c in d['candidates']],
            'significant': [c['significant'] for c in d['candidates']],
            'verdict': [d['verdict']['missing_effect'], d['verdict']['unexplained']]}


def _close(a: float, b: float, rtol: float) -> bool:
    return a == b or abs(a - b) <= rtol * max(abs(a), abs(b))


def compare(old: dict[str, Any], new: dict[str, Any], rtol: float) -> list[str]:
    """Differences between two saved trial results (diagnose + optional ladder)."""
    diffs: list[str] = []
    od, nd = old['diagnose'], new['diagnose']
    ko, kn = _key(od), _key(nd)
    for k in ko:
        if ko[k] != kn[k]:
            diffs.append(f'{k}: {ko[k]} -> {kn[k]}')
    worst = 0.0
    for co, cn in zip(od['candidates'], nd['candidates']):
        for f in ('delta_bic', 'nrmse'):
            a, b = co[f], cn[f]
            if a is None or b is None:
                continue
            rel = abs(a - b) / max(abs(a), abs(b), 1e-300)
            worst = max(worst, rel)
            if not _close(a, b, rtol):
                diffs.append(f"{co['spec']} {f}: {a!r} -> {b!r} (rel {rel:.1e})")
    if not _close(od['baseline']['metrics']['nrmse'], nd['baseline']['metrics']['nrmse'], rtol):
        diffs.append('baseline nrmse differs')
    if 'ladder' in old and 'ladder' in new:
        so, sn = old['ladder']['steps'], new['ladder']['steps']
        if [s['added'] for s in so] != [s['added'] for s in sn]:
            diffs.append(f"ladder: {[s['added'] for s in so]} -> {[s['added'] for s in sn]}")
        for a, b in zip(so, sn):
            if not _close(a['nrmse'], b['nrmse'], rtol):
                diffs.append(f"ladder step {a['index']} nrmse {a['nrmse']!r} -> {b['nrmse']!r}")
    new['worst_rel'] = worst
    return diffs


def bench_diagnose(args: argparse.Namespace) -> int:
    """The --diagnose bench: CPU s of diagnose and ladder, one process, workers=1."""
    from amphib_rollid.diagnose import DiagnoseConfig, diagnose
    from amphib_rollid.ladder import ladder
    cfg = DiagnoseConfig(workers=args.workers)
    effects = args.effects.split(',') if args.effects else list(DIAG_EFFECTS)
    seeds = range(args.seed0, args.seed0 + args.seeds)
    with tempfile.TemporaryDirectory(prefix='amphib-bench-rollid-') as tmp:
        trials = _diag_trials(effects, args.noise, seeds, Path(tmp), Path(args.kvlcc2))
    save = Path(args.save) if args.save else None
    if save:
        save.mkdir(parents=True, exist_ok=True)
    cmp_dir = Path(args.compare) if args.compare else None
    t_d: list[float] = []
    t_l: list[float] = []
    n_diff = 0
    worst = 0.0
    for i, (name, tr) in enumerate(trials):
        c0 = time.process_time()
        d = diagnose(tr, 'linear', config=cfg)
        cd = time.process_time() - c0
        t_d.append(cd)
        res: dict[str, Any] = {'diagnose': d.to_dict(), 'cpu_diagnose_s': cd}
        msg = f'{name:<32} diagnose {cd:6.2f} s CPU'
        if args.ladder_every and (i % args.ladder_every == 0 or name.startswith('kvlcc2')):
            c0 = time.process_time()
            lad = ladder(tr, config=cfg)
            cl = time.process_time() - c0
            t_l.append(cl)
            res['ladder'] = lad.to_dict()
            res['cpu_ladder_s'] = cl
            msg += f'  ladder {cl:6.2f} s CPU ({len(lad.steps) - 1} added)'
        msg += f"  -> {d.missing_effect} unexpl={d.unexplained}"
        if save:
            (save / f'{name}.json').write_text(json.dumps(res, indent=1) + '\n')
        if cmp_dir and (cmp_dir / f'{name}.json').exists():
            old = json.loads((cmp_dir / f'{name}.json').read_text())
            res = json.loads(json.dumps(res))
            diffs = compare(old, res, args.rtol)
            worst = max(worst, res['worst_rel'])
            n_diff += bool(diffs)
            msg += ('  SAME' if not diffs else '  DIFF: ' + '; '.join(diffs))
            msg += f" (worst rel {res['worst_rel']:.1e})"
        print(msg, flush=True)
    print(f'diagnose: median {float(np.median(t_d)):.2f} s CPU over {len(t_d)} trials '
          f'(min {min(t_d):.2f}, max {max(t_d):.2f}); workers={args.workers}')
    if t_l:
        print(f'ladder  : median {float(np.median(t_l)):.2f} s CPU over {len(t_l)} trials '
              f'(min {min(t_l):.2f}, max {max(t_l):.2f})')
    if cmp_dir:
        print(f'compare with {cmp_dir}: {n_diff} trial(s) differ; worst relative '
              f'delta_bic/nrmse difference {worst:.1e}')
    return 1 if n_diff else 0


def main() -> int:
    from _args import add_seed_arguments, integer, real, reals  # scripts/_args.py
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--de-maxiter', type=integer(1, 100000), default=15,
                    help='generations of differential evolution, 1 .. 100000 (default 15)')
    ap.add_argument('--skip-de', action='store_true')
    ap.add_argument('--skip-ga', action='store_true')
    ap.add_argument('--diagnose', action='store_true',
                    help='time diagnose/ladder in CPU s instead (issue 6)')
    ap.add_argument('--effects', default=None, help='--diagnose: comma list (none = no effect)')
    ap.add_argument('--noise', type=reals(0.0, 1.0), default='0.02,0.1',
                    help='--diagnose: noise levels, deg, each 0 .. 1')
    add_seed_arguments(ap, default=1)      # --diagnose: --seeds per cell, --seed0
    ap.add_argument('--ladder-every', type=integer(0, 100000), default=3,
                    help='--diagnose: run the ladder on every K-th trial and KVLCC2 '
                         '(0: never; 0 .. 100000)')
    ap.add_argument('--workers', type=integer(1, 16), default=1,
                    help='--diagnose: DiagnoseConfig.workers, 1 .. 16 (default 1)')
    ap.add_argument('--save', default=None, help='--diagnose: write result JSONs here')
    ap.add_argument('--compare', default=None, help='--diagnose: compare with saved JSONs')
    ap.add_argument('--rtol', type=real(0.0, 1.0), default=1e-6,
                    help='--compare tolerance, 0 .. 1 (default 1e-6)')
    ap.add_argument('--kvlcc2', default=str(KVLCC2), help='--diagnose: the KVLCC2 CSV '
                    '(default: ../shared/data/kvlcc2-roll-decay/ beside the repository)')
    args = ap.parse_args()
    if args.diagnose:
        return bench_diagnose(args)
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
