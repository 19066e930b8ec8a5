"""Tests of amphib_rollid.model.RollDecayModel.

Truth trajectories come from scipy's solve_ivp of the ODE written in this file (never from
amphib_rollid's RK4 loop), with seeded Gaussian sensor noise.
"""

from __future__ import annotations

from collections.abc import Callable
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.stats import t as stats_t

from amphib_rollid import stats
from amphib_rollid.model import RollDecayModel, eq12_predict, one_step_predict
from amphib_rollid.terms import TermLibrary, terms_from_spec

# The shared data sit beside the repository (CI copies shared/ next to its clone).
KVLCC2 = (Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'kvlcc2-roll-decay'
          / 'model_test_21337.csv')
NOISE = math.radians(0.05)


def truth(t: np.ndarray, phi0: float, *, N: float = 0.0, k: float = 9.0, d: float = 0.0,
          e: float = 0.0, p: float = 0.0, phi_dot0: float = 0.0,
          extra: Callable[[float, float, float], float] | None = None) -> np.ndarray:
    """Eq. (10) integrated by solve_ivp (DOP853, tight tolerances)."""
    def rhs(tt: float, s: np.ndarray) -> list[float]:
        x, v = s
        acc = -2 * N * v - d * abs(v) * v - e * v ** 3 - k * x - p * x * abs(x)
        if extra is not None:
            acc += extra(tt, x, v)
        return [v, acc]
    sol = solve_ivp(rhs, (t[0], t[-1]), [phi0, phi_dot0], t_eval=t, method='DOP853',
                    rtol=1e-11, atol=1e-13)
    return np.asarray(sol.y[0])


def noisy(y: np.ndarray, seed: int, sd: float = NOISE) -> np.ndarray:
    return y + np.random.default_rng(seed).normal(0.0, sd, y.size)


T30 = np.arange(0.0, 30.0, 0.01)


def test_eq10_reduces_to_eq12_when_d_e_p_are_zero() -> None:
    rng = np.random.default_rng(0)
    t = np.cumsum(rng.uniform(0.009, 0.011, 200))
    phi = rng.uniform(-0.1, 0.1, 200)
    phi_dot = rng.uniform(-0.3, 0.3, 200)
    lib = terms_from_spec('paper')
    n_ix, k_ix = 0.07, 8.5
    coef = {'N/Ix': n_ix, 'd/Ix': 0.0, 'e/Ix': 0.0, 'k/Ix': k_ix, 'p/Ix': 0.0}
    eq10 = one_step_predict(lib, [coef[k] for k in lib.keys], t, phi, phi_dot)
    eq12 = eq12_predict(phi, phi_dot, np.diff(t), 2.0 * n_ix, k_ix)
    np.testing.assert_allclose(eq10, eq12, rtol=1e-13, atol=1e-15)
    # and eq. (10) is not eq. (12) once d is switched on (the test can fail)
    coef['d/Ix'] = 0.5
    eq10d = one_step_predict(lib, [coef[k] for k in lib.keys], t, phi, phi_dot)
    assert np.max(np.abs(eq10d - eq12)) > 1e-4
    # eq. (10) term by term, written out as in the paper
    dt = np.diff(t)
    x, v = phi[:-1], phi_dot[:-1]
    paper = ((1 - 2 * n_ix * dt) * v - dt * 0.5 * np.abs(v) * v - dt * k_ix * x)
    np.testing.assert_allclose(eq10d, paper, rtol=1e-12, atol=1e-15)


def test_linear_model_recovers_n_and_k_within_2_percent() -> None:
    y = noisy(truth(T30, 0.12, N=0.04, k=9.0), seed=1)
    m = RollDecayModel('linear', optimizer='fast').fit(T30, y)
    assert m.params_['N/Ix'] == pytest.approx(0.04, rel=0.02)
    assert m.params_['k/Ix'] == pytest.approx(9.0, rel=0.02)
    assert math.radians(m.metrics_.rmse_deg) <= 1.2 * NOISE
    assert m.natural_period_s() == pytest.approx(2 * math.pi / math.sqrt(m.params_['k/Ix']))
    zeta = m.params_['N/Ix'] / math.sqrt(m.params_['k/Ix'])
    assert m.damping_ratio(0.05) == pytest.approx(zeta, rel=1e-6)


def test_nonlinear_model_recovers_d_and_p_within_10_percent() -> None:
    # quadratic damping and quadratic restoring carrying a clear share of the moment
    y = noisy(truth(T30, 0.15, N=0.02, d=1.0, k=9.0, p=6.0), seed=2)
    lib = terms_from_spec('linear_damping,quadratic_damping,linear_restoring,'
                          'quadratic_restoring')
    m = RollDecayModel(lib, optimizer='fast').fit(T30, y)
    assert m.params_['N/Ix'] == pytest.approx(0.02, rel=0.02)
    assert m.params_['k/Ix'] == pytest.approx(9.0, rel=0.02)
    assert m.params_['d/Ix'] == pytest.approx(1.0, rel=0.10)
    assert m.params_['p/Ix'] == pytest.approx(6.0, rel=0.10)
    assert math.radians(m.metrics_.rmse_deg) <= 1.2 * NOISE
    # the paper's model on the same data: d/e are correlated, but the fit is as good
    mp = RollDecayModel('paper', optimizer='fast').fit(T30, y)
    assert math.radians(mp.metrics_.rmse_deg) <= 1.2 * NOISE
    assert mp.metrics_.rer_model < mp.metrics_.rer_linear


def test_metrics_follow_their_definitions() -> None:
    y = noisy(truth(T30, 0.1, N=0.05, k=6.0, d=0.6), seed=3)
    m = RollDecayModel('paper', optimizer='fast').fit(T30, y)
    free = m.predict(T30)
    r = y - free
    assert m.metrics_.nrmse == pytest.approx(np.sqrt(np.mean(r ** 2)) / (y.max() - y.min()),
                                             rel=1e-9)
    assert m.metrics_.rmse_deg == pytest.approx(math.degrees(np.sqrt(np.mean(r ** 2))),
                                                rel=1e-9)
    n, k = y.size, 7
    assert m.metrics_.k == k and m.metrics_.n == n
    assert m.metrics_.aic == pytest.approx(n * math.log(np.sum(r ** 2) / n) + 2 * k, rel=1e-9)
    assert m.metrics_.bic == pytest.approx(n * math.log(np.sum(r ** 2) / n)
                                           + k * math.log(n), rel=1e-9)
    assert m.metrics_.rer_model == pytest.approx(np.sum(np.abs(r)) / np.sum(np.abs(y)),
                                                 rel=1e-9)
    lin = RollDecayModel('linear', optimizer='fast').fit(T30, y)
    assert m.metrics_.rer_linear == pytest.approx(lin.metrics_.rer_model, rel=1e-6)
    assert m.cost_ == pytest.approx(0.5 * np.sum(r ** 2), rel=1e-9)


def test_simulate_predict_equation_and_to_dict() -> None:
    y = noisy(truth(T30, 0.1, N=0.03, k=9.0), seed=4)
    m = RollDecayModel('linear', optimizer='fast').fit(T30, y)
    phi, phi_dot = m.simulate(T30, *m.x0_)
    np.testing.assert_allclose(phi, m.predict(T30))
    assert phi_dot.shape == phi.shape
    late = m.predict(T30[500:])
    np.testing.assert_allclose(late, phi[500:], atol=1e-12)
    eq = m.equation()
    assert eq.startswith('phi_ddot = ') and f"{m.params_['k/Ix']:.5g}" in eq
    d = m.to_dict()
    for key in ('terms', 'params', 'ci', 'metrics', 'x0', 'optimizer'):
        assert key in d
    assert set(d['params']) == {'N/Ix', 'k/Ix'}
    assert {'nrmse', 'rmse_deg', 'aic', 'bic'} <= set(d['metrics'])
    lo, hi = d['ci']['k/Ix']
    assert lo < d['params']['k/Ix'] < hi


def test_quadratic_damping_ratio_grows_with_amplitude_as_equivalent_linearisation() -> None:
    y = noisy(truth(T30, 0.15, N=0.02, d=1.0, k=9.0), seed=5)
    m = RollDecayModel('linear_damping,quadratic_damping,linear_restoring',
                       optimizer='fast').fit(T30, y)
    n_ix, d_ix, k_ix = m.params_['N/Ix'], m.params_['d/Ix'], m.params_['k/Ix']
    w = math.sqrt(k_ix)
    for a in (0.02, 0.1):
        expect = (2 * n_ix + 8.0 / (3.0 * math.pi) * d_ix * w * a) / (2 * w)
        assert m.damping_ratio(a) == pytest.approx(expect, rel=1e-3)


def test_warm_start_never_makes_the_fit_worse() -> None:
    t = T30[:2000]
    pitch = 0.02 * np.sin(0.7 * t)
    y = noisy(truth(t, 0.12, N=0.03, k=9.0, d=0.8, p=3.0,
                    extra=lambda tt, x, v: 1.0 * 0.02 * math.sin(0.7 * tt)), seed=6)
    base = RollDecayModel('linear', optimizer='fast').fit(t, y, aux={'pitch': pitch})
    for extra in ('quadratic_damping', 'cubic_restoring', 'roll_offset', 'coupling[pitch]',
                  'coulomb_friction'):
        m = RollDecayModel(f'linear,{extra}', optimizer='fast')
        m.fit(t, y, aux={'pitch': pitch}, warm_start=base)
        assert m.cost_ <= base.cost_ * (1 + 1e-12), extra
        base2 = m
        m2 = RollDecayModel(f'paper,{extra}', optimizer='fast')
        m2.fit(t, y, aux={'pitch': pitch}, warm_start=base2)
        assert m2.cost_ <= base2.cost_ * (1 + 1e-12), extra


def test_duplicated_effect_is_reported_as_not_identifiable() -> None:
    from dataclasses import dataclass

    from amphib_rollid.terms import ParamDef, Term

    @dataclass(frozen=True)
    class Twin(Term):
        name: str = 'twin_damping'
        symbol: str = '-(t/Ix)*phi_dot'
        meaning: str = 'a copy of linear damping'
        params: tuple = (ParamDef('t/Ix', '1/s', 0.0, 10.0, 0.0),)

        def accel(self, phi, phi_dot, t, coef, aux, state):  # type: ignore[no-untyped-def]
            return -coef[0] * phi_dot

    y = noisy(truth(T30[:1500], 0.1, N=0.03, k=9.0), seed=7)
    lib = terms_from_spec('linear') + Twin()
    assert isinstance(lib, TermLibrary)
    m = RollDecayModel(lib, optimizer='fast').fit(T30[:1500], y)
    assert any('not separately identifiable' in w and 'N/Ix' in w and 't/Ix' in w
               for w in m.warnings_)
    clean = RollDecayModel('linear', optimizer='fast').fit(T30[:1500], y)
    assert not any('identifiable' in w for w in clean.warnings_)


def test_bad_input_raises_value_error() -> None:
    with pytest.raises(ValueError, match='optimizer'):
        RollDecayModel('linear', optimizer='newton')
    m = RollDecayModel('linear')
    with pytest.raises(ValueError, match='finite'):
        m.fit(T30[:100], np.full(100, np.nan))
    with pytest.raises(ValueError, match='increasing'):
        m.fit(T30[:100][::-1], np.sin(T30[:100]))
    with pytest.raises(ValueError, match='auxiliary'):
        RollDecayModel('linear,coupling[pitch]').fit(T30[:100], np.sin(T30[:100]))
    with pytest.raises(ValueError, match='not fitted'):
        RollDecayModel('linear').equation()
    # data/spec errors are also RollIdError: the CLI prints them as one line
    from amphib_rollid.errors import RollIdError
    with pytest.raises(RollIdError, match='auxiliary'):
        RollDecayModel('linear,coupling[pitch]').fit(T30[:100], np.sin(T30[:100]))
    with pytest.raises(RollIdError, match='unknown term'):
        terms_from_spec('paper,no_such_term')


def _kvlcc2_window() -> tuple[np.ndarray, np.ndarray]:
    """Minimal read of the real record: the 30 s after release (largest |phi| near 24.9 s),
    offset = mean of the last 20 s (model at rest)."""
    data = np.loadtxt(KVLCC2, delimiter=',', skiprows=1, usecols=(0, 4))
    t, phi = data[:, 0], data[:, 1]
    near = (t > 24.0) & (t < 26.0)
    i_rel = np.flatnonzero(near)[np.argmax(np.abs(phi[near]))]
    offset = float(np.mean(phi[t > t[-1] - 20.0]))
    sel = (t >= t[i_rel]) & (t <= t[i_rel] + 30.0)
    return t[sel] - t[i_rel], phi[sel] - offset


def test_kvlcc2_real_record_nrmse_eq9_and_eq10() -> None:
    t, phi = _kvlcc2_window()
    assert 2900 < t.size < 3100
    lin = RollDecayModel('linear', optimizer='fast').fit(t, phi)
    assert lin.metrics_.nrmse <= 0.0095
    pap = RollDecayModel('paper', optimizer='fast').fit(t, phi, warm_start=lin)
    assert pap.metrics_.nrmse <= 0.0081
    for key in ('N/Ix', 'd/Ix', 'e/Ix'):
        assert pap.params_[key] >= 0.0
    assert lin.params_['N/Ix'] >= 0.0
    assert pap.metrics_.rer_model < pap.metrics_.rer_linear
    assert pap.metrics_.nrmse == pytest.approx(stats.nrmse(phi, pap.predict(t)), rel=1e-9)


def test_start_values_and_contributions() -> None:
    t = T30[:2000]
    wave = (0.05, 2.2, 0.4)

    def forcing(tt: float, x: float, v: float) -> float:
        return wave[0] * math.cos(wave[1] * tt + wave[2])
    y = noisy(truth(t, 0.1, N=0.02, k=9.0, extra=forcing), seed=8)
    m = RollDecayModel('linear,wave_excitation', optimizer='fast')
    m.fit(t, y, start={'omega_w': 2.1, 'A_w': 0.02})
    assert m.params_['omega_w'] == pytest.approx(2.2, rel=0.01)
    assert m.params_['A_w'] == pytest.approx(0.05, rel=0.1)
    assert math.radians(m.metrics_.rmse_deg) <= 1.2 * NOISE
    parts = m.contributions()
    phi, phi_dot = m.simulate(t, *m.x0_)
    np.testing.assert_allclose(parts['linear_damping'], -2 * m.params_['N/Ix'] * phi_dot)
    np.testing.assert_allclose(parts['linear_restoring'], -m.params_['k/Ix'] * phi)
    with pytest.raises(ValueError, match='unknown key'):
        RollDecayModel('linear').fit(t, y, start={'q/Ix': 1.0})


def test_score_on_a_validation_window() -> None:
    y = noisy(truth(T30, 0.12, N=0.03, k=9.0, d=0.8), seed=9)

    class _W:
        def __init__(self, a: int, b: int) -> None:
            self.t_s, self.phi, self.aux = T30[a:b], y[a:b], {}
    lin = RollDecayModel('linear', optimizer='fast').fit(_W(0, 1500))
    quad = RollDecayModel('linear_damping,quadratic_damping,linear_restoring',
                          optimizer='fast').fit(_W(0, 1500))
    # trained on the first 15 s, scored on the last 15 s: the right model extrapolates
    assert quad.score(_W(1500, 3000)) < 0.5 * lin.score(_W(1500, 3000))
    assert quad.score(_W(0, 1500)) == pytest.approx(quad.metrics_.nrmse, rel=1e-9)


def test_a_coefficient_the_fit_does_not_depend_on_gets_no_false_precision() -> None:
    from dataclasses import dataclass

    from amphib_rollid.terms import ParamDef, Term

    @dataclass(frozen=True)
    class Dead(Term):
        name: str = 'dead'
        symbol: str = '0*z'
        meaning: str = 'a term with no effect'
        params: tuple = (ParamDef('z', '1', -1.0, 1.0, 0.0),)

        def code(self, c, s, a):  # type: ignore[no-untyped-def]
            return '0.0'

    y = noisy(truth(T30[:1000], 0.1, N=0.03, k=9.0), seed=10)
    m = RollDecayModel(terms_from_spec('linear') + Dead(), optimizer='fast').fit(T30[:1000], y)
    assert m.ci_['z'] == (-1.0, 1.0)
    assert any('z is not identifiable' in w for w in m.warnings_)
    lo, hi = m.ci_['k/Ix']
    assert hi - lo < 0.1  # the others keep their intervals


# --- damping ratio with its interval (delta method), B_eq/I, state_at -----------------------

def _paper_zeta_beq(par: dict[str, float], amp: float) -> tuple[float, float]:
    """Closed-form equivalent linearisation of eq. (10) (written here, not rollid's numeric
    one): ``k_eq = k + (8/(3 pi)) p A``,
    ``c_eq = 2N + (8/(3 pi)) omega A d + (3/4) omega^2 A^2 e``, ``zeta = c_eq / (2 omega)``;
    returns ``(zeta, c_eq)``."""
    c8 = 8.0 / (3.0 * math.pi)
    w = math.sqrt(par['k/Ix'] + c8 * par['p/Ix'] * amp)
    c_eq = 2.0 * par['N/Ix'] + c8 * w * amp * par['d/Ix'] + 0.75 * w * w * amp * amp * par['e/Ix']
    return c_eq / (2.0 * w), c_eq


def test_damping_ratio_ci_is_the_delta_method_on_cov() -> None:
    y = noisy(truth(T30, 0.15, N=0.02, d=0.4, e=0.3, k=9.0, p=2.0), seed=21)
    m = RollDecayModel('paper', optimizer='fast').fit(T30, y)
    keys = list(m.terms.keys)
    assert not np.any(m.unidentifiable_)
    cov = m.cov_[:len(keys), :len(keys)]
    tq = float(stats_t.ppf(0.975, m.metrics_.n_eff - m.metrics_.k))
    amps = np.radians([3.0, 6.0, 8.5])
    z, lo, hi = m.damping_ratio_ci(amps)
    b, blo, bhi = m.equivalent_damping_ci(amps)
    assert z.shape == lo.shape == hi.shape == (3,)
    rng = np.random.default_rng(5)
    draws = rng.multivariate_normal(m.theta_[:len(keys)], cov, size=4000)
    for j, a in enumerate(amps.tolist()):
        z_cf, b_cf = _paper_zeta_beq(m.params_, a)
        assert z[j] == pytest.approx(z_cf, rel=1e-6)
        assert z[j] == m.damping_ratio(a)
        assert b[j] == pytest.approx(b_cf, rel=1e-6)
        # analytic gradient of the closed form (central differences of it, step 1e-7 rel)
        for which, (val, low, high) in enumerate(((z, lo, hi), (b, blo, bhi))):
            g = np.zeros(len(keys))
            for i, key in enumerate(keys):
                dp, dm = dict(m.params_), dict(m.params_)
                step = 1e-7 * max(abs(m.params_[key]), 1e-3)
                dp[key] += step
                dm[key] -= step
                g[i] = (_paper_zeta_beq(dp, a)[which] - _paper_zeta_beq(dm, a)[which]) \
                    / (2 * step)
            half = tq * math.sqrt(g @ cov @ g)
            assert high[j] - val[j] == pytest.approx(half, rel=1e-4)
            assert val[j] - low[j] == pytest.approx(half, rel=1e-4)
            # Monte-Carlo propagation of the same covariance through the closed form
            mc = np.array([_paper_zeta_beq(dict(zip(keys, d)), a)[which] for d in draws])
            assert np.std(mc) * tq == pytest.approx(half, rel=0.06)
    # scalar in, floats out; a wider level gives a wider interval
    z1, lo1, hi1 = m.damping_ratio_ci(float(amps[1]))
    assert isinstance(z1, float) and z1 == pytest.approx(z[1])
    _, lo99, hi99 = m.damping_ratio_ci(float(amps[1]), level=0.99)
    assert hi99 - lo99 > hi1 - lo1
    for bad in (0.0, -0.1, float('nan'), [0.1, float('inf')]):
        with pytest.raises(ValueError, match='amplitude_rad'):
            m.damping_ratio_ci(bad)
    with pytest.raises(ValueError, match='level'):
        m.damping_ratio_ci(0.1, level=1.0)
    # eq. (9): B_eq/I is 2 N/Ix at every amplitude, its interval twice N/Ix's
    lin = RollDecayModel('linear', optimizer='fast').fit(T30, y)
    n_lo, n_hi = lin.ci_['N/Ix']
    for a in (0.02, 0.1):
        assert lin.equivalent_damping_ci(a) == pytest.approx(
            (2 * lin.params_['N/Ix'], 2 * n_lo, 2 * n_hi), rel=1e-6)


def _tank_decay(seed: int, heel_deg: float, duration_s: float, **effects: float
                ) -> tuple[np.ndarray, np.ndarray, dict]:
    """A virtual tank test (amphib_dynamics' truth and MTi model, which rollid never sees):
    the MTi roll from the release, offset = mean before the push."""
    from amphib_dynamics import roll, tank  # noqa: PLC0415  (only these tests need it)

    cfg = tank.TankTestConfig(scheme='a', heel0_deg=heel_deg, duration_s=duration_s,
                              seed=seed, effects=roll.RollEffects.linear(**effects))
    rec = tank.run_tank_test(cfg)
    phi = np.radians(rec.euler_deg[:, 0])
    offset = float(np.mean(phi[rec.t_s < cfg.rest_s]))
    sel = rec.t_s >= rec.truth['t_release_s'] - 1e-9
    return rec.t_s[sel] - rec.t_s[sel][0], phi[sel] - offset, rec.truth


def test_damping_ratio_ci_covers_the_tank_truth_at_the_nominal_rate() -> None:
    """60 seeded tank trials (linear + quadratic damping, linear restoring: the form of the
    fitted library), zeta(A) of the truth at 1.5, 3 and 4.5 deg (within the 5 deg decay):
    measured coverage 94.4 % (170/180) of the 95 % intervals; the standardised errors have
    sd 0.91-1.12 per amplitude (white MTi noise, n_eff ~ n)."""
    lib = 'linear_damping,quadratic_damping,linear_restoring'
    amps = np.radians([1.5, 3.0, 4.5])
    hits, zs = [], []
    for seed in range(60):
        t, y, tr = _tank_decay(seed, 5.0, 20.0, quadratic_damping_scale=1.0,
                               linear_damping_scale=0.2)
        m = RollDecayModel(lib, optimizer='fast', linear_reference=False).fit(t, y)
        w = math.sqrt(tr['k_ix'])
        z_true = (tr['c_ix'] + 8.0 / (3.0 * math.pi) * w * amps * tr['d_ix']) / (2.0 * w)
        z, lo, hi = m.damping_ratio_ci(amps)
        hits.append((lo <= z_true) & (z_true <= hi))
        zs.append((z - z_true) / ((hi - lo) / 2.0 / 1.96))
    cover = float(np.mean(hits))
    assert 0.89 <= cover <= 0.99, cover
    sd = np.std(np.array(zs), axis=0)
    assert np.all((sd > 0.75) & (sd < 1.3)), sd


def test_state_at_follows_the_free_run() -> None:
    y = noisy(truth(T30, 0.12, N=0.03, k=9.0, d=0.8), seed=22)
    m = RollDecayModel('linear_damping,quadratic_damping,linear_restoring,roll_offset',
                       optimizer='fast').fit(T30, y + 0.01)
    assert m.state_at(m.t0_) == m.x0_
    pred = m.predict(T30)
    for i in (1, 250, 1789, T30.size - 1):
        phi, _ = m.state_at(float(T30[i]))
        assert phi + m.params_['b'] == pytest.approx(pred[i], abs=1e-12)
    # beyond the window the run goes on at the sampling step: its rate at a peak is ~0
    phi_far, v_far = m.state_at(31.0)
    assert math.isfinite(phi_far) and math.isfinite(v_far)
    with pytest.raises(ValueError, match='t_s'):
        m.state_at(-1.0)
