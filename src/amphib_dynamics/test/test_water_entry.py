"""Water entry, eqs. (7)-(8): stage switch on the moment balance, support, afloat, waves."""

import copy
import dataclasses
import math

import pytest

from amphib_dynamics import water_entry as we
from amphib_dynamics.params import G_MPS2, SimParams, updated
from amphib_dynamics.scenario import default_scenario
from amphib_dynamics.vehicle import AmphibVehicle, DriverCommand, InitialConditions, Phase


def _run_to_stage2(hull_every: int) -> tuple[list[float], list[float], int, SimParams]:
    """Per step of the default run up to stage 2: the moment about the rear edge with the
    d'Alembert moment, M_B - M_G + m h s'', and M_G."""
    sc = default_scenario()
    p = updated(sc.params, {'solver.hull_update_steps': hull_every})
    veh = AmphibVehicle(p, sc.initial)
    m, h = p.vehicle.mass_kg, p.vehicle.cg_height_m
    diffs: list[float] = []
    gravity: list[float] = []
    k_switch = -1
    while veh.t_s < 40.0:
        m_g, m_b = veh.edge_moments()  # exact hull at the state the step starts from
        v0 = veh.snapshot().speed_mps
        cmd = sc.driver.at(veh.t_s)
        veh.step(1e-3, cmd)
        s = veh.snapshot()
        if 'stage2' in s.events:
            # the stage-1 acceleration of this step from the first Lagrange row at theta' =
            # 0 (delta m s'' - m h theta'' = Q_s): the step itself solved stage 2
            acc = veh._acc - h * veh._thdd / _delta(p, cmd.gear)
        else:
            acc = (s.speed_mps - v0) / 1e-3  # theta = 0 on the straight ramp: s'' itself
        diffs.append(m_b - m_g + m * h * acc)
        gravity.append(m_g)
        if 'stage2' in s.events:
            k_switch = len(diffs) - 1
            break
    assert k_switch > 0, 'stage 2 never reached'
    return diffs, gravity, k_switch, p


def _delta(p: SimParams, gear: int) -> float:
    """Mass factor, eq. (2), by hand: 1 + m_L/m + sum(I_i i_i^2)/(m r_z^2)."""
    v, d = p.vehicle, p.driveline
    ratio = {0: 0.0, 1: d.gear1_ratio, -1: d.reverse_ratio}[gear] * d.final_drive_ratio
    rot = (d.running_gear_inertia_kgm2 + d.final_drive_inertia_kgm2 * d.final_drive_ratio ** 2
           + d.engine_inertia_kgm2 * ratio ** 2)
    return 1.0 + v.track_mass_kg / v.mass_kg + rot / (v.mass_kg * v.sprocket_radius_m ** 2)


def test_stage1_to_stage2_when_buoyancy_moment_balances_gravity_moment_exact_hull() -> None:
    diffs, gravity, k, _ = _run_to_stage2(1)
    # the step that switched saw M_B + m h s'' > M_G, the step before did not: balance to one
    # step (without the d'Alembert moment, ~1.7 kN m here, the switch came 4 ms late)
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
    p = updated(sc.params, {'solver.hull_update_steps': 1})
    veh = AmphibVehicle(p, sc.initial)
    m, h = p.vehicle.mass_kg, p.vehicle.cg_height_m
    fn, q, xn, x_static, shift = [], [], [], [], []
    while veh.phase != Phase.RAMP_STAGE2 and veh.t_s < 40.0:
        m_g, m_b = veh.edge_moments()
        v0 = veh.snapshot().speed_mps
        veh.step(1e-3, sc.driver.at(veh.t_s))
        s = veh.snapshot()
        if s.phase == Phase.RAMP_STAGE1 and int(round(s.t_s * 1000)) % 50 == 0:
            f = s.forces.ground_support
            acc = (s.speed_mps - v0) / 1e-3
            fn.append(f)
            q.append(s.forces.buoyancy)
            xn.append(s.support_point_m)
            x_static.append((m_g - m_b) / f)
            shift.append(-m * h * acc / f)  # the d'Alembert moment's share
    assert len(fn) > 5
    assert all(b >= a for a, b in zip(q, q[1:]))
    assert all(b <= a for a, b in zip(fn, fn[1:]))
    # the static part moves rearward with the buoyancy; the reported point is the moment
    # balance with the d'Alembert moment of the acceleration along the ramp (1.9 m/s^2 at
    # water contact: 0.22 m rearward, 0.06 m/s^2 at the switch)
    assert all(b <= a + 1e-9 for a, b in zip(x_static, x_static[1:]))
    for x, x0, dx, f in zip(xn, x_static, shift, fn):
        assert x == pytest.approx(x0 + dx, abs=1e-6)
        assert we.support_point(-x0 * f, m, h, -dx * f / (m * h), f) == pytest.approx(x0 + dx)
    assert min(shift) < -0.2
    w = p.vehicle.mass_kg * G_MPS2
    c = math.cos(p.ramp.slope_rad)
    for f, b in zip(fn, q):  # eq. (7), F_z row with calm water: F_N = (F_G - Q) cos(alpha)
        assert f == pytest.approx((w - b) * c, rel=1e-9)


def test_support_point_on_a_braked_slope_by_hand() -> None:
    """On a straight 15 deg slope of rigid ground, brake at 100 kN in neutral: moments about
    the rear contact edge, F_N x_N = W (a cos(alpha) + h sin(alpha)) - m h s'' (the inertial
    force -m s'' at the CG, h above the contact), so x_N = a + h tan(alpha) - m h s''/F_N.
    Here s'' = (63.45 - 100 - 6.14 - 0.03 kN)/(1.148 x 25 t) = -1.488 m/s^2 and x_N = 2.1 +
    0.2947 + 0.1729 = 2.568 m; without the d'Alembert moment it was the static 2.395 m
    whatever the brake did."""
    p = updated(SimParams(), {'soil.name': 'hard_ground', 'ramp.length_m': 200.0,
                              'ramp.waterline_distance_m': 150.0})
    v0 = 3.0
    veh = AmphibVehicle(p, InitialConditions(x_m=60.0, speed_mps=v0))
    veh.step(1e-3, DriverCommand(brake=0.5, gear=0))
    s = veh.snapshot()
    vp, alpha = p.vehicle, p.ramp.slope_rad
    m, h, w = vp.mass_kg, vp.cg_height_m, vp.mass_kg * G_MPS2
    fn = w * math.cos(alpha)
    # s'' by hand, eq. (1): grade - brake - internal resistance (Wong: W[t] (222 + 3 V[km/h])
    # N) - air drag eq. (6) at the horizontal speed, along the slope
    r_in = fn / (G_MPS2 * 1000.0) * (222.0 + 3.0 * 3.6 * v0)
    f_l = 0.5 * p.air.density_kg_m3 * vp.drag_coeff * vp.frontal_area_m2 * (
        v0 * math.cos(alpha)) ** 2 * math.cos(alpha)
    brake = 0.5 * vp.max_brake_force_n
    assert brake < p.soil.adhesion_coeff * fn  # the tracks hold it: no slip
    acc = (w * math.sin(alpha) - brake - r_in - f_l) / (_delta(p, 0) * m)
    assert (s.speed_mps - v0) / 1e-3 == pytest.approx(acc, rel=1e-6)
    a = vp.contact_length_m / 2.0 + vp.cg_forward_m
    x_n = a + h * math.tan(alpha) - m * h * acc / fn
    assert acc == pytest.approx(-1.488, abs=1e-3)
    assert x_n == pytest.approx(2.568, abs=1e-3)
    assert s.support_point_m == pytest.approx(x_n, abs=1e-9)


def test_stage1_support_shifts_by_the_brake_force_times_h_over_delta_fn() -> None:
    """From one stage-1 state, coasting and braking at B differ in s'' by B/(delta m) only;
    the support point must move forward by m h B/(delta m F_N) = h B/(delta F_N), F_N = (W -
    Q) cos(alpha) (eq. 7), everything else being the same state."""
    sc = default_scenario()
    p = sc.params
    veh = AmphibVehicle(p, sc.initial)
    while veh.phase != Phase.RAMP_STAGE1:
        veh.step(1e-3, sc.driver.at(veh.t_s))
    for _ in range(300):
        veh.step(1e-3, DriverCommand(gear=0))
    brake_frac = 0.15
    runs = []
    for cmd in (DriverCommand(gear=0), DriverCommand(gear=0, brake=brake_frac)):
        v = copy.deepcopy(veh)
        v0 = v.snapshot().speed_mps
        v.step(1e-3, cmd)
        s = v.snapshot()
        assert s.phase == Phase.RAMP_STAGE1 and not s.forces.slip
        runs.append((s, (s.speed_mps - v0) / 1e-3))
    (coast, a_c), (braked, a_b) = runs
    brake = brake_frac * p.vehicle.max_brake_force_n
    delta = _delta(p, 0)
    w = p.vehicle.mass_kg * G_MPS2
    fn = (w - coast.forces.buoyancy) * math.cos(p.ramp.slope_rad)
    assert braked.forces.ground_support == pytest.approx(fn, rel=1e-9)
    assert a_c - a_b == pytest.approx(brake / (delta * p.vehicle.mass_kg), rel=1e-6)
    shift = p.vehicle.cg_height_m * brake / (delta * fn)  # 0.075 m here
    assert braked.support_point_m - coast.support_point_m == pytest.approx(shift, rel=1e-6)
    assert shift > 0.07


def _entry_on_rigid_wet_soil() -> AmphibVehicle:
    """The default run to water contact, exact hull each step, rigid ground in the water."""
    sc = default_scenario()
    p = updated(sc.params, {'solver.hull_update_steps': 1, 'wet_soil.name': 'hard_ground'})
    veh = AmphibVehicle(p, sc.initial)
    while veh.phase == Phase.LAND:
        veh.step(1e-3, sc.driver.at(veh.t_s))
    return veh


def _to_switch(veh: AmphibVehicle, cmd: DriverCommand
               ) -> list[tuple[float, float, float, float]]:
    """Step in stage 1 to the stage-2 switch: per step the rear edge's odom X at its start,
    the static moment M_B - M_G there, the acceleration s'' and theta after the step."""
    trace = []
    while veh.phase == Phase.RAMP_STAGE1 and veh.t_s < 40.0:
        m_g, m_b = veh.edge_moments()
        x0, v0 = veh._xr, veh.snapshot().speed_mps
        veh.step(1e-3, cmd)
        trace.append((x0, m_b - m_g, (veh.snapshot().speed_mps - v0) / 1e-3, veh._th))
    assert veh.phase == Phase.RAMP_STAGE2
    return trace


def test_braking_delays_the_stage2_switch_by_the_dalembert_moment() -> None:
    """In stage 1 the pose is set by the position alone, so the static moment D = M_B - M_G
    about the rear edge is a function D(s) of it. The vehicle pitches over where D(s) = -m h
    s'': coasting (s'' > 0, squat) before the point s_0 where D = 0, braking (s'' < 0, dive)
    after it, each by ~ -m h s''/D'(s_0). Coasting in neutral (+0.84 m/s^2 at the switch)
    against braking at 40 kN (-0.65 m/s^2) on rigid wet ground: 0.247 m apart (D' ~ 166 kN m
    per m), and 0.59 s later. The old switch (D > 0) was at s_0 for both."""
    base = _entry_on_rigid_wet_soil()
    p = base.params
    m, h = p.vehicle.mass_kg, p.vehicle.cg_height_m
    coast, braked = copy.deepcopy(base), copy.deepcopy(base)
    tr_c = _to_switch(coast, DriverCommand(gear=0))
    tr_b = _to_switch(braked, DriverCommand(gear=0, brake=0.2))
    # D(s) from the braked run, which passes s_0: its zero and slope there
    k0 = next(i for i in range(1, len(tr_b)) if tr_b[i - 1][1] <= 0.0 < tr_b[i][1])
    (x1, d1, _, _), (x2, d2, _, _) = tr_b[k0 - 1], tr_b[k0]
    s0 = x1 + (x2 - x1) * -d1 / (d2 - d1)
    near = [(x, d) for x, d, _, _ in tr_b if abs(x - s0) < 0.02]
    mx = sum(x for x, _ in near) / len(near)
    md = sum(d for _, d in near) / len(near)
    slope = sum((x - mx) * (d - md) for x, d in near) / sum((x - mx) ** 2 for x, _ in near)
    switch = {}
    for name, tr in (('coast', tr_c), ('brake', tr_b)):
        x_sw, d_sw, a_sw, th_sw = tr[-1]
        a_prev = tr[-2][2]
        # the balance with the d'Alembert moment flips on the switch step (one step)
        assert tr[-2][1] + m * h * a_prev <= 0.0 < d_sw + m * h * a_prev + 300.0, name
        assert th_sw > 0.0, name  # the first stage-2 step pitches bow up
        predicted = s0 - m * h * a_prev / slope  # D(x) and its slope per m of odom X
        assert x_sw == pytest.approx(predicted, abs=0.005), name
        switch[name] = (x_sw, a_prev)
    assert switch['coast'][1] > 0.5 and switch['brake'][1] < -0.5
    gap = switch['brake'][0] - switch['coast'][0]
    assert gap == pytest.approx(
        m * h * (switch['coast'][1] - switch['brake'][1]) / slope, rel=0.02)
    assert gap > 0.2
    assert braked.t_s - coast.t_s > 0.5


def test_braking_as_the_bow_lifts_lands_the_track_back_in_stage1() -> None:
    """Coast to the stage-2 switch, then full brake: the d'Alembert moment of the braking
    (bow down) exceeds the small bow-up moment, the bow comes back down and the track lands:
    stage 1 again (the ground takes the moment), until the buoyancy moment wins again. (The
    old code clamped theta at 0 and stayed in stage 2, the load on 15 % of the track.)"""
    veh = _entry_on_rigid_wet_soil()
    _to_switch(veh, DriverCommand(gear=0))
    events: list[str] = []
    for _ in range(20):
        veh.step(1e-3, DriverCommand(gear=0, brake=1.0))
        events += veh.snapshot().events
    s = veh.snapshot()
    assert events.count('stage1') == 1 and events.count('stage2') == 0
    assert s.phase == Phase.RAMP_STAGE1 and s.theta_rad == 0.0
    # the ground takes the moment again, ahead of the rear edge (braking: forward of where
    # the static balance alone would put it)
    m_g, m_b = veh.edge_moments()
    assert 0.0 < s.support_point_m < veh.params.vehicle.contact_length_m
    assert s.support_point_m > (m_g - m_b) / s.forces.ground_support
    while veh.phase == Phase.RAMP_STAGE1 and veh.t_s < 40.0:
        veh.step(1e-3, DriverCommand(gear=0, brake=1.0))
    assert veh.phase == Phase.RAMP_STAGE2  # pitches over again further in, as it must


def test_track_landing_keeps_the_momentum_along_the_ramp() -> None:
    """A plastic landing of the track front (theta -> 0 with theta' < 0): the normal impulse
    on the track line does no work along the ramp, so the generalised momentum delta m s' -
    m n_c theta' is kept (s' grows by -m h theta'/(delta m)) and kinetic energy is lost."""
    veh = _entry_on_rigid_wet_soil()
    _to_switch(veh, DriverCommand(gear=0))
    for _ in range(50):
        veh.step(1e-3, DriverCommand(gear=0))
    p = veh.params
    m, h = p.vehicle.mass_kg, p.vehicle.cg_height_m
    a = p.vehicle.contact_length_m / 2.0 + p.vehicle.cg_forward_m
    i_p = p.vehicle.inertia_pitch_kgm2 + m * (a * a + h * h)
    dm = _delta(p, 0) * m
    veh._th, veh._thd = 1e-5, -0.3  # about to land, bow coming down at 0.3 rad/s
    veh._pose_ground()
    v0 = veh._v
    n_c = a * math.sin(1e-5) + h * math.cos(1e-5)
    p_before = dm * v0 - m * n_c * -0.3
    t_before = 0.5 * dm * v0 ** 2 - m * n_c * v0 * -0.3 + 0.5 * i_p * 0.09
    veh.step(1e-3, DriverCommand(gear=0))
    s = veh.snapshot()
    assert s.phase == Phase.RAMP_STAGE1 and 'stage1' in s.events and s.theta_rad == 0.0
    p_after = dm * veh._v
    # kept to the forces' impulse over the step (< 100 N s; the jump is m h 0.3 = 8250 N s)
    assert p_after == pytest.approx(p_before, abs=100.0)
    assert veh._v - v0 == pytest.approx(m * h * 0.3 / dm, rel=0.02)
    lost = t_before - 0.5 * dm * veh._v ** 2
    assert lost == pytest.approx(0.5 * 0.09 * (i_p - (m * h) ** 2 / dm), rel=0.05)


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
