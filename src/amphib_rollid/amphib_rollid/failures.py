"""See where a roll model fails: the misfit of a fitted model localised (issue 6, step 2).

Given a trial and a model fitted to it, :func:`failures` compares the measured roll with
the model's free run (from the fitted initial state) and localises the misfit

- **overall** and **per cycle** (zero-crossing cycles of the measured roll) and per segment;
- **in time**: the cycles whose error stands out;
- **in amplitude**: error at large vs small heel (half cycles split at the median peak);
- **in the phase plane**: the equation-error residual moment (per unit inertia)
  ``r = phi_ddot - f_model(phi, phi_dot, t)`` along the measured (smoothed) trajectory,
  binned over (phi, phi_dot) as a map, and its partial correlation with the regressor
  shape of each candidate effect (``|phi_dot| phi_dot``, ``phi_dot^3``, ``phi |phi|``,
  ``phi^3``, ``sign phi_dot``, ...), after removing what the linear regressors explain;
- **in frequency**: the period between same-direction zero crossings vs amplitude, measured
  and model, and its error;
- **against other measured channels**: the cross-correlation of the free-run residual with
  each auxiliary channel (pitch, yaw rate, heave acceleration) over lags of up to one roll
  period, with a significance band widened for autocorrelation (Bartlett);
- **whiteness**: the residual autocorrelation with its +/- 1.96/sqrt(n) band and a
  Ljung-Box test.

The array-level work is :func:`localise` (measured and model roll as arrays, residual
moment optional); :func:`failures` wraps it for a trial and a fitted ``RollDecayModel``.

The **noise floor** (what no model can fit: sensor noise) is estimated without a model from
the high-frequency content of the residual: a second difference removes any smooth misfit
(the roll and its model vary on the scale of a roll period, ~100 samples), so the robust
spread of the residual's second difference, divided by sqrt(6), is the white-noise sigma.
When the trial carries the record before release (``t_s < 0``, model held at rest) the
spread there is used as a second estimate.

All angles are radians inside; the ``*_deg`` fields of the output are degrees.

References
----------
.. [1] Ljung, G. M., Box, G. E. P. (1978), "On a measure of lack of fit in time series
   models", Biometrika 65(2).
.. [2] Bartlett, M. S. (1946), on the sampling variance of autocorrelation coefficients
   (variance of a cross-correlation between autocorrelated series).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import signal, stats

from amphib_rollid import stats as rstats
from amphib_rollid.decay import noise_sigma as decay_noise_sigma
from amphib_rollid.decay import second_difference
from amphib_rollid.trial import fill_gaps

Array = NDArray[np.float64]

__all__ = ['Failures', 'localise', 'failures', 'noise_sigma', 'noise_step', 'zero_crossings',
           'shape_regressors', 'residual_moment', 'effective_n', 'whiteness', 'SHAPES']

_log = logging.getLogger(__name__)

#: Regressor shapes of the library's effects (name -> (text, the effect it points to)).
SHAPES: Mapping[str, tuple[str, str]] = {
    'absv_v': ('|phi_dot|*phi_dot', 'quadratic_damping'),
    'v3': ('phi_dot^3', 'cubic_damping'),
    'absx_x': ('phi*|phi|', 'quadratic_restoring'),
    'x3': ('phi^3', 'cubic_restoring'),
    'sign_v': ('sign(phi_dot)', 'coulomb_friction'),
    'const': ('1', 'roll_offset'),
}


# ------------------------------------------------------------------------------------
# small helpers
# ------------------------------------------------------------------------------------
def noise_sigma(x: Array, step: int = 1) -> float:
    """White-noise sigma of a uniformly sampled smooth signal plus noise.

    :func:`amphib_rollid.decay.noise_sigma` (the MAD of the second difference, over
    samples ``step`` apart for a noise correlated over fewer, :func:`noise_step`), except
    for a quantised, nearly noise-free signal, where that MAD is 0: then the RMS second
    difference / sqrt(6), a floor of the order of the quantisation step.
    """
    sig = decay_noise_sigma(x, step)
    d2 = second_difference(x, step) if sig == 0.0 else None
    if d2 is not None:                          # quantised record (the rare case)
        sig = float(np.sqrt(np.mean(d2 * d2)) / math.sqrt(6.0))
    return sig


def noise_step(t_s: Array, noise_corr_s: float) -> int:
    """Samples by which lags and differences are spaced for a noise correlated over
    ``noise_corr_s`` (1 for a white noise)."""
    t = np.asarray(t_s, dtype=float)
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    return int(noise_corr_s / dt) + 1 if dt > 0.0 and noise_corr_s > 0.0 else 1


def zero_crossings(t_s: Array, x: Array, band: float) -> tuple[Array, Array, Array]:
    """Interpolated zero crossings with hysteresis, and the half-cycle peaks between them.

    Parameters
    ----------
    t_s : ndarray, s
    x : ndarray, rad (about 0)
    band : float, rad
        A new half cycle starts only once ``x`` leaves ``[-band, band]`` on the other side.

    Returns
    -------
    t_zero : ndarray, s
        Crossing times.
    peak_idx : ndarray of int
        Index of the extremum of each half cycle (``len(t_zero) + 1`` entries, the first
        and last half cycles may be partial).
    direction : ndarray of int
        +1 for an upward crossing, -1 for a downward one.
    """
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(x, dtype=float)
    state = np.zeros(x.size, dtype=np.int8)
    state[x > band] = 1
    state[x < -band] = -1
    nz = np.flatnonzero(state)
    if nz.size == 0:
        return np.zeros(0), np.zeros(0, dtype=int), np.zeros(0, dtype=int)
    s = state[nz]
    change = np.flatnonzero(np.diff(s) != 0) + 1
    starts = np.r_[0, change]
    tz: list[float] = []
    dirs: list[int] = []
    peaks: list[int] = []
    for k, a in enumerate(starts):
        i0 = int(nz[a])
        i1 = int(nz[starts[k + 1]]) if k + 1 < starts.size else x.size
        sign = int(s[a])
        peaks.append(i0 + int(np.argmax(sign * x[i0:i1])))
        if k + 1 < starts.size:
            j = i1
            while j > i0 and sign * x[j - 1] <= 0.0:
                j -= 1
            xa, xb = x[j - 1], x[j]
            frac = xa / (xa - xb) if xa != xb else 0.0
            tz.append(float(t[j - 1] + frac * (t[j] - t[j - 1])))
            dirs.append(-sign)
    return np.asarray(tz), np.asarray(peaks, dtype=int), np.asarray(dirs, dtype=int)


def _savgol_window(dt_s: float, period_s: float, n: int) -> int:
    w = max(7, int(round(0.12 * period_s / dt_s)) | 1)
    top = n if n % 2 == 1 else n - 1
    return int(min(w, top))


def smooth_derivatives(t_s: Array, phi: Array, period_s: float) -> tuple[Array, Array, Array]:
    """Savitzky-Golay (cubic) phi, phi_dot, phi_ddot at the samples.

    Window about 12 % of the roll period: passes the roll (and its 3rd harmonic) with
    negligible bias while averaging the sensor noise. The filter runs on the uniform grid
    of :func:`amphib_rollid.trial.fill_gaps` (a gap filled linearly), so that a gap in
    the record is not read as one sample interval.
    """
    grid, take = fill_gaps(t_s)
    y = phi if take is None else np.interp(grid, t_s, phi)
    dt = float(np.median(np.diff(grid)))
    w = _savgol_window(dt, period_s, y.size)
    po = min(3, w - 1)
    out = tuple(signal.savgol_filter(y, w, po, deriv=k, delta=dt) for k in range(3))
    x, v, a = (o if take is None else o[take] for o in out)
    return x, v, a


def shape_regressors(phi: Array, phi_dot: Array, aux: Mapping[str, Array] | None = None,
                     rate_scale: float | None = None) -> dict[str, Array]:
    """Regressor shape of every candidate effect along a trajectory (name -> array).

    Includes the auxiliary channels as ``aux:<name>`` (coupling candidates).
    """
    v = np.asarray(phi_dot, dtype=float)
    x = np.asarray(phi, dtype=float)
    w = rate_scale if rate_scale else max(float(np.std(v)), 1e-12)
    out = {
        'absv_v': np.abs(v) * v,
        'v3': v ** 3,
        'absx_x': np.abs(x) * x,
        'x3': x ** 3,
        'sign_v': np.tanh(v / (0.02 * w)),
        'const': np.ones_like(x),
    }
    for k, a in (aux or {}).items():
        if k == 'phi_dot':
            continue
        out[f'aux:{k}'] = np.asarray(a, dtype=float)
    return out


def effective_n(r: Array, max_lag: int | None = None) -> float:
    """Effective number of independent samples of a residual (Bartlett / Geyer).

    ``n_eff = n / (1 + 2 sum_k rho_k)``, the sum over the initial positive sequence of the
    autocorrelation (summed in pairs until a pair is <= 0, Geyer 1992), capped to
    ``[1, n]``.
    """
    r = np.asarray(r, dtype=float)
    n = r.size
    if n < 8:
        return float(n)
    rho = rstats.acf(r, max_lag or min(n // 4, 500))
    s = 0.0
    for k in range(1, rho.size - 1, 2):
        pair = rho[k] + rho[k + 1]
        if pair <= 0.0:
            break
        s += pair
    return float(min(max(n / max(1.0 + 2.0 * s, 1e-9), 1.0), n))


def whiteness(r: Array, dt_s: float, max_lag: int | None = None) -> dict[str, Any]:
    """Residual whiteness: autocorrelation, its 95 % band and a Ljung-Box test.

    Parameters
    ----------
    r : ndarray
        Residual (any unit), uniformly sampled.
    dt_s : float, s
        Sample interval (for the lag axis).
    max_lag : int, optional
        Lags tested (default ``min(n // 5, 25)``: the band of Ljung-Box's usual choice).

    Returns
    -------
    dict
        ``lags_s``, ``acf``, ``band`` (1.96/sqrt(n)), ``fraction_outside``, ``q``
        (Ljung-Box statistic), ``dof``, ``p_value`` and ``white`` (p >= 0.05).
    """
    r = np.asarray(r, dtype=float)
    n = r.size
    m = int(max_lag or max(1, min(n // 5, 25)))
    rho = rstats.acf(r, m)
    k = np.arange(1, rho.size)
    q, p = rstats.ljung_box(r, m)
    band = 1.96 / math.sqrt(n)
    frac = float(np.mean(np.abs(rho[1:]) > band))
    return {'lags_s': (k * dt_s).tolist(), 'acf': rho[1:].tolist(), 'band': band,
            'fraction_outside': frac, 'q': q, 'dof': m, 'p_value': p, 'white': p >= 0.05}


def _prewhiten(e: Array, a: Array, order: int = 10) -> tuple[Array, Array]:
    """Filter ``e`` and ``a`` with the AR(order) whitening filter of ``a`` (least squares)."""
    a = np.asarray(a, dtype=float) - float(np.mean(a))
    e = np.asarray(e, dtype=float) - float(np.mean(e))
    p = int(min(order, a.size // 10))
    if p < 1:
        return e, a
    X = np.column_stack([a[p - k - 1:a.size - k - 1] for k in range(p)])
    coef, *_ = np.linalg.lstsq(X, a[p:], rcond=None)
    filt = np.r_[1.0, -coef]
    return signal.lfilter(filt, [1.0], e)[p:], signal.lfilter(filt, [1.0], a)[p:]


def _xcorr(a: Array, b: Array, max_lag: int) -> tuple[Array, Array]:
    """Normalised cross-correlation ``corr(a[t], b[t - lag])`` for lags -L..L."""
    a = np.asarray(a, dtype=float) - float(np.mean(a))
    b = np.asarray(b, dtype=float) - float(np.mean(b))
    n = a.size
    den = float(np.sqrt(np.dot(a, a) * np.dot(b, b)))
    lags = np.arange(-max_lag, max_lag + 1)
    if den <= 0.0:
        return lags.astype(float), np.zeros(lags.size)
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    cc = np.fft.irfft(np.fft.rfft(a, nfft) * np.conj(np.fft.rfft(b, nfft)), nfft)
    vals = np.array([cc[lag] if lag >= 0 else cc[nfft + lag] for lag in lags])
    return lags.astype(float), vals / den


# ------------------------------------------------------------------------------------
# result
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Failures:
    """Where a model fails on a trial (all JSON-ready through :meth:`to_dict`).

    Attributes
    ----------
    overall : dict
        ``nrmse``, ``rmse_deg``, ``max_abs_error_deg``, ``range_deg``, ``noise_sigma_deg``,
        ``noise_floor_nrmse`` (noise sigma / range), ``error_over_noise``.
    cycles : list of dict
        Per zero-crossing cycle: ``index``, ``t_start_s``, ``t_end_s``, ``amplitude_deg``,
        ``rmse_deg``, ``nrmse`` (over the trial's range), ``relative`` (RMS error over the
        cycle amplitude), ``worse`` (RMS error above 2x the median cycle and the noise).
    segments : list of dict
        Per given segment ``[t0, t1]``: ``rmse_deg``, ``nrmse``.
    time : dict
        ``worst_cycles`` (indices), ``first_half_rmse_deg``, ``second_half_rmse_deg``.
    amplitude : dict
        ``threshold_deg`` (median half-cycle peak), ``large_rmse_deg``, ``small_rmse_deg``
        and their ``ratio``; ``bins`` (peak-amplitude terciles with RMS error).
    phase_plane : dict
        ``phi_edges_deg``, ``phi_dot_edges_dps``, ``mean_moment`` (2-D list, rad/s^2 per unit
        inertia, None where empty), ``count``, ``rms_moment``, ``correlations`` (shape name
        -> partial correlation), ``best_shape`` and the ``effect`` it points to.
    frequency : dict
        ``amplitude_deg``, ``period_measured_s``, ``period_model_s``, ``period_error_s``
        per full cycle, ``rms_period_error_s``.
    aux : dict
        Per auxiliary channel: ``max_abs_r``, ``lag_s``, ``band``, ``significant``.
    whiteness : dict
        See :func:`whiteness`.
    """

    overall: dict[str, Any]
    cycles: list[dict[str, Any]]
    segments: list[dict[str, Any]]
    time: dict[str, Any]
    amplitude: dict[str, Any]
    phase_plane: dict[str, Any]
    frequency: dict[str, Any]
    aux: dict[str, Any]
    whiteness: dict[str, Any]
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (NaN become None)."""
        return _clean({'overall': self.overall, 'cycles': self.cycles,
                       'segments': self.segments, 'time': self.time,
                       'amplitude': self.amplitude, 'phase_plane': self.phase_plane,
                       'frequency': self.frequency, 'aux': self.aux,
                       'whiteness': self.whiteness})

    def summary(self) -> str:
        """Where it fails, in one or two sentences of a test engineer."""
        o = self.overall
        parts = [f"NRMSE {100 * o['nrmse']:.2f} % ({o['error_over_noise']:.1f}x the noise "
                 f"floor)"]
        w = self.time.get('worst_cycles', [])
        if w:
            parts.append('worst in cycle(s) ' + ', '.join(str(i) for i in w))
        r = self.amplitude.get('ratio')
        if r is not None and math.isfinite(r):
            parts.append(f"error at large heel {r:.1f}x that at small heel")
        bs = self.phase_plane.get('best_shape')
        if bs:
            parts.append(f"residual moment follows {SHAPES.get(bs, (bs, ''))[0]} "
                         f"(r = {self.phase_plane['correlations'][bs]:+.2f})")
        pe = self.frequency.get('rms_period_error_s')
        if pe is not None and math.isfinite(pe):
            parts.append(f'RMS period error {1000 * pe:.1f} ms')
        sig = [k for k, v in self.aux.items() if v.get('significant')]
        if sig:
            parts.append('residual correlates with ' + ', '.join(sig))
        parts.append('residual white' if self.whiteness.get('white') else
                     'residual not white')
        return '; '.join(parts) + '.'


def _clean(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _clean(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_clean(v) for v in o]
    if isinstance(o, (np.floating, float)):
        f = float(o)
        return f if math.isfinite(f) else None
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, np.bool_):
        return bool(o)
    if isinstance(o, np.ndarray):
        return _clean(o.tolist())
    return o


# ------------------------------------------------------------------------------------
# localisation on arrays
# ------------------------------------------------------------------------------------
def localise(t_s: Array, phi: Array, phi_model: Array, *,
             moment: Array | None = None, states: tuple[Array, Array] | None = None,
             aux: Mapping[str, Array] | None = None,
             segments: Sequence[tuple[float, float]] | None = None,
             noise_sigma_rad: float | None = None, bins: int = 9) -> Failures:
    """Localise the misfit of a model free run ``phi_model`` against measured ``phi``.

    Parameters
    ----------
    t_s : ndarray, s
        Uniform sample times.
    phi, phi_model : ndarray, rad
        Measured roll and the model's free run on the same grid.
    moment : ndarray, rad/s^2, optional
        Equation-error residual moment per unit inertia along ``states`` (see
        :func:`residual_moment`); without it the phase-plane map and shape correlations use
        the acceleration difference of measured and model runs.
    states : (phi_s, phi_dot_s), optional
        Smoothed measured roll and rate the moment was evaluated at.
    aux : mapping, optional
        Auxiliary channels (same grid) to correlate the residual with.
    segments : sequence of (t0, t1), optional
        Windows to report errors for.
    noise_sigma_rad : float, rad, optional
        Known sensor noise; estimated from the residual when omitted.
    bins : int
        Bins per axis of the phase-plane map.

    Returns
    -------
    Failures
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(phi, dtype=float)
    ym = np.asarray(phi_model, dtype=float)
    if not (t.size == y.size == ym.size) or t.size < 16:
        raise ValueError(f'localise: t_s, phi, phi_model need equal length >= 16, got '
                         f'{t.size}, {y.size}, {ym.size}')
    if bins < 2:
        raise ValueError(f'localise: bins must be >= 2, got {bins}')
    e = y - ym
    if not np.all(np.isfinite(e)):
        e = np.where(np.isfinite(e), e, 0.0)
    dt = float(np.median(np.diff(t)))
    rng = float(np.max(y) - np.min(y)) or 1e-12
    rms = float(np.sqrt(np.mean(e * e)))
    sig = float(noise_sigma_rad) if noise_sigma_rad is not None else noise_sigma(e)
    floor = sig / rng
    overall = {'nrmse': rms / rng, 'rmse_deg': math.degrees(rms),
               'max_abs_error_deg': math.degrees(float(np.max(np.abs(e)))),
               'range_deg': math.degrees(rng), 'noise_sigma_deg': math.degrees(sig),
               'noise_floor_nrmse': floor,
               'error_over_noise': rms / sig if sig > 0 else math.inf, 'n': int(t.size)}

    # --- cycles (measured zero crossings) ---------------------------------------------
    band = max(3.0 * sig, 0.01 * float(np.max(np.abs(y))))
    tz, peaks, dirs = zero_crossings(t, y, band)
    peak_amp = np.abs(y[peaks]) if peaks.size else np.zeros(0)
    bounds = [t[0]] + [float(v) for v, d in zip(tz, dirs) if d == dirs[0]] + [t[-1]] \
        if tz.size else [t[0], t[-1]]
    cyc: list[dict[str, Any]] = []
    for i in range(len(bounds) - 1):
        sel = (t >= bounds[i]) & (t < bounds[i + 1])
        if int(np.count_nonzero(sel)) < 3:
            continue
        ec = e[sel]
        amp = float(np.max(np.abs(y[sel])))
        r_c = float(np.sqrt(np.mean(ec * ec)))
        cyc.append({'index': len(cyc), 't_start_s': float(bounds[i]),
                    't_end_s': float(bounds[i + 1]), 'amplitude_deg': math.degrees(amp),
                    'rmse_deg': math.degrees(r_c), 'nrmse': r_c / rng,
                    'relative': r_c / amp if amp > 0 else math.inf})
    if cyc:
        med = float(np.median([c['rmse_deg'] for c in cyc]))
        lim = max(2.0 * med, 3.0 * math.degrees(sig))
        for c in cyc:
            c['worse'] = bool(c['rmse_deg'] > lim)
    worst = sorted((c for c in cyc if c['worse']), key=lambda c: -c['rmse_deg'])[:3]
    half = t.size // 2
    time_d = {'worst_cycles': [c['index'] for c in worst],
              'first_half_rmse_deg': math.degrees(float(np.sqrt(np.mean(e[:half] ** 2)))),
              'second_half_rmse_deg': math.degrees(float(np.sqrt(np.mean(e[half:] ** 2))))}

    segs = []
    for (a, b) in segments or ():
        sel = (t >= a) & (t <= b)
        if int(np.count_nonzero(sel)) >= 3:
            r_s = float(np.sqrt(np.mean(e[sel] ** 2)))
            segs.append({'t_start_s': float(a), 't_end_s': float(b),
                         'rmse_deg': math.degrees(r_s), 'nrmse': r_s / rng})

    # --- amplitude: each sample labelled by the peak of its half cycle ---------------
    amp_d: dict[str, Any] = {'threshold_deg': None, 'large_rmse_deg': None,
                             'small_rmse_deg': None, 'ratio': None, 'bins': []}
    if peaks.size >= 4:
        edges_i = np.r_[0, ((peaks[:-1] + peaks[1:]) // 2), t.size]
        env = np.empty(t.size)
        for k in range(peaks.size):
            env[edges_i[k]:edges_i[k + 1]] = peak_amp[k]
        thr = float(np.median(peak_amp))
        big, small = env >= thr, env < thr
        if big.any() and small.any():
            rb = float(np.sqrt(np.mean(e[big] ** 2)))
            rs = float(np.sqrt(np.mean(e[small] ** 2)))
            amp_d.update(threshold_deg=math.degrees(thr), large_rmse_deg=math.degrees(rb),
                         small_rmse_deg=math.degrees(rs), ratio=rb / rs if rs > 0 else None)
        qs = np.quantile(peak_amp, [0.0, 1 / 3, 2 / 3, 1.0])
        for k in range(3):
            sel = (env >= qs[k]) & (env <= qs[k + 1])
            if sel.any():
                amp_d['bins'].append({'amplitude_lo_deg': math.degrees(float(qs[k])),
                                      'amplitude_hi_deg': math.degrees(float(qs[k + 1])),
                                      'rmse_deg': math.degrees(float(
                                          np.sqrt(np.mean(e[sel] ** 2))))})

    # --- frequency: period vs amplitude (same-direction crossings) --------------------
    freq = _periods(t, y, ym, band)
    period = float(np.median(freq['period_measured_s'])) if freq['period_measured_s'] \
        else _spectral_period(t, y)

    # --- phase plane -------------------------------------------------------------------
    if moment is None or states is None:
        xs, vs, acc = smooth_derivatives(t, y, period)
        _, _, accm = smooth_derivatives(t, ym, period)
        moment = acc - accm
        states = (xs, vs)
    pp = _phase_plane(states[0], states[1], np.asarray(moment, dtype=float), bins, aux)

    # --- auxiliary channels ------------------------------------------------------------
    aux_d: dict[str, Any] = {}
    max_lag = int(max(1, min(round(period / dt), t.size // 4)))
    for ch, raw in (aux or {}).items():
        ch_a = np.asarray(raw, dtype=float)
        if ch == 'phi_dot' or ch_a.size != e.size or not np.all(np.isfinite(ch_a)) or \
                float(np.std(ch_a)) == 0.0:
            continue
        # Significance of the largest cross-correlation: regress the residual on the lagged
        # channel; the regression's own residual gives the effective sample size (Bartlett,
        # see effective_n), so two smooth but unrelated series do not pass, while a residual
        # driven by the channel leaves white noise and full n. Bonferroni over the 2L+1
        # lags searched. band = the |r| that would be significant.
        lags, cc = _xcorr(e, ch_a, max_lag)
        i = int(np.argmax(np.abs(cc)))
        lag = int(lags[i])
        ee, aa = (e[lag:], ch_a[:ch_a.size - lag]) if lag >= 0 else \
            (e[:lag], ch_a[-lag:])
        aa = aa - float(np.mean(aa))
        ee = ee - float(np.mean(ee))
        beta = float(np.dot(aa, ee) / max(float(np.dot(aa, aa)), 1e-300))
        n_eff = effective_n(ee - beta * aa)
        alpha = 0.05 / lags.size
        dof = max(n_eff - 2.0, 1.0)
        fc = float(stats.f.isf(alpha, 1, dof))
        bnd = math.sqrt(fc / (fc + dof))
        aux_d[ch] = {'max_abs_r': float(abs(cc[i])), 'r': float(cc[i]),
                    'lag_s': float(lag * dt), 'band': bnd, 'n_eff': n_eff,
                    'significant': bool(abs(cc[i]) > bnd)}

    white = whiteness(e, dt)
    return Failures(overall=overall, cycles=cyc, segments=segs, time=time_d,
                    amplitude=amp_d, phase_plane=pp, frequency=freq, aux=aux_d,
                    whiteness=white, extra={'period_s': period})


def _spectral_period(t: Array, y: Array) -> float:
    dt = float(np.median(np.diff(t)))
    f = np.fft.rfftfreq(y.size, dt)
    p = np.abs(np.fft.rfft(y - np.mean(y))) ** 2
    p[0] = 0.0
    fp = float(f[int(np.argmax(p))])
    return 1.0 / fp if fp > 0 else float(t[-1] - t[0])


def _periods(t: Array, y: Array, ym: Array, band: float) -> dict[str, Any]:
    tz, pk, dz = zero_crossings(t, y, band)
    tzm, _, dzm = zero_crossings(t, ym, band)
    out: dict[str, Any] = {'amplitude_deg': [], 'period_measured_s': [],
                           'period_model_s': [], 'period_error_s': [],
                           'rms_period_error_s': None}
    if tz.size < 3:
        return out
    per = tz[2:] - tz[:-2]
    amps = 0.5 * (np.abs(y[pk[1:1 + per.size]]) + np.abs(y[pk[2:2 + per.size]]))
    pm = np.full(per.size, np.nan)
    if tzm.size >= 3:
        perm = tzm[2:] - tzm[:-2]
        mid_m = 0.5 * (tzm[2:] + tzm[:-2])
        mid = 0.5 * (tz[2:] + tz[:-2])
        for i, m in enumerate(mid):     # model period of the cycle nearest in time
            j = int(np.argmin(np.abs(mid_m - m)))
            if abs(mid_m[j] - m) < 0.5 * per[i] and dzm[j] == dz[i]:
                pm[i] = perm[j]
    err = pm - per
    ok = np.isfinite(err)
    out.update(amplitude_deg=np.degrees(amps).tolist(), period_measured_s=per.tolist(),
               period_model_s=pm.tolist(), period_error_s=err.tolist(),
               rms_period_error_s=float(np.sqrt(np.mean(err[ok] ** 2))) if ok.any()
               else None)
    return out


def _phase_plane(xs: Array, vs: Array, m: Array, bins: int,
                 aux: Mapping[str, Array] | None) -> dict[str, Any]:
    xe = np.linspace(float(np.min(xs)), float(np.max(xs)), bins + 1)
    ve = np.linspace(float(np.min(vs)), float(np.max(vs)), bins + 1)
    ix = np.clip(np.searchsorted(xe, xs, side='right') - 1, 0, bins - 1)
    iv = np.clip(np.searchsorted(ve, vs, side='right') - 1, 0, bins - 1)
    cnt = np.zeros((bins, bins), dtype=int)
    tot = np.zeros((bins, bins))
    np.add.at(cnt, (ix, iv), 1)
    np.add.at(tot, (ix, iv), m)
    with np.errstate(invalid='ignore', divide='ignore'):
        mean = np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)
    corr = shape_correlations(xs, vs, m, aux)
    best = max(corr, key=lambda k: abs(corr[k])) if corr else None
    eff = None
    if best is not None:
        eff = SHAPES[best][1] if best in SHAPES else 'coupling'
    return {'phi_edges_deg': np.degrees(xe).tolist(),
            'phi_dot_edges_dps': np.degrees(ve).tolist(),
            'mean_moment': [[None if not math.isfinite(v) else float(v) for v in row]
                            for row in mean],
            'count': cnt.tolist(), 'rms_moment': float(np.sqrt(np.mean(m * m))),
            'correlations': corr, 'best_shape': best, 'effect': eff}


def shape_correlations(phi: Array, phi_dot: Array, moment: Array,
                       aux: Mapping[str, Array] | None = None) -> dict[str, float]:
    """Partial correlation of the residual moment with each candidate regressor shape.

    Each shape and the moment are first regressed on the linear model's regressors
    (``phi``, ``phi_dot``): what a refit of the linear coefficients would absorb is removed,
    the correlation of what is left says which shape the residual still has.
    """
    x = np.asarray(phi, dtype=float)
    v = np.asarray(phi_dot, dtype=float)
    m = np.asarray(moment, dtype=float)
    base = np.column_stack([x, v])
    q, _ = np.linalg.qr(base)

    def resid(z: Array) -> Array:
        return z - q @ (q.T @ z)

    mr = resid(m)
    nm = float(np.linalg.norm(mr))
    out: dict[str, float] = {}
    for k, g in shape_regressors(x, v, aux).items():
        gr = resid(g)
        ng = float(np.linalg.norm(gr))
        out[k] = float(np.dot(mr, gr) / (nm * ng)) if nm > 0 and ng > 0 else 0.0
    return out


# ------------------------------------------------------------------------------------
# trial + model
# ------------------------------------------------------------------------------------
def residual_moment(model: Any, t_s: Array, phi_s: Array, phi_dot_s: Array,
                    phi_ddot_s: Array, aux: Mapping[str, Array] | None = None) -> Array:
    """Equation-error residual moment per unit inertia, rad/s^2.

    ``r = phi_ddot - f(phi, phi_dot, t)`` with ``f`` the fitted model's right-hand side
    (its term library at its fitted coefficients) evaluated along the smoothed measured
    trajectory. Memory states are integrated along the measured rate (trapezoid); a
    measurement-offset term is removed from ``phi`` first.
    """
    lib = model.terms
    coef = [float(model.params_[k]) for k in lib.keys]
    aux = dict(aux or {})
    x = np.asarray(phi_s, dtype=float).copy()
    for term, sl in zip(lib.terms, lib.slices()):
        oc = term.output_code([repr(c) for c in coef[sl]])
        if oc is not None:
            x = x - float(eval(oc, {}))  # noqa: S307 - template of our own term library
    states: list[Array] = []
    if lib.n_states:
        dt = np.diff(t_s)
        cur = [0.0] * lib.n_states
        hist = np.zeros((t_s.size, lib.n_states))
        si = 0
        for j in range(t_s.size):
            hist[j] = cur
            if j + 1 == t_s.size:
                break
            rates: list[float] = []
            si = 0
            for term, sl in zip(lib.terms, lib.slices()):
                st = cur[si:si + term.n_states]
                si += term.n_states
                if term.n_states:
                    rates += [float(r) for r in term.state_rate(
                        x[j], phi_dot_s[j], t_s[j], coef[sl],
                        {a: aux[a][j] for a in term.aux_names()}, st)]
            cur = [c + float(dt[j]) * r for c, r in zip(cur, rates)]
        states = [hist[:, i] for i in range(lib.n_states)]
    f = lib.accel(x, phi_dot_s, t_s, coef, aux, states if states else None)
    return np.asarray(phi_ddot_s, dtype=float) - np.asarray(f, dtype=float)


def failures(trial: Any, model: Any, *, segments: Sequence[tuple[float, float]] | None = None,
             bins: int = 9, phi_model: Array | None = None,
             noise_corr_s: float = 0.0) -> Failures:
    """Where a fitted ``RollDecayModel`` fails on ``trial`` (see :func:`localise`).

    Parameters
    ----------
    trial : Trial
    model : RollDecayModel
        Fitted (``params_`` set); its free run is ``model.predict(trial)`` unless
        ``phi_model`` is given.
    segments : sequence of (t0, t1), optional
    bins : int
    phi_model : ndarray, rad, optional
        Precomputed free run.
    noise_corr_s : float, s
        Correlation time of the sensor noise (0 = white) for the noise floor.

    Returns
    -------
    Failures
    """
    t = np.asarray(trial.t_s, dtype=float)
    y = np.asarray(trial.phi, dtype=float)
    ym = np.asarray(model.predict(trial) if phi_model is None else phi_model, dtype=float)
    e = y - ym
    step = noise_step(t, noise_corr_s)
    sig = noise_sigma(e, step)
    held = _held_noise(trial, step)
    if held is not None:
        sig = max(sig, held)
    ok = np.isfinite(e)
    tmp = localise(t, y, np.where(ok, ym, y), aux=None, noise_sigma_rad=sig, bins=bins)
    period = float(tmp.extra['period_s'])
    xs, vs, acc = smooth_derivatives(t, y, period)
    try:
        m = residual_moment(model, t, xs, vs, acc, trial.aux)
    except (AttributeError, KeyError, TypeError, ValueError) as err:
        _log.debug('residual moment from the model failed (%s): using acceleration '
                   'difference', err)
        m = None
    return localise(t, y, np.where(ok, ym, y), moment=m, states=(xs, vs),
                    aux=dict(trial.aux), segments=segments, noise_sigma_rad=sig, bins=bins)


def _held_noise(trial: Any, step: int = 1) -> float | None:
    """Noise sigma of the held record before release, when the trial carries one."""
    t = np.asarray(trial.t_s, dtype=float)
    if t[0] >= 0.0:
        return None
    pre = np.asarray(trial.phi, dtype=float)[t < 0.0]
    if pre.size < 50:
        return None
    return noise_sigma(pre, step)
