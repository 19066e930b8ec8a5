"""A user effect (src/amphib_rollid/examples/heel_damping.py) is loaded from its file, found
by the diagnosis on data that contain it (truth: a scipy ODE written here), and makes the
error fall; on data without it, it is not significant."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from amphib_rollid.diagnose import DiagnoseConfig, diagnose
from amphib_rollid.terms import terms_from_spec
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
