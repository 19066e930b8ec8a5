"""Tests of failures.py: the misfit localised on synthetic decays from a truth ODE.

The truth (scipy solve_ivp of a nonlinear roll equation) is generated here; the code under
test only sees the sampled, noisy roll and a linear model's free run fitted to it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import least_squares

from amphib_rollid import failures as fl

W0 = 2.0 * math.pi / 1.6      # rad/s, roll natural frequency of the fixture
DT = 0.01


def _truth(extra, t_end=20.0, phi0=0.10472, aux=None):
    t = np.arange(0.0, t_end, DT)

    def rhs(tt, s):
        x, v = s
        a = -2 * 0.04 * v - W0 ** 2 * x + extra(x, v, tt)
        return [v, a]

    sol = solve_ivp(rhs, (0, t[-1]), [phi0, 0.0], t_eval=t, rtol=1e-10, atol=1e-12)
    return t, sol.y[0]


def _linear(t, n, k, x0, v0):
    sol = solve_ivp(lambda tt, s: [s[1], -2 * n * s[1] - k * s[0]], (0, t[-1]), [x0, v0],
                    t_eval=t, rtol=1e-9, atol=1e-12)
    return sol.y[0]


def _fit_linear(t, y):
    def res(p):
        return _linear(t, p[0], p[1], p[2], p[3]) - y
    r = least_squares(res, [0.05, W0 ** 2, y[0], 0.0], x_scale=[0.05, 10, 0.1, 0.1])
    return _linear(t, *r.x), r.x


def test_noise_sigma_recovers_white_noise_on_a_decay():
    rng = np.random.default_rng(1)
    t, y = _truth(lambda x, v, tt: 0.0)
    for sig in (math.radians(0.01), math.radians(0.05)):
        est = fl.noise_sigma(y + rng.normal(0, sig, y.size))
        assert abs(est / sig - 1.0) < 0.1


def test_noise_sigma_of_a_filtered_noise_needs_its_correlation_time():
    # MA(2) noise (correlated over 2 samples, unit variance) on a decay
    t, y = _truth(lambda x, v, tt: 0.0)
    w = np.random.default_rng(4).standard_normal(y.size + 2)
    sig = math.radians(0.05)
    e = sig * np.convolve(w, [1.0, 0.6, 0.3], 'valid') / math.sqrt(1.45)
    assert fl.noise_sigma(y + e) < 0.7 * sig          # neighbours share the noise
    step = fl.noise_step(t, 0.02)
    assert step == 3
    assert abs(fl.noise_sigma(y + e, step) / sig - 1.0) < 0.1
    assert fl.noise_step(t, 0.0) == 1


def test_quadratic_damping_is_the_shape_of_the_residual_moment():
    rng = np.random.default_rng(2)
    t, y = _truth(lambda x, v, tt: -1.5 * abs(v) * v)
    y = y + rng.normal(0, math.radians(0.01), y.size)
    ym, p = _fit_linear(t, y)
    xs, vs, acc = fl.smooth_derivatives(t, y, 1.6)
    moment = acc - (-2 * p[0] * vs - p[1] * xs)
    f = fl.localise(t, y, ym, moment=moment, states=(xs, vs))
    corr = f.phase_plane['correlations']
    assert f.phase_plane['best_shape'] in ('absv_v', 'v3', 'sign_v')
    assert corr['absv_v'] < -0.3          # moment is -(d)|v|v: negative correlation
    assert abs(corr['absv_v']) > abs(corr['x3'])
    # the linear model misses amplitude-dependent damping: the error is not uniform in time
    assert f.overall['error_over_noise'] > 3.0
    assert not f.whiteness['white']


def test_cubic_restoring_shows_period_changing_with_amplitude():
    rng = np.random.default_rng(3)
    t, y = _truth(lambda x, v, tt: -60.0 * x ** 3, phi0=math.radians(12.0))
    y = y + rng.normal(0, math.radians(0.01), y.size)
    ym, _ = _fit_linear(t, y)
    f = fl.localise(t, y, ym)
    fr = f.frequency
    amp = np.array(fr['amplitude_deg'])
    per = np.array(fr['period_measured_s'])
    assert amp.size >= 5
    # stiffening: larger amplitude, shorter period; the linear model's period is constant
    assert np.corrcoef(amp, per)[0, 1] < -0.8
    pm = np.array(fr['period_model_s'])
    ok = np.isfinite(pm)
    assert np.ptp(pm[ok]) < 0.3 * np.ptp(per)
    assert f.phase_plane['best_shape'] in ('x3', 'absx_x')


def test_a_correct_model_leaves_white_residual_at_the_noise_floor():
    rng = np.random.default_rng(4)
    t, y0 = _truth(lambda x, v, tt: 0.0)
    sig = math.radians(0.02)
    y = y0 + rng.normal(0, sig, y0.size)
    f = fl.localise(t, y, y0)
    assert f.whiteness['white']
    assert 0.9 < f.overall['error_over_noise'] < 1.1
    assert f.time['worst_cycles'] == []


def test_residual_correlates_with_the_aux_channel_that_drives_it():
    rng = np.random.default_rng(5)
    t = np.arange(0.0, 20.0, DT)
    pitch = 0.02 * np.sin(2 * math.pi * 0.37 * t + 0.3) * np.exp(-0.05 * t)
    t, y = _truth(lambda x, v, tt: 4.0 * 0.02 * math.sin(2 * math.pi * 0.37 * tt + 0.3)
                  * math.exp(-0.05 * tt))
    y = y + rng.normal(0, math.radians(0.01), y.size)
    ym, _ = _fit_linear(t, y)
    unrelated = 0.02 * rng.normal(size=t.size)
    f = fl.localise(t, y, ym, aux={'pitch': pitch, 'heave_acc': unrelated})
    assert f.aux['pitch']['significant']
    assert not f.aux['heave_acc']['significant']


def test_effective_n_of_ar1_noise():
    rng = np.random.default_rng(6)
    rho = 0.8
    e = rng.normal(size=20000)
    x = np.empty_like(e)
    x[0] = e[0]
    for i in range(1, e.size):
        x[i] = rho * x[i - 1] + e[i]
    want = e.size * (1 - rho) / (1 + rho)
    assert abs(fl.effective_n(x) / want - 1.0) < 0.2
    assert abs(fl.effective_n(e) / e.size - 1.0) < 0.1


def test_cycles_cover_the_decay_and_to_dict_is_json():
    import json
    rng = np.random.default_rng(7)
    t, y = _truth(lambda x, v, tt: -1.5 * abs(v) * v)
    y = y + rng.normal(0, math.radians(0.01), y.size)
    ym, _ = _fit_linear(t, y)
    f = fl.localise(t, y, ym, segments=[(0.0, 5.0), (5.0, 20.0)])
    n_cyc = len(f.cycles)
    assert 10 <= n_cyc <= 14      # 20 s / 1.6 s period
    assert len(f.segments) == 2
    d = json.loads(json.dumps(f.to_dict()))
    assert d['overall']['nrmse'] > 0
    assert 'residual' in f.summary()
