"""Tests of amphib_rollid.terms: composition, registry, specs, user terms, and every
term's contribution against the formula written here (and the generated RK4 loop against
scipy's solve_ivp of the same ODE written here, including memory states and aux input)."""

from __future__ import annotations

from dataclasses import dataclass
import importlib.metadata
import math
from pathlib import Path
import textwrap

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from amphib_rollid import terms as T
from amphib_rollid.simulate import Problem, estimate_scales


def test_compose_with_plus_and_keys_in_order() -> None:
    lib = T.LinearDamping() + T.QuadraticDamping() + T.LinearRestoring()
    assert isinstance(lib, T.TermLibrary)
    assert lib.names == ('linear_damping', 'quadratic_damping', 'linear_restoring')
    assert lib.keys == ('N/Ix', 'd/Ix', 'k/Ix')
    lib2 = lib + (T.CubicDamping() + T.QuadraticRestoring())
    assert lib2.keys == ('N/Ix', 'd/Ix', 'k/Ix', 'e/Ix', 'p/Ix')
    assert 'cubic_damping' in lib2 and 'coulomb_friction' not in lib2


def test_duplicate_term_is_rejected() -> None:
    with pytest.raises(ValueError, match='duplicate'):
        T.LinearDamping() + T.LinearDamping()
    with pytest.raises(ValueError, match='duplicate'):
        T.Coupling(channel='pitch') + T.Coupling(channel='pitch')


def test_couplings_to_two_channels_make_one_model() -> None:
    # the ladder adds a second coupling after the first (was refused as a duplicate name)
    lib = T.terms_from_spec('linear,coupling[pitch],coupling[yaw_rate]')
    assert lib.keys == ('N/Ix', 'k/Ix', 'c_pitch', 'c_yaw_rate')
    assert lib.aux_names() == ('pitch', 'yaw_rate')


def test_paramdef_checks_its_range() -> None:
    with pytest.raises(ValueError, match='N/Ix'):
        T.ParamDef('N/Ix', '1/s', 1.0, 0.0, 0.5)
    with pytest.raises(ValueError, match='initial'):
        T.ParamDef('k/Ix', '1/s^2', 0.0, 1.0, 2.0)


def test_spec_shorthands_are_eq9_and_eq10() -> None:
    assert T.terms_from_spec('linear').keys == ('N/Ix', 'k/Ix')
    assert T.terms_from_spec('paper').keys == ('N/Ix', 'd/Ix', 'e/Ix', 'k/Ix', 'p/Ix')


def test_spec_list_always_has_linear_terms_and_arguments() -> None:
    lib = T.terms_from_spec('quadratic_damping,coupling[heave_acc],roll_offset[moment]')
    assert lib.names[:2] == ('linear_damping', 'linear_restoring')
    assert 'c_heave_acc' in lib.keys and 'm0/Ix' in lib.keys
    assert lib.aux_names() == ('heave_acc',)
    assert T.terms_from_spec(lib.spec()).keys == lib.keys
    with pytest.raises(ValueError, match='unknown term'):
        T.terms_from_spec('paper,no_such_term')


def test_every_registered_term_builds_and_names_units() -> None:
    for name, cls in T.TERMS.items():
        term = cls()
        assert term.name == name
        assert term.symbol and term.meaning
        for p in term.params:
            assert p.unit and p.lower <= p.initial <= p.upper


def _eval(term: T.Term, x: np.ndarray, v: np.ndarray, t: np.ndarray, coef: list[float],
          aux: dict | None = None, state: list | None = None) -> np.ndarray:
    return np.asarray(term.accel(x, v, t, coef, aux or {}, state or []), dtype=float) \
        * np.ones_like(x)


def test_contributions_match_their_formulas() -> None:
    rng = np.random.default_rng(3)
    x = rng.uniform(-0.2, 0.2, 50)
    v = rng.uniform(-0.5, 0.5, 50)
    t = rng.uniform(0, 10, 50)
    pitch = rng.normal(0, 0.01, 50)
    np.testing.assert_allclose(_eval(T.LinearDamping(), x, v, t, [0.3]), -0.6 * v)
    np.testing.assert_allclose(_eval(T.LinearRestoring(), x, v, t, [7.0]), -7.0 * x)
    np.testing.assert_allclose(_eval(T.QuadraticDamping(), x, v, t, [2.0]),
                               -2.0 * np.abs(v) * v)
    np.testing.assert_allclose(_eval(T.CubicDamping(), x, v, t, [3.0]), -3.0 * v ** 3)
    np.testing.assert_allclose(_eval(T.QuadraticRestoring(), x, v, t, [4.0]),
                               -4.0 * x * np.abs(x))
    np.testing.assert_allclose(_eval(T.CubicRestoring(), x, v, t, [5.0]), -5.0 * x ** 3)
    np.testing.assert_allclose(_eval(T.CoulombFriction(), x, v, t, [0.1]),
                               -0.1 * np.tanh(v / 1e-3))
    brk = _eval(T.RestoringBreakpoint(), x, v, t, [-3.0, 0.1])
    np.testing.assert_allclose(brk, 3.0 * np.sign(x) * np.maximum(np.abs(x) - 0.1, 0.0),
                               atol=1e-15)
    np.testing.assert_allclose(_eval(T.WaveExcitation(), x, v, t, [0.2, 2.5, 0.3, 0.1]),
                               0.2 * np.exp(-0.1 * t) * np.cos(2.5 * t + 0.3))
    np.testing.assert_allclose(_eval(T.Coupling(), x, v, t, [1.5], {'pitch': pitch}),
                               1.5 * pitch)
    np.testing.assert_allclose(_eval(T.RollOffset(kind='moment'), x, v, t, [0.05]),
                               0.05 + 0 * x)
    rm = T.RadiationMemory()
    z1, z2 = rng.normal(size=50), rng.normal(size=50)
    np.testing.assert_allclose(_eval(rm, x, v, t, [2.0, 0.5, 3.0], state=[z1, z2]),
                               -2.0 * z1)
    d1, d2 = rm.state_rate(x, v, t, [2.0, 0.5, 3.0], {}, [z1, z2])
    np.testing.assert_allclose(d1, -z1 / 0.5 - 3.0 * z2 + v)
    np.testing.assert_allclose(d2, 3.0 * z1 - z2 / 0.5)


def _truth_full(t: np.ndarray, x0: float, pitch_fn, p: dict) -> np.ndarray:
    """Independent ODE: linear + quadratic damping, restoring, radiation memory as the
    convolution's two-state realisation, coupling to pitch(t), breakpoint, Coulomb."""
    def rhs(tt: float, s: np.ndarray) -> list[float]:
        x, v, z1, z2 = s
        acc = (-2 * p['N'] * v - p['d'] * abs(v) * v - p['k'] * x - p['a'] * z1
               + p['c'] * pitch_fn(tt)
               - p['dk'] * math.copysign(max(abs(x) - p['pb'], 0.0), x)
               - p['f'] * math.tanh(v / 1e-3))
        return [v, acc, -z1 / p['tau'] - p['w'] * z2 + v, p['w'] * z1 - z2 / p['tau']]
    sol = solve_ivp(rhs, (t[0], t[-1]), [x0, 0.0, 0.0, 0.0], t_eval=t, rtol=1e-10,
                    atol=1e-12, method='LSODA', max_step=0.005)
    return np.asarray(sol.y[0])


def test_generated_rk4_loop_matches_solve_ivp_with_states_and_aux() -> None:
    t = np.arange(0.0, 10.0, 0.01)
    pitch = 0.01 * np.sin(1.3 * t)
    p = dict(N=0.03, d=0.5, k=9.0, a=0.8, tau=0.7, w=2.0, c=2.0, dk=-2.0, pb=0.05, f=0.004)
    y_true = _truth_full(t, 0.1, lambda tt: 0.01 * math.sin(1.3 * tt), p)
    lib = T.terms_from_spec('linear,quadratic_damping,radiation_memory,coupling[pitch],'
                            'restoring_breakpoint,coulomb_friction')
    assert lib.n_states == 2
    coef = {'N/Ix': p['N'], 'k/Ix': p['k'], 'd/Ix': p['d'], 'a_r': p['a'],
            'tau_r': p['tau'], 'omega_r': p['w'], 'c_pitch': p['c'], 'dk/Ix': p['dk'],
            'phi_b': p['pb'], 'f/Ix': p['f']}
    th = [coef[k] for k in lib.keys] + [0.1, 0.0]
    prob = Problem(lib, t, y_true, {'pitch': pitch}, 4, estimate_scales(t, y_true))
    y, _ = prob.simulate(th)
    # aux is linearly interpolated between samples: error O(dt^2 * pitch'') is tiny
    assert np.max(np.abs(y - y_true)) < 2e-5 * np.max(np.abs(y_true))
    yb, _ = prob.simulate_batch(np.array([th, th]))
    np.testing.assert_allclose(yb[:, 1], y, rtol=1e-12, atol=1e-15)


def test_roll_offset_bias_shifts_measurement_only() -> None:
    t = np.arange(0.0, 5.0, 0.01)
    lib = T.terms_from_spec('linear,roll_offset')
    lin = T.terms_from_spec('linear')
    sc = estimate_scales(t, np.cos(3 * t))
    y1, _ = Problem(lib, t, 0 * t, {}, 1, sc).simulate([0.05, 9.0, 0.01, 0.1, 0.0])
    y0, _ = Problem(lin, t, 0 * t, {}, 1, sc).simulate([0.05, 9.0, 0.1, 0.0])
    np.testing.assert_allclose(y1 - y0, 0.01, atol=1e-15)


USER_TERM = textwrap.dedent('''
    from dataclasses import dataclass
    import numpy as np
    from amphib_rollid.terms import ParamDef, Term

    @dataclass(frozen=True)
    class QuarticRestoring(Term):
        name: str = 'quartic_restoring'
        symbol: str = '-(r/Ix)*phi^3*|phi|'
        meaning: str = 'test-only user term without a code template'
        params: tuple = (ParamDef('r/Ix', '1/(s^2 rad^3)', -1e9, 1e9, 0.0),)
        role: str = 'restoring'

        def accel(self, phi, phi_dot, t, coef, aux, state):
            return -coef[0] * phi ** 3 * np.abs(phi)
''')


def test_user_term_from_file_is_simulated(tmp_path: Path) -> None:
    f = tmp_path / 'myterm.py'
    f.write_text(USER_TERM)
    lib = T.terms_from_spec(f'linear,{f}:QuarticRestoring')
    assert lib.keys == ('N/Ix', 'k/Ix', 'r/Ix')
    t = np.arange(0.0, 5.0, 0.01)
    r = 2000.0

    def rhs(tt: float, s: np.ndarray) -> list[float]:
        return [s[1], -0.1 * s[1] - 9.0 * s[0] - r * s[0] ** 3 * abs(s[0])]
    y_true = solve_ivp(rhs, (0, t[-1]), [0.2, 0.0], t_eval=t, rtol=1e-11, atol=1e-13).y[0]
    prob = Problem(lib, t, y_true, {}, 2, estimate_scales(t, y_true))
    y, _ = prob.simulate([0.05, 9.0, r, 0.2, 0.0])
    assert np.max(np.abs(y - y_true)) < 1e-6
    with pytest.raises(ValueError, match='no file'):
        T.terms_from_spec('linear,/nonexistent/x.py:Foo')


@dataclass(frozen=True)
class _EpTerm(T.Term):
    name: str = 'ep_term'
    symbol: str = '-(g/Ix)*phi_dot*|phi|'
    meaning: str = 'entry-point test term'
    params: tuple[T.ParamDef, ...] = (T.ParamDef('g/Ix', '1/(s rad)', 0.0, 1e3, 0.0),)

    def code(self, c, s, a):  # type: ignore[no-untyped-def]
        return f'-{c[0]}*{{v}}*abs({{x}})'


def test_entry_point_group_provides_user_terms(monkeypatch: pytest.MonkeyPatch) -> None:
    class _EP:
        name = 'ep_term'
        value = 'tests:_EpTerm'

        def load(self) -> type:
            return _EpTerm

    real = importlib.metadata.entry_points

    def fake(**kw):  # type: ignore[no-untyped-def]
        if kw.get('group') == T.ENTRY_POINT_GROUP:
            return [_EP()]
        return real(**kw)
    monkeypatch.setattr(importlib.metadata, 'entry_points', fake)
    lib = T.terms_from_spec('paper,ep_term')
    assert lib.keys[-1] == 'g/Ix'
    assert 'ep_term' in T.available_terms()
