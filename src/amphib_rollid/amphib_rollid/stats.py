"""Statistics for identified roll models: information criteria, nested-model tests,
residual whiteness and the effective sample size of autocorrelated residuals.

All functions are plain functions over NumPy arrays (python-control style); they are used
by :mod:`amphib_rollid.model` (confidence intervals, metrics) and by rollid-diagnose.

Notes
-----
Free-run (output-error) residuals of a roll decay are rarely white: a small model error
stays coherent over a cycle. Every test here therefore accepts an effective sample size
``n_eff`` (:func:`effective_sample_size`), and the docstrings say what it changes.

References
----------
.. [1] Ljung & Box (1978), "On a measure of lack of fit in time series models",
   Biometrika 65(2).
.. [2] Bayley & Hammersley (1946), effective number of independent observations;
   Thiebaux & Zwiers (1984), J. Climate Appl. Meteor. 23, eq. (2.4).
.. [3] Seber & Wild (1989), "Nonlinear Regression", sec. 5.3 (F test for nested models).
.. [4] Box, Jenkins & Reinsel, "Time Series Analysis", sec. 2.1.6 (Bartlett's variance of
   the sample autocorrelation of a moving-average process beyond its order).
.. [5] Van Trees, "Detection, Estimation, and Modulation Theory" I, sec. 2.2 and 4.2
   (binary detection of known signals in white Gaussian noise: error Phi(-d/2)).
.. [6] Priestley, "Spectral Analysis and Time Series" (1981), sec. 6.1 (periodogram
   ordinates of white noise: independent, scaled chi-square with 2 degrees of freedom).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray
from scipy import stats as _st

Array = NDArray[np.float64]

__all__ = ['aic', 'bic', 'gaussian_loglik', 'acf', 'acf_band', 'ljung_box',
           'effective_sample_size', 'NestedTest', 'nested_test', 'relative_error_rate',
           'nrmse', 'confusion_probability', 'separation_for', 'band_power_test']


def _check_n_k(n: float, k: int) -> None:
    if not n > 0:
        raise ValueError(f'n must be > 0 samples, got {n}')
    if k < 0:
        raise ValueError(f'k must be >= 0 parameters, got {k}')


def gaussian_loglik(sse: float, n: float) -> float:
    """Maximised Gaussian log-likelihood ``-n/2 (ln(2 pi sse/n) + 1)`` (sigma profiled)."""
    _check_n_k(n, 0)
    if not sse > 0.0:
        sse = 1e-300
    return -0.5 * n * (math.log(2.0 * math.pi * sse / n) + 1.0)


def aic(sse: float, n: float, k: int) -> float:
    """Akaike information criterion ``n ln(sse/n) + 2k`` (Gaussian, constants dropped).

    Parameters
    ----------
    sse : float, rad^2
        Sum of squared residuals.
    n : float
        Number of samples (or an effective sample size).
    k : int
        Number of fitted parameters (coefficients + initial state).
    """
    _check_n_k(n, k)
    return n * math.log(max(sse, 1e-300) / n) + 2.0 * k


def bic(sse: float, n: float, k: int) -> float:
    """Bayesian information criterion ``n ln(sse/n) + k ln(n)`` (Gaussian)."""
    _check_n_k(n, k)
    return n * math.log(max(sse, 1e-300) / n) + k * math.log(n)


def acf(x: Array, max_lag: int) -> Array:
    """Sample autocorrelation ``rho[0..max_lag]`` (biased estimator, rho[0] = 1)."""
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 2:
        raise ValueError(f'acf needs at least 2 samples, got {n}')
    max_lag = int(min(max(max_lag, 0), n - 1))
    d = x - x.mean()
    c0 = float(d @ d)
    if c0 == 0.0:
        out = np.zeros(max_lag + 1)
        out[0] = 1.0
        return out
    # FFT autocovariance (zero-padded), O(n log n)
    m = 1 << int(math.ceil(math.log2(2 * n)))
    f = np.fft.rfft(d, m)
    r = np.fft.irfft(f * np.conj(f), m)[:max_lag + 1]
    return np.asarray(r / c0, dtype=float)


def acf_band(n: int, level: float = 0.95) -> float:
    """Half-width of the white-noise band of the sample ACF: ``z_{(1+level)/2} / sqrt(n)``."""
    if not 0.0 < level < 1.0:
        raise ValueError(f'level must be in (0, 1), got {level}')
    return float(_st.norm.ppf(0.5 + 0.5 * level) / math.sqrt(n))


def ljung_box(resid: Array, lags: int = 20, n_params: int = 0,
              step: int = 1) -> tuple[float, float]:
    """Ljung-Box portmanteau test of residual whiteness [1]_.

    ``Q = n (n + 2) sum_h rho_h^2 / (n - h)`` over the lags ``h = step, 2 step, ..,
    lags step``, chi-square with ``lags - n_params`` degrees of freedom under whiteness.
    ``step > 1`` spaces the lags so that a noise correlated over fewer than ``step``
    samples (a sensor's output filter) passes: its ``rho_h`` at those lags are
    uncorrelated with the variance ``(1 + 2 sum_{0<j<step} rho_j^2) / n`` (Bartlett's
    formula [4]_), by which ``Q`` is divided. A smooth leftover, correlated over a roll
    period, still shows; a leftover that is partly correlated over short lags only, less
    clearly than at consecutive lags.

    Returns
    -------
    (Q, p_value)
        A small p-value (< 0.05) means the residual is not white: structure is left.
    """
    r = np.asarray(resid, dtype=float)
    n = r.size
    if step < 1:
        raise ValueError(f'lag step must be >= 1, got {step}')
    if lags < 1 or lags * step >= n:
        raise ValueError(f'lags {step}..{lags * step} must lie in [1, {n - 1}]')
    rho_all = acf(r, lags * step)
    h = np.arange(1, lags + 1) * step
    rho = rho_all[h]
    q = float(n * (n + 2) * np.sum(rho ** 2 / (n - h)))
    if step > 1:
        q /= 1.0 + 2.0 * float(np.sum(rho_all[1:step] ** 2))
    dof = max(lags - n_params, 1)
    return q, float(_st.chi2.sf(q, dof))


def effective_sample_size(resid: Array, max_lag: int | None = None) -> float:
    """Effective number of independent samples of an autocorrelated residual [2]_.

    ``n_eff = n / (1 + 2 sum_{h>=1} rho_h)``, the sum truncated at the first lag where the
    ACF drops below zero (initial-positive-sequence truncation); clipped to [2, n].
    For white noise ``n_eff ~ n``; for a residual coherent over m samples ``n_eff ~ n/m``.
    """
    r = np.asarray(resid, dtype=float)
    n = r.size
    if n < 3:
        return float(n)
    max_lag = n // 2 if max_lag is None else max_lag
    rho = acf(r, max_lag)
    s = 0.0
    for h in range(1, rho.size):
        if rho[h] <= 0.0:
            break
        s += float(rho[h])
    return float(min(max(n / (1.0 + 2.0 * s), 2.0), n))


@dataclass(frozen=True)
class NestedTest:
    """Result of :func:`nested_test` (simple model 0 inside complex model 1)."""

    f_stat: float
    f_p: float
    lr_stat: float
    lr_p: float
    delta_aic: float
    delta_bic: float
    n: float
    df: int

    def significant(self, alpha: float = 0.05) -> bool:
        """True when the F test rejects the simpler model at level ``alpha``."""
        return self.f_p < alpha


def nested_test(sse0: float, k0: int, sse1: float, k1: int, n: float) -> NestedTest:
    """F and likelihood-ratio tests of a nested pair of least-squares fits [3]_.

    ``F = ((sse0 - sse1)/(k1 - k0)) / (sse1/(n - k1))`` ~ F(k1-k0, n-k1);
    ``LR = n ln(sse0/sse1)`` ~ chi2(k1 - k0). Pass ``n = n_eff`` (effective sample size
    of model 1's residual) to account for autocorrelated residuals honestly: with the raw
    n both tests over-reject when the residual is coherent over many samples.
    ``delta_aic``/``delta_bic`` are model 1 minus model 0 (negative favours model 1).
    """
    if k1 <= k0:
        raise ValueError(f'nested_test: k1 ({k1}) must exceed k0 ({k0})')
    if not n > k1 + 1:
        raise ValueError(f'nested_test: n ({n}) must exceed k1 + 1 ({k1 + 1})')
    sse0 = max(float(sse0), 1e-300)
    sse1 = max(float(sse1), 1e-300)
    df = k1 - k0
    f = ((sse0 - sse1) / df) / (sse1 / (n - k1))
    fp = float(_st.f.sf(f, df, n - k1)) if f > 0 else 1.0
    lr = n * math.log(sse0 / sse1)
    lrp = float(_st.chi2.sf(lr, df)) if lr > 0 else 1.0
    return NestedTest(f_stat=float(f), f_p=fp, lr_stat=float(lr), lr_p=lrp,
                      delta_aic=aic(sse1, n, k1) - aic(sse0, n, k0),
                      delta_bic=bic(sse1, n, k1) - bic(sse0, n, k0), n=float(n), df=df)


def nrmse(measured: Array, model: Array) -> float:
    """NRMSE = RMS(measured - model) / (max - min of measured) (Amphib's definition)."""
    y = np.asarray(measured, dtype=float)
    m = np.asarray(model, dtype=float)
    rng = float(np.max(y) - np.min(y))
    if not rng > 0.0:
        raise ValueError('nrmse: measured signal has zero range')
    return float(np.sqrt(np.mean((y - m) ** 2)) / rng)


def relative_error_rate(measured: Array, model: Array) -> float:
    """The relative error rate of the paper's Fig. 6, as defined in Amphib.

    ``RER = sum_j |measured_j - model_j| / sum_j |measured_j|`` over the window: the mean
    absolute error relative to the mean absolute roll. (The paper plots a "relative error
    rate" without a formula; a pointwise ``|e_j|/|phi_j|`` diverges at every zero
    crossing, so Amphib uses this aggregate ratio, a fraction — x100 for percent.)
    """
    y = np.asarray(measured, dtype=float)
    m = np.asarray(model, dtype=float)
    den = float(np.sum(np.abs(y)))
    if not den > 0.0:
        raise ValueError('relative_error_rate: measured signal is identically zero')
    return float(np.sum(np.abs(y - m)) / den)


def confusion_probability(separation: float) -> float:
    """The smallest chance of taking one of two known signals for the other.

    ``separation`` = d = ||s_a - s_b|| / sigma, the Euclidean distance of the two
    noise-free signals over the record in units of the white Gaussian noise's standard
    deviation. With equal prior odds the best possible test (the likelihood ratio) errs
    with probability Phi(-d/2) [5]; any test that does not know the two signals exactly
    (parameters fitted from the same record) errs at least as often on the pair.
    """
    if not separation >= 0.0:
        raise ValueError(f'separation must be >= 0, got {separation}')
    return float(_st.norm.cdf(-0.5 * separation))


def separation_for(confusion: float) -> float:
    """The separation d at which :func:`confusion_probability` is ``confusion`` (0 .. 0.5):
    -2 Phi^-1(confusion), 3.29 for 5 %."""
    if not 0.0 < confusion <= 0.5:
        raise ValueError(f'confusion must be in (0, 0.5], got {confusion}')
    return float(-2.0 * _st.norm.ppf(confusion))


def band_power_test(resid: Array, dt_s: float, band_rps: tuple[float, float],
                    ref_from_rps: float, n_fitted: int = 0) -> tuple[float, float, int]:
    """Is there more residual power in a frequency band than white noise would give?

    The periodogram ordinates of white noise are independent, each sigma^2 n / 2 times a
    chi-square with 2 degrees of freedom [6], so the power summed over the band's B bins,
    against the mean over the reference bins (``ref_from_rps`` up to Nyquist, excluded),
    is F-distributed. A model of ``n_fitted`` parameters fitted to the record has taken
    about that many degrees of freedom from the band where it acts (the roll band): they
    are removed from the band's 2B. Unlike an autocorrelation test over short lags, the
    test adds up a leftover's energy at the frequencies where it lives: its power grows
    with ||leftover||^2 / sigma^2, not with its square over the record length. Needs a
    white noise up to Nyquist (the reference is the noise level) and uniform sampling.

    Returns
    -------
    (F, p, dof) : float, float, int
        The statistic, its upper-tail p (1.0 when the band has fewer than 4 or the
        reference fewer than 20 degrees of freedom) and the band's degrees of freedom.
    """
    r = np.asarray(resid, dtype=float)
    lo, hi = band_rps
    if not (dt_s > 0.0 and 0.0 <= lo < hi and ref_from_rps > hi):
        raise ValueError(f'band_power_test: need dt > 0 and 0 <= band < reference, got dt '
                         f'{dt_s}, band {band_rps}, reference from {ref_from_rps}')
    p_f = np.abs(np.fft.rfft(r - float(np.mean(r)))) ** 2
    w = 2.0 * math.pi * np.fft.rfftfreq(r.size, dt_s)
    band = (w > 0.0) & (w >= lo) & (w <= hi)
    ref = w >= ref_from_rps
    if r.size % 2 == 0:
        ref[-1] = False                     # the Nyquist ordinate has 1 degree of freedom
    dof = 2 * int(np.sum(band)) - int(n_fitted)
    dof_ref = 2 * int(np.sum(ref))
    if dof < 4 or dof_ref < 20:
        return 0.0, 1.0, max(dof, 0)
    den = float(np.sum(p_f[ref])) / dof_ref
    if not den > 0.0:
        return 0.0, 1.0, dof
    f_stat = (float(np.sum(p_f[band])) / dof) / den
    return f_stat, float(_st.f.sf(f_stat, dof, dof_ref)), dof
