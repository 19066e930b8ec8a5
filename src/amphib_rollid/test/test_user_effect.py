"""A user effect (src/amphib_rollid/examples/heel_damping.py) is loaded from its file, found
by the diagnosis on data that contain it (truth: a scipy ODE written here), and makes the
error fall; on data without it, it is not significant."""

from __future__ import annotations

import math
from pathlib import Path
import signal
import threading

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amphib_rollid import terms
from amphib_rollid.diagnose import DiagnoseConfig, diagnose
from amphib_rollid.terms import EffectError, check_effect_moments, terms_from_spec
from amphib_rollid.trial import Trial

EXAMPLE = Path(__file__).resolve().parent.parent / 'examples' / 'heel_damping.py'
SPEC = f'{EXAMPLE}:HeelDamping'
W0 = 2.0 * math.pi / 1.6
CFG = DiagnoseConfig(workers=1, library=('quadratic_damping', 'cubic_damping',
                                         'cubic_restoring', 'coulomb_friction'))


def _trial(h: float, seed: int) -> Trial:
    t = np.arange(0.0, 20.0, 0.01)
    sol = solve_ivp(lambda tt, s: [s[1], -0.06 * s[1] - W0 ** 2 * s[0]
                                   - h * abs(s[0]) * s[1]],
                    (0.0, t[-1]), [math.radians(6.0), 0.0], t_eval=t, rtol=1e-10,
                    atol=1e-12, max_step=0.005)
    y = sol.y[0] + np.random.default_rng(seed).normal(0.0, math.radians(0.02), t.size)
    return Trial(name='heel-damping', t_s=t, phi=y)


def test_the_example_file_declares_a_term():
    lib = terms_from_spec(f'linear,{SPEC}')
    term = lib.term('heel_damping')
    assert term.params[0].key == 'h/Ix' and term.params[0].unit == '1/(rad s)'
    assert lib.names == ('linear_damping', 'linear_restoring', 'heel_damping')
    assert float(term.accel(0.1, 0.2, 0.0, [3.0], {}, [])) == -3.0 * 0.1 * 0.2


def test_user_effect_is_found_and_the_error_falls():
    d = diagnose(_trial(8.0, seed=31), 'linear', config=CFG, extra_terms=[SPEC])
    best = d.candidates[0]
    assert best.effect == 'heel_damping'
    assert best.significant and not d.unexplained
    assert best.error_fall > 0.5
    assert abs(best.added_params['h/Ix'] / 8.0 - 1.0) < 0.1
    assert best.error_over_noise < 1.2


def test_user_effect_not_significant_without_it():
    d = diagnose(_trial(0.0, seed=32), 'linear', config=CFG, extra_terms=[SPEC])
    mine = [c for c in d.candidates if c.effect == 'heel_damping']
    assert mine and not mine[0].significant
    assert d.missing_effect is None


def test_a_user_file_with_postponed_annotations_loads(tmp_path):
    """`from __future__ import annotations` in a user's term file (dataclasses then look the
    module up in sys.modules) must load like the plain example."""
    src = EXAMPLE.read_text()
    user = tmp_path / 'heel_damping_future.py'
    user.write_text('from __future__ import annotations\n' + src.replace(
        'from __future__ import annotations\n', ''))
    lib = terms_from_spec(f'linear,{user}:HeelDamping')
    term = lib.term('heel_damping')
    assert float(term.accel(0.1, 0.2, 0.0, [3.0], {}, [])) == -3.0 * 0.1 * 0.2


def test_a_user_effect_already_in_the_model_is_no_further_candidate():
    """The automatic ladder passes its candidate specs on each step: a user's effect it has
    added must not be refitted as a candidate of the next step (a duplicate term)."""
    from amphib_rollid.diagnose import candidate_specs

    with_it = terms_from_spec(f'linear,{SPEC}')
    assert candidate_specs([SPEC, 'cubic_damping'], with_it, {}) == ['cubic_damping']
    assert candidate_specs([SPEC], terms_from_spec('linear'), {}) == [SPEC]


def test_tables_name_a_user_effect_by_its_name_and_say_which_n_eff_scores_it(tmp_path):
    """``diagnose --also path/heel_damping.py:HeelDamping`` put the whole path in the
    candidate table (columns broken; the docs say ``name`` is what tables use), and the same
    effect scored dBIC -317 there but -18.4 in ``ladder --add`` with nothing saying why.
    Now the tables say ``heel_damping``, the path once below, with its dBIC on its own
    residual's n_eff, which is what the manual ladder's step gets; the footnote gives the
    common n_eff of the table's dBIC (the largest of the candidates')."""
    from amphib_rollid.cli.diagnose import diagnosis_lines
    from amphib_rollid.cli.ladder import ladder_lines
    from amphib_rollid.ladder import ladder
    from amphib_rollid.report import write_diagnosis_report

    # truth: quadratic damping (a library effect, the whitest fit), which the user's heel
    # damping explains in part, with a residual of its own n_eff
    t = np.arange(0.0, 20.0, 0.01)
    sol = solve_ivp(lambda tt, s: [s[1], -0.06 * s[1] - W0 ** 2 * s[0] - 3.0 * abs(s[1]) * s[1]],
                    (0.0, t[-1]), [math.radians(6.0), 0.0], t_eval=t, rtol=1e-10,
                    atol=1e-12, max_step=0.005)
    y = sol.y[0] + np.random.default_rng(33).normal(0.0, math.radians(0.02), t.size)
    trial = Trial(name='quadratic', t_s=t, phi=y)
    res = diagnose(trial, 'linear', config=CFG, extra_terms=[SPEC])
    d = res.to_dict()
    lines = diagnosis_lines(d)
    rank, mine = next((i, c) for i, c in enumerate(d['candidates'], start=1)
                      if c['effect'] == 'heel_damping')
    row = next(ln for ln in lines if ln.startswith(f'{rank:<5}'))
    assert row.split()[1] == 'heel_damping' and str(EXAMPLE) not in row, row
    assert sum(str(EXAMPLE) in ln for ln in lines) == 1
    assert (f"     heel_damping = {SPEC} (user effect; dBIC {mine['delta_bic_own']:+.1f} on "
            f"its own residual's n_eff {mine['n_eff']:.1f})") in lines
    n_rank = max(c['n_eff'] for c in d['candidates'])
    assert mine['n_eff_rank'] == pytest.approx(n_rank)
    whitest = max(d['candidates'], key=lambda c: c['n_eff'])
    label = whitest['effect'] if whitest['spec'] == SPEC else whitest['spec']
    assert (f"one effective sample size, n_eff {n_rank:.1f}, the largest of the candidates' "
            f"residuals ({label}'s)") in '\n'.join(lines)
    # the manual ladder scores the same effect on its own residual's n_eff: the footnote's
    # number, not the table's
    lad = ladder(trial, manual=[SPEC], config=CFG)
    step = lad.steps[1]
    assert step.delta_bic == pytest.approx(mine['delta_bic_own'], rel=0.05)
    assert abs(mine['delta_bic']) > 2 * abs(step.delta_bic)
    lad_lines = ladder_lines(lad.to_dict())
    assert lad_lines[2].split()[1] == 'heel_damping', lad_lines[2]
    assert f'          heel_damping = {SPEC} (user effect)' in lad_lines
    assert f'own residual\'s n_eff (step 1: {step.model.n_eff:.1f})' in ' '.join(lad_lines)
    page = write_diagnosis_report(tmp_path / 'rep', trial, d, diagnosis=res).read_text()
    assert '<td class="l">heel_damping</td>' in page and page.count(str(EXAMPLE)) == 1


SLOW = '''from dataclasses import dataclass
import time

from amphib_rollid.terms import ParamDef, Term


@dataclass(frozen=True)
class Slow(Term):
    name: str = 'slow'
    symbol: str = '-(h/Ix)*phi_dot'
    meaning: str = 'a moment that takes its time'
    params: tuple = (ParamDef('h/Ix', '1/s', 0.0, 1.0e4, 0.0),)

    def accel(self, phi, phi_dot, t, coef, aux, state):
        {body}
        return -coef[0] * phi_dot
'''


def _probe_slow(tmp_path: Path, body: str) -> None:
    """terms.check_effect_moments (the probe before any fit) of an effect whose moment
    runs ``body`` first, along a decay without it."""
    f = tmp_path / 'slow.py'
    f.write_text(SLOW.format(body=body))
    lib = terms_from_spec(f'linear,{f}:Slow')
    tr = _trial(0.0, seed=33)
    check_effect_moments(lib, tr.t_s, tr.phi, {}, [0.03, W0 ** 2, 0.0])


def _limit(monkeypatch: pytest.MonkeyPatch, seconds: float) -> str:
    """A short probe limit for the test (raising=False: the same test runs on code
    without it) and the line its overrun gives."""
    monkeypatch.setattr(terms, 'EFFECT_PROBE_LIMIT_S', seconds, raising=False)
    return (f'effect slow: its moment did not return within {seconds:g} s, evaluated once '
            'along the record (coefficients h/Ix = 0)')


def _in_a_thread(tmp_path: Path, body: str) -> list[BaseException]:
    """:func:`_probe_slow` in a worker thread (as the identify node fits): what it raised.
    The join timeout is only the guard against a worker that never ends."""
    got: list[BaseException] = []

    def run() -> None:
        try:
            _probe_slow(tmp_path, body)
        except BaseException as err:  # handed to the test's thread
            got.append(err)

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    worker.join(60.0)
    assert not worker.is_alive(), 'the probe in the worker thread never returned'
    return got


def test_a_moment_that_never_returns_is_stopped_off_the_main_thread(tmp_path, monkeypatch):
    """The identify node fits in a worker thread, where no SIGALRM reaches: the watchdog's
    exception stops the endless loop there (it hung the worker, and the node's exit, for
    ever)."""
    says = _limit(monkeypatch, 0.5)
    got = _in_a_thread(tmp_path, 'while True: pass')
    assert len(got) == 1 and isinstance(got[0], EffectError) and str(got[0]) == says


def test_a_moment_that_never_returns_leaves_a_sigalrm_user_alone(tmp_path, monkeypatch):
    """On the main thread with SIGALRM taken (here by pytest-timeout) the watchdog stops
    the loop, and the handler and timer found are still there afterwards."""
    says = _limit(monkeypatch, 0.5)
    before = signal.getsignal(signal.SIGALRM), signal.getitimer(signal.ITIMER_REAL)[0] > 0.0
    with pytest.raises(EffectError) as err:
        _probe_slow(tmp_path, 'while True: pass')
    assert str(err.value) == says
    assert (signal.getsignal(signal.SIGALRM), signal.getitimer(signal.ITIMER_REAL)[0] > 0.0
            ) == before


def test_the_alarm_stops_a_sleeping_moment_and_is_put_back(tmp_path, monkeypatch):
    """With SIGALRM free (the CLI), the alarm also wakes a moment asleep in C (which the
    watchdog could not); afterwards no handler of the probe and no timer is left. The
    test's own SIGALRM user (pytest-timeout) is set aside meanwhile."""
    says = _limit(monkeypatch, 0.5)
    theirs = signal.signal(signal.SIGALRM, signal.SIG_DFL)
    left = signal.setitimer(signal.ITIMER_REAL, 0.0)[0]
    try:
        with pytest.raises(EffectError) as err:
            _probe_slow(tmp_path, 'time.sleep(30.0)')
        assert str(err.value) == says
        assert signal.getsignal(signal.SIGALRM) == signal.SIG_DFL
        assert signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)
    finally:
        signal.signal(signal.SIGALRM, theirs)
        if left > 0.0:
            signal.setitimer(signal.ITIMER_REAL, left)


def test_a_slow_moment_inside_the_limit_is_taken(tmp_path, monkeypatch):
    """50 ms a call, under a 2 s limit: checked as before, no overrun, in the test's
    thread and in a worker thread (the CLI tests' user effects pass the alarm's way)."""
    _limit(monkeypatch, 2.0)
    _probe_slow(tmp_path, 'time.sleep(0.05)')
    assert _in_a_thread(tmp_path, 'time.sleep(0.05)') == []



def test_the_ladder_summary_names_a_user_effect_by_its_name():
    """``rollid ladder --add path/heel_damping.py:HeelDamping``: the summary said 'by adding
    /.../heel_damping.py:HeelDamping' while the tables say ``heel_damping``, and
    ``Ladder.table()`` put the whole path in its 'added' column. The automatic ladder (the
    effect given with --also) names it the same way; the JSON keeps the spec in 'added'."""
    import json

    from amphib_rollid.ladder import ladder

    trial = _trial(8.0, seed=31)
    manual = ladder(trial, manual=[SPEC], config=CFG)
    auto = ladder(trial, config=CFG, library=(*CFG.library, SPEC), max_steps=1)
    for lad in (manual, auto):
        assert 'by adding heel_damping;' in lad.summary, lad.summary
        assert str(EXAMPLE) not in lad.summary
        assert lad.table().splitlines()[2].split()[1] == 'heel_damping', lad.table()
        step = lad.steps[1]
        assert step.added == SPEC and step.label == 'heel_damping', lad.mode
    d = json.loads(json.dumps(manual.to_dict()))
    assert d['steps'][1]['effect'] == 'heel_damping' and d['steps'][1]['added'] == SPEC


def test_every_coefficient_of_a_ladder_step_with_a_user_effect_has_its_unit():
    """The step with the user effect printed ``1: N/Ix = 0.03, k/Ix = 15.4, h/Ix = 7.99``
    without units: ``step_units`` re-resolved the step's term names, and 'heel_damping' is
    no library name. The units come from the fitted model's own terms now."""
    import json
    import re

    from amphib_rollid.cli.ladder import ladder_lines
    from amphib_rollid.ladder import ladder, step_units

    lad = ladder(_trial(8.0, seed=31), manual=[SPEC], config=CFG)
    d = json.loads(json.dumps(lad.to_dict()))
    lines = ladder_lines(d)
    for i, s in enumerate(lad.steps):
        defs = s.model.terms.param_defs
        (params_line,) = [ln for ln in lines if ln.removeprefix('params').lstrip()
                          .startswith(f'{i}: ')]
        for q in defs:
            assert q.unit
            assert re.search(re.escape(q.key) + r' = [-+0-9.e]+ ' + re.escape(q.unit)
                             + r'(,|$)', params_line), (q.key, params_line)
    # the example file's own unit, and the library's beside it
    assert step_units(d['steps'][1])['h/Ix'] == '1/(rad s)'
    assert step_units(d['steps'][1])['N/Ix'] == '1/s'
