"""Land travel, eqs. (1)-(6): exact acceleration, terminal speed, adhesion cap, Bekker."""

import math

import pytest

from amphib_dynamics import land
from amphib_dynamics.params import G_MPS2, SOILS, SimParams, updated
from amphib_dynamics.vehicle import AmphibVehicle, DriverCommand, InitialConditions

FLAT_TORQUE_NM = 1500.0


def _flat_hard(extra: dict[str, object] | None = None) -> SimParams:
    """Hard flat ground, flat engine torque curve, no engine friction or internal resistance."""
    ch: dict[str, object] = {
        'soil.name': 'hard_ground',
        'driveline.engine_torque_idle_nm': FLAT_TORQUE_NM,
        'driveline.engine_peak_torque_nm': FLAT_TORQUE_NM,
        'driveline.engine_torque_max_speed_nm': FLAT_TORQUE_NM,
        'driveline.engine_friction_torque_nm': 0.0,
        'vehicle.internal_resistance_n_per_t': 0.0,
        'vehicle.internal_resistance_speed_n_per_t_kmh': 0.0,
        'ramp.crest_x_m': 5000.0,
    }
    ch.update(extra or {})
    return updated(SimParams(), ch)


def _delta_truth(p: SimParams, i_gear: float) -> float:
    """Eq. (2) written out: 1 + G_L/G + g/(G r^2) sum I_i i_i^2 with G = m g."""
    v, d = p.vehicle, p.driveline
    g_weight = v.mass_kg * G_MPS2
    s = (d.engine_inertia_kgm2 * (i_gear * d.final_drive_ratio) ** 2
         + d.final_drive_inertia_kgm2 * d.final_drive_ratio ** 2
         + d.running_gear_inertia_kgm2)
    return 1.0 + v.track_mass_kg * G_MPS2 / g_weight + G_MPS2 / (
        g_weight * v.sprocket_radius_m ** 2) * s


def test_eq2_mass_factor() -> None:
    p = SimParams()
    assert land.mass_factor(p, 1) == pytest.approx(_delta_truth(p, p.driveline.gear1_ratio),
                                                   rel=1e-12)
    assert land.mass_factor(p, 5) == pytest.approx(_delta_truth(p, p.driveline.gear5_ratio),
                                                   rel=1e-12)
    assert land.mass_factor(p, 1) > land.mass_factor(p, 5) > 1.0


def test_eq1_constant_traction_flat_hard_ground_no_drag_gives_a_equal_F_over_delta_m() -> None:
    p = _flat_hard({'vehicle.drag_coeff': 0.0})
    throttle, gear = 0.5, 5
    d = p.driveline
    f = FLAT_TORQUE_NM * throttle * d.efficiency * d.gear5_ratio * d.final_drive_ratio \
        / p.vehicle.sprocket_radius_m
    a_truth = f / (_delta_truth(p, d.gear5_ratio) * p.vehicle.mass_kg)
    veh = AmphibVehicle(p, InitialConditions())
    cmd = DriverCommand(throttle=throttle, gear=gear)
    dt = 1e-3
    for _ in range(4000):
        veh.step(dt, cmd)
    snap = veh.snapshot()
    assert snap.forces.traction == pytest.approx(f, rel=1e-12)
    assert snap.accel_world_mps2[0] == pytest.approx(a_truth, rel=1e-12)
    assert snap.speed_mps == pytest.approx(a_truth * 4.0, rel=1e-9)
    assert snap.position_m[2] == pytest.approx(p.vehicle.cg_height_m)


def test_terminal_speed_where_traction_equals_air_drag_matches_closed_form() -> None:
    p = _flat_hard({'vehicle.mass_kg': 5000.0, 'vehicle.track_mass_kg': 500.0,
                    'vehicle.frontal_area_m2': 25.0, 'vehicle.drag_coeff': 3.0})
    throttle = 0.2
    d, v = p.driveline, p.vehicle
    f = FLAT_TORQUE_NM * throttle * d.efficiency * d.gear5_ratio * d.final_drive_ratio \
        / v.sprocket_radius_m
    v_t = math.sqrt(f / (0.5 * p.air.density_kg_m3 * v.drag_coeff * v.frontal_area_m2))
    veh = AmphibVehicle(p)
    cmd = DriverCommand(throttle=throttle, gear=5)
    for _ in range(20000):
        veh.step(0.005, cmd)
    assert veh.snapshot().speed_mps == pytest.approx(v_t, rel=1e-4)


def test_eq3_demand_above_adhesion_is_capped_and_slip_reported() -> None:
    p = _flat_hard({'soil.adhesion_factor': 0.125})  # u_R = 0.8 x 0.125
    veh = AmphibVehicle(p)
    veh.step(1e-3, DriverCommand(throttle=1.0, gear=1))
    s = veh.snapshot()
    w = p.vehicle.mass_kg * G_MPS2
    assert s.forces.traction_demand > 0.1 * w
    assert s.forces.adhesion_limit == pytest.approx(0.1 * w, rel=1e-12)
    assert s.forces.traction == pytest.approx(0.1 * w, rel=1e-12)
    assert s.forces.slip is True
    assert 'slip' in s.events
    assert s.track_speed_mps >= s.speed_mps
    # below the limit: no slip
    veh2 = AmphibVehicle(updated(p, {'soil.adhesion_factor': 1.125}))  # u_R = 0.9
    veh2.step(1e-3, DriverCommand(throttle=1.0, gear=1))
    assert veh2.snapshot().forces.slip is False


def test_capped_traction_function() -> None:
    assert land.capped_traction(5000.0, 0.5, 8000.0) == (4000.0, True)
    assert land.capped_traction(-5000.0, 0.5, 8000.0) == (-4000.0, True)
    assert land.capped_traction(3000.0, 0.5, 8000.0) == (3000.0, False)


@pytest.mark.parametrize('soil', ['dry_sand', 'sandy_loam', 'clay', 'wet_bank_soil'])
def test_eq5_bekker_sinkage_satisfies_pressure_sinkage_relation(soil: str) -> None:
    s = SOILS[soil]
    b = 0.5
    for pres in (5e3, 3e4, 6.1e4, 1.5e5):
        z = land.bekker_sinkage(s, b, pres)
        truth = (s.k_c / b + s.k_phi) * z ** s.n  # eq. (5), written out here
        assert abs(truth - pres) / pres < 1e-9
        assert land.bekker_pressure(s, b, z) == pytest.approx(pres, rel=1e-9)


def test_eq4_bulldozing_and_compaction_grow_with_sinkage() -> None:
    s = SOILS['dry_sand']
    z1 = land.bekker_sinkage(s, 0.5, 3e4)
    z2 = land.bekker_sinkage(s, 0.5, 6e4)
    assert z2 > z1 > 0
    f1 = land.bulldozing_resistance(s, 0.5, z1, 3e4, 0.5)
    assert f1 == pytest.approx(2 * 0.5 * z1 * 3e4 * (math.tan(s.friction_angle_rad)
                                                     + math.tan(0.5)))
    assert land.bulldozing_resistance(s, 0.5, z2, 6e4, 0.5) > f1
    assert land.compaction_resistance(s, 0.5, z2) > land.compaction_resistance(s, 0.5, z1)
    assert land.bekker_sinkage(SOILS['hard_ground'], 0.5, 6e4) == 0.0


def test_eq6_air_drag_relative_to_wind() -> None:
    assert land.air_drag(1.2, 1.0, 7.0, 10.0) == pytest.approx(0.5 * 1.2 * 100 * 7.0)
    p = _flat_hard({'air.wind_x_mps': 3.0})
    veh = AmphibVehicle(p, InitialConditions(speed_mps=3.0))
    veh.step(1e-3, DriverCommand(throttle=0.0, gear=0))
    assert abs(veh.snapshot().forces.air_drag) < 1.0  # tail wind as fast as the vehicle


def test_grade_force_on_ramp_is_weight_component() -> None:
    p = SimParams()
    veh = AmphibVehicle(p, InitialConditions(x_m=p.ramp.crest_x_m + 8.0))
    veh.step(1e-3, DriverCommand(throttle=0.0, brake=0.0, gear=0))
    w = p.vehicle.mass_kg * G_MPS2
    assert veh.snapshot().forces.grade_force == pytest.approx(
        w * math.sin(p.ramp.slope_rad), rel=1e-9)


def test_internal_resistance_of_tracks() -> None:
    w = 25000.0 * G_MPS2
    assert land.internal_resistance(w, 10.0 / 3.6, 222.0, 3.0) == pytest.approx(
        25.0 * (222.0 + 3.0 * 10.0))
    p = updated(SimParams(), {'vehicle.drag_coeff': 0.0})
    veh = AmphibVehicle(p, InitialConditions(speed_mps=2.0))
    veh.step(1e-3, DriverCommand(throttle=0.0, gear=0))
    f = veh.snapshot().forces
    assert f.internal_resistance == pytest.approx(
        land.internal_resistance(w, 2.0, 222.0, 3.0), rel=1e-3)
