#!/usr/bin/env python3
"""Benchmark: does ``rollid vehicle-diagnose`` find the hidden vehicle effect?

For each library effect (and for no effect), at a strength that carries >= 3 % of the RMS
longitudinal force, over SEEDS seeds and the noise levels given, a field-trial MCAP is made
by amphib_dynamics.hidden_vehicle_effects (truth side) and diagnosed by
amphib_rollid.vehicle.diagnose, which sees only the MCAP. Per condition it reports:

- rank1: the hidden effect ranked first (and significant);
- fall50: with it added (refitted, 1 ms run), the error fell by >= 50 %;
- floor12: the final error is <= 1.2x the noise floor;
- for no hidden effect: false alarm = any effect named (missing_effect not None);
- for an effect OUTSIDE the library (``driveline_efficiency``, ``internal_resistance_speed``,
  ``bow_buoyancy_deficit`` of amphib_dynamics.hidden_vehicle_effects.OUTSIDE_EFFECTS):
  unexplained = the verdict says unexplained and names no effect.

One condition alone: ``--effects bow_buoyancy_deficit`` (any comma list of conditions).

Each rate comes with its 95 % Clopper-Pearson bound (one-sided: lower for a success rate,
upper for the false-alarm rate).

Usage::

    python scripts/bench_vehicle_effects.py --seeds 30 --noise 1,2.5 --jobs 1 \
        --json bench_vehicle_effects.json
    python scripts/bench_vehicle_effects.py --summarize bench_vehicle_effects.json
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

from amphib_dynamics.hidden_vehicle_effects import OUTSIDE_EFFECTS as OUTSIDE
from amphib_dynamics.hidden_vehicle_effects import TRIAL_EFFECTS as EFFECTS


def _one(job: tuple[str | None, float | None, float, int, float]) -> dict[str, Any]:
    effect, strength, noise, seed, frac = job
    from amphib_dynamics import hidden_vehicle_effects as hve
    from amphib_rollid.vehicle.diagnose import diagnose
    from amphib_rollid.vehicle.model import model_for_run
    from amphib_rollid.vehicle.run import load_run
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f'trial_{effect}_{seed}.mcap'
        hve.make_vehicle_trial(effect, strength=strength, strength_frac=frac,
                               noise_level=noise, seed=seed, out_path=path)
        t1 = time.perf_counter()
        run = load_run(path)
        model = model_for_run(run)
        d = diagnose(run, model.params, model.initial)
    t2 = time.perf_counter()
    top = d.candidates[0]
    v = d.verdict
    final = v.get('final_error')
    base_err = float(d.baseline['metrics']['error'])  # type: ignore[index]
    named = v['missing_effect']
    return {
        'effect': effect, 'noise': noise, 'seed': seed, 'strength': strength,
        'named': named, 'unexplained': v['unexplained'],
        'closest': v.get('closest_effect'), 'top': top.effect,
        'top_significant': top.significant, 'top_delta_bic': top.delta_bic,
        'top_error': top.error, 'top_fall': top.error_fall,
        'second': d.candidates[1].effect if len(d.candidates) > 1 else None,
        'second_delta_bic': d.candidates[1].delta_bic if len(d.candidates) > 1 else None,
        'baseline_error': base_err, 'final_error': final,
        'fall': (None if final is None else (base_err - float(final)) / base_err),  # type: ignore[arg-type]
        'gen_s': t1 - t0, 'diag_s': t2 - t1, 'sims': d.n_sims,
    }


def main(argv: list[str] | None = None) -> int:
    from _args import (  # scripts/_args.py: run as a script
        add_seed_arguments,
        integer,
        real,
        reals,
    )
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_seed_arguments(ap, 10)
    ap.add_argument('--noise', type=reals(0.0, 100.0), default='1,2.5',
                    help='comma list of noise levels, each 0 .. 100 (default 1,2.5)')
    ap.add_argument('--frac', type=real(0.001, 0.5), default=0.03,
                    help='strength fraction, 0.001 .. 0.5 (default 0.03; the issue asks >= 0.03)')
    ap.add_argument('--effects', default=','.join(EFFECTS) + ',driveline_efficiency,none',
                    help=f'comma list of {", ".join(EFFECTS + OUTSIDE)}, none')
    ap.add_argument('--jobs', type=integer(1, 16), default=2, help='processes, 1 .. 16')
    ap.add_argument('--json', default=None, help='write all rows as JSON')
    ap.add_argument('--summarize', metavar='JSON', default=None,
                    help='only print the table of a previous --json file')
    ap.add_argument('--code', default=None,
                    help='with --summarize: only rows whose "code" tag is in this comma list')
    ap.add_argument('--tag', default=None, help='store this "code" tag in every row')
    args = ap.parse_args(argv)
    noises = args.noise
    effects: list[str | None] = [None if e == 'none' else e for e in args.effects.split(',')]
    if args.summarize:
        try:
            rows_in = json.loads(Path(args.summarize).read_text(encoding='utf-8'))
            if not isinstance(rows_in, list):
                raise ValueError('not a list of result rows')
        except (OSError, UnicodeDecodeError, ValueError) as err:
            ap.error(f'--summarize: cannot read the results {args.summarize}: {err}')
        if args.code:
            tags = args.code.split(',')
            rows_in = [r for r in rows_in if r.get('code') in tags]
        if '--effects' not in (argv if argv is not None else sys.argv):
            present = {r['effect'] for r in rows_in}
            effects = [e for e in (*EFFECTS, *OUTSIDE, None) if e in present]
        _table(rows_in, effects, noises)
        return 0
    bad = [e for e in effects if e is not None and e not in EFFECTS + OUTSIDE]
    if bad:
        print(f'error: unknown effect {bad[0]!r}', file=sys.stderr)
        return 2
    from amphib_dynamics import hidden_vehicle_effects as hve
    strengths: dict[str | None, float | None] = {None: None}
    for e in effects:
        if e is not None and e != 'wave_force':  # the wave is calibrated per seed (period)
            strengths[e] = hve.calibrate(e, args.frac)
            print(f'calibrated {e}: strength {strengths[e]:.4g}', file=sys.stderr)
    strengths['wave_force'] = None
    jobs = [(e, strengths[e], n, args.seed0 + s, args.frac)
            for s in range(args.seeds) for n in noises for e in effects]
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        for row in pool.map(_one, jobs):
            if args.tag:
                row['code'] = args.tag
            rows.append(row)
            print(json.dumps(row), file=sys.stderr)
            if args.json:
                Path(args.json).write_text(json.dumps(rows, indent=1))
    print(f'# {len(rows)} trials in {time.perf_counter() - t0:.0f} s wall', file=sys.stderr)
    _table(rows, effects, noises)
    return 0


def _excess(e: float) -> float:
    """Model part of an error in noise units: sqrt(e^2 - 1) (the noise floor removed)."""
    return max(e * e - 1.0, 0.0) ** 0.5


def clopper_pearson(k: int, n: int, *, upper: bool = False, conf: float = 0.95) -> float:
    """One-sided Clopper-Pearson bound of a binomial rate k/n at confidence ``conf``:
    the lower bound (``upper`` False) or the upper bound."""
    from scipy import stats
    if n == 0:
        return float('nan')
    if upper:
        return 1.0 if k == n else float(stats.beta.ppf(conf, k + 1, n - k))
    return 0.0 if k == 0 else float(stats.beta.ppf(1.0 - conf, k, n - k + 1))


def _pct(k: int, n: int, *, upper: bool = False) -> str:
    """'k/n (>= lower %)' or, for a false-alarm rate, '(<= upper %)'."""
    b = 100 * clopper_pearson(k, n, upper=upper)
    return f'{k}/{n} ({"<=" if upper else ">="}{b:.0f}%)'


def _table(rows: list[dict[str, Any]], effects: list[str | None], noises: list[float]) -> None:
    print(f'{"effect":<26}{"noise":>6}{"n":>4}{"ranked 1st+named (CP95)":>25}{"fall50":>8}'
          f'{"floor1.2":>9}{"xfall50":>8}{"false alarm / unexplained (CP95)":>34}'
          f'{"diag s":>8}{"e0":>7}  named instead')
    for e in effects:
        for n in noises:
            rs = [r for r in rows if r['effect'] == e and r['noise'] == n]
            if not rs:
                continue
            k = len(rs)
            ds = sorted(r['diag_s'] for r in rs)
            med = ds[len(ds) // 2]
            e0s = sorted(r['baseline_error'] for r in rs)
            e0 = e0s[len(e0s) // 2]
            others: dict[str, int] = {}
            for r in rs:
                if r['named'] is not None and r['named'] != e:
                    others[r['named']] = others.get(r['named'], 0) + 1
            inst = ', '.join(f'{a} {b}' for a, b in sorted(others.items()))
            if e is None or e in OUTSIDE:
                if e is None:
                    txt = 'false alarm ' + _pct(sum(r['named'] is not None for r in rs), k,
                                                upper=True)
                else:
                    txt = 'unexplained ' + _pct(sum(r['named'] is None and r['unexplained']
                                                    for r in rs), k)
                print(f'{e or "(none)":<26}{n:>6g}{k:>4}{"":>25}{"":>8}{"":>9}{"":>8}'
                      f'{txt:>34}{med:>8.1f}{e0:>7.2f}  {inst}')
                continue
            r1 = sum(r['named'] == e for r in rs)
            f50 = sum(r['named'] == e and r['fall'] is not None and r['fall'] >= 0.5
                      for r in rs)
            fl = sum(r['named'] == e and r['final_error'] is not None
                     and r['final_error'] <= 1.2 for r in rs)
            xf = sum(r['named'] == e and r['final_error'] is not None
                     and _excess(r['final_error']) <= 0.5 * _excess(r['baseline_error'])
                     for r in rs)
            print(f'{e:<26}{n:>6g}{k:>4}{_pct(r1, k):>25}{100 * f50 / k:>7.0f}%'
                  f'{100 * fl / k:>8.0f}%{100 * xf / k:>7.0f}%{"":>34}{med:>8.1f}{e0:>7.2f}'
                  f'  {inst}')


if __name__ == '__main__':
    sys.exit(main())
