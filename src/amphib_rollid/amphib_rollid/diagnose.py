"""Learn which physical effect is missing from a roll model (issue 6, step 3).

:func:`diagnose` fits the current (baseline) model to a trial, localises its misfit
(:mod:`amphib_rollid.failures`), then tries every effect of the library in turn: adds it,
refits the enlarged model by output error (warm-started at the baseline optimum, with a
global multi-start over the coefficients the model is not linear in: forcing frequency and
decay, breakpoint angle, memory time constants), and scores it:

- ``delta_bic``: BIC of the enlarged model minus the baseline's, computed with one effective
  sample size for all candidates of a diagnosis: the largest ``n_eff`` (Bartlett) among their
  residuals -- the whitest one, the best estimate of how many independent samples the record
  holds. Free-run residuals of a model that still misses something are coherent over many
  samples, so raw-n criteria would over-reward any extra term; but ranking each candidate
  with its *own* residual's ``n_eff`` would reward a whiter residual on top of a lower error
  and let a flexible term (four coefficients) outrank the true one-coefficient effect;
- ``delta_bic_own``: the same with the candidate's own ``n_eff`` (the conservative figure
  the significance test uses);
- ``error_fall``: relative drop of the NRMSE, ``1 - nrmse_1 / nrmse_0``;
- ``p_value`` of the nested F test on ``n_eff`` (:func:`amphib_rollid.stats.nested_test`),
  and ``significant`` when ``p < alpha / m`` (Bonferroni over the ``m`` candidates, so that
  the family-wise false-alarm rate of a diagnosis stays <= ``alpha``) **and** ``delta_bic_own
  < 0``. The BIC condition also guards the candidates whose search over a frequency grid
  makes the F test's nominal level optimistic (Davies' problem);
- ``misfit_gone``: whether the localised misfit went away: the residual of the enlarged
  model is within ``explained_ratio`` of the noise floor, or white (Ljung-Box p >= 0.01,
  :func:`whiteness_p`).

Candidates are ranked by ``delta_bic`` (best first). The **verdict** names the best
significant candidate as the missing effect when it removes the misfit or most of it
(error fall >= 50 %); ``unexplained`` is true when structure remains after it (or after
the baseline when nothing is significant): a residual that is not white (p < 0.01) with an
RMS error above ``floor_ratio`` times the noise floor, or a far from white one (p < 1e-4)
at any error (:func:`_structure_left`). Then the summary says so plainly and a candidate
that only nibbles at the misfit is not named.

The noise floor is the sensor noise, estimated from the residual's high-frequency content
(:func:`amphib_rollid.failures.noise_sigma`: a second difference removes any smooth misfit).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from concurrent.futures import ProcessPoolExecutor
import dataclasses
from dataclasses import dataclass, field
import logging
import math
import multiprocessing
import os
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import stats as _st
from scipy.optimize import lsq_linear
from scipy.signal import lfilter

from amphib_rollid import failures as fl
from amphib_rollid import stats
from amphib_rollid.auxfit import SinusoidFit, channel_fits, clean_channels
from amphib_rollid.fast import FastConfig, derivatives, output_error
from amphib_rollid.model import RollDecayModel
from amphib_rollid.simulate import Problem
from amphib_rollid.summary import fmt_num
from amphib_rollid.terms import (
    Coupling,
    DelayedMemory,
    EffectError,
    IdentificationError,
    RadiationMemory,
    RestoringBreakpoint,
    RollOffset,
    Term,
    TermLibrary,
    WaveExcitation,
    is_user_term,
    read_delayed,
    terms_from_spec,
)

Array = NDArray[np.float64]
_log = logging.getLogger(__name__)

__all__ = ['LIBRARY', 'DiagnoseConfig', 'Candidate', 'Diagnosis', 'diagnose', 'EFFECT_WORDS',
           'FittedModel', 'fit_added', 'candidate_specs']

#: The effects tried by default (issue 6); 'coupling' expands to one candidate per measured
#: auxiliary channel (pitch, yaw_rate, heave_acc).
LIBRARY: tuple[str, ...] = (
    'quadratic_damping', 'cubic_damping', 'quadratic_restoring', 'cubic_restoring',
    'coulomb_friction', 'restoring_breakpoint', 'wave_excitation', 'radiation_memory',
    'delayed_memory', 'roll_offset', 'coupling')

#: Candidates within this delta BIC of the best are reported as not separable by the data
#: (Kass & Raftery 1995: a BIC difference below 2 is "not worth more than a bare mention").
TIE_DBIC = 2.0

#: The verdict names the nearest rival of the named effect when even an ideal test would
#: take one for the other more often than this (5 %: the issue's ranked-first target of
#: 95 %; :func:`nearest_rival`).
RIVAL_CONFUSION = 0.05

#: Aux channels a coupling candidate may use.
COUPLING_CHANNELS: tuple[str, ...] = ('pitch', 'yaw_rate', 'heave_acc')

#: Test-engineer words for each effect: (what the residual shows, what is missing).
EFFECT_WORDS: Mapping[str, tuple[str, str]] = {
    'quadratic_damping': ('grows with |phi_dot|phi_dot', 'eddy (quadratic) damping'),
    'cubic_damping': ('grows with phi_dot^3', 'cubic damping'),
    'quadratic_restoring': ('grows with phi|phi|', 'a restoring moment that changes with '
                            'heel (phi|phi|)'),
    'cubic_restoring': ('grows with phi^3', 'a nonlinear righting arm (GZ ~ phi^3)'),
    'coulomb_friction': ('follows sign(phi_dot)', 'dry (Coulomb) friction, e.g. a tether '
                         'or guide'),
    'restoring_breakpoint': ('changes beyond a heel angle', 'a stiffness change at a heel '
                             'angle (side body leaving the water)'),
    'wave_excitation': ('oscillates at a frequency of its own', 'an external harmonic '
                        'moment (tank waves)'),
    'radiation_memory': ('depends on the past roll rate', 'memory damping (the radiated '
                         'wave reflected between side body and hull)'),
    'delayed_memory': ('follows the roll rate of a transit time earlier', 'delayed memory '
                       'damping (the radiated wave returning from the hull after its '
                       'transit across the gap)'),
    'roll_offset': ('has a constant part', 'a roll offset (heel at rest or sensor bias)'),
    'coupling': ('follows another measured motion', 'coupling to another degree of '
                 'freedom'),
}


#: Ljung-Box p of a far from white residual, structure at any error (see
#: :func:`_structure_left`): a chance of 1e-4 under white noise (until the sixth session
#: 1e-6, and only above 1.03x the noise floor).
STRONG_WHITENESS_P = 1.0e-4

#: p of the band power tests (:func:`band_p`) at which a residual holds structure at any
#: error (seventh session): a chance of 1e-3 under white noise for the two bands together
#: (Bonferroni), beside the Ljung-Box's (together <= 1.1e-3 per model).
BAND_P = 1.0e-3

#: The roll band of :func:`band_p`, as multiples of the model's natural frequency, and the
#: start of its white-noise reference band (up to Nyquist).
ROLL_BAND = (0.5, 1.5)
BAND_REFERENCE_FROM = 4.0

#: The band just above the roll band (multiples of the natural frequency), tested beside it
#: (ninth session): a mode above the roll's -- a hardening sloshing mode, a side body's own
#: roll -- leaves about 40-60 % of its leftover there beside its best library fit, while the
#: library's terms act near omega_0 and, nonlinear, at its odd harmonics (3 omega_0 on).
ABOVE_ROLL_BAND = (1.5, 2.5)


@dataclass(frozen=True)
class DiagnoseConfig:
    """Settings of :func:`diagnose`.

    Parameters
    ----------
    alpha : float
        Family-wise false-alarm level over the library (default 0.05), (0, 0.5].
    explained_ratio : float
        A residual RMS within this factor of the noise floor counts as explained (default
        1.3; the issue's target is 1.2x after adding the right effect), >= 1.
    whiteness_p : float
        Ljung-Box p (:func:`whiteness_p`) below which a residual counts as not white
        (default 0.01), (0, 0.5].
    floor_ratio : float
        The verdict's test for remaining structure after the best candidate: a residual
        RMS above this factor of the estimated noise that is also not white counts as
        structure left (default 1.1: in the hidden-effect benchmark the right library
        effect ends at <= 1.031x the floor in 599 of 600 trials, a 3 % out-of-library mode
        at 0.02 deg noise leaves 1.15-1.25x with a far from white residual; a far from
        white residual, p < :data:`STRONG_WHITENESS_P`, is structure at any error), 1 ..
        ``explained_ratio``.
    noise_corr_s : float, s
        Correlation time of the sensor noise (default 0: white; the whiteness test over
        consecutive lags, the strongest). Given, the whiteness test spaces its lags and
        the noise floor its differences by more than it: a noise that an output filter
        colours over a few samples would otherwise read as structure left, and its floor
        as too low. 0 .. 1.
    max_nfev : int
        Output-error evaluations per multi-start refinement (default 30; a third of it
        for single-start candidates), >= 10.
    refine : int
        Starts refined per candidate with a multi-start (default 2), >= 1.
    workers : int
        Processes over candidates (default 2; 1 = in process), 1..16.
    library : tuple of str
        Effects to try (default :data:`LIBRARY`; user terms by spec, e.g. 'file.py:Name').
    nuisance_offset : bool
        Fit a roll offset in every candidate model (default True): the rest level the
        loader removed is an estimate, and without this an effect that can mimic an offset
        (memory with a long time constant) would be credited with the loader's error.
    clean_aux : bool
        Replace each coupling channel (pitch, yaw_rate, heave_acc) by its fitted free
        ring-down (a constant plus damped sinusoids, :mod:`amphib_rollid.auxfit`) where
        that fit explains it to its noise floor (default True): the measured channel's own
        noise would otherwise drive the coupling candidate (errors in variables) and let
        a harmonic wave term fit the true coupling moment better.
    """

    alpha: float = 0.05
    explained_ratio: float = 1.3
    whiteness_p: float = 0.01
    floor_ratio: float = 1.1
    noise_corr_s: float = 0.0
    max_nfev: int = 30
    refine: int = 2
    workers: int = 2
    library: tuple[str, ...] = LIBRARY
    nuisance_offset: bool = True
    clean_aux: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.alpha <= 0.5:
            raise ValueError(f'DiagnoseConfig.alpha must be in (0, 0.5], got {self.alpha}')
        if not self.explained_ratio >= 1.0:
            raise ValueError(f'DiagnoseConfig.explained_ratio must be >= 1, '
                             f'got {self.explained_ratio}')
        if not 0.0 < self.whiteness_p <= 0.5:
            raise ValueError(f'DiagnoseConfig.whiteness_p must be in (0, 0.5], '
                             f'got {self.whiteness_p}')
        if not 1.0 <= self.floor_ratio <= self.explained_ratio:
            raise ValueError(f'DiagnoseConfig.floor_ratio must be in 1 .. explained_ratio '
                             f'({self.explained_ratio}), got {self.floor_ratio}')
        if not 0.0 <= self.noise_corr_s <= 1.0:
            raise ValueError(f'DiagnoseConfig.noise_corr_s must be in 0 .. 1 s, '
                             f'got {self.noise_corr_s}')
        if self.max_nfev < 10:
            raise ValueError(f'DiagnoseConfig.max_nfev must be >= 10, got {self.max_nfev}')
        if self.refine < 1:
            raise ValueError(f'DiagnoseConfig.refine must be >= 1, got {self.refine}')
        if not 1 <= self.workers <= 16:
            raise ValueError(f'DiagnoseConfig.workers must be in 1..16, got {self.workers}')


# ------------------------------------------------------------------------------------
# a fitted model (baseline or candidate), light-weight
# ------------------------------------------------------------------------------------
@dataclass
class FittedModel:
    """A term library at fitted coefficients on one record (what a candidate refit gives).

    Quacks like a fitted :class:`~amphib_rollid.model.RollDecayModel` where the diagnosis
    needs it (``terms``, ``params_``, ``x0_``, ``predict``), without its intervals.
    """

    terms: TermLibrary
    theta_: Array
    sse: float
    n: int
    n_eff: float
    residual_: Array
    nrmse: float
    prob: Problem | None = field(default=None, repr=False)
    rec: Any = field(default=None, repr=False)

    @property
    def params_(self) -> dict[str, float]:
        return {k: float(v) for k, v in zip(self.terms.keys, self.theta_)}

    @property
    def x0_(self) -> tuple[float, float]:
        nc = self.terms.n_params
        return float(self.theta_[nc]), float(self.theta_[nc + 1])

    @property
    def t_s(self) -> Array:
        """Sample instants of the record, s (100 Hz from 0 for a model bound to none)."""
        if self.rec is not None:
            return np.asarray(self.rec.t, dtype=float)
        return np.arange(self.n, dtype=np.float64) * 0.01

    @property
    def k(self) -> int:
        """Coefficients + 2 initial states."""
        return self.terms.n_params + 2

    @property
    def bic_eff(self) -> float:
        return stats.bic(self.sse * self.n_eff / self.n, self.n_eff, self.k)

    def predict(self, trial: Any = None) -> Array:
        """Free run on the fitted record's grid (rad)."""
        if self.prob is None:
            if self.rec is None:
                raise ValueError('FittedModel has no record bound (after a process hop)')
            r = self.rec
            self.prob = Problem(self.terms, r.t, r.y, dict(r.aux), r.substeps, r.scales)
        return self.prob.simulate(self.theta_)[0]

    def equation(self) -> str:
        parts = []
        p = self.params_
        for t in self.terms:
            vals = ', '.join(f'{k}={p[k]:.4g}' for k in t.keys)
            parts.append(f'{t.name}({vals})' if vals else t.name)
        return 'phi_ddot = ' + ' + '.join(parts)

    def to_dict(self) -> dict[str, Any]:
        return {'terms': list(self.terms.names), 'spec': self.terms.spec(),
                'params': self.params_,
                'x0': list(self.x0_), 'metrics': {'nrmse': self.nrmse,
                                                  'bic': stats.bic(self.sse, self.n, self.k),
                                                  'aic': stats.aic(self.sse, self.n, self.k),
                                                  'rmse_deg': math.degrees(
                                                      math.sqrt(self.sse / self.n)),
                                                  'bic_eff': self.bic_eff,
                                                  'n_eff': self.n_eff, 'n': self.n,
                                                  'k': self.k}}


def _finish(lib: TermLibrary, prob: Problem, theta: Array) -> FittedModel:
    y, _ = prob.simulate(theta)
    r = y - prob.phi
    if not np.all(np.isfinite(r)):
        r = np.where(np.isfinite(r), r, 1e3)
    sse = float(r @ r)
    return FittedModel(terms=lib, theta_=np.asarray(theta, dtype=float), sse=sse, n=prob.n,
                       n_eff=stats.effective_sample_size(r), residual_=r,
                       nrmse=stats.nrmse(prob.phi, y) if np.all(np.isfinite(y)) else math.inf,
                       prob=prob)


# ------------------------------------------------------------------------------------
# equation-error starts (global over the non-linear coefficients)
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Record:
    t: Array
    y: Array
    aux: Mapping[str, Array]
    xs: Array
    vs: Array
    acc: Array
    substeps: int
    scales: Any
    lin: _Linearised | None = None
    #: standard error of the rest level the loader removed, rad
    #: (``Trial.meta['offset_se_rad']``; 0: not known)
    rest_se: float = 0.0
    #: the ring-down fits of the coupling channels that replaced them (auxfit.channel_fits)
    aux_fits: Mapping[str, SinusoidFit] = dataclasses.field(default_factory=dict)


@dataclass(frozen=True)
class _Linearised:
    """The baseline linearised at its optimum, for global scans of added terms.

    An added term's contribution ``c * g(phi, phi_dot, t)`` changes the free run by about
    ``c * G[g]`` (first order), with ``G`` the baseline's linear part ``1/(s^2 + 2N s + k)``
    (exact ZOH discretisation) and ``g`` evaluated along the baseline's own free run. With
    the baseline's Jacobian ``J0`` projected out (its coefficients and initial state may
    re-adjust), a linear least-squares fit of the residual gives each grid point's cost
    drop: one Gauss-Newton step from the warm start, for every grid point at once.
    """

    x: Array          # baseline free run, rad
    v: Array          # its rate, rad/s
    r0: Array         # measured - baseline, rad
    q0: Array         # orthonormal basis of the baseline Jacobian's columns (n, k0)
    num: Array
    den: Array
    r0_fac: Array | None = None   # R of the Jacobian's QR (k0, k0): J0 = q0 @ r0_fac

    def project(self, u: Array) -> Array:
        return u - self.q0 @ (self.q0.T @ u)

    def response(self, g: Array) -> Array:
        """``G[g]``: output of the baseline's linear part driven by ``g`` from rest."""
        return np.asarray(lfilter(self.num, self.den, g, axis=0), dtype=float)

    def gain(self, cols: Array) -> tuple[float, Array]:
        """SSE drop and coefficients of the projected linear fit of ``r0`` on ``G[cols]``."""
        u = self.project(self.response(cols))
        rp = self.project(self.r0)
        c, *_ = np.linalg.lstsq(u, rp, rcond=None)
        res = rp - u @ c
        return float(rp @ rp - res @ res), np.asarray(c, dtype=float)

    def base_step(self, cols: Array, c: Array) -> Array | None:
        """Gauss-Newton step of the baseline's own coefficients and initial state that goes
        with the added term's coefficients ``c`` (fitted by :meth:`gain`).

        The joint linear problem ``min |r0 - J0 d - G[cols] c|`` has, for the projected
        ``c``, ``d = R^-1 Q0^T (r0 - G[cols] c)``: where an added term moves the stiffness
        and damping (a memory kernel does), a start that keeps the baseline's ones is far
        from the optimum and would be ranked low by its free-run cost.
        """
        if self.r0_fac is None:
            return None
        rhs = self.q0.T @ (self.r0 - self.response(cols) @ c)
        d, *_ = np.linalg.lstsq(self.r0_fac, rhs, rcond=None)
        return np.asarray(d, dtype=float)


def _linearise(lib: TermLibrary, prob: Problem, theta: Array) -> _Linearised | None:
    """:class:`_Linearised` of a fitted baseline (None when it has no linear part)."""
    from scipy.signal import cont2discrete
    p = {k: float(v) for k, v in zip(lib.keys, theta)}
    if 'k/Ix' not in p or 'N/Ix' not in p:
        return None
    y, v = prob.simulate(theta)
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(v))):
        return None
    try:
        jac = prob.jacobian_tangent(theta) if prob.tangent_available() else \
            prob.jacobian_batch(theta)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError):
        return None
    q0, r_fac = np.linalg.qr(jac)
    dt = float(np.median(np.diff(prob.t_s)))
    a = np.array([[0.0, 1.0], [-p['k/Ix'], -2.0 * p['N/Ix']]])   # Eq. (9), linear part
    b = np.array([[0.0], [1.0]])
    c = np.array([[1.0, 0.0]])
    ad, bd, cd, dd, _ = cont2discrete((a, b, c, np.zeros((1, 1))), dt, method='zoh')
    from scipy.signal import ss2tf
    num, den = ss2tf(ad, bd, cd, dd)
    return _Linearised(x=np.asarray(y, dtype=float), v=np.asarray(v, dtype=float),
                       r0=prob.phi - y, q0=q0, r0_fac=np.asarray(r_fac, dtype=float),
                       num=np.asarray(num[0], dtype=float),
                       den=np.asarray(den, dtype=float))


def _scan_starts(term: Term, sl: slice, rec: _Record, theta: Array, prob: Problem,
                 keep: int = 4) -> list[Array]:
    """Starts for a term with non-linear coefficients from a linearised global scan."""
    lin = rec.lin
    if lin is None:
        return []
    t, x, v = rec.t, lin.x, lin.v
    lo, hi = prob.search_lower[sl], prob.search_upper[sl]
    w = float(rec.scales.omega_rps)
    found: list[tuple[float, list[float]]] = []
    if isinstance(term, WaveExcitation):
        for sg in (0.0, 0.05, 0.12, 0.25):
            if sg > hi[3]:
                continue
            env = np.exp(-sg * t)
            for om in np.linspace(max(lo[1], 0.05), hi[1], 110):
                cols = np.column_stack([env * np.cos(om * t), env * np.sin(om * t)])
                gain, c = lin.gain(cols)
                amp = math.hypot(c[0], c[1])
                psi = math.atan2(-c[1], c[0])  # A cos(wt+psi) = A cos psi cos - A sin psi sin
                found.append((gain, [amp, float(om), psi, sg]))
    elif isinstance(term, DelayedMemory):
        # the delay sets the phase of the returning wave: steps of 1/12 period (0.5 rad);
        # only a returning wave of the physical sign (a_r > 0) is a start
        n_d = max(int(round((hi[3] - lo[3]) * w / (2.0 * math.pi) * 12.0)) + 1, 2)
        for tau in np.geomspace(max(lo[1], 1e-3), hi[1], 6):
            for om in np.linspace(0.0, 2.0 * w, 11):
                z0 = _memory_state(t, v, float(tau), float(om))
                for dl in np.linspace(lo[3], hi[3], n_d):
                    z1 = read_delayed(t, z0, dl)
                    gain, c = lin.gain(-z1[:, None])
                    if c[0] > 0.0:
                        found.append((gain, [float(c[0]), float(tau), float(om), float(dl)]))
    elif isinstance(term, RadiationMemory):
        for tau in np.geomspace(max(lo[1], 1e-3), hi[1], 8):
            for om in np.linspace(0.0, 2.0 * w, 15):
                z1 = _memory_state(t, v, float(tau), float(om))
                gain, c = lin.gain(-z1[:, None])
                found.append((gain, [float(c[0]), float(tau), float(om)]))
    elif isinstance(term, RestoringBreakpoint):
        for pb in np.linspace(lo[1], hi[1], 30):
            g = -np.copysign(np.maximum(np.abs(x) - pb, 0.0), x)
            gain, c = lin.gain(g[:, None])
            found.append((gain, [float(c[0]), float(pb)]))
    else:
        return []
    found.sort(key=lambda f: -f[0])
    out = []
    nc = prob.lib.n_params
    for _, vals in found[:keep]:
        th = np.array(theta, dtype=float)
        th[sl] = vals
        out.append(np.clip(th, prob.lower, prob.upper))
        cols_c = None
        if isinstance(term, RadiationMemory):
            # the same start with the stiffness, damping and initial state moved with it
            # (one joint Gauss-Newton step): a memory kernel shifts them by a lot
            z1 = _memory_state(t, v, *_memory_args(term, vals))
            cols_c = (-z1[:, None], np.array([vals[0]]))
        elif isinstance(term, WaveExcitation):
            # likewise for a forcing near the roll frequency, which acts as a damping that
            # changes along the record: the baseline's damping must move with it
            amp, om, psi, sg = vals
            env = np.exp(-sg * t)
            cols_c = (np.column_stack([env * np.cos(om * t), env * np.sin(om * t)]),
                      np.array([amp * math.cos(psi), -amp * math.sin(psi)]))
        if cols_c is not None:
            d = lin.base_step(*cols_c)
            if d is not None and d.size >= 2 and np.all(np.isfinite(d)):
                nb = d.size - 2
                th2 = np.array(th)
                th2[:nb] += d[:nb]
                th2[nc:nc + 2] += d[nb:]
                out.append(np.clip(th2, prob.lower, prob.upper))
    return out


def _gn_start(term: Term, sl: slice, rec: _Record, theta: Array, prob: Problem
              ) -> Array | None:
    """Start for an added term whose coefficients are linear: one Gauss-Newton step.

    The term's regressor along the baseline's free run, passed through the baseline's
    linear part (or added to the output for an output offset), fitted to the residual with
    the baseline's own directions projected out.
    """
    lin = rec.lin
    if lin is None or term.n_states:
        return None
    idx = [i for i, p in enumerate(term.params) if p.linear]
    if not idx:
        return None
    coef = list(theta[sl])
    cols = []
    if term.role == 'output':
        if len(term.params) != 1:
            return None
        u = np.ones((rec.t.size, 1))
        up = lin.project(u)
        rp = lin.project(lin.r0)
        c, *_ = np.linalg.lstsq(up, rp, rcond=None)
        th = np.array(theta, dtype=float)
        th[sl.start] = float(c[0])
        return np.clip(th, prob.lower, prob.upper)
    base = [0.0 if i in idx else v for i, v in enumerate(coef)]
    try:
        rest = np.asarray(term.accel(lin.x, lin.v, rec.t, base, rec.aux, [])) * \
            np.ones_like(lin.x)
        for i in idx:
            unit = list(base)
            unit[i] = 1.0
            cols.append(np.asarray(term.accel(lin.x, lin.v, rec.t, unit, rec.aux, []))
                        * np.ones_like(lin.x) - rest)
    except (KeyError, TypeError, ValueError, NotImplementedError) as err:
        _log.debug('GN start of %s failed: %s', term.name, err)
        return None
    _, c = lin.gain(np.column_stack(cols))
    th = np.array(theta, dtype=float)
    for j, i in enumerate(idx):
        th[sl.start + i] = float(c[j])
    return np.clip(th, prob.lower, prob.upper)


def _memory_state(t: Array, v: Array, tau: float, omega: float,
                  delay: float = 0.0) -> Array:
    """Re z of ``z' = (-1/tau + i omega) z + v``, z(0) = 0, along a sampled rate (exact ZOH),
    read ``delay`` s earlier (0 before the first sample: :class:`DelayedMemory`)."""
    dt = float(np.median(np.diff(t)))
    lam = complex(-1.0 / tau, omega)
    e = complex(np.exp(lam * dt))
    g = (e - 1.0) / lam
    z = np.real(lfilter([0.0, g], [1.0, -e], v.astype(complex)))
    if delay > 0.0:
        z = read_delayed(t, z, delay)
    return z


def _memory_args(term: Term, coef: Sequence[float]) -> tuple[float, float, float]:
    """(tau_r, omega_r, delay) of a memory term's coefficients."""
    delay = float(coef[3]) if isinstance(term, DelayedMemory) else 0.0
    return float(coef[1]), float(coef[2]), delay


def _delay_scan_starts(sl: slice, lib: TermLibrary, rec: _Record, theta: Array,
                       prob: Problem, keep: int = 4) -> list[Array]:
    """Starts of a delayed memory from an equation-error scan over (tau_r, omega_r, tau_d).

    Along the smoothed measured roll, the acceleration is regressed on roll, rate and the
    delayed memory state (the baseline's other terms are left out of the scan; each kept
    start is then completed by equation error over every linear coefficient). The scan does
    not lean on the baseline's free run, which a returning wave strong enough to matter
    moves far from the truth (a first-order step from it then points at the wrong delay).
    """
    lo, hi = prob.search_lower[sl], prob.search_upper[sl]
    w = float(rec.scales.omega_rps)
    t, x, v, acc = rec.t, rec.xs, rec.vs, rec.acc
    m = max(1, int(0.02 * x.size))
    cut = slice(m, x.size - m)
    base = np.column_stack([x, v])[cut]
    pinv = np.linalg.pinv(base)
    y = acc[cut] - base @ (pinv @ acc[cut])          # roll and rate projected out
    yy = float(y @ y)
    delays = np.linspace(lo[3], hi[3], max(int(round((hi[3] - lo[3]) * w / (2.0 * math.pi)
                                                     * 24.0)) + 1, 2))
    found: list[tuple[float, list[float]]] = []
    for tau in np.geomspace(max(lo[1], 1e-3), hi[1], 8):
        for om in np.linspace(0.0, 2.0 * w, 15):
            z0 = _memory_state(t, v, float(tau), float(om))
            zs = np.column_stack([read_delayed(t, z0, dl) for dl in delays])[cut]
            zp = zs - base @ (pinv @ zs)
            zz = np.einsum('ij,ij->j', zp, zp)
            zy = zp.T @ y
            ok = zz > 0.0
            coef = np.where(ok, -zy / np.where(ok, zz, 1.0), 0.0)  # contribution -a z
            sse = yy - np.where(ok, zy * zy / np.where(ok, zz, 1.0), 0.0)
            for j in np.flatnonzero(coef > 0.0):
                found.append((float(sse[j]), [float(coef[j]), float(tau), float(om),
                                              float(delays[j])]))
    found.sort(key=lambda f: f[0])
    out = []
    for _, vals in found[:keep]:
        th = np.array(theta, dtype=float)
        th[sl] = vals
        out.append(_ee_theta(lib, rec, np.clip(th, prob.lower, prob.upper), prob))
    return out


def _ee_theta(lib: TermLibrary, rec: _Record, theta: Array, prob: Problem) -> Array:
    """Bounded equation-error LS of every linear coefficient, the others kept at ``theta``."""
    return _ee_fit(lib, rec, theta, prob)[0]


def _ee_fit(lib: TermLibrary, rec: _Record, theta: Array, prob: Problem
            ) -> tuple[Array, float]:
    """:func:`_ee_theta` and the equation-error sum of squares of the solution."""
    th = np.array(theta, dtype=float)
    cols: list[Array] = []
    idx: list[int] = []
    fixed = np.zeros_like(rec.xs)
    x, v, t = rec.xs, rec.vs, rec.t
    for term, sl in zip(lib.terms, lib.slices()):
        coef = list(th[sl])
        if term.role == 'output':
            continue
        if isinstance(term, RadiationMemory):
            z1 = _memory_state(t, v, *_memory_args(term, coef))
            cols.append(-z1)
            idx.append(sl.start)
            continue
        if term.n_states:
            st = [np.zeros_like(x)] * term.n_states
            fixed = fixed + np.asarray(term.accel(x, v, t, coef, rec.aux, st)) * np.ones_like(x)
            continue
        lin = [i for i, p in enumerate(term.params) if p.linear]
        base = [0.0 if i in lin else c for i, c in enumerate(coef)]
        rest = np.asarray(term.accel(x, v, t, base, rec.aux, [])) * np.ones_like(x)
        fixed = fixed + rest
        for i in lin:
            unit = list(base)
            unit[i] = 1.0
            g = np.asarray(term.accel(x, v, t, unit, rec.aux, [])) - rest
            cols.append(g * np.ones_like(x))
            idx.append(sl.start + i)
    m = max(1, int(0.02 * x.size))
    sel = slice(m, x.size - m)
    rhs = (rec.acc - fixed)[sel]
    sse = float(rhs @ rhs)
    if cols:
        a = np.column_stack(cols)
        scale = np.maximum(np.sqrt(np.sum(a * a, axis=0)), 1e-300)
        lo = prob.lower[idx] * scale
        hi = prob.upper[idx] * scale
        try:
            res = lsq_linear(a[sel] / scale, rhs, bounds=(lo, hi), method='bvls')
            th[idx] = res.x / scale
            sse = 2.0 * float(res.cost)
        except (ValueError, np.linalg.LinAlgError) as err:
            _log.debug('equation error failed: %s', err)
    return np.clip(th, prob.lower, prob.upper), sse


def _wave_starts(term_sl: slice, rec: _Record, theta: Array, prob: Problem,
                 base_resid_moment: Array) -> list[Array]:
    """(A, omega, psi, sigma) starts from a frequency/decay scan of the residual moment."""
    lo, hi = prob.search_lower[term_sl], prob.search_upper[term_sl]
    omegas = np.linspace(max(lo[1], 0.05), hi[1], 90)
    sigmas = np.array([0.0, 0.1, 0.3]) * max(hi[3], 1e-6) / 0.5 * 0.5
    t = rec.t
    best: list[tuple[float, float, float, float, float]] = []
    m = base_resid_moment
    mm = float(m @ m)
    base_cols = np.column_stack([rec.xs, rec.vs])
    for s in sigmas:
        env = np.exp(-s * t)
        for w in omegas:
            c, sn = env * np.cos(w * t), env * np.sin(w * t)
            a = np.column_stack([base_cols, c, sn])
            sol, *_ = np.linalg.lstsq(a, m, rcond=None)
            r = m - a @ sol
            gain = mm - float(r @ r)
            amp = math.hypot(sol[2], sol[3])
            psi = math.atan2(-sol[3], sol[2])   # A cos(wt + psi) = A cos psi c - A sin psi s
            best.append((gain, float(w), float(s), amp, psi))
    best.sort(key=lambda b: -b[0])
    out = []
    for _, w, s, amp, psi in best[:6]:
        th = np.array(theta, dtype=float)
        th[term_sl.start:term_sl.stop] = [amp, w, psi, s]
        out.append(np.clip(th, prob.lower, prob.upper))
    return out


def _grid_starts(term: Term, sl: slice, rec: _Record, theta: Array, prob: Problem
                 ) -> list[Array]:
    """Starts over a grid of the non-linear coefficients (breakpoint, memory)."""
    lo, hi = prob.search_lower[sl], prob.search_upper[sl]
    grids: list[list[float]] = []
    for i, p in enumerate(term.params):
        if p.linear:
            grids.append([float(theta[sl.start + i])])
        elif isinstance(term, RestoringBreakpoint):
            grids.append(list(np.linspace(lo[i], hi[i], 12)))
        else:
            if lo[i] > 0 and hi[i] / lo[i] > 4:
                grids.append(list(np.geomspace(lo[i], hi[i], 6)))
            else:
                grids.append(list(np.linspace(lo[i], hi[i], 6)))
    pts = np.array(np.meshgrid(*grids, indexing='ij')).reshape(len(grids), -1).T
    out = []
    for row in pts:
        th = np.array(theta, dtype=float)
        th[sl] = row
        out.append(th)
    return out


def fit_added(lib: TermLibrary, rec: _Record, warm: Mapping[str, float],
              warm_x0: tuple[float, float], cfg: DiagnoseConfig,
              base_moment: Array | None = None, nfev: int | None = None,
              theta0: Array | None = None) -> FittedModel:
    """Refit ``lib`` (a warm model plus added terms) by multi-start output error.

    Starts: the warm optimum with the added terms at their null value; the equation-error
    solution; for terms with non-linear coefficients, a grid (breakpoint angle, memory time
    constants) or a frequency/decay scan (wave excitation), each completed by equation
    error. All starts are ranked by one batched free-run cost; the best ``cfg.refine`` are
    refined by output error; the lowest cost wins (never worse than the warm start).
    """
    prob = Problem(lib, rec.t, rec.y, dict(rec.aux), rec.substeps, rec.scales)
    if theta0 is not None:      # polish a previous fit
        r = output_error(prob, np.asarray(theta0, dtype=float),
                         FastConfig(max_nfev=nfev or cfg.max_nfev, tol=1e-10))
        return _finish(lib, prob, r.theta)
    th_w = prob.start()
    for i, (p, key) in enumerate(zip(lib.param_defs, lib.keys)):
        if key in warm:
            th_w[i] = warm[key]
        elif p.null is not None:
            th_w[i] = p.null
    nc = lib.n_params
    th_w[nc], th_w[nc + 1] = warm_x0
    th_w = np.clip(th_w, prob.lower, prob.upper)
    starts = [th_w]
    ee = _ee_theta(lib, rec, th_w, prob)
    ee[nc], ee[nc + 1] = warm_x0
    starts.append(ee)
    multimodal = False
    must: list[int] = []        # starts refined whatever their free-run cost
    for term, sl in zip(lib.terms, lib.slices()):
        if all(k in warm for k in term.keys):
            continue
        if all(p.linear for p in term.params):
            gn = _gn_start(term, sl, rec, th_w, prob)
            if gn is not None:
                starts.append(gn)
            continue
        multimodal = True
        scanned = _scan_starts(term, sl, rec, th_w, prob)
        if isinstance(term, DelayedMemory):
            ee_scan = _delay_scan_starts(sl, lib, rec, th_w, prob)
            if ee_scan:
                must.append(len(starts) + len(scanned))
            scanned += ee_scan
        starts += scanned
        if scanned:
            continue
        if isinstance(term, WaveExcitation):
            m = base_moment if base_moment is not None else rec.acc
            for th in _wave_starts(sl, rec, th_w, prob, m):
                starts.append(_ee_theta(lib, rec, th, prob))
        else:
            grid = []
            for th in _grid_starts(term, sl, rec, th_w, prob):
                e2, sse = _ee_fit(lib, rec, th, prob)
                e2[nc], e2[nc + 1] = warm_x0
                grid.append((sse, e2))
            grid.sort(key=lambda g: g[0])
            keep = 3 if lib.n_states else 8
            starts += [g[1] for g in grid[:keep]]
    pts = np.array(starts)
    costs = prob.cost_batch(pts)
    order = [int(i) for i in np.argsort(costs) if np.isfinite(costs[i])]
    n_ref = cfg.refine if multimodal else 1
    if lib.n_states:
        n_ref = 1       # finite-difference Jacobians: refine the best scanned start only
    # the returning wave's phase is multimodal in the delay: the equation-error scan's best
    # start is refined too (its free run from the smoothed record often ranks low at first)
    order = order[:n_ref] + [i for i in must if i not in order[:n_ref] and
                             np.isfinite(costs[i])]
    if nfev is None:
        nfev = cfg.max_nfev if multimodal else max(10, cfg.max_nfev // 3)
        # memory terms: a 7-parameter refinement from a first-order scan start needs the
        # full budget (with fewer evaluations it stops short of the optimum, and the
        # observationally equivalent wave excitation then wins on the better fit)
    fcfg = FastConfig(max_nfev=nfev, tol=1e-8)
    best_th, best_c = th_w, float(costs[0]) if np.isfinite(costs[0]) else prob.cost(th_w)
    for i in order:
        try:
            r = output_error(prob, pts[i], fcfg)
        except (ValueError, FloatingPointError, np.linalg.LinAlgError) as err:
            _log.debug('refinement from start %d failed: %s', i, err)
            continue
        if r.cost < best_c:
            best_th, best_c = r.theta, r.cost
    return _finish(lib, prob, best_th)


# ------------------------------------------------------------------------------------
# candidates and diagnosis
# ------------------------------------------------------------------------------------
@dataclass
class Candidate:
    """One effect tried on top of the baseline."""

    effect: str
    spec: str
    meaning: str
    model: FittedModel
    delta_bic: float
    nrmse: float
    error_fall: float
    p_value: float
    significant: bool
    misfit_gone: bool
    error_over_noise: float
    ljung_box_p: float
    added_params: dict[str, float]
    delta_bic_own: float
    n_eff_rank: float
    #: why it ranks where it does against the ΔBIC order ('' = it does not; see
    #: :func:`prefer_measured`)
    note: str = ''
    #: spec of the candidate whose fit realises this one without its regressor's noise
    #: (a wave excitation at the coupled channel's own mode), '' = none
    twin: str = ''

    def to_dict(self) -> dict[str, Any]:
        return fl._clean({
            'effect': self.effect, 'spec': self.spec, 'meaning': self.meaning,
            'delta_bic': self.delta_bic, 'nrmse': self.nrmse, 'error_fall': self.error_fall,
            'p_value': self.p_value, 'significant': self.significant,
            'misfit_gone': self.misfit_gone, 'error_over_noise': self.error_over_noise,
            'ljung_box_p': self.ljung_box_p, 'params': self.model.params_,
            'added_params': self.added_params, 'n_eff': self.model.n_eff,
            'delta_bic_own': self.delta_bic_own, 'n_eff_rank': self.n_eff_rank,
            'implausible': implausible(self), 'note': self.note, 'twin': self.twin})


@dataclass(frozen=True)
class Rival:
    """How well the record separates the named effect from its nearest rival.

    ``separation_sigma`` = ||x_best - x_rival|| / sigma over the record (the two fitted
    free runs, sigma the noise floor; samples closer than the noise's correlation time
    counted once); ``confusion`` = :func:`amphib_rollid.stats.confusion_probability` of
    it: how often an ideal test that knew both curves exactly would take one for the
    other on records like this one; ``noise_needed_rad`` = the sensor noise at which the
    same two curves would be confused in :data:`RIVAL_CONFUSION` of records.
    """

    spec: str
    separation_sigma: float
    confusion: float
    noise_needed_rad: float

    def to_dict(self) -> dict[str, Any]:
        return {'effect': self.spec, 'separation_sigma': self.separation_sigma,
                'confusion_probability': self.confusion,
                'noise_needed_deg': math.degrees(self.noise_needed_rad)}


def free_run_difference(a: FittedModel, b: FittedModel) -> Array:
    """x_a - x_b (rad) of two models fitted to the same record, from their residuals."""
    ra, rb = np.asarray(a.residual_, dtype=float), np.asarray(b.residual_, dtype=float)
    if ra.shape != rb.shape:
        raise ValueError(f'free runs of different records ({ra.size} and {rb.size} samples)')
    return ra - rb


def tied(best: Candidate, others: Sequence[Candidate], rival: Rival | None
         ) -> list[Candidate]:
    """The candidates within :data:`TIE_DBIC` of the best, but the rival that
    :func:`rival_words` already names (a tie is said once)."""
    said = rival.spec if rival_words(rival) and rival is not None else None
    return [c for c in others if c.delta_bic <= best.delta_bic + TIE_DBIC and c.spec != said]


def separation(a: FittedModel, b: FittedModel, sigma: float,
               noise_corr_s: float = 0.0) -> float:
    """||x_a - x_b|| / sigma of two fitted models' free runs over the record.

    Both are fitted to the same record, so the difference of their free runs is that of
    their residuals (free run - measured): no simulation. With a noise correlated over
    ``noise_corr_s`` the samples within one :func:`amphib_rollid.failures.noise_step`
    carry one noise value: the sum of squares is divided by the step.
    """
    if not sigma > 0.0:
        return math.inf
    diff = free_run_difference(a, b)
    step = fl.noise_step(a.t_s, noise_corr_s)
    return float(math.sqrt(float(np.sum(diff * diff)) / step) / sigma)


def nearest_rival(best: Candidate, others: Sequence[Candidate], sigma: float,
                  noise_corr_s: float = 0.0) -> Rival | None:
    """The named effect's nearest rival: of the other significant, physically plausible
    candidates with no more added parameters (a rival with more is penalised by BIC for
    its freedom, not confused by its shape), the one whose free run is nearest the best's.
    None when there is none."""
    best_d, best_spec = math.inf, ''
    for c in others:
        if (c is best or not c.significant or implausible(c) is not None
                or len(c.added_params) > len(best.added_params)):
            continue
        d = separation(best.model, c.model, sigma, noise_corr_s)
        if d < best_d:
            best_d, best_spec = d, c.spec
    if not math.isfinite(best_d):
        return None
    need = sigma * best_d / stats.separation_for(RIVAL_CONFUSION)
    return Rival(spec=best_spec, separation_sigma=best_d,
                 confusion=stats.confusion_probability(best_d), noise_needed_rad=need)


def rival_words(rival: Rival | None) -> str:
    """The verdict's clause for a rival too close to tell apart ('' when none is)."""
    if rival is None or rival.confusion <= RIVAL_CONFUSION:
        return ''
    return (f'with {rival.spec} instead the free run differs from this one by only '
            f'{rival.separation_sigma:.1f} noise sigma over the whole record: even an ideal '
            f'test that knew both curves exactly would take one for the other in '
            f'{100 * rival.confusion:.0f} % of such records (to tell them apart in '
            f'{100 * (1 - RIVAL_CONFUSION):.0f} %: a sensor noise of at most '
            f'{math.degrees(rival.noise_needed_rad):.2g} deg, or a larger initial heel, '
            f'where the shapes differ more)')


@dataclass
class Diagnosis:
    """Result of :func:`diagnose` (``to_dict()`` is the JSON of issue 6)."""

    trial_name: str
    baseline: FittedModel
    failures: fl.Failures
    candidates: list[Candidate]
    missing_effect: str | None
    unexplained: bool
    summary: str
    noise_sigma_rad: float
    final_failures: fl.Failures | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    rival: Rival | None = None

    @property
    def best(self) -> Candidate | None:
        """The named missing effect's candidate (None when nothing is named)."""
        for c in self.candidates:
            if c.spec == self.missing_effect or c.effect == self.missing_effect:
                return c
        return None

    def to_dict(self) -> dict[str, Any]:
        b = self.baseline.to_dict()
        b['metrics']['noise_sigma_deg'] = math.degrees(self.noise_sigma_rad)
        out = {
            'trial': self.trial_name,
            'baseline': b,
            'failures': self.failures.to_dict(),
            'candidates': [c.to_dict() for c in self.candidates],
            'verdict': {'missing_effect': self.missing_effect,
                        'unexplained': self.unexplained, 'summary': self.summary,
                        'rival': None if self.rival is None else self.rival.to_dict()},
            'timings_s': self.timings_s,
        }
        if self.final_failures is not None:
            out['after'] = self.final_failures.to_dict()
        return fl._clean(out)


def candidate_specs(library: Sequence[str], baseline: TermLibrary,
                    aux: Mapping[str, Array]) -> list[str]:
    """Expand the library into term specs not already in the baseline."""
    out: list[str] = []
    for name in library:
        if name == 'coupling':
            for ch in COUPLING_CHANNELS:
                a = aux.get(ch)
                if a is not None and float(np.ptp(a)) > 0.0 and not any(
                        isinstance(t, Coupling) and t.channel == ch for t in baseline):
                    out.append(f'coupling[{ch}]')
            continue
        if name.startswith('coupling['):
            out.append(name)
            continue
        if name in baseline.names:
            continue
        try:
            add = [t for t in terms_from_spec(name) if t.name not in baseline.names]
        except IdentificationError:
            out.append(name)        # a user spec: its errors are reported by the fit
            continue
        if not add:
            continue                # a user spec whose term the model already has
        shared = sorted(set(k for t in add for k in t.keys) & set(baseline.keys))
        mine = [t.name for t in add if is_user_term(t)]
        if shared and mine:
            raise IdentificationError(f'effect {mine[-1]} ({name}): its coefficient '
                                      f'{", ".join(shared)} is already in the model '
                                      f'{baseline.spec()} (give it a key of its own)')
        if shared:
            # an alternative form of a term already there (radiation_memory beside a
            # delayed_memory share a_r, tau_r, omega_r): not a further effect
            _log.info('candidate %s skipped: its coefficients are already in the model', name)
            continue
        out.append(name)
    return out


def _effect_of(term: Term) -> str:
    return term.name


def _record(trial: Any, base: RollDecayModel, clean_aux: bool = True) -> _Record:
    t = np.asarray(trial.t_s, dtype=float)
    y = np.asarray(trial.phi, dtype=float)
    prob = base.problem_
    xs, vs, acc = derivatives(t, y, prob.scales.omega_rps)
    aux = {k: np.asarray(v, dtype=float) for k, v in
           dict(getattr(trial, 'aux', {}) or {}).items()}
    fits: dict[str, SinusoidFit] = {}
    if clean_aux:
        # errors in variables: a coupling regressor is the channel's fitted free ring-down,
        # not the noisy measurement (see amphib_rollid.auxfit)
        fits = channel_fits(t, aux, COUPLING_CHANNELS)
        aux = clean_channels(t, aux, COUPLING_CHANNELS, fits)
    try:
        rest_se = float((getattr(trial, 'meta', None) or {}).get('offset_se_rad', 0.0))
    except (TypeError, ValueError):
        rest_se = 0.0
    return _Record(t=t, y=y, aux=aux,
                   xs=xs, vs=vs, acc=acc, substeps=prob.substeps, scales=prob.scales,
                   lin=_linearise(base.terms, prob, np.asarray(base.theta_, dtype=float)),
                   rest_se=rest_se if math.isfinite(rest_se) and rest_se > 0.0 else 0.0,
                   aux_fits=fits)


def _worker(args: tuple[Any, ...]) -> tuple[str, Any]:
    spec, lib, rec, warm, x0, cfg, moment, theta0 = args
    try:
        fm = fit_added(lib, rec, warm, x0, cfg, moment, theta0=theta0,
                       nfev=cfg.max_nfev if theta0 is not None else None)
    except (ValueError, FloatingPointError, np.linalg.LinAlgError) as err:
        return spec, f'{type(err).__name__}: {err}'
    fm.prob = None          # compiled loops do not pickle
    return spec, fm


def _score(spec: str, term: Term, fm: FittedModel, ref: FittedModel, sigma: float,
           m: int, cfg: DiagnoseConfig, user_base: FittedModel | None = None,
           n_rank: float | None = None) -> Candidate:
    """Score ``fm`` (= ``ref`` + ``term``) against ``ref``; error fall vs ``user_base``.

    ``n_rank``: the common effective sample size of the ``delta_bic`` that ranks the
    candidates (default: ``fm``'s own ``n_eff``).
    """
    n_eff = fm.n_eff
    k0, k1 = ref.k, fm.k
    p, dbic, f_stat = 1.0, 0.0, 0.0
    if n_eff > k1 + 2 and k1 > k0:
        nt = stats.nested_test(ref.sse, k0, fm.sse, k1, n_eff)
        p, dbic, f_stat = nt.f_p, nt.delta_bic, nt.f_stat
    elif n_eff > k1 + 2 and k1 == k0:
        # an effect without coefficients (a known moment): no test (p stays 1, never
        # significant), but its BIC tells whether the record prefers it
        dbic = stats.bic(fm.sse, n_eff, k1) - stats.bic(ref.sse, n_eff, k0)
    n_nonlin = sum(1 for q in term.params if not q.linear)
    if n_nonlin and p < 1.0:
        # Global search over the non-linear coefficients (Davies' problem): Bonferroni over
        # the independent cells of the searched box, about (band x record length / 2 pi)
        # frequencies, or 10 breakpoint angles.
        dur = float(fm.rec.t[-1] - fm.rec.t[0]) if fm.rec is not None else 20.0
        w = float(fm.rec.scales.omega_rps) if fm.rec is not None else 1.0
        cells = 10.0 if isinstance(term, RestoringBreakpoint) else \
            max(2.7 * w * dur / (2.0 * math.pi), 1.0)
        p = min(1.0, p * cells)
    if isinstance(term, RollOffset) and term.kind == 'bias' and f_stat > 0.0:
        # The loader removed a rest level estimated from >= 1 s of record (at rest before
        # the push, a settled tail or symmetric extrema): an offset within that estimate's
        # error is the loader's, not a physical heel, so b is tested against both
        # variances: the loader's standard error of its rest level (``offset_se_rad``),
        # or where it does not know it (the extrema) that of a mean over 1 s.
        b = float(fm.params_[term.keys[0]])
        var_b = b * b / f_stat
        se = fm.rec.rest_se if fm.rec is not None else 0.0
        if se > 0.0:
            var_rest = se * se
        else:
            var_rest = sigma * sigma * float(np.median(np.diff(fm.t_s))) / 1.0
        f2 = b * b / (var_b + var_rest)
        p = float(_st.f.sf(f2, 1, max(n_eff - k1, 1.0)))
    ub = user_base or ref
    fall = 1.0 - fm.nrmse / ub.nrmse if ub.nrmse > 0 else 0.0
    rms = math.sqrt(fm.sse / fm.n)
    lb_p = whiteness_p(fm, cfg.noise_corr_s)
    eon = rms / sigma if sigma > 0 else math.inf
    gone = bool(eon <= cfg.explained_ratio or lb_p >= cfg.whiteness_p)
    sig = bool(p < cfg.alpha / max(m, 1) and dbic < 0.0)
    n_r = float(n_rank) if n_rank is not None else n_eff
    dbic_rank = dbic
    if n_r > k1 + 1 and k1 >= k0:
        dbic_rank = (stats.bic(fm.sse * n_r / fm.n, n_r, k1) -
                     stats.bic(ref.sse * n_r / ref.n, n_r, k0))
    added = {k: fm.params_[k] for k in term.keys}
    return Candidate(effect=_effect_of(term), spec=spec, meaning=term.meaning, model=fm,
                     delta_bic=float(dbic_rank), nrmse=fm.nrmse, error_fall=float(fall),
                     p_value=float(p), significant=sig, misfit_gone=gone,
                     error_over_noise=float(eon), ljung_box_p=float(lb_p),
                     added_params=added, delta_bic_own=float(dbic), n_eff_rank=n_r)


def _pool_ok(n_tasks: int, cfg: DiagnoseConfig) -> bool:
    return cfg.workers > 1 and n_tasks > 2 and (os.cpu_count() or 1) > 1 and \
        'fork' in multiprocessing.get_all_start_methods()


def run_candidates(specs: Sequence[str], base_lib: TermLibrary, rec: _Record,
                   warm: Mapping[str, float], x0: tuple[float, float], cfg: DiagnoseConfig,
                   moment: Array | None, polish: int = 2) -> dict[str, FittedModel | str]:
    """Fit every candidate spec on top of ``base_lib`` (in 1 or ``cfg.workers`` processes).

    Stage 1 fits every candidate with a short refinement; stage 2 polishes the ``polish``
    best (lowest cost) further from where they stopped, so that the ranking at the top
    rests on converged fits.
    """
    libs: dict[str, TermLibrary] = {}
    for spec in specs:
        add = terms_from_spec(spec)
        chans = [b.channel for b in base_lib if isinstance(b, Coupling)]
        extra = tuple(t for t in add.terms if (t.name not in base_lib.names) or
                      (isinstance(t, Coupling) and t.channel not in chans))
        libs[spec] = TermLibrary(base_lib.terms + extra)
    heavy = ('wave_excitation', 'delayed_memory', 'radiation_memory', 'restoring_breakpoint')
    tasks = [(spec, libs[spec], rec, dict(warm), x0, cfg, moment, None) for spec in specs]
    tasks.sort(key=lambda a: 0 if a[0] in heavy else 1)
    out = _run(tasks, cfg)
    ok = sorted((s for s in specs if isinstance(out[s], FittedModel)),
                key=lambda s: out[s].sse)          # type: ignore[union-attr]
    tasks2 = [(s, libs[s], rec, dict(warm), x0, cfg, moment,
               out[s].theta_) for s in ok[:polish]]  # type: ignore[union-attr]
    for s, res in _run(tasks2, cfg).items():
        prev = out[s]
        if isinstance(res, FittedModel) and isinstance(prev, FittedModel) and \
                res.sse < prev.sse:
            out[s] = res
    for res in out.values():
        if isinstance(res, FittedModel):
            res.rec = rec
    return out


def _picklable(tasks: list[tuple[Any, ...]]) -> bool:
    """User terms loaded from a file path are not importable by name in a worker."""
    import pickle
    try:
        for task in tasks:
            pickle.dumps(task[1])
    except (pickle.PicklingError, AttributeError, TypeError):
        return False
    return True


def _run(tasks: list[tuple[Any, ...]], cfg: DiagnoseConfig) -> dict[str, FittedModel | str]:
    out: dict[str, FittedModel | str] = {}
    if _pool_ok(len(tasks), cfg) and _picklable(tasks):
        ctx = multiprocessing.get_context('fork')
        with ProcessPoolExecutor(max_workers=cfg.workers, mp_context=ctx) as ex:
            for spec, res in ex.map(_worker, tasks):
                out[spec] = res
    else:
        for task in tasks:
            spec, res = _worker(task)
            out[spec] = res
    return out


def rank_candidates(rec: _Record, base_lib: TermLibrary, base: FittedModel, sigma: float,
                    cfg: DiagnoseConfig, library: Sequence[str],
                    moment: Array | None = None) -> list[Candidate]:
    """Fit and score every effect of ``library`` on top of the fitted ``base`` (best first).

    With ``cfg.nuisance_offset`` every candidate model also carries a roll offset (the
    loader's rest level is an estimate); the ``roll_offset`` candidate itself is that
    offset, tested against the rest level's own uncertainty.
    """
    specs = candidate_specs(library, base_lib, rec.aux)
    fit_lib, ref = base_lib, base
    has_off = any(isinstance(t, RollOffset) for t in base_lib)
    off_fit: FittedModel | None = None
    if cfg.nuisance_offset and not has_off:
        fit_lib = base_lib + RollOffset()
        off_fit = fit_added(fit_lib, rec, base.params_, base.x0_, cfg)
        off_fit.rec = rec
        if off_fit.sse <= base.sse:
            ref = off_fit
        lin = _linearise(fit_lib, off_fit.prob, off_fit.theta_) if off_fit.prob else None
        rec = dataclasses.replace(rec, lin=lin or rec.lin)
    others = [s for s in specs if not (off_fit is not None and s == 'roll_offset')]
    fits = run_candidates(others, fit_lib, rec, ref.params_, ref.x0_, cfg, moment)
    m = len(specs)
    fitted = [r for r in fits.values() if isinstance(r, FittedModel)]
    if off_fit is not None:
        fitted.append(off_fit)
    # one scale for all: the whitest residual's effective sample size
    n_rank = max((f.n_eff for f in fitted), default=None)
    cands: list[Candidate] = []
    if off_fit is not None and 'roll_offset' in specs:
        cands.append(_score('roll_offset', fit_lib.terms[-1], off_fit, base, sigma, m, cfg,
                            base, n_rank))
    for spec in others:
        res = fits[spec]
        if isinstance(res, str):
            mine = [t for t in terms_from_spec(spec) if is_user_term(t)]
            if mine:
                # the user asked for this effect by name: its failure is an answer, not a
                # candidate quietly left out of the ranking
                raise EffectError(f'effect {mine[-1].name} ({spec}): its fit failed: {res}')
            _log.info('candidate %s failed: %s', spec, res)
            continue
        term = res.terms.terms[-1]
        cands.append(_score(spec, term, res, ref, sigma, m, cfg, base, n_rank))
    # a fit whose parameters are not physical for its effect ranks after the physical ones
    cands.sort(key=lambda c: (not c.significant, implausible(c) is not None, c.delta_bic))
    return prefer_measured(cands, rec)


#: A forcing rings at a measured channel's own mode when its frequency is within this share
#: of the mode's, and its decay within SAME_MODE_DECAY (1/s) plus SAME_MODE_DECAY_SHARE of
#: the mode's, or within SAME_MODE_SE standard errors of the channel's fit, whichever is
#: wider (on 10 seeds of a 10 % pitch coupling the wave's fit was within 0.4 % and 0.003
#: 1/s of the pitch's own mode at 0.02 deg; at 0.1 deg the pitch's own fit is 4-5 times less
#: certain, and the wave's frequency was 2.1-2.8 of its standard errors away).
SAME_MODE_OMEGA = 0.01
SAME_MODE_DECAY = 0.02
SAME_MODE_DECAY_SHARE = 0.1
SAME_MODE_SE = 4.0


def ringing_mode(wave: Candidate, fit: SinusoidFit) -> tuple[float, float] | None:
    """The mode (omega rad/s, decay 1/s) of a measured channel's ring-down at which a
    fitted wave excitation's forcing rings, or None.

    ``fit``: the channel's damped sinusoids (:func:`amphib_rollid.auxfit.channel_fits`);
    a mode (of an amplitude above the channel's noise) matches when ``|omega_w - omega_k|
    <= max(SAME_MODE_OMEGA omega_k, SAME_MODE_SE se(omega_k))`` and ``|sigma_w - s_k| <=
    max(SAME_MODE_DECAY + SAME_MODE_DECAY_SHARE |s_k|, SAME_MODE_SE se(s_k))``.
    """
    w_w = float(wave.added_params.get('omega_w', 0.0))
    s_w = float(wave.added_params.get('sigma_w', 0.0))
    if not fit.explains:
        return None
    for k in range(fit.order):
        a_k, b_k = float(fit.params[1 + 4 * k]), float(fit.params[2 + 4 * k])
        w_k, s_k = float(fit.params[3 + 4 * k]), float(fit.params[4 + 4 * k])
        if math.hypot(a_k, b_k) <= fit.noise:
            continue
        se_w = se_s = 0.0
        if fit.std_errors is not None and np.all(np.isfinite(fit.std_errors)):
            se_w, se_s = float(fit.std_errors[3 + 4 * k]), float(fit.std_errors[4 + 4 * k])
        tol_w = max(SAME_MODE_OMEGA * w_k, SAME_MODE_SE * se_w)
        tol_s = max(SAME_MODE_DECAY + SAME_MODE_DECAY_SHARE * abs(s_k), SAME_MODE_SE * se_s)
        if w_k > 0.0 and abs(w_w - w_k) <= tol_w and abs(s_w - s_k) <= tol_s:
            return w_k, s_k
    return None


def twin_of(best: Candidate, cands: Sequence[Candidate]) -> Candidate:
    """The candidate whose fit realises ``best`` (:attr:`Candidate.twin`), else ``best``."""
    return next((c for c in cands if best.twin and c.spec == best.twin), best)


def prefer_measured(cands: list[Candidate], rec: _Record) -> list[Candidate]:
    """A wave excitation that rings at a measured channel's own mode ranks after that
    channel's coupling.

    A free decay sets the body's other degrees of freedom ringing too; a moment from one of
    them (``+c pitch(t)``) is a damped sinusoid at the channel's own frequency and decay,
    exactly the shape of a decaying harmonic forcing. The four-coefficient forcing fits it
    without the channel's sensor noise, which the one-coefficient coupling carries into the
    roll through its regressor (errors in variables: :mod:`amphib_rollid.auxfit`), so on a
    strong coupling it can win on ΔBIC (10 % share, 0.02 deg: in 3 of 10 seeds, by up to
    71), and so can a lightly damped memory kernel tied with the forcing (the same curve).
    A tank wave at the frequency *and* decay of a measured motion is the unlikely reading:
    when the best candidate, or one tied with it, is such a forcing and the channel's
    coupling is significant, the coupling is named, with a note that says why.
    """
    ok = [c for c in cands if c.significant and implausible(c) is None]
    if not ok or ok[0].effect == 'coupling':
        return cands
    # the forcing, or a term tied with it (a lightly damped memory kernel rings the same)
    wave = next((c for c in ok if c.effect == 'wave_excitation'
                 and c.delta_bic <= ok[0].delta_bic + TIE_DBIC), None)
    if wave is None:
        return cands
    for c in ok[1:]:
        if c.effect != 'coupling' or not c.spec.startswith('coupling['):
            continue
        ch = c.spec[len('coupling['):-1]
        fit = rec.aux_fits.get(ch)
        mode = ringing_mode(wave, fit) if fit is not None else None
        if mode is None:
            continue
        note = (f'a wave excitation fits the same moment better (ΔBIC '
                f'{wave.delta_bic:+.0f}), but at the measured {ch}\'s own frequency and decay '
                f'({mode[0]:.3g} rad/s, {mode[1]:.3g} 1/s against '
                f'{wave.added_params.get("omega_w", 0.0):.3g} and '
                f'{wave.added_params.get("sigma_w", 0.0):.3g}): it is this coupling without '
                f'the {ch} sensor\'s noise, and what is left is said of that fit')
        first = dataclasses.replace(c, note=note, twin=wave.spec)
        return [first] + [x for x in cands if x is not c]
    return cands


def fit_baseline(trial: Any, baseline: TermLibrary | str, seed: int = 0,
                 clean_aux: bool = True) -> tuple[RollDecayModel, _Record, FittedModel]:
    """Fit the baseline with :class:`RollDecayModel` ('fast') and bind the record.

    With ``clean_aux`` the record's coupling channels (:data:`COUPLING_CHANNELS`) are
    replaced by their damped-sinusoid fits where these explain them to the noise floor
    (:func:`amphib_rollid.auxfit.clean_channels`); the candidates fit on that record.
    """
    base_lib = terms_from_spec(baseline) if isinstance(baseline, str) else baseline
    bm = RollDecayModel(base_lib, optimizer='fast', seed=seed, linear_reference=False)
    bm.fit(trial)
    rec = _record(trial, bm, clean_aux)
    base = _finish(base_lib, bm.problem_, np.asarray(bm.theta_, dtype=float))
    base.rec = rec
    return bm, rec, base


def diagnose(trial: Any, baseline: TermLibrary | str = 'linear', *, seed: int = 0,
             config: DiagnoseConfig | None = None,
             extra_terms: Sequence[str] = ()) -> Diagnosis:
    """Which physical effect is the baseline model missing on this trial?

    Parameters
    ----------
    trial : Trial
        The record (``t_s`` s, ``phi`` rad, ``aux``).
    baseline : TermLibrary or str
        The current model (default 'linear', eq. 9).
    seed : int
        Seed of the baseline fit (the candidate search is deterministic).
    config : DiagnoseConfig, optional
    extra_terms : sequence of str
        User effects to try too (specs: 'file.py:ClassName' or entry-point names).

    Returns
    -------
    Diagnosis
    """
    import time
    cfg = config or DiagnoseConfig()
    t0 = time.perf_counter()
    bm, rec, base = fit_baseline(trial, baseline, seed, cfg.clean_aux)
    t1 = time.perf_counter()
    fails = fl.failures(trial, bm, phi_model=base.predict(), noise_corr_s=cfg.noise_corr_s)
    sigma = math.radians(fails.overall['noise_sigma_deg'])
    try:
        moment = fl.residual_moment(bm, rec.t, rec.xs, rec.vs, rec.acc, rec.aux)
    except (AttributeError, KeyError, TypeError, ValueError):
        moment = None
    t2 = time.perf_counter()
    cands = rank_candidates(rec, base.terms, base, sigma, cfg,
                            tuple(cfg.library) + tuple(extra_terms), moment)
    t3 = time.perf_counter()
    missing, unexplained, summary, final, rival = _verdict(trial, base, fails, cands,
                                                           sigma, cfg)
    t4 = time.perf_counter()
    return Diagnosis(trial_name=str(getattr(trial, 'name', 'trial')), baseline=base,
                     failures=fails, candidates=cands, missing_effect=missing,
                     unexplained=unexplained, summary=summary, noise_sigma_rad=sigma,
                     final_failures=final, rival=rival,
                     timings_s={'baseline': t1 - t0, 'failures': t2 - t1,
                                'candidates': t3 - t2, 'verdict': t4 - t3,
                                'total': t4 - t0})


def whiteness_p(fm: FittedModel, noise_corr_s: float = 0.0) -> float:
    """Ljung-Box p of a fitted model's residual over 20 lags.

    Consecutive lags (1-20 samples) for a white sensor noise (``noise_corr_s`` = 0); for
    a noise correlated over ``noise_corr_s`` the lags are spaced by more than that, with
    Bartlett's variance (:func:`amphib_rollid.stats.ljung_box` ``step``), so that such a
    noise passes while a leftover correlated over longer (a roll period) still shows.
    Fewer lags where 20 of them would not fit in the record; 1.0 when not even 5 do.
    """
    step = fl.noise_step(fm.t_s, noise_corr_s)
    lags = min(20, (fm.n - 1) // step)
    if lags < 5:
        return 1.0
    return stats.ljung_box(fm.residual_, lags, step=step)[1]


def band_p(fm: FittedModel, noise_corr_s: float = 0.0) -> float:
    """p of excess residual power at or just above the roll frequency: the two p of
    :func:`band_ps`, Bonferroni, ``min(1, 2 min(p_roll, p_above))``."""
    return _both_bands(band_ps(fm, noise_corr_s))


def _both_bands(ps: tuple[float, float]) -> float:
    """The two bands' p of :func:`band_ps` as one test (Bonferroni)."""
    return min(1.0, 2.0 * min(ps))


def band_ps(fm: FittedModel, noise_corr_s: float = 0.0) -> tuple[float, float]:
    """(p_roll, p_above): excess residual power in the roll band and in the band above it
    (:func:`amphib_rollid.stats.band_power_test` each).

    Bands :data:`ROLL_BAND` and :data:`ABOVE_ROLL_BAND` times the model's natural frequency
    sqrt(k/Ix) (the record's where the model has none), white-noise reference from
    :data:`BAND_REFERENCE_FROM` times it to Nyquist. The model's fitted parameters and
    initial state are taken from the roll band's degrees of freedom (but a roll offset's,
    which acts at zero frequency); the band above keeps all of its own (a fit that took some
    there only makes its test stricter on itself, never easier). Both 1.0 for a sensor
    noise correlated over ``noise_corr_s`` > 0 (its output filter makes the reference band
    quieter than the roll band: the test would read the filter as structure) and where the
    bands do not fit in the record.
    """
    if noise_corr_s > 0.0:
        return 1.0, 1.0
    k = float(fm.params_.get('k/Ix', 0.0))
    w0 = math.sqrt(k) if k > 0.0 else (float(fm.rec.scales.omega_rps)
                                       if fm.rec is not None else 0.0)
    t = fm.t_s
    dt = float(np.median(np.diff(t))) if t.size > 1 else 0.0
    if not (w0 > 0.0 and dt > 0.0) or BAND_REFERENCE_FROM * w0 >= math.pi / dt:
        return 1.0, 1.0
    # a roll offset acts at zero frequency, outside the band: its coefficient is not one
    # the band gave up (counting it made the test too eager: p 0.003 -> 0.0009 on a
    # well-fitted trial once the nuisance offset was added)
    at_dc = sum(len(term.params) for term in fm.terms if isinstance(term, RollOffset))
    r = fm.residual_
    p_roll = stats.band_power_test(r, dt, (ROLL_BAND[0] * w0, ROLL_BAND[1] * w0),
                                   BAND_REFERENCE_FROM * w0, fm.k - at_dc)[1]
    p_above = stats.band_power_test(r, dt, (ABOVE_ROLL_BAND[0] * w0, ABOVE_ROLL_BAND[1] * w0),
                                    BAND_REFERENCE_FROM * w0)[1]
    return p_roll, p_above


def _structure_left(fm: FittedModel, sigma: float, cfg: DiagnoseConfig,
                    p: float | None = None) -> tuple[bool, float, float, float]:
    """Whether a fitted model leaves structure: (left, error over noise, p, band p).

    One whiteness test at two levels: above ``cfg.floor_ratio`` times the noise floor a
    residual with p < ``cfg.whiteness_p`` is structure; at any error one with p <
    :data:`STRONG_WHITENESS_P`. The second level needs no noise estimate, whose own scatter
    (~3 % for a 20 s record) hides a leftover of a few per cent of the noise variance that
    the correlation over 20 lags shows at p < 1e-5 (a 3 % second mode at 0.1 deg noise).
    ``p``: the model's :func:`whiteness_p` where it is known (a candidate's score has it).

    Beside it, at any error, the power at and just above the roll frequency (:func:`band_p`
    < :data:`BAND_P`): an autocorrelation over 20 short lags sees a leftover at the roll's
    own period only through the square of its energy share, the band test through the share
    itself (a 3 % second mode at 0.1 deg leaves 5-8 noise sigma beside a named term,
    Ljung-Box p 0.06-0.8).
    Returns (left, error over noise, Ljung-Box p, band p).
    """
    rms = math.sqrt(fm.sse / fm.n)
    eon = rms / sigma if sigma > 0 else math.inf
    if p is None:
        p = whiteness_p(fm, cfg.noise_corr_s)
    pb = band_p(fm, cfg.noise_corr_s)
    left = ((eon > cfg.floor_ratio and p < cfg.whiteness_p) or p < STRONG_WHITENESS_P
            or pb < BAND_P)
    return bool(left), eon, p, pb


#: A radiation-memory kernel that rings longer than this many roll periods is a resonance
#: (twice the longest physical kernel: damping ratio 0.1 -> 1.6 periods; 5 until the fifth
#: session, when wave trials were still taken for kernels ringing 3.5-5 periods).
MEMORY_MAX_PERIODS = 3.0


def implausible(cand: Candidate) -> str | None:
    """Why the candidate's fitted parameters are not physical for its effect (or None).

    A radiation-memory kernel must be passive (the radiated wave takes energy away): the
    cosine transform of ``a exp(-tau/tau_r) cos(omega_r tau)`` is ``a`` times a sum of two
    positive Lorentzians, so ``a_r < 0`` is a negative radiation damping at every
    frequency -- a fit that borrows the term's shape for something else. And the memory of
    a radiated wave is broad-band: it fades within a few roll periods (hull retardation
    kernels within 1-2, the wave reflected from a side body's hull alike: its kernel
    damping ratio ``1/(tau_r omega_r)`` is 0.1-0.5, an e-folding time of 0.3-1.6 roll
    periods). A kernel that rings for more than :data:`MEMORY_MAX_PERIODS` roll periods
    (``1/(tau_r omega_r)`` below ~0.05) is a
    lightly damped resonance driven by the roll -- a second mode -- or, with its delay, the
    same free decaying oscillation an external wave gives: not a radiation memory. And a
    hull is passive at every frequency: with a delay, the kernel's damping
    (:meth:`RadiationMemory.radiation_damping`) changes sign along the frequency axis, and
    where it takes away more than the linear damping ``2 N/Ix`` gives, the model would roll
    up by itself (:func:`net_damping_min`): a reflected wave returns at most what the
    radiation took.
    """
    if cand.effect in ('radiation_memory', 'delayed_memory'):
        a = float(cand.added_params.get('a_r', 0.0))
        if a < 0.0:
            return (f'the fitted memory kernel is active (a_r = {a:.3g} 1/s^2 < 0: negative '
                    f'radiation damping), not a physical radiation memory')
        tau = float(cand.added_params.get('tau_r', 0.0))
        k = float(cand.model.params_.get('k/Ix', 0.0))
        if k > 0.0 and a > 0.0:
            periods = tau * math.sqrt(k) / (2.0 * math.pi)
            if periods > MEMORY_MAX_PERIODS:
                return (f'the fitted memory kernel rings for {periods:.2g} roll periods '
                        f'(tau_r = {tau:.3g} s): a lightly damped resonance (a second '
                        f'mode, or an external wave), not the memory of a radiated wave')
        low = net_damping_min(cand.model)
        if low is not None and low[0] < 0.0:
            return (f'with its delay the fitted memory kernel makes the roll damping negative '
                    f'at {low[1]:.2f} rad/s (2 N/Ix + Re K = {low[0]:.3g} 1/s): the hull '
                    f'would roll up by itself there, which a reflected wave cannot do')
    return None


def net_damping_min(model: FittedModel) -> tuple[float, float] | None:
    """Lowest linear roll damping of a model with a memory kernel over frequency, and where.

    ``2 N/Ix + Re K^(omega)`` (1/s, :meth:`RadiationMemory.radiation_damping`) for
    ``omega`` from 0 to 10 times the largest of the kernel's and the roll's frequencies
    (beyond, ``|K^| < a tau_r / 10``), in steps fine enough for the delay's turning of the
    transform (at most a tenth of ``1 / tau_d``). None without a memory term.
    """
    p = model.params_
    two_n = 2.0 * float(p.get('N/Ix', 0.0))
    w0 = math.sqrt(max(float(p.get('k/Ix', 0.0)), 0.0))
    low: tuple[float, float] | None = None
    for term, sl in zip(model.terms.terms, model.terms.slices()):
        if not isinstance(term, RadiationMemory):
            continue
        coef = [float(c) for c in model.theta_[sl]]
        top = 10.0 * max(coef[2], 1.0 / coef[1], w0, 1e-3)
        step = min(top / 2000.0, 0.1 / max(term.delay_s(coef), 1e-9))
        w = np.linspace(0.0, top, int(min(top / step, 2e5)) + 1)
        net = two_n + term.radiation_damping(w, coef)
        i = int(np.argmin(net))
        if low is None or net[i] < low[0]:
            low = (float(net[i]), float(w[i]))
    return low


def significance_label(c: Mapping[str, Any]) -> str:
    """'yes' / 'no' for a candidate of ``Diagnosis.to_dict()``; 'yes*' when significant but
    physically implausible (see :func:`implausible_notes`)."""
    if not c.get('significant'):
        return 'no'
    return 'yes*' if c.get('implausible') else 'yes'


def candidate_label(c: Mapping[str, Any] | Candidate) -> str:
    """A candidate's name in the tables (a ``to_dict()`` row or a :class:`Candidate`): its
    spec (``coupling[pitch]`` tells the channel), but a user effect given by file
    (``path/heel_damping.py:HeelDamping``) by the ``name`` it declares
    (docs/adding-an-effect.md), its path said once by :func:`user_effect_notes` (the whole
    path broke the table's columns)."""
    get = c.get if isinstance(c, Mapping) else lambda key: getattr(c, key, None)
    spec = str(get('spec') or get('effect') or '')
    return str(get('effect') or spec) if '.py:' in spec else spec


def spec_label(spec: str | None, cands: Sequence[Mapping[str, Any] | Candidate]) -> str | None:
    """:func:`candidate_label` of the candidate whose spec is ``spec`` (the verdict's
    missing effect, its rival); ``spec`` itself when none is."""
    for c in cands:
        if spec and (c.get('spec') if isinstance(c, Mapping) else c.spec) == spec:
            return candidate_label(c)
    return spec


def user_effect_notes(cands: Sequence[Mapping[str, Any]], indent: str = '') -> list[str]:
    """One line per candidate the tables name other than by its spec: which file it is, and
    its dBIC on its own residual's n_eff (what ``ladder --add`` gives it, beside the
    table's on the common n_eff)."""
    return [f"{indent}{candidate_label(c)} = {c.get('spec')} (user effect; dBIC "
            f"{fmt_num(c.get('delta_bic_own'), '+.1f')} on its own residual's n_eff "
            f"{fmt_num(c.get('n_eff'), '.1f')})" for c in cands
            if candidate_label(c) != str(c.get('spec') or c.get('effect') or '')]


def rank_note(cands: Sequence[Mapping[str, Any]]) -> str:
    """What the dBIC of the candidate table is on: one n_eff for all, the largest of the
    candidates' residuals (b.mcap: 350.5, delayed_memory's), so it is not the dBIC of a
    manual ladder step, on that step's own n_eff (the same user effect: -317 against
    -18.4 at its own 23.1)."""
    if not cands:
        return ''
    whitest = max(cands, key=lambda c: float(c.get('n_eff') or 0.0))
    return (f"dBIC ranks every candidate on one effective sample size, n_eff "
            f"{fmt_num(whitest.get('n_eff_rank'), '.1f')}, the largest of the candidates' "
            f"residuals ({candidate_label(whitest)}'s); significant = p below "
            f"alpha/candidates and dBIC < 0 on the candidate's own residual's n_eff, the "
            f"one a manual ladder step (ladder --add) is scored on")


def implausible_notes(cands: Sequence[Mapping[str, Any]], indent: str = '') -> list[str]:
    """One line per implausible candidate of ``Diagnosis.to_dict()['candidates']``: why it
    ranks after the physical candidates and is never named."""
    return [f"{indent}* {candidate_label(c)}: {c['implausible']} (ranked after "
            f"the physical candidates, never named)" for c in cands if c.get('implausible')]


def _p_words(p: float) -> str:
    """'p 3e-05', or 'p < 1e-16' where the chi-square tail underflows."""
    return 'p < 1e-16' if p < 1e-16 else f'p {p:.1g}'


def _tests_words(p_lb: float, fm: FittedModel, cfg: DiagnoseConfig) -> str:
    """The two structure tests' p, as the verdict gives them; the band test's with the band
    whose power carries it (the one above the roll's points to a mode above the roll)."""
    p_roll, p_above = band_ps(fm, cfg.noise_corr_s)
    p_band = _both_bands((p_roll, p_above))
    where = ('in the roll band' if p_roll <= p_above else
             f'just above the roll band ({ABOVE_ROLL_BAND[0]:g}-{ABOVE_ROLL_BAND[1]:g} '
             f'omega_0, where a mode above the roll\'s would ring)')
    return f'Ljung-Box {_p_words(p_lb)}, power {where} {_p_words(p_band)}'



def _small(eon: float, cfg: DiagnoseConfig, p_lb: float = 0.0) -> str:
    """The words for a leftover that is non-white but not above the noise floor in size."""
    if eon > cfg.floor_ratio:
        return ''
    how = ('correlated far beyond chance' if p_lb < STRONG_WHITENESS_P else
           'with more power at or just above the roll\'s frequency than noise would give')
    return f': a leftover as small as the noise floor\'s own uncertainty, but {how}'


def _outside(near_floor: str) -> str:
    """The closing sentence of an unexplained verdict: something outside the library is
    missing, said as a possibility when the leftover is within the floor (``near_floor``,
    :func:`_near_floor`)."""
    if near_floor:
        return f'Something outside the library may be missing, but {near_floor}.'
    return 'Something outside the library is missing (e.g. a second coupled mode).'


def _near_floor(eon: float, cfg: DiagnoseConfig, ladder: bool = True) -> str:
    """Plain words for an unexplained leftover within ``cfg.floor_ratio`` of the noise floor
    ('' above it): too small to attribute, and what to check. User audit: "structure
    remains ... 1.08x the noise floor" read as a large unexplained structure. ``ladder``:
    also point to the ladder (which adds a further effect where one is significant; not
    where nothing was)."""
    if eon > cfg.floor_ratio:
        return ''
    corr = (f'check that --noise-corr ({cfg.noise_corr_s:g} s) covers the sensor\'s output '
            f'filter' if cfg.noise_corr_s > 0.0 else
            'check --noise-corr if the sensor filters its output')
    more = (', or run `rollid ladder`, which adds a further effect where one is significant'
            if ladder else '')
    return (f'the remaining misfit is {eon:.2f}x the noise floor: too small to attribute; '
            f'{corr}{more}')


#: A fitted forcing within this relative distance of n times the model's natural frequency
#: sqrt(k/Ix) counts as at n x the roll frequency (n = 1 .. :data:`HARMONIC_MAX`): 5 %, the
#: tolerance the verdict used for "at the roll frequency itself" since the KVLCC2 audit
#: (0.999 and 1.005 there); the calm-water tank decays of the thirteenth session's user
#: audit fitted 3.04 and 3.06 (the roll's own frequency is not one number in a decay with
#: memory and damping: sqrt(k/Ix) is the model's).
HARMONIC_TOL = 0.05

#: Highest multiple read as a harmonic: the odd nonlinear terms (GZ bending, |v|v) ring at
#: 3 and 5 omega_0, an asymmetric one (a heel at rest) at 2; above 5 the windows of
#: :data:`HARMONIC_TOL` would cover a quarter of the frequency axis.
HARMONIC_MAX = 5


def forcing_multiple(params: Mapping[str, float]) -> tuple[int, float] | None:
    """(n, omega_w / omega_0) when a fitted model's forcing ``omega_w`` is within
    :data:`HARMONIC_TOL` of n times omega_0 = sqrt(k/Ix), n = 1 .. :data:`HARMONIC_MAX`;
    None otherwise or without a forcing or a restoring.

    n = 1: the forcing stands for something at resonance (a damping that changes along the
    record); n >= 2: the n-th harmonic of a nonlinear restoring or damping moment that the
    model form does not capture exactly -- a calm-water decay of the virtual tank (geometric
    GZ, side bodies leaving the water, eddy damping; no wave) got a forcing at 3.04 omega_0
    that the truth side traced to those three terms together (with any one of them off a
    library term is added instead, with all three off nothing beyond the memory).
    """
    w_w = float(params.get('omega_w', 0.0))
    k = float(params.get('k/Ix', 0.0))
    if not (w_w > 0.0 and k > 0.0):
        return None
    ratio = w_w / math.sqrt(k)
    n = int(round(ratio))
    if 1 <= n <= HARMONIC_MAX and abs(ratio / n - 1.0) < HARMONIC_TOL:
        return n, ratio
    return None


def harmonic_words(n: int, ratio: float) -> str:
    """What a forcing at ``n`` >= 2 times the roll frequency is (ladder note and verdict)."""
    return (f'the fitted forcing is at {n} x the roll frequency (omega_w / omega_0 = '
            f'{ratio:.3f}, omega_0 = sqrt(k/Ix)): a harmonic of a nonlinear term the model '
            f'form does not capture exactly, not evidence of tank waves')


def _verdict(trial: Any, base: FittedModel, fails: fl.Failures, cands: list[Candidate],
             sigma: float, cfg: DiagnoseConfig
             ) -> tuple[str | None, bool, str, fl.Failures | None, Rival | None]:
    sig = [c for c in cands if c.significant]
    base_left, base_eon, base_p, _ = _structure_left(base, sigma, cfg)
    if not sig:
        if base_left:
            return None, True, (
                f'The model leaves structure that no effect of the library explains: the '
                f'error is {base_eon:.2f}x the noise floor and the residual is not white '
                f'({_tests_words(base_p, base, cfg)}){_small(base_eon, cfg, base_p)}, yet '
                f'no added effect is significant. '
                f'{_outside(_near_floor(base_eon, cfg, ladder=False))}'), None, None
        return None, False, (
            f'Nothing is missing: the model fits to {base_eon:.2f}x the noise floor '
            f'(NRMSE {100 * base.nrmse:.2f} %) and no added effect is significant.'), None, None
    best = sig[0]
    # a coupling whose moment a wave excitation at the channel's own mode fits without the
    # regressor's noise (prefer_measured): what is left is that fit's
    real = twin_of(best, sig)
    sig = [c for c in sig if c is best or c is not real]
    left, eon, left_p, _ = _structure_left(real.model, sigma, cfg, real.ljung_box_p)
    try:
        final = fl.failures(trial, real.model, phi_model=real.model.predict(),
                            noise_corr_s=cfg.noise_corr_s)
    except (ValueError, KeyError) as err:
        _log.debug('failures after the best candidate: %s', err)
        final = None
    why_not = implausible(best)
    if why_not is not None:
        return None, True, (
            f'The best candidate ({best.effect}, ΔBIC {best.delta_bic:+.0f}) fits, but '
            f'{why_not}: no effect of the library explains the misfit (error '
            f'{base_eon:.2f}x the noise floor, {eon:.2f}x after it). Something outside the '
            f'library is missing (e.g. a second coupled mode).'), final, None
    shows, missing_words = EFFECT_WORDS.get(best.effect, ('has a shape of its own',
                                                          best.meaning or best.effect))
    if best.effect == 'coupling':
        ch = best.spec[len('coupling['):-1] if best.spec.startswith('coupling[') else ''
        shows = f'follows the measured {ch}'
        missing_words = f'coupling to {ch}'
    stats_s = (f'ΔBIC {best.delta_bic:+.0f}, error {-100 * best.error_fall:+.0f} % '
               f'(NRMSE {100 * base.nrmse:.2f} % -> {100 * best.nrmse:.2f} %)')
    if best.note:
        stats_s += f'; {best.note}'
    if best.effect == 'delayed_memory':
        td = float(best.added_params.get('tau_d', 0.0))
        k = float(best.model.params_.get('k/Ix', 0.0))
        per = f', {td * math.sqrt(k) / (2.0 * math.pi):.2f} roll periods' if k > 0 else ''
        stats_s += (f'; the wave returns after tau_d = {td:.3g} s{per} (compare 2 x the '
                    f'side-body gap / the group speed g/(2 omega))')
    if best.effect == 'wave_excitation':
        mult = forcing_multiple(best.model.params_)
        if mult is not None and mult[0] == 1:
            stats_s += (f'; the fitted forcing is at the roll frequency itself (omega_w / '
                        f'omega_0 = {mult[1]:.3f}), so it may stand for a damping '
                        f'that changes along the record rather than a tank wave')
        elif mult is not None:
            n = mult[0]
            shows = f'oscillates at {n} x the roll frequency'
            missing_words = f'a moment at {n} x the roll frequency'
            stats_s += (f'; {harmonic_words(*mult)} (another initial heel tells: a '
                        f'harmonic grows faster than the heel, a wave does not scale with it)')
        else:
            # A linear coupled mode released with the roll adds a damped sinusoid at its own
            # frequency: in one free decay the same shape as a decaying external forcing.
            stats_s += ('; a coupled second mode (sloshing, a side body\'s own roll) or the '
                        'hull\'s radiated wave reflected by the tank walls leaves the same '
                        'decaying harmonic moment: repeat at another initial heel - a '
                        'wavemaker\'s or a left-over wave does not scale with the heel, '
                        'these do')
    rival = nearest_rival(real, sig[1:], sigma, cfg.noise_corr_s)
    close = rival_words(rival)
    rivals = [c.spec for c in tied(real, sig[1:], rival)]
    if rivals:
        stats_s += (f'; {", ".join(rivals)} fit{"s" if len(rivals) == 1 else ""} almost as '
                    f'well (ΔBIC within {TIE_DBIC:g}): this record does not separate them')
    if close:
        stats_s += f'; {close}'
    if not left:
        name = best.effect.replace('_', ' ')
        # a small fall: the structure goes, but most of the error was the noise's
        gone = (f' and vanishes when {name} is added' if best.error_fall >= 0.25 else
                f'; with {name} added nothing systematic is left (most of the error was '
                f'noise, so it falls little)')
        return best.spec, False, (
            f'The residual {shows}{gone}: {missing_words} is missing, {stats_s}; what is '
            f'left is {eon:.2f}x the noise floor.'), final, rival
    small = _near_floor(eon, cfg)
    if best.error_fall >= 0.5 and small:
        return best.spec, True, (
            f'Adding {best.effect.replace("_", " ")} ({missing_words}) explains most of the '
            f'misfit ({stats_s}). What is left is not white '
            f'({_tests_words(left_p, real.model, cfg)}), so no effect of the library '
            f'explains all of it, but {small}.'), final, rival
    if best.error_fall >= 0.5:
        return best.spec, True, (
            f'Adding {best.effect.replace("_", " ")} ({missing_words}) explains most of the '
            f'misfit ({stats_s}), but structure remains that no effect of the library '
            f'explains: the error is still {eon:.2f}x the noise floor and the residual is '
            f'not white ({_tests_words(left_p, real.model, cfg)}).'), final, rival
    return None, True, (
        f'No effect of the library explains the misfit: the error is {base_eon:.2f}x the '
        f'noise floor; the best candidate ({best.effect}) lowers it by only '
        f'{100 * best.error_fall:.0f} % and leaves a residual at {eon:.2f}x the noise floor '
        f'that is not white ({_tests_words(left_p, real.model, cfg)}){_small(eon, cfg, left_p)}. '
        f'{_outside(small)}'), final, None

