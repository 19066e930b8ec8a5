"""Tests of amphib_rollid.stats against closed forms and seeded simulations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amphib_rollid import stats


def ar1(n: int, rho: float, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    e = rng.normal(size=n)
    x = np.empty(n)
    x[0] = e[0]
    for i in range(1, n):
        x[i] = rho * x[i - 1] + math.sqrt(1 - rho ** 2) * e[i]
    return x


def test_acf_of_ar1_and_band() -> None:
    x = ar1(20000, 0.6, 0)
    r = stats.acf(x, 3)
    assert r[0] == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(r[1:], [0.6, 0.36, 0.216], atol=0.03)
    assert stats.acf_band(400) == pytest.approx(1.959964 / 20.0, rel=1e-5)


def test_ljung_box_accepts_white_noise_and_rejects_ar1() -> None:
    rejections = sum(stats.ljung_box(np.random.default_rng(s).normal(size=1000), 20)[1]
                     < 0.05 for s in range(100))
    assert rejections <= 12  # nominal 5 %
    assert stats.ljung_box(ar1(1000, 0.3, 1), 20)[1] < 1e-6


def ma(n: int, coeffs: list[float], seed: int) -> np.ndarray:
    """A moving average of white noise: a sensor noise coloured over len(coeffs) samples."""
    w = np.random.default_rng(seed).normal(size=n + len(coeffs) - 1)
    return np.convolve(w, coeffs, 'valid')


def test_spaced_lags_pass_a_short_memory_noise_and_keep_its_level() -> None:
    # MA(2) noise (lag-1 correlation 0.54): consecutive lags reject it almost always, lags
    # 5 apart with Bartlett's variance keep the nominal 5 % level
    noise = [ma(2000, [1.0, 0.6, 0.3], s) for s in range(200)]
    consecutive = sum(stats.ljung_box(x, 20)[1] < 0.05 for x in noise)
    spaced = sum(stats.ljung_box(x, 20, step=5)[1] < 0.05 for x in noise)
    assert consecutive > 190
    assert 3 <= spaced <= 20            # binomial(200, 0.05): 10 +- 3
    # white noise: the same level
    white = sum(stats.ljung_box(np.random.default_rng(s).normal(size=2000), 20, step=5)[1]
                < 0.05 for s in range(200))
    assert 3 <= white <= 20


def test_spaced_lags_see_a_smooth_leftover() -> None:
    # a slow oscillation carrying 4 % of the noise variance under MA(2) noise
    t = np.arange(2000) / 100.0
    x = ma(2000, [1.0, 0.6, 0.3], 7)
    x = x / x.std() + 0.2 * math.sqrt(2.0) * np.sin(3.0 * t)
    assert stats.ljung_box(x, 20, step=5)[1] < 1e-4
    with pytest.raises(ValueError, match='lags'):
        stats.ljung_box(x, 200, step=10)
    with pytest.raises(ValueError, match='step'):
        stats.ljung_box(x, 20, step=0)


def test_effective_sample_size_of_ar1() -> None:
    n, rho = 20000, 0.8
    expect = n * (1 - rho) / (1 + rho)
    assert stats.effective_sample_size(ar1(n, rho, 2)) == pytest.approx(expect, rel=0.15)
    white = stats.effective_sample_size(np.random.default_rng(3).normal(size=5000))
    assert white > 0.85 * 5000


def test_information_criteria_and_nested_test() -> None:
    assert stats.aic(2.0, 100, 3) == pytest.approx(100 * math.log(0.02) + 6)
    assert stats.bic(2.0, 100, 3) == pytest.approx(100 * math.log(0.02) + 3 * math.log(100))
    # a real improvement is significant, a chance one is not
    big = stats.nested_test(sse0=2.0, k0=3, sse1=1.0, k1=4, n=500)
    small = stats.nested_test(sse0=1.0010, k0=3, sse1=1.0, k1=4, n=500)
    assert big.significant() and big.delta_bic < 0
    assert not small.significant() and small.delta_bic > 0
    # F-test size: nested linear regressions where the extra regressor is pure noise
    rng = np.random.default_rng(4)
    rej = 0
    for _ in range(200):
        x = rng.normal(size=(80, 3))
        y = x[:, 0] + rng.normal(size=80)
        s0 = np.sum((y - x[:, :1] @ np.linalg.lstsq(x[:, :1], y, rcond=None)[0]) ** 2)
        s1 = np.sum((y - x[:, :2] @ np.linalg.lstsq(x[:, :2], y, rcond=None)[0]) ** 2)
        rej += stats.nested_test(s0, 1, s1, 2, 80).f_p < 0.05
    assert 2 <= rej <= 22
    with pytest.raises(ValueError, match='k1'):
        stats.nested_test(1.0, 3, 1.0, 3, 100)


def test_nrmse_and_relative_error_rate() -> None:
    y = np.array([1.0, -1.0, 0.5, -0.5])
    m = np.array([0.9, -1.1, 0.5, -0.4])
    assert stats.nrmse(y, m) == pytest.approx(math.sqrt(0.03 / 4) / 2.0)
    assert stats.relative_error_rate(y, m) == pytest.approx(0.3 / 3.0)
    with pytest.raises(ValueError):
        stats.nrmse(np.ones(3), np.ones(3))


def test_confusion_probability_is_the_error_of_the_best_test_of_two_known_signals() -> None:
    """Monte Carlo of the likelihood-ratio choice between two known decays in white noise:
    its error rate is Phi(-d/2) at d = ||a - b|| / sigma, and a test fitting one free
    amplitude per hypothesis (less knowledge) errs no less often."""
    rng = np.random.default_rng(11)
    t = np.arange(0.0, 20.0, 0.01)
    a = np.exp(-0.1 * t) * np.cos(3.9 * t)
    b = np.exp(-0.1 * t) * np.cos(3.9 * t + 0.03) * (1.0 - 0.01 * t)
    sigma = 1.0
    for target_d in (1.0, 2.5):
        sigma = float(np.linalg.norm(a - b)) / target_d
        n_trials, err_known, err_fit = 4000, 0, 0
        for i in range(n_trials):
            truth = a if i % 2 else b
            y = truth + rng.normal(0.0, sigma, t.size)
            pick_a = np.sum((y - a) ** 2) < np.sum((y - b) ** 2)
            err_known += bool(pick_a) != bool(i % 2)
            ra = y - a * (y @ a) / (a @ a)
            rb = y - b * (y @ b) / (b @ b)
            err_fit += bool(ra @ ra < rb @ rb) != bool(i % 2)
        p = stats.confusion_probability(target_d)
        tol = 4.0 * math.sqrt(p * (1 - p) / n_trials)
        assert abs(err_known / n_trials - p) < tol, (target_d, err_known, p)
        assert err_fit / n_trials > p - tol
    assert stats.confusion_probability(0.0) == pytest.approx(0.5)
    assert stats.separation_for(0.05) == pytest.approx(3.2897, abs=1e-3)
    assert stats.confusion_probability(stats.separation_for(0.2)) == pytest.approx(0.2)
    with pytest.raises(ValueError):
        stats.confusion_probability(-1.0)
    with pytest.raises(ValueError):
        stats.separation_for(0.7)


def test_band_power_test_is_sized_and_counts_the_fitted_degrees_of_freedom() -> None:
    """White noise: rejections at 5 % near 5 %. After least-squares removal of 6 in-band
    regressors (what a fitted roll model takes), the band keeps 2B - 6 degrees of freedom:
    with them counted the test keeps its size, without them it is conservative."""
    rng = np.random.default_rng(5)
    t = np.arange(2000) / 100.0
    band, ref = (1.5, 4.5), 12.0
    x = np.column_stack([f(w * t) for w in (2.0, 3.0, 4.0) for f in (np.cos, np.sin)])
    rej = {'raw': 0, 'fit_counted': 0, 'fit_uncounted': 0}
    n_trials = 1500
    for _ in range(n_trials):
        e = rng.standard_normal(t.size)
        rej['raw'] += stats.band_power_test(e, 0.01, band, ref)[1] < 0.05
        r = e - x @ np.linalg.lstsq(x, e, rcond=None)[0]
        rej['fit_counted'] += stats.band_power_test(r, 0.01, band, ref, n_fitted=6)[1] < 0.05
        rej['fit_uncounted'] += stats.band_power_test(r, 0.01, band, ref)[1] < 0.05
    tol = 4.0 * math.sqrt(0.05 * 0.95 / n_trials)
    assert abs(rej['raw'] / n_trials - 0.05) < tol, rej
    assert abs(rej['fit_counted'] / n_trials - 0.05) < tol, rej
    assert rej['fit_uncounted'] / n_trials < 0.05 - tol, rej
    # a sinusoid in the band with 40 sigma^2 of energy is found, one above it is not
    s = math.sqrt(2 * 40 / t.size) * np.cos(3.1 * t)
    assert stats.band_power_test(rng.standard_normal(t.size) + s, 0.01, band, ref)[1] < 1e-3
    s_hi = math.sqrt(2 * 40 / t.size) * np.cos(8.0 * t)
    assert stats.band_power_test(rng.standard_normal(t.size) + s_hi, 0.01, band, ref)[1] > 1e-3
    with pytest.raises(ValueError, match='band'):
        stats.band_power_test(np.ones(100), 0.01, (3.0, 2.0), 5.0)
