"""Entering the water down a ramp: eqs. (7) and (8) of Luo, Song & Li (2020).

The equations of motion themselves are integrated in :mod:`amphib_dynamics.vehicle` (one
formulation for both stages, generalised coordinates ``s`` along the ramp and ``theta``
about the rear contact edge); this module holds the pieces and documents the departures
from the paper:

* **Axes.** The paper's body/inertial axes have z *down* (its Fig. 2). Amphib uses REP-103
  (z up, pitch positive bow-down) everywhere; inside the ramp model we use ramp axes
  ``e_s`` (down-slope) and ``e_n`` (ramp normal, up) and the bow-*up* rotation ``theta``
  of eq. (8). Signs convert only here and in vehicle.py.
* **Contact edge.** The paper says the vehicle rotates when the buoyancy moment exceeds the
  gravity moment, "the front section of the track ... no longer in contact with the ground,
  only a part of the track in the adjacent position" bearing the weight. The rotation is
  therefore bow-up about the *rear* end of the track contact; we take moments about that
  edge. (The ramp's crest plays no role: the vehicle is fully on the slope when the bow
  touches the water, which params.py enforces.)
* **Ground support.** F_N acts at the point of the trapezoidal pressure distribution found
  from the moment balance about the rear edge, ``x_N = -Q_theta / F_N``; stage 1 lasts while
  ``x_N > 0`` (the ground can still take the moment); ``x_N = 0`` is the stage-1 -> 2 switch.
  In eq. (7) F_N is the normal-direction balance (F_G - Q) cos(alpha) - F_WAV cos(beta);
  in stage 2 we add the inertial term of the rotation (the paper's eq. (8) rows are
  written as static force sums with theta).
* **Traction in stage 2.** The paper projects (F_T - F_BUG) with cos(theta) onto rotated
  axes; the ground reaction is tangent to the ramp at the edge, so we keep F_T - F_BUG
  along the ramp and F_N normal to it (the same forces, resolved in ramp axes).
* **Mass factor.** delta (eq. 2) multiplies the track coordinate ``s`` only; the rotation
  uses I_y + m d^2 (parallel axes). Added mass on the ramp is neglected (the paper neglects
  water resistance in stage 1 for the same reason: low speed).
* **Wave force.** F_WAV is the Froude-Krylov force of a regular deep-water Airy wave on the
  box hull's bow/stern faces (horizontal) and bottom (vertical); it replaces the paper's
  unspecified F_WAV with angle beta. References: J.M.J. Journee, W.W. Massie, *Offshore
  Hydromechanics*, TU Delft, 2001, ch. 6 (Froude-Krylov forces); J.N. Newman, *Marine
  Hydrodynamics*, MIT Press, 1977, ch. 6.
* **Afloat detection.** Afloat when F_N < 0 (the edge would have to pull) or when F_N stays
  below ``solver.afloat_support_frac`` x weight for ``solver.afloat_hold_s`` (hysteresis
  against a single-step dip); the switch is one-way (re-grounding is not modelled).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from amphib_dynamics import hull as _hull
from amphib_dynamics.params import G_MPS2, SimParams, SoilParams


@dataclass(frozen=True)
class SoilBlend:
    """Precomputed soil constants for the step (k_eq = k_c/b + k_phi, 1/n, tan(rho), u_R)."""

    k_c: float
    k_phi: float
    n: float
    inv_n: float
    k_eq: float
    tan_phi: float
    u_r: float
    rigid: bool
    b: float

    @classmethod
    def from_soil(cls, s: SoilParams, track_width_m: float) -> SoilBlend:
        return cls(s.k_c, s.k_phi, s.n, 1.0 / s.n, s.k_c / track_width_m + s.k_phi,
                   math.tan(s.friction_angle_rad), s.adhesion_coeff, s.rigid, track_width_m)

    def blend(self, wet: SoilBlend, f: float) -> SoilBlend:
        """Linear blend dry -> wet by fraction ``f`` (0 dry, 1 wet) of every value."""
        def mix(a: float, b: float) -> float:
            return a + (b - a) * f
        kc, kphi, n = mix(self.k_c, wet.k_c), mix(self.k_phi, wet.k_phi), mix(self.n, wet.n)
        return SoilBlend(kc, kphi, n, 1.0 / n, kc / self.b + kphi,
                         mix(self.tan_phi, wet.tan_phi), mix(self.u_r, wet.u_r),
                         self.rigid and wet.rigid, self.b)


def effective_contact_length(length_m: float, support_from_rear_m: float) -> float:
    """Length of track carrying the load for a support point ``x_N`` from the rear edge, m.

    Linear (trapezoidal) pressure along the contact: with the resultant within the middle
    third the whole length carries load; outside it the distribution is a triangle of
    length ``3 x_N`` (or ``3 (l - x_N)``). Floored at 15 % of ``l`` (the few road wheels
    near the edge in stage 2).
    """
    x = support_from_rear_m
    third = length_m / 3.0
    if third <= x <= 2.0 * third:
        le = length_m
    elif x < third:
        le = 3.0 * x
    else:
        le = 3.0 * (length_m - x)
    floor = 0.15 * length_m
    return le if le > floor else floor


def trapezoid_pressures(normal_n: float, length_m: float, width_m: float,
                        support_from_rear_m: float) -> tuple[float, float]:
    """Ground pressure at the rear and front ends of the contact (two tracks), Pa.

    ``p(x) = F_N/(2 b l) (1 + 12 e (x - l/2)/l^2)`` with ``e = x_N - l/2`` inside the middle
    third; a triangle (zero at one end) outside it.
    """
    le = effective_contact_length(length_m, support_from_rear_m)
    peak = 2.0 * normal_n / (2.0 * width_m * le)
    if le >= length_m:
        e = support_from_rear_m - length_m / 2.0
        mean = normal_n / (2.0 * width_m * length_m)
        return mean * (1.0 - 6.0 * e / length_m), mean * (1.0 + 6.0 * e / length_m)
    if support_from_rear_m < length_m / 2.0:
        return peak, 0.0
    return 0.0, peak


def edge_moments(p: SimParams, boxes: tuple[_hull.Box, ...], pitch_rad: float, d_m: float,
                 slope_rad: float, theta_rad: float) -> tuple[float, float]:
    """Gravity and buoyancy moments about the rear contact edge, N m (both as magnitudes).

    Gravity tips the bow down about the edge, buoyancy (exact, hull.py) lifts it; stage 2
    begins when the second exceeds the first. ``d_m`` is the water height above the CG.
    """
    v = p.vehicle
    a = v.contact_length_m / 2.0 + v.cg_forward_m
    h = v.cg_height_m
    ct, st = math.cos(theta_rad), math.sin(theta_rad)
    xcg, ncg = a * ct - h * st, a * st + h * ct
    cg, sg = math.cos(slope_rad), math.sin(slope_rad)
    w = v.mass_kg * G_MPS2
    m_g = w * (xcg * cg + ncg * sg)
    vol, cob, _ = _hull.immersion(boxes, 0.0, pitch_rad, d_m)
    if vol <= 0.0:
        return m_g, 0.0
    q = p.water.density_kg_m3 * G_MPS2 * vol
    rh, _, rz = _hull.body_to_level(0.0, pitch_rad, cob)
    bs = xcg + rh * cg - rz * sg
    bn = ncg + rh * sg + rz * cg
    return m_g, q * (bs * cg + bn * sg)


@dataclass(frozen=True)
class RegularWave:
    """Regular deep-water Airy wave and its Froude-Krylov force on the box hull."""

    amplitude_m: float
    omega_rps: float
    k_rpm: float
    direction_rad: float
    rho: float
    length_m: float
    beam_m: float

    @property
    def active(self) -> bool:
        return self.amplitude_m > 0.0

    @classmethod
    def from_params(cls, p: SimParams) -> RegularWave:
        w = p.water
        omega = 2.0 * math.pi / w.wave_period_s
        return cls(w.wave_amplitude_m, omega, omega * omega / G_MPS2,  # deep water w^2 = g k
                   w.wave_direction_rad, w.density_kg_m3, p.hull.length_m, p.hull.beam_m)

    def elevation(self, t_s: float, x_m: float, y_m: float) -> float:
        """Surface elevation zeta = zeta_a cos(k (x cos mu + y sin mu) - omega t), m."""
        mu = self.direction_rad
        return self.amplitude_m * math.cos(
            self.k_rpm * (x_m * math.cos(mu) + y_m * math.sin(mu)) - self.omega_rps * t_s)

    def force(self, t_s: float, x_m: float, y_m: float, yaw_rad: float, draft_m: float
              ) -> tuple[float, float]:
        """Froude-Krylov force (along the heading, vertical up), N.

        Pressure p = rho g zeta_a e^(k z) cos(phase) integrated over the bow and stern faces
        (``B (1 - e^(-k T))/k``) and the bottom at depth T (``e^(-k T) B int cos dx``); the
        beam is taken small against the wave length.
        """
        if self.amplitude_m <= 0.0 or draft_m <= 0.0:
            return 0.0, 0.0
        k, mu = self.k_rpm, self.direction_rad
        kx = k * math.cos(mu - yaw_rad)
        ph0 = k * (x_m * math.cos(mu) + y_m * math.sin(mu)) - self.omega_rps * t_s
        half = self.length_m / 2.0
        rga = self.rho * G_MPS2 * self.amplitude_m
        ekt = math.exp(-k * draft_m)
        fx = rga * self.beam_m * (1.0 - ekt) / k * (
            math.cos(ph0 - kx * half) - math.cos(ph0 + kx * half))
        if abs(kx * half) > 1e-9:
            integral = (math.sin(ph0 + kx * half) - math.sin(ph0 - kx * half)) / kx
        else:
            integral = 2.0 * half * math.cos(ph0)
        fz = rga * ekt * self.beam_m * integral
        return fx, fz
