"""Tests of diagnose.py on data with a hidden effect the diagnosing code never sees.

Two truth sources:

- a small scipy ODE written here (always available), sampled with white noise into a
  Trial;
- dyn-roll's hidden-effect generator (``amphib_dynamics.hidden_effects.make_trial``),
  written to MCAP and read back through ``amphib_rollid.loaders.load_trial`` (skipped when
  that generator is not in this build).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amphib_rollid.diagnose import DiagnoseConfig, diagnose
from amphib_rollid.trial import Trial

W0 = 2.0 * math.pi / 1.6
CFG = DiagnoseConfig(workers=1)


def _ode_trial(effect: str | None, seed: int, noise_deg: float = 0.02, t_end: float = 20.0
               ) -> Trial:
    """Linear roll truth plus one effect (this file's own truth model)."""
    t = np.arange(0.0, t_end, 0.01)
    rng = np.random.default_rng(seed)
    # pitch: two damped components (not a single damped harmonic, which a wave term fits)
    def pitch_at(tt):
        return 0.01 * np.exp(-0.1 * tt) * np.cos(2.3 * tt + 0.4) + \
            0.008 * np.exp(-0.05 * tt) * np.sin(1.1 * tt)

    pitch_true = pitch_at(t)

    def extra(x: float, v: float, tt: float) -> float:
        if effect == 'quadratic_damping':
            return -1.0 * abs(v) * v
        if effect == 'coulomb_friction':
            return -0.03 * math.tanh(v / 1e-3)
        if effect == 'coupling':
            return 30.0 * float(pitch_at(tt))
        if effect == 'restoring_breakpoint':
            return 4.0 * math.copysign(max(abs(x) - 0.05, 0.0), x)
        return 0.0

    def rhs(tt: float, s: list[float]) -> list[float]:
        return [s[1], -2 * 0.03 * s[1] - W0 ** 2 * s[0] + extra(s[0], s[1], tt)]

    sol = solve_ivp(rhs, (0.0, t[-1]), [math.radians(6.0), 0.0], t_eval=t, rtol=1e-10,
                    atol=1e-12, max_step=0.005)
    y = sol.y[0] + rng.normal(0.0, math.radians(noise_deg), t.size)
    aux = {'pitch': pitch_true + rng.normal(0.0, 1e-4, t.size),
           'heave_acc': rng.normal(0.0, 0.01, t.size)}
    return Trial(name=f'ode-{effect}', t_s=t, phi=y, aux=aux)


@pytest.mark.parametrize('effect', ['quadratic_damping', 'coulomb_friction', 'coupling',
                                    'restoring_breakpoint'])
def test_hidden_effect_of_an_ode_truth_is_found_and_the_error_falls(effect):
    d = diagnose(_ode_trial(effect, seed=11), 'linear', config=CFG)
    best = d.candidates[0]
    assert best.effect == effect
    assert best.significant
    assert d.missing_effect is not None and d.missing_effect.startswith(effect)
    assert not d.unexplained
    assert best.error_fall > 0.5
    assert best.error_over_noise < 1.2
    assert 'missing' in d.summary


def test_no_hidden_effect_no_alarm_and_json_contract():
    d = diagnose(_ode_trial(None, seed=12), 'linear', config=CFG)
    assert d.missing_effect is None
    assert not d.unexplained
    assert not any(c.significant for c in d.candidates)
    out = json.loads(json.dumps(d.to_dict()))
    assert set(out) >= {'baseline', 'failures', 'candidates', 'verdict'}
    assert set(out['verdict']) == {'missing_effect', 'unexplained', 'summary', 'rival'}
    assert out['verdict']['rival'] is None          # nothing named, so no rival of it
    c0 = out['candidates'][0]
    assert set(c0) >= {'effect', 'delta_bic', 'nrmse', 'error_fall', 'significant', 'params'}
    assert out['baseline']['metrics']['nrmse'] > 0


def test_a_mode_outside_the_library_is_called_unexplained():
    """Truth: roll coupled to a hardening second oscillator the library has no term for."""
    t = np.arange(0.0, 20.0, 0.01)
    w2 = 1.6 * W0

    def rhs(tt: float, s: list[float]) -> list[float]:
        x, v, q, qd = s
        mom = 3.0 * (q - x) * (1.0 + 300.0 * (q - x) ** 2)
        return [v, -0.06 * v - W0 ** 2 * x + mom, qd,
                -0.1 * qd - w2 ** 2 * q * (1 + 2000 * q * q) - mom]

    sol = solve_ivp(rhs, (0.0, t[-1]), [math.radians(6.0), 0.0, 0.0, 0.0], t_eval=t,
                    rtol=1e-10, atol=1e-12, max_step=0.005)
    y = sol.y[0] + np.random.default_rng(13).normal(0.0, math.radians(0.02), t.size)
    d = diagnose(Trial(name='two-mode', t_s=t, phi=y), 'linear', config=CFG)
    assert d.unexplained
    assert 'no effect of the library' in d.summary.lower() or \
        'structure remains' in d.summary.lower() or 'outside the library' in d.summary


def test_an_alternative_form_of_a_term_in_the_model_is_not_a_candidate():
    """radiation_memory and delayed_memory share a_r, tau_r, omega_r: with one in the model
    the other is not tried (it was, and the ladder crashed on the duplicate keys)."""
    from amphib_rollid.diagnose import LIBRARY, candidate_specs  # noqa: PLC0415
    from amphib_rollid.terms import terms_from_spec  # noqa: PLC0415
    for there, other in (('delayed_memory', 'radiation_memory'),
                         ('radiation_memory', 'delayed_memory')):
        specs = candidate_specs(LIBRARY, terms_from_spec(f'linear,{there}'), {})
        assert other not in specs and there not in specs
        assert 'wave_excitation' in specs and 'quadratic_damping' in specs
    assert 'radiation_memory' in candidate_specs(LIBRARY, terms_from_spec('linear'), {})


def test_config_ranges_are_enforced():
    with pytest.raises(ValueError, match='alpha'):
        DiagnoseConfig(alpha=0.0)
    with pytest.raises(ValueError, match='explained_ratio'):
        DiagnoseConfig(explained_ratio=0.5)
    with pytest.raises(ValueError, match='workers'):
        DiagnoseConfig(workers=0)


# ------------------------------------------------------------------------------------
# dyn-roll's generator, through MCAP and the loader (the hidden-effect test)
# ------------------------------------------------------------------------------------
def _generated(effect: str | None, seed: int, noise: float, tmp_path: Path) -> Trial:
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    from amphib_rollid.loaders import load_trial
    path = tmp_path / f'{effect}_{seed}.mcap'
    he.make_trial(effect, strength_frac=0.03, noise_deg=noise, seed=seed, out_path=path)
    return load_trial(path)


@pytest.mark.slow
@pytest.mark.parametrize('effect,seed', [('quadratic_damping', 3), ('coulomb_friction', 4),
                                         ('wave_excitation', 5), ('coupling', 6),
                                         ('roll_offset', 7)])
def test_generated_hidden_effect_is_ranked_first(effect, seed, tmp_path):
    d = diagnose(_generated(effect, seed, 0.02, tmp_path), 'linear', config=CFG)
    assert d.candidates[0].effect == effect
    assert d.missing_effect is not None and d.missing_effect.startswith(effect)
    assert d.candidates[0].error_over_noise < 1.2
    # a decaying forcing at a frequency of its own could be a coupled mode: the verdict
    # says how to tell (only for the wave, whose shape a second mode shares)
    assert ('another initial heel' in d.summary) == (effect == 'wave_excitation'), d.summary


@pytest.mark.slow
def test_roll_offset_is_tested_against_the_loaders_own_rest_estimate(tmp_path):
    """Hidden heel offset at 0.1 deg noise (seed 9: 0.03 deg): the loader's rest level is
    the median of the 5 s at rest before the push, so its own error is small (~0.005 deg)
    and the offset is significant. Tested as if that level came from 1 s (a trial that
    does not give the standard error), the same offset is within the rest level's error."""
    import dataclasses
    tr = _generated('roll_offset', 9, 0.1, tmp_path)
    se = float(tr.meta['offset_se_rad'])
    assert tr.meta['offset_method'] == 'pre'
    assert math.radians(0.1) / 40 < se < math.radians(0.1) / 15     # 5 s of 100 Hz
    cfg = CFG                           # the whole library: Bonferroni over all of it
    known = diagnose(tr, 'linear', config=cfg)
    meta = {k: v for k, v in tr.meta.items() if k != 'offset_se_rad'}
    unknown = diagnose(dataclasses.replace(tr, meta=meta), 'linear', config=cfg)
    p = {d: [c for c in r.candidates if c.effect == 'roll_offset'][0]
         for d, r in (('known', known), ('unknown', unknown))}
    assert p['known'].significant and known.missing_effect == 'roll_offset'
    assert not p['unknown'].significant and unknown.missing_effect is None
    assert p['known'].p_value < 0.1 * p['unknown'].p_value


@pytest.mark.slow
@pytest.mark.parametrize('seed,noise', [(0, 0.02), (2, 0.1)])
def test_an_out_of_library_second_mode_is_unexplained(seed, noise, tmp_path):
    """A coupled sloshing mode (3 %), which no library term is. At 0.1 deg (seed 2) the
    wave forcing named in its place leaves 0.98x the estimated floor, a residual that is
    nonetheless correlated far beyond chance (Ljung-Box p ~ 1e-5): the verdict named the
    wave until such a residual counted as structure at any error."""
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    from amphib_rollid.loaders import load_trial
    path = tmp_path / f'second_mode_{seed}.mcap'
    he.make_trial('second_mode', strength_frac=0.03, noise_deg=noise, seed=seed,
                  out_path=path)
    d = diagnose(load_trial(path), 'linear', config=CFG)
    assert d.unexplained and d.missing_effect is None, d.summary
    if noise == 0.1:
        assert 'correlated far beyond chance' in d.summary, d.summary


@pytest.mark.slow
def test_generated_trials_without_effect_raise_no_alarm(tmp_path):
    named = []
    for seed in (20, 21, 22):
        d = diagnose(_generated(None, seed, 0.02, tmp_path), 'linear', config=CFG)
        named.append(d.missing_effect)
    assert named == [None, None, None]


@pytest.mark.slow
@pytest.mark.parametrize('seed', [12, 24])
def test_a_flexible_term_does_not_outrank_the_true_coupling(seed, tmp_path):
    """Hidden pitch coupling (0.02 deg): the pitch ring-down is a damped sinusoid, which the
    four-coefficient wave forcing also fits (to a slightly whiter residual). Ranked on each
    candidate's own n_eff the wave came first on these seeds; on one common n_eff the three
    extra coefficients cost what they should and the one-coefficient coupling is first."""
    d = diagnose(_generated('coupling', seed, 0.02, tmp_path), 'linear', config=CFG)
    top = d.candidates[0]
    assert top.spec == 'coupling[pitch]', [(c.spec, c.delta_bic) for c in d.candidates[:3]]
    assert d.missing_effect == 'coupling[pitch]'
    n_rank = {c.n_eff_rank for c in d.candidates}
    assert len(n_rank) == 1 and max(c.model.n_eff for c in d.candidates) == n_rank.pop()


@pytest.mark.slow
def test_a_rival_the_record_cannot_separate_is_named_with_its_separation(tmp_path):
    """Quadratic damping hidden at 3 % (seed 5): at 0.1 deg noise its free run and cubic
    damping's are ~1.2 noise sigma apart over the record, so the verdict says that even an
    ideal test would confuse them (~25 %) and what noise would separate them; at 0.02 deg
    the same two curves are ~6 sigma apart and no such clause is given. The noise needed
    is a property of the two curves, not of the record's noise: both levels agree."""
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    from amphib_rollid.loaders import load_trial
    out = {}
    for noise in (0.1, 0.02):
        path = tmp_path / f'qd_{noise:g}.mcap'
        he.make_trial('quadratic_damping', strength_frac=0.03, noise_deg=noise, seed=5,
                      out_path=path)
        out[noise] = diagnose(load_trial(path), 'linear', config=CFG)
    noisy, quiet = out[0.1], out[0.02]
    assert noisy.rival is not None and quiet.rival is not None
    pair = {noisy.missing_effect, noisy.rival.spec}
    assert pair == {'quadratic_damping', 'cubic_damping'}, noisy.summary
    assert 0.6 < noisy.rival.separation_sigma < 2.0
    assert 0.15 < noisy.rival.confusion < 0.4
    assert 'ideal test' in noisy.summary
    assert noisy.summary.count(noisy.rival.spec) == 1, noisy.summary    # tied too: said once
    assert quiet.missing_effect == 'quadratic_damping'
    assert quiet.rival.spec == 'cubic_damping' and quiet.rival.separation_sigma > 4.0
    assert 'ideal test' not in quiet.summary, quiet.summary
    need = noisy.rival.noise_needed_rad / quiet.rival.noise_needed_rad
    assert 0.75 < need < 1.33, need
    js = json.loads(json.dumps(noisy.to_dict()))['verdict']['rival']
    assert js['effect'] == noisy.rival.spec
    assert js['noise_needed_deg'] == pytest.approx(math.degrees(noisy.rival.noise_needed_rad))


def test_ringing_mode_matches_a_forcing_at_a_channels_own_frequency_and_decay() -> None:
    from amphib_rollid.diagnose import Candidate, ringing_mode
    t = np.arange(0.0, 20.0, 0.01)
    rng = np.random.default_rng(2)
    pitch = 0.01 * np.exp(-0.16 * t) * np.cos(2.19 * t + 0.3) + rng.normal(0.0, 3e-4, t.size)

    def wave(w: float, s: float) -> Candidate:
        return Candidate(effect='wave_excitation', spec='wave_excitation', meaning='',
                         model=None, delta_bic=-100.0, nrmse=0.0, error_fall=0.5,  # type: ignore[arg-type]
                         p_value=0.0, significant=True, misfit_gone=True,
                         error_over_noise=1.0, ljung_box_p=0.5,
                         added_params={'A_w': 0.05, 'omega_w': w, 'psi_w': 0.0, 'sigma_w': s},
                         delta_bic_own=-100.0, n_eff_rank=2000.0)

    from amphib_rollid.auxfit import fit_damped_sinusoids
    fit = fit_damped_sinusoids(t, pitch)
    mode = ringing_mode(wave(2.195, 0.162), fit)
    assert mode is not None and mode[0] == pytest.approx(2.19, rel=2e-3)
    assert mode[1] == pytest.approx(0.16, abs=0.01)
    assert ringing_mode(wave(2.26, 0.162), fit) is None      # 3 % off in frequency
    assert ringing_mode(wave(2.195, 0.30), fit) is None       # another decay
    # a channel that is only noise has no mode to ring at
    noise = fit_damped_sinusoids(t, rng.normal(0.0, 3e-4, t.size))
    assert ringing_mode(wave(2.195, 0.162), noise) is None


@pytest.mark.slow
def test_a_strong_coupling_is_named_though_a_wave_fits_it_without_the_pitch_noise(tmp_path):
    """Pitch coupling carrying 10 % of the moment, 0.02 deg (seed 4): a four-coefficient
    wave excitation fits the coupling moment better than the measured pitch does (its
    regressor carries the pitch sensor's noise), at the pitch's own frequency and decay. The
    coupling is named, and what is left is the wave fit's. A real wave (seed 4 of the wave
    effect at 10 %) stays a wave."""
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    from amphib_rollid.loaders import load_trial
    out = {}
    for effect in ('coupling', 'wave_excitation'):
        path = tmp_path / f'{effect}.mcap'
        he.make_trial(effect, strength_frac=0.10, noise_deg=0.02, seed=4, out_path=path)
        out[effect] = diagnose(load_trial(path), 'linear', config=CFG)
    d = out['coupling']
    by = {c.spec: c for c in d.candidates}
    assert by['wave_excitation'].delta_bic < by['coupling[pitch]'].delta_bic - 10.0
    assert d.missing_effect == 'coupling[pitch]' and not d.unexplained, d.summary
    assert d.candidates[0].spec == 'coupling[pitch]'
    assert d.candidates[0].twin == 'wave_excitation'
    assert "measured pitch's own frequency and decay" in d.summary
    assert d.to_dict()['candidates'][0]['twin'] == 'wave_excitation'
    # the report plots the fit that what is left is said of, and says so
    from amphib_rollid.report import named_fit
    named = named_fit(d)
    assert named is not None and named[0].spec == 'coupling[pitch]'
    assert named[1] is by['wave_excitation'].model
    assert named[2] == 'baseline + coupling[pitch] (fitted as wave_excitation at its mode)'
    w = out['wave_excitation']
    assert w.missing_effect == 'wave_excitation' and w.candidates[0].twin == ''
    w_named = named_fit(w)
    assert w_named is not None and w_named[2] == 'baseline + wave_excitation'


# ------------------------------------------------------------------------------------
# the calm tank decay of the thirteenth session's user audit (items 3 and 8)
# ------------------------------------------------------------------------------------
def test_a_named_forcing_at_three_times_the_roll_frequency_is_called_a_harmonic(tmp_path):
    """On top of the memory the calm tank decay's best effect is a forcing at 3.04 omega_0
    (the third harmonic of the truth's nonlinear restoring and damping: test_ladder.py
    checks that with those terms off none is added). The verdict named it 'an external
    harmonic moment (tank waves)'; it still names the term (missing_effect), and says what
    it is."""
    from _tank_trials import AFTER_MEMORY, calm_tank
    cfg = DiagnoseConfig(workers=1, library=('wave_excitation', 'restoring_breakpoint',
                                             'cubic_restoring'))
    d = diagnose(calm_tank(tmp_path), AFTER_MEMORY, config=cfg)
    assert d.missing_effect == 'wave_excitation' and not d.unexplained, d.summary
    assert 'a moment at 3 x the roll frequency is missing' in d.summary, d.summary
    assert 'not evidence of tank waves' in d.summary
    assert '(tank waves)' not in d.summary
    assert 'another initial heel' in d.summary          # how to tell it from a real wave


def test_an_unexplained_leftover_at_the_noise_floor_is_said_to_be_too_small(tmp_path):
    """User audit item 8: the calm tank decay's delayed memory leaves 1.08x the noise
    floor, a residual far from white (the forcing at 3 omega_0 the ladder adds next takes
    it): the verdict said 'structure remains that no effect of the library explains',
    as if the leftover were large. unexplained stays true (structure is left); the words
    say how small it is and what to check."""
    from _tank_trials import calm_tank
    d = diagnose(calm_tank(tmp_path), 'linear', config=CFG)
    assert d.missing_effect == 'delayed_memory' and d.unexplained, d.summary
    eon = d.candidates[0].error_over_noise
    assert eon <= CFG.floor_ratio
    assert (f'the remaining misfit is {eon:.2f}x the noise floor: too small to attribute'
            in d.summary), d.summary
    assert 'check --noise-corr if the sensor filters its output' in d.summary
    assert 'rollid ladder' in d.summary
    assert 'structure remains' not in d.summary
    out = json.loads(json.dumps(d.to_dict()))['verdict']
    assert out['unexplained'] is True and out['summary'] == d.summary


def test_the_missing_line_says_a_leftover_at_the_noise_floor_is_too_small_to_attribute():
    """User audit item 8, the CLI's side: with the verdict's summary saying the leftover is
    within floor_ratio of the noise floor (too small to attribute), `rollid diagnose`'s
    `missing` line still said '(structure remains that no library effect explains)'. The
    summaries are the verdict's own words (_near_floor, _outside) at 1.05x and 2.0x the
    floor; only the one within floor_ratio changes its bracket."""
    from amphib_rollid.cli.diagnose import diagnosis_lines
    from amphib_rollid.diagnose import _near_floor, _outside

    def missing_line(eon: float, unexplained: bool = True) -> str:
        summary = ('No effect of the library explains the misfit. '
                   f'{_outside(_near_floor(eon, CFG))}')
        d = {'candidates': [], 'verdict': {'missing_effect': None, 'unexplained': unexplained,
                                           'summary': summary}}
        (line,) = [ln for ln in diagnosis_lines(d) if ln.startswith('missing')]
        return line

    assert 1.05 <= CFG.floor_ratio < 2.0
    assert missing_line(1.05) == ('missing   none  (a leftover at the noise floor remains: '
                                  'too small to attribute)')
    assert missing_line(2.0) == ('missing   none  (structure remains that no library effect '
                                 'explains)')
    assert missing_line(2.0, unexplained=False) == 'missing   none'


def test_the_wave_excitation_meaning_says_a_forcing_at_a_multiple_may_be_a_harmonic():
    """The candidate JSON's meaning of wave_excitation said 'tank waves, seiche' only, also
    where the verdict calls the fitted forcing a harmonic of a nonlinear term (at 2 ..
    HARMONIC_MAX x the roll frequency, forcing_multiple): now it says that too, over the
    same range, in one sentence. The candidate is a real one (this file's linear ODE truth,
    the library only wave_excitation)."""
    from amphib_rollid.diagnose import HARMONIC_MAX, harmonic_words

    cfg = DiagnoseConfig(workers=1, library=('wave_excitation',))
    d = json.loads(json.dumps(diagnose(_ode_trial(None, seed=12), 'linear',
                                       config=cfg).to_dict()))
    (cand,) = d['candidates']
    meaning = cand['meaning']
    assert 'tank waves' in meaning
    assert f'(2-{HARMONIC_MAX} x) of the roll frequency' in meaning, meaning
    words = 'a harmonic of a nonlinear term the model form'
    assert words in meaning and words in harmonic_words(3, 3.04)
    assert '. ' not in meaning and not meaning.endswith('.')        # one sentence
