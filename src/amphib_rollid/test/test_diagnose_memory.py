"""The radiation-memory candidate of diagnose.py reaches its global optimum.

Truth: dyn-roll's hidden-effect generator (``amphib_dynamics.hidden_effects``), written to
MCAP and read back through the loader; the diagnosing code sees only the record.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from amphib_rollid.diagnose import DiagnoseConfig, diagnose
from amphib_rollid.terms import RadiationMemory


def _generated(effect: str, seed: int, noise: float, tmp_path: Path):
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    from amphib_rollid.loaders import load_trial
    path = tmp_path / f'{effect}_{seed}_{noise}.mcap'
    he.make_trial(effect, strength_frac=0.03, noise_deg=noise, seed=seed, out_path=path)
    return load_trial(path), he.generate(effect, strength_frac=0.03, noise_deg=noise,
                                         seed=seed)[1]


def test_memory_kernel_is_passive():
    a_r = RadiationMemory().params[0]
    assert a_r.key == 'a_r' and a_r.lower == 0.0


@pytest.mark.slow
def test_memory_found_where_the_scan_start_kept_the_baseline_stiffness(tmp_path):
    """Seed 6: the kernel moves k/Ix by 2 % and N/Ix by 16 %; a start with the baseline's
    k and N led the refinement to a local optimum and cubic restoring was ranked first."""
    trial, spec = _generated('radiation_memory', 6, 0.02, tmp_path)
    d = diagnose(trial, 'linear', config=DiagnoseConfig(workers=1))
    best = d.candidates[0]
    assert best.effect == 'radiation_memory' and best.significant
    assert d.missing_effect == 'radiation_memory'
    c = spec.coefficients
    assert best.added_params['tau_r'] == pytest.approx(c['tau_r'], rel=0.15)
    assert best.added_params['omega_r'] == pytest.approx(c['omega_r'], rel=0.05)
    assert best.error_over_noise < 1.1


@pytest.mark.slow
def test_wave_is_not_taken_for_an_active_memory_kernel(tmp_path):
    """Seed 1, 0.1 deg: an unconstrained kernel (a_r < 0, tau_r ~ 9 s) mimics the wave."""
    trial, _ = _generated('wave_excitation', 1, 0.1, tmp_path)
    d = diagnose(trial, 'linear', config=DiagnoseConfig(workers=1))
    assert d.candidates[0].effect == 'wave_excitation'
    assert d.missing_effect == 'wave_excitation'
