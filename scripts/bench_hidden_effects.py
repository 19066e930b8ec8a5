#!/usr/bin/env python3
"""Benchmark of the roll diagnosis on trials with a hidden effect (issue 6).

For every library effect, no effect, and the out-of-library 'second_mode', over N seeds
and two noise levels, a trial is made by dyn-roll's truth-side generator
(``amphib_dynamics.hidden_effects.make_trial``), written to MCAP and read back through
``amphib_rollid.loaders.load_trial``; ``amphib_rollid.diagnose.diagnose`` sees only that
Trial. The bench (truth side) then scores the diagnosis:

- the hidden effect ranked first (and: inside the group of candidates indistinguishable
  from the first, |delta BIC| <= 2 of it);
- NRMSE fall after adding the hidden effect (its candidate) and the NRMSE over the noise
  floor (noise floor = the generator's white noise sigma / measured range);
- on trials without an effect: false alarms (an effect named);
- on 'second_mode' trials: ``unexplained`` flagged;
- truth side only: the model error against the noise-free roll (the generator knows it;
  the diagnosis never sees it): NRMSE of the free run of the baseline and of every
  candidate (with its fitted parameters from the diagnosis) vs the clean truth, so that the
  error fall is not bounded by the noise floor.
- with ``--oracle``, truth side only: what an ideal test could do on the same records. Each
  (effect, share, seed) is diagnosed once more on its noise-free roll (same cut, the clean
  truth in place of the measured roll): every candidate's fit to it is the nearest curve of
  that effect's family to the truth, D = ||truth - projection|| (rad). At a noise sigma,
  d = D / sigma; an ideal test that knew the truth and its nearest rival curve exactly (of
  the effects with no more added parameters) would still take one for the other in
  Phi(-d/2) (``amphib_rollid.stats.confusion_probability``): the cell's mean of
  1 - Phi(-d/2) is the ranked-first rate no method reaches over both effects of the pair.
  For the second mode, the leftover of the best library fit is detected by an ideal
  matched filter at 1 % false alarm with probability Phi(d - 2.33); an ideal energy test
  that knows the bands where the verdict looks (roll band and the band above, nu degrees
  of freedom) but not the leftover's shape, at the verdict's level (BAND_P), with all of
  the leftover's energy in those bands, flags it with P(chi'^2(nu, d^2) > chi^2_nu(1 -
  BAND_P)): a reference for a test that does not know the shape it looks for (not a
  strict ceiling: a leftover whose energy sits in fewer ordinates than the bands hold
  is seen more easily by a test that finds them).

Results go to a JSON-lines file (one trial per line, so an interrupted run keeps what it
did; ``--table-only`` rebuilds the table from it) and to ``docs/hidden-effects.md`` (table)
and ``docs/hidden-effects.png``.

Usage::

    scripts/bench_hidden_effects.py [--seeds 30] [--noise 0.02,0.1] [--strength 0.03]
        [--second-mode-strength 0.03,0.15] [--workers 2] [--out docs/hidden-effects.md]
        [--oracle]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import math
import os
from pathlib import Path
import sys
import tempfile
import time
from typing import Any

ROOT = Path(__file__).resolve().parent.parent


def clean_truth(trial_phi: Any, measured_rad: Any, truth_rad: Any) -> Any:
    """The noise-free roll on the trial's samples (truth side only).

    The loader cuts the record at the release and removes the rest level: the trial's
    samples are the measured roll ``measured_rad[j0:j0 + n]`` minus a constant. ``j0`` is
    found where that difference is constant (the same noise samples), and the same cut and
    offset are applied to the noise-free ``truth_rad``. Raises ValueError when no shift
    matches (the loader resampled).
    """
    import numpy as np
    y = np.asarray(trial_phi, dtype=float)
    meas = np.asarray(measured_rad, dtype=float)
    n, m = y.size, min(y.size, 200)
    best_j, best_sd = -1, math.inf
    for j in range(0, meas.size - n + 1):
        sd = float(np.std(meas[j:j + m] - y[:m]))
        if sd < best_sd:
            best_j, best_sd = j, sd
    if best_j < 0 or best_sd > 1e-3 * max(float(np.std(y)), 1e-12):
        raise ValueError('clean truth: no shift of the measured roll matches the trial')
    off = float(np.mean(meas[best_j:best_j + n] - y))
    return np.asarray(truth_rad, dtype=float)[best_j:best_j + n] - off


def _clean_nrmse(clean: Any, model: Any) -> float | None:
    from amphib_rollid import stats
    try:
        v = stats.nrmse(clean, model)
    except ValueError:
        return None
    return v if math.isfinite(v) else None


def _one(job: tuple[str | None, float, float, int, str]) -> dict[str, Any]:
    effect, strength, noise, seed, tmp = job
    import numpy as np

    from amphib_dynamics.hidden_effects import generate
    from amphib_dynamics.tank import write_mcap
    from amphib_rollid.diagnose import DiagnoseConfig, diagnose
    from amphib_rollid.errors import RollIdError
    from amphib_rollid.loaders import load_trial

    name = f'{effect or "none"}_{strength:g}_{noise:g}_{seed}'
    path = Path(tmp) / f'{name}.mcap'
    if path.exists():
        path.unlink()
    row: dict[str, Any] = {'effect': effect, 'strength': strength, 'noise_deg': noise,
                           'seed': seed}
    t0 = time.perf_counter()
    try:
        rec, _ = generate(effect, strength_frac=strength, noise_deg=noise, seed=seed)
        write_mcap(rec, path)           # what make_trial does, keeping the clean truth
        trial = load_trial(path)
    except (RollIdError, OSError, ValueError, RuntimeError) as err:
        row['error'] = f'{type(err).__name__}: {err}'
        return row
    finally:
        t_gen = time.perf_counter() - t0
    t1 = time.perf_counter()
    try:
        d = diagnose(trial, 'linear', config=DiagnoseConfig(workers=1))
    except (RollIdError, ValueError) as err:
        row['error'] = f'diagnose: {type(err).__name__}: {err}'
        return row
    t_diag = time.perf_counter() - t1
    path.unlink()
    rng = float(trial.phi.max() - trial.phi.min())
    # truth side: model error against the noise-free roll (never shown to diagnose)
    try:
        clean = clean_truth(trial.phi, np.radians(rec.euler_deg[:, 0]), rec.phi_rad)
        base_clean = _clean_nrmse(clean, d.baseline.predict())
        cand_clean = [_clean_nrmse(clean, c.model.predict()) for c in d.candidates]
    except ValueError as err:
        row['clean_error'] = str(err)
        base_clean, cand_clean = None, [None] * len(d.candidates)
    row.update(
        t_gen_s=t_gen, t_diag_s=t_diag, n=trial.n, range_deg=math.degrees(rng),
        floor=math.radians(noise) / rng, base_nrmse=d.baseline.nrmse,
        base_nrmse_clean=base_clean,
        base_eon=math.sqrt(d.baseline.sse / d.baseline.n) / d.noise_sigma_rad
        if d.noise_sigma_rad > 0 else None,
        noise_sigma_est_deg=math.degrees(d.noise_sigma_rad),
        missing=d.missing_effect, unexplained=d.unexplained, summary=d.summary,
        candidates=[{'spec': c.spec, 'effect': c.effect, 'delta_bic': c.delta_bic,
                     'nrmse': c.nrmse, 'significant': c.significant, 'p': c.p_value,
                     'nrmse_clean': cc, 'added_params': c.added_params,
                     'eon': c.error_over_noise, 'lb_p': c.ljung_box_p}
                    for c, cc in zip(d.candidates, cand_clean)])
    return row


def _oracle(job: tuple[str, float, float, int, str]) -> dict[str, Any]:
    """Truth side: every candidate fitted to the noise-free roll of one trial."""
    effect, strength, noise, seed, tmp = job
    import dataclasses

    import numpy as np

    from amphib_dynamics.hidden_effects import generate
    from amphib_dynamics.tank import write_mcap
    from amphib_rollid.diagnose import DiagnoseConfig, diagnose, implausible
    from amphib_rollid.errors import RollIdError
    from amphib_rollid.loaders import load_trial

    row: dict[str, Any] = {'kind': 'oracle', 'effect': effect, 'strength': strength,
                           'seed': seed}
    path = Path(tmp) / f'oracle_{effect}_{strength:g}_{seed}.mcap'
    try:
        rec, _ = generate(effect, strength_frac=strength, noise_deg=noise, seed=seed)
        write_mcap(rec, path)
        trial = load_trial(path)
        path.unlink()
        clean = clean_truth(trial.phi, np.radians(rec.euler_deg[:, 0]), rec.phi_rad)
        d = diagnose(dataclasses.replace(trial, phi=clean), 'linear',
                     config=DiagnoseConfig(workers=1))
    except (RollIdError, OSError, ValueError, RuntimeError) as err:
        row['error'] = f'{type(err).__name__}: {err}'
        return row
    row['base_D_rad'] = math.sqrt(d.baseline.sse)
    row['candidates'] = [{'spec': c.spec, 'effect': c.effect,
                          'D_rad': math.sqrt(c.model.sse), 'k_added': len(c.added_params),
                          'implausible': implausible(c) is not None} for c in d.candidates]
    plausible = [c.model for c in d.candidates if implausible(c) is None]
    row['band_dof'] = band_dof(trial.t_s, min(plausible, key=lambda m: m.sse)
                               if plausible else d.baseline)
    return row


def band_dof(t_s: Any, model: Any) -> int:
    """Degrees of freedom of the verdict's two bands (``ROLL_BAND`` and
    ``ABOVE_ROLL_BAND`` times the model's natural frequency) on the record's grid: twice
    the periodogram ordinates they hold (0 where the model has no restoring)."""
    import numpy as np

    from amphib_rollid.diagnose import ABOVE_ROLL_BAND, ROLL_BAND
    k = float(model.params_.get('k/Ix', 0.0))
    t = np.asarray(t_s, dtype=float)
    if not k > 0.0 or t.size < 2:
        return 0
    w0 = math.sqrt(k)
    w = 2.0 * math.pi * np.fft.rfftfreq(t.size, float(np.median(np.diff(t))))
    inside = (w > 0.0) & (w >= ROLL_BAND[0] * w0) & (w <= ABOVE_ROLL_BAND[1] * w0)
    return 2 * int(np.sum(inside))


def band_ideal(d: float, dof: int) -> float | None:
    """Chance that an ideal energy test over ``dof`` degrees of freedom (it knows the
    bands, not the shape), at the verdict's level ``BAND_P``, flags a leftover of ``d``
    noise sigma whose energy lies in those bands: noncentral chi-square, P(chi'^2(dof,
    d^2) > chi^2_dof(1 - BAND_P)). None without bands."""
    from scipy.stats import chi2, ncx2

    from amphib_rollid.diagnose import BAND_P
    if dof < 1:
        return None
    return float(ncx2.sf(chi2.isf(BAND_P, dof), dof, d * d))


def _job(job: tuple[Any, ...]) -> dict[str, Any]:
    return _oracle(job[1:]) if job[0] == 'oracle' else _one(job[1:])


def _ideal(orc: dict[str, Any] | None, effect: str, sigma: float) -> float | None:
    """Ideal test's chance to rank ``effect`` first on an oracle row (None without one):
    1 - Phi(-d/2) against the nearest rival with no more added parameters; for an effect
    outside the library, the ideal detection of the best fit's leftover (1 % false alarm).
    None for the roll offset: every other candidate carries a nuisance offset, so on the
    noise-free roll each fits the offset too and none is its rival in shape; its own test
    is against the loader's rest-level error."""
    from scipy.stats import norm
    if not orc or 'candidates' not in orc or not sigma > 0 or effect == 'roll_offset':
        return None
    cands = [c for c in orc['candidates'] if not c['implausible']]
    own = [c for c in cands if c['effect'] == effect]
    if effect == 'second_mode':
        return float(norm.cdf(_leftover_sigma(orc, sigma) - norm.ppf(0.99)))
    if not own:
        return None
    k = min(c['k_added'] for c in own)
    riv = [c['D_rad'] for c in cands if c['effect'] != effect and c['k_added'] <= k]
    if not riv:
        return 1.0
    from amphib_rollid.stats import confusion_probability
    return 1.0 - confusion_probability(min(riv) / sigma)


def _leftover_sigma(orc: dict[str, Any], sigma: float) -> float:
    """d: the leftover of the best plausible library fit to the noise-free roll, in noise
    sigma (the baseline's where no candidate is plausible)."""
    cands = [c for c in orc['candidates'] if not c['implausible']]
    return min((c['D_rad'] for c in cands), default=orc['base_D_rad']) / sigma


def _blind(orc: dict[str, Any] | None, sigma: float) -> float | None:
    """:func:`band_ideal` of an oracle row of the second mode (None for rows of runs that
    did not record the bands' degrees of freedom)."""
    if not orc or 'candidates' not in orc or not sigma > 0 or not orc.get('band_dof'):
        return None
    return band_ideal(_leftover_sigma(orc, sigma), int(orc['band_dof']))


def _effect_of(spec: str | None) -> str | None:
    if spec is None:
        return None
    return spec.split('[', 1)[0]


def score(rows: list[dict[str, Any]]) -> dict[tuple[Any, ...], dict[str, Any]]:
    """Per (effect, strength, noise): the issue's criteria."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    oracle = {(r['effect'], r['strength'], r['seed']): r for r in rows
              if r.get('kind') == 'oracle'}
    for r in rows:
        if r.get('kind') == 'oracle':
            continue
        groups.setdefault((r['effect'], r['strength'], r['noise_deg']), []).append(r)
    out = {}
    for key, rs in groups.items():
        ok = [r for r in rs if 'error' not in r]
        eff = key[0]
        s: dict[str, Any] = {'n': len(ok), 'errors': len(rs) - len(ok),
                             'diag_errors': sum(str(r.get('error', '')).startswith('diagnose:')
                                                for r in rs)}
        if ok:
            s['t_diag_median_s'] = sorted(r['t_diag_s'] for r in ok)[len(ok) // 2]
            s['base_over_floor'] = sum(r['base_nrmse'] / r['floor'] for r in ok) / len(ok)
        if eff is not None:
            ideal = [_ideal(oracle.get((eff, key[1], r['seed'])), eff,
                            math.radians(key[2])) for r in ok]
            got = [v for v in ideal if v is not None]
            s['ideal'] = sum(got) / len(got) if got else None
            s['n_ideal'] = len(got)
        if eff == 'second_mode':
            blind = [_blind(oracle.get((eff, key[1], r['seed'])), math.radians(key[2]))
                     for r in ok]
            got = [v for v in blind if v is not None]
            s['blind'] = sum(got) / len(got) if got else None
        s['unexplained'] = sum(bool(r['unexplained']) for r in ok) / max(len(ok), 1)
        if eff in (None, 'second_mode'):
            s['named'] = sum(r['missing'] is not None for r in ok) / max(len(ok), 1)
            named = [_effect_of(r['missing']) for r in ok if r['missing']]
            s['named_as'] = {e: named.count(e) for e in sorted(set(named), key=str)}
        else:
            first = tie = fall50 = within = xfall = 0
            cfall50 = n_clean = 0
            falls, cfalls = [], []
            for r in ok:
                c = r['candidates']
                if not c:
                    continue
                top = c[0]
                first += _effect_of(top['spec']) == eff and top['significant']
                grp = [x for x in c if x['significant'] and
                       x['delta_bic'] <= top['delta_bic'] + 2.0]
                tie += any(_effect_of(x['spec']) == eff for x in grp)
                mine = [x for x in c if _effect_of(x['spec']) == eff]
                if mine:
                    best = min(mine, key=lambda x: x['nrmse'])
                    fall = 1.0 - best['nrmse'] / r['base_nrmse']
                    falls.append(fall)
                    fall50 += fall >= 0.5
                    within += best['nrmse'] <= 1.2 * r['floor']
                    ex0 = max(r['base_nrmse'] ** 2 - r['floor'] ** 2, 0.0)
                    ex1 = max(best['nrmse'] ** 2 - r['floor'] ** 2, 0.0)
                    xfall += ex0 > 0 and math.sqrt(ex1) <= 0.5 * math.sqrt(ex0)
                    # vs the noise-free truth (rows of older runs lack it)
                    b0, b1 = r.get('base_nrmse_clean'), best.get('nrmse_clean')
                    if b0 and b1 is not None:
                        n_clean += 1
                        cf = 1.0 - b1 / b0
                        cfalls.append(cf)
                        cfall50 += cf >= 0.5
            n = max(len(ok), 1)
            s.update(first=first / n, tie=tie / n, fall50=fall50 / n, within=within / n,
                     excess_fall50=xfall / n,
                     median_fall=sorted(falls)[len(falls) // 2] if falls else None,
                     clean_fall50=cfall50 / n_clean if n_clean else None,
                     clean_median_fall=(sorted(cfalls)[len(cfalls) // 2] if cfalls
                                        else None))
            wrong = [_effect_of(r['candidates'][0]['spec']) for r in ok if r['candidates']
                     and _effect_of(r['candidates'][0]['spec']) != eff]
            s['instead'] = {e: wrong.count(e) for e in sorted(set(wrong), key=str)}
        out[key] = s
    return out


def table(sc: dict[tuple[Any, ...], dict[str, Any]]) -> str:
    lines = ['| hidden effect | strength | noise (deg) | trials | base NRMSE / floor | '
             'ranked 1st | ideal test ranks 1st | in top group (dBIC<=2) | fall >= 50 % | '
             'excess error halved | '
             'ends <= 1.2x floor | model error vs clean truth: falls >= 50 % | '
             'median fall vs clean truth | false alarm / unexplained | median diagnose (s) | '
             'ranked first instead |',
             '|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|']

    def pc(v: Any) -> str:
        return '—' if v is None else f'{100 * v:.0f} %'

    def order(k: tuple[Any, ...]) -> tuple[Any, ...]:
        e = k[0]
        rank = 0 if e is None else (2 if e == 'second_mode' else 1)
        return (rank, str(e), k[1], k[2])

    for key in sorted(sc, key=order):
        s = sc[key]
        eff, strength, noise = key
        bf = s.get('base_over_floor')
        if s['n'] == 0:
            lines.append(f"| {eff or 'none'} | {strength:g} | {noise:g} | 0 | | | | | | | | | | "
                         f"not generated ({s['errors']} attempts failed: the generator "
                         f"cannot reach this share) | | |")
            continue
        if eff in (None, 'second_mode'):
            fa = (f"named {pc(s.get('named'))}, unexplained {pc(s.get('unexplained'))}")
            if s.get('named_as'):
                fa += ' (' + ', '.join(f'{k} {v}' for k, v in s['named_as'].items()) + ')'
            if s.get('ideal') is not None:
                fa += f"; an ideal detector flags {pc(s['ideal'])}"
            if s.get('blind') is not None:
                fa += (f" knowing the leftover's shape, an ideal energy test over the "
                       f"verdict's bands {pc(s['blind'])}")
            lines.append(f"| {eff or 'none'} | {strength:g} | {noise:g} | {s['n']} | "
                         f"{'—' if bf is None else f'{bf:.2f}'} | | | | | | | | | {fa} | "
                         f"{s.get('t_diag_median_s', 0):.1f} | |")
        else:
            inst = ', '.join(f'{k} {v}' for k, v in s.get('instead', {}).items())
            # the seeds whose truth the generator refused (e.g. no passive hull at this
            # share) are not trials: said beside the count, never counted as misses
            n_gen = s['errors'] - s['diag_errors']
            n_txt = (f"{s['n']}" + (f" (+{n_gen} not generated)" if n_gen else '')
                     + (f" (+{s['diag_errors']} diagnose failed)" if s['diag_errors'] else ''))
            lines.append(f"| {eff} | {strength:g} | {noise:g} | {n_txt} | "
                         f"{'—' if bf is None else f'{bf:.2f}'} | {pc(s['first'])} | "
                         f"{pc(s.get('ideal'))} | "
                         f"{pc(s['tie'])} | {pc(s['fall50'])} | {pc(s['excess_fall50'])} | "
                         f"{pc(s['within'])} | {pc(s.get('clean_fall50'))} | "
                         f"{pc(s.get('clean_median_fall'))} | "
                         f"unexplained {pc(s['unexplained'])} | "
                         f"{s.get('t_diag_median_s', 0):.1f} | {inst} |")
    return '\n'.join(lines)


def rival_table(rows: list[dict[str, Any]]) -> str:
    """How the verdict's rival clause (``diagnose.rival_words``) fares, per noise level: on
    the library trials where an effect is named, how often the clause is given when the
    name is right and when it is wrong, and the confusion it states against how often the
    name is then wrong."""
    import re
    pat = re.compile(r'with (\S+) instead the free run .*? take one for the other in '
                     r'(\d+) %')
    lines = ['| noise (deg) | named right | ... with a rival clause | named wrong | '
             '... with a rival clause | ... the truth given as rival or within the '
             'dBIC tie | stated confusion 5-15 / 15-25 / 25-50 %: trials, named wrong |',
             '|---|---|---|---|---|---|---|']
    lib = [r for r in rows if r.get('kind') != 'oracle' and 'error' not in r
           and r['effect'] not in (None, 'second_mode', 'roll_offset') and r['missing']]
    for noise in sorted({r['noise_deg'] for r in lib}):
        rr = [r for r in lib if r['noise_deg'] == noise]
        right = [r for r in rr if _effect_of(r['missing']) == r['effect']]
        wrong = [r for r in rr if _effect_of(r['missing']) != r['effect']]
        said = {id(r): pat.search(r['summary']) for r in rr}
        told = sum(r['effect'] in r['summary'].replace(r['missing'], '') for r in wrong)
        bins = []
        for lo, hi in ((5, 15), (15, 25), (25, 51)):
            b = [r for r in rr if (m := said[id(r)]) and lo <= int(m.group(2)) < hi]
            nw = sum(r in wrong for r in b)
            bins.append(f'{len(b)}, {nw}' + (f' ({100 * nw / len(b):.0f} %)' if b else ''))
        lines.append(f'| {noise:g} | {len(right)} | {sum(bool(said[id(r)]) for r in right)} | '
                     f'{len(wrong)} | {sum(bool(said[id(r)]) for r in wrong)} | {told} | '
                     f'{" / ".join(bins)} |')
    return '\n'.join(lines)


def plot(sc: dict[tuple[Any, ...], dict[str, Any]], path: Path) -> None:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    keys = sorted((k for k in sc if k[0] not in (None, 'second_mode')),
                  key=lambda k: (str(k[0]), k[2]))
    if not keys:
        return
    fig, ax = plt.subplots(figsize=(10, 4.5))
    labels = [f'{k[0]}\n{k[2]:g} deg' for k in keys]
    x = list(range(len(keys)))
    ax.bar([i - 0.2 for i in x], [100 * sc[k]['first'] for k in keys], 0.4,
           label='ranked first')
    ax.bar([i + 0.2 for i in x], [100 * sc[k]['within'] for k in keys], 0.4,
           label='ends <= 1.2x noise floor')
    ideal = [(i - 0.2, 100 * sc[k]['ideal']) for i, k in zip(x, keys)
             if sc[k].get('ideal') is not None]
    if ideal:
        ax.scatter([p[0] for p in ideal], [p[1] for p in ideal], marker='_', s=160,
                   color='k', lw=2.0, zorder=3, label='ideal test (knows both curves) ranks first')
    ax.axhline(95, color='k', lw=0.8, ls='--')
    ax.set_xticks(x, labels, rotation=75, fontsize=7)
    ax.set_ylabel('% of seeds')
    ax.set_ylim(0, 122)
    ax.set_yticks(range(0, 101, 20))
    ax.legend(loc='upper center', ncol=3, fontsize=8, frameon=False)
    ax.set_title('Hidden-effect diagnosis (linear baseline)')
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_md(rows: list[dict[str, Any]], out: Path, args: argparse.Namespace,
             wall_s: float | None) -> None:
    sc = score(rows)
    png = out.with_suffix('.png')
    plot(sc, png)
    trials = [r for r in rows if r.get('kind') != 'oracle']
    orc = [r for r in rows if r.get('kind') == 'oracle']
    n_err = sum('error' in r for r in trials)
    txt = [
        '# Hidden-effect benchmark (roll diagnosis, issue 6)',
        '',
        'Made by `scripts/bench_hidden_effects.py` '
        f'(seeds {args.seeds}, noise {_csv(args.noise)} deg, strength {args.strength}, '
        f'second mode {_csv(args.second_mode_strength)}). Each trial comes from '
        '`amphib_dynamics.hidden_effects.make_trial` (linear truth + one effect carrying '
        '>= the given share of the RMS moment), written to MCAP and read back by '
        '`amphib_rollid.loaders.load_trial`; `amphib_rollid.diagnose.diagnose(trial, '
        "'linear')` sees only that trial. Noise floor = the generator's white roll noise "
        '/ measured range (the NRMSE of the true model).',
        '',
        f'Trials: {len(trials)} ({n_err} failed to generate/load/diagnose).'
        + (f' Noise-free (oracle) fits: {len(orc)} '
           f"({sum('error' in r for r in orc)} failed)." if orc else '')
        + (f' Wall time {wall_s / 60:.1f} min.' if wall_s else ''),
        '',
        table(sc),
        '',
        f'![hidden-effect benchmark]({png.name})',
        '',
        'The verdict\'s rival clause (library effects but the roll offset, trials where an '
        'effect is named; "stated confusion" = what an ideal test knowing both curves '
        'would get wrong, by bin, against how often the named effect was then wrong):',
        '',
        rival_table(rows),
        '',
        'Columns: *ranked 1st* = the hidden effect is the best candidate and significant; '
        '*in top group* = it is among the significant candidates within 2 of the best '
        'delta BIC (indistinguishable on this record); *ideal test ranks 1st* (with '
        '`--oracle`, truth side) = mean over the trials of 1 - Phi(-d/2), d = the distance '
        'of the noise-free truth from the nearest curve of a rival effect with no more '
        'added parameters (fitted to the noise-free roll) over the noise sigma: the share '
        'an ideal test that knew both curves exactly would rank first (no method does '
        'better on both effects of the pair; for the second mode: an ideal detector of '
        'the best library fit\'s leftover at 1 % false alarm, Phi(d - 2.33), which knows '
        'the leftover\'s shape; and an ideal energy test that knows only the verdict\'s two '
        'bands (nu degrees of freedom, all of the leftover\'s energy in them), at the '
        'verdict\'s level 1e-3: P(chi\'^2(nu, d^2) > chi^2_nu(0.999))); '
        '*fall >= 50 %* = NRMSE after adding '
        'it <= half the baseline\'s; *excess error halved* = the error above the noise floor '
        '(sqrt(NRMSE^2 - floor^2)) at least halved; *ends <= 1.2x floor*; for "none" and '
        '"second_mode": share of trials where an effect was named / unexplained flagged, for '
        'a library effect the share flagged unexplained (structure said to remain that no '
        'effect of the library explains: a false flag there); '
        '*model error vs clean truth* (truth side only: the generator knows the noise-free '
        'roll, the diagnosis never sees it) = NRMSE of the free run of the model with the '
        'hidden effect added (its fitted parameters from the diagnosis) vs the clean roll, '
        'against the same for the baseline: share of trials where it falls >= 50 %, and '
        'the median fall.',
        '',
    ]
    out.write_text('\n'.join(txt) + '\n', encoding='utf-8')


def _csv(v: Any) -> str:
    """A list of numbers as the comma list it was given as (a string stays as it is)."""
    return ','.join(f'{x:g}' for x in v) if isinstance(v, list) else str(v)


def main() -> int:
    from _args import (  # scripts/_args.py: run as a script
        add_seed_arguments,
        integer,
        real,
        reals,
    )
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    add_seed_arguments(ap, 30)
    ap.add_argument('--noise', type=reals(0.0, 1.0), default='0.02,0.1',
                    help='noise levels, deg (comma list, each 0 .. 1; default 0.02,0.1)')
    ap.add_argument('--strength', type=real(0.001, 0.5), default=0.03,
                    help='RMS moment share of a library effect, 0.001 .. 0.5 (default 0.03)')
    ap.add_argument('--second-mode-strength', type=reals(0.001, 0.5), default='0.03,0.15',
                    help='shares of the second mode (comma list, each 0.001 .. 0.5)')
    ap.add_argument('--effects', default=None, help='comma list (default: all, none, '
                    'second_mode)')
    ap.add_argument('--workers', type=integer(1, 16), default=2, help='processes, 1 .. 16')
    ap.add_argument('--out', default=str(ROOT / 'docs' / 'hidden-effects.md'))
    ap.add_argument('--jsonl', default=None, help='results file (default: OUT with .jsonl)')
    ap.add_argument('--table-only', action='store_true', help='rebuild the table from JSONL')
    ap.add_argument('--oracle', action='store_true', help='also fit every candidate to '
                    "each trial's noise-free roll (truth side): the ideal test's column")
    args = ap.parse_args()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    jl = Path(args.jsonl) if args.jsonl else out.with_suffix('.jsonl')
    if args.table_only:
        try:
            rows: list[dict[str, Any]] = [json.loads(x) for x in
                                          jl.read_text(encoding='utf-8').splitlines()
                                          if x.strip()]
        except (OSError, UnicodeDecodeError, ValueError) as err:
            ap.error(f'--table-only: cannot read the results {jl}: {err}')
        write_md(rows, out, args, None)
        print(f'bench: {out} from {len(rows)} rows', file=sys.stderr)
        return 0
    from amphib_dynamics.hidden_effects import EFFECTS, OUTSIDE
    noises = args.noise
    effects: list[str | None]
    if args.effects:
        effects = [None if e == 'none' else e for e in args.effects.split(',')]
        bad = [e for e in effects if e is not None and e not in (*EFFECTS, *OUTSIDE)]
        if bad:
            ap.error(f'--effects: unknown {", ".join(map(repr, bad))}; use none, '
                     f'{", ".join(EFFECTS)} or {", ".join(OUTSIDE)}')
    else:
        effects = [None, *EFFECTS, 'second_mode']
    sm = args.second_mode_strength
    tmp = tempfile.mkdtemp(prefix='amphib-bench-')
    jobs = []
    for seed in range(args.seed0, args.seed0 + args.seeds):
        for noise in noises:
            for eff in effects:
                for st in (sm if eff == 'second_mode' else [args.strength]):
                    jobs.append(('trial', eff, st, noise, seed, tmp))
        if args.oracle:
            jobs += [('oracle', eff, st, max(noises), seed, tmp) for eff in effects
                     if eff is not None
                     for st in (sm if eff == 'second_mode' else [args.strength])]
    rows = []
    t0 = time.perf_counter()
    with jl.open('w') as fh, ProcessPoolExecutor(max_workers=args.workers) as ex:
        for i, row in enumerate(ex.map(_job, jobs), start=1):
            rows.append(row)
            fh.write(json.dumps(row) + '\n')
            fh.flush()
            el = time.perf_counter() - t0
            if row.get('kind') == 'oracle':
                tag = row.get('error') or 'noise-free fits'
                lvl = 'oracle'
            else:
                tag = row.get('error') or (f"-> {row['missing']} unexpl={row['unexplained']} "
                                           f"{row['t_diag_s']:.1f}s")
                lvl = f"{row['noise_deg']:g}"
            print(f"[{i}/{len(jobs)} {el / 60:.1f} min] {row['effect'] or 'none'} "
                  f"{row['strength']:g} {lvl} s{row['seed']}: {tag}",
                  file=sys.stderr, flush=True)
            if i % 24 == 0:
                write_md(rows, out, args, None)
    write_md(rows, out, args, time.perf_counter() - t0)
    os.rmdir(tmp) if not os.listdir(tmp) else None
    print(f'bench: {out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
