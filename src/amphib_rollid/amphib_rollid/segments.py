"""Segmented identification of a roll decay (sec. 4.3 and Fig. 8 of Luo, Song & Li 2020).

The paper splits a decay into stages where its character changes (scheme a: rapid decay
to 3.32 s, an inverse increase of the amplitude to 5.25 s, then a decay to 0), fits the
linear damping of each stage and reports ``eta = (N/Ix) / (N/Ix)_lin``, the ratio of the
stage's linear damping to that of the linear equation fitted over the whole decay.

Method
------
1. **Cycle amplitudes.** One extremum per half cycle: the largest ``|phi|`` between
   successive zero crossings of the (Savitzky-Golay smoothed) roll, crossings counted with
   a hysteresis band of 3 noise levels. The sequence stops when the amplitude falls below
   ``max(4 noise, min_amp_frac * first amplitude)``.
2. **Per-half-cycle log decrement** ``delta_i = ln(a_i / a_{i+1})`` (> 0 decaying, < 0
   growing), placed between extrema i and i+1.
3. **Change points.** ``delta`` is modelled as piecewise constant with K stages; the
   least-squares split is found exactly by dynamic programming (each stage at least
   ``min_half_cycles`` decrements, default 2: with 1 a single noisy decrement can form a
   stage; a stage one half cycle long, as in a fast inverse increase, needs 1 and a look
   at the result); ``k='auto'`` picks K in 1..``k_max`` by BIC
   ``m ln(SSE/m) + (2K - 1) ln m`` (m decrements; K levels and K - 1 change points).
   A change between decrements i-1 and i puts the boundary at extremum i.
4. **Boundary uncertainty.** For each boundary, the others held, the split cost is profiled
   over every admissible extremum; Gaussian weights ``exp(-(SSE - SSE_min) / (2 s^2))``
   (``s^2`` the residual variance of the decrements) give a distribution over boundary
   times; its standard deviation, combined with the quantisation of the boundary to an
   extremum (half-cycle spacing / sqrt(12)), is ``t_start_std_s``.
5. **Identification per stage.** Each stage's window is fitted by
   :class:`~amphib_rollid.model.RollDecayModel` (default eq. 9, ``optimizer='fast'``) with
   its own initial state; restoring is NOT shared between stages (each stage has its own
   k/Ix; they agree when only the damping changes, and a difference is itself a finding).
   ``eta = (N/Ix)_stage / (N/Ix)_lin`` with (N/Ix)_lin from eq. (9) over the whole decay.

References
----------
.. [1] Luo, Song & Li (2020), sec. 4.3, Figs. 7-8.
.. [2] Jackson et al. (2005), "An algorithm for optimal partitioning of data on an
   interval", IEEE Signal Process. Lett. 12(2) (exact DP segmentation).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.signal import savgol_filter

from amphib_rollid.model import RollDecayModel
from amphib_rollid.simulate import estimate_scales
from amphib_rollid.terms import (
    IdentificationError,
    LinearDamping,
    LinearRestoring,
    ParamDef,
    TermLibrary,
    terms_from_spec,
)

Array = NDArray[np.float64]

__all__ = ['Segment', 'SegmentationResult', 'cycle_extrema', 'split_decrements',
           'identify_segments', 'segment_decay']


@dataclass
class Segment:
    """One stage of a segmented decay (contract F).

    Attributes
    ----------
    t_start_s, t_end_s : float, s
        Stage limits (trial time).
    t_start_std_s, t_end_std_s : float, s
        Standard uncertainty of the limits (0 for the record's own start and end).
    model : RollDecayModel
        The stage's fit.
    n_over_ix : float, 1/s
        The stage's linear damping N/Ix.
    eta : float
        ``n_over_ix / (N/Ix)_lin`` (linear equation over the whole decay).
    nrmse : float
        The stage fit's NRMSE.
    log_decrement : float
        Mean per-half-cycle log decrement of the stage (> 0 decaying, < 0 growing).
    """

    t_start_s: float
    t_end_s: float
    t_start_std_s: float
    model: RollDecayModel
    n_over_ix: float
    eta: float
    nrmse: float
    t_end_std_s: float = 0.0
    log_decrement: float = float('nan')

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready summary (the model as its to_dict())."""
        return {'t_start_s': self.t_start_s, 't_end_s': self.t_end_s,
                't_start_std_s': self.t_start_std_s, 't_end_std_s': self.t_end_std_s,
                'n_over_ix': self.n_over_ix, 'eta': self.eta, 'nrmse': self.nrmse,
                'log_decrement': self.log_decrement, 'model': self.model.to_dict()}


@dataclass
class SegmentationResult:
    """Change-point result on the decrement sequence (before identification)."""

    t_ext: Array
    amp: Array
    delta: Array
    boundaries: list[int]                      # extremum indices starting stages 2..K
    boundary_std_s: list[float]
    k: int
    bic: dict[int, float] = field(default_factory=dict)


def cycle_extrema(t_s: Array, phi: Array, *, min_amp_frac: float = 0.01
                  ) -> tuple[Array, Array]:
    """Times and |amplitudes| of the half-cycle extrema of a decay (step 1 above)."""
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(phi, dtype=float)
    sc = estimate_scales(t, y)
    dt = float(np.median(np.diff(t)))
    win = int(round(0.125 * 2 * math.pi / sc.omega_rps / dt))
    win = max(5, win + 1 - win % 2)
    ys = savgol_filter(y, win, 3, mode='interp') if y.size > win else y
    noise = float(np.std(y - ys)) if y.size > win else 0.0
    band = 3.0 * noise
    sgn = 0
    start = 0
    ext_t: list[float] = []
    ext_a: list[float] = []
    for i in range(ys.size):
        s = 1 if ys[i] > band else (-1 if ys[i] < -band else 0)
        if s != 0 and s != sgn:
            if sgn != 0:
                j = start + int(np.argmax(np.abs(ys[start:i])))
                ext_t.append(float(t[j]))
                ext_a.append(float(abs(ys[j])))
            sgn = s
            start = i
    if sgn != 0 and start < ys.size - 1:
        j = start + int(np.argmax(np.abs(ys[start:])))
        if j < ys.size - 1:  # a true extremum, not the record's end
            ext_t.append(float(t[j]))
            ext_a.append(float(abs(ys[j])))
    a = np.array(ext_a)
    tt = np.array(ext_t)
    if a.size:
        floor = max(4.0 * noise, min_amp_frac * float(a[0]))
        below = np.flatnonzero(a < floor)
        if below.size:
            a, tt = a[:below[0]], tt[:below[0]]
    return tt, a


def _seg_cost(cs: Array, cs2: Array, i: int, j: int) -> float:
    """SSE of delta[i:j] about its mean (prefix sums)."""
    n = j - i
    s = cs[j] - cs[i]
    return float((cs2[j] - cs2[i]) - s * s / n)


def _best_split(delta: Array, k: int, min_len: int) -> tuple[float, list[int]]:
    """Exact least-squares split of ``delta`` into k pieces (DP); returns (SSE, starts)."""
    m = delta.size
    cs = np.concatenate([[0.0], np.cumsum(delta)])
    cs2 = np.concatenate([[0.0], np.cumsum(delta ** 2)])
    inf = float('inf')
    cost = np.full((k + 1, m + 1), inf)
    arg = np.zeros((k + 1, m + 1), dtype=int)
    cost[0, 0] = 0.0
    for q in range(1, k + 1):
        for j in range(q * min_len, m + 1):
            best, bi = inf, 0
            for i in range((q - 1) * min_len, j - min_len + 1):
                if cost[q - 1, i] == inf:
                    continue
                c = cost[q - 1, i] + _seg_cost(cs, cs2, i, j)
                if c < best:
                    best, bi = c, i
            cost[q, j], arg[q, j] = best, bi
    starts: list[int] = []
    j = m
    for q in range(k, 0, -1):
        i = int(arg[q, j])
        starts.append(i)
        j = i
    starts = sorted(starts)[1:]
    return float(cost[k, m]), starts


def _split_sse(delta: Array, starts: list[int]) -> float:
    cs = np.concatenate([[0.0], np.cumsum(delta)])
    cs2 = np.concatenate([[0.0], np.cumsum(delta ** 2)])
    edges = [0] + starts + [delta.size]
    return sum(_seg_cost(cs, cs2, a, b) for a, b in zip(edges[:-1], edges[1:]))


def split_decrements(t_ext: Array, amp: Array, *, k: int | str = 'auto', k_max: int = 4,
                     min_half_cycles: int = 2) -> SegmentationResult:
    """Steps 2-4: change points of the per-half-cycle log decrement."""
    if not (k == 'auto' or (isinstance(k, int) and k >= 1)):
        raise ValueError(f"k must be 'auto' or an integer >= 1, got {k!r}")
    if min_half_cycles < 1:
        raise ValueError(f'min_half_cycles must be >= 1, got {min_half_cycles}')
    delta = np.log(amp[:-1] / amp[1:])
    m = delta.size
    kmax_fit = max(1, m // min_half_cycles)
    ks = [int(k)] if k != 'auto' else list(range(1, min(k_max, kmax_fit) + 1))
    if ks[0] > kmax_fit:
        raise IdentificationError(f'cannot split {m} half-cycle decrements into {ks[0]} '
                                  f'stages of at least {min_half_cycles}')
    bics: dict[int, float] = {}
    fits: dict[int, tuple[float, list[int]]] = {}
    for kk in ks:
        sse, starts = _best_split(delta, kk, min_half_cycles)
        fits[kk] = (sse, starts)
        bics[kk] = m * math.log(max(sse, 1e-300) / m) + (2 * kk - 1) * math.log(m)
    kbest = min(bics, key=lambda q: bics[q])
    sse, starts = fits[kbest]
    s2 = sse / max(m - (2 * kbest - 1), 1)
    # boundary time of a change before decrement i = time of extremum i
    stds: list[float] = []
    half = float(np.median(np.diff(t_ext))) if t_ext.size > 1 else 0.0
    for b in range(len(starts)):
        lo = (starts[b - 1] if b > 0 else 0) + min_half_cycles
        hi = (starts[b + 1] if b + 1 < len(starts) else m) - min_half_cycles
        pos = list(range(lo, hi + 1))
        costs = []
        for p in pos:
            trial = list(starts)
            trial[b] = p
            costs.append(_split_sse(delta, trial))
        c = np.array(costs)
        w = np.exp(-(c - c.min()) / (2.0 * max(s2, 1e-300)))
        w /= w.sum()
        tp = t_ext[np.array(pos)]
        mu = float(w @ tp)
        var = float(w @ (tp - mu) ** 2) + half ** 2 / 12.0
        stds.append(math.sqrt(var))
    return SegmentationResult(t_ext=t_ext, amp=amp, delta=delta, boundaries=list(starts),
                              boundary_std_s=stds, k=kbest, bic=bics)


def segment_decay(trial: Any, *, k: int | str = 'auto', k_max: int = 4,
                  min_half_cycles: int = 2) -> SegmentationResult:
    """Steps 1-4 on a trial (``t_s``, ``phi``)."""
    t_ext, amp = cycle_extrema(np.asarray(trial.t_s, float), np.asarray(trial.phi, float))
    if amp.size < 2 * min_half_cycles + 1 and k == 'auto':
        min_half_cycles = max(1, (amp.size - 1) // 2)
    if amp.size < 3:
        raise IdentificationError(f'segments: only {amp.size} half-cycle extrema found above '
                                  'the noise; no decay to segment')
    return split_decrements(t_ext, amp, k=k, k_max=k_max, min_half_cycles=min_half_cycles)


class _Window:
    def __init__(self, t: Array, y: Array, aux: dict[str, Array]) -> None:
        self.t_s, self.phi, self.aux = t, y, aux


def stage_library() -> TermLibrary:
    """Eq. (9) with the linear damping allowed to go negative (a stage whose amplitude
    grows, like the paper's second stage, has N/Ix < 0)."""
    nd = ParamDef('N/Ix', '1/s', -100.0, 100.0, 0.05,
                  description='linear damping over inertia (negative: amplitude grows)')
    return LinearDamping(params=(nd,)) + LinearRestoring()


def identify_segments(trial: Any, terms: TermLibrary | str | None = None, *,
                      k: int | str = 'auto', k_max: int = 4, min_half_cycles: int = 2,
                      optimizer: str = 'fast', seed: int = 0,
                      linear_whole: RollDecayModel | None = None) -> list[Segment]:
    """Segmented identification (module docstring, steps 1-5).

    Parameters
    ----------
    trial : Trial
        ``t_s`` (s), ``phi`` (rad), optional ``aux``.
    terms : TermLibrary or str, optional
        Model fitted per stage (default :func:`stage_library`: eq. 9 as in the paper,
        with N/Ix free in sign).
    k : 'auto' or int
        Number of stages ('auto': BIC over 1..k_max).
    optimizer : str
        Estimator of each stage's fit.
    linear_whole : RollDecayModel, optional
        An eq. (9) fit over the whole decay (fitted here when not given).

    Returns
    -------
    list of Segment
        In time order; a single segment when the decay does not change character.
    """
    if terms is None:
        lib = stage_library()
    else:
        lib = terms_from_spec(terms) if isinstance(terms, str) else terms
    t = np.asarray(trial.t_s, dtype=float)
    y = np.asarray(trial.phi, dtype=float)
    aux = {kk: np.asarray(v, dtype=float) for kk, v in dict(getattr(trial, 'aux', {})).items()}
    seg = segment_decay(trial, k=k, k_max=k_max, min_half_cycles=min_half_cycles)
    if linear_whole is None:
        linear_whole = RollDecayModel('linear', optimizer='fast').fit(t, y, aux=aux)
    n_lin = linear_whole.params_['N/Ix']
    edges_t = [float(t[0])] + [float(seg.t_ext[i]) for i in seg.boundaries] + [float(t[-1])]
    edges_sd = [0.0] + list(seg.boundary_std_s) + [0.0]
    d_edges = [0] + seg.boundaries + [seg.delta.size]
    out: list[Segment] = []
    for s in range(len(edges_t) - 1):
        sel = (t >= edges_t[s]) & (t <= edges_t[s + 1])
        win = _Window(t[sel], y[sel], {kk: v[sel] for kk, v in aux.items()})
        m = RollDecayModel(lib, optimizer=optimizer, seed=seed, linear_reference=False)
        m.fit(win)
        n_s = m.params_.get('N/Ix', float('nan'))
        dl = seg.delta[d_edges[s]:d_edges[s + 1]]
        out.append(Segment(t_start_s=edges_t[s], t_end_s=edges_t[s + 1],
                           t_start_std_s=edges_sd[s], t_end_std_s=edges_sd[s + 1], model=m,
                           n_over_ix=n_s, eta=n_s / n_lin if n_lin != 0 else float('nan'),
                           nrmse=m.metrics_.nrmse,
                           log_decrement=float(np.mean(dl)) if dl.size else float('nan')))
    return out
