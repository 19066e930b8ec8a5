"""Scheme study (paper sec. 4.3, Fig. 9): identify a set of trials, tabulate per scheme.

For each trial (e.g. the side-body layouts a-f of Table 1 from the virtual tank test) the
nonlinear model (eq. 10 by default) gives k/Ix, d/Ix, e/Ix, p/Ix and N/Ix, the linear
equation (eq. 9) gives (N/Ix)_lin, and eta = (N/Ix) / (N/Ix)_lin (Fig. 8's ratio).

Period and damping ratio are given at one stated amplitude, the trial's initial amplitude
A0 (:func:`~amphib_rollid.summary.initial_amplitude_rad`): ``T(A0)`` is the undamped period
and ``zeta(A0)`` the equivalent linear damping ratio of the describing function of the
nonlinear model at A0 (:meth:`~amphib_rollid.model.RollDecayModel.period_s`,
:meth:`~amphib_rollid.model.RollDecayModel.damping_ratio`), i.e. what the tested decay
shows. The small-amplitude natural period ``T_n = 2 pi / sqrt(k/Ix)`` (eq. 10 extrapolated
to A -> 0, :meth:`~amphib_rollid.model.RollDecayModel.natural_period_s`) is a separate
column: with amplitude-dependent restoring (p/Ix) it can differ from T(A0) by more than the
schemes differ from each other, and even order them the other way.

Row keys (JSON): ``period_at_a0_s``, ``damping_ratio_at_a0``, ``natural_period_s``,
``amplitude_deg`` (A0). Kept for compatibility: ``damping_ratio`` (= ``damping_ratio_at_a0``)
and ``period_s`` (= ``natural_period_s``, the small-amplitude period; it used to be printed
as "period" next to zeta at A0, see :data:`LEGACY_KEYS`).
"""

from __future__ import annotations

from collections.abc import Sequence
import math
from pathlib import Path
import re
from typing import Any

from amphib_rollid.summary import fit_trial, initial_amplitude_rad, parse_terms, result_dict
from amphib_rollid.trial import Trial

__all__ = ['COLUMNS', 'LEGACY_KEYS', 'NOTES', 'scheme_name', 'study', 'study_trial',
           'table_lines', 'write_csv']

#: Table columns: (key, header, unit), each a panel of
#: :func:`amphib_rollid.report.plot_schemes`: Fig. 9's seven quantities, T(A0), zeta(A0),
#: the small-amplitude period and A0 (also the table, CSV, JSON and HTML columns).
COLUMNS: tuple[tuple[str, str, str], ...] = (
    ('k/Ix', 'k/Ix', '1/s^2'), ('d/Ix', 'd/Ix', '1/rad'), ('e/Ix', 'e/Ix', 's/rad^2'),
    ('p/Ix', 'p/Ix', '1/(s^2 rad)'), ('N/Ix', 'N/Ix', '1/s'),
    ('(N/Ix)_lin', '(N/Ix)_lin', '1/s'), ('eta', 'eta', '1'),
    ('period_at_a0_s', 'T(A0)', 's'), ('damping_ratio_at_a0', 'zeta(A0)', '1'),
    ('natural_period_s', 'T_n(A->0)', 's'), ('amplitude_deg', 'A0', 'deg'),
)

#: What each column is (JSON 'columns' descriptions and the table's footnote).
NOTES: dict[str, str] = {
    'period_at_a0_s': 'undamped period at the initial amplitude A0, describing function of '
                      'the nonlinear model (RollDecayModel.period_s(A0))',
    'damping_ratio_at_a0': 'equivalent linear damping ratio at the initial amplitude A0, '
                           'describing function (RollDecayModel.damping_ratio(A0))',
    'natural_period_s': 'small-amplitude natural period 2 pi / sqrt(k/Ix), the model '
                        'extrapolated to A -> 0 (RollDecayModel.natural_period_s())',
    'amplitude_deg': 'the trial\'s initial amplitude: the largest |phi| of the first half '
                     'cycle after release',
}

#: Row keys kept for compatibility: key -> the key it equals.
LEGACY_KEYS: dict[str, str] = {'period_s': 'natural_period_s',
                               'damping_ratio': 'damping_ratio_at_a0'}


def scheme_name(trial: Trial) -> str:
    """The trial's scheme: bag metadata 'amphib_tank_test' scheme, else from the file name."""
    s = trial.meta.get('scheme', '').strip()
    if s:
        return s
    m = re.search(r'scheme[_\-\s]?([A-Za-z0-9]+)', trial.name, re.IGNORECASE)
    return m.group(1) if m else trial.name


def study_trial(trial: Trial, *, model: str = 'paper', optimizer: str = 'auto',
                seed: int = 0) -> dict[str, Any]:
    """One row of the study (JSON-safe) with both fits' full results."""
    terms = parse_terms(model)
    lin = fit_trial(trial, 'linear', optimizer=optimizer, seed=seed)
    nl = lin if terms.is_linear_model() else fit_trial(trial, terms, optimizer=optimizer,
                                                       seed=seed, warm_start=lin)
    res = result_dict(nl, trial, spec=model)
    res_lin = result_dict(lin, trial, spec='linear')
    p = res['params']
    n_lin = res_lin['params'].get('N/Ix')
    n = p.get('N/Ix')
    eta = (n / n_lin) if (n is not None and n_lin) else None
    row: dict[str, Any] = {'scheme': scheme_name(trial), 'trial': trial.name,
                           'source': trial.meta.get('source', '')}
    for key in ('k/Ix', 'd/Ix', 'e/Ix', 'p/Ix', 'N/Ix'):
        row[key] = p.get(key)
    amp = initial_amplitude_rad(trial)
    row.update({'(N/Ix)_lin': n_lin, 'eta': eta,
                'period_at_a0_s': _at_amplitude(nl.period_s, amp),
                'damping_ratio_at_a0': res['damping_ratio'],   # result_dict: zeta(A0)
                'natural_period_s': res['natural_period_s'],
                'amplitude_deg': math.degrees(amp),
                'nrmse': res['metrics'].get('nrmse'),
                'nrmse_lin': res_lin['metrics'].get('nrmse'), 'fit': res, 'fit_linear': res_lin})
    row.update({old: row[new] for old, new in LEGACY_KEYS.items()})
    return row


def _at_amplitude(fn: Any, amp: float) -> float | None:
    """``fn(amp)`` as a finite float, None where the model has none (as result_dict)."""
    try:
        v = float(fn(amp))
    except (ValueError, ArithmeticError):
        return None
    return v if math.isfinite(v) else None


def study(trials: Sequence[Trial], *, model: str = 'paper', optimizer: str = 'auto',
          seed: int = 0) -> list[dict[str, Any]]:
    """Rows of :func:`study_trial`, sorted by scheme name."""
    rows = [study_trial(t, model=model, optimizer=optimizer, seed=seed) for t in trials]
    return sorted(rows, key=lambda r: str(r['scheme']))


def _cell(v: Any) -> str:
    return '—' if v is None else f'{v:.4g}'


def table_lines(rows: Sequence[dict[str, Any]]) -> list[str]:
    """The study as a fixed-width text table (one line per scheme)."""
    head = f"{'scheme':<8}" + ''.join(f'{h:>14}' for _, h, _ in COLUMNS) + f"{'NRMSE %':>10}"
    units = f"{'':<8}" + ''.join(f'{"[" + u + "]":>14}' for _, _, u in COLUMNS) + f"{'':>10}"
    out = [head, units]
    for r in rows:
        nr = r.get('nrmse')
        out.append(f"{str(r['scheme']):<8}" + ''.join(f'{_cell(r.get(k)):>14}'
                                                    for k, _, _ in COLUMNS)
                   + f"{_cell(None if nr is None else 100 * nr):>10}")
    heads = {k: h for k, h, _ in COLUMNS}
    out += [f'{heads[k]}: {text}' for k, text in NOTES.items()]
    return out


def write_csv(rows: Sequence[dict[str, Any]], path: str | Path) -> Path:
    """The table as CSV (scheme + COLUMNS + nrmse, then the legacy keys)."""
    p = Path(path)
    keys = ['scheme', *(k for k, _, _ in COLUMNS), 'nrmse', 'nrmse_lin', 'trial',
            *LEGACY_KEYS]
    lines = [','.join(keys)]
    for r in rows:
        lines.append(','.join('' if r.get(k) is None else str(r.get(k)) for k in keys))
    p.write_text('\n'.join(lines) + '\n')
    return p
