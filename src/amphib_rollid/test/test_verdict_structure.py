"""Verdict's test for remaining structure (issue 6: out-of-library effects flagged).

Synthetic residuals come from a known noise sigma and a known leftover oscillation; the
verdict code only sees the residual and the estimated sigma.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from amphib_rollid import stats
from amphib_rollid.diagnose import (
    BAND_P,
    BAND_REFERENCE_FROM,
    ROLL_BAND,
    STRONG_WHITENESS_P,
    Candidate,
    DiagnoseConfig,
    FittedModel,
    _structure_left,
    _tests_words,
    band_p,
    implausible,
    whiteness_p,
)
from amphib_rollid.terms import terms_from_spec


def _fitted(resid: np.ndarray) -> FittedModel:
    lib = terms_from_spec('linear')
    return FittedModel(terms=lib, theta_=np.zeros(lib.n_params + 2),
                       sse=float(resid @ resid), n=resid.size, n_eff=float(resid.size),
                       residual_=resid, nrmse=0.0)


def _residual(extra_over_sigma: float, seed: int = 0) -> tuple[np.ndarray, float]:
    """White noise (sigma 1e-3 rad) plus a slow beat carrying ``extra`` x sigma RMS."""
    sigma = 1.0e-3
    t = np.arange(2000) / 100.0
    rng = np.random.default_rng(seed)
    beat = np.sin(2.9 * t) * np.sin(0.25 * t)
    beat *= extra_over_sigma * sigma / float(np.sqrt(np.mean(beat ** 2)))
    return sigma * rng.standard_normal(t.size) + beat, sigma


def test_structure_left_between_floor_ratio_and_explained_ratio() -> None:
    # total RMS ~ sqrt(1 + 0.66^2) = 1.2 x sigma, a far from white residual: the former test
    # (1.3 x sigma) called this explained, and the verdict named the best candidate
    resid, sigma = _residual(0.66)
    cfg = DiagnoseConfig()
    left, eon, lb_p, _ = _structure_left(_fitted(resid), sigma, cfg)
    assert 1.15 < eon < 1.25 and lb_p < 1e-6
    assert left
    # the same RMS of white noise (an underestimated sigma) is not structure
    white, _ = _residual(0.0)
    left, eon, _, _ = _structure_left(_fitted(1.2 * white), sigma, cfg)
    assert eon > 1.15 and not left


@pytest.mark.parametrize('seed', range(5))
def test_white_noise_at_the_floor_is_not_structure(seed: int) -> None:
    resid, sigma = _residual(0.0, seed)
    left, eon, _, _ = _structure_left(_fitted(resid), sigma, DiagnoseConfig())
    assert eon < 1.1 and not left
    # a leftover of 0.1 sigma RMS (1 % of the noise variance) is within chance
    resid, sigma = _residual(0.1, seed)
    assert not _structure_left(_fitted(resid), sigma, DiagnoseConfig())[0]


@pytest.mark.parametrize('seed', range(3))
def test_an_overwhelmingly_non_white_residual_near_the_floor_is_structure(seed: int) -> None:
    # 1.06 x sigma in all (below floor_ratio), but the beat is far beyond chance (a 3 %
    # out-of-library mode at 0.1 deg noise left eon 1.057 with Ljung-Box p 7e-75)
    resid, sigma = _residual(0.35, seed)
    left, eon, lb_p, _ = _structure_left(_fitted(resid), sigma, DiagnoseConfig())
    assert 1.03 < eon < 1.1 and lb_p < 1e-6
    assert left
    # and so it is where the noise estimate is 8 % too high (the MAD estimate scatters by
    # ~3 %): the smooth leftover's test needs no noise estimate
    left, eon, lb_p, _ = _structure_left(_fitted(resid), 1.08 * sigma, DiagnoseConfig())
    assert eon < 1.0 and left
    # a leftover that is not overwhelmingly coloured stays below it
    resid, sigma = _residual(0.1, seed)
    left, eon, lb_p, _ = _structure_left(_fitted(resid), sigma, DiagnoseConfig())
    assert not left


def test_a_sensor_noise_coloured_over_its_stated_correlation_time_is_not_structure() -> None:
    # MA(2) noise (an output filter, 0.02 s at 100 Hz), sigma known: taken for structure
    # under the default white-noise assumption, not once its correlation time is given
    white_cfg, filt_cfg = DiagnoseConfig(), DiagnoseConfig(noise_corr_s=0.03)
    flagged = {'white': 0, 'filtered': 0}
    for seed in range(20):
        w = np.random.default_rng(seed).standard_normal(2002)
        e = 1.0e-3 * np.convolve(w, [1.0, 0.6, 0.3], 'valid') / math.sqrt(1.45)
        flagged['white'] += _structure_left(_fitted(e), 1.0e-3, white_cfg)[0]
        flagged['filtered'] += _structure_left(_fitted(e), 1.0e-3, filt_cfg)[0]
    assert flagged['white'] == 20 and flagged['filtered'] <= 1
    # the leftover beat still shows with the spaced lags
    resid, sigma = _residual(0.35)
    assert _structure_left(_fitted(resid), sigma, filt_cfg)[0]
    # and with the longest correlation time allowed (lags 1.01 s apart: 19 of them fit in
    # the 20 s record), a large leftover still shows, white noise still passes
    long_cfg = DiagnoseConfig(noise_corr_s=1.0)
    resid, sigma = _residual(0.66)
    assert _structure_left(_fitted(resid), sigma, long_cfg)[0]
    white, sigma = _residual(0.0)
    assert not _structure_left(_fitted(white), sigma, long_cfg)[0]


def _roll_model(resid: np.ndarray, omega: float = 2.9) -> FittedModel:
    """A fitted 'linear' model with natural frequency ``omega`` (its band test's band)."""
    fm = _fitted(resid)
    fm.theta_[1] = omega ** 2                  # k/Ix
    return fm


def test_a_leftover_at_the_roll_frequency_shows_in_the_band_not_in_short_lags() -> None:
    """A decaying oscillation at the roll's own frequency, 0.15 sigma RMS (~45 sigma^2 of
    energy over the record): its autocorrelation over lags of 0.01-0.2 s adds ~20 d^4/n to
    Ljung-Box's statistic (~20, within chance), its power in the roll band adds d^2 to the
    band's (which chance does not give). White noise stays below both levels."""
    sigma = 1.0e-3
    t = np.arange(2000) / 100.0
    flags = {'band': 0, 'lb': 0}
    for seed in range(10):
        rng = np.random.default_rng(100 + seed)
        mode = np.exp(-0.08 * t) * np.cos(2.6 * t + 0.3 * seed)
        mode *= 0.15 * sigma / float(np.sqrt(np.mean(mode ** 2)))
        fm = _roll_model(sigma * rng.standard_normal(t.size) + mode)
        left, eon, lb_p, pb = _structure_left(fm, sigma, DiagnoseConfig())
        assert eon < 1.1                                  # below the floor ratio
        flags['band'] += pb < BAND_P
        flags['lb'] += lb_p < STRONG_WHITENESS_P
        assert left == (pb < BAND_P or lb_p < STRONG_WHITENESS_P)
    assert flags['band'] >= 8 and flags['lb'] <= 1, flags
    assert 'power in the roll band' in _tests_words(lb_p, fm, DiagnoseConfig())
    white = 0
    for seed in range(200):
        e = sigma * np.random.default_rng(seed).standard_normal(2000)
        white += _structure_left(_roll_model(e), sigma, DiagnoseConfig())[0]
    assert white <= 2                            # levels 1e-3 + 1e-4: expected 0.2
    # a noise correlated over a stated time switches the band test off (its reference
    # band would be quieter than the roll band); without a natural frequency it is 1 too
    assert band_p(fm, noise_corr_s=0.03) == 1.0
    assert band_p(_fitted(e)) == 1.0


def test_a_leftover_just_above_the_roll_band_shows_in_the_band_above() -> None:
    """A mode above the roll's (here 1.9 omega_0, outside the roll band 0.5-1.5 omega_0)
    leaves its power where the roll band test does not look: the band above it
    (1.5-2.5 omega_0) flags it, at the same family level; white noise still passes."""
    sigma = 1.0e-3
    w0 = 2.9
    t = np.arange(2000) / 100.0
    band = {'roll': 0, 'both': 0}
    for seed in range(10):
        rng = np.random.default_rng(300 + seed)
        mode = np.exp(-0.08 * t) * np.cos(1.9 * w0 * t + 0.3 * seed)
        mode *= 0.15 * sigma / float(np.sqrt(np.mean(mode ** 2)))
        fm = _roll_model(sigma * rng.standard_normal(t.size) + mode, omega=w0)
        p_roll = stats.band_power_test(fm.residual_, 0.01, (ROLL_BAND[0] * w0, ROLL_BAND[1] * w0),
                                       BAND_REFERENCE_FROM * w0, fm.k)[1]
        band['roll'] += p_roll < BAND_P
        band['both'] += band_p(fm) < BAND_P
        left = _structure_left(fm, sigma, DiagnoseConfig())[0]
        assert left == (band_p(fm) < BAND_P or whiteness_p(fm) < STRONG_WHITENESS_P)
    assert band['roll'] <= 1 and band['both'] >= 8, band
    # the verdict says where the power is: above the roll band, where such a mode rings
    words = _tests_words(whiteness_p(fm), fm, DiagnoseConfig())
    assert 'just above the roll band (1.5-2.5 omega_0' in words, words
    # the two bands together keep the family level: 1e-3 on white noise
    white = sum(band_p(_roll_model(sigma * np.random.default_rng(seed).standard_normal(2000),
                                   omega=w0)) < BAND_P for seed in range(400))
    assert white <= 3                                     # expected 0.4


def test_floor_ratio_range_is_enforced() -> None:
    with pytest.raises(ValueError, match='noise_corr_s'):
        DiagnoseConfig(noise_corr_s=-0.01)
    with pytest.raises(ValueError, match='floor_ratio'):
        DiagnoseConfig(floor_ratio=0.9)
    with pytest.raises(ValueError, match='floor_ratio'):
        DiagnoseConfig(floor_ratio=1.5, explained_ratio=1.3)


def _cand(effect: str, added: dict[str, float], k_ix: float = 0.0) -> Candidate:
    resid, _ = _residual(0.0)
    model = _fitted(resid)
    model.theta_[1] = k_ix                 # k/Ix of 'linear' (for the roll period)
    return Candidate(effect=effect, spec=effect, meaning='', model=model,
                     delta_bic=-30.0, nrmse=0.01, error_fall=0.2, p_value=1e-6,
                     significant=True, misfit_gone=True, error_over_noise=1.0,
                     ljung_box_p=0.5, added_params=added, delta_bic_own=-30.0,
                     n_eff_rank=float(resid.size))


def test_an_active_memory_kernel_is_not_a_physical_explanation() -> None:
    why = implausible(_cand('radiation_memory', {'a_r': -0.015, 'tau_r': 3.2,
                                                 'omega_r': 3.0}))
    assert why is not None and 'active' in why
    assert implausible(_cand('radiation_memory', {'a_r': 0.05, 'tau_r': 1.0,
                                                  'omega_r': 3.0})) is None
    assert implausible(_cand('quadratic_damping', {'d/Ix': -0.5})) is None


def test_a_memory_kernel_that_rings_for_many_periods_is_a_resonance() -> None:
    # roll period 2 s (k/Ix = pi^2): tau_r = 4 s is 2 periods (a radiated wave's memory),
    # 40 s is 20 periods (a lightly damped resonance, e.g. an external wave or second mode)
    k = math.pi ** 2
    for eff in ('radiation_memory', 'delayed_memory'):
        short = {'a_r': 0.1, 'tau_r': 4.0, 'omega_r': 3.1, 'tau_d': 1.0}
        long_ = dict(short, tau_r=40.0)
        assert implausible(_cand(eff, short, k)) is None
        why = implausible(_cand(eff, long_, k))
        assert why is not None and '20 roll periods' in why
        # 3.5 periods: still twice the longest kernel of a radiated wave (damping ratio 0.1)
        assert implausible(_cand(eff, dict(short, tau_r=7.0), k)) is not None


def test_an_implausible_candidate_is_marked_in_the_json_and_the_table() -> None:
    from amphib_rollid.cli.diagnose import diagnosis_lines
    k = math.pi ** 2
    ok = _cand('quadratic_damping', {'d/Ix': 0.1}, k)
    ringing = _cand('delayed_memory', {'a_r': 0.1, 'tau_r': 40.0, 'omega_r': 3.1,
                                       'tau_d': 1.0}, k)
    cands = [ok.to_dict(), ringing.to_dict()]
    assert cands[0]['implausible'] is None
    assert '20 roll periods' in cands[1]['implausible']
    lines = diagnosis_lines({'baseline': {}, 'candidates': cands, 'verdict': {}})
    rows = {ln.split()[1]: ln for ln in lines if ln[:1].isdigit()}
    assert rows['quadratic_damping'].rstrip().endswith(' yes')
    assert rows['delayed_memory'].rstrip().endswith(' yes*')
    note = [ln for ln in lines if ln.strip().startswith('* delayed_memory:')]
    assert len(note) == 1 and '20 roll periods' in note[0] and 'never named' in note[0]


def _memory_model(a_r: float, n_ix: float = 0.1278) -> FittedModel:
    """A fitted 'linear,delayed_memory' model with the kernel the generator drew for
    seed 4 (tau_r 1.614 s, omega_r 3.118 rad/s, tau_d 1.395 s; k/Ix 7.38 1/s^2)."""
    lib = terms_from_spec('linear,delayed_memory')
    p = {'N/Ix': n_ix, 'k/Ix': 7.38, 'a_r': a_r, 'tau_r': 1.614, 'omega_r': 3.118,
         'tau_d': 1.395}
    theta = np.array([p[k] for k in lib.keys] + [0.05, 0.0])
    resid, _ = _residual(0.0)
    return FittedModel(terms=lib, theta_=theta, sse=float(resid @ resid), n=resid.size,
                       n_eff=float(resid.size), residual_=resid, nrmse=0.0)


def test_radiation_damping_is_the_transform_of_the_kernel() -> None:
    from amphib_rollid.terms import DelayedMemory
    coef = [0.4, 1.614, 3.118, 1.395]
    tau = coef[3] + np.linspace(0.0, 60.0, 600001)      # the kernel is 0 before tau_d
    kern = coef[0] * np.exp(-(tau - coef[3]) / coef[1]) * np.cos(coef[2] * (tau - coef[3]))
    for w in (0.0, 1.0, 2.717, 3.118, 6.0):
        brute = float(np.trapezoid(kern * np.cos(w * tau), tau))
        assert DelayedMemory().radiation_damping(w, coef) == pytest.approx(brute, abs=1e-5)


def test_a_delayed_kernel_that_takes_more_damping_than_there_is_is_not_physical() -> None:
    from amphib_rollid.diagnose import net_damping_min
    from amphib_rollid.simulate import Problem, estimate_scales
    added = {'tau_r': 1.614, 'omega_r': 3.118, 'tau_d': 1.395}
    verdicts = {}
    for a_r in (0.1377, 0.487):     # the 3 % and the 10 % kernels of that seed
        model = _memory_model(a_r)
        low = net_damping_min(model)
        assert low is not None
        cand = Candidate(effect='delayed_memory', spec='delayed_memory', meaning='',
                         model=model, delta_bic=-30.0, nrmse=0.01, error_fall=0.2,
                         p_value=1e-6, significant=True, misfit_gone=True,
                         error_over_noise=1.0, ljung_box_p=0.5,
                         added_params=dict(added, a_r=a_r), delta_bic_own=-30.0,
                         n_eff_rank=2000.0)
        verdicts[a_r] = (low, implausible(cand))
        # what the sign means: the free run of the model itself grows when the damping at
        # the roll frequency is negative, and decays when it is positive
        t = np.arange(0.0, 60.0, 0.01)
        prob = Problem(model.terms, t, np.zeros_like(t), {}, 2,
                       estimate_scales(t, 0.05 * np.cos(2.7 * t)))
        y, _ = prob.simulate(model.theta_)
        early, late = np.max(np.abs(y[t < 10.0])), np.max(np.abs(y[t > 50.0]))
        at_roll = 2 * 0.1278 + _kernel_damping(a_r, added, math.sqrt(7.38))
        assert (late > early) == (at_roll < 0.0)
    (low3, why3), (low10, why10) = verdicts[0.1377], verdicts[0.487]
    assert low3[0] > 0.0 and why3 is None
    assert low10[0] < 0.0 and why10 is not None and 'roll up by itself' in why10
    assert 2.0 < low10[1] < 3.5         # near the roll frequency (2.72 rad/s)


def _kernel_damping(a_r: float, added: dict[str, float], w: float) -> float:
    from amphib_rollid.terms import DelayedMemory
    return float(DelayedMemory().radiation_damping(
        w, [a_r, added['tau_r'], added['omega_r'], added['tau_d']]))


def test_the_near_floor_words_follow_the_floor_ratio_and_the_noise_corr() -> None:
    """An unexplained leftover within ``floor_ratio`` of the floor is called too small to
    attribute, with what to check (``--noise-corr``, given or not; the ladder only where a
    candidate was significant); above it the verdict's former closing sentence stands."""
    from amphib_rollid.diagnose import _near_floor, _outside  # noqa: PLC0415
    cfg = DiagnoseConfig()
    words = _near_floor(1.08, cfg)
    assert words.startswith('the remaining misfit is 1.08x the noise floor: too small to '
                            'attribute; check --noise-corr if the sensor filters its output')
    assert 'rollid ladder' in words and 'rollid ladder' not in _near_floor(1.08, cfg, False)
    assert _near_floor(cfg.floor_ratio + 0.01, cfg) == ''
    assert _near_floor(1.15, DiagnoseConfig(floor_ratio=1.2)) != ''
    assert '--noise-corr (0.03 s)' in _near_floor(1.0, DiagnoseConfig(noise_corr_s=0.03))
    assert _outside('') == ('Something outside the library is missing (e.g. a second '
                            'coupled mode).')
    assert _outside(words) == f'Something outside the library may be missing, but {words}.'
