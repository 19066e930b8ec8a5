"""Named physical terms of the roll free-decay equation, composable with ``+``.

A roll model is ``phi_ddot = sum of term contributions`` (all per unit roll inertia, so
every coefficient is "something over I_x"). Each term is a small frozen dataclass with a
``name``, a ``symbol`` (the moment it adds, as text), an ``equation`` reference, a physical
``meaning`` and its coefficients as :class:`ParamDef` (key such as ``'N/Ix'``, unit, hard
bounds, initial value). Terms are added like pysindy's feature libraries::

    lib = LinearDamping() + LinearRestoring() + QuadraticDamping()

The paper's models (Luo, Song & Li, eqs. 9 and 10) are ``terms_from_spec('linear')`` and
``terms_from_spec('paper')``; the rest of the library (issue 6) models effects a tank test
can hide: cubic restoring, Coulomb friction, a restoring breakpoint (side body leaving the
water), wave excitation, radiation memory (two internal states), roll offset and coupling
to a measured auxiliary channel.

Fast simulation
---------------
Every built-in term also gives its contribution as a Python expression template
(:meth:`Term.code`), so that :mod:`amphib_rollid.model` can generate one tight RK4 loop per
library (pure-Python floats for one trajectory, NumPy arrays for a GA population). A user
term only needs :meth:`Term.accel`; the generated loop then calls it (slower, still correct).

User terms
----------
A user term is a frozen dataclass subclassing :class:`Term` that sets ``name``,
``symbol``, ``meaning``, ``params`` and implements :meth:`Term.accel`. It is reached as
``'path/to/file.py:ClassName'`` in a spec, or by name when a distribution declares it in
the entry-point group ``amphib_rollid.terms`` (``name = module:ClassName``).

References
----------
.. [1] Luo, Song & Li (2020), "Navigation stability of amphibious armored vehicles",
   eqs. (9)-(12).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
import ctypes
from dataclasses import dataclass, field, replace
import functools
import importlib.metadata
import importlib.util
import math
from pathlib import Path
import re
import signal
import sys
import threading
from typing import Any, ClassVar
import warnings

import numpy as np
from numpy.typing import NDArray

from amphib_rollid.errors import RollIdError

__all__ = ['IdentificationError', 'EffectError', 'ROLES', 'check_effect_moments',
    'is_user_term',
    'ParamDef', 'Term', 'TermLibrary', 'DataScales', 'TERMS', 'terms_from_spec',
    'LinearDamping', 'LinearRestoring', 'QuadraticDamping', 'CubicDamping',
    'QuadraticRestoring', 'CubicRestoring', 'CoulombFriction', 'RestoringBreakpoint',
    'WaveExcitation', 'RadiationMemory', 'DelayedMemory', 'RollOffset', 'Coupling',
    'ENTRY_POINT_GROUP',
]

class IdentificationError(RollIdError, ValueError):
    """A user-caused error of the identification core (bad term spec, data that are not a
    decay, a missing auxiliary channel): one line; a RollIdError for the CLI and a
    ValueError for library callers."""


class EffectError(RollIdError):
    """A user effect (a term from a file or an entry point) misbehaved while it was
    evaluated: its moment raised, returned NaN/inf on the data, or returned something that
    is not a number. One line naming the effect and what it did.

    Deliberately *not* a ValueError: the estimators take a ValueError (or an arithmetic
    error) inside a free run for a diverging candidate and go on; a broken effect must
    stop the fit instead of vanishing from it.
    """


#: The roles a term can have (what it models; see :attr:`Term.role`).
ROLES = ('damping', 'restoring', 'external', 'memory', 'output')


#: Entry-point group through which installed distributions contribute user terms.
ENTRY_POINT_GROUP = 'amphib_rollid.terms'

Array = NDArray[np.float64]


@dataclass(frozen=True)
class ParamDef:
    """One coefficient of a term.

    Parameters
    ----------
    key : str
        Name used everywhere (JSON, equations, ``params_``), e.g. ``'N/Ix'``.
    unit : str
        SI unit of the coefficient, e.g. ``'1/s'``.
    lower, upper : float
        Hard bounds enforced by every estimator (``lower <= upper``).
    initial : float
        Default start value (used when no data-driven start is available).
    linear : bool
        True when the term's contribution is proportional to this coefficient (so that
        equation-error least squares can estimate it directly).
    null : float or None
        Value at which the whole term contributes nothing (used to warm-start a nested
        model exactly at the simpler optimum); None when the coefficient is not the one
        switching the term off.
    description : str
        Physical meaning.
    """

    key: str
    unit: str
    lower: float
    upper: float
    initial: float
    linear: bool = True
    null: float | None = 0.0
    description: str = ''

    def __post_init__(self) -> None:
        if not self.key:
            raise ValueError('ParamDef.key must be a non-empty string')
        for name in ('lower', 'upper', 'initial'):
            if math.isnan(float(getattr(self, name))):
                raise ValueError(f'ParamDef {self.key}: {name} must not be NaN')
        if not self.lower <= self.upper:
            raise ValueError(f'ParamDef {self.key}: lower {self.lower} must be <= upper '
                             f'{self.upper} ({self.unit})')
        if not self.lower <= self.initial <= self.upper:
            raise ValueError(f'ParamDef {self.key}: initial {self.initial} outside '
                             f'[{self.lower}, {self.upper}] {self.unit}')
        if self.null is not None and not self.lower <= self.null <= self.upper:
            raise ValueError(f'ParamDef {self.key}: null {self.null} outside '
                             f'[{self.lower}, {self.upper}] {self.unit}')


@dataclass(frozen=True)
class DataScales:
    """Scales of a decay record, used to place starting values and GA search boxes.

    Parameters
    ----------
    omega_rps : float, rad/s
        Estimated (damped) roll frequency, > 0.
    phi_amp_rad : float, rad
        Largest |phi| of the record, > 0.
    duration_s : float, s
        Length of the record, > 0.
    aux_std : mapping of str to float
        Standard deviation of each auxiliary channel (its own unit).
    """

    omega_rps: float
    phi_amp_rad: float
    duration_s: float
    aux_std: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ('omega_rps', 'phi_amp_rad', 'duration_s'):
            v = float(getattr(self, name))
            if not (v > 0.0 and math.isfinite(v)):
                raise ValueError(f'DataScales.{name} must be finite and > 0, got {v}')

    @property
    def rate_amp(self) -> float:
        """Roll-rate scale omega * amplitude, rad/s."""
        return self.omega_rps * self.phi_amp_rad

    @property
    def acc_amp(self) -> float:
        """Roll-acceleration scale omega^2 * amplitude, rad/s^2."""
        return self.omega_rps ** 2 * self.phi_amp_rad


def is_user_class(cls: type) -> bool:
    """Whether a term class is a user effect (defined outside the amphib_rollid package)."""
    mod = str(getattr(cls, '__module__', '') or '')
    return not (mod == 'amphib_rollid' or mod.startswith('amphib_rollid.'))


def is_user_term(term: object) -> bool:
    """Whether ``term`` is a user effect (see :func:`is_user_class`)."""
    return is_user_class(type(term))


def _effect_label(term: object) -> str:
    name = getattr(term, 'name', '')
    return name if isinstance(name, str) and name else type(term).__name__


def _raised(err: BaseException) -> str:
    """``Type: message`` of an exception, on one line."""
    text = ' '.join(str(err).split())
    return f'{type(err).__name__}: {text}' if text else type(err).__name__


def _not_a_number(out: Any) -> str | None:
    """What ``out`` is when it is not a real number or a real NumPy array (else None)."""
    if isinstance(out, (bool, np.bool_)):
        return 'bool'
    if isinstance(out, (int, float, np.integer, np.floating)):
        return None
    if isinstance(out, np.ndarray):
        return None if out.dtype.kind in 'iuf' else f'an array of {out.dtype}'
    return 'None' if out is None else type(out).__name__


def _guarded(fn: Callable[..., Any], meth: str) -> Callable[..., Any]:
    """``fn`` (a user term's method) with its failures as one-line :class:`EffectError`.

    ``accel`` / ``state_rate``: arithmetic errors and ValueError pass unchanged (a free run
    of a diverging candidate raises them, and the estimators take it as diverged; on the
    data such an error is caught by :func:`check_effect_moments`); any other exception or
    a ``SystemExit`` is the effect's failure; so is a result that is not a number. The
    other methods (``code``, ``search_bounds``, ``start``, ...): any exception.
    """
    evaluation = meth in ('accel', 'state_rate')
    what = {'accel': 'its moment', 'state_rate': 'its state_rate()'}.get(meth, f'its {meth}()')

    @functools.wraps(fn)
    def guarded(self: Any, *args: Any, **kwargs: Any) -> Any:
        try:
            out = fn(self, *args, **kwargs)
        except RollIdError:
            raise
        except (ArithmeticError, ValueError) as err:
            if evaluation:
                raise
            raise EffectError(f'effect {_effect_label(self)}: {what} raised {_raised(err)}'
                              ) from err
        except (Exception, SystemExit) as err:
            raise EffectError(f'effect {_effect_label(self)}: {what} raised {_raised(err)}'
                              ) from err
        if meth == 'accel' and type(out) is not float:
            bad = _not_a_number(out)
            if bad is not None:
                raise EffectError(f'effect {_effect_label(self)}: its moment returned {bad}, '
                                  f'not a float array')
        elif meth == 'state_rate':
            bad = 'None' if out is None else (
                None if isinstance(out, (list, tuple)) else type(out).__name__)
            bad = bad or next((b for b in map(_not_a_number, out) if b is not None), None)
            if bad is not None:
                raise EffectError(f'effect {_effect_label(self)}: its state_rate() returned '
                                  f'{bad}, not a list of float arrays')
        return out

    guarded._effect_guarded = True  # type: ignore[attr-defined]
    return guarded


#: The methods of a user term that are guarded (see :meth:`Term.__init_subclass__`).
_GUARDED = ('accel', 'state_rate', 'code', 'state_code', 'output_code', 'aux_names',
            'search_bounds', 'start')


@dataclass(frozen=True)
class Term:
    """Base class of a named term: a contribution to ``phi_ddot`` (rad/s^2).

    Subclasses set the fields' defaults and implement :meth:`accel` (and, for speed,
    :meth:`code`). Terms with internal states (``n_states > 0``) implement
    :meth:`state_rate` / :meth:`state_code`; terms reading measured channels list them in
    :meth:`aux_names`; a measurement offset is :meth:`output_code`.

    Attributes
    ----------
    name : str
        Registry name, e.g. ``'quadratic_damping'``.
    symbol : str
        The contribution as text, e.g. ``'-(d/Ix)|phi_dot|phi_dot'``.
    equation : str
        Source of the term (equation number or model).
    meaning : str
        Physical meaning in words.
    params : tuple of ParamDef
        The coefficients, in the order ``coef`` is passed.
    role : str
        'damping', 'restoring', 'external', 'memory' or 'output' (what the term models;
        :meth:`RollDecayModel.damping_ratio` uses the damping and restoring ones).
    """

    name: str = ''
    symbol: str = ''
    equation: str = ''
    meaning: str = ''
    params: tuple[ParamDef, ...] = ()
    role: str = 'damping'

    n_states: ClassVar[int] = 0

    def __init_subclass__(cls, **kwargs: Any) -> None:
        """A term class defined outside amphib_rollid (a user effect) gets the methods it
        overrides guarded (:func:`_guarded`): an exception (in :meth:`accel` /
        :meth:`state_rate` one that is not arithmetic), a ``SystemExit``, or a moment that
        is not a number becomes an :class:`EffectError` naming the effect, wherever the
        estimators call it."""
        super().__init_subclass__(**kwargs)
        if is_user_class(cls):
            for meth in _GUARDED:
                fn = cls.__dict__.get(meth)
                if callable(fn) and not getattr(fn, '_effect_guarded', False):
                    setattr(cls, meth, _guarded(fn, meth))

    # --- evaluation -------------------------------------------------------------------
    def accel(self, phi: Any, phi_dot: Any, t: Any, coef: Sequence[Any],
              aux: Mapping[str, Any], state: Sequence[Any]) -> Any:
        """Contribution to phi_ddot, rad/s^2 (NumPy arrays or floats).

        Parameters
        ----------
        phi : float or ndarray, rad
        phi_dot : float or ndarray, rad/s
        t : float or ndarray, s (time since release)
        coef : sequence of float
            This term's coefficients, in the order of :attr:`params`.
        aux : mapping of str to float or ndarray
            Auxiliary channels at ``t`` (only those of :meth:`aux_names` are used).
        state : sequence of float or ndarray
            This term's internal states (empty when ``n_states == 0``).
        """
        src = self.code([f'coef[{i}]' for i in range(len(self.params))],
                        [f'state[{i}]' for i in range(self.n_states)],
                        {a: f'aux[{a!r}]' for a in self.aux_names()})
        if src is None:
            raise NotImplementedError(f'term {self.name}: accel() not implemented')
        ns = dict(NUMPY_NS)
        ns.update(x=phi, v=phi_dot, t=t, coef=coef, aux=aux, state=state)
        return eval(src.format(x='x', v='v', t='t'), ns)  # noqa: S307 - own templates

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str | None:
        """Python expression template of :meth:`accel` for the generated RK4 loop.

        ``c``/``s``/``a`` are the variable names of the coefficients, states and aux
        values; the template may use ``{x}``, ``{v}``, ``{t}`` (roll, rate, time) and the
        functions ``abs, tanh, exp, cos, sin, copysign, sqrt``. None = no template (the
        loop then calls :meth:`accel`).
        """
        return None

    def state_rate(self, phi: Any, phi_dot: Any, t: Any, coef: Sequence[Any],
                   aux: Mapping[str, Any], state: Sequence[Any]) -> list[Any]:
        """Time derivatives of the internal states (empty list for stateless terms)."""
        srcs = self.state_code([f'coef[{i}]' for i in range(len(self.params))],
                               [f'state[{i}]' for i in range(self.n_states)],
                               {a: f'aux[{a!r}]' for a in self.aux_names()})
        ns = dict(NUMPY_NS)
        ns.update(x=phi, v=phi_dot, t=t, coef=coef, aux=aux, state=state)
        return [eval(src.format(x='x', v='v', t='t'), ns) for src in srcs]  # noqa: S307

    def state_code(self, c: Sequence[str], s: Sequence[str],
                   a: Mapping[str, str]) -> list[str]:
        """Expression templates of the state derivatives (see :meth:`code`)."""
        return []

    def output_code(self, c: Sequence[str]) -> str | None:
        """Expression of an additive offset of the measured roll (rad), or None."""
        return None

    def aux_names(self) -> tuple[str, ...]:
        """Auxiliary channels (keys of ``Trial.aux``) this term reads."""
        return ()

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        """Data-scaled search box for each coefficient (GA box, clipped to hard bounds)."""
        return [(p.lower, p.upper) for p in self.params]

    def start(self, scales: DataScales) -> list[float]:
        """Data-scaled starting value of each coefficient (inside the hard bounds)."""
        return [p.initial for p in self.params]

    # --- composition ------------------------------------------------------------------
    def __add__(self, other: Term | TermLibrary) -> TermLibrary:
        return TermLibrary((self,)) + other

    @property
    def keys(self) -> tuple[str, ...]:
        """Coefficient keys of this term."""
        return tuple(p.key for p in self.params)


def _clip(lo: float, hi: float, p: ParamDef) -> tuple[float, float]:
    lo2, hi2 = max(lo, p.lower), min(hi, p.upper)
    if lo2 > hi2:
        return (p.lower, p.upper)
    return (lo2, hi2)


def _inside(v: float, p: ParamDef) -> float:
    return float(min(max(v, p.lower), p.upper))


# ------------------------------------------------------------------------------------
# The paper's terms, eqs. (9) and (10)
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LinearDamping(Term):
    """Linear damping ``-2 (N/Ix) phi_dot`` of eq. (9)."""

    name: str = 'linear_damping'
    symbol: str = '-2(N/Ix)*phi_dot'
    equation: str = 'Eq. (9) of Luo, Song & Li (2020)'
    meaning: str = 'linear (wave-radiation and skin-friction) roll damping'
    params: tuple[ParamDef, ...] = (
        ParamDef('N/Ix', '1/s', 0.0, 100.0, 0.05, description='linear damping over inertia'),)

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'-2.0*{c[0]}*{{v}}'  # Eq. (9)

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        return [_clip(0.0, 0.25 * scales.omega_rps, self.params[0])]

    def start(self, scales: DataScales) -> list[float]:
        return [_inside(0.05 * scales.omega_rps, self.params[0])]


@dataclass(frozen=True)
class LinearRestoring(Term):
    """Linear restoring ``-(k/Ix) phi`` of eq. (9)."""

    name: str = 'linear_restoring'
    symbol: str = '-(k/Ix)*phi'
    equation: str = 'Eq. (9) of Luo, Song & Li (2020)'
    meaning: str = 'hydrostatic restoring (GM) per unit inertia'
    params: tuple[ParamDef, ...] = (
        ParamDef('k/Ix', '1/s^2', 0.0, 1.0e5, 1.0, null=None,
                 description='restoring stiffness over inertia (omega_n^2)'),)
    role: str = 'restoring'

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'-{c[0]}*{{x}}'  # Eq. (9)

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        w2 = scales.omega_rps ** 2
        return [_clip(0.7 * w2, 1.4 * w2, self.params[0])]

    def start(self, scales: DataScales) -> list[float]:
        return [_inside(scales.omega_rps ** 2, self.params[0])]


@dataclass(frozen=True)
class QuadraticDamping(Term):
    """Quadratic (eddy/viscous) damping ``-(d/Ix)|phi_dot|phi_dot`` of eq. (10)."""

    name: str = 'quadratic_damping'
    symbol: str = '-(d/Ix)*|phi_dot|*phi_dot'
    equation: str = 'Eq. (10) of Luo, Song & Li (2020)'
    meaning: str = 'quadratic damping: eddy making and bilge/side-body vortex shedding'
    params: tuple[ParamDef, ...] = (
        ParamDef('d/Ix', '1/rad', 0.0, 1.0e4, 0.0, description='quadratic damping'),)

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'-{c[0]}*abs({{v}})*{{v}}'  # Eq. (10)

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        return [_clip(0.0, 0.5 * scales.omega_rps / scales.rate_amp, self.params[0])]


@dataclass(frozen=True)
class CubicDamping(Term):
    """Cubic damping ``-(e/Ix) phi_dot^3`` of eq. (10)."""

    name: str = 'cubic_damping'
    symbol: str = '-(e/Ix)*phi_dot^3'
    equation: str = 'Eq. (10) of Luo, Song & Li (2020)'
    meaning: str = 'cubic damping (smooth odd nonlinearity of the damping moment)'
    params: tuple[ParamDef, ...] = (
        ParamDef('e/Ix', 's/rad^2', 0.0, 1.0e6, 0.0, description='cubic damping'),)

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'-{c[0]}*{{v}}*{{v}}*{{v}}'  # Eq. (10)

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        return [_clip(0.0, 0.5 * scales.omega_rps / scales.rate_amp ** 2, self.params[0])]


@dataclass(frozen=True)
class QuadraticRestoring(Term):
    """Quadratic restoring ``-(p/Ix) phi|phi|`` of eq. (10)."""

    name: str = 'quadratic_restoring'
    symbol: str = '-(p/Ix)*phi*|phi|'
    equation: str = 'Eq. (10) of Luo, Song & Li (2020)'
    meaning: str = 'restoring that stiffens (p>0) or softens (p<0) with heel'
    params: tuple[ParamDef, ...] = (
        ParamDef('p/Ix', '1/(s^2 rad)', -1.0e6, 1.0e6, 0.0, description='quadratic restoring'),)
    role: str = 'restoring'

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'-{c[0]}*{{x}}*abs({{x}})'  # Eq. (10)

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        b = 0.5 * scales.omega_rps ** 2 / scales.phi_amp_rad
        return [_clip(-b, b, self.params[0])]


# ------------------------------------------------------------------------------------
# The rest of the library (issue 6)
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CubicRestoring(Term):
    """Cubic restoring ``-(q/Ix) phi^3`` (nonlinear GZ curve)."""

    name: str = 'cubic_restoring'
    symbol: str = '-(q/Ix)*phi^3'
    equation: str = 'GZ-curve expansion (odd cubic)'
    meaning: str = 'nonlinear righting arm: stiffening or softening ~ phi^3'
    params: tuple[ParamDef, ...] = (
        ParamDef('q/Ix', '1/(s^2 rad^2)', -1.0e7, 1.0e7, 0.0, description='cubic restoring'),)
    role: str = 'restoring'

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'-{c[0]}*{{x}}*{{x}}*{{x}}'

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        b = 0.5 * scales.omega_rps ** 2 / scales.phi_amp_rad ** 2
        return [_clip(-b, b, self.params[0])]


@dataclass(frozen=True)
class CoulombFriction(Term):
    """Coulomb friction ``-(f/Ix) tanh(phi_dot / width)``.

    The sign function is smoothed with ``width_rps`` (default 1e-3 rad/s = 0.057 deg/s,
    far below the roll rates of a decay, so the smoothing changes the moment only within
    a few milliseconds of each rate reversal; it keeps the ODE Lipschitz for RK4).
    """

    name: str = 'coulomb_friction'
    symbol: str = '-(f/Ix)*sign(phi_dot)'
    equation: str = 'dry friction, sign smoothed by tanh(phi_dot/width)'
    meaning: str = 'constant-magnitude friction moment (tether, guide, bearing)'
    params: tuple[ParamDef, ...] = (
        ParamDef('f/Ix', 'rad/s^2', 0.0, 1.0e3, 0.0, description='friction moment'),)
    width_rps: float = 1.0e-3

    def __post_init__(self) -> None:
        if not self.width_rps > 0.0:
            raise ValueError(f'CoulombFriction.width_rps must be > 0 rad/s, '
                             f'got {self.width_rps}')

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'-{c[0]}*tanh({{v}}*{1.0 / self.width_rps!r})'

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        return [_clip(0.0, 0.3 * scales.acc_amp, self.params[0])]


@dataclass(frozen=True)
class RestoringBreakpoint(Term):
    """Stiffness change beyond a heel angle: ``-(dk/Ix) sign(phi) max(|phi| - phi_b, 0)``.

    Models a side body leaving (dk < 0) or entering (dk > 0) the water at ``phi_b``; the
    restoring moment stays continuous, its slope jumps by dk/Ix.
    """

    name: str = 'restoring_breakpoint'
    symbol: str = '-(dk/Ix)*sign(phi)*max(|phi|-phi_b, 0)'
    equation: str = 'piecewise-linear GZ (side body emergence)'
    meaning: str = 'restoring stiffness changes beyond heel phi_b (side body leaves the water)'
    params: tuple[ParamDef, ...] = (
        ParamDef('dk/Ix', '1/s^2', -1.0e5, 1.0e5, 0.0, description='stiffness change'),
        ParamDef('phi_b', 'rad', 0.0, 1.0, 0.05, linear=False, null=None,
                 description='breakpoint heel angle'),
    )
    role: str = 'restoring'

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        # 0.5*(u + |u|) = max(u, 0) for floats and arrays alike
        return (f'-{c[0]}*copysign(0.5*(abs({{x}})-{c[1]}+abs(abs({{x}})-{c[1]})), {{x}})')

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        w2 = scales.omega_rps ** 2
        a = scales.phi_amp_rad
        return [_clip(-w2, w2, self.params[0]), _clip(0.05 * a, 0.95 * a, self.params[1])]

    def start(self, scales: DataScales) -> list[float]:
        return [0.0, _inside(0.5 * scales.phi_amp_rad, self.params[1])]


@dataclass(frozen=True)
class WaveExcitation(Term):
    """External harmonic moment ``(A_w) exp(-sigma_w t) cos(omega_w t + psi_w)``.

    E.g. a tank wave or a seiche reflected from the walls, present during the decay. Fitted
    near 2-5 times the roll frequency it is more likely a harmonic of a nonlinear term the
    model form misses (a calm-water tank decay got one at 3.04 omega_0;
    :func:`amphib_rollid.diagnose.forcing_multiple`), which the meaning says too: it is the
    candidate JSON's ``meaning``.
    """

    name: str = 'wave_excitation'
    symbol: str = 'A_w*exp(-sigma_w*t)*cos(omega_w*t + psi_w)'
    equation: str = 'decaying harmonic forcing'
    meaning: str = ('external harmonic moment (tank waves, seiche) with fitted decay, or, '
                    'fitted near a multiple (2-5 x) of the roll frequency, more likely a '
                    'harmonic of a nonlinear term the model form misses')
    params: tuple[ParamDef, ...] = (
        ParamDef('A_w', 'rad/s^2', 0.0, 1.0e4, 0.0, description='moment amplitude / Ix'),
        ParamDef('omega_w', 'rad/s', 0.01, 1.0e3, 1.0, linear=False, null=None,
                 description='forcing frequency'),
        ParamDef('psi_w', 'rad', -2.0 * math.pi, 2.0 * math.pi, 0.0, linear=False, null=None,
                 description='forcing phase at release (bounds +-2 pi so that a fit can '
                             'pass through +-pi)'),
        ParamDef('sigma_w', '1/s', 0.0, 100.0, 0.0, linear=False, null=None,
                 description='forcing decay rate'),
    )
    role: str = 'external'

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'{c[0]}*exp(-{c[3]}*{{t}})*cos({c[1]}*{{t}}+{c[2]})'

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        w = scales.omega_rps
        p = self.params
        return [_clip(0.0, 0.5 * scales.acc_amp, p[0]), _clip(0.3 * w, 3.0 * w, p[1]),
                _clip(-math.pi, math.pi, p[2]), _clip(0.0, 0.5 * w, p[3])]

    def start(self, scales: DataScales) -> list[float]:
        return [0.0, _inside(scales.omega_rps, self.params[1]), 0.0, 0.0]


@dataclass(frozen=True)
class RadiationMemory(Term):
    """Convolution (memory) damping ``-int_0^t K(tau) phi_dot(t - tau) dtau``.

    Kernel ``K(tau) = a exp(-tau/tau_r) cos(omega_r tau)`` (Cummins-type retardation, e.g.
    the wave reflected between side body and hull), realised exactly by two states
    ``z = z1 + i z2``, ``z' = (-1/tau_r + i omega_r) z + phi_dot``; contribution ``-a z1``.
    States start at 0 (the model is held still before release).
    """

    name: str = 'radiation_memory'
    symbol: str = '-int K(tau) phi_dot(t-tau) dtau, K = a exp(-tau/tau_r) cos(omega_r tau)'
    equation: str = 'Cummins (1962) convolution, 2-state realisation'
    meaning: str = 'frequency-dependent (memory) damping: radiated wave reflected back'
    params: tuple[ParamDef, ...] = (
        ParamDef('a_r', '1/s^2', 0.0, 1.0e5, 0.0,
                 description='kernel amplitude (>= 0: a passive kernel, i.e. radiation '
                             'damping >= 0 at every frequency)'),
        ParamDef('tau_r', 's', 1.0e-3, 1.0e3, 0.5, linear=False, null=None,
                 description='kernel decay time'),
        ParamDef('omega_r', 'rad/s', 0.0, 1.0e3, 1.0, linear=False, null=None,
                 description='kernel oscillation frequency'),
    )
    role: str = 'memory'
    n_states: ClassVar[int] = 2

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str | None:
        return f'-{c[0]}*{s[0]}'

    def state_code(self, c: Sequence[str], s: Sequence[str],
                   a: Mapping[str, str]) -> list[str]:
        return [f'-{s[0]}/{c[1]}-{c[2]}*{s[1]}+{{v}}', f'{c[2]}*{s[0]}-{s[1]}/{c[1]}']

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        w = scales.omega_rps
        p = self.params
        return [_clip(0.0, w * w, p[0]), _clip(0.2 / w, 20.0 / w, p[1]),
                _clip(0.0, 3.0 * w, p[2])]

    def start(self, scales: DataScales) -> list[float]:
        w = scales.omega_rps
        return [0.0, _inside(2.0 / w, self.params[1]), _inside(w, self.params[2])]

    def delay_s(self, coef: Sequence[float]) -> float:
        """Transit delay of the kernel, s (none here)."""
        return 0.0

    def radiation_damping(self, omega_rps: Any, coef: Sequence[float]) -> Any:
        """The damping the memory adds at frequency ``omega`` per unit inertia, 1/s.

        The in-phase part of the kernel's transform, ``Re K^(omega)``, with
        ``K^(omega) = a exp(-i omega tau_d) (1/2) [1/(1/tau_r + i(omega - omega_r)) +
        1/(1/tau_r + i(omega + omega_r))]``: against a roll rate ``exp(i omega t)`` the
        memory moment is ``-K^(omega)`` times it, so its real part adds to eq. (9)'s
        ``2 N/Ix`` and its imaginary part acts as added inertia. Without a delay it is
        ``a`` times two positive Lorentzians (passive for ``a >= 0``); a delay turns it, so
        that a reflected wave can take damping away at some frequencies.
        """
        a, tau, wr = float(coef[0]), float(coef[1]), float(coef[2])
        w = np.asarray(omega_rps, dtype=float)
        al = 1.0 / tau
        g = 0.5 * (1.0 / (al + 1j * (w - wr)) + 1.0 / (al + 1j * (w + wr)))
        return a * np.real(np.exp(-1j * w * self.delay_s(coef)) * g)


def read_delayed(t: Any, z: Any, delay: float) -> Any:
    """``z`` (given at the instants ``t``) read ``delay`` earlier by linear interpolation,
    0 before the first instant (the model is held still before release)."""
    return np.interp(t - delay, t, z, left=0.0)


@dataclass(frozen=True)
class DelayedMemory(RadiationMemory):
    """Radiation memory whose reflected wave returns after a transit delay ``tau_d``.

    Kernel ``K(tau) = a exp(-(tau - tau_d)/tau_r) cos(omega_r (tau - tau_d))`` for ``tau >=
    tau_d``, 0 before: the wave radiated by a side body crosses the gap to the hull and
    comes back (``tau_d ~ 2 gap / c_g``) before it acts on the roll. Since the convolution
    with a shifted kernel is the undelayed memory state taken ``tau_d`` earlier, the two
    states are those of :class:`RadiationMemory` and the contribution is ``-a z1(t -
    tau_d)`` (0 while ``t < tau_d``: the model is held still before release).

    The generated RK4 loop keeps ``z1`` at the sample instants and interpolates it
    linearly at ``t - tau_d`` (for a delay shorter than one sample interval, between the
    last stored sample and the stage's own value). ``code`` receives the name of that
    delayed value as the entry after the term's states (``s[n_states]``); :meth:`accel` on
    arrays interpolates the state history it is given.
    """

    name: str = 'delayed_memory'
    symbol: str = ('-int K(tau) phi_dot(t-tau) dtau, K = a exp(-(tau-tau_d)/tau_r) '
                   'cos(omega_r (tau-tau_d)), tau >= tau_d')
    equation: str = 'Cummins (1962) convolution with a transport delay, 2 states + delay line'
    meaning: str = ('delayed memory damping: the radiated wave reflected by the hull '
                    'returns after a transit time')
    params: tuple[ParamDef, ...] = (
        replace(RadiationMemory.params[0],
                description='kernel amplitude (>= 0; with the delay the kernel takes damping '
                            'away at some frequencies: passive only while 2 N/Ix + its '
                            'radiation_damping stays >= 0, which the diagnosis checks)'),
    ) + RadiationMemory.params[1:] + (
        ParamDef('tau_d', 's', 0.0, 30.0, 0.5, linear=False, null=None,
                 description='transit delay of the reflected wave (2 gap / group speed)'),)

    #: index (in ``params``) of the delay, and which state is read delayed
    delay_param: ClassVar[int] = 3
    delayed_state: ClassVar[int] = 0

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str | None:
        if len(s) <= self.n_states:
            return None         # no delay line (vectorised paths): use accel()
        return f'-{c[0]}*{s[self.n_states]}'

    def accel(self, phi: Any, phi_dot: Any, t: Any, coef: Sequence[Any],
              aux: Mapping[str, Any], state: Sequence[Any]) -> Any:
        z1 = np.asarray(state[0], dtype=float) if state else np.zeros(1)
        tt = np.asarray(t, dtype=float)
        if z1.ndim == 0 or tt.ndim == 0 or z1.size != tt.size:
            return -coef[0] * 0.0 * z1      # no history: nothing has returned yet
        return -coef[0] * read_delayed(tt, z1, float(coef[3]))

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        period = 2.0 * math.pi / scales.omega_rps
        return super().search_bounds(scales) + [_clip(0.1 * period, 2.0 * period,
                                                      self.params[3])]

    def start(self, scales: DataScales) -> list[float]:
        period = 2.0 * math.pi / scales.omega_rps
        return super().start(scales) + [_inside(0.5 * period, self.params[3])]

    def delay_s(self, coef: Sequence[float]) -> float:
        return float(coef[3])


@dataclass(frozen=True)
class RollOffset(Term):
    """Roll offset: a sensor/mounting bias ``phi_meas = phi + b`` (``kind='bias'``) or a
    constant heeling moment ``+m0/Ix`` (``kind='moment'``, heel at rest)."""

    name: str = 'roll_offset'
    symbol: str = 'phi_meas = phi + b'
    equation: str = 'measurement bias / constant heeling moment'
    meaning: str = 'heel at rest not removed, or IMU mounting bias'
    params: tuple[ParamDef, ...] = (
        ParamDef('b', 'rad', -0.5, 0.5, 0.0, description='roll offset'),)
    role: str = 'output'
    kind: str = 'bias'

    def __post_init__(self) -> None:
        if self.kind not in ('bias', 'moment'):
            raise ValueError(f"RollOffset.kind must be 'bias' or 'moment', got {self.kind!r}")
        if self.kind == 'moment' and self.params[0].key == 'b':
            object.__setattr__(self, 'params', (
                ParamDef('m0/Ix', 'rad/s^2', -1.0e4, 1.0e4, 0.0,
                         description='constant heeling moment'),))
            object.__setattr__(self, 'symbol', '+m0/Ix')
            object.__setattr__(self, 'role', 'external')

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'{c[0]}' if self.kind == 'moment' else '0.0'

    def output_code(self, c: Sequence[str]) -> str | None:
        return c[0] if self.kind == 'bias' else None

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        if self.kind == 'moment':
            b = 0.2 * scales.acc_amp
        else:
            b = 0.2 * scales.phi_amp_rad
        return [_clip(-b, b, self.params[0])]


@dataclass(frozen=True)
class Coupling(Term):
    """Moment proportional to a measured auxiliary channel: ``+(c_<ch>) aux[ch](t)``.

    ``channel`` is a key of ``Trial.aux`` (e.g. 'pitch' rad, 'heave_acc' m/s^2,
    'yaw_rate' rad/s); the coefficient key is ``'c_<channel>'`` and its unit is
    rad/s^2 per unit of the channel. The channel is linearly interpolated between samples.
    """

    name: str = 'coupling'
    symbol: str = '+c_ch*aux_ch(t)'
    equation: str = 'linear coupling to a measured degree of freedom'
    meaning: str = 'moment from another measured motion (pitch, heave, yaw)'
    params: tuple[ParamDef, ...] = ()
    channel: str = 'pitch'
    role: str = 'external'

    def __post_init__(self) -> None:
        if not self.channel or not self.channel.isidentifier():
            raise ValueError(f'Coupling.channel must be an identifier, got {self.channel!r}')
        if not self.params:
            object.__setattr__(self, 'params', (
                ParamDef(f'c_{self.channel}', f'rad/s^2 per unit of {self.channel}',
                         -1.0e6, 1.0e6, 0.0, description=f'coupling to {self.channel}'),))
            object.__setattr__(self, 'symbol', f'+c_{self.channel}*{self.channel}(t)')

    def aux_names(self) -> tuple[str, ...]:
        return (self.channel,)

    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'{c[0]}*{a[self.channel]}'

    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        sd = float(scales.aux_std.get(self.channel, 0.0))
        if not sd > 0.0:
            return [(self.params[0].lower, self.params[0].upper)]
        b = scales.acc_amp / sd
        return [_clip(-b, b, self.params[0])]


# ------------------------------------------------------------------------------------
# Library
# ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class TermLibrary:
    """An ordered set of terms; ``phi_ddot`` is the sum of their contributions.

    Compose with ``+`` (a term or a library); names and coefficient keys must be unique
    (a coupling is named with its channel: couplings to pitch and to yaw rate may both be
    in a model).
    """

    terms: tuple[Term, ...] = ()

    def __post_init__(self) -> None:
        names = [f'{t.name}[{t.channel}]' if isinstance(t, Coupling) else t.name
                 for t in self.terms]
        keys = [k for t in self.terms for k in t.keys]
        for label, items in (('term', names), ('coefficient', keys)):
            dup = sorted({x for x in items if items.count(x) > 1})
            if dup:
                raise ValueError(f'TermLibrary: duplicate {label} {", ".join(dup)}')
        for t in self.terms:
            if not isinstance(t, Term):
                raise ValueError(f'TermLibrary: {t!r} is not a Term')

    def __add__(self, other: Term | TermLibrary) -> TermLibrary:
        if isinstance(other, Term):
            return TermLibrary(self.terms + (other,))
        if isinstance(other, TermLibrary):
            return TermLibrary(self.terms + other.terms)
        return NotImplemented

    def __radd__(self, other: Any) -> TermLibrary:
        if other == 0:  # sum([...]) support
            return self
        return NotImplemented

    def __len__(self) -> int:
        return len(self.terms)

    def __iter__(self) -> Any:
        return iter(self.terms)

    def __contains__(self, name: object) -> bool:
        return any(t.name == name for t in self.terms)

    @property
    def names(self) -> tuple[str, ...]:
        """Term names, in order."""
        return tuple(t.name for t in self.terms)

    @property
    def param_defs(self) -> tuple[ParamDef, ...]:
        """All coefficients, in order."""
        return tuple(p for t in self.terms for p in t.params)

    @property
    def keys(self) -> tuple[str, ...]:
        """All coefficient keys, in order."""
        return tuple(p.key for p in self.param_defs)

    @property
    def n_params(self) -> int:
        """Number of coefficients (the initial state is not counted)."""
        return len(self.param_defs)

    @property
    def n_states(self) -> int:
        """Number of internal (memory) states."""
        return sum(t.n_states for t in self.terms)

    def aux_names(self) -> tuple[str, ...]:
        """Auxiliary channels read by any term (unique, in order)."""
        out: list[str] = []
        for t in self.terms:
            for a in t.aux_names():
                if a not in out:
                    out.append(a)
        return tuple(out)

    def term(self, name: str) -> Term:
        """The term called ``name`` (KeyError otherwise)."""
        for t in self.terms:
            if t.name == name:
                return t
        raise KeyError(name)

    def slices(self) -> list[slice]:
        """Slice of each term's coefficients in the flat parameter vector."""
        out, i = [], 0
        for t in self.terms:
            out.append(slice(i, i + len(t.params)))
            i += len(t.params)
        return out

    def delay_lines(self) -> list[tuple[int, int, int]]:
        """(term index, global index of its delayed state, global index of its delay
        coefficient) of every term with a delay line (``delay_param``)."""
        out = []
        soff = 0
        for ti, (t, sl) in enumerate(zip(self.terms, self.slices())):
            d = getattr(t, 'delay_param', None)
            if d is not None:
                out.append((ti, soff + int(getattr(t, 'delayed_state', 0)), sl.start + int(d)))
            soff += t.n_states
        return out

    def is_linear_model(self) -> bool:
        """True for eq. (9): exactly linear damping + linear restoring."""
        return set(self.names) == {'linear_damping', 'linear_restoring'}

    def accel(self, phi: Any, phi_dot: Any, t: Any, coef: Sequence[Any],
              aux: Mapping[str, Any] | None = None,
              states: Sequence[Any] | None = None) -> Any:
        """Sum of the contributions, rad/s^2 (vectorised over samples)."""
        aux = aux or {}
        total: Any = 0.0
        si = 0
        for t_, sl in zip(self.terms, self.slices()):
            st = list(states[si:si + t_.n_states]) if states is not None else \
                [0.0] * t_.n_states
            si += t_.n_states
            total = total + t_.accel(phi, phi_dot, t, list(coef[sl]), aux, st)
        return total

    def describe(self) -> list[dict[str, Any]]:
        """JSON-ready description of the terms and their coefficients."""
        return [{'name': t.name, 'symbol': t.symbol, 'equation': t.equation,
                 'meaning': t.meaning,
                 'params': [{'key': p.key, 'unit': p.unit, 'lower': p.lower,
                             'upper': p.upper} for p in t.params]} for t in self.terms]

    def spec(self) -> str:
        """A spec string that :func:`terms_from_spec` turns back into this library."""
        parts = []
        for t in self.terms:
            if isinstance(t, Coupling):
                parts.append(f'coupling[{t.channel}]')
            elif isinstance(t, RollOffset) and t.kind == 'moment':
                parts.append('roll_offset[moment]')
            else:
                parts.append(t.name)
        return ','.join(parts)


#: Namespaces the generated code and :meth:`Term.accel` evaluate in.
MATH_NS: dict[str, Any] = {'tanh': math.tanh, 'exp': math.exp, 'cos': math.cos,
                           'sin': math.sin, 'copysign': math.copysign, 'sqrt': math.sqrt}
NUMPY_NS: dict[str, Any] = {'tanh': np.tanh, 'exp': np.exp, 'cos': np.cos, 'sin': np.sin,
                            'copysign': np.copysign, 'sqrt': np.sqrt}

#: Registry of built-in terms by name.
TERMS: dict[str, type[Term]] = {
    cls().name: cls for cls in (
        LinearDamping, LinearRestoring, QuadraticDamping, CubicDamping, QuadraticRestoring,
        CubicRestoring, CoulombFriction, RestoringBreakpoint, WaveExcitation,
        RadiationMemory, DelayedMemory, RollOffset, Coupling)
}

#: The paper's models.
_SHORTHANDS: dict[str, tuple[str, ...]] = {
    'linear': ('linear_damping', 'linear_restoring'),  # Eq. (9)
    'paper': ('linear_damping', 'quadratic_damping', 'cubic_damping', 'linear_restoring',
              'quadratic_restoring'),  # Eq. (10)
}


def _load_file_term(item: str) -> Term:
    path_s, _, cls_name = item.rpartition(':')
    path = Path(path_s)
    if not path.is_file():
        raise IdentificationError(f'term spec {item!r}: no file {path_s}')
    spec = importlib.util.spec_from_file_location(f'amphib_user_term_{path.stem}', path)
    if spec is None or spec.loader is None:
        raise IdentificationError(f'term spec {item!r}: cannot import {path_s}')
    module = importlib.util.module_from_spec(spec)
    # Registered before it runs, as an import would: dataclasses (and so Term subclasses)
    # look their module up in sys.modules, e.g. under `from __future__ import annotations`.
    sys.modules[spec.name] = module
    try:
        spec.loader.exec_module(module)
    except (Exception, SystemExit) as err:
        # whatever the file's top level raises (a SyntaxError, an ImportError, a bad
        # ParamDef, a RuntimeError of its own, a sys.exit()) is a bad effect file
        sys.modules.pop(spec.name, None)
        raise IdentificationError(f'{path_s}: importing it raised {_raised(err)}') from err
    if not hasattr(module, cls_name):
        raise IdentificationError(f'term spec {item!r}: {path_s} defines no {cls_name!r}')
    return _instantiate(getattr(module, cls_name), item)


def _instantiate(obj: Any, item: str, arg: str | None = None) -> Term:
    if isinstance(obj, Term):
        return check_effect(obj, item) if is_user_term(obj) else obj
    if isinstance(obj, type) and issubclass(obj, Term):
        if arg is None:
            if not is_user_class(obj):
                return obj()
            try:
                term = obj()
            except RollIdError:
                raise
            except (Exception, SystemExit) as err:
                raise IdentificationError(f'term spec {item!r}: {obj.__name__}() raised '
                                          f'{_raised(err)}') from err
            return check_effect(term, item)
        if obj is Coupling:
            return Coupling(channel=arg)
        if obj is RollOffset:
            return RollOffset(kind=arg)
        raise IdentificationError(f'term spec {item!r}: term takes no [argument]')
    raise IdentificationError(f'term spec {item!r}: not a Term subclass or instance')


#: What a user effect's name may be: it is written in specs (comma lists), tables and JSON.
_NAME_RE = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')

#: How to write an effect (the reason given with every refusal of :func:`check_effect`).
_HOWTO = 'docs/adding-an-effect.md'


def check_effect(term: Term, item: str) -> Term:
    """``term`` when it is a well-formed user effect, else IdentificationError (one line).

    An effect sets ``name`` (letters, digits, _; not a library term's or shorthand's
    name), ``symbol`` and ``meaning`` (non-empty text), ``params`` (a tuple of
    :class:`ParamDef` with distinct keys; empty for a known moment with no coefficient),
    a ``role`` of :data:`ROLES`, and implements :meth:`Term.accel` (or :meth:`Term.code`).
    """
    cls = type(term).__name__

    def refuse(why: str) -> IdentificationError:
        return IdentificationError(f'term spec {item!r}: {why} ({_HOWTO})')

    name = term.name
    if not isinstance(name, str) or not name:
        raise refuse(f'{cls} sets no name (an effect sets name, symbol, meaning, params, '
                     f'role and implements accel())')
    if not _NAME_RE.fullmatch(name):
        raise refuse(f'effect name {name!r}: only letters, digits and _ (no spaces, commas or '
                     f'brackets: the name is written in specs, tables and JSON)')
    if name in TERMS or name in _SHORTHANDS:
        raise refuse(f'effect name {name!r} is the library\'s {name}: give the effect a name '
                     f'of its own (it would stand twice in the results, indistinguishable)')
    for attr in ('symbol', 'meaning'):
        val = getattr(term, attr, None)
        if not isinstance(val, str) or not val.strip():
            raise refuse(f'effect {name}: {attr} is not set (a text)')
    if not isinstance(term.equation, str):
        raise refuse(f'effect {name}: equation must be a text, not '
                     f'{type(term.equation).__name__}')
    if term.role not in ROLES:
        raise refuse(f'effect {name}: role {term.role!r} is not one of {", ".join(ROLES)}')
    params = term.params
    if not isinstance(params, tuple | list) or \
            not all(isinstance(q, ParamDef) for q in params):
        raise refuse(f'effect {name}: params must be a tuple of ParamDef (or () for a moment '
                     f'without coefficients)')
    keys = [q.key for q in params]
    dup = sorted({k for k in keys if keys.count(k) > 1})
    if dup:
        raise refuse(f'effect {name}: coefficient {", ".join(dup)} given twice')
    n_states = getattr(term, 'n_states', 0)
    if not isinstance(n_states, int) or isinstance(n_states, bool) or n_states < 0:
        raise refuse(f'effect {name}: n_states must be an integer >= 0, got {n_states!r}')
    cn = [f'c{i}' for i in range(len(params))]
    sn = [f's{i}' for i in range(n_states)]
    an = {a: f'a{i}' for i, a in enumerate(term.aux_names())}
    if type(term).accel is Term.accel and term.code(cn, sn, an) is None:
        raise refuse(f'effect {name}: implements neither accel() nor code()')
    if n_states and type(term).state_rate is Term.state_rate and \
            len(term.state_code(cn, sn, an)) != n_states:
        raise refuse(f'effect {name}: has {n_states} state(s) but implements neither '
                     f'state_rate() nor state_code() for them')
    return term


def _entry_point_term(name: str) -> Term | None:
    for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP):
        if ep.name == name:
            try:
                obj = ep.load()
            except (Exception, SystemExit) as err:
                raise IdentificationError(f'term {name!r}: entry point {ep.value} failed: '
                                          f'{_raised(err)}') from err
            return _instantiate(obj, name)
    return None


def available_terms() -> list[str]:
    """Names usable in a spec: built-ins, shorthands and installed entry points."""
    names = list(TERMS) + list(_SHORTHANDS)
    names += [ep.name for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)]
    return names


def terms_from_spec(spec: str | TermLibrary | Iterable[Term]) -> TermLibrary:
    """Build a library from a spec string.

    Parameters
    ----------
    spec : str
        ``'linear'`` (eq. 9), ``'paper'`` (eq. 10), or a comma list of items: a term name
        of :data:`TERMS`, a shorthand, ``'coupling[pitch]'`` (channel argument),
        ``'roll_offset[moment]'``, ``'path/file.py:ClassName'`` (a user term), or a name
        declared in the entry-point group ``amphib_rollid.terms``. ``linear_damping`` and
        ``linear_restoring`` are always in (added first when a list omits them).

    Returns
    -------
    TermLibrary

    Raises
    ------
    ValueError
        Unknown name, bad file or effect, or a term named twice (one-line message); a
        term that a shorthand also brings is taken once.
    """
    if isinstance(spec, TermLibrary):
        return spec
    if not isinstance(spec, str):
        return TermLibrary(tuple(spec))
    items = [s.strip() for s in spec.split(',') if s.strip()]
    if not items:
        raise IdentificationError('term spec is empty (use linear, paper or a comma list of '
                                  'terms)')
    terms: list[Term] = []
    seen: set[str] = set()
    named: dict[str, str] = {}      # term -> the item that named it (not a shorthand)
    given: set[str] = set()

    def add(t: Term, item: str, shorthand: bool = False) -> None:
        label = f'coupling[{t.channel}]' if isinstance(t, Coupling) else t.name
        if not shorthand:
            if label in named:
                by = '' if named[label] == item else f' (by {named[label]!r} and {item!r})'
                raise IdentificationError(f'{label} is named twice{by}: name each term once')
            named[label] = item
        if label in seen:           # in a shorthand as well: once is enough
            return
        seen.add(label)
        terms.append(t)

    for item in items:
        if item in given and item in _SHORTHANDS:
            raise IdentificationError(f'{item} is named twice: name each term once')
        given.add(item)
        if item in _SHORTHANDS:
            for n in _SHORTHANDS[item]:
                add(TERMS[n](), item, shorthand=True)
            continue
        if '.py:' in item:
            add(_load_file_term(item), item)
            continue
        name, arg = item, None
        if item.endswith(']') and '[' in item:
            name, arg = item[:-1].split('[', 1)
        if name in TERMS:
            add(_instantiate(TERMS[name], item, arg), item)
            continue
        ep = _entry_point_term(name)
        if ep is None:
            raise IdentificationError(f'unknown term {item!r} (known: '
                                      f'{", ".join(available_terms())})')
        add(ep, item)
    names = [t.name for t in terms]
    for req in ('linear_restoring', 'linear_damping'):
        if req not in names:
            terms.insert(0, TERMS[req]())
    return TermLibrary(tuple(terms))


def _coef_text(term: Term, coef: Sequence[float]) -> str:
    return ', '.join(f'{q.key} = {c:.4g}' for q, c in zip(term.params, coef))


def check_effect_moments(lib: TermLibrary, t_s: Any, phi: Any,
                         aux: Mapping[str, Any], theta: Any) -> None:
    """Evaluate every user effect of ``lib`` on a record before it is fitted.

    Each user term's moment (and state rates) is evaluated along the measured roll
    (``phi_dot`` by finite differences, the states at 0) at its start coefficients
    ``theta`` and, as the equation-error start does, at each linear coefficient set to 1
    (the other linear ones at 0). A moment that raises, returns something that is not a
    number, an array of another length, or NaN/inf where the record is finite raises an
    :class:`EffectError` naming the effect, what it did and where (one line), instead of a
    traceback or a candidate that silently fails; so does one that does not return within
    :data:`EFFECT_PROBE_LIMIT_S` (an endless loop hung the tool; :func:`_call_limited`).
    Built-in terms are not checked.
    """
    users = [(term, sl) for term, sl in zip(lib.terms, lib.slices()) if is_user_term(term)]
    if not users:
        return
    t = np.asarray(t_s, dtype=float)
    x = np.asarray(phi, dtype=float)
    v = np.gradient(x, t) if x.size > 1 else np.zeros_like(x)
    auxa = {k: np.asarray(a, dtype=float) for k, a in aux.items()}
    th = [float(c) for c in np.asarray(theta, dtype=float)]
    for term, sl in users:
        finite = np.isfinite(x) & np.isfinite(v) & np.isfinite(t)
        for a in term.aux_names():
            if a in auxa and auxa[a].shape == x.shape:
                finite &= np.isfinite(auxa[a])
        coef0 = th[sl]
        lin = [i for i, q in enumerate(term.params) if q.linear]
        probes = [coef0]
        for i in lin:
            unit = [0.0 if j in lin else c for j, c in enumerate(coef0)]
            unit[i] = 1.0
            probes.append(unit)
        for coef in probes:
            _probe(term, 'accel', (x, v, t, coef, auxa), finite)
            if term.n_states:
                _probe(term, 'state_rate', (x, v, t, coef, auxa), finite)


#: Time limit of one probe of :func:`check_effect_moments` (s): one evaluation of a user
#: effect's moment along the record. Normally microseconds to a millisecond (3.5 us for the
#: example heel_damping on 2000 samples). A fit calls the moment about 300 times as often
#: as the record has samples (655,676 calls for 2000 samples, optimizer fast), so a moment
#: that needs 10 s for one pass could not be fitted in hours anyway: 10 s refuses no usable
#: effect, even on a loaded machine, and turns a hung one (an endless loop) into one line
#: instead of a tool that never ends.
EFFECT_PROBE_LIMIT_S = 10.0


class _ProbeOverrun(BaseException):
    """Raised into a user's moment that overran :data:`EFFECT_PROBE_LIMIT_S`: a
    BaseException, so the moment's own ``except Exception`` and :func:`_guarded` let it
    through."""


def _async_raise(tid: int, exc: type[BaseException] | None) -> None:
    """Have thread ``tid`` raise ``exc`` at its next bytecode (``None``: withdraw it)."""
    ctypes.pythonapi.PyThreadState_SetAsyncExc(
        ctypes.c_ulong(tid), None if exc is None else ctypes.py_object(exc))  # None: NULL


def _call_limited(fn: Callable[[], Any], seconds: float) -> Any:
    """``fn()``, or :class:`_ProbeOverrun` once it has run ``seconds``.

    On the main thread with SIGALRM unused (the CLI; its diagnose workers): a one-shot
    ``setitimer`` alarm, which also interrupts a sleep. Elsewhere (the identify node's fit
    worker thread; SIGALRM taken, e.g. by pytest-timeout, whose handler and timer are left
    alone): a watchdog thread that raises the exception into this one through CPython's
    ``PyThreadState_SetAsyncExc``, seen at the next bytecode, so a blocking C call (a
    sleep) ends first. Code that never returns to the interpreter (a C loop), or a moment
    that swallows BaseException, cannot be stopped either way; without ``ctypes.pythonapi``
    (not CPython) off the alarm's path, ``fn`` runs without a limit.
    """
    if (threading.current_thread() is threading.main_thread() and hasattr(signal, 'setitimer')
            and signal.getsignal(signal.SIGALRM) in (signal.SIG_DFL, signal.SIG_IGN)
            and signal.getitimer(signal.ITIMER_REAL) == (0.0, 0.0)):
        return _alarm_limited(fn, seconds)
    if getattr(ctypes, 'pythonapi', None) is None:
        return fn()
    return _watchdog_limited(fn, seconds)


def _alarm_limited(fn: Callable[[], Any], seconds: float) -> Any:
    """:func:`_call_limited` by SIGALRM. The overrun is raised once: inside ``fn``, or
    after it when the disarm finds the alarm expired, never later. The handler found is put
    back at once when the alarm can no longer come, else by the alarm's handler when it
    runs (a pending alarm that met SIG_DFL again would print "Signal 14 ignored due to race
    condition")."""
    done = False

    def on_alarm(_signum: int, _frame: Any) -> None:
        nonlocal done
        signal.signal(signal.SIGALRM, old)
        if not done:
            done = True
            raise _ProbeOverrun

    old = signal.signal(signal.SIGALRM, on_alarm)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        return fn()
    finally:
        expired = signal.setitimer(signal.ITIMER_REAL, 0.0)[0] == 0.0
        if not expired:
            signal.signal(signal.SIGALRM, old)
        if not done:
            done = True
            if expired:
                raise _ProbeOverrun


def _watchdog_limited(fn: Callable[[], Any], seconds: float) -> Any:
    """:func:`_call_limited` by a watchdog thread. The exception is raised once, inside
    the limit or in its place after ``fn`` (one sent as ``fn`` returned is withdrawn),
    never later."""
    tid = threading.get_ident()
    lock = threading.Lock()
    state = {'live': True, 'fired': False}

    def fire() -> None:
        with lock:
            if state['live']:
                state['fired'] = True
                _async_raise(tid, _ProbeOverrun)

    timer = threading.Timer(seconds, fire)
    timer.daemon = True
    timer.start()
    try:
        return fn()
    finally:
        timer.cancel()
        with lock:
            state['live'] = False
        if state['fired']:
            _async_raise(tid, None)
            raise _ProbeOverrun


def _probe(term: Term, meth: str, args: tuple[Any, ...], finite: NDArray[np.bool_]) -> None:
    """One evaluation of :func:`check_effect_moments` (EffectError when it misbehaves or
    does not return within :data:`EFFECT_PROBE_LIMIT_S`)."""
    x, v, t, coef, auxa = args
    label = _effect_label(term)
    at = f' (coefficients {_coef_text(term, coef)})' if term.params else ''
    what, kind = (('its moment', 'a float array') if meth == 'accel' else
                  ('its state_rate()', 'a list of float arrays'))
    states = [np.zeros_like(x) for _ in range(term.n_states)]
    with np.errstate(all='ignore'), warnings.catch_warnings():
        warnings.simplefilter('ignore')
        try:
            out = _call_limited(lambda: getattr(term, meth)(x, v, t, list(coef), auxa, states),
                                EFFECT_PROBE_LIMIT_S)
        except _ProbeOverrun:
            raise EffectError(f'effect {label}: {what} did not return within '
                              f'{EFFECT_PROBE_LIMIT_S:g} s, evaluated once along the record'
                              f'{at}') from None
        except RollIdError:
            raise
        except (Exception, SystemExit) as err:
            raise EffectError(f'effect {label}: {what} raised {_raised(err)}{at}') from err
    vals = [out] if meth == 'accel' else list(out)
    for val in vals:
        bad = _not_a_number(val)
        if bad is not None:
            raise EffectError(f'effect {label}: {what} returned {bad}, not {kind}')
        arr = np.asarray(val, dtype=float)
        if arr.ndim and arr.shape != x.shape:
            raise EffectError(f'effect {label}: {what} returned an array of shape '
                              f'{arr.shape} for {x.size} samples (it must work elementwise '
                              f'on NumPy arrays)')
        arr = np.broadcast_to(arr, x.shape)
        nonfinite = ~np.isfinite(arr) & finite
        if nonfinite.any():
            j = int(np.argmax(nonfinite))
            got = 'NaN' if math.isnan(float(arr[j])) else f'{float(arr[j]):+}'
            raise EffectError(f'effect {label}: {what} returned {got} at t = '
                              f'{t[j]:.3f} s after the release (phi = {x[j]:.4g} rad, phi_dot = '
                              f'{v[j]:.4g} rad/s){at}')


def make_linear_library() -> TermLibrary:
    """Eq. (9): ``phi_ddot = -2(N/Ix) phi_dot - (k/Ix) phi``."""
    return LinearDamping() + LinearRestoring()


AccelFn = Callable[..., Any]
