"""Tests of ladder.py: the error ladder on a truth with two hidden effects (scipy ODE here)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amphib_rollid.diagnose import DiagnoseConfig
from amphib_rollid.ladder import ladder
from amphib_rollid.trial import Trial

W0 = 2.0 * math.pi / 1.6
CFG = DiagnoseConfig(workers=1)


@pytest.fixture(scope='module')
def two_effects() -> Trial:
    """Linear truth + quadratic damping + Coulomb friction, 0.02 deg noise."""
    t = np.arange(0.0, 20.0, 0.01)

    def rhs(tt: float, s: list[float]) -> list[float]:
        x, v = s
        return [v, -0.06 * v - W0 ** 2 * x - 1.0 * abs(v) * v - 0.02 * math.tanh(v / 1e-3)]

    sol = solve_ivp(rhs, (0.0, t[-1]), [math.radians(6.0), 0.0], t_eval=t, rtol=1e-10,
                    atol=1e-12, max_step=0.005)
    y = sol.y[0] + np.random.default_rng(21).normal(0.0, math.radians(0.02), t.size)
    return Trial(name='two-effects', t_s=t, phi=y)


def test_auto_ladder_adds_both_effects_and_the_error_falls_to_the_noise(two_effects):
    lad = ladder(two_effects, config=CFG,
                 library=('quadratic_damping', 'cubic_damping', 'coulomb_friction',
                          'cubic_restoring', 'roll_offset'))
    added = [s.added for s in lad.steps[1:]]
    assert set(added) >= {'quadratic_damping', 'coulomb_friction'}
    nr = [s.nrmse for s in lad.steps]
    assert all(b <= a * (1 + 1e-9) for a, b in zip(nr, nr[1:]))    # never worse
    assert nr[-1] < 0.5 * nr[0]
    final_ratio = math.sqrt(lad.final.model.sse / lad.final.model.n) / lad.noise_sigma_rad
    assert final_ratio < 1.2
    d = json.loads(json.dumps(lad.to_dict()))
    assert [s['added'] for s in d['steps']][0] is None
    assert {'terms', 'params', 'nrmse', 'bic', 'added'} <= set(d['steps'][1])
    txt = lad.table()
    assert 'quadratic_damping' in txt and '(start)' in txt


def test_manual_ladder_follows_the_users_order(two_effects):
    order = ['cubic_restoring', 'coulomb_friction', 'quadratic_damping']
    lad = ladder(two_effects, manual=order, config=CFG)
    assert [s.added for s in lad.steps] == [None, *order]
    assert lad.mode == 'manual'
    # cubic restoring is not in the truth: no significant gain; the two true effects are
    assert not lad.steps[1].significant
    assert lad.steps[2].significant and lad.steps[3].significant
    assert lad.final.nrmse < 0.3 * lad.steps[0].nrmse


def test_max_steps_range():
    t = np.arange(0.0, 5.0, 0.01)
    with pytest.raises(ValueError, match='max_steps'):
        ladder(Trial(name='x', t_s=t, phi=np.sin(4 * t)), max_steps=0)


def test_ladder_page_and_plots(two_effects, tmp_path):
    from amphib_rollid.ladder_report import write_ladder_page
    lad = ladder(two_effects, manual=['coulomb_friction'], config=CFG)
    page = write_ladder_page(tmp_path / 'rep', two_effects, lad)
    text = page.read_text()
    assert 'coulomb_friction' in text and 'ladder.png' in text
    for png in ('ladder.png', 'ladder_steps.png'):
        data = (tmp_path / 'rep' / png).read_bytes()
        assert data[:8] == b'\x89PNG\r\n\x1a\n' and len(data) > 5000


@pytest.mark.slow
def test_ladder_after_a_coupling_tries_the_other_channels(tmp_path):
    """Hidden pitch coupling (generator, through MCAP): the ladder adds coupling[pitch]
    first and then tries the remaining channels on top (a second coupling used to be
    refused as a duplicate term and crashed the ladder)."""
    he = pytest.importorskip('amphib_dynamics.hidden_effects')
    from amphib_rollid.loaders import load_trial
    path = tmp_path / 'coupling.mcap'
    he.make_trial('coupling', strength_frac=0.03, noise_deg=0.02, seed=12, out_path=path)
    lad = ladder(load_trial(path), config=CFG, max_steps=2)
    assert lad.steps[1].added == 'coupling[pitch]'
    assert len(lad.candidates) >= 2          # a second round was ranked
    tried = {c.spec for c in lad.candidates[1]}
    assert {'coupling[yaw_rate]', 'coupling[heave_acc]'} <= tried
    assert 'coupling[pitch]' not in tried


@pytest.mark.slow
def test_a_tie_on_the_real_record_is_reported_not_hidden():
    """KVLCC2, 30 s: after the resonant forcing, a short delayed memory kernel and a
    stiffening of the first half cycles fit to within 2 BIC units of each other. The
    ladder must take one and say, in the step's note, the table and the JSON, that the
    record does not tell it from the other."""
    from pathlib import Path  # noqa: PLC0415

    from amphib_rollid.loaders import load_trial  # noqa: PLC0415
    kvlcc2 = (Path(__file__).resolve().parents[4] / 'shared' / 'data' / 'kvlcc2-roll-decay'
              / 'model_test_21337.csv')
    trial = load_trial(kvlcc2).window(0.0, 30.0)
    pair = {'delayed_memory', 'restoring_breakpoint'}
    lad = ladder(trial, config=CFG, library=('wave_excitation', *sorted(pair)), max_steps=2)
    assert [s.added for s in lad.steps[:2]] == [None, 'wave_excitation']
    step = lad.steps[2]
    assert step.added in pair
    (other,) = pair - {step.added}
    assert f'tied with {other}' in step.note
    assert 'tied with' not in lad.steps[1].note      # the forcing won by far
    assert f'step 2: tied with {other}' in lad.table()
    assert lad.to_dict()['steps'][2]['note'] == step.note
    from amphib_rollid.cli.ladder import ladder_lines  # noqa: PLC0415
    lines = ladder_lines(lad.to_dict())                                  # rollid ladder's table
    assert f'     step 2: {step.note}' in lines
    assert not any('step 0:' in line for line in lines)   # the start has nothing to note


def _row(lines: list[str], step: int) -> list[str]:
    """The whitespace-split table row of ``step`` in ``ladder_lines``' output."""
    return next(ln.split() for ln in lines[1:] if ln.split()[:1] == [str(step)])


def test_ladder_table_and_page_say_which_bic_and_give_the_units(two_effects, tmp_path):
    """User audit: the ladder's 'BIC' column is the raw-n BIC while 'delta BIC' beside it
    uses the effective sample size, unlabelled; the CLI table left dBIC and p out; the
    parameters had no units. Now 'BIC (n)' / 'dBIC (n_eff)' / p, each with the value of
    its own definition, and every parameter with the unit of its term definition."""
    import re  # noqa: PLC0415

    from amphib_rollid.cli.ladder import ladder_lines  # noqa: PLC0415
    from amphib_rollid.ladder_report import write_ladder_page  # noqa: PLC0415
    lad = ladder(two_effects, manual=['coulomb_friction'], config=CFG)
    d = lad.to_dict()
    s0, s1 = d['steps']
    # the two definitions differ on this record: the BIC column's step is not the dBIC
    assert abs((s1['bic'] - s0['bic']) - s1['delta_bic']) > 10.0
    n = lad.steps[0].model.n
    lines = ladder_lines(d, n=n)
    head = lines[0]
    assert 'BIC (n)' in head and 'dBIC (n_eff)' in head and ' p ' in head
    words = ' '.join(' '.join(lines).split())          # the legend, unwrapped
    assert f'BIC (n): Gaussian BIC with the raw sample count n = {n}' in words
    assert 'dBIC (n_eff): ' in words and 'effective sample size n_eff' in words
    # step 1: index, added, NRMSE, fall, BIC (n), dBIC (n_eff), p, terms
    row = _row(lines, 1)
    assert float(row[4]) == pytest.approx(s1['bic'], abs=0.06)
    assert float(row[5]) == pytest.approx(s1['delta_bic'], abs=0.06)
    assert float(row[6]) == pytest.approx(s1['p_value'], rel=0.06)
    page = write_ladder_page(tmp_path / 'rep', two_effects, lad).read_text()
    assert '<th>BIC (n)</th>' in page and '<th>dBIC (n_eff)</th>' in page
    assert f'{s1["delta_bic"]:+.1f}' in page and 'effective sample size' in page
    for i, step in enumerate(lad.steps):
        (params_line,) = [ln for ln in lines if ' = ' in ln
                          and ln.removeprefix('params').lstrip().startswith(f'{i}: ')]
        defs = step.model.terms.param_defs
        assert len(defs) == len(step.model.params_) >= 2
        for q in defs:
            assert q.unit
            pat = re.escape(q.key) + r' = [-+0-9.e]+ ' + re.escape(q.unit) + r'(,|$|<)'
            assert re.search(pat, params_line), (q.key, q.unit, params_line)
            assert re.search(pat.replace('$', '</td>'), page), (q.key, q.unit)


# ------------------------------------------------------------------------------------
# a forcing at a harmonic of the roll (thirteenth session's user audit, item 3)
# ------------------------------------------------------------------------------------
#: The three best effects after the memory on the calm tank decay (ranked in one round).
_NEXT = ('wave_excitation', 'restoring_breakpoint', 'cubic_restoring')


def test_a_forcing_at_three_times_the_roll_frequency_is_a_harmonic_not_tank_waves(tmp_path):
    """On the calm tank decay the ladder adds a forcing at 3.04 omega_0 once the error is at
    the noise floor (1.08x -> 1.00x); it was printed as a plain wave_excitation (the term
    of 'tank waves'). The truth has no wave: with its three nonlinear terms (geometric GZ,
    side bodies leaving the water, eddy damping) switched off no forcing is added, so the
    forcing is their third harmonic. The step says so, in the note, the table, the summary
    and the JSON (harmonic_of_roll = 3); automatic and manual alike."""
    from _tank_trials import AFTER_MEMORY, calm_tank  # noqa: PLC0415
    calm = calm_tank(tmp_path)
    lad = ladder(calm, start=AFTER_MEMORY, config=CFG, library=_NEXT, max_steps=1)
    step = lad.steps[1]
    assert step.added == 'wave_excitation'
    p = step.model.params_
    assert 2.9 < p['omega_w'] / math.sqrt(p['k/Ix']) < 3.1
    assert step.harmonic_of_roll == 3
    assert 'at 3 x the roll frequency' in step.note
    assert 'not evidence of tank waves' in step.note
    assert f'step 1: {step.note}' in lad.table()
    assert 'a harmonic at 3 x the roll frequency' in lad.summary
    d = json.loads(json.dumps(lad.to_dict()))
    assert [s['harmonic_of_roll'] for s in d['steps']] == [None, 3]
    manual = ladder(calm, start=AFTER_MEMORY, manual=['wave_excitation'], config=CFG)
    assert manual.steps[1].harmonic_of_roll == 3
    assert 'not evidence of tank waves' in manual.steps[1].note
    # truth side: the same tank with the nonlinear terms off gets no forcing at all
    lin = calm_tank(tmp_path, 'linear', restoring='linear', side_body_emergence=False,
                    quadratic_damping_scale=0.0)
    lad_lin = ladder(lin, start=AFTER_MEMORY, config=CFG, library=_NEXT, max_steps=1)
    assert [s.added for s in lad_lin.steps] == [None]


def test_a_forcing_off_the_harmonics_is_not_called_one():
    """A wave at 1.3 omega_0 (this file's ODE truth: a real external forcing) is added
    and left unlabelled; the labelling reads the multiple within 5 % of 2 .. 5 omega_0."""
    from amphib_rollid.diagnose import forcing_multiple  # noqa: PLC0415
    t = np.arange(0.0, 20.0, 0.01)

    def rhs(tt: float, s: list[float]) -> list[float]:
        x, v = s
        return [v, -0.06 * v - W0 ** 2 * x + 0.6 * math.exp(-0.1 * tt) * math.cos(1.3 * W0 * tt)]

    sol = solve_ivp(rhs, (0.0, t[-1]), [math.radians(6.0), 0.0], t_eval=t, rtol=1e-10,
                    atol=1e-12, max_step=0.005)
    y = sol.y[0] + np.random.default_rng(5).normal(0.0, math.radians(0.02), t.size)
    lad = ladder(Trial(name='wave', t_s=t, phi=y), config=CFG,
                 library=('wave_excitation', 'quadratic_damping'), max_steps=1)
    assert lad.steps[1].added == 'wave_excitation'
    assert lad.steps[1].harmonic_of_roll is None
    assert 'harmonic' not in lad.steps[1].note and 'harmonic' not in lad.summary
    k = 9.0
    w0 = math.sqrt(k)
    assert forcing_multiple({'omega_w': 2.06 * w0, 'k/Ix': k}) == (2, pytest.approx(2.06))
    assert forcing_multiple({'omega_w': 2.9 * w0, 'k/Ix': k})[0] == 3
    assert forcing_multiple({'omega_w': 1.02 * w0, 'k/Ix': k})[0] == 1
    for off in (0.6, 1.3, 1.6, 2.5, 3.4, 6.0):
        assert forcing_multiple({'omega_w': off * w0, 'k/Ix': k}) is None, off
    assert forcing_multiple({'k/Ix': k}) is None
