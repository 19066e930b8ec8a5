"""Afloat: surge with water-jet thrust and resistance, heave/pitch to equilibrium, roll, yaw.

Equations (level heading frame: x forward horizontal, z up; REP-103 angles)::

    (m + A11) du/dt = T(u) - k u|u| - F_L + F_WAV,x                        surge
    (m + A33) dw/dt = rho g V - m g - c_w w + F_WAV,z                        heave
    (I_y + A55) dq/dt = -x_B rho g V - c_q q                                 pitch (bow down +)
    (I_x + A44) dp/dt = y_B rho g V - N(phi) p - D(phi) |p| p - M_mem + M_WAV,x  roll (left up +)
    I_z dr/dt = T s b_jet - N_r r                                            yaw

``V`` and the centre of buoyancy ``(x_B, y_B)`` (relative to the CG, level frame) come from
the exact immersed geometry of hull.py (main box + side bodies), so the restoring forces
and moments are the hydrostatics of that geometry at any heel/trim, not a linearisation.
Damping in heave and pitch is a linear equivalent ``c = 2 zeta sqrt(K M)`` with ``K`` the
exact hydrostatic stiffness at level floating (radiation + viscous damping lumped, the
paper gives none). The thrust deduction is linear, T = T0 throttle (1 - u/u0), a common
first model of water-jet thrust (e.g. ITTC 1996 water-jet committee report). Resistance
``k u|u|``: the paper neglects water resistance on the ramp and gives no formula afloat.

Roll: ``roll.py`` owns the roll model (the tank test's truth: nonlinear restoring with side
bodies lifting out, damping with the side bodies' emergence, Cummins radiation memory).
:meth:`AfloatModel.from_params` builds its ``RollModel`` for the vehicle
(``RollParams.from_sim``, default ``RollEffects``: the physics as computed, as the tank
test of the same vehicle and scheme) and takes from it the roll inertia ``I + A`` (incl. the
side bodies' mass and added inertia); :func:`roll_terms` gives the vehicle step its damping
``N(phi)``, ``D(phi)`` (``RollModel.damping_function``: each side body's share scaled by its
immersed fraction at the heel) and its radiation memory ``M_mem = (I + A) a z_r``
(``roll.MemoryStepper``: the kernel states driven by the delayed roll rate). The
restoring moment stays the exact 3-D hydrostatics of hull.py (the same box geometry).
If ``RollModel`` refuses the parameters (e.g. a CG below the keel or GM <= 0), the params
``roll`` group's placeholder inertia and constant damping are used, without memory.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
import math
from typing import Any

from amphib_dynamics import hull as _hull
from amphib_dynamics import roll as _roll
from amphib_dynamics.params import G_MPS2, SimParams


def jet_thrust(bollard_n: float, zero_speed_mps: float, throttle: float, u_mps: float) -> float:
    """Water-jet thrust T = T0 throttle max(0, 1 - u/u0), N."""
    frac = 1.0 - u_mps / zero_speed_mps
    return bollard_n * throttle * (frac if frac > 0.0 else 0.0)


def water_resistance(coeff_n_s2_m2: float, u_mps: float) -> float:
    """Calm-water resistance k u|u| (sign of u), N."""
    return coeff_n_s2_m2 * u_mps * abs(u_mps)


def equivalent_damping(ratio: float, stiffness: float, inertia: float) -> float:
    """Linear damping coefficient c = 2 zeta sqrt(K M) for damping ratio zeta."""
    return 2.0 * ratio * math.sqrt(max(stiffness, 0.0) * inertia)


def terminal_speed(bollard_n: float, zero_speed_mps: float, throttle: float,
                   coeff_n_s2_m2: float) -> float:
    """Speed where T(u) = k u^2 (no wind, calm water), m/s: root of k u^2 + T0 t u/u0 - T0 t."""
    a = coeff_n_s2_m2
    b = bollard_n * throttle / zero_speed_mps
    c = -bollard_n * throttle
    if a == 0.0:
        return zero_speed_mps if b > 0 else 0.0
    return (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)


@dataclass(frozen=True)
class AfloatModel:
    """Constants of the afloat equations for one parameter set."""

    m_surge: float
    m_heave: float
    i_pitch: float
    i_roll: float
    i_yaw: float
    c_heave: float
    c_pitch: float
    heave_stiffness: float
    pitch_stiffness: float
    d_float_m: float
    roll_linear_damping: float = 0.0
    roll_quadratic_damping: float = 0.0
    roll_source: str = 'params.roll'
    roll_model: Any = field(default=None, compare=False, repr=False)  # roll.RollModel or None

    @classmethod
    def from_params(cls, p: SimParams, boxes: tuple[_hull.Box, ...]) -> AfloatModel:
        v, h = p.vehicle, p.hull
        m, rho = v.mass_kg, p.water.density_kg_m3
        d0 = _hull.float_equilibrium(boxes, m, rho)
        _, _, awp = _hull.immersion(boxes, 0.0, 0.0, d0)
        k_heave = rho * G_MPS2 * awp
        k_pitch = pitch_stiffness(boxes, rho, d0)
        m_heave = m * (1.0 + h.added_mass_heave_frac)
        i_pitch = v.inertia_pitch_kgm2 * (1.0 + h.added_inertia_pitch_frac)
        i_roll, n_roll, d_roll, src, model = _roll_coefficients(p)
        return cls(
            m_surge=m * (1.0 + h.added_mass_surge_frac), m_heave=m_heave, i_pitch=i_pitch,
            i_roll=i_roll, i_yaw=v.inertia_yaw_kgm2,
            c_heave=equivalent_damping(h.heave_damping_ratio, k_heave, m_heave),
            c_pitch=equivalent_damping(h.pitch_damping_ratio, k_pitch, i_pitch),
            heave_stiffness=k_heave, pitch_stiffness=k_pitch, d_float_m=d0,
            roll_linear_damping=n_roll, roll_quadratic_damping=d_roll, roll_source=src,
            roll_model=model)


def _roll_coefficients(p: SimParams) -> tuple[float, float, float, str, Any]:
    """Roll inertia I + A (kg m^2), upright linear (N m s) and quadratic (N m s^2) damping,
    their source and the ``roll.RollModel`` (None in the fallback).

    From ``roll.RollModel(RollParams.from_sim(p))`` when it accepts these parameters; else
    the ``roll`` group of params.py.
    """
    try:
        model = _roll.RollModel(_roll.RollParams.from_sim(p))
    except ValueError:  # parameters the roll model refuses (CG below the keel, GM <= 0, ...)
        return (p.vehicle.inertia_roll_kgm2 * (1.0 + p.roll.added_inertia_frac),
                p.roll.linear_damping_n_m_s, p.roll.quadratic_damping_n_m_s2, 'params.roll',
                None)
    inertia = float(model.inertia)
    return (inertia, float(model.c_ix) * inertia, float(model.d_ix) * inertia, 'roll.py',
            model)


def roll_terms(af: AfloatModel, dt_s: float
               ) -> tuple[Callable[[float, float], float], _roll.MemoryStepper]:
    """The afloat roll's damping and radiation memory for a vehicle step of ``dt_s`` (s).

    ``damping(phi, p) -> rad/s^2`` (per unit inertia ``I + A``) and a
    ``roll.MemoryStepper`` (its ``moment_ix()`` in rad/s^2, ``step(p_new)`` after each
    step): those of ``af.roll_model`` (:meth:`roll.RollModel.damping_function`, with the
    side bodies' emergence; :meth:`roll.MemoryStepper.from_model`), or for the params
    fallback its constant damping and no memory.
    """
    model = af.roll_model
    if model is not None:
        return model.damping_function(), _roll.MemoryStepper.from_model(model, dt_s)
    return (_roll.tabulated_damping([af.roll_linear_damping / af.i_roll],
                                    [af.roll_quadratic_damping / af.i_roll]),
            _roll.MemoryStepper.off(dt_s))


def pitch_stiffness(boxes: tuple[_hull.Box, ...], rho: float, d_float_m: float,
                    eps_rad: float = 1e-3) -> float:
    """Hydrostatic pitch stiffness -dM/dpitch at level floating, N m/rad (central difference
    of the exact hull moment at fixed water height)."""
    out = []
    for s in (eps_rad, -eps_rad):
        vol, cob, _ = _hull.immersion(boxes, 0.0, s, d_float_m)
        rh, _, _ = _hull.body_to_level(0.0, s, cob)
        out.append(-rh * rho * G_MPS2 * vol)
    return -(out[0] - out[1]) / (2.0 * eps_rad)


def roll_stiffness(boxes: tuple[_hull.Box, ...], rho: float, d_float_m: float,
                   eps_rad: float = 1e-3) -> float:
    """Hydrostatic roll stiffness -dM/droll at level floating, N m/rad (= rho g V GM_T)."""
    out = []
    for s in (eps_rad, -eps_rad):
        vol, cob, _ = _hull.immersion(boxes, s, 0.0, d_float_m)
        _, ry, _ = _hull.body_to_level(s, 0.0, cob)
        out.append(ry * rho * G_MPS2 * vol)
    return -(out[0] - out[1]) / (2.0 * eps_rad)
