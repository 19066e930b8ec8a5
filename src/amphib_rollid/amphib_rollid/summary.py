"""Fit a trial and turn the fitted model into the result layout of ``rollid fit --json``.

Shared by the CLI verbs, the report and the ``identify`` node, so that what is printed, what
is written as JSON and what is published are the same numbers. The layout (issue 5)::

    {'trial': {name, source, format, topic, t_release_s, offset_rad, offset_deg,
               offset_method, release, duration_s, n, amplitude_deg, ...},
     'model': 'paper', 'terms': [...], 'equation': str, 'optimizer': str,
     'params': {'N/Ix': ..., 'k/Ix': ..., 'd/Ix': ..., ...},      # per term's keys
     'units': {'N/Ix': '1/s', ...},
     'ci': {'N/Ix': [low, high], ...},                             # 95 % intervals
     'metrics': {'nrmse', 'rmse_deg', 'aic', 'bic', 'rer_linear', 'rer_model', 'n', 'k', ...},
     'natural_period_s': float, 'damping_ratio': float, 'damping_ratio_amplitude_deg': float,
     'vs_amplitude': {'columns': [amplitude_deg, damping_ratio, period_s], 'rows': [...]},
     'x0': [phi0_rad, phi_dot0_rps], 'warnings': [...],
     'segments': [...]}                                            # only when asked
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import dataclasses
import logging
import math
import numbers
from typing import Any

import numpy as np

from amphib_rollid.errors import RollIdError
from amphib_rollid.trial import Trial

_log = logging.getLogger(__name__)

__all__ = ['MISSING', 'finite_or_none', 'fit_trial', 'fmt_num', 'initial_amplitude_rad',
           'parse_segments', 'parse_terms', 'result_dict', 'run_segments', 'segment_dicts',
           'segment_line', 'summary_lines']

#: Metrics every result carries (NaN -> null in JSON when an estimator lacks one).
METRIC_KEYS = ('nrmse', 'rmse_deg', 'aic', 'bic', 'rer_linear', 'rer_model', 'n', 'k', 'sigma')


def finite_or_none(x: Any) -> Any:
    """JSON-safe copy: NaN/inf -> None, NumPy scalars/arrays -> Python, tuples -> lists."""
    if isinstance(x, Mapping):
        return {str(k): finite_or_none(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [finite_or_none(v) for v in x]
    if isinstance(x, np.ndarray):
        return finite_or_none(x.tolist())
    if isinstance(x, bool | np.bool_):
        return bool(x)
    if isinstance(x, int | np.integer):
        return int(x)
    if isinstance(x, float | np.floating):
        v = float(x)
        return v if math.isfinite(v) else None
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return finite_or_none(dataclasses.asdict(x))
    return x


def parse_terms(spec: str, option: str = '--model') -> Any:
    """A TermLibrary from a term spec; RollIdError (one line) when it is invalid.

    ``option``: how the error names where the spec came from ('--model', '--add',
    '--start-model', or a node's parameter as ``'model ='``).
    """
    from amphib_rollid.terms import terms_from_spec

    try:
        return terms_from_spec(spec)
    except (RollIdError, ValueError, KeyError) as err:
        raise RollIdError(f'{option} {spec}: {err}') from err


def fit_trial(trial: Trial, terms: Any, *, optimizer: str = 'auto', seed: int = 0,
              warm_start: Any = None) -> Any:
    """Fit a :class:`~amphib_rollid.model.RollDecayModel` to a trial.

    Parameters
    ----------
    trial : Trial
    terms : TermLibrary or str
        Model terms (``'linear'``, ``'paper'``, comma list).
    optimizer : {'auto', 'ga', 'fast'}
    seed : int
        Seed of the GA (same seed, same result).
    warm_start : RollDecayModel, optional
        Fitted simpler model to start from (nested models).

    Returns
    -------
    RollDecayModel
        Fitted.
    """
    from amphib_rollid.model import RollDecayModel

    lib = parse_terms(terms) if isinstance(terms, str) else terms
    if optimizer not in ('auto', 'ga', 'fast'):
        raise RollIdError(f'--optimizer {optimizer}: use auto, ga or fast')
    model = RollDecayModel(lib, optimizer=optimizer, seed=seed)
    if warm_start is None and optimizer != 'ga':
        warm_start = _scanned_start(trial, lib, seed)
    if warm_start is not None:
        return model.fit(trial, warm_start=warm_start)
    return model.fit(trial)


def _scanned_start(trial: Trial, lib: Any, seed: int) -> Any:
    """For a model with non-linear coefficients (a wave's frequency, a memory's time
    constants, a breakpoint's angle): the fit ``diagnose`` / ``ladder`` would make of it
    (the terms with linear coefficients first, then the others added by their scans and
    multi-start, :func:`amphib_rollid.diagnose.fit_added`), as a warm start. From the
    plain starts alone these terms stay at their null value (KVLCC2, linear + wave
    excitation: NRMSE 0.545 % instead of the ladder's 0.098 %). None when not needed."""
    from amphib_rollid.diagnose import DiagnoseConfig, fit_added, fit_baseline
    from amphib_rollid.terms import TermLibrary

    base = tuple(t for t in lib.terms if all(p.linear for p in t.params))
    if len(base) == len(lib.terms):
        return None
    try:
        _, rec, fitted = fit_baseline(trial, TermLibrary(base) if base else 'linear', seed)
        return fit_added(lib, rec, fitted.params_, fitted.x0_, DiagnoseConfig())
    except (ValueError, FloatingPointError, np.linalg.LinAlgError, RollIdError) as err:
        _log.debug('no scanned start (%s): the plain starts only', err)
        return None


def initial_amplitude_rad(trial: Trial) -> float:
    """Amplitude at the start of the decay: the largest |phi| of the first half cycle, rad."""
    phi = np.asarray(trial.phi)
    sign = np.sign(phi[0]) or 1.0
    cross = np.flatnonzero(sign * phi < 0.0)
    end = int(cross[0]) if cross.size else phi.size
    return float(np.max(np.abs(phi[:max(end, 1)])))


def parse_segments(value: str, option: str = '--segments') -> str | int | None:
    """--segments: 'auto', 'none' -> None, or an int K >= 1 (``option``: how an error names
    it, e.g. ``'segments ='`` for a node's parameter)."""
    v = value.strip().lower()
    if v == 'none':
        return None
    if v == 'auto':
        return 'auto'
    try:
        k = int(v)
    except ValueError:
        raise RollIdError(f'{option} {value}: use auto, none or a number of stages') from None
    if not 1 <= k <= 10:
        raise RollIdError(f'{option} {value}: the number of stages must be 1..10')
    return k


def run_segments(trial: Trial, k: str | int, optimizer: str, seed: int) -> list[Any]:
    """Segmented identification (sec. 4.3): rollid-core's ``identify_segments``.

    Each stage is fitted with the stage library of ``segments`` (eq. 9 as in the paper's
    Fig. 8, so that eta = (N/Ix) / (N/Ix)_lin compares like with like).
    """
    from amphib_rollid.segments import identify_segments

    return list(identify_segments(trial, None, k=k, optimizer=optimizer, seed=seed))


def _units(model: Any) -> dict[str, str]:
    lib = getattr(model, 'terms', None) or getattr(model, 'terms_', None)
    out: dict[str, str] = {}
    for p in getattr(lib, 'param_defs', ()):
        out[p.key] = p.unit
    return out


def _metrics(model: Any, base: Mapping[str, Any]) -> dict[str, Any]:
    m = getattr(model, 'metrics_', None)
    src: dict[str, Any] = {}
    if m is not None:
        if dataclasses.is_dataclass(m) and not isinstance(m, type):
            src = dataclasses.asdict(m)
        elif isinstance(m, Mapping):
            src = dict(m)
        else:
            src = {k: getattr(m, k) for k in METRIC_KEYS if hasattr(m, k)}
    out = dict(base)
    out.update(src)
    for k in METRIC_KEYS:
        out.setdefault(k, float('nan'))
    return out


def segment_dicts(segments: Sequence[Any]) -> list[dict[str, Any]]:
    """JSON rows of :func:`amphib_rollid.segments.identify_segments`' segments."""
    rows = []
    for i, s in enumerate(segments):
        model = getattr(s, 'model', None)
        row: dict[str, Any] = {
            'index': i, 't_start_s': s.t_start_s, 't_end_s': s.t_end_s,
            't_start_std_s': s.t_start_std_s,
            't_end_std_s': getattr(s, 't_end_std_s', None), 'n_over_ix': s.n_over_ix,
            'eta': s.eta,
            'nrmse': s.nrmse}
        for extra in ('n_over_ix_lin', 'label'):
            if hasattr(s, extra):
                row[extra] = getattr(s, extra)
        if model is not None:
            row['params'] = dict(getattr(model, 'params_', {}))
            row['ci'] = {k: list(v) for k, v in getattr(model, 'ci_', {}).items()}
        rows.append(row)
    return rows


def trial_dict(trial: Trial) -> dict[str, Any]:
    """The record a result was made on (the JSON's ``trial``): source, format, topic,
    release (source time and s into the record), offset removed, fitted window, gaps,
    initial amplitude; enough to cut the same window again."""
    return {
        'name': trial.name, 'source': trial.meta.get('source', ''),
        'format': trial.meta.get('format', ''), 'topic': trial.meta.get('topic', ''),
        'frame': trial.meta.get('frame', ''), 'scheme': trial.meta.get('scheme', ''),
        't_release_s': trial.t_release_s,
        't_release_in_record_s': trial.t_release_s - float(
            trial.meta.get('record_start_s', 0.0) or 0.0),
        'release': trial.meta.get('release', ''),
        'offset_rad': trial.offset_rad, 'offset_deg': math.degrees(trial.offset_rad),
        'offset_method': trial.meta.get('offset_method', ''),
        'window_s': [float(trial.t_s[0]), float(trial.t_s[-1])],
        'duration_s': trial.duration_s, 'n': trial.n,
        'gaps': trial.meta.get('gaps', ''),
        'amplitude_deg': math.degrees(initial_amplitude_rad(trial))}


def result_dict(model: Any, trial: Trial, *, spec: str = '',
                segments: Sequence[Any] | None = None) -> dict[str, Any]:
    """The result layout (module docstring) of a fitted model on a trial (JSON-safe)."""
    base: dict[str, Any] = {}
    to_dict = getattr(model, 'to_dict', None)
    if callable(to_dict):
        base = dict(to_dict())
    params = {k: float(v) for k, v in dict(getattr(model, 'params_', {})).items()}
    ci = {k: [float(v[0]), float(v[1])] for k, v in dict(getattr(model, 'ci_', {})).items()}
    amp = initial_amplitude_rad(trial)
    try:
        period = float(model.natural_period_s())
    except (ValueError, ArithmeticError):
        period = float('nan')
    try:
        zeta = float(model.damping_ratio(amp))
    except (ValueError, ArithmeticError):
        zeta = float('nan')
    vs_amp = []
    for frac in (1.0, 0.75, 0.5, 0.25, 0.1):
        a = frac * amp
        row: list[float] = [math.degrees(a), float('nan'), float('nan')]
        try:
            row[1] = float(model.damping_ratio(a))
            if hasattr(model, 'period_s'):
                row[2] = float(model.period_s(a))
        except (ValueError, ArithmeticError):
            pass
        vs_amp.append(row)
    lib = getattr(model, 'terms', None) or getattr(model, 'terms_', None)
    names = list(getattr(lib, 'names', base.get('terms', [])))
    out: dict[str, Any] = dict(base)
    out.update({
        'trial': trial_dict(trial),
        'model': spec or ','.join(names),
        'terms': names,
        'equation': str(model.equation()) if hasattr(model, 'equation') else '',
        'optimizer': str(base.get('optimizer', getattr(model, 'optimizer', ''))),
        'params': params,
        'units': _units(model) or dict(base.get('units', {})),
        'ci': ci,
        'metrics': _metrics(model, base.get('metrics', {})),
        'natural_period_s': period,
        'damping_ratio': zeta,
        'damping_ratio_amplitude_deg': math.degrees(amp),
        'vs_amplitude': {'columns': ['amplitude_deg', 'damping_ratio', 'period_s'],
                         'rows': vs_amp},
        'x0': [float(v) for v in getattr(model, 'x0_', base.get('x0', (0.0, 0.0)))],
        'warnings': ([trial.meta['time_warning']] if trial.meta.get('time_warning') else [])
        + [str(w) for w in getattr(model, 'warnings_', base.get('warnings', []))],
    })
    if segments is not None:
        out['segments'] = segment_dicts(segments)
    out.pop('corr', None)
    corr = getattr(model, 'corr_', None)
    if corr is not None:
        out['corr'] = np.asarray(corr, dtype=float).tolist()
    return finite_or_none(out)


#: The text of a missing value in every table and line of amphib_rollid (the CLI's
#: summaries and tables, the HTML reports, the benchmark tables).
MISSING = '—'


def fmt_num(v: Any, spec: str = '.5g') -> str:
    """``format(v, spec)`` for a real number (NumPy scalars too), :data:`MISSING` for
    anything else (``None``: a value the fit or the record could not give).

    The one number formatter of ``rollid fit``'s summary lines, the diagnose and ladder
    tables and the ladder's coefficient lines (``rollid fit`` used to print ``n/a`` through
    a twin of its own while the others printed an em dash).
    """
    return format(v, spec) if isinstance(v, numbers.Real) else MISSING


def segment_line(seg: Mapping[str, Any]) -> str:
    """One row of :func:`segment_dicts` as ``rollid fit`` prints it: each limit with its
    own uncertainty (the start's used to follow the end time)."""
    return (f"segment   {seg['index'] + 1}: {seg['t_start_s']:.2f} "
            f"(± {fmt_num(seg['t_start_std_s'], '.2f')}) .. {seg['t_end_s']:.2f} "
            f"(± {fmt_num(seg.get('t_end_std_s'), '.2f')}) s  N/Ix "
            f"{fmt_num(seg['n_over_ix'])}  eta {fmt_num(seg['eta'], '.3f')}  NRMSE "
            f"{fmt_num(None if seg['nrmse'] is None else 100 * seg['nrmse'], '.2f')} %")


def summary_lines(res: Mapping[str, Any]) -> list[str]:
    """Human summary of a :func:`result_dict` (what ``rollid fit`` prints)."""
    tr = res['trial']
    m = res['metrics']
    lines = [
        f"trial     {tr['name']}  ({tr['format']}, {tr['topic']})",
        f"release   {tr['t_release_in_record_s']:.3f} s into the record"
        + (f" (source time {tr['t_release_s']:.3f} s)"
           if abs(tr['t_release_s'] - tr['t_release_in_record_s']) > 1e-9 else '')
        + f" ({tr['release']})",
        f"offset    {tr['offset_deg']:+.4f} deg removed ({tr['offset_method']}), heel at rest",
        f"window    {tr['window_s'][0]:.2f} .. {tr['window_s'][1]:.2f} s after release, "
        f"{tr['n']} samples, initial amplitude {tr['amplitude_deg']:.3f} deg",
        *([f"gaps      {tr['gaps']}"] if tr.get('gaps') else []),
        f"model     {res['model']}  (optimizer {res['optimizer']})",
        f"equation  {res['equation']}",
    ]
    for key, val in res['params'].items():
        lo, hi = (res['ci'].get(key) or [None, None])
        unit = res['units'].get(key, '')
        half = (None if lo is None or hi is None else 0.5 * (hi - lo))
        lines.append(f'  {key:>10} = {fmt_num(val, ".6g"):>12} ± {fmt_num(half, ".2g"):<8} '
                     f'{unit:<10} 95 % CI [{fmt_num(lo)}, {fmt_num(hi)}]')
    zeta = res['damping_ratio']
    lines.append(f"period    {fmt_num(res['natural_period_s'], '.4f')} s natural, damping ratio "
                 f"{fmt_num(zeta, '.4f')} at {res['damping_ratio_amplitude_deg']:.2f} deg")
    rows = (res.get('vs_amplitude') or {}).get('rows') or []
    if rows:
        lines.append('vs amp.   ' + ', '.join(
            f'{a:.2f} deg: zeta {fmt_num(z, ".4f")} T {fmt_num(t, ".4f")} s'
            for a, z, t in rows))
    nr = m.get('nrmse')
    lines.append(f"fit       NRMSE {fmt_num(None if nr is None else 100 * nr, '.3f')} %, "
                 f"RMS error {fmt_num(m.get('rmse_deg'), '.4f')} deg, "
                 f"AIC {fmt_num(m.get('aic'), '.1f')}, BIC {fmt_num(m.get('bic'), '.1f')}")
    if m.get('rer_linear') is not None or m.get('rer_model') is not None:
        lines.append(f"          relative error rate (Fig. 6): linear eq. "
                     f"{fmt_num(m.get('rer_linear'))}, model {fmt_num(m.get('rer_model'))}")
    lines += [segment_line(seg) for seg in res.get('segments', []) or []]
    for w in res.get('warnings', []):
        lines.append(f'warning   {w}')
    return lines
