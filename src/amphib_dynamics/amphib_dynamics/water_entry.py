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
  from the moment balance about the rear edge *with the d'Alembert moment* of the
  acceleration along the ramp, ``x_N = -(Q_theta + m n_c s'') / F_N``
  (:func:`support_point`); stage 1 lasts while ``x_N > 0`` (the ground can still take the
  moment); ``x_N = 0`` is the stage-1 -> 2 switch, i.e. ``Q_theta + m n_c s'' > 0``. The
  paper says the support point moves but eq. (7) is a force balance only; a rigid body
  that accelerates along the ramp needs the inertial force ``-m s''`` at its CG (height
  ``n_c`` above the track contact) in the moment balance: throttle squats (support
  rearward, stage 2 earlier), braking dives (support forward, stage 2 later). It is the
  theta row of vehicle.py's Lagrange equations with theta locked, so the switch is exactly
  where the stage-2 equations, started at ``theta = theta' = 0``, give ``theta'' > 0`` (no
  spurious dip below 0 on the first stage-2 step). ``s''`` is this step's acceleration,
  solved together with the soil resistance of the loaded length ``l_e(x_N)`` that it
  depends on (vehicle.py ``_stage1_support``). Stage 2's own equations already hold the
  term (the coupling ``-m n_c`` of the mass matrix); nothing is added there. In eq. (7) F_N
  is the normal-direction balance (F_G - Q) cos(alpha) - F_WAV cos(beta); in stage 2 we add
  the inertial term of the rotation (the paper's eq. (8) rows are written as static force
  sums with theta).
* **Back to stage 1.** When stage 2 pitches the vehicle back down to ``theta = 0`` (e.g.
  hard braking on the ramp: the d'Alembert moment is bow-down), the front of the track
  lands again: a plastic impact (tracked running gear on soil, no rebound) with the normal
  impulse on the track line, which does no work along the ramp, so the generalised momentum
  ``delta m s' - m n_c theta'`` is kept (the CG's momentum along the ramp plus the
  rotating parts' share): ``s'`` gains ``-m n_c theta' / (delta m)``, ``theta' = 0``, and
  the vehicle is in stage 1 again (event ``'stage1'``); the lost energy is the relative
  rotation's, ``theta'^2 (I_y + m d^2 - (m n_c)^2 / (delta m)) / 2 >= 0``.
* **Traction in stage 2.** The paper projects (F_T - F_BUG) with cos(theta) onto rotated
  axes; the ground reaction is tangent to the ramp at the edge, so we keep F_T - F_BUG
  along the ramp and F_N normal to it (the same forces, resolved in ramp axes).
* **Mass factor.** delta (eq. 2) multiplies the track coordinate ``s`` only; the rotation
  uses I_y + m d^2 (parallel axes), and the s-theta coupling (the d'Alembert moment of
  ``s''`` about the edge) the body's mass ``m``, not ``delta m``: the inertial force of
  the translation, ``m s''``, acts at the CG, while the rotating parts' share of delta,
  ``(delta - 1) m s''`` (engine, gears, sprockets and road wheels, the tracks' circulation
  about the hull), is a torque ``sum I_i i_i s'' / r_z`` on the hull, about the axles'
  height, not a force at the CG. At the defaults that reaction is ~2 kN m per m/s^2
  (the tracks' circulation ``2 A m_L / P`` ~1.7 for an assumed 4.6 m x 0.7 m loop of area
  A and perimeter P, the running gear and final drive 0.15, the engine 0.15 and only if
  its shaft is transverse) against ``m h`` = 27.5 kN m per m/s^2, i.e. ~7 %; it is
  neglected, as in the Lagrange equations (no s-theta cross term of the rotating parts).
  Using ``delta m`` there would overstate the moment by 72 % in 1st gear (delta = 1.72).
  Added mass on the ramp is neglected (the paper neglects water resistance in stage 1 for
  the same reason: low speed).
* **Wave force.** F_WAV is the Froude-Krylov force *and moment* of a regular deep-water
  Airy wave on the box hull and side bodies (hull.vehicle_boxes); it replaces the paper's
  unspecified F_WAV with angle beta. References: J.M.J. Journee, W.W. Massie, *Offshore
  Hydromechanics*, TU Delft, 2001, ch. 6 (Froude-Krylov forces); J.N. Newman, *Marine
  Hydrodynamics*, MIT Press, 1977, ch. 6. The incident pressure ``p = rho g zeta_a e^(k z)
  cos(k (x cos mu + y sin mu) - omega t)`` (``z`` below the calm surface) is integrated in
  closed form over the wetted part of every box face (:meth:`RegularWave.load_coefficients`),
  with these approximations:

  - linear theory: incident-wave pressure only (no diffraction, no radiation by the wave;
    the heave/pitch/roll damping stays the lumped equivalent of afloat.py); deep-water
    dispersion ``omega^2 = g k`` also in the shallow water at the bank;
  - the pressure is taken below the *calm* surface and the faces are wetted by the calm
    plane (the same cut as hull.py's immersion, which ignores the wave elevation too): no
    Wheeler stretching, no wetting/drying by the wave itself;
  - bottom, deck (when submerged) and bow/stern faces: exact wetted part at the actual pitch
    (the keel interval and end-face heights where the calm plane cuts them), the phase
    integrated exactly along the length *and* the beam (no long-wave or small-beam
    approximation any more; at zero trim in head/following seas the main hull's force is
    the former closed form ``B (1 - e^(-k T))/k`` on the ends and ``e^(-k T) B int cos dx``
    on the bottom). Roll is taken as 0 in the face geometry (heel enters only through the
    hydrostatics): the moments are about the CG in body axes, the roll moment is applied
    about the level x axis (small pitch afloat);
  - side faces (beam-sea lateral pressure): the wetted height at each box's mid-length
    (exact while the waterline on the side does not cross the keel or deck edge);
  - the geometric coefficients are refreshed with the exact hull (every
    ``solver.hull_update_steps`` steps) and held in between; the phase at the CG is
    evaluated every step;
  - afloat the surge and heave forces and the pitch and roll moments act; the lateral
    (beam-sea sway) force is computed but dropped (the afloat model has no sway), and the
    yaw moment is not computed. On the ramp (planar entry, eqs. 7-8) the horizontal and
    vertical forces and the pitch moment act (moment about the rear contact edge = force
    at the CG + the pitch moment about the CG); the lateral force and the roll moment are
    dropped.
* **Afloat detection.** Afloat when F_N < 0 (the edge would have to pull) or when F_N stays
  below ``solver.afloat_support_frac`` x weight for ``solver.afloat_hold_s`` (hysteresis
  against a single-step dip); the switch is one-way (re-grounding is not modelled).
"""

from __future__ import annotations

import cmath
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


def support_point(edge_moment_nm: float, mass_kg: float, cg_normal_m: float,
                  accel_mps2: float, normal_n: float) -> float:
    """Support point ``x_N`` of F_N ahead of the rear contact edge, theta locked, m.

    Moment balance about the rear edge (bow up +) of the body held flat on its tracks: the
    moment ``Q_theta`` of gravity, buoyancy and wave force (:func:`edge_moments` gives the
    first two), the ground's ``F_N x_N`` and the d'Alembert moment ``m n_c s''`` of the
    inertial force ``-m s''`` (``s''`` the acceleration down the ramp, ``n_c`` the CG's
    height above the contact plane)::

        Q_theta + m n_c s'' + F_N x_N = 0   =>   x_N = -(Q_theta + m n_c s'') / F_N

    the theta row of vehicle.py's Lagrange equations with ``theta'' = theta' = 0`` and the
    ground's moment added. ``mass_kg`` is the body's mass ``m``, not ``delta m`` (module
    docstring, *Mass factor*). Stage 2 begins when ``x_N`` would go below 0. 0 without
    support (``normal_n <= 1e-9``), as in vehicle.py.
    """
    if normal_n <= 1e-9:
        return 0.0
    return -(edge_moment_nm + mass_kg * cg_normal_m * accel_mps2) / normal_n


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
        """Froude-Krylov force (along the heading, vertical up) on the whole main hull, N.

        Closed-form reference, not used by the vehicle step (which integrates over the wetted
        faces of all boxes, :meth:`load_coefficients`): pressure p = rho g zeta_a e^(k z)
        cos(phase) integrated over the full bow and stern faces (``B (1 - e^(-k T))/k``) and
        the full bottom at depth T (``e^(-k T) B int cos dx``), level, about the hull centre;
        the beam is taken small against the wave length. It is the limit of
        :meth:`load_coefficients` for the main hull alone at zero trim in head/following
        seas.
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

    def load_coefficients(self, boxes: tuple[_hull.Box, ...], d_m: float, pitch_rad: float,
                          yaw_rad: float) -> tuple[complex, complex, complex, complex, complex]:
        """Complex Froude-Krylov coefficients ``(F_x, F_y, F_z, M_x, M_y)`` of the boxes.

        The loads at time ``t`` are ``Re(C e^(i phi))`` (:meth:`loads`) with ``phi`` the wave
        phase at the CG. ``F_x`` forward (horizontal, along the heading), ``F_y`` left,
        ``F_z`` up, N; ``M_x`` (roll, left side up +) and ``M_y`` (pitch, bow down +) about
        the CG, N m. ``d_m`` is the calm water height above the CG, ``pitch_rad`` the bow-down
        pitch (roll taken as 0 in the geometry), ``yaw_rad`` the heading.

        In body axes the pressure is ``rho g zeta_a e^(-k d) Re(e^(i phi) e^(a_x x + a_y y +
        a_z z))`` with ``a_x = -k sin(theta) + i k_x cos(theta)``, ``a_z = k cos(theta) + i k_x
        sin(theta)``, ``a_y = i k_y`` (``k_x = k cos(mu - psi)``, ``k_y = k sin(mu - psi)``), so
        every face integral is a product of 1-D integrals ``int e^(a u) du`` and ``int u e^(a
        u) du`` over the wetted interval (the calm plane ``-sin(theta) x + cos(theta) z < d``,
        as in hull.py). Bottom (force +z) and submerged deck (-z) over their wetted keel
        interval, stern (+x) and bow (-x) faces over their wetted height, the two sides (+-y)
        over the wetted height at mid-length.
        """
        zero = 0j
        if self.amplitude_m <= 0.0:
            return zero, zero, zero, zero, zero
        k = self.k_rpm
        rel = self.direction_rad - yaw_rad
        kx, ky = k * math.cos(rel), k * math.sin(rel)
        s, c = math.sin(pitch_rad), math.cos(pitch_rad)
        a_x = complex(-k * s, kx * c)
        a_z = complex(k * c, kx * s)
        a_y = complex(0.0, ky)
        g0 = self.rho * G_MPS2 * self.amplitude_m * math.exp(-k * d_m)
        fxb = fy = fzb = mx = my = zero
        for b in boxes:
            x1, x2 = b.cx - b.ax, b.cx + b.ax
            y1, y2 = b.cy - b.ay, b.cy + b.ay
            zb, zt = b.cz - b.az, b.cz + b.az
            if c * zb - s * (x2 if s > 0.0 else x1) >= d_m:
                continue  # dry (the lowest keel corner is above the calm plane)
            iy0, iy1 = _exp_integrals(a_y, y1, y2)
            for zf, sign in ((zb, 1.0), (zt, -1.0)):  # bottom pushed up, deck down
                lo, hi = x1, x2
                lim = c * zf - d_m  # wet where s x > lim
                if s > 0.0:
                    lo = max(lo, lim / s)
                elif s < 0.0:
                    hi = min(hi, lim / s)
                elif lim >= 0.0:
                    continue
                if hi <= lo:
                    continue
                ix0, ix1 = _exp_integrals(a_x, lo, hi)
                gz = sign * g0 * cmath.exp(a_z * zf)
                fzb += gz * ix0 * iy0
                mx += gz * ix0 * iy1      # y F_z
                my -= gz * ix1 * iy0      # -x F_z
            for xf, sign in ((x1, 1.0), (x2, -1.0)):  # stern pushed forward, bow aft
                top = min(zt, (d_m + s * xf) / c)
                if top <= zb:
                    continue
                iz0, iz1 = _exp_integrals(a_z, zb, top)
                gx = sign * g0 * cmath.exp(a_x * xf)
                fxb += gx * iz0 * iy0
                my += gx * iz1 * iy0      # z F_x
            if ky != 0.0:  # the sides' pressures cancel without a lateral phase
                top = min(zt, (d_m + s * b.cx) / c)
                if top > zb:
                    iz0, iz1 = _exp_integrals(a_z, zb, top)
                    ix0, _ = _exp_integrals(a_x, x1, x2)
                    gy = g0 * (cmath.exp(a_y * y1) - cmath.exp(a_y * y2)) * ix0
                    fy += gy * iz0
                    mx -= gy * iz1        # -z F_y
        return c * fxb + s * fzb, fy, -s * fxb + c * fzb, mx, my

    def loads(self, t_s: float, x_m: float, y_m: float,
              coefs: tuple[complex, complex, complex, complex, complex]
              ) -> tuple[float, float, float, float, float]:
        """``(F_x, F_y, F_z, M_x, M_y)`` now (N, N m) from :meth:`load_coefficients` with the
        CG at odom ``(x_m, y_m)``."""
        mu = self.direction_rad
        ph = self.k_rpm * (x_m * math.cos(mu) + y_m * math.sin(mu)) - self.omega_rps * t_s
        cp, sp = math.cos(ph), math.sin(ph)
        fx, fy, fz, mx, my = coefs
        return (fx.real * cp - fx.imag * sp, fy.real * cp - fy.imag * sp,
                fz.real * cp - fz.imag * sp, mx.real * cp - mx.imag * sp,
                my.real * cp - my.imag * sp)


def _exp_integrals(a: complex, lo: float, hi: float) -> tuple[complex, complex]:
    """``(int_lo^hi e^(a u) du, int_lo^hi u e^(a u) du)``, exact (series for ``|a (hi - lo)|
    < 0.05``, relative error < 1e-11)."""
    span = hi - lo
    if span <= 0.0:
        return 0j, 0j
    z = a * span
    if abs(z) < 0.05:
        z2 = z * z
        f1 = 1.0 + z / 2.0 + z2 / 6.0 + z2 * z / 24.0 + z2 * z2 / 120.0 + z2 * z2 * z / 720.0
        f2 = 0.5 + z / 3.0 + z2 / 8.0 + z2 * z / 30.0 + z2 * z2 / 144.0 + z2 * z2 * z / 840.0
    else:
        ez = cmath.exp(z)
        f1 = (ez - 1.0) / z
        f2 = (ez * (z - 1.0) + 1.0) / (z * z)
    e = cmath.exp(a * lo) * span
    i0 = e * f1
    return i0, lo * i0 + e * span * f2
