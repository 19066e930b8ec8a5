"""The fast estimator: equation-error least squares, then output-error refinement.

1. **Equation error** (:func:`equation_error`): the roll rate and acceleration are taken
   from the measured roll by Savitzky-Golay differentiation (quartic, window 0.4 roll
   period), and every coefficient the model is linear in is found by bounded
   linear least squares on ``phi_ddot = sum_i c_i g_i(phi, phi_dot, t)`` (the other
   coefficients stay at their data-scaled start). This is eq. (10) read as a regression.
2. **Output error** (:func:`output_error`): the free-run (simulated) trajectory from a
   fitted initial state is matched to the measured roll by
   :func:`scipy.optimize.least_squares` (trust-region reflective, bounded, forward-
   difference Jacobian from the generated RK4 loop), starting from step 1 or from any
   given start (a warm start or a GA optimum).

References
----------
.. [1] Savitzky & Golay (1964), Anal. Chem. 36(8).
.. [2] Branch, Coleman & Li (1999), SIAM J. Sci. Comput. 21(1) (the 'trf' method).
.. [3] Marquardt (1963), SIAM J. Appl. Math. 11(2); Nocedal & Wright (2006), ch. 10.
.. [4] Transtrum & Sethna (2012), "Improvements to the Levenberg-Marquardt algorithm for
   nonlinear least-squares minimization", arXiv:1201.5885 (geodesic acceleration).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
import logging
import math
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares, lsq_linear
from scipy.signal import savgol_filter

from amphib_rollid.simulate import Problem
from amphib_rollid.trial import fill_gaps

Array = NDArray[np.float64]
_log = logging.getLogger(__name__)

__all__ = ['FastConfig', 'derivatives', 'equation_error', 'near_gap', 'output_error', 'sg_window']


@dataclass(frozen=True)
class FastConfig:
    """Settings of the fast estimator.

    Parameters
    ----------
    sg_window_periods : float
        Savitzky-Golay window as a fraction of the roll period (default 0.4), (0, 2].
    sg_polyorder : int
        Savitzky-Golay polynomial order (default 4), 2..6.
    max_nfev : int
        Residual evaluations allowed to the output-error refinement (default 200), >= 10.
    tol : float
        ftol = xtol = gtol of least_squares (default 1e-10), (0, 1e-3].
    jacobian : {'tangent', '2-point'}
        Jacobian of the refinement: the tangent-linear model (default; one extra pass, or
        for memory states and delay lines the sensitivity recurrence of
        :mod:`amphib_rollid.tangent`; falls back to '2-point' for user terms without a
        template, output terms other than a bias, memory libraries that are affine, whose
        batched runs are cheap, and delays of half to fifteen sample intervals) or forward
        differences of the RK4 loop.
    solver : {'lm', 'trf'}
        'lm' (default): the bounded Levenberg-Marquardt of :func:`bounded_lm` (NumPy
        linear algebra on the k x k normal equations); 'trf':
        :func:`scipy.optimize.least_squares` (its SVD of the n x k Jacobian is slow when
        scipy's BLAS threads compete for a loaded machine).
    geodesic : bool
        'lm' only: add the geodesic acceleration to each step (default True; one more
        free run per trial step, see :func:`bounded_lm`).
    """

    sg_window_periods: float = 0.4
    sg_polyorder: int = 4
    max_nfev: int = 200
    tol: float = 1e-10
    jacobian: str = 'tangent'
    solver: str = 'lm'
    geodesic: bool = True

    def __post_init__(self) -> None:
        if not 0.0 < self.sg_window_periods <= 2.0:
            raise ValueError(f'FastConfig.sg_window_periods must be in (0, 2], '
                             f'got {self.sg_window_periods}')
        if not 2 <= self.sg_polyorder <= 6:
            raise ValueError(f'FastConfig.sg_polyorder must be in [2, 6], '
                             f'got {self.sg_polyorder}')
        if self.max_nfev < 10:
            raise ValueError(f'FastConfig.max_nfev must be >= 10, got {self.max_nfev}')
        if self.jacobian not in ('tangent', '2-point'):
            raise ValueError(f"FastConfig.jacobian must be 'tangent' or '2-point', "
                             f'got {self.jacobian!r}')
        if self.solver not in ('lm', 'trf'):
            raise ValueError(f"FastConfig.solver must be 'lm' or 'trf', got {self.solver!r}")
        if not 0.0 < self.tol <= 1e-3:
            raise ValueError(f'FastConfig.tol must be in (0, 1e-3], got {self.tol}')


def derivatives(t_s: Array, phi: Array, omega_rps: float,
                cfg: FastConfig = FastConfig()) -> tuple[Array, Array, Array]:
    """Smoothed roll, rate and acceleration by Savitzky-Golay filtering [1]_.

    Parameters
    ----------
    t_s : ndarray, s (uniform but for gaps: the filter runs on the grid of
        :func:`amphib_rollid.trial.fill_gaps`, a gap filled linearly; the samples within
        half a window of a gap are unreliable, see :func:`near_gap`)
    phi : ndarray, rad
    omega_rps : float, rad/s
        Roll frequency (sets the window: ``sg_window_periods * 2 pi / omega``).

    Returns
    -------
    phi_s, phi_dot, phi_ddot : ndarray (rad, rad/s, rad/s^2), at the samples
    """
    grid, take = fill_gaps(t_s)
    y = phi if take is None else np.interp(grid, t_s, phi)
    dt = float(np.median(np.diff(grid)))
    win = sg_window(dt, omega_rps, y.size, cfg)
    po = min(cfg.sg_polyorder, win - 1)
    out = tuple(savgol_filter(y, win, po, deriv=k, delta=dt, mode='interp') for k in range(3))
    x, v, a = (o if take is None else o[take] for o in out)
    return x, v, a


def sg_window(dt_s: float, omega_rps: float, n: int, cfg: FastConfig = FastConfig()) -> int:
    """Odd Savitzky-Golay window of :func:`derivatives`, samples."""
    win = int(round(cfg.sg_window_periods * 2.0 * math.pi / omega_rps / dt_s))
    win = max(win, cfg.sg_polyorder + 2)
    win += 1 - win % 2
    if win > n:
        win = n - (1 - n % 2)
    return win


def near_gap(t_s: Array, omega_rps: float, cfg: FastConfig = FastConfig()
             ) -> NDArray[np.bool_]:
    """Samples whose :func:`derivatives` window reaches into a gap (bool, at the samples):
    their smoothed rate and acceleration come partly from the line drawn across it."""
    grid, take = fill_gaps(t_s)
    bad = np.zeros(np.asarray(t_s).size, dtype=bool)
    if take is None:
        return bad
    filled = np.ones(grid.size, dtype=bool)
    filled[take] = False
    half = sg_window(float(np.median(np.diff(grid))), omega_rps, grid.size, cfg) // 2
    reach = np.convolve(filled.astype(float), np.ones(2 * half + 1), mode='same') > 0.0
    return reach[take]


def equation_error(prob: Problem, cfg: FastConfig = FastConfig(),
                   start: Array | None = None) -> Array:
    """Equation-error (regression) estimate of theta, used to start the output error.

    Coefficients flagged ``ParamDef.linear`` of stateless, non-output terms are solved by
    bounded linear least squares (:func:`scipy.optimize.lsq_linear`) on the smoothed
    acceleration; everything else keeps ``start`` (default :meth:`Problem.start`).
    The initial state is the smoothed roll and rate at the first sample.
    """
    th = prob.start() if start is None else np.array(start, dtype=float)
    lib = prob.lib
    ph, pd, pdd = derivatives(prob.t_s, prob.phi, prob.scales.omega_rps, cfg)
    aux = {k: np.asarray(v, dtype=float) for k, v in prob.aux.items()}
    cols: list[Array] = []
    idx: list[int] = []
    fixed = np.zeros_like(ph)
    for term, sl in zip(lib.terms, lib.slices()):
        coef = list(th[sl])
        states = [np.zeros_like(ph)] * term.n_states
        lin = [i for i, p in enumerate(term.params) if p.linear]
        if term.n_states or term.role == 'output' or not lin:
            if term.role != 'output':
                fixed = fixed + np.asarray(term.accel(ph, pd, prob.t_s, coef, aux, states))
            continue
        base = [0.0 if i in lin else c for i, c in enumerate(coef)]
        rest = np.asarray(term.accel(ph, pd, prob.t_s, base, aux, states)) * np.ones_like(ph)
        fixed = fixed + rest
        for i in lin:
            unit = list(base)
            unit[i] = 1.0
            g = np.asarray(term.accel(ph, pd, prob.t_s, unit, aux, states)) - rest
            cols.append(g * np.ones_like(ph))
            idx.append(sl.start + i)
    if cols:
        a = np.column_stack(cols)
        scale = np.maximum(np.sqrt(np.sum(a * a, axis=0)), 1e-300)
        lo = prob.lower[idx] * scale
        hi = prob.upper[idx] * scale
        # trim the filter edges (polynomial extrapolation there is poor) and the samples
        # whose window reaches into a gap
        m = max(1, int(0.02 * ph.size))
        sel = np.zeros(ph.size, dtype=bool)
        sel[m:ph.size - m] = True
        if ph.size <= 4 * m:
            sel[:] = True
        sel &= ~near_gap(prob.t_s, prob.scales.omega_rps, cfg)
        if np.count_nonzero(sel) < 4 * len(idx):
            sel[:] = True
        res = lsq_linear(a[sel] / scale, (pdd - fixed)[sel], bounds=(lo, hi), method='bvls')
        th[idx] = res.x / scale
    nc = lib.n_params
    th[nc] = float(ph[0])
    th[nc + 1] = float(pd[0])
    return np.clip(th, prob.lower, prob.upper)


@dataclass
class OutputErrorResult:
    """Result of :func:`output_error`."""

    theta: Array
    cost: float
    jac: Array
    nfev: int
    success: bool
    message: str


def output_error(prob: Problem, theta0: Array, cfg: FastConfig = FastConfig()
                 ) -> OutputErrorResult:
    """Output-error (free-run) least squares from ``theta0`` [2]_.

    Minimises ``0.5 * sum (phi_model - phi_measured)^2`` over coefficients and initial
    state within the hard bounds. Trust-region steps are accepted only when the cost
    falls, so the returned cost never exceeds the cost at ``theta0`` (the warm-start
    guarantee relies on this; it is also checked explicitly).
    """
    th0 = np.clip(np.asarray(theta0, dtype=float), prob.lower, prob.upper)
    c0 = prob.cost(th0)
    typ = np.maximum(np.abs(th0), 1e-3 * np.maximum(prob.search_upper - prob.search_lower,
                                                      1e-12))
    jac: Any = '2-point'
    if cfg.jacobian == 'tangent' and prob.tangent_available():
        jac = prob.jacobian_tangent
    if cfg.solver == 'trf':
        # trf needs a strictly interior start
        eps = 1e-12 * np.maximum(prob.upper - prob.lower, 1.0)
        th_in = np.minimum(np.maximum(th0, prob.lower + eps), prob.upper - eps)
        res = least_squares(prob.residual, th_in, jac=jac, bounds=(prob.lower, prob.upper),
                            method='trf', x_scale=typ, ftol=cfg.tol, xtol=cfg.tol,
                            gtol=cfg.tol, max_nfev=cfg.max_nfev)
        th, nfev, ok, msg = np.asarray(res.x, dtype=float), int(res.nfev), bool(res.success), \
            str(res.message)
        jmat = np.asarray(res.jac, dtype=float)
    else:
        jf = jac if callable(jac) else prob.jacobian_batch
        th, jmat, nfev, ok, msg = bounded_lm(prob.residual, jf, th0, prob.lower, prob.upper,
                                             typ, cfg.max_nfev, cfg.tol, cfg.geodesic)
    c = prob.cost(th)
    if not c <= c0:
        _log.debug('output_error: refinement did not improve (%.3e > %.3e)', c, c0)
        th, c = th0, c0
    return OutputErrorResult(theta=th, cost=float(c), jac=jmat, nfev=nfev, success=ok,
                             message=msg)


def bounded_lm(fun: Callable[[Array], Array], jac: Callable[[Array], Array], x0: Array,
               lower: Array, upper: Array, scale: Array, max_nfev: int = 200,
               tol: float = 1e-10, geodesic: bool = True
               ) -> tuple[Array, Array, int, bool, str]:
    """Bounded Levenberg-Marquardt on ``0.5 |fun(x)|^2`` [3]_, with geodesic acceleration [4]_.

    In scaled variables ``z = x / scale``: solve
    ``M dz = -J_F^T r`` with ``M = J_F^T J_F + lam (diag(J_F^T J_F) + I)`` over the free
    variables F (those not held at a bound by a gradient pushing outwards). With
    ``geodesic`` the step is ``dz + a / 2``, where the acceleration ``a`` solves
    ``M a = -J_F^T r_vv`` and ``r_vv`` is the second directional derivative of the
    residual along ``dz`` (finite difference: one more evaluation at ``x + 0.1 dz``);
    where the acceleration is large (``2 |a| > 0.75 |dz|``: a kink of a friction or
    breakpoint term between the probe and ``x``, or a valley bending within the step) the
    plain step is taken. In a curved, narrow valley (a wave excitation beside a delayed memory:
    observationally close effects) plain steps must stay short and the iteration crawls;
    the accelerated step follows the valley. Project ``x + step scale`` onto the box,
    accept when the cost falls (``lam /= 3``), else ``lam *= 4``. Stops when an accepted
    step lowers the cost by less than ``tol`` relative (twice in a row), when the step is
    below ``tol`` relative, or after ``max_nfev`` trial points (the geodesic probes are
    not counted).

    Returns
    -------
    x, jac_at_x, nfev, converged, message
    """
    x = np.clip(np.asarray(x0, dtype=float), lower, upper)
    r = fun(x)
    c = 0.5 * float(r @ r)
    j = jac(x)
    nfev = 1
    lam = 1e-3
    small = 0
    eps = 1e-12 * np.maximum(upper - lower, 1.0)
    h_geo = 0.1
    while nfev < max_nfev:
        jz = j * scale[None, :]
        g = jz.T @ r
        at_lo = (x <= lower + eps) & (g > 0)
        at_hi = (x >= upper - eps) & (g < 0)
        free = ~(at_lo | at_hi)
        if not np.any(free):
            return x, j, nfev, True, 'all variables at bounds'
        a = jz[:, free]
        h = a.T @ a
        gf = g[free]
        if float(np.max(np.abs(gf))) <= tol * max(c, 1e-300) * 1e-2:
            return x, j, nfev, True, 'gradient below tolerance'
        accepted = False
        while nfev < max_nfev:
            m = h + lam * (np.diag(np.diag(h)) + np.eye(h.shape[0]) * 1e-12 * np.trace(h))
            try:
                dz = -np.linalg.solve(m, gf)
                if geodesic:
                    probe = np.zeros_like(x)
                    probe[free] = h_geo * dz * scale[free]
                    r_h = fun(np.clip(x + probe, lower, upper))
                    r_vv = (2.0 / h_geo) * ((r_h - r) / h_geo - a @ dz)
                    acc = -np.linalg.solve(m, a.T @ r_vv)
                    # a large acceleration: the probe crossed a kink (a friction's sign, a
                    # breakpoint) or the valley bends within the step: take the plain step
                    if np.all(np.isfinite(acc)) and \
                            2.0 * float(np.linalg.norm(acc)) <= 0.75 * float(np.linalg.norm(dz)):
                        dz = dz + 0.5 * acc
            except np.linalg.LinAlgError:
                lam *= 4.0
                continue
            step = np.zeros_like(x)
            step[free] = dz * scale[free]
            x_new = np.clip(x + step, lower, upper)
            r_new = fun(x_new)
            nfev += 1
            c_new = 0.5 * float(r_new @ r_new)
            if c_new < c:
                rel = (c - c_new) / max(c, 1e-300)
                dx = float(np.linalg.norm((x_new - x) / scale))
                xn = float(np.linalg.norm(x / scale))
                x, r, c = x_new, r_new, c_new
                j = jac(x)
                lam = max(lam / 3.0, 1e-12)
                accepted = True
                small = small + 1 if rel < tol else 0
                if small >= 2 or dx < tol * (tol + xn):
                    return x, j, nfev, True, 'converged'
                break
            lam *= 4.0
            if lam > 1e12:
                return x, j, nfev, True, 'no further decrease'
        if not accepted:
            break
    return x, j, nfev, False, 'max_nfev reached'
