"""Tests of auxfit.py (noise-free coupling regressors) and its use by the diagnosis.

Truth: dyn-roll's hidden-effect generator (``amphib_dynamics.hidden_effects``), written to
MCAP and read back through the loader; the code under test sees only the recorded
channels. The truth pitch comes from the generator's own record.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from amphib_rollid.auxfit import clean_channels, fit_damped_sinusoids
from amphib_rollid.diagnose import DiagnoseConfig, diagnose


def _trial_and_truth(effect: str, seed: int, noise: float, tmp_path: Path):
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    from amphib_rollid.loaders import load_trial
    rec, _ = he.generate(effect, strength_frac=0.03, noise_deg=noise, seed=seed)
    path = tmp_path / f'{effect}_{seed}_{noise}.mcap'
    he.make_trial(effect, strength_frac=0.03, noise_deg=noise, seed=seed, out_path=path)
    trial = load_trial(path)
    t_rel = float(rec.truth['t_release_s'])
    pitch_true = np.interp(np.asarray(trial.t_s) + t_rel, rec.t_s, rec.pitch_rad)
    return trial, pitch_true


@pytest.mark.parametrize('seed,noise', [(5, 0.02), (2, 0.1)])
def test_recorded_pitch_is_replaced_by_its_ring_down(seed, noise, tmp_path):
    trial, truth = _trial_and_truth('coupling', seed, noise, tmp_path)
    raw = np.asarray(trial.aux['pitch'])
    fit = fit_damped_sinusoids(trial.t_s, raw)
    assert fit.order >= 1 and fit.explains
    err_raw = float(np.std(raw - truth))
    err_fit = float(np.std(fit.fitted - truth))
    # the white noise of the channel (its whole error) is mostly gone
    assert err_fit < 0.25 * err_raw
    # the noise estimate is the generator's white noise (deg -> rad)
    assert fit.noise == pytest.approx(math.radians(noise), rel=0.15)
    cleaned = clean_channels(trial.t_s, trial.aux, ['pitch'])
    np.testing.assert_array_equal(cleaned['pitch'], fit.fitted)
    np.testing.assert_array_equal(cleaned['heave_acc'], trial.aux['heave_acc'])


def test_pure_noise_channel_becomes_constant_and_odd_channel_is_kept():
    rng = np.random.default_rng(3)
    t = np.arange(2000) * 0.01
    noise = rng.normal(0.0, 1e-3, t.size)
    fit = fit_damped_sinusoids(t, noise)
    assert fit.order == 0 and fit.explains
    # a square wave is no sum of a few damped sinusoids: left as measured
    square = np.sign(np.sin(2.0 * t)) + rng.normal(0.0, 1e-3, t.size)
    out = clean_channels(t, {'pitch': noise, 'yaw_rate': square}, ['pitch', 'yaw_rate'])
    assert np.ptp(out['pitch']) == 0.0
    np.testing.assert_array_equal(out['yaw_rate'], square)


def test_order_range_is_enforced():
    with pytest.raises(ValueError, match='max_order'):
        fit_damped_sinusoids(np.arange(100) * 0.01, np.zeros(100), max_order=7)


@pytest.mark.slow
@pytest.mark.parametrize('seed', [5, 7])
def test_coupling_is_not_taken_for_a_wave(seed, tmp_path):
    """Seeds where the noisy pitch regressor lost to a wave term (before auxfit)."""
    trial, _ = _trial_and_truth('coupling', seed, 0.02, tmp_path)
    d = diagnose(trial, 'linear', config=DiagnoseConfig(workers=1))
    assert d.candidates[0].spec == 'coupling[pitch]'
    assert d.missing_effect == 'coupling[pitch]'
    wave = next(c for c in d.candidates if c.effect == 'wave_excitation')
    assert wave.delta_bic > d.candidates[0].delta_bic + 2.0
