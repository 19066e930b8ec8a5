"""Hidden-effect bench, truth side: model error against the noise-free roll (issue 6)."""

from __future__ import annotations

import importlib.util
import math
from pathlib import Path
import sys
from types import ModuleType

import numpy as np
import pytest

from amphib_dynamics.hidden_effects import generate
from amphib_dynamics.tank import write_mcap
from amphib_rollid.loaders import load_trial

ROOT = Path(__file__).resolve().parents[3]


def _bench() -> ModuleType:
    path = ROOT / 'scripts' / 'bench_hidden_effects.py'
    spec = importlib.util.spec_from_file_location('bench_hidden_effects', path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules['bench_hidden_effects'] = mod
    spec.loader.exec_module(mod)
    return mod


def test_clean_truth_is_the_noise_free_roll_on_the_trial_samples(tmp_path: Path) -> None:
    bench = _bench()
    rec, _ = generate('cubic_damping', noise_deg=0.1, seed=4)
    write_mcap(rec, tmp_path / 't.mcap')
    trial = load_trial(tmp_path / 't.mcap')
    clean = bench.clean_truth(trial.phi, np.radians(rec.euler_deg[:, 0]), rec.phi_rad)
    assert clean.shape == trial.phi.shape
    # what is left of the trial after the clean truth is the generator's white noise
    diff = trial.phi - clean
    assert abs(float(np.mean(diff))) < 3 * math.radians(0.1) / math.sqrt(diff.size)
    assert float(np.std(diff)) == pytest.approx(math.radians(0.1), rel=0.1)
    # the clean record starts at the release: the held heel, then the decay
    assert abs(math.degrees(clean[0])) > 2.0
    with pytest.raises(ValueError, match='no shift'):
        bench.clean_truth(trial.phi + 0.01 * np.sin(np.arange(trial.phi.size)),
                          np.radians(rec.euler_deg[:, 0]), rec.phi_rad)


def _row(effect: str | None, base: float, cand: float, base_clean: float | None,
         cand_clean: float | None) -> dict:
    c = {'spec': effect or 'quadratic_damping', 'effect': effect, 'delta_bic': -50.0,
         'nrmse': cand, 'significant': True, 'p': 1e-9}
    if cand_clean is not None:
        c['nrmse_clean'] = cand_clean
    r = {'effect': effect, 'strength': 0.03, 'noise_deg': 0.1, 'seed': 0, 't_diag_s': 1.0,
         'floor': 0.01, 'base_nrmse': base, 'missing': effect, 'unexplained': False,
         'candidates': [c]}
    if base_clean is not None:
        r['base_nrmse_clean'] = base_clean
    return r


def test_score_reports_the_fall_against_the_clean_truth() -> None:
    bench = _bench()
    # vs the noisy record the error cannot halve (floor 0.01); vs the clean truth it does
    rows = [_row('cubic_damping', 0.0105, 0.0100, 0.0030, 0.0005),
            _row('cubic_damping', 0.0106, 0.0101, 0.0030, 0.0020)]
    s = bench.score(rows)[('cubic_damping', 0.03, 0.1)]
    assert s['fall50'] == 0.0
    assert s['clean_fall50'] == pytest.approx(0.5)
    assert s['clean_median_fall'] == pytest.approx(1 - 0.0005 / 0.003)
    tab = bench.table(bench.score(rows))
    assert 'model error vs clean truth: falls >= 50 %' in tab
    assert '| 50 % | 83 % |' in tab


def test_table_rebuilds_from_rows_without_the_clean_columns() -> None:
    bench = _bench()
    rows = [_row('cubic_damping', 0.0105, 0.0100, None, None), _row(None, 0.01, 0.01,
                                                                     None, None)]
    rows[1]['candidates'] = []
    rows[1]['missing'] = None
    rows.append({'effect': 'second_mode', 'strength': 0.15, 'noise_deg': 0.1, 'seed': 0,
                 'error': 'RuntimeError: not reached'})
    tab = bench.table(bench.score(rows))
    header, sep, *body = tab.splitlines()
    assert all(line.count('|') == header.count('|') for line in [sep, *body])
    assert bench.score(rows)[('cubic_damping', 0.03, 0.1)]['clean_fall50'] is None


def test_ideal_test_column_from_the_noise_free_fits() -> None:
    """The oracle row's rival nearest the truth among effects with no more added
    parameters sets the ideal ranked-first share 1 - Phi(-d/2); a closer rival with more
    parameters, or an implausible one, does not; the second mode's ideal detection is
    Phi(d - z_0.99) of the best library fit's leftover."""
    from scipy.stats import norm
    bench = _bench()
    sig = math.radians(0.1)
    orc = {'kind': 'oracle', 'effect': 'quadratic_damping', 'strength': 0.03, 'seed': 0,
           'base_D_rad': 10 * sig,
           'candidates': [
               {'spec': 'quadratic_damping', 'effect': 'quadratic_damping', 'D_rad': 0.0,
                'k_added': 1, 'implausible': False},
               {'spec': 'cubic_damping', 'effect': 'cubic_damping', 'D_rad': 2.0 * sig,
                'k_added': 1, 'implausible': False},
               {'spec': 'wave_excitation', 'effect': 'wave_excitation', 'D_rad': 0.5 * sig,
                'k_added': 4, 'implausible': False},
               {'spec': 'radiation_memory', 'effect': 'radiation_memory',
                'D_rad': 0.1 * sig, 'k_added': 1, 'implausible': True}]}
    rows = [_row('quadratic_damping', 0.0105, 0.0100, None, None), orc]
    s = bench.score(rows)[('quadratic_damping', 0.03, 0.1)]
    assert s['ideal'] == pytest.approx(1.0 - norm.cdf(-1.0))
    assert s['n_ideal'] == 1
    # the roll offset has no rival in shape (every candidate carries a nuisance offset)
    off = [dict(_row('roll_offset', 0.0105, 0.0100, None, None)), dict(orc, effect='roll_offset')]
    assert bench.score(off)[('roll_offset', 0.03, 0.1)]['ideal'] is None
    sm = dict(orc, effect='second_mode')
    sm['candidates'] = [dict(c, D_rad=d * sig) for c, d in zip(orc['candidates'],
                                                                (3.0, 2.0, 1.5, 0.1))]
    rows2 = [dict(_row('second_mode', 0.0105, 0.0100, None, None), missing=None,
                  unexplained=True), sm]
    s2 = bench.score(rows2)[('second_mode', 0.03, 0.1)]
    assert s2['ideal'] == pytest.approx(norm.cdf(1.5 - norm.ppf(0.99)))   # any size counts
    tab = bench.table(bench.score(rows + rows2))
    header, sep, *body = tab.splitlines()
    assert 'ideal test ranks 1st' in header
    assert all(line.count('|') == header.count('|') for line in [sep, *body])
    assert '| 100 % | 84 % |' in tab
    assert 'an ideal detector flags 20 %' in tab


def test_rival_table_reads_the_verdicts_own_clause() -> None:
    """The table parses the clause diagnose writes (rival_words), so a change of its words
    that the bench no longer reads fails here."""
    from amphib_rollid.diagnose import Rival, rival_words
    bench = _bench()
    close = rival_words(Rival('cubic_damping', 1.2, 0.27, math.radians(0.036)))
    far = rival_words(Rival('cubic_damping', 6.0, 0.001, math.radians(0.036)))
    assert close and not far
    rows = []
    for seed, (missing, clause) in enumerate([('quadratic_damping', close),
                                              ('quadratic_damping', ''),
                                              ('cubic_damping', close.replace(
                                                  'cubic_damping', 'quadratic_damping'))]):
        r = _row('quadratic_damping', 0.0105, 0.0100, None, None)
        r.update(seed=seed, missing=missing,
                 summary=f'{missing} is missing, dBIC -20; {clause}; what is left is 1.0x')
        rows.append(r)
    tab = bench.rival_table(rows)
    assert '| 0.1 | 2 | 1 | 1 | 1 | 1 | 0, 0 / 0, 0 / 2, 1 (50 %) |' in tab, tab


def test_band_ideal_is_the_energy_tests_size_and_power() -> None:
    """The second mode's shape-blind ceiling: at d = 0 the energy test flags at its level
    (BAND_P), it grows with d, and it stays below the matched filter that knows the
    leftover's shape (at the same level) for the bands' degrees of freedom of a record."""
    from scipy.stats import norm

    from amphib_rollid.diagnose import BAND_P
    bench = _bench()
    assert bench.band_ideal(0.0, 34) == pytest.approx(BAND_P, rel=1e-6)
    ps = [bench.band_ideal(d, 34) for d in (2.0, 4.0, 6.0, 8.0, 12.0)]
    assert ps == sorted(ps) and ps[-1] > 0.99 and ps[0] < 0.01
    for d in (3.0, 5.0, 7.0):
        assert bench.band_ideal(d, 34) < norm.cdf(d - norm.isf(BAND_P))
    assert bench.band_ideal(5.0, 0) is None


def test_band_dof_counts_both_bands_of_the_model(tmp_path: Path) -> None:
    """2 x the periodogram ordinates within 0.5-2.5 omega_0 of the fitted model."""
    from types import SimpleNamespace

    bench = _bench()
    t = np.arange(0.0, 20.0, 0.01)                      # 20 s: ordinates every 0.05 Hz
    w0 = 2.0 * math.pi * 0.51                           # 0.51 Hz: bands 0.255-1.275 Hz
    model = SimpleNamespace(params_={'k/Ix': w0 * w0})
    assert bench.band_dof(t, model) == 2 * 20          # 0.30, 0.35, ..., 1.25 Hz
    assert bench.band_dof(t, SimpleNamespace(params_={})) == 0
