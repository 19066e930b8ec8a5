"""Roll model: hydrostatics from the geometry, period, energy, memory, linear closed form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from amphib_dynamics.roll import (
    RollEffects,
    RollModel,
    RollParams,
    section_hydrostatics,
    upright_hydrostatics,
)
from amphib_dynamics.schemes import apply_scheme

UNDAMPED = RollEffects(linear_damping_scale=0.0, quadratic_damping_scale=0.0,
                       memory_scale=0.0)


def _independent_gm_and_inertia(p: RollParams) -> tuple[float, float, float]:
    """GM (m), I + A (kg m^2) and V (m^3) from the dimensions, by hand (box formulas)."""
    v = p.mass_kg / p.water_density_kg_m3
    a_hull = p.hull_length_m * p.hull_beam_m
    a_side = 4.0 * p.side_length_m * p.side_beam_m
    t = (v + a_side * p.side_bottom_m) / (a_hull + a_side)     # side bodies partly immersed
    assert p.side_bottom_m < t < p.side_bottom_m + p.side_depth_m
    ds = t - p.side_bottom_m
    kb = (a_hull * t * t / 2.0 + a_side * ds * (p.side_bottom_m + ds / 2.0)) / v
    y_f = p.hull_beam_m / 2.0 + p.front_gap_m + p.side_beam_m / 2.0
    y_r = p.hull_beam_m / 2.0 + p.rear_gap_m + p.side_beam_m / 2.0
    b = p.side_beam_m
    i_wp = p.hull_length_m * p.hull_beam_m ** 3 / 12.0 + sum(
        2.0 * p.side_length_m * (b ** 3 / 12.0 + b * y * y) for y in (y_f, y_r))
    gm = kb + i_wp / v - p.kg_m
    a33 = p.water_density_kg_m3 * math.pi * b * b / 8.0 * p.side_length_m
    inertia = (p.inertia_roll_kgm2 * (1.0 + p.added_inertia_frac)
               + sum(2.0 * (p.side_mass_kg + a33) * y * y for y in (y_f, y_r)))
    return gm, inertia, v


def _period_from_crossings(t: np.ndarray, x: np.ndarray) -> float:
    s = np.signbit(x)
    idx = np.nonzero(s[1:] != s[:-1])[0]
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return float(2.0 * np.mean(np.diff(tc)))


@pytest.mark.parametrize('scheme', ['a', 'c', 'f'])
def test_small_angle_period_from_geometry_within_1_percent(scheme: str) -> None:
    p = apply_scheme(RollParams(), scheme)
    gm, inertia, v = _independent_gm_and_inertia(p)
    expected = 2.0 * math.pi * math.sqrt(inertia / (p.water_density_kg_m3 * p.gravity_mps2
                                                    * v * gm))
    model = RollModel(p, UNDAMPED)                      # exact GZ table, tiny amplitude
    sol = model.simulate(30.0, 200.0, math.radians(0.2))
    measured = _period_from_crossings(sol.t_s, sol.phi)
    assert measured == pytest.approx(expected, rel=0.01)
    assert model.hydrostatics.gm_m == pytest.approx(gm, rel=1e-9)


def test_energy_conserved_without_damping_over_100_periods() -> None:
    model = RollModel(RollParams(), UNDAMPED)            # exact GZ incl. side-body emergence
    period = model.natural_period_s()
    sol = model.simulate(100.0 * period * 1.15, 100.0, math.radians(6.0))
    assert np.max(np.abs(sol.phi)) > math.radians(5.9)   # the side bodies leave the water
    energy = 0.5 * model.inertia * sol.phi_dot ** 2 + model.restoring_potential(sol.phi)
    rel = np.max(np.abs(energy - energy[0])) / energy[0]
    assert rel < 1e-4


def test_immersed_box_section_exact_against_quadrature() -> None:
    rect = [(-1.6, 1.6, 0.0, 2.2, 7.0)]
    for phi_deg, h in ((0.0, 1.1), (12.0, 0.9), (35.0, 1.0), (-20.0, 0.4)):
        phi = math.radians(phi_deg)
        vol, mu, mw, wl, _ = section_hydrostatics(rect, np.array([phi]), np.array([h]))
        # independent: integrate along y the immersed height of each vertical strip
        y = np.linspace(-1.6, 1.6, 400001)
        c, s = math.cos(phi), math.sin(phi)
        ztop = np.clip((h - y * s) / c, 0.0, 2.2)             # z below the water line
        area = np.trapezoid(ztop, y)
        # centroid in body axes, then world-horizontal u = y c - z s
        my = np.trapezoid(y * ztop, y)
        mz = np.trapezoid(ztop ** 2 / 2.0, y)
        assert vol[0] == pytest.approx(7.0 * area, rel=1e-8)
        assert mu[0] == pytest.approx(7.0 * (my * c - mz * s), rel=1e-6, abs=1e-9)
        assert mw[0] == pytest.approx(7.0 * (my * s + mz * c), rel=1e-6)
        wet = (h - y * s) / c
        breadth = np.trapezoid(((wet > 0) & (wet < 2.2)).astype(float), y) / c
        assert wl[0] == pytest.approx(7.0 * breadth, rel=1e-4)


def test_gz_slope_is_gm_and_side_bodies_lifting_out_bend_it() -> None:
    p = RollParams()
    model = RollModel(p, RollEffects())
    hs = upright_hydrostatics(p)
    small = math.radians(0.5)
    k_small = -float(model.restoring_moment(np.array([small]))[0]) / small
    assert k_small == pytest.approx(model.weight_moment * hs.gm_m, rel=2e-3)
    # above ~5 deg the high-side side bodies are out of the water: the slope drops
    phis = np.radians([1.0, 2.0, 8.0, 9.0])
    m = model.restoring_moment(phis)
    slope_low = (m[1] - m[0]) / (phis[1] - phis[0])
    slope_high = (m[3] - m[2]) / (phis[3] - phis[2])
    assert slope_high > 0.7 * slope_low or slope_high < slope_low   # still restoring
    assert abs(slope_high) < 0.85 * abs(slope_low)
    # the high side's side bodies carry no volume there (independent check of the corner)
    phi = math.radians(9.0)
    y_in = p.hull_beam_m / 2.0 + p.front_gap_m
    h = float(np.interp(phi, *_h_table(p)))
    assert y_in * math.sin(phi) + p.side_bottom_m * math.cos(phi) > h


def _h_table(p: RollParams) -> tuple[np.ndarray, np.ndarray]:
    from amphib_dynamics.roll import _equilibrium_h
    phi = np.radians(np.linspace(0.0, 20.0, 201))
    return phi, _equilibrium_h(p, phi)


def test_linear_truth_equals_closed_form_damped_oscillator() -> None:
    model = RollModel(RollParams(), RollEffects.linear(), linear_damping_ix=0.4)
    phi0 = math.radians(5.0)
    sol = model.simulate(15.0, 100.0, phi0)
    w0, n = model.omega0, model.c_ix
    zeta = n / (2.0 * w0)
    wd = w0 * math.sqrt(1.0 - zeta * zeta)
    t = sol.t_s
    exact = phi0 * np.exp(-zeta * w0 * t) * (np.cos(wd * t) + zeta * w0 / wd * np.sin(wd * t))
    assert np.max(np.abs(sol.phi - exact)) < 1e-9
    total = sum(sol.moments.values())
    np.testing.assert_allclose(total, model.inertia * sol.phi_ddot, atol=1e-6 * model.k_lin)


def test_memory_states_equal_direct_cummins_convolution() -> None:
    eff = RollEffects.linear(memory_a_ix=1.5, memory_tau_s=1.2, memory_omega_rps=2.8,
                             memory_delay_s=0.7)
    model = RollModel(RollParams(), eff, linear_damping_ix=0.6)
    sol = model.simulate(10.0, 1000.0, math.radians(5.0))
    t, v = sol.t_s, sol.phi_dot
    dt = t[1] - t[0]
    tau = np.arange(0.0, 10.0 + dt / 2, dt)
    kern = np.where(tau >= 0.7, 1.5 * np.exp(-(tau - 0.7) / 1.2) * np.cos(2.8 * (tau - 0.7)),
                    0.0)
    direct = -np.convolve(kern, v)[: len(t)] * dt * model.inertia   # N m
    got = sol.moments['radiation_memory']
    scale = np.max(np.abs(direct))
    assert scale > 0.01 * model.k_lin * math.radians(5.0)   # the memory matters here
    assert np.max(np.abs(got - direct)) < 0.01 * scale
    assert np.all(got[t < 0.69] == 0.0)                    # nothing before the delay


def test_scheme_a_roll_amplitude_grows_again_fig7() -> None:
    def envelope(scheme: str) -> list[float]:
        sol = RollModel(apply_scheme(RollParams(), scheme)).simulate(12.0, 100.0,
                                                                     math.radians(5.0))
        a = np.abs(sol.phi)
        return [float(a[i]) for i in range(1, len(a) - 1)
                if a[i] > a[i - 1] and a[i] >= a[i + 1]]

    pk = envelope('a')
    grows = [pk[i + 1] > pk[i] * 1.02 for i in range(len(pk) - 1)]
    assert any(grows[:6])                  # an inverse increase after the first decay
    assert pk[-1] < 0.3 * pk[0]            # and it decays again
    pk_f = envelope('f')
    assert not any(pk_f[i + 1] > pk_f[i] for i in range(len(pk_f) - 1))


def test_parameter_ranges_raise_one_line_naming_the_field() -> None:
    with pytest.raises(ValueError, match=r'RollParams.mass_kg = -1.0 kg: valid range'):
        RollParams(mass_kg=-1.0)
    with pytest.raises(ValueError, match='restoring'):
        RollEffects(restoring='cubic')
    with pytest.raises(ValueError, match='kg_m'):
        RollParams(kg_m=5.0, hull_depth_m=2.2)
    with pytest.raises(ValueError, match='capsizes'):
        RollModel(RollParams(kg_m=3.9, hull_depth_m=4.0))
    with pytest.raises(ValueError, match='rate_hz'):
        RollModel(RollParams()).simulate(1.0, 5000.0, 0.05)


def test_moment_breakdown_sums_to_inertia_times_acceleration() -> None:
    eff = RollEffects(cubic_damping_ix=2.0, quadratic_restoring_ix=3.0,
                      cubic_restoring_ix=-30.0, breakpoint_dk_ix=-1.0, coulomb_ix=0.01,
                      wave_amp_ix=0.05, wave_omega_rps=2.5, wave_decay_1ps=0.1,
                      offset_moment_ix=0.01, coupling_pitch_ix=2.0, pitch0_rad=0.01,
                      second_mode_mu=0.05, second_mode_kappa=0.8)
    model = RollModel(RollParams(), eff)
    sol = model.simulate(8.0, 100.0, math.radians(6.0))
    total = sum(sol.moments.values())
    err = np.max(np.abs(total - model.inertia * sol.phi_ddot))
    assert err < 1e-9 * model.k_lin
    for key in ('restoring_geometry', 'damping_emergence', 'radiation_memory', 'second_mode',
                'coupling', 'wave_excitation', 'coulomb_friction'):
        assert np.max(np.abs(sol.moments[key])) > 0.0, key


@pytest.mark.parametrize('kappa', [0.5, 1.5])
def test_inertially_coupled_slosh_conserves_the_two_body_energy(kappa: float) -> None:
    # undamped body + undamped pendulum on a pivot h = kappa l above the roll axis:
    # Lagrange's equations conserve E/I = (1 + mu kappa) phi'^2/2 + mu phi' psi'
    # + mu/kappa psi'^2/2 + k phi^2/2 + mu/kappa ws^2 (psi^2/2 + beta psi^4/4)
    # (I: the body's own inertia, mu I = m h l, m l^2 = mu I / kappa); a one-way coupling
    # (the liquid not driven by the body's acceleration) does not.
    mu, ws, beta = 0.05, 3.0, 500.0
    eff = RollEffects.linear(second_mode_mu=mu, second_mode_omega_rps=ws,
                             second_mode_zeta=0.0, second_mode_beta=beta,
                             second_mode_kappa=kappa, pitch0_rad=0.0)
    model = RollModel(RollParams(), eff, linear_damping_ix=0.0)
    sol = model.simulate(10.0, 100.0, math.radians(5.0))
    ph, phd = sol.phi, sol.phi_dot
    psi, psid = sol.states['slosh_psi'], sol.states['slosh_psi_dot']
    energy = ((1.0 + mu * kappa) * phd ** 2 / 2 + mu * phd * psid + mu / kappa * psid ** 2 / 2
              + model.k_ix * ph ** 2 / 2
              + mu / kappa * ws ** 2 * (psi ** 2 / 2 + beta * psi ** 4 / 4))
    assert np.max(np.abs(psi)) > 0.2 * math.radians(5.0)        # the liquid really moves
    assert np.ptp(energy) < 1e-6 * energy[0]


def test_stepper_reproduces_simulate() -> None:
    from amphib_dynamics.roll import RollStepper

    eff = RollEffects(wave_amp_ix=0.05, wave_omega_rps=2.5, second_mode_mu=0.03,
                      coupling_pitch_ix=0.0)
    model = RollModel(RollParams(), eff)
    assert model.memory_on and model.mem_delay > 0.5
    sol = model.simulate(6.0, 100.0, math.radians(5.0))
    st = RollStepper(model, dt_s=1e-3)
    st.reset(math.radians(5.0))
    phis = [st.phi]
    for _ in range(600):
        for _ in range(10):
            st.step()
        phis.append(st.phi)
    np.testing.assert_allclose(np.array(phis), sol.phi, atol=1e-9)
    with pytest.raises(ValueError, match='dt_s'):
        RollStepper(model, dt_s=1.0)


def test_section_hydrostatics_agree_with_dyn_vehicle_3d_boxes() -> None:
    """Cross-check against amphib_dynamics.hull (exact 3-D box integration, dyn-vehicle)."""
    from amphib_dynamics import hull
    from amphib_dynamics.roll import _equilibrium_h

    p = RollParams()
    kg = p.kg_m                                   # hull.py's body origin is the CG
    boxes = [hull.Box(0.0, 0.0, -kg + p.hull_depth_m / 2, p.hull_length_m / 2,
                      p.hull_beam_m / 2, p.hull_depth_m / 2)]
    for gap, xc in ((p.front_gap_m, 2.2), (p.rear_gap_m, -2.2)):
        yc = p.hull_beam_m / 2 + gap + p.side_beam_m / 2
        for sd in (1.0, -1.0):
            boxes.append(hull.Box(xc, sd * yc, -kg + p.side_bottom_m + p.side_depth_m / 2,
                                  p.side_length_m / 2, p.side_beam_m / 2, p.side_depth_m / 2))
    for deg in (0.0, 3.0, 6.0, 12.0, -7.0):
        phi = math.radians(deg)
        h = float(_equilibrium_h(p, np.array([phi]))[0])
        vol, mu, mw, wl, _ = section_hydrostatics(p.rectangles(), np.array([phi]),
                                                  np.array([h]))
        c, s = math.cos(phi), math.sin(phi)
        u, w = mu[0] / vol[0], mw[0] / vol[0]
        v3, cob, wp = hull.immersion(tuple(boxes), phi, 0.0, h - kg * c)
        assert v3 == pytest.approx(vol[0], rel=1e-9)
        assert cob[1] == pytest.approx(u * c + w * s, abs=1e-9)
        assert cob[2] == pytest.approx(-u * s + w * c - kg, abs=1e-9)
        assert wp == pytest.approx(wl[0], rel=1e-9)


def test_from_sim_reads_the_shared_parameter_set_and_side_bodies_can_be_removed() -> None:
    from types import SimpleNamespace as NS

    sim = NS(vehicle=NS(mass_kg=22000.0, inertia_roll_kgm2=2.8e4, cg_height_m=1.2),
             hull=NS(length_m=6.5, beam_m=3.0, depth_m=2.0, keel_clearance_m=0.4),
             side_bodies=NS(enabled=False, length_m=1.5, beam_m=0.4, depth_m=0.5,
                            bottom_above_keel_m=0.7, front_gap_m=0.9, rear_gap_m=0.4),
             water=NS(density_kg_m3=1025.0), roll=NS(added_inertia_frac=0.25))
    p = RollParams.from_sim(sim)
    assert (p.mass_kg, p.hull_beam_m, p.kg_m, p.front_gap_m, p.water_density_kg_m3) == (
        22000.0, 3.0, pytest.approx(0.8), 0.9, 1025.0)
    assert not p.side_bodies_enabled and len(p.rectangles()) == 1
    m = RollModel(p)
    t = p.mass_kg / (p.water_density_kg_m3 * p.hull_length_m * p.hull_beam_m)
    gm = t / 2 + p.hull_beam_m ** 2 / (12 * t) - p.kg_m        # bare box
    assert m.hydrostatics.gm_m == pytest.approx(gm, rel=1e-9)
    assert m.inertia == pytest.approx(p.inertia_roll_kgm2 * 1.25)


def test_defaults_mirror_dyn_vehicle_params() -> None:
    from amphib_dynamics import params
    p = RollParams.from_sim(params.SimParams())
    assert p == RollParams(added_inertia_frac=p.added_inertia_frac)


def test_slosh_excited_by_the_push_matches_an_independent_integration() -> None:
    from scipy.integrate import solve_ivp

    eff = RollEffects(second_mode_mu=0.05, second_mode_omega_rps=3.0, second_mode_zeta=0.03,
                      second_mode_beta=2000.0)
    model = RollModel(RollParams(), eff)
    a, t0, tp = math.radians(5.0), 2.0, 1.0

    w = 2.0 * math.pi                       # cycloidal push: continuous acceleration

    def phi(t: float) -> float:
        u = min(max((t - t0) / tp, 0.0), 1.0)
        return a * (u - math.sin(w * u) / w)

    def phidd(t: float) -> float:
        u = (t - t0) / tp
        return a * w * math.sin(w * u) / tp ** 2 if 0 < u < 1 else 0.0

    q, qd = model.slosh_while_held(4.5, phi, phidd)

    def rhs(t: float, y: np.ndarray) -> list[float]:
        psi = y[0] + phi(t)
        return [y[1], -phidd(t) - 2 * 0.03 * 3.0 * y[1] - 9.0 * psi * (1 + 2000.0 * psi ** 2)]

    ref = solve_ivp(rhs, (0.0, 4.5), [0.0, 0.0], rtol=1e-10, atol=1e-13, max_step=1e-3)
    assert q == pytest.approx(ref.y[0, -1], abs=1e-8)
    assert qd == pytest.approx(ref.y[1, -1], abs=1e-7)
    amp = math.hypot(q + a, qd / 3.0)      # slosh amplitude about level (psi = q + phi)
    assert amp > 0.02 * a                  # still sloshing at release


def test_radiation_memory_stepped_the_vehicle_way_equals_the_cummins_convolution() -> None:
    # The live vehicle advances its roll rate first and then MemoryStepper.step(new
    # rate); the memory moment must be -int K(tau) phi'(t - tau) dtau of eq. (2) for the
    # rate it was given, also across a change of step (with_step: rollid steps the
    # vehicle at 5 ms) and from rest. Truth: the convolution of the closed-form rate by
    # quadrature. Delay 1.95 s: a whole number of steps at 1 and 5 ms.
    from amphib_dynamics.roll import MemoryStepper

    model = RollModel(RollParams(), RollEffects(memory_delay_s=1.95))
    a, tk, wk, td = model.mem_a, model.mem_tau, model.mem_omega, model.mem_delay

    def rate(t: np.ndarray | float) -> np.ndarray | float:
        return 0.1 * np.exp(-0.3 * t) * np.sin(3.0 * t)          # rad/s, 0 at release

    def truth(t: float) -> float:
        if t <= td:
            return 0.0
        tau = np.linspace(td, t, 200001)
        kern = a * np.exp(-(tau - td) / tk) * np.cos(wk * (tau - td))
        return -float(np.trapezoid(kern * rate(t - tau), tau))

    mem = MemoryStepper.from_model(model, 1e-3)
    mem.reset(0.0)
    got, t, k = {}, 0.0, 0
    for dt, n in ((1e-3, 4000), (5e-3, 1200)):                    # 0-4 s, then 4-10 s
        if dt != mem.dt_s:
            mem = mem.with_step(dt)
        t0 = t
        for j in range(1, n + 1):
            t = t0 + j * dt
            mem.step(float(rate(t)))
            k += 1
            if k % 250 == 0:
                got[round(t, 6)] = mem.moment_ix()
    assert mem.delay_steps == 390
    exact = {tt: truth(tt) for tt in got}
    scale = max(abs(v) for v in exact.values())
    assert scale > 0.01                                            # rad/s^2: it acts
    assert all(got[tt] == 0.0 for tt in got if tt < td)            # nothing before the delay
    assert max(abs(got[tt] - exact[tt]) for tt in got) < 1e-4 * scale
