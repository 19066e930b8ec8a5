"""Water entry, eqs. (7)-(8): stage switch on the moment balance, support, afloat, waves."""

import dataclasses
import math

import pytest

from amphib_dynamics import water_entry as we
from amphib_dynamics.params import G_MPS2, SimParams, updated
from amphib_dynamics.scenario import default_scenario
from amphib_dynamics.vehicle import AmphibVehicle, Phase


def _run_to_stage2(hull_every: int) -> tuple[list[float], list[float], int, SimParams]:
    sc = default_scenario()
    p = updated(sc.params, {'solver.hull_update_steps': hull_every})
    veh = AmphibVehicle(p, sc.initial)
    diffs: list[float] = []
    gravity: list[float] = []
    k_switch = -1
    while veh.t_s < 40.0:
        m_g, m_b = veh.edge_moments()  # exact hull at the state the step starts from
        diffs.append(m_b - m_g)
        gravity.append(m_g)
        veh.step(1e-3, sc.driver.at(veh.t_s))
        if 'stage2' in veh.snapshot().events:
            k_switch = len(diffs) - 1
            break
    assert k_switch > 0, 'stage 2 never reached'
    return diffs, gravity, k_switch, p


def test_stage1_to_stage2_when_buoyancy_moment_balances_gravity_moment_exact_hull() -> None:
    diffs, gravity, k, _ = _run_to_stage2(1)
    # the step that switched saw M_B > M_G, the step before did not: balance to one step
    assert diffs[k] > 0.0 >= diffs[k - 1]
    per_step = diffs[k] - diffs[k - 1]
    assert abs(diffs[k]) <= per_step
    assert per_step / gravity[k] < 2e-3  # one 1 ms step moves the balance by ~0.1 %


def test_stage_switch_with_cached_hull_is_within_its_update_interval() -> None:
    diffs, gravity, k, p = _run_to_stage2(p_every := SimParams().solver.hull_update_steps)
    per_step = abs(diffs[k] - diffs[k - 1])
    assert abs(diffs[k]) <= (p_every + 1) * per_step
    assert abs(diffs[k]) / gravity[k] < 5e-3


def test_support_falls_and_moves_rearward_as_buoyancy_rises_in_stage1() -> None:
    sc = default_scenario()
    veh = AmphibVehicle(sc.params, sc.initial)
    fn, q, xn = [], [], []
    while veh.phase != Phase.RAMP_STAGE2 and veh.t_s < 40.0:
        veh.step(1e-3, sc.driver.at(veh.t_s))
        s = veh.snapshot()
        if s.phase == Phase.RAMP_STAGE1 and int(round(s.t_s * 1000)) % 50 == 0:
            fn.append(s.forces.ground_support)
            q.append(s.forces.buoyancy)
            xn.append(s.support_point_m)
    assert len(fn) > 5
    assert all(b >= a for a, b in zip(q, q[1:]))
    assert all(b <= a for a, b in zip(fn, fn[1:]))
    assert all(b <= a + 1e-9 for a, b in zip(xn, xn[1:]))
    w = sc.params.vehicle.mass_kg * G_MPS2
    c = math.cos(sc.params.ramp.slope_rad)
    for f, b in zip(fn, q):  # eq. (7), F_z row with calm water: F_N = (F_G - Q) cos(alpha)
        assert f == pytest.approx((w - b) * c, rel=1e-9)


def test_trapezoid_resultant_is_the_support_point() -> None:
    length, width, fn = 4.2, 0.5, 2e5
    for x_n in (1.5, 2.1, 2.7):
        p_rear, p_front = we.trapezoid_pressures(fn, length, width, x_n)
        total = 2 * width * length * (p_rear + p_front) / 2
        assert total == pytest.approx(fn, rel=1e-12)
        # centroid of a trapezoid measured from the rear end
        xc = length * (p_rear + 2 * p_front) / (3 * (p_rear + p_front))
        assert xc == pytest.approx(x_n, rel=1e-12)
    assert we.effective_contact_length(length, 0.5) == pytest.approx(1.5)
    assert we.effective_contact_length(length, 0.0) == pytest.approx(0.15 * length)


def test_afloat_detected_once_with_support_gone() -> None:
    sc = default_scenario()
    veh = AmphibVehicle(sc.params, sc.initial)
    phases: list[Phase] = []
    events: list[str] = []
    while veh.t_s < sc.duration_s:
        veh.step(1e-3, sc.driver.at(veh.t_s))
        s = veh.snapshot()
        events += s.events
        if not phases or phases[-1] != s.phase:
            phases.append(s.phase)
    assert phases == [Phase.LAND, Phase.RAMP_STAGE1, Phase.RAMP_STAGE2, Phase.AFLOAT]
    for ev in ('water_contact', 'stage2', 'afloat'):
        assert events.count(ev) == 1


def test_froude_krylov_wave_force_long_wave_limit_and_linearity() -> None:
    p = updated(SimParams(), {'water.wave_amplitude_m': 0.3, 'water.wave_period_s': 25.0})
    wave = we.RegularWave.from_params(p)
    h = p.hull
    k = wave.k_rpm
    draft = 1.0
    fz_max = max(abs(wave.force(t, 0.0, 0.0, 0.0, draft)[1]) for t in
                 [i * 0.05 for i in range(600)])
    truth = p.water.density_kg_m3 * G_MPS2 * 0.3 * h.beam_m * h.length_m * math.exp(-k * draft)
    assert fz_max == pytest.approx(truth, rel=2e-3)  # kL << 1: the whole bottom in phase
    wave2 = dataclasses.replace(wave, amplitude_m=0.6)
    f1 = wave.force(3.0, 10.0, 0.0, 0.2, draft)
    f2 = wave2.force(3.0, 10.0, 0.0, 0.2, draft)
    assert f2[0] == pytest.approx(2 * f1[0]) and f2[1] == pytest.approx(2 * f1[1])
    # beam waves (travelling along +Y, heading +X): no surge force
    wb = dataclasses.replace(wave, direction_rad=math.pi / 2)
    assert abs(wb.force(1.0, 0.0, 0.0, 0.0, draft)[0]) < 1e-6


def test_ramp_entry_with_waves_still_reaches_afloat() -> None:
    sc = default_scenario()
    p = updated(sc.params, {'water.wave_amplitude_m': 0.2, 'water.wave_period_s': 5.0})
    veh = AmphibVehicle(p, sc.initial)
    while veh.t_s < 40.0 and veh.phase != Phase.AFLOAT:
        veh.step(1e-3, sc.driver.at(veh.t_s))
    assert veh.phase == Phase.AFLOAT
    assert veh.snapshot().forces.wave_force != 0.0


def test_grounding_afloat_is_reported() -> None:
    sc = default_scenario()
    veh = AmphibVehicle(sc.params, sc.initial)
    while veh.phase != Phase.AFLOAT:
        veh.step(1e-3, sc.driver.at(veh.t_s))
    events: list[str] = []
    for _ in range(100):  # free water below: nothing to report
        veh.step(1e-3, sc.driver.at(veh.t_s))
        events += veh.snapshot().events
    assert 'grounded' not in events
    veh._X = sc.params.ramp.crest_x_m + 8.0  # teleport over the ramp, below its surface
    for _ in range(20):
        veh.step(1e-3, sc.driver.at(veh.t_s))
        events += veh.snapshot().events
    assert events.count('grounded') == 1
