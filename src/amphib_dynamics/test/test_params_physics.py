"""Physics checks of the parameter set (audit): hull interval, tip-over, no idle parameters.

* ``solver.dt_s x solver.hull_update_steps`` beyond 0.01 s is refused (the frozen centre of
  buoyancy made the afloat pitch depend on the step size);
* a CG whose weight line falls outside the track contact on the ramp is refused;
* every published parameter acts: the adhesion u_R of eq. (3) is derived from the soil's
  friction angle and cohesion with the vehicle's own weight and contact area; names that
  did nothing (``vehicle.track_gauge_m``, ``hull.bow_plate_angle_rad``) are refused.
"""

from __future__ import annotations

import math

import pytest

from amphib_dynamics.params import (
    G_MPS2,
    SOILS,
    ParamError,
    SimParams,
    flatten,
    from_mapping,
    param_specs,
    updated,
)
from amphib_dynamics.scenario import default_scenario, default_scenario_path, load_scenario
from amphib_dynamics.schemes import SCHEMES


def _shipped() -> list[SimParams]:
    """The defaults, the shipped scenario file and the default scenario under every scheme."""
    out = [SimParams(), load_scenario(default_scenario_path()).params,
           default_scenario().params]
    text = default_scenario_path().read_text()
    for name in SCHEMES:
        out.append(load_scenario(f'{text}\nscheme: {name}\n').params)
    return out


# ------------------------------------------------------------------ 1. hull interval
def test_hull_interval_beyond_10_ms_is_refused_naming_both_parameters() -> None:
    with pytest.raises(ParamError) as err:
        updated(SimParams(), {'solver.dt_s': 0.005})           # 5 ms x 10 = 50 ms
    text = str(err.value)
    assert '\n' not in text
    assert 'solver.dt_s' in text and 'solver.hull_update_steps' in text
    assert '0.05 s' in text and '0.01 s' in text
    assert 'solver.hull_update_steps 1 .. 2' in text
    with pytest.raises(ParamError, match='solver.hull_update_steps'):
        updated(SimParams(), {'solver.hull_update_steps': 11})  # 1 ms x 11
    with pytest.raises(ParamError):
        updated(SimParams(), {'solver.dt_s': 0.01, 'solver.hull_update_steps': 2})


def test_hull_interval_up_to_10_ms_passes() -> None:
    for dt, n in ((0.001, 10), (0.002, 5), (0.005, 2), (0.01, 1), (0.0001, 100)):
        p = updated(SimParams(), {'solver.dt_s': dt, 'solver.hull_update_steps': n})
        assert p.solver.dt_s * p.solver.hull_update_steps == pytest.approx(0.01)
    for p in _shipped():
        assert p.solver.dt_s * p.solver.hull_update_steps <= 0.01 + 1e-12


# ------------------------------------------------------------------ 2. tip-over
def test_cg_whose_weight_line_leaves_the_track_contact_on_the_ramp_is_refused() -> None:
    bad = {'vehicle.cg_forward_m': 1.5, 'vehicle.cg_height_m': 2.5, 'ramp.slope_rad': 0.6}
    with pytest.raises(ParamError) as err:
        updated(SimParams(), bad)
    text = str(err.value)
    assert 'tip over forward' in text and '5.31 m' in text and '4.2 m' in text
    assert 'vehicle.cg_forward_m' in text and 'vehicle.cg_height_m' in text
    assert 'ramp.slope_rad' in text
    # the same CG on flat-ish ground within the contact: a + h tan(0.1) = 3.85 m < 4.2 m
    updated(SimParams(), {**bad, 'ramp.slope_rad': 0.1})
    # at the limit (support point exactly at the front edge) it is refused as well
    h, a_lim = 2.0, 4.2 - 2.0 * math.tan(0.4)
    with pytest.raises(ParamError, match='tip over forward'):
        updated(SimParams(), {'vehicle.cg_height_m': h, 'ramp.slope_rad': 0.4,
                              'vehicle.cg_forward_m': a_lim - 2.1})
    updated(SimParams(), {'vehicle.cg_height_m': h, 'ramp.slope_rad': 0.4,
                          'vehicle.cg_forward_m': a_lim - 2.1 - 0.01})


def test_cg_behind_the_rear_track_edge_is_refused() -> None:
    with pytest.raises(ParamError, match='tip over rearward'):
        updated(SimParams(), {'vehicle.contact_length_m': 2.0, 'vehicle.cg_forward_m': -1.0,
                              'ramp.waterline_distance_m': 15.0})


def test_a_cg_that_tips_over_facing_up_the_ramp_is_refused() -> None:
    """The ramp acts along the heading: steered round on the bank the vehicle faces up the
    slope, where a CG far aft and high puts the weight line behind the rear track edge."""
    bad = {'vehicle.cg_forward_m': -1.5, 'vehicle.cg_height_m': 2.5, 'ramp.slope_rad': 0.4}
    with pytest.raises(ParamError, match='facing up the ramp') as err:
        updated(SimParams(), bad)           # a - h tan = 0.6 - 1.06 < 0
    assert 'tip over rearward' in str(err.value)
    updated(SimParams(), {**bad, 'vehicle.cg_height_m': 1.0})   # 0.6 - 0.42 > 0


def test_defaults_and_shipped_scenarios_are_stable_with_margin() -> None:
    for p in _shipped():
        v = p.vehicle
        x = v.contact_length_m / 2 + v.cg_forward_m + v.cg_height_m * math.tan(p.ramp.slope_rad)
        assert 0.0 < v.contact_length_m / 2 + v.cg_forward_m and x < v.contact_length_m
        up = v.contact_length_m / 2 + v.cg_forward_m - v.cg_height_m * math.tan(p.ramp.slope_rad)
        assert up > 0.0


# ------------------------------------------------------------------ 3. no idle parameters
def test_adhesion_is_derived_from_friction_angle_cohesion_weight_and_contact_area() -> None:
    p = SimParams()
    s, v = p.soil, p.vehicle
    area = 2 * v.track_width_m * v.contact_length_m
    want = math.tan(s.friction_angle_rad) + s.cohesion_pa * area / (v.mass_kg * G_MPS2)
    assert s.adhesion_coeff == pytest.approx(want, rel=1e-12)
    assert s.adhesion_coeff == pytest.approx(0.584, abs=5e-4)       # Wong's sandy loam, 25 t
    assert p.wet_soil.adhesion_coeff == pytest.approx(0.206, abs=5e-4)
    # cohesion acts
    q = updated(p, {'soil.cohesion_pa': 2 * s.cohesion_pa})
    assert q.soil.adhesion_coeff - s.adhesion_coeff == pytest.approx(
        s.cohesion_pa * area / (v.mass_kg * G_MPS2), rel=1e-12)
    # the vehicle's own mass and contact area act (was fixed at 25 t and 4.2 m^2)
    light = updated(p, {'vehicle.mass_kg': 12500.0, 'vehicle.track_mass_kg': 1500.0})
    assert light.soil.adhesion_coeff - math.tan(s.friction_angle_rad) == pytest.approx(
        2 * (s.adhesion_coeff - math.tan(s.friction_angle_rad)), rel=1e-12)
    wide = updated(p, {'vehicle.track_width_m': 1.0})
    assert wide.soil.adhesion_coeff > s.adhesion_coeff
    # the factor scales it; the wet soil's own cohesion acts on the wet soil
    assert updated(p, {'soil.adhesion_factor': 0.5}).soil.adhesion_coeff == pytest.approx(
        0.5 * s.adhesion_coeff, rel=1e-12)
    assert updated(p, {'wet_soil.cohesion_pa': 0.0}).wet_soil.adhesion_coeff == pytest.approx(
        math.tan(p.wet_soil.friction_angle_rad), rel=1e-12)
    # a named soil takes this vehicle's weight too
    assert updated(light, {'soil.name': 'clay'}).soil.adhesion_coeff > \
        updated(p, {'soil.name': 'clay'}).soil.adhesion_coeff
    assert SimParams(soil=SOILS['hard_ground']).soil.adhesion_coeff == pytest.approx(0.8)


def test_cohesion_changes_the_traction_limit_of_the_vehicle() -> None:
    from amphib_dynamics.vehicle import AmphibVehicle, DriverCommand  # noqa: PLC0415
    lims = []
    for c in (0.0, 20000.0):
        veh = AmphibVehicle(updated(SimParams(), {'soil.cohesion_pa': c}))
        veh.step(1e-3, DriverCommand(throttle=1.0, gear=1))
        lims.append(veh.snapshot().forces.adhesion_limit)
    assert lims[1] - lims[0] == pytest.approx(20000.0 * 4.2, rel=1e-9)   # c A, N


def test_derived_adhesion_out_of_range_is_refused() -> None:
    with pytest.raises(ParamError, match=r'soil.adhesion_coeff = .* \(derived: '):
        updated(SimParams(), {'soil.cohesion_pa': 2.0e5})
    with pytest.raises(ParamError, match='wet_soil.adhesion_coeff'):
        updated(SimParams(), {'wet_soil.friction_angle_rad': 0.0, 'wet_soil.cohesion_pa': 0.0})


@pytest.mark.parametrize('name', ['vehicle.track_gauge_m', 'hull.bow_plate_angle_rad',
                                  'soil.adhesion_coeff', 'wet_soil.adhesion_coeff'])
def test_parameters_that_did_nothing_are_refused_with_the_reason(name: str) -> None:
    with pytest.raises(ParamError) as err:
        updated(SimParams(), {name: 0.5})
    text = str(err.value)
    assert text.startswith(f'{name}: not a parameter; ') and '\n' not in text
    assert ('removed: nothing used it' in text) or ('derived, not settable' in text)
    group, field = name.split('.')
    with pytest.raises(ParamError, match='not a parameter'):
        from_mapping({group: {field: 0.5}})


def test_no_published_parameter_is_idle() -> None:
    from amphib_dynamics.params import REMOVED  # noqa: PLC0415
    names = {s.name for s in param_specs()}
    assert names == set(flatten(SimParams()))
    for gone in REMOVED:
        assert gone not in names and f'wet_{gone}' not in names
    assert {'soil.cohesion_pa', 'soil.friction_angle_rad', 'soil.adhesion_factor'} <= names
