"""Noise-free stand-ins for auxiliary channels (errors in variables of a coupling term).

A coupling candidate ``+c aux(t)`` (:class:`amphib_rollid.terms.Coupling`) uses a measured
channel as its regressor. The channel carries the sensor's white noise, and in an
output-error fit that noise drives the model as well: ``c * noise`` passes through the
roll dynamics, whose resonance keeps exactly the part of it near the roll frequency, so no
low-pass filter can remove it. The regressor is then known only to a correlation well below
1 (about 0.95 for a 0.06 deg RMS pitch under 0.02 deg noise, far less under 0.1 deg), the
coupling coefficient is biased low and a clean four-parameter harmonic term (wave
excitation) fits the true coupling moment better than the noisy channel does -- the
classic errors-in-variables problem.

The remedy here models the channel's true value: after a push the other degrees of freedom
of a floating body ring down freely, so a channel is fitted as a constant plus a sum of
``K`` exponentially damped sinusoids (:func:`fit_damped_sinusoids`), ``K = 0 .. 3`` chosen
by BIC, each component found greedily at the residual's periodogram peak and then all of
them refined jointly by non-linear least squares. The fitted curve replaces the channel
(:func:`clean_channels`) only when it explains the channel down to its white-noise floor
(residual RMS within :data:`EXPLAINED_RATIO` of the high-frequency noise estimate); a
channel that is not a sum of a few ringing modes is left as measured. A channel that is
pure noise (``K = 0``) becomes constant and so carries no coupling candidate. The fit uses
the aux channel only (never the roll record), so it cannot absorb the roll's own noise or
misfit: the coupling candidate keeps its single free coefficient.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
import math

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from amphib_rollid.failures import noise_sigma
from amphib_rollid.stats import bic

Array = NDArray[np.float64]

__all__ = ['EXPLAINED_RATIO', 'MAX_ORDER', 'SinusoidFit', 'channel_fits', 'clean_channels',
           'fit_damped_sinusoids']

#: Most damped sinusoids fitted to one channel.
MAX_ORDER = 3
#: The fit replaces the channel only if its residual RMS is within this factor of the
#: channel's high-frequency (white) noise estimate.
EXPLAINED_RATIO = 1.15
#: Lowest decay rate evaluated, 1/s (a slightly growing component keeps the iteration
#: finite; fits that end below -0.05 1/s are rejected).
_S_MIN = -0.2
_DECAYS = (0.0, 0.03, 0.08, 0.15, 0.3, 0.6, 1.2)   # 1/s, greedy grid of each component


@dataclass(frozen=True)
class SinusoidFit:
    """A channel fitted as ``c0 + sum_k exp(-s_k t) (a_k cos w_k t + b_k sin w_k t)``.

    Attributes
    ----------
    order : int
        Number of damped sinusoids K (0 = a constant).
    params : ndarray
        ``[c0, (a_k, b_k, w_k rad/s, s_k 1/s) for k]``.
    fitted : ndarray
        The fitted curve on the channel's grid (the channel's unit).
    noise : float
        High-frequency white-noise estimate of the channel (its unit).
    resid_rms : float
        RMS of channel - fitted (its unit).
    std_errors : ndarray or None
        Standard errors of ``params`` (white noise of the channel's level through the
        fit's Jacobian: ``noise^2 (J^T J)^-1``), None where not computed.
    """

    order: int
    params: Array
    fitted: Array
    noise: float
    resid_rms: float
    std_errors: Array | None = None

    @property
    def explains(self) -> bool:
        """Whether the fit leaves only the channel's white noise."""
        return bool(self.resid_rms <= EXPLAINED_RATIO * self.noise) if self.noise > 0 else \
            bool(self.resid_rms == 0.0)


def _curve(t: Array, p: Array) -> Array:
    y = np.full_like(t, p[0])
    for k in range((p.size - 1) // 4):
        a, b, w, s = p[1 + 4 * k: 5 + 4 * k]
        env = np.exp(-max(s, _S_MIN) * t)
        y = y + env * (a * np.cos(w * t) + b * np.sin(w * t))
    return y


def _jac(t: Array, p: Array) -> Array:
    """Jacobian of :func:`_curve` with respect to ``p`` (n, len(p))."""
    kk = (p.size - 1) // 4
    j = np.empty((t.size, p.size))
    j[:, 0] = 1.0
    for k in range(kk):
        a, b, w, s = p[1 + 4 * k: 5 + 4 * k]
        env = np.exp(-max(s, _S_MIN) * t)
        c, sn = env * np.cos(w * t), env * np.sin(w * t)
        j[:, 1 + 4 * k] = c
        j[:, 2 + 4 * k] = sn
        j[:, 3 + 4 * k] = t * (b * c - a * sn)
        j[:, 4 + 4 * k] = -t * (a * c + b * sn) if s > _S_MIN else 0.0
    return j


def _greedy_component(t: Array, r: Array, w_max: float) -> Array:
    """(a, b, w, s) of the damped sinusoid that best fits ``r`` (periodogram peak + grid)."""
    n = r.size
    dt = float(t[1] - t[0])
    nfft = 1 << int(math.ceil(math.log2(8 * n)))
    spec = np.abs(np.fft.rfft(r - r.mean(), nfft))
    freqs = 2.0 * math.pi * np.fft.rfftfreq(nfft, dt)
    ok = (freqs > 0.0) & (freqs <= w_max)
    w_pk = float(freqs[ok][int(np.argmax(spec[ok]))])
    best: tuple[float, Array] = (-math.inf, np.zeros(4))
    rr = float(r @ r)
    for s in _DECAYS:
        env = np.exp(-s * t)
        for w in w_pk * np.linspace(0.85, 1.15, 13):
            a = np.column_stack([np.ones_like(t), env * np.cos(w * t), env * np.sin(w * t)])
            sol, *_ = np.linalg.lstsq(a, r, rcond=None)
            res = r - a @ sol
            gain = rr - float(res @ res)
            if gain > best[0]:
                best = (gain, np.array([sol[1], sol[2], w, s]))
    return best[1]


def fit_damped_sinusoids(t_s: Array, x: Array, max_order: int = MAX_ORDER,
                         w_max: float | None = None) -> SinusoidFit:
    """Fit a channel as a constant plus ``K <= max_order`` damped sinusoids (K by BIC).

    Parameters
    ----------
    t_s : ndarray, s
        Uniform time grid.
    x : ndarray
        The channel (any unit).
    max_order : int
        Largest K (0 .. 6).
    w_max : float, rad/s, optional
        Highest frequency searched (default a fifth of the Nyquist frequency).
    """
    if not 0 <= max_order <= 6:
        raise ValueError(f'max_order = {max_order}: valid range 0 .. 6')
    t = np.asarray(t_s, dtype=float) - float(t_s[0])
    y = np.asarray(x, dtype=float)
    n = y.size
    sig = noise_sigma(y)
    dt = float(np.median(np.diff(t))) if n > 1 else 1.0
    wm = float(w_max) if w_max is not None else 0.2 * math.pi / dt
    p = np.array([float(np.mean(y))])
    r = y - _curve(t, p)
    best_p, best_bic = p, bic(float(r @ r), n, 1)
    if n < 20:
        return SinusoidFit(0, best_p, _curve(t, best_p), sig,
                           float(np.sqrt(np.mean(r * r))))
    scale = float(np.std(y)) or 1.0
    for _ in range(max_order):
        comp = _greedy_component(t, y - _curve(t, best_p), wm)
        p0 = np.concatenate([best_p, comp])
        trials = [p0]
        try:
            sol = least_squares(lambda q: (_curve(t, q) - y) / scale, p0,
                                jac=lambda q: _jac(t, q) / scale, method='lm',
                                max_nfev=40 * p0.size)
            p1 = np.asarray(sol.x, dtype=float)
            neg = np.flatnonzero(p1[3::4] < 0.0)       # (b, w) and (-b, -w) are one curve
            p1[3 + 4 * neg] *= -1.0
            p1[2 + 4 * neg] *= -1.0
            ws, ss = p1[3::4], p1[4::4]
            if np.all(np.isfinite(p1)) and np.all(ws <= wm) and np.all(ss > -0.05):
                trials.insert(0, p1)      # else it left the physical range: the start only
        except (ValueError, np.linalg.LinAlgError):
            pass
        bics = [bic(float(np.sum((y - _curve(t, q)) ** 2)), n, q.size) for q in trials]
        i = int(np.argmin(bics))
        if not bics[i] < best_bic:
            break
        best_p, best_bic = trials[i], bics[i]
    fitted = _curve(t, best_p)
    r = y - fitted
    jac = _jac(t, best_p)
    with np.errstate(all='ignore'):
        se = sig * np.sqrt(np.abs(np.diag(np.linalg.pinv(jac.T @ jac))))
    return SinusoidFit((best_p.size - 1) // 4, best_p, fitted, sig,
                       float(np.sqrt(np.mean(r * r))), se)


def channel_fits(t_s: Array, aux: Mapping[str, Array], channels: Iterable[str]
                 ) -> dict[str, SinusoidFit]:
    """The damped-sinusoid fit of each of ``channels`` that ``aux`` has (finite, on the
    grid) and that the fit explains to its noise floor."""
    out: dict[str, SinusoidFit] = {}
    for ch in channels:
        a = aux.get(ch)
        if a is None:
            continue
        a = np.asarray(a, dtype=float)
        if a.size != np.asarray(t_s).size or not np.all(np.isfinite(a)):
            continue
        fit = fit_damped_sinusoids(np.asarray(t_s, dtype=float), a)
        if fit.explains:
            out[ch] = fit
    return out


def clean_channels(t_s: Array, aux: Mapping[str, Array], channels: Iterable[str],
                   fits: Mapping[str, SinusoidFit] | None = None) -> dict[str, Array]:
    """``aux`` with each of ``channels`` replaced by its damped-sinusoid fit where it fits.

    A channel the fit explains to its noise floor is replaced by the fitted curve (a
    constant when no ringing mode is detectable); any other channel, and every channel not
    named, is returned as measured. ``fits``: those of :func:`channel_fits`, if already made.
    """
    out = {k: np.asarray(v, dtype=float) for k, v in aux.items()}
    chosen = channel_fits(t_s, out, channels) if fits is None else fits
    for ch, fit in chosen.items():
        out[ch] = fit.fitted
    return out
