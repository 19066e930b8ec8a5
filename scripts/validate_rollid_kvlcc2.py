#!/usr/bin/env python3
"""Numbers of docs/validation-kvlcc2.md: rollid on the real KVLCC2 roll-decay record.

Usage: ``python scripts/validate_rollid_kvlcc2.py [CSV] [--report DIR] [--no-diagnose]``
(after ``source scripts/env.sh``). Prints every number the document quotes.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path
import sys
import time

import numpy as np

from amphib_rollid.decay import cycles, periods
from amphib_rollid.errors import RollIdError
from amphib_rollid.failures import noise_sigma
from amphib_rollid.loaders import load_trial
from amphib_rollid.summary import fit_trial

# The shared data sit beside the repository (CI copies shared/ next to its clone).
DEFAULT = (Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'kvlcc2-roll-decay'
           / 'model_test_21337.csv')


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('csv', nargs='?', default=str(DEFAULT))
    ap.add_argument('--report', metavar='DIR', default=None)
    ap.add_argument('--no-diagnose', action='store_true')
    args = ap.parse_args()
    try:
        full = load_trial(args.csv)
    except RollIdError as err:
        print(f'validate: {err}', file=sys.stderr)
        return 1
    print(f'release {full.t_release_s:.3f} s, phi0 {math.degrees(full.phi[0]):+.3f} deg, '
          f'offset {math.degrees(full.offset_rad):+.4f} deg ({full.meta["offset_method"]}), '
          f'decay recorded {full.duration_s:.2f} s, loader noise_sigma_rad '
          f'{full.meta["noise_sigma_rad"]} rad (the raw record, rest included: one 0.005 deg '
          'quantisation step, not the noise floor of the decay)')
    w30 = full.window(0.0, 30.0)
    print('\n== 30 s after release ==')
    fits = {}
    for spec in ('linear', 'paper'):
        for opt in ('fast', 'ga', 'auto'):
            t0 = time.perf_counter()
            m = fit_trial(w30, spec, optimizer=opt, seed=0)
            dt = time.perf_counter() - t0
            fits[spec, opt] = m
            p = ', '.join(f'{k} {v:.5g}' for k, v in m.params_.items())
            print(f'{spec:6s} {opt:4s} NRMSE {100 * m.metrics_.nrmse:.3f} %  RMS '
                  f'{m.metrics_.rmse_deg:.4f} deg  BIC {m.metrics_.bic:.1f}  {dt:5.2f} s  {p}')
    print('\n== the 30 s fits (auto) run freely over the whole record ==')
    print('window      eq. 9 RMS (deg)   eq. 10 RMS (deg)')
    preds = {}
    for spec in ('linear', 'paper'):
        m = fits[spec, 'auto']
        preds[spec] = m.simulate(full.t_s, *m.x0_)[0]
    for a in range(0, int(full.t_s[-1]) + 1, 10):
        s = (full.t_s >= a) & (full.t_s < a + 10)
        r = [math.degrees(float(np.sqrt(np.mean((full.phi[s] - preds[k][s]) ** 2))))
             for k in ('linear', 'paper')]
        print(f'{a:3d}-{a + 10:3d} s    {r[0]:8.3f}          {r[1]:8.3f}')
    print('\n== fitted on the whole record ==')
    whole = {}
    for spec in ('linear', 'paper'):
        m = fit_trial(full, spec, optimizer='auto')
        whole[spec] = m
        p = ', '.join(f'{k} {v:.5g}' for k, v in m.params_.items())
        print(f'{spec:6s} NRMSE {100 * m.metrics_.nrmse:.3f} %  RMS {m.metrics_.rmse_deg:.4f} '
              f'deg  {p}')
        for w in m.warnings_:
            print(f'        warning: {w}')
    r = full.phi - whole['paper'].predict(full)
    f = np.fft.rfftfreq(r.size, full.dt_s)
    spec_r = np.abs(np.fft.rfft(r * np.hanning(r.size)))
    spec_p = np.abs(np.fft.rfft(full.phi * np.hanning(r.size)))
    i_r = int(np.argmax(spec_r))
    print(f'residual of eq. 10 (whole): largest line {f[i_r]:.4f} Hz ({1 / f[i_r]:.3f} s); roll '
          f'line {f[int(np.argmax(spec_p))]:.4f} Hz; noise floor (its high-frequency scatter, '
          f'as diagnose measures it) {math.degrees(noise_sigma(r)):.4f} deg')
    for a in range(0, int(full.t_s[-1]) + 1, 5):
        s = (full.t_s >= a) & (full.t_s < a + 5)
        rms = math.degrees(float(np.sqrt(np.mean(r[s] ** 2))))
        print(f'  {a:3d}-{a + 5:3d} s residual RMS {rms:.3f} deg')
    c = cycles(full.t_s, full.phi, band=1e-3)
    amp, per = periods(c)
    print('measured period vs amplitude: '
          + ', '.join(f'{math.degrees(a):.1f} deg {p:.3f} s' for a, p in zip(amp[::6], per[::6])))
    print('eq. 10 (whole) period at those amplitudes: '
          + ', '.join(f'{whole["paper"].period_s(a):.3f} s' for a in amp[::6]))
    from amphib_rollid.segments import identify_segments

    segs = identify_segments(full, None, k='auto')
    print('\n== segments (auto) ==')
    for i, s in enumerate(segs):
        print(f'stage {i + 1}: {s.t_start_s:6.2f} .. {s.t_end_s:6.2f} s (± {s.t_start_std_s:.2f})'
              f'  N/Ix {s.n_over_ix:.5f}  eta {s.eta:.3f}  NRMSE {100 * s.nrmse:.3f} %')
    if not args.no_diagnose:
        from amphib_rollid.diagnose import diagnose

        for name, tr in (('30 s', w30), ('whole', full)):
            d = diagnose(tr, 'paper').to_dict()
            top = ', '.join(f"{c['spec']} (dBIC {c['delta_bic']:.0f}, fall "
                            f"{100 * c['error_fall']:.0f} %)" for c in d['candidates'][:3])
            print(f'\ndiagnose (baseline eq. 10, {name}): {d["verdict"]["summary"]}')
            print(f'  top candidates: {top}')
    if args.report:
        from amphib_rollid.report import write_fit_report
        from amphib_rollid.summary import result_dict

        out = Path(args.report)
        for name, tr, m, lin in (('30s', w30, fits['paper', 'auto'], fits['linear', 'auto']),
                                 ('whole', full, whole['paper'], whole['linear'])):
            res = result_dict(m, tr, spec='paper', segments=segs if name == 'whole' else None)
            page = write_fit_report(out / name, tr, m, result=res, linear=lin,
                                    segments=segs if name == 'whole' else None)
            print(f'report {page}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
