"""A user effect for amphib_rollid: damping that grows with heel.

When a side body is pushed deeper into the water as the vehicle heels, it sheds more
vorticity: the roll damping grows with the heel angle itself, not with the roll rate as
quadratic damping does. Per unit roll inertia the moment is

    M/Ix = -(h/Ix) |phi| phi_dot

This file is the worked example of ``docs/adding-an-effect.md``. Use it with

    rollid diagnose TRIAL --model linear          (the library alone)
    rollid fit TRIAL --model linear,src/amphib_rollid/examples/heel_damping.py:HeelDamping

or from Python: ``diagnose(trial, extra_terms=['.../heel_damping.py:HeelDamping'])``.
"""

# No ``from __future__ import annotations`` here: a term file is loaded by path (not as an
# installed module), and dataclasses resolve string annotations through sys.modules.
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from amphib_rollid.terms import DataScales, ParamDef, Term


@dataclass(frozen=True)
class HeelDamping(Term):
    """Heel-dependent damping ``-(h/Ix) |phi| phi_dot`` (side body immersion)."""

    name: str = 'heel_damping'
    symbol: str = '-(h/Ix)*|phi|*phi_dot'
    equation: str = 'user effect: damping proportional to the heel angle'
    meaning: str = 'damping that grows with heel: the low side body immerses deeper'
    params: tuple[ParamDef, ...] = (
        ParamDef('h/Ix', '1/(rad s)', 0.0, 1.0e4, 0.0,
                 description='heel-dependent damping over inertia'),)
    role: str = 'damping'

    def accel(self, phi: Any, phi_dot: Any, t: Any, coef: Sequence[Any],
              aux: Mapping[str, Any], state: Sequence[Any]) -> Any:
        """Contribution to phi_ddot, rad/s^2 (floats or NumPy arrays)."""
        return -coef[0] * abs(phi) * phi_dot

    # Optional, for speed: the same contribution as an expression template, inlined into
    # the generated RK4 loop ({x} = phi, {v} = phi_dot, {t} = time, c[i] = coefficients).
    def code(self, c: Sequence[str], s: Sequence[str], a: Mapping[str, str]) -> str:
        return f'-{c[0]}*abs({{x}})*{{v}}'

    # Optional: a data-scaled search box for the GA (clipped to the hard bounds).
    def search_bounds(self, scales: DataScales) -> list[tuple[float, float]]:
        return [(0.0, 2.0 * scales.omega_rps / scales.phi_amp_rad)]
