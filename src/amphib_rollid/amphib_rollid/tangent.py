"""Tangent-linear Jacobian of the free run for libraries with memory states and delay lines.

The output-error refinement needs the Jacobian of the free-run residual at every accepted
step. Forward differences cost one free run per parameter (13-16 scalar runs of the RK4
loop for a model with a wave excitation and a delayed memory); the sensitivity equations
cost about two. With ``z = (phi, phi_dot, s_1 .. s_m)`` (the memory states) and
``D_l = s_k(t - tau_l)`` the state read by a delay line, the sensitivity ``S = dz/dtheta``
along the nominal run obeys

    S' = A(t) S + sum_l g_l(t) S_k(t - tau_l) + B(t)

with ``A = dF/dz``, ``g_l = dF/dD_l`` and ``B = dF/dtheta`` (``F`` the right-hand side; the
delay's own column of ``B`` holds ``-g_l s_k'(t - tau_l)``, since ``dD/dtau = -s_k'``). All
partial derivatives are central differences of the vectorised right-hand side
(:func:`compile_rhs`) at the sample instants of the nominal run. As in the stateless
tangent of :meth:`amphib_rollid.simulate.Problem.jacobian_tangent`, each sample interval is
a 3rd-order Taylor expansion of ``expm(A h)`` at the interval mean of ``A``; the delayed
sensitivity enters as a forcing read at the interval's midpoint (linear interpolation of
the sensitivity history; for a delay shorter than half an interval, the interval's start,
folded into the interval's transition matrix). The delay makes the recurrence non-Markov,
but a read ``tau`` back needs only sensitivities at least ``tau`` old: the intervals are
cut into blocks about as long as the delay (:func:`delay_plan`), within which the delayed
forcing is known from the blocks before, and each block is one prefix scan (log2 of its
length stacked matrix products).

Accurate to O((omega h)^3) per interval, like the stateless tangent: good for Gauss-Newton
steps. It is used only where forward differences are expensive (libraries with memory
states that are not affine: an affine library's batched runs are the cheap matrix
recurrence of :func:`amphib_rollid.simulate.compile_linear`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
import functools
from typing import Any

import numpy as np
from numpy.typing import NDArray

from amphib_rollid.terms import NUMPY_NS, DataScales, TermLibrary, read_delayed

Array = NDArray[np.float64]

__all__ = ['compile_rhs', 'coef_partials', 'delay_plan', 'interval_maps', 'state_jacobian',
           'MAX_STEP_NORM']

#: Largest ``|A h|`` (infinity norm, per sample interval) for which the per-interval
#: Taylor expansion is used; beyond it (a memory time constant near the step) the caller
#: falls back to forward differences of the RK4 loop.
MAX_STEP_NORM = 0.5


@functools.lru_cache(maxsize=256)
def compile_rhs(lib: TermLibrary) -> Callable[..., Any] | None:
    """Vectorised right-hand side ``rhs(x, v, S, D, t, c, A) -> [phi_ddot, *state rates]``.

    ``S``: the memory states, ``D``: the delayed values (one per delay line, in the order
    of :meth:`TermLibrary.delay_lines`), ``A``: the auxiliary channels (all arrays over the
    sample instants). None when a term has no expression template (a user term with its
    own ``accel``).
    """
    auxn = lib.aux_names()
    dname = {ti: f'D[{i}]' for i, (ti, _s, _c) in enumerate(lib.delay_lines())}
    c_all = [f'c[{i}]' for i in range(lib.n_params)]
    s_all = [f'S[{i}]' for i in range(lib.n_states)]
    acc: list[str] = []
    rates: list[str] = []
    soff = 0
    for ti, (term, sl) in enumerate(zip(lib.terms, lib.slices())):
        sn = s_all[soff:soff + term.n_states]
        soff += term.n_states
        if ti in dname:
            sn = [*sn, dname[ti]]
        an = {a: f'A[{auxn.index(a)}]' for a in term.aux_names()}
        tpl = term.code(c_all[sl], sn, an)
        if tpl is None:
            return None
        acc.append('(' + tpl.format(x='x', v='v', t='t') + ')')
        rates += ['(' + st.format(x='x', v='v', t='t') + ')'
                  for st in term.state_code(c_all[sl], sn, an)]
    src = ('def _rhs(x, v, S, D, t, c, A):\n    return ['
           + ', '.join([' + '.join(acc) or '0.0 * x', *rates]) + ']\n')
    ns = dict(NUMPY_NS)
    exec(compile(src, f'<rhs {lib.spec()}>', 'exec'), ns)  # noqa: S102
    fn: Callable[..., Any] = ns['_rhs']
    return fn


def coef_partials(fn: Callable[[list[float]], Array], coef: Sequence[float],
                  typical: Sequence[float] | Array, skip: Sequence[int] = ()
                  ) -> Iterator[tuple[int, Array]]:
    """``(i, d fn / d coef_i)`` by central differences, step ``1e-6 max(|c_i|, typical_i)``,
    for every coefficient not in ``skip`` (``fn`` maps a coefficient list to an array)."""
    for i in range(len(coef)):
        if i in skip:
            continue
        h = 1e-6 * max(abs(coef[i]), typical[i])
        cp, cm = list(coef), list(coef)
        cp[i] += h
        cm[i] -= h
        yield i, (fn(cp) - fn(cm)) / (2.0 * h)


def interval_maps(a_mid: Array, h: Array) -> tuple[Array, Array]:
    """Per sample interval of ``s' = A s + b`` with ``A`` (m, d, d) and ``b`` held at their
    interval means: the transition ``M = I + Ah + (Ah)^2/2 + (Ah)^3/6`` (3rd-order Taylor of
    ``expm(A h)``) and the input map ``G = h (I + Ah/2 + (Ah)^2/6)``, so that
    ``s_{j+1} = M_j s_j + G_j b_j``."""
    ah = a_mid * h[:, None, None]
    ah2 = ah @ ah
    eye = np.eye(a_mid.shape[1])[None]
    mm: Array = eye + ah + ah2 / 2.0 + (ah2 @ ah) / 6.0
    gg: Array = h[:, None, None] * (eye + ah / 2.0 + ah2 / 6.0)
    return mm, gg


def _affine_scan(mm: Array, bb: Array, s0: Array) -> Array:
    """``s_1 .. s_L`` of ``s_{j+1} = mm[j] s_j + bb[j]`` from ``s0`` (Hillis-Steele inclusive
    scan of the affine maps: log2(L) stacked matrix products)."""
    m_ = mm.copy()
    b_ = bb.copy()
    step = 1
    while step < m_.shape[0]:
        b_[step:] = m_[step:] @ b_[:-step] + b_[step:]
        m_[step:] = m_[step:] @ m_[:-step]
        step *= 2
    out: Array = m_ @ s0 + b_
    return out


@dataclass
class _Read:
    """One delay line's reads of the sensitivity history, per interval j: on (the read is
    after the first instant), the row before the read time ``idx`` and the weight ``w`` of
    the row after it, ``late`` (the read falls inside interval j: it takes s_j)."""

    row: int
    on: NDArray[np.bool_]
    idx: NDArray[np.intp]
    w: Array
    late: NDArray[np.bool_]


def delay_plan(lib: TermLibrary, t: Array, coef: Sequence[float]
               ) -> tuple[list[_Read], list[tuple[int, int]]] | None:
    """The delay lines' reads at the interval midpoints and the blocks of intervals whose
    reads all lie before the block; None when the blocks would be too short to pay off
    (a delay of about half to fifteen intervals: forward differences are cheaper)."""
    n = t.size
    m = n - 1
    jj = np.arange(m)
    tmid = 0.5 * (t[1:] + t[:-1])
    reads = []
    need = np.zeros(m, dtype=int)
    for _ti, si, cd in lib.delay_lines():
        tq = tmid - float(coef[cd])
        idx = np.clip(np.searchsorted(t, tq, side='right') - 1, 0, n - 2)
        w = np.clip((tq - t[idx]) / (t[idx + 1] - t[idx]), 0.0, 1.0)
        on = tq > t[0]
        late = on & (idx >= jj)
        on &= ~late
        reads.append(_Read(2 + si, on, idx, w, late))
        need = np.maximum(need, np.where(on, idx + (w > 0.0), 0))
    blocks = []
    j0 = 0
    while j0 < m:
        j1 = int(np.searchsorted(need, j0, side='right'))
        blocks.append((j0, j1))
        if len(blocks) > max(8, m // 16):
            return None
        j0 = j1
    return reads, blocks


def state_jacobian(lib: TermLibrary, rhs: Callable[..., Any], t: Array, x: Array,
                   v: Array, states: Sequence[Array], theta: Array,
                   aux: Sequence[Array], out_cols: Sequence[int], scales: DataScales,
                   typical: Array,
                   plan: tuple[list[_Read], list[tuple[int, int]]] | None = None
                   ) -> Array | None:
    """Jacobian (n, k) of the model roll ``x + offset`` with respect to ``theta``.

    Parameters
    ----------
    lib : TermLibrary
    rhs : callable
        :func:`compile_rhs` of ``lib``.
    t, x, v : ndarray (n,)
        Sample instants (s) and the nominal run's roll (rad, without output offsets) and
        roll rate (rad/s).
    states : sequence of ndarray (n,)
        The nominal run's memory states at the sample instants.
    theta : ndarray (k,)
        Coefficients of ``lib``, then phi0, phi_dot0.
    aux : sequence of ndarray (n,)
        Auxiliary channels of ``lib.aux_names()``.
    out_cols : sequence of int
        Coefficients that add to the output (a roll offset): their columns are 1.
    scales : DataScales
        Data scales (finite-difference steps in phi and phi_dot).
    typical : ndarray (k,)
        Typical size of each entry of ``theta`` (steps of the coefficient differences).
    plan : optional
        :func:`delay_plan` of ``lib``, ``t`` and ``theta`` (computed when not given).

    Returns
    -------
    ndarray (n, k), or None where the recurrence does not apply: the per-interval
    expansion would not be accurate (``|A h| > MAX_STEP_NORM``), a delay is too short for
    the blocks (see :func:`delay_plan`), a partial derivative is not finite along the run,
    or the record has fewer than 3 samples.
    """
    n = t.size
    if n < 3:
        return None
    nst = lib.n_states
    d = 2 + nst
    nc = lib.n_params
    k = theta.size
    coef = [float(c) for c in theta[:nc]]
    plan = plan or delay_plan(lib, t, coef)
    if plan is None:
        return None
    reads, blocks = plan
    lines = lib.delay_lines()
    s_hist = [np.asarray(s, dtype=float) for s in states]
    dvals = [read_delayed(t, s_hist[si], coef[cd]) for _ti, si, cd in lines]

    def f(xx: Any, vv: Any, ss: Sequence[Any], dd: Sequence[Any], cc: Sequence[float]
          ) -> Array:
        with np.errstate(all='ignore'):
            r = rhs(xx, vv, list(ss), list(dd), t, cc, aux)
        return np.array([np.broadcast_to(np.asarray(q, dtype=float), (n,)) for q in r])

    amp = scales.phi_amp_rad
    steps = [1e-6 * amp, 1e-6 * scales.rate_amp] + [
        1e-6 * (float(np.max(np.abs(s))) + amp) for s in s_hist]
    zs = [x, v, *s_hist]
    a_ = np.zeros((n, d, d))
    a_[:, 0, 1] = 1.0
    for i in range(d):
        zp = list(zs)
        zm = list(zs)
        zp[i] = zs[i] + steps[i]
        zm[i] = zs[i] - steps[i]
        a_[:, 1:, i] = ((f(zp[0], zp[1], zp[2:], dvals, coef)
                         - f(zm[0], zm[1], zm[2:], dvals, coef)) / (2.0 * steps[i])).T
    g_ = []
    for li, (_ti, si, _cd) in enumerate(lines):
        hd = 1e-6 * (float(np.max(np.abs(s_hist[si]))) + amp)
        dp, dm = list(dvals), list(dvals)
        dp[li] = dvals[li] + hd
        dm[li] = dvals[li] - hd
        g = np.zeros((n, d))
        g[:, 1:] = ((f(x, v, s_hist, dp, coef) - f(x, v, s_hist, dm, coef)) / (2.0 * hd)).T
        g_.append(g)
    b_ = np.zeros((n, d, k))
    for i, part in coef_partials(lambda cc: f(x, v, s_hist, dvals, cc), coef, typical,
                                 out_cols):
        b_[:, 1:, i] = part.T
    for (_ti, si, cd), g in zip(lines, g_):
        sdot = read_delayed(t, np.gradient(s_hist[si], t), coef[cd])
        b_[:, :, cd] -= g * sdot[:, None]
    hs = np.diff(t)
    am = 0.5 * (a_[1:] + a_[:-1])
    if float(np.max(np.abs(am * hs[:, None, None]).sum(axis=2))) > MAX_STEP_NORM:
        return None
    mm, gg = interval_maps(am, hs)
    bb = gg @ (0.5 * (b_[1:] + b_[:-1]))
    # a read inside the current interval takes the interval's start, s_j itself: it is
    # folded into M_j; the other reads are a forcing known before their block
    gds = []
    for rd, g in zip(reads, g_):
        gd = (gg @ (0.5 * (g[1:] + g[:-1]))[:, :, None])[:, :, 0]
        mm[rd.late, :, rd.row] += gd[rd.late]
        gds.append(gd * rd.on[:, None])
    sens = np.zeros((n, d, k))
    sens[0, 0, nc] = 1.0
    sens[0, 1, nc + 1] = 1.0
    for j0, j1 in blocks:
        force = bb[j0:j1].copy()
        for rd, gd in zip(reads, gds):
            if not np.any(rd.on[j0:j1]):
                continue
            i0 = rd.idx[j0:j1]
            wb = rd.w[j0:j1, None]
            sd = (1.0 - wb) * sens[i0, rd.row] + wb * sens[np.minimum(i0 + 1, j0), rd.row]
            force += gd[j0:j1, :, None] * sd[:, None, :]
        sens[j0 + 1:j1 + 1] = _affine_scan(mm[j0:j1], force, sens[j0])
    jac = sens[:, 0, :].copy()
    for i in out_cols:
        jac[:, i] = 1.0
    if not np.all(np.isfinite(jac)):
        return None     # a partial derivative undefined along the run: forward differences
    return jac
