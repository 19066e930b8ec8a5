#!/usr/bin/env python3
"""Diagnose the real KVLCC2 roll decay: where the single-DOF model fails, what is missing.

Loads ``../shared/data/kvlcc2-roll-decay/model_test_21337.csv`` with rollid-io's loader
(release found automatically), then for the 30 s after release and for the full record
after release: fits eq. (9), localises the misfit, runs the diagnosis over the library and
the automatic error ladder. Writes ``docs/validation-kvlcc2-diagnosis.md`` (+ PNG plots and
a JSON next to it).

Usage: scripts/diagnose_kvlcc2.py [--csv PATH] [--out docs/validation-kvlcc2-diagnosis.md]
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path
import sys
import time

ROOT = Path(__file__).resolve().parent.parent
CSV = (Path(__file__).resolve().parents[2] / 'shared' / 'data' / 'kvlcc2-roll-decay'
       / 'model_test_21337.csv')

#: Written by hand from the numbers of the run committed with this script (re-check them
#: when the estimators change).
READING = (
    'Over both windows the linear single-DOF model (eq. 9) leaves a misfit 16x (30 s) and '
    '41x (full record) the noise floor, largest in the first cycles (large heel) and '
    'non-white; the largest local error (-0.4 deg) is in the first half cycle right after '
    'the release, where the model is still leaving the push (worst cycle 0). The measured '
    'period grows as the amplitude falls (2.527 s at 9.1 deg to 2.540 s at 7 deg), which '
    'eq. (9) cannot follow (constant 2.54 s): the residual moment correlates with phi^3 / '
    'phi|phi| (r ~ -0.4). The best single effect is `wave_excitation` fitted at the roll '
    'natural frequency itself (omega_w = 2.466 / 2.478 rad/s, omega_0 = sqrt(k/Ix) = 2.47 '
    'rad/s) and decaying at 0.12 / 0.07 1/s, 10-17x faster than the roll itself (N/(2 Ix) ='
    ' 0.005-0.007 1/s): error -82 % / -91 % (dBIC -143 / -475), well ahead of an '
    'amplitude-dependent stiffness (cubic or quadratic restoring, breakpoint: -45 to -48 %,'
    ' within a few BIC units of each other) and of quadratic or cubic damping (-14 to -16 '
    '%); a delayed memory kernel at the roll frequency (omega_r 2.45 rad/s, delay 1.6 s) '
    'fits almost as well (dBIC -139 / -472) only by ringing for 3.6-6.7 roll periods (tau_r'
    ' 9-17 s): the same slowly fading moment at resonance, not the broad-band memory of a '
    'radiated wave (beyond 3 periods the diagnosis counts it implausible, on both windows: '
    'it ranks after the physical candidates, marked yes*, and is never named). A moment at '
    'resonance that fades over the first 10-15 s acts as an extra damping of the first '
    'cycles that dies out faster than the amplitude: the decay envelope is neither the '
    'exponential of linear damping nor the amplitude law of quadratic or cubic damping. The'
    ' data README describes a plain roll decay at 0 kn (no waves are mentioned), and the '
    'verdict says itself that a forcing at the roll frequency may stand for a damping that '
    'changes along the record; it keeps `unexplained = true` on both windows (3.0x and 3.6x'
    ' the floor after it, residual not white). Beside the forcing the automatic ladder then'
    ' adds, over the 30 s, a delayed memory with a short kernel (a_r = 0.043 1/s^2, tau_r ='
    ' 0.99 s = 0.4 roll period, omega_r = 2.30 rad/s, after tau_d = 1.61 s = 0.64 roll '
    "period; dBIC -53.4), tied with a restoring breakpoint (-53.2: the ladder's note says "
    'that this record does not tell them apart), and ends at 2.0x the floor; over the full '
    'record it adds the breakpoint (stiffening by dk/Ix = 3.9 1/s^2, +64 %, beyond 8.8 deg,'
    ' which only the first half cycles reach; dBIC -49.4, tied with a delayed memory at '
    '-49.4) and ends at 2.9x, still above it. (Until the refinement took geodesic steps, '
    "fourth session, the 30 s ladder took the breakpoint too: the delayed memory's "
    'refinement had stopped 18 % above its optimum.) The single-degree-of-freedom decay '
    'model therefore fails on this record in its damping law over the first cycles -- a '
    'transient that the library can only imitate by a resonant, decaying forcing (the '
    'build-up of the radiated wave field after the release, or a second mode near the roll '
    "frequency, would both look like this; the library's one-kernel memory terms do not "
    'reproduce it alone) -- and then either in a short returning-wave memory or in an '
    'amplitude-dependent stiffness, which one record cannot separate (a second decay from '
    'another initial heel would: a stiffening depends on the heel, a linear memory does '
    'not); over the full record the residual also correlates with the measured pitch '
    '(coupling significant, -17 %, only there).'
)


def main() -> int:
    from _args import integer  # scripts/_args.py: run as a script
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--csv', default=str(CSV))
    ap.add_argument('--out', default=str(ROOT / 'docs' / 'validation-kvlcc2-diagnosis.md'))
    ap.add_argument('--workers', type=integer(1, 16), default=2,
                    help='processes for the candidates, 1 .. 16 (default 2)')
    args = ap.parse_args()

    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    import numpy as np

    from amphib_rollid.diagnose import (
        DiagnoseConfig,
        diagnose,
        implausible_notes,
        significance_label,
    )
    from amphib_rollid.errors import RollIdError
    from amphib_rollid.ladder import ladder
    from amphib_rollid.ladder_report import plot_ladder
    from amphib_rollid.loaders import load_trial

    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    try:
        full = load_trial(args.csv)
    except (RollIdError, OSError) as err:
        print(f'diagnose_kvlcc2: {err}', file=sys.stderr)
        return 1
    cfg = DiagnoseConfig(workers=args.workers)
    windows = {'30 s after release': full.window(0.0, 30.0),
               f'full record after release ({full.duration_s:.1f} s)': full}
    res: dict[str, dict] = {}
    lines = ['# KVLCC2 roll decay: where the single-DOF model fails (diagnosis)', '',
             'Made by `scripts/diagnose_kvlcc2.py` from the real record '
             f'`{Path(args.csv).name}` (MDL model test 21337, loaded by '
             '`amphib_rollid.loaders.load_trial`, release found automatically at '
             f'{full.t_release_s:.2f} s of the record, rest level removed: '
             f'{math.degrees(full.offset_rad):.4f} deg, method '
             f"`{full.meta.get('offset_method', '?')}`). Baseline: eq. (9) "
             '(linear damping + linear restoring), fitted by output error.', '',
             'Noise floor (given per window below, and what every "x the noise floor" is '
             'measured against): the high-frequency scatter of the eq. (9) residual on that '
             'window, 1.4826 MAD of its second difference / sqrt(6) '
             '(`amphib_rollid.failures.noise_sigma`); the record is quantised in 0.005 deg '
             "steps. It is not the loader's `noise_sigma_rad` of the trial "
             f"({math.degrees(float(full.meta['noise_sigma_rad'])):.4f} deg): the same "
             'estimate on the raw record, its constant 22 s at rest included, where the '
             'median absolute second difference is one quantisation step (1.4826 x 0.005 deg '
             "/ sqrt(6) = 0.0030 deg); it sets only the loader's release and rest "
             'thresholds.', '']
    for label, tr in windows.items():
        t0 = time.perf_counter()
        d = diagnose(tr, 'linear', config=cfg)
        t_d = time.perf_counter() - t0
        t0 = time.perf_counter()
        lad = ladder(tr, config=cfg)
        t_l = time.perf_counter() - t0
        dd = d.to_dict()
        res[label] = {'diagnosis': dd, 'ladder': lad.to_dict()}
        f = d.failures
        o = f.overall
        tag = 'w30' if label.startswith('30') else 'full'
        # plot: measured vs baseline and best/ladder final, residual
        t = tr.t_s
        y = tr.phi
        fig, (a1, a2) = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
        a1.plot(t, np.degrees(y), 'k', lw=0.9, label='measured')
        a1.plot(t, np.degrees(d.baseline.predict()), lw=0.8, label='eq. (9)')
        a2.plot(t, np.degrees(y - d.baseline.predict()), lw=0.7, label='eq. (9)')
        fin = lad.final
        if fin.added is not None:
            a1.plot(t, np.degrees(fin.model.predict()), lw=0.8, label='ladder final')
            a2.plot(t, np.degrees(y - fin.model.predict()), lw=0.7, label='ladder final')
        a1.set_ylabel('roll (deg)')
        a2.set_ylabel('measured - model (deg)')
        a2.set_xlabel('time since release (s)')
        for ax in (a1, a2):
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        fig.tight_layout()
        png = out.with_name(f'kvlcc2-diagnosis-{tag}.png')
        fig.savefig(png, dpi=110)
        plt.close(fig)
        ld = lad.to_dict()
        ld['noise_floor_nrmse'] = d.noise_sigma_rad / float(np.ptp(y))
        lpng = plot_ladder(ld, out.with_name(f'kvlcc2-ladder-{tag}.png'))
        lines += [f'## {label}', '',
                  f'- samples: {tr.n}, range {o["range_deg"]:.3f} deg; noise floor '
                  f'(high-frequency scatter of the eq. (9) residual) '
                  f'{o["noise_sigma_deg"]:.4f} deg = NRMSE {100 * o["noise_floor_nrmse"]:.3f} %',
                  f'- eq. (9): NRMSE {100 * o["nrmse"]:.3f} %, RMS error {o["rmse_deg"]:.4f} deg '
                  f'= {o["error_over_noise"]:.1f}x the noise floor; residual white: '
                  f'{f.whiteness["white"]} (Ljung-Box p = {f.whiteness["p_value"]:.2g})',
                  f'- where it fails: {f.summary()}',
                  f'- worst cycles: {f.time["worst_cycles"]}; RMS error first half '
                  f'{f.time["first_half_rmse_deg"]:.4f} deg, second half '
                  f'{f.time["second_half_rmse_deg"]:.4f} deg',
                  f'- amplitude: large heel {f.amplitude.get("large_rmse_deg")} deg vs small '
                  f'{f.amplitude.get("small_rmse_deg")} deg RMS error',
                  '- phase-plane shape correlations of the residual moment: '
                  + ', '.join(f'{k} {v:+.2f}' for k, v in
                              f.phase_plane['correlations'].items()),
                  '', '| candidate | delta BIC | NRMSE % | error fall | p | significant |',
                  '|---|---|---|---|---|---|']
        cd = [c.to_dict() for c in d.candidates]
        for c, cj in zip(d.candidates, cd):
            lines.append(f'| {c.spec} | {c.delta_bic:+.0f} | {100 * c.nrmse:.3f} | '
                         f'{-100 * c.error_fall:+.0f} % | {c.p_value:.1e} | '
                         f'{significance_label(cj)} |')
        notes = implausible_notes(cd)
        lines += [''] + notes if notes else []
        lines += ['', f'**Verdict:** {d.summary} (missing_effect = '
                  f'`{d.missing_effect}`, unexplained = {d.unexplained})', '',
                  '**Error ladder (automatic):**', '', '```', lad.table(), '```', '',
                  f'![fit and residual]({png.name}) ![ladder]({lpng.name})', '',
                  f'Time: diagnose {t_d:.1f} s, ladder {t_l:.1f} s (shared, loaded machine).',
                  '']
        print(f'{label}: {d.summary}', file=sys.stderr)
    lines += ['## Reading', '', READING, '']
    out.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    out.with_suffix('.json').write_text(json.dumps(res, indent=1) + '\n', encoding='utf-8')
    print(f'diagnose_kvlcc2: {out}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
