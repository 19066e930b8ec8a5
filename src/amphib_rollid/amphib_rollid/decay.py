"""Cycle analysis of a roll free decay: noise level, extrema, release, extinction, periods.

Pure NumPy helpers shared by the loaders (release and offset detection, sanity checks), the
report (extinction curve, period vs amplitude) and the live ``identify`` node (release and
end-of-decay detection on a stream).

A *half cycle* is a run of samples on one side of the rest level, entered when the roll
leaves a hysteresis band of half-width ``band`` around it; its extremum is the sample of
largest magnitude in the run. Zero crossings are interpolated linearly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ['Cycles', 'cycles', 'extinction', 'find_release', 'noise_sigma', 'periods',
           'rest_level', 'second_difference']


def second_difference(x: NDArray[np.float64], step: int = 1) -> NDArray[np.float64] | None:
    """``x[i + 2 step] - 2 x[i + step] + x[i]`` (for ``step`` 1 the arithmetic of
    ``np.diff(x, 2)``); None for fewer than ``4 step + 1`` samples."""
    x = np.asarray(x, dtype=np.float64)
    if step < 1:
        raise ValueError(f'second difference: step must be >= 1, got {step}')
    if x.size < 4 * step + 1:
        return None
    d1 = x[step:] - x[:-step]
    return d1[step:] - d1[:-step]


def noise_sigma(x: NDArray[np.float64], step: int = 1) -> float:
    """Robust estimate of the white measurement noise of a smooth signal.

    Parameters
    ----------
    x : ndarray
        Uniformly sampled signal (any unit).
    step : int
        Difference over samples this far apart (default 1), for a noise correlated over
        fewer than ``step`` samples, whose neighbours' difference would miss part of it.

    Returns
    -------
    float
        Standard deviation of the noise, same unit: the MAD of the second difference
        (which removes a smooth signal) scaled to a Gaussian sigma, ``/ sqrt(6)`` because a
        second difference of white noise has variance ``6 sigma^2``. Quantised signals can
        give 0; callers floor their tolerances.
    """
    d2 = second_difference(x, step)
    if d2 is None:
        return 0.0
    mad = float(np.median(np.abs(d2 - np.median(d2))))
    return float(1.4826 * mad / np.sqrt(6.0))


@dataclass(frozen=True)
class Cycles:
    """Half cycles of an oscillation about 0.

    Attributes
    ----------
    idx : ndarray of int
        Index of each half cycle's extremum.
    amp : ndarray
        Signed value at each extremum.
    t_zero : ndarray
        Interpolated zero-crossing times between successive half cycles (len(idx) - 1).
    """

    idx: NDArray[np.int64]
    amp: NDArray[np.float64]
    t_zero: NDArray[np.float64]


def cycles(t_s: NDArray[np.float64], x: NDArray[np.float64], band: float, *,
           drop_incomplete: bool = True) -> Cycles:
    """Split an oscillation about 0 into half cycles with a hysteresis band.

    Parameters
    ----------
    t_s : ndarray, s
        Sample times.
    x : ndarray
        Signal with its rest level removed.
    band : float
        Half-width of the hysteresis band (same unit as ``x``), >= 0: a new half cycle
        starts only when ``x`` leaves ``[-band, band]`` on the other side.
    drop_incomplete : bool
        Drop the last half cycle when its extremum is the last sample (the record ends
        before the roll turned back, so it is no extremum).

    Returns
    -------
    Cycles
    """
    t_s = np.asarray(t_s, dtype=np.float64)
    x = np.asarray(x, dtype=np.float64)
    state = np.zeros(x.size, dtype=np.int8)
    state[x > band] = 1
    state[x < -band] = -1
    nz = np.flatnonzero(state)
    if nz.size == 0:
        empty_i = np.zeros(0, dtype=np.int64)
        return Cycles(empty_i, np.zeros(0), np.zeros(0))
    s = state[nz]
    change = np.flatnonzero(np.diff(s) != 0) + 1        # first nz position of each new run
    starts = np.r_[0, change]
    idx: list[int] = []
    t_zero: list[float] = []
    for k, a in enumerate(starts):
        i0 = int(nz[a])
        i1 = int(nz[starts[k + 1]]) if k + 1 < starts.size else x.size
        sign = int(s[a])
        seg = sign * x[i0:i1]
        idx.append(i0 + int(np.argmax(seg)))
        if k + 1 < starts.size:
            # Last sign change of x before the next run starts.
            j1 = int(nz[starts[k + 1]])
            j = j1
            while j > i0 and sign * x[j - 1] <= 0.0:
                j -= 1
            # x[j-1] on this side, x[j] on the other (or 0).
            xa, xb = x[j - 1], x[j]
            frac = xa / (xa - xb) if xa != xb else 0.0
            t_zero.append(float(t_s[j - 1] + frac * (t_s[j] - t_s[j - 1])))
    if drop_incomplete and len(idx) > 1 and idx[-1] >= x.size - 1:
        idx.pop()
        t_zero.pop()
    ii = np.asarray(idx, dtype=np.int64)
    return Cycles(ii, x[ii].astype(np.float64), np.asarray(t_zero, dtype=np.float64))


def extinction(c: Cycles) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Extinction curve: amplitude decrement per half cycle vs mean amplitude.

    Returns
    -------
    mean_amp, decrement : ndarray
        ``(|A_k| + |A_k+1|) / 2`` and ``|A_k| - |A_k+1|`` for successive half cycles (same
        unit as the signal).
    """
    a = np.abs(c.amp)
    return 0.5 * (a[:-1] + a[1:]), a[:-1] - a[1:]


def periods(c: Cycles) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Period vs amplitude from zero crossings of the same direction.

    Returns
    -------
    mean_amp, period_s : ndarray
        Mean |amplitude| of the two half cycles inside each full period, and the period (s)
        between zero crossings ``k`` and ``k + 2``.
    """
    tz = c.t_zero
    if tz.size < 3:
        return np.zeros(0), np.zeros(0)
    per = tz[2:] - tz[:-2]
    a = np.abs(c.amp)
    # Crossings k and k+2 enclose the extrema k+1 and k+2.
    amp = 0.5 * (a[1:1 + per.size] + a[2:2 + per.size])
    return amp, per


def rest_level(v: NDArray[np.float64]) -> float:
    """Rest level that makes successive extrema symmetric.

    ``(A_k + 2 A_k+1 + A_k+2) / 4`` over each triple of successive extrema values ``v``
    (alternating sides of the rest level) is the rest level up to a quarter of the second
    difference of the amplitudes, i.e. exact for a constant or linearly changing decrement.

    Parameters
    ----------
    v : ndarray
        Values at successive half-cycle extrema (at least 3).

    Returns
    -------
    float
        Mean of the triple estimates.
    """
    v = np.asarray(v, dtype=np.float64)
    if v.size < 3:
        raise ValueError(f'rest_level needs at least 3 extrema, got {v.size}')
    return float(np.mean(0.25 * (v[:-2] + 2.0 * v[1:-1] + v[2:])))


def find_release(t_s: NDArray[np.float64], phi: NDArray[np.float64],
                 sigma: float) -> tuple[int, float]:
    """Index of the release, the first extremum after the model is let go, and the rest level.

    The model is held at a heel (a plateau) or pushed, then let go. The largest excursion
    from rest is where the decay starts; on a plateau (held) the decay starts at the last
    sample that is still on it (within ``max(4 sigma_smooth, 1e-3 |A|)`` of the plateau's
    level) before the roll crosses the rest level. That sample is then refined by a
    least-squares fit of the let-go, ``level - phi = A max(t - t_r, 0)^2`` (a body released
    at rest starts as a parabola), over the samples until the roll has dropped by 15 % of
    the heel; the release is the sample nearest ``t_r``. Because successive extrema of a
    lightly damped decay differ by a few per cent only, the rest level is first estimated
    from the symmetry of the extrema after the largest one (:func:`rest_level`), not from a
    median.

    Parameters
    ----------
    t_s : ndarray, s
        Sample times.
    phi : ndarray, rad
        Roll as recorded (with its offset).
    sigma : float, rad
        Noise estimate (:func:`noise_sigma`).

    Returns
    -------
    index : int
        Release sample.
    rest : float, rad
        Rough rest level used (from the extrema, else the median after the largest value).
    """
    phi = np.asarray(phi, dtype=np.float64)
    w = 5 if phi.size >= 25 else 1
    xs = np.convolve(phi, np.ones(w) / w, mode='same') if w > 1 else phi.copy()
    if w > 1:       # edges of the moving average are biased towards 0: keep the raw values
        xs[: w // 2] = phi[: w // 2]
        xs[-(w // 2):] = phi[-(w // 2):]
    med = float(np.median(xs))
    p0 = int(np.argmax(np.abs(xs - med)))
    rest = float(np.median(xs[p0:]))
    for _ in range(2):
        amp0 = float(np.max(np.abs(xs - rest)))
        c = cycles(t_s, xs - rest, band=max(3.0 * sigma, 0.02 * amp0))
        if c.idx.size == 0:
            break
        k = int(np.argmax(np.abs(c.amp)))
        if c.idx.size - k >= 3:
            rest = rest_level(xs[c.idx[k:]])
    x = xs - rest
    p = int(np.argmax(np.abs(x)))
    sign = 1.0 if x[p] >= 0.0 else -1.0
    after = np.flatnonzero(sign * x[p:] < 0.0)
    z = p + int(after[0]) if after.size else x.size
    # The plateau level (or the peak): median of the samples near the largest one; the
    # decay starts at the last sample still within 4 smoothed sigmas of it.
    sig_s = sigma / np.sqrt(w)
    seg = sign * x[p:z]
    peak = float(seg[0])
    level = float(np.median(seg[seg >= peak - max(6.0 * sig_s, 1e-3 * peak)]))
    cand = np.flatnonzero(seg >= level - max(4.0 * sig_s, 1e-3 * peak))
    c_end = p + int(cand[-1])
    # Refine on the raw samples: at the let-go the roll leaves the level as a parabola,
    # level - phi = A max(t - t_r, 0)^2. Least squares over t_r (grid, A linear) on the
    # samples from the largest one until the drop reaches 15 % of the heel; no selection
    # of samples by their noisy value, hence no bias.
    raw = sign * (phi[p:z] - rest)
    drop = level - raw
    big = np.flatnonzero(drop >= 0.15 * peak)
    hi_i = int(big[0]) if big.size else drop.size
    if hi_i >= 4 and c_end - p + 1 < hi_i:
        tt = t_s[p:p + hi_i]
        dd = drop[:hi_i]
        grid = np.linspace(tt[0], tt[min(hi_i - 1, c_end - p + 2 * w)], 64)
        best = (np.inf, float(t_s[c_end]))
        for t_r in grid:
            u = np.maximum(tt - t_r, 0.0) ** 2
            uu = float(u @ u)
            if uu <= 0.0:
                continue
            amp = max(float(u @ dd) / uu, 0.0)
            sse = float(np.sum((dd - amp * u) ** 2))
            if sse < best[0]:
                best = (sse, float(t_r))
        r = int(np.argmin(np.abs(t_s[p:p + hi_i] - best[1]))) + p
        return r, rest
    return c_end, rest
