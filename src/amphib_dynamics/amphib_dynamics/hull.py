"""Exact hydrostatics of box hulls cut by the water plane (buoyancy Q of eqs. 7, 8).

The immersed part of a box ``{|p - c| <= a}`` (body frame) below the plane ``n . p <= d``
(``n`` = world up in body axes, ``d`` = water height above the body origin along ``n``) is
integrated *exactly*: one axis at a time, the integral of a piecewise polynomial of the
signed depth ``s = d - n . p`` over ``[-a_j, a_j]`` is a difference of its antiderivatives at
the two faces, so the volume is a signed sum over the 8 vertices of ``s_+^3 / 3!`` and the
first moments a sum of ``s_+^3 / 3!`` and ``s_+^4 / 4!`` terms (a divided-difference form of
the classical vertex formula for a cube cut by a plane, e.g. Barrow & Smith, "Spline notation
applied to a volume problem", Amer. Math. Monthly 86 (1979) 50-51). No fitted curve.

An axis with ``|n_j| a_j`` below ``1e-4`` m (level trim or heel) would make the divided
difference cancel; it is replaced by its exact limit plus the first Taylor term (error
O((n_j a_j)^2), below 1e-8 relative), so the result is smooth through zero heel/trim.

Units: m, m^3; moments m^4 (volume x lever).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from amphib_dynamics.params import SimParams

_EPS_LEVER_M = 1e-4
_FACT = (1.0, 1.0, 2.0, 6.0, 24.0, 120.0)


@dataclass(frozen=True)
class Box:
    """Axis-aligned box in body axes: centre (m) and half sizes (m)."""

    cx: float
    cy: float
    cz: float
    ax: float
    ay: float
    az: float

    @property
    def volume_m3(self) -> float:
        return 8.0 * self.ax * self.ay * self.az


def up_in_body(roll_rad: float, pitch_rad: float) -> tuple[float, float, float]:
    """World up (ENU z) in body axes for REP-103 roll/pitch (yaw irrelevant).

    With R = Rz(yaw) Ry(pitch) Rx(roll) body->world, n = R^T e_z =
    (-sin(pitch), sin(roll) cos(pitch), cos(roll) cos(pitch)).
    """
    cp = math.cos(pitch_rad)
    return (-math.sin(pitch_rad), math.sin(roll_rad) * cp, math.cos(roll_rad) * cp)


def _pos(s: float, k: int) -> float:
    return s ** k / _FACT[k] if s > 0.0 else 0.0


def box_immersion(box: Box, n: tuple[float, float, float], d: float
                  ) -> tuple[float, float, float, float, float]:
    """Exact immersed volume, its first moments and the waterplane area of one box.

    Parameters
    ----------
    box : Box
        Box in body axes, m.
    n : (3,) tuple
        Unit world-up vector in body axes.
    d : float
        Water-plane height above the body origin, m (a point ``p`` is wet when n.p < d).

    Returns
    -------
    volume_m3, mx_m4, my_m4, mz_m4, waterplane_area_m2 : float
        Immersed volume, its first moments about the body origin, and the area of the
        water-plane section (dV/dd, m^2).
    """
    a = (box.ax, box.ay, box.az)
    c = (box.cx, box.cy, box.cz)
    t0 = d - (n[0] * c[0] + n[1] * c[1] + n[2] * c[2])
    reach = abs(n[0]) * a[0] + abs(n[1]) * a[1] + abs(n[2]) * a[2]
    if t0 <= -reach:  # dry
        return 0.0, 0.0, 0.0, 0.0, 0.0
    vol_box = 8.0 * a[0] * a[1] * a[2]
    if t0 >= reach:  # fully wet
        return vol_box, vol_box * c[0], vol_box * c[1], vol_box * c[2], 0.0
    l0, l1, l2 = n[0] * a[0], n[1] * a[1], n[2] * a[2]
    e0, e1, e2 = abs(l0) >= _EPS_LEVER_M, abs(l1) >= _EPS_LEVER_M, abs(l2) >= _EPS_LEVER_M
    if e0 and e1 and e2:
        vol, m0, m1, m2, area = _box3(n, a, t0, l0, l1, l2)
    elif e0 and e2 and n[1] == 0.0:
        vol, m0, m1, m2, area = _box2(n, a, t0, l0, l2)
    elif n[0] == 0.0 and n[1] == 0.0:
        # exactly level: a horizontal cut (n = (0, 0, n_z))
        depth = t0 / n[2] + a[2]  # wet height above the box bottom
        full = 2.0 * a[2]
        hw = 0.0 if depth <= 0.0 else (full if depth >= full else depth)
        base = 4.0 * a[0] * a[1]
        vol = base * hw
        m0 = m1 = 0.0
        m2 = vol * (hw / 2.0 - a[2])
        area = base / n[2] if 0.0 < depth < full else 0.0
    elif e2 and n[1] == 0.0:
        # level trim: interpolate linearly between +-eps (exact to O(eps^2), keeps the
        # first-order trim moment), instead of the slow generic path
        ep = _EPS_LEVER_M
        hi = _box2((ep / a[0], 0.0, n[2]), a, t0, ep, l2)
        lo = _box2((-ep / a[0], 0.0, n[2]), a, t0, -ep, l2)
        f = (l0 + ep) / (2.0 * ep)
        vol, m0, m1, m2, area = (lo[i] + (hi[i] - lo[i]) * f for i in range(5))
    else:
        order = sorted(range(3), key=lambda j: -abs(n[j]) * a[j])
        vol = _integrate(order, n, a, t0, -1, 0)
        area = _integrate(order, n, a, t0, -1, -1)
        m0 = _integrate(order, n, a, t0, 0, 0)
        m1 = _integrate(order, n, a, t0, 1, 0)
        m2 = _integrate(order, n, a, t0, 2, 0)
    return vol, m0 + c[0] * vol, m1 + c[1] * vol, m2 + c[2] * vol, area


def _box3(n: tuple[float, float, float], a: tuple[float, float, float], t0: float,
          l0: float, l1: float, l2: float) -> tuple[float, float, float, float, float]:
    """Regular case of :func:`box_immersion`, unrolled (moments about the box centre).

    With P = 1/(n0 n1 n2), sigma = e0 e1 e2 over the vertices (e_j = +-1) and
    s = t0 - sum e_j n_j a_j:  V = -P sum sigma s+^3/6,
    M_j = -a_j P sum (sigma e_j) s+^3/6 - P sum sigma s+^4/(24 n_j),  A = -P sum sigma s+^2/2.
    """
    s2 = s3 = s4 = s3x = s3y = s3z = 0.0
    for e0 in (1.0, -1.0):
        u0 = t0 - e0 * l0
        for e1 in (1.0, -1.0):
            u1 = u0 - e1 * l1
            for e2 in (1.0, -1.0):
                s = u1 - e2 * l2
                if s <= 0.0:
                    continue
                sig = e0 * e1 * e2
                q2 = s * s
                q3 = q2 * s
                t3 = sig * q3
                s2 += sig * q2
                s3 += t3
                s4 += t3 * s
                s3x += e1 * e2 * q3
                s3y += e0 * e2 * q3
                s3z += e0 * e1 * q3
    pp = 1.0 / (n[0] * n[1] * n[2])
    vol = -pp * s3 / 6.0
    m0 = -a[0] * pp * s3x / 6.0 - pp * s4 / (24.0 * n[0])
    m1 = -a[1] * pp * s3y / 6.0 - pp * s4 / (24.0 * n[1])
    m2 = -a[2] * pp * s3z / 6.0 - pp * s4 / (24.0 * n[2])
    return vol, m0, m1, m2, -pp * s2 / 2.0


def _box2(n: tuple[float, float, float], a: tuple[float, float, float], t0: float,
          l0: float, l2: float) -> tuple[float, float, float, float, float]:
    """Zero heel (n_y = 0) case: the x-z section times the beam, unrolled.

    With P = 1/(n0 n2) over the 4 x-z vertices: area = P sum e0 e2 s+^2/2,
    M_0 = P sum (a0 e2 s+^2/2 + e0 e2 s+^3/(6 n0)), likewise M_2; waterline length
    P sum e0 e2 s+. Volume/moments are 2 a_y times these; M_y = 0.
    """
    s1 = s2 = s3 = s2x = s2z = 0.0
    for e0 in (1.0, -1.0):
        u0 = t0 - e0 * l0
        for e2 in (1.0, -1.0):
            s = u0 - e2 * l2
            if s <= 0.0:
                continue
            sig = e0 * e2
            q2 = s * s
            s1 += sig * s
            s2 += sig * q2
            s3 += sig * q2 * s
            s2x += e2 * q2
            s2z += e0 * q2
    pp = 1.0 / (n[0] * n[2])
    w = 2.0 * a[1]
    vol = w * pp * s2 / 2.0
    m0 = w * pp * (a[0] * s2x / 2.0 + s3 / (6.0 * n[0]))
    m2 = w * pp * (a[2] * s2z / 2.0 + s3 / (6.0 * n[2]))
    return vol, m0, 0.0, m2, w * pp * s1


def _integrate(order: list[int], n: tuple[float, float, float], a: tuple[float, float, float],
               t0: float, moment_axis: int, order_shift: int) -> float:
    """Sum over vertex terms of the box integral of H(s) (or p_j H(s)); see module doc.

    ``order_shift = -1`` integrates the delta function instead (water-plane area).
    Terms are ``(coef, shift, k)`` meaning ``coef * s_+^k/k!`` at ``s = t0 + shift``.
    """
    terms: list[tuple[float, float, int]] = [(1.0, 0.0, 0)]
    for j in order:
        nj, aj = n[j], a[j]
        lever = nj * aj
        new: list[tuple[float, float, int]] = []
        if abs(lever) >= _EPS_LEVER_M:
            for coef, sh, k in terms:
                for eps in (1.0, -1.0):
                    s2 = sh - eps * lever
                    if j == moment_axis:
                        new.append((-aj * coef / nj, s2, k + 1))
                        new.append((-eps * coef / (nj * nj), s2, k + 2))
                    else:
                        new.append((-eps * coef / nj, s2, k + 1))
        else:
            for coef, sh, k in terms:
                if j == moment_axis:  # int p h(t - n p) dp ~ -n h'(t) 2a^3/3
                    new.append((-nj * 2.0 * aj ** 3 / 3.0 * coef, sh, k - 1))
                else:  # int h(t - n p) dp ~ 2a h(t) + n^2 a^3/3 h''(t)
                    new.append((2.0 * aj * coef, sh, k))
                    if k >= 2:
                        new.append((nj * nj * aj ** 3 / 3.0 * coef, sh, k - 2))
        terms = new
    total = 0.0
    for coef, sh, k in terms:
        kk = k + order_shift
        s = t0 + sh
        if kk < 0:
            continue  # delta/Heaviside edge terms of measure zero
        total += coef * _pos(s, kk) if kk > 0 else (coef if s > 0.0 else 0.0)
    return total


def vehicle_boxes(p: SimParams) -> tuple[Box, ...]:
    """Main hull box and (if enabled) the four side-body boxes, in body axes about the CG.

    Body axes: x forward, y left, z up, origin at the CG (REP-103). The hull box centre is
    ``hull.forward_m - vehicle.cg_forward_m`` ahead of the CG and its keel
    ``hull.keel_clearance_m - vehicle.cg_height_m`` above it.
    """
    v, h, sb = p.vehicle, p.hull, p.side_bodies
    keel_z = h.keel_clearance_m - v.cg_height_m
    hx = h.forward_m - v.cg_forward_m
    boxes = [Box(hx, 0.0, keel_z + h.depth_m / 2, h.length_m / 2, h.beam_m / 2, h.depth_m / 2)]
    if sb.enabled:
        zc = keel_z + sb.bottom_above_keel_m + sb.depth_m / 2
        for gap, xc in ((sb.front_gap_m, sb.front_x_m), (sb.rear_gap_m, sb.rear_x_m)):
            yc = h.beam_m / 2 + gap + sb.beam_m / 2
            for side in (1.0, -1.0):
                boxes.append(Box(hx + xc, side * yc, zc, sb.length_m / 2, sb.beam_m / 2,
                                 sb.depth_m / 2))
    return tuple(boxes)


def immersion(boxes: tuple[Box, ...], roll_rad: float, pitch_rad: float, d_m: float
              ) -> tuple[float, tuple[float, float, float], float]:
    """Immersed volume, centre of buoyancy (body axes) and waterplane area of all boxes.

    Parameters
    ----------
    boxes : tuple of Box
    roll_rad, pitch_rad : float
        REP-103 attitude (rad).
    d_m : float
        Height of the water surface above the body origin (CG), m, measured vertically.

    Returns
    -------
    volume_m3 : float
    cob_body_m : (3,) tuple
        Centre of buoyancy in body axes (the body origin if dry).
    waterplane_area_m2 : float
    """
    n = up_in_body(roll_rad, pitch_rad)
    vol = mx = my = mz = area = 0.0
    for b in boxes:
        v, x, y, z, a = box_immersion(b, n, d_m)
        vol += v
        mx += x
        my += y
        mz += z
        area += a
    if vol <= 0.0:
        return 0.0, (0.0, 0.0, 0.0), area
    return vol, (mx / vol, my / vol, mz / vol), area


def body_to_level(roll_rad: float, pitch_rad: float, r: tuple[float, float, float]
                  ) -> tuple[float, float, float]:
    """Body vector in the level heading frame (x forward horizontal, y left, z up): Ry Rx r."""
    cr, sr = math.cos(roll_rad), math.sin(roll_rad)
    cp, sp = math.cos(pitch_rad), math.sin(pitch_rad)
    x, y, z = r
    y1 = cr * y - sr * z
    z1 = sr * y + cr * z
    return (cp * x + sp * z1, y1, -sp * x + cp * z1)


def float_equilibrium(boxes: tuple[Box, ...], mass_kg: float, rho: float,
                      roll_rad: float = 0.0, pitch_rad: float = 0.0) -> float:
    """Water height above the CG (d, m) at which the boxes displace ``mass_kg`` (bisection)."""
    target = mass_kg / rho
    lo, hi = -20.0, 20.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if immersion(boxes, roll_rad, pitch_rad, mid)[0] < target:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-12:
            break
    return 0.5 * (lo + hi)
