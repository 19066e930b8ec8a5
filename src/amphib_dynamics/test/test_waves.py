"""Froude-Krylov wave loads (water_entry.RegularWave.load_coefficients) afloat and on the ramp.

Afloat the wave pitches and rolls the vehicle like a hand frequency response of the
long-wave excitation; on the ramp only the wetted part of the hull feels the wave.
"""

import cmath
import dataclasses
import math

import pytest

from amphib_dynamics import afloat, hull
from amphib_dynamics import water_entry as we
from amphib_dynamics.params import G_MPS2, SimParams, updated
from amphib_dynamics.scenario import default_scenario
from amphib_dynamics.vehicle import AmphibVehicle, DriverCommand

AMP_M = 0.1  # afloat: small enough for the calm-plane hydrostatics to stay linear (heave
# ~0.09 m keeps the side bodies' bottoms, 0.28 m deep at rest, wet)
PERIOD_S = 8.0  # a long wave (k = 0.063 /m, 100 m) so the long-wave excitation holds
RAMP_AMP_M = 0.3  # on the ramp: the audit's case (0.3 m, 4 s)


def _afloat_in_waves(direction_rad: float, t_end: float = 40.0, amp: float = AMP_M
                     ) -> tuple[AmphibVehicle, list[tuple[float, float, float]]]:
    """The vehicle placed afloat at rest at its calm equilibrium (heading +X, no throttle)
    in a regular wave; (wave phase at the CG, roll, pitch) after 16 s (transients gone: the
    slowest mode, heave at 30 % damping, decays as exp(-0.67 t)). The phase is taken at the
    CG's position, which drifts a little with the surge force (~1.5 m in 40 s)."""
    p = updated(SimParams(), {'water.wave_amplitude_m': amp, 'water.wave_period_s': PERIOD_S,
                              'water.wave_direction_rad': direction_rad})
    veh = AmphibVehicle(p)
    veh._to_afloat()
    veh._X, veh._pitch, veh._u, veh._wz, veh._q = 0.0, 0.0, 0.0, 0.0, 0.0
    veh._Z = veh._z_water - veh.afloat_model.d_float_m
    veh._roll = veh._p = 0.0
    cmd = DriverCommand(throttle=0.0)
    omega, k = _omega_k()
    cm, sm = math.cos(direction_rad), math.sin(direction_rad)
    out = []
    while veh.t_s < t_end:
        veh.step(1e-3, cmd)
        if veh.t_s > 16.0:
            ph = k * (veh._X * cm + veh._y * sm) - omega * veh.t_s
            out.append((ph, veh._roll, veh._pitch))
    return veh, out


def _fit(out: list[tuple[float, float, float]], col: int) -> complex:
    """Complex amplitude A of x = Re(A e^(i phase)) (least squares over whole periods)."""
    n = len(out)
    return complex(2.0 / n * sum(r[col] * math.cos(r[0]) for r in out),
                   -2.0 / n * sum(r[col] * math.sin(r[0]) for r in out))


def _omega_k() -> tuple[float, float]:
    omega = 2.0 * math.pi / PERIOD_S
    return omega, omega * omega / G_MPS2


def test_beam_sea_roll_matches_hand_frequency_response() -> None:
    # Long-wave Froude-Krylov roll moment = C44 x wave slope (Gauss over the wetted hull
    # closed by its waterplane: rho g (V z_B + I_T) grad(zeta) = rho g V GM grad(zeta)), so
    # (I + A) phi'' + N_eq phi' + C44 phi = C44 k zeta_a sin(omega t) (beam waves along +Y,
    # wave slope toward the left k zeta_a sin(omega t) at the CG).
    veh, out = _afloat_in_waves(math.pi / 2)
    omega, k = _omega_k()
    p = veh.params
    af = veh.afloat_model
    c44 = afloat.roll_stiffness(veh.boxes, p.water.density_kg_m3, af.d_float_m)
    i44, n_lin, d_q = af.i_roll, af.roll_linear_damping, af.roll_quadratic_damping
    slope = k * AMP_M
    amp = slope
    for _ in range(50):  # quadratic damping d |p| p -> (8/3pi) d omega phi_a (equal energy)
        n_eq = n_lin + 8.0 / (3.0 * math.pi) * d_q * omega * amp
        h = c44 / complex(c44 - i44 * omega ** 2, -n_eq * omega)  # e^(-i w t) convention
        amp = abs(h) * slope
    # slope toward the left at the CG: d/dy zeta_a cos(k y - omega t) = Re(i k zeta_a e^(i ph))
    # with the phase ph ~ -omega t: H in the e^(-i omega t) convention applies
    expected = h * 1j * slope
    got = _fit(out, 1)
    # tolerance 8 %: the excitation is the long-wave limit; at this wave the pressure's
    # depth attenuation over the draft lowers it by at most 1 - e^(-k T) = 6.6 % (k T =
    # 0.063 x 1.08; the side bodies, 0.28 m deep, carry most of the roll moment and lose
    # less), the phase over the beam to the side bodies (k y)^2/6 = 0.9 % (3.6 % low here)
    assert abs(got) == pytest.approx(abs(expected), rel=0.08)
    assert abs(cmath.phase(got / expected)) < 0.05  # rad: rolls with the slope (+ its lag)
    assert max(abs(pt) for _, _, pt in out) < 0.02 * abs(expected)  # no pitch from beam seas


@pytest.mark.parametrize('direction_rad', [0.0, math.pi], ids=['following', 'head'])
def test_following_and_head_sea_pitch_matches_hand_frequency_response(
        direction_rad: float) -> None:
    # Long-wave Froude-Krylov pitch moment = -C55 x slope along the heading (bow down +:
    # the bow rises with the water rising toward it); (I55 + A55) th'' + c th' + C55 th =
    # -C55 dzeta/dx, with zeta = zeta_a Re(e^(i ph)) and dzeta/dx = Re(i k_x zeta_a e^(i ph))
    # along the heading: k_x = +k in following seas (waves along the heading), -k in head
    # seas, so at the same elevation the two pitch responses are opposite.
    veh, out = _afloat_in_waves(direction_rad)
    omega, k = _omega_k()
    af = veh.afloat_model
    c55, i55, c = af.pitch_stiffness, af.i_pitch, af.c_pitch
    h = c55 / complex(c55 - i55 * omega ** 2, -c * omega)
    kx = k * math.cos(direction_rad)  # +k following, -k head seas
    expected = h * (-1j * kx * AMP_M)  # -dzeta/dx = Re(-i k_x zeta_a e^(i ph))
    got = _fit(out, 2)
    # tolerance 8 %: depth attenuation 1 - e^(-k T) = 6.6 % (the main hull's bottom carries
    # the moment) and the phase along the length, (k L/2)^2/10 = 0.5 % (6.2 % low here)
    assert abs(got) == pytest.approx(abs(expected), rel=0.08)
    # sign-consistent phase: the bow goes up as the water rises toward it, in head and
    # following seas alike (the two responses are opposite at the same elevation)
    assert abs(cmath.phase(got / expected)) < 0.05
    assert max(abs(r) for _, r, _ in out) < 1e-9  # no roll from head/following seas


def test_zero_amplitude_changes_nothing() -> None:
    # a wave of zero amplitude (any period/direction) leaves the run bit-identical
    sc = default_scenario()
    p = updated(sc.params, {'water.wave_period_s': 5.5, 'water.wave_direction_rad': 0.7})
    runs = []
    for params in (sc.params, p):
        veh = AmphibVehicle(params, sc.initial)
        while veh.t_s < 30.0:
            veh.step(1e-3, sc.driver.at(veh.t_s))
        s = veh.snapshot()
        runs.append((s.position_m, s.rpy_rad, s.velocity_body_mps, s.angular_rate_body_rps,
                     s.forces))
    assert runs[0] == runs[1]
    wave = we.RegularWave.from_params(p)
    assert wave.load_coefficients(hull.vehicle_boxes(p), 0.4, 0.1, 0.2) == (0j,) * 5


def _ramp_wave() -> tuple[we.RegularWave, tuple[hull.Box, ...], SimParams]:
    p = updated(SimParams(), {'water.wave_amplitude_m': RAMP_AMP_M, 'water.wave_period_s': 4.0})
    return we.RegularWave.from_params(p), hull.vehicle_boxes(p), p


def test_wave_force_on_the_ramp_acts_on_the_wetted_part_only() -> None:
    # bow down 15 deg, the calm plane a depth delta above the bow's keel corner: the wetted
    # bottom is delta/sin(15 deg) long, the wetted bow face delta/cos(15 deg) high, and the
    # force is bounded by the pressure amplitude rho g zeta_a on those areas
    wave, boxes, p = _ramp_wave()
    main = boxes[0]
    pitch = p.ramp.slope_rad
    s, c = math.sin(pitch), math.cos(pitch)
    corner = -s * (main.cx + main.ax) + c * (main.cz - main.az)  # bow keel corner height
    rga = p.water.density_kg_m3 * G_MPS2 * RAMP_AMP_M
    full = rga * p.hull.beam_m * p.hull.length_m
    peaks = []
    for delta in (1e-3, 1e-2, 0.1, 0.5):
        coef = wave.load_coefficients(boxes, corner + delta, pitch, 0.0)
        peak = max(math.hypot(*wave.loads(t, 0.0, 0.0, coef)[0:3:2])
                   for t in [i * 0.05 for i in range(80)])
        area = p.hull.beam_m * (delta / s + delta / c)
        assert peak <= 1.001 * rga * area
        peaks.append(peak)
    assert peaks[0] < 1e-3 * full  # -> 0 with the wetted length
    assert peaks == sorted(peaks)


def test_fully_afloat_limit_is_the_whole_hull_closed_form() -> None:
    # main hull alone, level, any draft: the wetted-face integral is the former whole-hull
    # closed form (RegularWave.force) in head and following seas
    wave, _, p = _ramp_wave()
    p1 = updated(p, {'side_bodies.enabled': False})
    boxes = hull.vehicle_boxes(p1)
    keel = boxes[0].cz - boxes[0].az
    for mu in (0.0, math.pi):
        w = dataclasses.replace(wave, direction_rad=mu)
        for draft in (0.3, 1.0, 1.8):
            coef = w.load_coefficients(boxes, keel + draft, 0.0, 0.0)
            for t in (0.0, 0.7, 2.9):
                fx, fy, fz, mx, _ = w.loads(t, 4.0, 1.0, coef)
                ref = w.force(t, 4.0, 1.0, 0.0, draft)
                assert fx == pytest.approx(ref[0], rel=1e-9, abs=1e-6)
                assert fz == pytest.approx(ref[1], rel=1e-9, abs=1e-6)
                assert abs(fy) < 1e-6 and abs(mx) < 1e-6


def test_ground_support_continuous_across_water_contact_with_waves() -> None:
    # the audit case (0.3 m, 4 s): the whole-hull force made F_N jump +16 % on the contact
    # step; now it changes by the wetted sliver's share only
    sc = default_scenario()
    p = updated(sc.params, {'water.wave_amplitude_m': RAMP_AMP_M, 'water.wave_period_s': 4.0})
    veh = AmphibVehicle(p, sc.initial)
    w = p.vehicle.mass_kg * G_MPS2
    prev = veh.snapshot()
    while veh.t_s < 40.0:
        veh.step(1e-3, sc.driver.at(veh.t_s))
        s = veh.snapshot()
        if 'water_contact' in s.events:
            break
        prev = s
    assert 'water_contact' in s.events
    jump = s.forces.ground_support - prev.forces.ground_support
    assert abs(jump) < 1e-3 * w
    full = p.water.density_kg_m3 * G_MPS2 * RAMP_AMP_M * p.hull.beam_m * p.hull.length_m
    assert abs(s.forces.wave_force) < 1e-3 * full
    fns = [s.forces.ground_support]
    for _ in range(300):  # and no step larger than 0.2 % of W over the next 0.3 s
        veh.step(1e-3, sc.driver.at(veh.t_s))
        fns.append(veh.snapshot().forces.ground_support)
    assert max(abs(b - a) for a, b in zip(fns, fns[1:])) < 2e-3 * w
